"""Closed loop vs scipy.integrate.solve_ivp (DOP853) on an independent NumPy right-hand side
(the nonlinear equations of docs/METHOD.md sections 8-9 and the laws written out in NumPy;
the sliding-mode law is the default, eq. (24))."""

import _reference as ref
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tsfm_jax.control import Blended, BoundaryLayer, ExactSwitch, LemmaOneGain, make_law, placement_design
from tsfm_jax.core import Status
from tsfm_jax.plants import HalfCar, MassSpring, as_batch
from tsfm_jax.sim import make_config, metrics, rollout, simulate

EPS, MARGIN, ETA = 1e-2, 0.1, 0.05


# ---- NumPy references (plants: tests/_reference.py) -------------------------------------------
ms_rhs, hc_rhs, ms_h, hc_h = ref.mass_spring_rhs, ref.half_car_rhs, ref.mass_spring_h, ref.half_car_h


def np_law(kind, d, B1, g, A):
    """The laws in NumPy; "smc" is eq. (24) (the default mixing): u = sum_i h_i (S_i B1_i)^-1
    [S_i (lam I - A_i) x - rho S_i x / (||S_i x|| + eps)]."""
    K, S, lam = np.asarray(d["K"]), np.asarray(d["S"]), float(d["lam"])
    SB1 = S @ B1

    def rho(x):
        return (1 + MARGIN) * np.max(np.linalg.norm(SB1 @ g(x), axis=-1)) + ETA

    def law(t, x, aux, h):
        if kind == "pdc":
            return np.einsum("r,rmn,n->m", h, K, x)
        if kind == "smc":
            u = np.zeros(S.shape[1])
            for i in range(len(h)):
                s_i = S[i] @ x
                u += h[i] * np.linalg.solve(SB1[i], S[i] @ (lam * np.eye(len(x)) - A[i]) @ x
                                            - rho(x) * s_i / (np.linalg.norm(s_i) + EPS))
            return u
        r, dr, ddr = 0.3 * np.sin(0.5 * t), 0.15 * np.cos(0.5 * t), -0.075 * np.sin(0.5 * t)
        xd = np.array([r, dr, aux[0], aux[1]])
        e = x - xd
        sig_i = S @ e
        W = np.linalg.inv(SB1)
        tau = np.einsum("r,rmn,n->m", h, K, e) - rho(x) * np.einsum(
            "r,rmk,rk->m", h, W, sig_i / (np.linalg.norm(sig_i, axis=-1, keepdims=True) + EPS))
        Ax = np.einsum("r,rij->ij", h, A)
        Bx = np.einsum("r,rij->ij", h, B1)[1, 0]
        return tau - (Ax[1] @ xd - ddr) / Bx, Ax[[2, 3]] @ xd

    return law


def law_parts(kind) -> dict:
    """The parts of the laws np_law writes out (boundary layer EPS, rho with MARGIN, ETA)."""
    if kind == "pdc":
        return {}
    return {"switch": BoundaryLayer(EPS), "gain": LemmaOneGain(margin=MARGIN, floor=ETA)}


CASES = [("mass-spring", "pdc"), ("mass-spring", "smc"), ("mass-spring", "tracking"),
         ("half-car", "pdc"), ("half-car", "smc")]


@pytest.mark.parametrize("example,kind", CASES)
def test_matches_solve_ivp(example, kind, ms_placement, hc_placement):
    if example == "mass-spring":
        plant, d, t1 = MassSpring(), ms_placement, 4.0
    else:
        plant, d, t1 = HalfCar(), hc_placement, 1.0
    m = plant.ts_model()
    B1, A = np.asarray(m.B1), np.asarray(m.A)
    x0 = np.asarray(plant.initial_state())
    ts = np.linspace(0.0, t1, 21)
    law = make_law(kind, d, **law_parts(kind))
    res = simulate(plant, law, make_config(t1, ts=ts, rtol=1e-10, atol=1e-12, max_steps=200000))
    assert res.status_names() == "ok" and bool(res.status == Status.ok)
    if example == "mass-spring":
        nl = np_law(kind, d, B1, lambda x: np.array([0.1 * x[0]]), A)

        def f(t, y):
            x = y[:4]
            h = ms_h(x)
            if kind == "tracking":
                u, daux = nl(t, x, y[4:], h)
                return np.concatenate([ms_rhs(x, u), daux])
            return ms_rhs(x, nl(t, x, None, h))

        y0 = np.concatenate([x0, x0[2:]]) if kind == "tracking" else x0
    else:
        nl = np_law(kind, d, B1, lambda x: np.array([0.5 * x[0], 0.5 * x[0]]), A)
        h = hc_h()

        def f(t, y):
            return hc_rhs(t, y, nl(t, y, None, h))

        y0 = x0
    ref = solve_ivp(f, (0.0, t1), y0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=ts)
    assert ref.success
    xr = ref.y[: len(x0)].T
    scale = np.max(np.abs(xr), axis=0)
    np.testing.assert_allclose(np.asarray(res.x), xr, rtol=0, atol=1e-7 * np.max(scale) + 1e-12)
    assert not bool(res.left_region)


def test_jit_equals_eager_and_vmap_shapes(ms_placement, hc_placement):
    plant = HalfCar()
    law = make_law("smc", hc_placement)
    # 0.2 s (about 40 adaptive steps): op-by-op dispatch makes the eager solve the slow part
    cfg = make_config(0.2, n_save=6)
    eager = rollout(plant, law, cfg)
    jitted = jax.jit(rollout)(plant, law, cfg)
    # eq. (24)'s per-rule inverses and sums are reassociated by XLA's fusion under jit: the
    # adaptive solve carries that rounding to ~1e-11 relative (measured 8.8e-12)
    np.testing.assert_allclose(np.asarray(eager.x), np.asarray(jitted.x), rtol=1e-10, atol=1e-14)
    pb = as_batch(HalfCar(ms=jnp.array([630.0, 690.0, 750.0])))
    res = simulate(pb, law, cfg)
    assert res.x.shape == (3, 6, 8) and res.u.shape == (3, 6, 2) and res.z.shape == (3, 6, 8)
    assert res.h.shape == (3, 6, 8) and res.status_code.shape == (3,)
    np.testing.assert_allclose(np.asarray(res.x[1]), np.asarray(eager.x), rtol=1e-9, atol=1e-12)
    # a stack of designs (lambda sweep) with one plant, and batched initial states
    stack = make_law("smc", [hc_placement, hc_placement])
    assert simulate(HalfCar(), stack, make_config(0.2, n_save=3)).x.shape == (2, 3, 8)
    x0 = np.zeros((4, 8))
    x0[:, 4] = np.linspace(0, 0.1, 4)
    assert simulate(HalfCar(), law, make_config(0.2, n_save=3), x0=x0).x.shape == (4, 3, 8)
    with pytest.raises(ValueError, match="batch"):
        simulate(pb, stack, make_config(0.2, n_save=3))
    with pytest.raises(ValueError, match="x0"):
        simulate(HalfCar(), law, make_config(0.2), x0=np.zeros(3))
    with pytest.raises(ValueError, match="t1"):
        simulate(HalfCar(), law, make_config(-1.0))
    d = res.to_dict()
    assert len(d["status"]) == 3 and d["status"][0] == "ok"


def test_blow_up_is_flagged_others_intact(ms_placement):
    plant = MassSpring()
    bad = dict(ms_placement, K=-20.0 * np.asarray(ms_placement["K"]))
    # the blended mixing applies K itself (eq. (24) reads the gains only through S and lambda)
    stack = make_law("smc", [ms_placement, bad, ms_placement], mixing=Blended())
    res = simulate(plant, stack, make_config(5.0, n_save=11, x_max=1e3))
    assert res.status_names() == ["ok", "diverged", "ok"]
    assert np.asarray(res.status == Status.diverged).tolist() == [False, True, False] and res.ok.tolist() == [True, False, True]
    single = simulate(plant, make_law("smc", ms_placement, mixing=Blended()), make_config(5.0, n_save=11, x_max=1e3))
    np.testing.assert_allclose(np.asarray(res.x[0]), np.asarray(single.x), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.asarray(res.x[2]), np.asarray(single.x), rtol=1e-9, atol=1e-12)
    assert not np.all(np.isfinite(np.asarray(res.x[1])))
    assert res.to_dict()["x"][1][-1][0] in ("inf", "-inf", "nan")  # the one JSON encoding of non-finite


def test_left_region_flag():
    """Starting INSIDE the sector region, a case that leaves it mid-run (and comes back) is
    flagged, one that stays inside is not, per case in one batch; in_region at every saved
    time is |X1| <= X1_bound and |X3| <= X3_bound recomputed from the saved states."""
    from tsfm_jax.baselines import passive_law

    plant = MassSpring(X1_bound=0.15, X3_bound=0.05)
    x0 = np.array([[0.1, 0.3, 0.0, 0.0],     # X1 overshoots 0.15 at t ~ 0.2 s, back by t ~ 2.2 s
                   [0.0, 0.0, 0.04, 0.2],    # X3 leaves |X3| <= 0.05
                   [0.01, 0.0, 0.0, 0.0]])    # stays inside
    res = simulate(plant, passive_law(plant), make_config(4.0, n_save=41), x0=x0)
    x = np.asarray(res.x)
    inside = (np.abs(x[..., 0]) <= 0.15) & (np.abs(x[..., 2]) <= 0.05)
    np.testing.assert_array_equal(np.asarray(res.in_region), inside)
    assert inside[:, 0].all()
    assert not inside[0].all() and inside[0, -1] and not inside[1].all() and inside[2].all()
    np.testing.assert_array_equal(np.asarray(res.left_region), [True, True, False])


def test_lemma1_finite_time_reaching(ms_placement):
    """Exact unit-vector switch, fixed small step: sigma reaches a small neighbourhood of 0
    in finite time and stays there (Lemma 1 with eta > 0)."""
    import diffrax

    plant = MassSpring()
    law = make_law("smc", ms_placement, switch=ExactSwitch(), gain=LemmaOneGain(floor=0.2))
    res = simulate(plant, law, make_config(3.0, n_save=301, controller=diffrax.ConstantStepSize(), dt0=1e-4,
                                       max_steps=40000))
    assert res.status_names() == "ok" and bool(res.status == Status.ok)
    sn = np.linalg.norm(np.asarray(res.sigma), axis=-1)
    tol = 5e-3
    m = metrics(res, plant, sigma_tol=tol)
    t_reach = float(m["reaching_time"])
    assert sn[0] > 20 * tol
    assert np.isfinite(t_reach) and t_reach < 2.0
    assert np.all(sn[np.asarray(res.t) >= t_reach] < tol)


def test_example1_tracking_error_converges(ms_placement):
    plant = MassSpring()
    res = simulate(plant, make_law("tracking", ms_placement), make_config(15.0, n_save=151))
    assert bool(res.ok) and not bool(res.left_region)
    e = np.linalg.norm(np.asarray(res.x - res.x_d), axis=-1)
    assert e[0] > 0.1
    assert np.max(e[-30:]) < 5e-3  # the mismatched w (0 <= X1 <= 0.1) keeps it from 0
    m = metrics(res, plant)
    assert float(m["final_error"]) < 5e-3 and float(m["ise_X1"]) > 0


# ---- simulate(plant, law, config): the one spelling ------------------------------------------
def test_simulate_takes_a_sim_config_and_no_make_config_keywords(ms_placement):
    """The SimConfig is required and checked before any JIT; the keywords of make_config are
    not keywords of simulate."""
    law = make_law("smc", ms_placement)
    with pytest.raises(ValueError, match="config: expected a SimConfig"):
        simulate(MassSpring(), law, {"t1": 0.5})
    with pytest.raises(TypeError):
        simulate(MassSpring(), law)  # no config
    for kw in ({"t1": 0.5}, {"rtol": 1e-7}, {"horizon": 1.0}):
        with pytest.raises(TypeError, match="unexpected keyword"):
            simulate(MassSpring(), law, make_config(0.5), **kw)


def test_a_rollout_traced_again_reuses_diffrax_s_traced_solve(monkeypatch):
    """The vector field handed to diffrax is one module-level function (closed_loop._term_rhs),
    so diffeqsolve's own jit finds its trace again when a rollout of the same structure is
    traced for another batch size (or another outer program): the closed loop's right-hand
    side is not traced again. With a fresh lambda per rollout every outer trace re-traced
    the whole adaptive solve (half-car, 2 CPU cores: a re-trace of the vmapped rollout took
    0.64-0.74 s instead of 1.29-1.45 s, unbatched 0.09-0.14 s instead of 0.58-1.06 s)."""
    import tsfm_jax.sim.closed_loop as cl

    plant = MassSpring(w_amplitude=0.0)
    law = make_law("smc", placement_design(plant.ts_model(), -10.0))
    cfg = make_config(0.37, n_save=7)
    calls = []
    real = cl._rhs
    monkeypatch.setattr(cl, "_rhs", lambda t, y, args: calls.append(1) or real(t, y, args))

    def trace(B):
        n = len(calls)
        jax.jit(jax.vmap(lambda x: cl.rollout(plant, law, cfg, x).x)).trace(jnp.full((B, 4), 0.01))
        return len(calls) - n

    trace(2)
    assert trace(3) == 0 and trace(5) == 0
    # the reused trace computes the same closed loop: one case of a batch equals it alone
    x0 = jnp.asarray([[0.02, -0.01, 0.0, 0.01], [0.01, 0.0, 0.0, 0.0]])
    both = jax.vmap(lambda x: cl.rollout(plant, law, cfg, x).x)(x0)
    one = cl.rollout(plant, law, cfg, x0[0]).x
    np.testing.assert_allclose(np.asarray(both[0]), np.asarray(one), rtol=1e-12, atol=1e-15)
