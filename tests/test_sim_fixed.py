"""The fixed-step RK4 training integrator (make_config(steps=N), sim/fixed.py): equal to a
NumPy RK4 on the independent right-hand side, fourth order against a tight adaptive
solve, gradients equal to finite differences, divergence flagged per case, and bad
configurations refused with the argument named."""

import _reference as ref
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_sim_closed_loop import law_parts, np_law

from tsfm_jax.control import Blended, BoundaryLayer, LemmaOneGain, make_law
from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.sim import make_config, rollout, simulate


def numpy_rk4(f, y0, t1, steps, every):
    h, y, out = t1 / steps, np.array(y0, dtype=float), [np.array(y0, dtype=float)]
    for i in range(steps):
        t = i * h
        k1 = f(t, y)
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (i + 1) % every == 0:
            out.append(y.copy())
    return np.stack(out)


def test_equals_numpy_rk4_on_the_half_car(hc_placement):
    plant = HalfCar()
    B1, A = np.asarray(plant.ts_model().B1), np.asarray(plant.ts_model().A)
    law = make_law("smc", hc_placement, **law_parts("smc"))
    res = simulate(plant, law, make_config(1.0, n_save=21, steps=200))
    assert res.status_names() == "ok" and int(res.n_steps) == 200
    nl = np_law("smc", hc_placement, B1, lambda x: np.array([0.5 * x[0], 0.5 * x[0]]), A)
    h = ref.half_car_h()
    want = numpy_rk4(lambda t, y: ref.half_car_rhs(t, y, nl(t, y, None, h)), np.zeros(8), 1.0, 200, 10)
    np.testing.assert_allclose(np.asarray(res.t), np.linspace(0, 1, 21), rtol=0, atol=1e-15)
    scale = np.max(np.abs(want))
    assert scale > 1e-3
    np.testing.assert_allclose(np.asarray(res.x), want, rtol=0, atol=1e-11 * scale)


def test_fourth_order_against_a_tight_adaptive_solve(ms_placement):
    plant = MassSpring(w_amplitude=0.0)  # smooth right-hand side (no disturbance switch)
    law = make_law("pdc", ms_placement)
    tight = simulate(plant, law, make_config(2.0, n_save=11, rtol=1e-12, atol=1e-14, max_steps=100000))
    errs = [float(np.max(np.abs(np.asarray(simulate(plant, law, make_config(2.0, n_save=11, steps=n)).x)
                                - np.asarray(tight.x)))) for n in (200, 400)]
    assert errs[1] < errs[0] < 1e-3
    assert 12.0 < errs[0] / errs[1] < 20.0  # 2^4 = 16


def test_gradient_matches_finite_differences(ms_placement):
    plant = MassSpring(w_amplitude=0.0)
    # the blended mixing applies K itself (eq. (24) reads the gains only through S and lambda)
    law = make_law("smc", ms_placement, switch=BoundaryLayer(0.05), gain=LemmaOneGain(floor=0.05), mixing=Blended())
    cfg = make_config(1.0, n_save=11, steps=100)
    x0 = jnp.array([0.2, 0.0, 0.1, 0.0])

    def cost(K):
        res = rollout(plant, law.__class__(**{**law.__dict__, "K": K}), cfg, x0)
        return jnp.mean(res.x[:, 0] ** 2) + 1e-3 * jnp.mean(res.u ** 2)

    g = jax.jit(jax.grad(cost))(law.K)
    v = jnp.asarray(np.random.default_rng(0).standard_normal(law.K.shape)) * jnp.abs(law.K)
    step = 1e-6
    fd = (float(cost(law.K + step * v)) - float(cost(law.K - step * v))) / (2 * step)
    ad = float(jnp.vdot(g, v))
    assert abs(fd) > 1e-8
    assert abs(ad - fd) <= 1e-6 * abs(fd)


def test_a_blown_up_case_is_flagged_the_others_intact(ms_placement):
    bad = dict(ms_placement, K=-20.0 * np.asarray(ms_placement["K"]))
    stack = make_law("smc", [ms_placement, bad, ms_placement], mixing=Blended())  # K applied as such
    res = simulate(MassSpring(), stack, make_config(5.0, n_save=11, x_max=1e3, steps=1000))
    assert res.status_names() == ["ok", "diverged", "ok"]
    one = simulate(MassSpring(), make_law("smc", ms_placement, mixing=Blended()), make_config(5.0, n_save=11, steps=1000))
    np.testing.assert_allclose(np.asarray(res.x[2]), np.asarray(one.x), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("kw,match", [
    (dict(steps=0), "steps: must be a whole number"),
    (dict(steps=2.5), "steps: must be a whole number"),
    (dict(steps=101), "n_save - 1 = 10 dividing steps = 101"),
    (dict(steps=100, ts=np.array([0.0, 0.3, 1.0])), "equally spaced"),
    (dict(steps=100, ts=np.linspace(0.0, 0.5, 11)), "equally spaced"),
    (dict(steps=100, dt0=0.01), "takes no dt0"),
    (dict(steps=100, adjoint=object()), "takes no adjoint"),
])
def test_bad_fixed_step_configurations_are_refused(kw, match):
    kw = {"n_save": 11, **kw}
    with pytest.raises(ValueError, match=match):
        make_config(1.0, **kw)
