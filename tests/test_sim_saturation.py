"""Actuator limits in the loop (issue 17 item 4): u_applied = clip(u, lo, hi) inside the
vector field, the per-case peaks / saturated fraction / flag, against an independent NumPy
RK4 loop; vmap / jit consistency, gradients, the opt-out bit for bit, each bad input."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.control import PDC, make_law, placement_design
from tsfm_jax.fuzzy import TSModel
from tsfm_jax.plants import AbstractPlant, InvertedPendulum, checked_actuator_limits
from tsfm_jax.sim import batch_rollout, make_config, metrics, rollout, simulate, sweep

A = np.array([[0.0, 1.0], [-1.0, -0.5]])
K = np.array([[-5.0, 0.0], [0.0, -5.0]])  # u = K x: both inputs saturate early on
LO, HI = np.array([-2.0, -np.inf]), np.array([2.0, 1.0])  # input 1 is limited above only
X0 = np.array([[1.0, -0.5], [0.1, 0.05], [-2.0, 1.5], [0.05, 0.0]])  # cases 1 and 3 stay inside the limits


class Lin2(AbstractPlant):
    """x' = A x + u (two inputs), z = (x, u); a linear one-rule plant with actuator limits."""

    lo: tuple = eqx.field(static=True, default=tuple(map(float, LO)))
    hi: tuple = eqx.field(static=True, default=tuple(map(float, HI)))
    limited: bool = eqx.field(static=True, default=True)

    def vector_field(self, t, x, u):
        return jnp.asarray(A) @ x + u

    def disturbance(self, t, x):
        return jnp.zeros(1)

    def actuator_term(self, x):
        return jnp.zeros(2)

    def outputs(self, x, u):
        return jnp.concatenate([x, u])

    def initial_state(self):
        return jnp.array([1.0, -0.5])

    def ts_model(self):
        return TSModel(A=jnp.asarray(A)[None], B1=jnp.eye(2)[None], B2=jnp.zeros((1, 2, 1)),
                       C=jnp.vstack([jnp.eye(2), jnp.zeros((2, 2))])[None],
                       D=jnp.vstack([jnp.zeros((2, 2)), jnp.eye(2)])[None])

    def memberships(self, x=None):
        return jnp.ones(1)

    def in_region(self, x=None):
        return jnp.asarray(True)

    def actuator_limits(self):
        return (np.array(self.lo), np.array(self.hi)) if self.limited else None


LAW = PDC(K=jnp.asarray(K)[None], lam=jnp.asarray(-1.0))
T1, N_SAVE, STEPS = 2.0, 201, 2000


def numpy_loop(x0, lo=LO, hi=HI, saturate=True, steps=STEPS, n_save=N_SAVE, t1=T1):
    """Classical RK4 in NumPy of x' = A x + clip(K x, lo, hi), saved every steps/(n_save-1)
    steps, and the metrics written out: peaks per input, the 0/1 limit indicator of the
    command and its trapezoid-rule fraction of the horizon."""
    def f(x):
        u = K @ x
        return A @ x + (np.clip(u, lo, hi) if saturate else u)

    h, every = t1 / steps, steps // (n_save - 1)
    x = np.asarray(x0, dtype=float)
    xs = [x]
    for k in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (k + 1) % every == 0:
            xs.append(x)
    xs = np.array(xs)
    t = np.linspace(0.0, t1, n_save)
    u = xs @ K.T
    ua = np.clip(u, lo, hi) if saturate else u
    hit = np.zeros(len(t), bool)
    for i in range(2):
        if np.isfinite(hi[i]):
            hit |= u[:, i] >= hi[i]
        if np.isfinite(lo[i]):
            hit |= u[:, i] <= lo[i]
    ind = hit.astype(float)
    frac = float(np.sum(0.5 * (ind[1:] + ind[:-1]) * np.diff(t)) / (t[-1] - t[0]))
    return {"x": xs, "u": u, "u_applied": ua, "at_limit": hit, "peak_cmd": np.abs(u).max(0),
            "peak_app": np.abs(ua).max(0), "fraction": frac}


FIXED = make_config(T1, n_save=N_SAVE, steps=STEPS)


def test_metrics_match_a_numpy_rk4_loop():
    plant = Lin2()
    res = simulate(plant, LAW, FIXED)
    m = metrics(res, plant)
    ref = numpy_loop(np.asarray(plant.initial_state()))
    np.testing.assert_allclose(np.asarray(res.x), ref["x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(res.u), ref["u"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(np.asarray(res.u_applied), ref["u_applied"], rtol=0, atol=1e-11)
    np.testing.assert_array_equal(np.asarray(res.at_limit), ref["at_limit"])
    np.testing.assert_allclose(np.asarray(res.z), np.hstack([ref["x"], ref["u_applied"]]), atol=1e-11)
    np.testing.assert_allclose(np.asarray(m["u_peak_commanded"]), ref["peak_cmd"], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(m["u_peak_applied"]), ref["peak_app"], rtol=1e-12)
    assert float(m["saturated_fraction"]) == pytest.approx(ref["fraction"], abs=1e-14)
    # the case saturates (both inputs hit a limit at t = 0) but is not a failure
    assert 0.05 < ref["fraction"] < 0.95 and bool(res.saturated) and res.status_names() == "ok"
    assert ref["peak_app"][0] == 2.0 and ref["peak_cmd"][0] == 5.0
    # the saturated loop differs from the unsaturated one (the limits act)
    free = numpy_loop(np.asarray(plant.initial_state()), saturate=False)
    assert np.max(np.abs(free["x"] - ref["x"])) > 1e-2


def test_adaptive_solver_matches_a_fine_numpy_loop():
    plant = Lin2()
    res = simulate(plant, LAW, make_config(T1, n_save=N_SAVE, rtol=1e-10, atol=1e-12, max_steps=100_000))
    ref = numpy_loop(np.asarray(plant.initial_state()), steps=20_000)
    np.testing.assert_allclose(np.asarray(res.x), ref["x"], rtol=0, atol=1e-8)
    m = metrics(res, plant)
    np.testing.assert_allclose(np.asarray(m["u_peak_applied"]), ref["peak_app"], atol=1e-7)
    # an indicator may flip at a crossing saved point: at most one grid interval apart
    assert abs(float(m["saturated_fraction"]) - ref["fraction"]) <= 1.0 / (N_SAVE - 1) + 1e-12


def test_no_limits_and_no_saturation():
    plant = Lin2(limited=False)
    res = simulate(plant, LAW, FIXED)
    m = metrics(res, plant)
    ref = numpy_loop(np.asarray(plant.initial_state()), saturate=False)
    np.testing.assert_allclose(np.asarray(res.x), ref["x"], atol=1e-12)
    assert float(m["saturated_fraction"]) == 0.0 and not bool(res.saturated)
    np.testing.assert_array_equal(np.asarray(m["u_peak_applied"]), np.asarray(m["u_peak_commanded"]))
    # limits declared, saturation off: the loop is the free one, the limits are still reported against
    res_off = simulate(Lin2(), LAW, make_config(T1, n_save=N_SAVE, steps=STEPS, saturate=False))
    m_off = metrics(res_off, Lin2())
    np.testing.assert_array_equal(np.asarray(res_off.x), np.asarray(res.x))
    np.testing.assert_array_equal(np.asarray(res_off.u_applied), np.asarray(res_off.u))
    assert bool(res_off.saturated)
    hit = np.zeros(N_SAVE, bool)
    hit |= (ref["u"][:, 0] >= 2.0) | (ref["u"][:, 0] <= -2.0) | (ref["u"][:, 1] >= 1.0)
    np.testing.assert_array_equal(np.asarray(res_off.at_limit), hit)
    assert float(m_off["saturated_fraction"]) > 0


def test_vmap_and_jit_agree_with_single_rollouts():
    plant = Lin2()
    x0 = jnp.array([[1.0, -0.5], [0.1, 0.05], [-2.0, 1.5]])  # the middle case never saturates
    batch = simulate(plant, LAW, FIXED, x0=x0)
    jitted = eqx.filter_jit(rollout)
    for i in range(3):
        singles = [jitted(plant, LAW, FIXED, x0[i])] + ([rollout(plant, LAW, FIXED, x0[i])] if i == 0 else [])
        ref = numpy_loop(np.asarray(x0[i]))
        for r in singles:
            np.testing.assert_allclose(np.asarray(batch.x[i]), np.asarray(r.x), rtol=0, atol=1e-13)
            np.testing.assert_array_equal(np.asarray(batch.at_limit[i]), np.asarray(r.at_limit))
        assert bool(batch.saturated[i]) == bool(ref["at_limit"].any())
    assert [bool(s) for s in batch.saturated] == [True, False, True]
    mb = metrics(batch, plant)
    assert mb["u_peak_commanded"].shape == (3, 2) and mb["saturated_fraction"].shape == (3,)
    assert float(mb["saturated_fraction"][1]) == 0.0


def _loss(k, plant, cfg, x0):
    law = PDC(K=jnp.asarray(K)[None] * k, lam=jnp.asarray(-1.0))
    return jnp.sum(batch_rollout(plant, law, cfg, x0).x ** 2)


def test_grad_is_finite_and_right_where_unsaturated():
    x0 = jnp.array([1.0, -0.5])
    k = jnp.asarray(1.0)
    cfg = make_config(T1, n_save=41, steps=400)
    # limits wide enough never to be reached: the same gradient as without limits
    wide = Lin2(lo=(-100.0, -100.0), hi=(100.0, 100.0))
    g_wide = jax.grad(_loss)(k, wide, cfg, x0)
    g_free = jax.grad(_loss)(k, Lin2(limited=False), cfg, x0)
    assert float(g_wide) == float(g_free) and np.isfinite(float(g_free))
    # active limits: finite, and the central difference of the piecewise-smooth loss agrees
    g_sat = float(jax.grad(_loss)(k, Lin2(), cfg, x0))
    h = 1e-5
    fd = (float(_loss(k + h, Lin2(), cfg, x0)) - float(_loss(k - h, Lin2(), cfg, x0))) / (2 * h)
    assert np.isfinite(g_sat) and g_sat == pytest.approx(fd, rel=1e-4)
    assert abs(g_sat - float(g_free)) > 1e-3 * abs(float(g_free))  # the clip changes the gradient


FIELDS = ("t", "x", "u", "sigma", "z", "x_d", "h", "in_region", "left_region", "n_steps")


@pytest.mark.parametrize("kw", [{"rtol": 1e-8, "atol": 1e-10}, {"steps": 2000}], ids=["diffrax", "rk4"])
def test_opt_out_is_the_loop_without_limits_bit_for_bit(kw):
    x0 = jnp.asarray(X0[:3])
    free = simulate(Lin2(limited=False), LAW, make_config(T1, n_save=21, **kw), x0=x0)
    off = simulate(Lin2(), LAW, make_config(T1, n_save=21, saturate=False, **kw), x0=x0)
    for name in FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(off, name)), np.asarray(getattr(free, name)), name)
    np.testing.assert_array_equal(np.asarray(off.u_applied), np.asarray(free.u))
    assert not np.any(np.asarray(free.saturated)) and np.asarray(off.saturated).tolist() == [True, False, True]


@pytest.fixture(scope="module")
def pend_law():
    return make_law("smc", placement_design(InvertedPendulum().ts_model(), -4.0))


@pytest.mark.slow
def test_opt_out_is_the_unlimited_loop_bit_for_bit(pend_law):
    """A pendulum with a force limit and saturate=False, and a pendulum with no limit, give
    exactly the results of the loop without limits (the same fields, bit for bit); with the
    limit applied the trajectory changes."""
    cfg = make_config(3.0, n_save=61)
    base = simulate(InvertedPendulum(), pend_law, cfg)
    off = simulate(InvertedPendulum(force_limit=30.0), pend_law, make_config(3.0, n_save=61, saturate=False))
    for name in FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(off, name)), np.asarray(getattr(base, name)), name)
    np.testing.assert_array_equal(np.asarray(off.u_applied), np.asarray(base.u))
    assert not bool(base.saturated) and bool(off.saturated)  # the command exceeds 30 N
    on = simulate(InvertedPendulum(force_limit=30.0), pend_law, cfg)
    assert float(jnp.max(jnp.abs(on.u_applied))) == 30.0 and float(jnp.max(jnp.abs(on.u))) > 30.0
    assert float(jnp.max(jnp.abs(on.x - base.x))) > 1e-3 and on.status_names() == "ok"


def test_sweep_reports_the_flag_and_the_fraction():
    r = sweep(Lin2(), LAW, FIXED, x0=jnp.asarray(X0), chunk=3, progress=False)  # two chunks, one padded
    refs = [numpy_loop(x0) for x0 in X0]
    assert r.saturated.tolist() == [bool(f["at_limit"].any()) for f in refs] == [True, False, True, False]
    np.testing.assert_allclose(r.metrics["saturated_fraction"], [f["fraction"] for f in refs], atol=1e-14)
    np.testing.assert_allclose(r.metrics["u_peak_commanded"], [f["peak_cmd"] for f in refs], rtol=1e-12)
    np.testing.assert_allclose(r.metrics["u_peak_applied"], [f["peak_app"] for f in refs], rtol=1e-12)
    assert r.status.tolist() == [0] * 4  # saturation is not a failure


# ---- bad input: one line, before any JIT ---------------------------------------------------------
@pytest.mark.parametrize("lo,hi,msg", [
    ((1.0, -5.0), (1.0, 5.0), r"Lin2: actuator_limits\(\): input 0: lo = 1 >= hi = 1; need lo < hi"),
    ((np.nan, -5.0), (1.0, 5.0), r"lo\[0\] is NaN"),
    ((-1.0, -5.0), (1.0, np.nan), r"hi\[1\] is NaN"),
    ((-1.0,), (1.0, 5.0), r"lo has 1 entries and hi 2"),
    ((np.inf, -5.0), (np.inf, 5.0), r"input 0: lo = inf >= hi = inf"),
])
def test_bad_limits_refused_when_the_plant_is_built(lo, hi, msg):
    with pytest.raises(ValueError, match=msg):
        Lin2(lo=lo, hi=hi)


def test_wrong_number_of_limits_refused_before_the_simulation():
    plant = Lin2(lo=(-1.0,), hi=(1.0,))  # consistent, but the plant has 2 inputs
    for run in (lambda: simulate(plant, LAW, FIXED),
                lambda: sweep(plant, LAW, FIXED, x0=jnp.ones((2, 2)), progress=False)):
        with pytest.raises(ValueError, match=r"Lin2: actuator_limits\(\): 1 limit pair\(s\), but the plant has "
                                             r"m = 2 input\(s\)"):
            run()
    assert checked_actuator_limits(Lin2(limited=False), 2) is None
    lo, hi = checked_actuator_limits(Lin2(), 2)
    np.testing.assert_array_equal(lo, LO) and np.testing.assert_array_equal(hi, HI)


class NotAPair(Lin2):
    def actuator_limits(self):
        return np.array([1.0, 2.0])


def test_other_bad_forms():
    with pytest.raises(ValueError, match=r"NotAPair: actuator_limits\(\): must return None or a pair"):
        NotAPair()
    with pytest.raises(ValueError, match="force_limit must be > 0"):
        InvertedPendulum(force_limit=0.0)
    with pytest.raises(ValueError, match="force_limit must be > 0"):
        InvertedPendulum(force_limit=float("nan"))
    with pytest.raises(ValueError, match="saturate: must be True or False"):
        make_config(1.0, saturate="no")
    assert InvertedPendulum().actuator_limits() is None


# ---- the command line ------------------------------------------------------------------------------
def test_cli_simulate_and_sweep_report_saturation(tmp_path):
    """`simulate` / `sweep` on this file's Lin2 (PLANT module:Class; tests/ is on sys.path)."""
    from tsfm_jax.cli import main

    dfile = tmp_path / "design.json"
    dfile.write_text(json.dumps({"K": K[None].tolist(), "lam": -1.0}))
    common = ["test_sim_saturation:Lin2", "--design", str(dfile), "--law", "pdc", "--horizon", "2",
              "--n-save", "21", "--quiet"]
    assert main(["simulate", *common, "--out", str(tmp_path / "on.json")]) == 0
    assert main(["simulate", *common, "--no-saturation", "--out", str(tmp_path / "off.json")]) == 0
    on, off = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("on", "off"))
    assert on["saturation"] == {"limits": {"lo": [-2.0, "-inf"], "hi": [2.0, 1.0]}, "applied": True}
    assert off["saturation"]["applied"] is False and on["saturated"] == off["saturated"] == [True]
    assert on["saturated_cases"] == 1
    assert on["metrics"][0]["u_peak_applied"] == pytest.approx([2.0, 1.0])  # u = K x0 = (-5, 2.5), clipped
    assert off["metrics"][0]["u_peak_applied"] == pytest.approx([5.0, 2.5])
    assert on["summary"]["saturated_fraction"]["max"] > 0
    with np.load(tmp_path / "on.npz") as f:
        assert f["u_applied"].shape == (1, 21, 2) and f["at_limit"].shape == (1, 21)
        np.testing.assert_allclose(f["u_applied"][0], np.clip(f["u"][0], LO, HI))
        assert f["saturated"].tolist() == [True]
    with np.load(tmp_path / "off.npz") as f:
        np.testing.assert_array_equal(f["u_applied"], f["u"])
    assert main(["sweep", *common, "--cases", "2", "--out", str(tmp_path / "sw.json")]) == 0
    sw = json.loads((tmp_path / "sw.json").read_text())
    assert sw["saturation"]["applied"] and sw["designs"][0]["saturated_cases"] == 2
    with np.load(tmp_path / "sw.npz") as f:
        assert f["d0_saturated"].tolist() == [True] * 2 and f["d0_saturated_fraction"].shape == (2,)


def test_heatmap_of_the_saturated_fraction_hatches_saturated_cells():
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from tsfm_jax.plot import sweep_heatmap
    from tsfm_jax.sim import SweepArrays

    a, b = np.meshgrid([1.0, 2.0, 3.0], [10.0, 20.0], indexing="ij")
    a, b = a.ravel(), b.ravel()
    frac = np.array([0.0, 0.1, 0.0, 0.4, 0.0, 0.25])
    summary = SweepArrays(metrics={"saturated_fraction": frac, "u_peak": 10 * frac + 1}, status=np.zeros(6, int),
                          saturated=frac > 0)
    fig = sweep_heatmap(summary, {"a": a, "b": b}, metric="saturated_fraction", x="a", y="b",
                        hatch_saturated=True)
    ax = fig.axes[0]
    mesh = ax.collections[0].get_array().reshape(2, 3)  # rows: b, columns: a
    np.testing.assert_allclose(mesh, frac.reshape(3, 2).T)
    hatched = [p for p in ax.patches if isinstance(p, Rectangle) and p.get_hatch()]
    assert len(hatched) == int(np.sum(frac > 0)) == 3
    centres = sorted((p.get_x() + p.get_width() / 2, p.get_y() + p.get_height() / 2) for p in hatched)
    assert centres == sorted((float(x), float(y)) for x, y, f in zip(a, b, frac, strict=True) if f > 0)
    assert "actuator limit" in fig.axes[-1].get_ylabel()
    plt.close(fig)
    with pytest.raises(ValueError, match="hatch_saturated: the sweep '' has no 'saturated' flags"):
        sweep_heatmap(SweepArrays(metrics=summary.metrics), {"a": a, "b": b}, metric="u_peak", x="a", y="b",
                      hatch_saturated=True)


def test_refine_passes_the_opt_out_to_its_rollouts(monkeypatch):
    """refine's fixed-step training config is built with the given SimConfig's saturate
    (stopped right after, before any rollout); refine's default simulation applies the
    limits."""
    import importlib
    from pathlib import Path

    from tsfm_jax.plants import MassSpring
    from tsfm_jax.refinement import Objective, Optimizer, default_simulation, refine
    from tsfm_jax.sim import make_config
    from tsfm_jax.synthesis import Design

    class Stop(Exception):
        pass

    api = importlib.import_module("tsfm_jax.refinement.api")  # (tsfm_jax.refinement is also the function's name)
    seen, real = [], api.make_config

    def spy(*args, **kw):
        seen.append(kw["saturate"])
        real(*args, **kw)
        raise Stop

    monkeypatch.setattr(api, "make_config", spy)
    d = Design.from_json(Path(__file__).parent / "data" / "design_v2_mass_spring.json")
    for flag in (False, True):
        seen.clear()
        with pytest.raises(Stop):
            refine(MassSpring(), d, optimizer=Optimizer.adam(steps=1), progress=False,
                   simulation=make_config(1.0, n_save=11, saturate=flag), objective=Objective(train_steps=100))
        assert seen == [flag]
    assert default_simulation(MassSpring()).saturate is True


def test_signal_info_gives_the_force_limit_to_the_time_plots():
    assert InvertedPendulum().signal_info("u") is None  # unchanged without a limit
    assert InvertedPendulum(force_limit=40.0).signal_info("u") == [("u cart force", 40.0)]
    assert Lin2().signal_info("u") == [("u1", 2.0), ("u2", None)]  # input 1 is not symmetric
