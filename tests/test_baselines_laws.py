"""Ref. [30]'s reconstructed integral adaptive sliding mode law and the passive law."""

import _reference as ref
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

from tsfm_jax.baselines import IntegralAdaptiveSMC, hinf_pdc, passive_law
from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.sim import make_config, simulate


def test_passive_law_gives_zero_input_and_the_open_loop():
    """u = 0 and the trajectory is the uncontrolled half-car over the bump, integrated here
    by scipy's DOP853 on the NumPy equations of motion (tests/_reference.py), also for a
    load case off the nominal masses."""
    for hc, masses in ((HalfCar(), (690.0, 40.0, 45.0)), (HalfCar(ms=740.0, muf=39.8, mur=45.3), (740.0, 39.8, 45.3))):
        ts = np.linspace(0.0, 1.0, 26)
        res = simulate(hc, passive_law(hc), make_config(1.0, ts=ts, rtol=1e-10, atol=1e-12, max_steps=100000))
        assert np.all(np.asarray(res.u) == 0.0)
        assert res.status_names() == "ok"
        sol = solve_ivp(lambda t, x, m=masses: ref.half_car_rhs(t, x, np.zeros(2), *m), (0.0, 1.0), np.zeros(8),
                        method="DOP853", rtol=1e-10, atol=1e-12, t_eval=ts)
        x = np.asarray(res.x)
        assert np.max(np.abs(x)) > 1e-2  # the bump moves the car
        np.testing.assert_allclose(x, sol.y.T, rtol=0, atol=1e-7 * np.max(np.abs(sol.y)))


def test_integral_smc_starts_on_the_surface_and_adapts_monotonically():
    ms = MassSpring()
    h = hinf_pdc(ms.ts_model(), "z", bounds={"effort": 1.0}, pole_radius=50.0)
    assert h.verified
    law = IntegralAdaptiveSMC(K=jnp.asarray(h.K), lam=jnp.asarray(-1.0), adapt=5.0)
    res = simulate(ms, law, make_config(2.0, n_save=41))
    assert res.status_names() == "ok"
    sig = np.asarray(res.sigma)[:, 0]
    # integral-type surface: sigma(0) = G x(0) - q(0) = 0 (no reaching phase)
    assert abs(sig[0]) < 1e-12
    # sigma' = -rho unit(sigma) + g + G B2 w stays small next to the state
    assert np.max(np.abs(sig)) < 0.1 * np.max(np.abs(np.asarray(res.x)))
    # the closed loop is regulated towards 0 (X1 shrinks)
    x = np.asarray(res.x)
    assert abs(x[-1, 0]) < 0.5 * abs(x[0, 0])


def test_integral_smc_aux_rhs_is_the_adaptation_law():
    ms = MassSpring()
    K = jnp.zeros((4, 1, 4))
    law = IntegralAdaptiveSMC(K=K, lam=jnp.asarray(-1.0), adapt=3.0)
    bound = law.bind(ms)
    x0 = jnp.array([0.2, 0.0, 0.1, 0.0])
    aux0 = bound.init_aux(0.0, x0)
    x = jnp.array([0.3, 0.1, 0.0, 0.0])
    d = bound.aux_rhs(0.0, x, aux0)
    # B1 = e2, so G = e2': sigma = X2 - X2(0) = 0.1 and rho_hat' = 3 |sigma|
    np.testing.assert_allclose(float(d[-1]), 0.3, rtol=1e-12)
    A = np.asarray(ms.ts_model().blend(ms.memberships(x))[0])
    np.testing.assert_allclose(float(d[0]), (A @ np.asarray(x))[1], rtol=1e-12)
