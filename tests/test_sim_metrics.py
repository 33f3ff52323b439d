"""Metric formulas (core/metrics.py, core/signals.py) against NumPy written from their definitions, on a
hand-made trajectory with an uneven time grid and on simulated half-car load cases; the
half-car outputs (accelerations, stroke, tire-load and force ratios) against the equations of
motion by hand."""

import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.control import make_law
from tsfm_jax.core import SimResult, Status
from tsfm_jax.plants import HalfCar, MassSpring, as_batch
from tsfm_jax.sim import make_config, metrics, simulate

G0 = 9.81


def _trapz(y, t):
    return float(sum(0.5 * (y[k + 1] + y[k]) * (t[k + 1] - t[k]) for k in range(len(t) - 1)))


def _result(t, x, u, z, sigma, x_d=None):
    T = len(t)
    x_d = np.zeros_like(x) if x_d is None else x_d
    return SimResult(t=jnp.asarray(t), x=jnp.asarray(x), u=jnp.asarray(u), sigma=jnp.asarray(sigma),
                     z=jnp.asarray(z), x_d=jnp.asarray(x_d), h=jnp.full((T, 8), 1 / 8),
                     in_region=jnp.ones(T, bool), status=Status.ok, left_region=jnp.asarray(False),
                     n_steps=jnp.asarray(10))


def test_generic_and_half_car_metrics_by_hand():
    t = np.array([0.5, 1.0, 2.0, 2.5, 3.5])  # uneven steps, t0 != 0: the trapezoid weights and T matter
    rng = np.random.default_rng(0)
    x, x_d = rng.normal(size=(5, 8)), rng.normal(size=(5, 8))
    u = np.array([[100.0, -50.0], [300.0, 20.0], [-2500.0, 10.0], [40.0, 1800.0], [0.0, 0.0]])
    z = 0.3 * rng.normal(size=(5, 8))  # |z| < 1.2 except the two entries set below
    assert np.max(np.abs(z)) < 1.2
    z[3, 4] = -1.7  # the largest tire-load magnitude is a negative one, at the front wheel
    z[1, 3] = 1.2   # the largest stroke ratio, at the rear
    sigma = np.array([[0.5, 0.0], [0.003, 0.004], [0.02, 0.0], [0.001, 0.0], [0.0, 0.002]])
    m = metrics(_result(t, x, u, z, sigma, x_d), HalfCar(), sigma_tol=0.01)
    e = x - x_d
    want = {
        "control_energy": _trapz((u**2).sum(1), t),
        "u_peak": 2500.0,
        "chattering": float(np.abs(np.diff(u, axis=0)).sum()),
        "tracking_ise": _trapz((e**2).sum(1), t),
        # ||sigma|| < 0.01 at t = 1.0 (0.005), not at 2.0 (0.02), then at 2.5 and 3.5: from 2.5 on
        "reaching_time": 2.5,
        "rms_heave": np.sqrt(_trapz(z[:, 0] ** 2, t) / 3.0),
        "rms_pitch": np.sqrt(_trapz(z[:, 1] ** 2, t) / 3.0),
        "peak_heave": np.max(np.abs(z[:, 0])),
        "peak_pitch": np.max(np.abs(z[:, 1])),
        "max_stroke_ratio": 1.2,
        "max_tire_load_ratio": 1.7,
        "max_force_ratio": 2500.0 / 2000.0,
    }
    for k, v in want.items():
        assert float(m[k]) == pytest.approx(v, rel=1e-12), k
    np.testing.assert_allclose(np.asarray(m["z_rms"]), [np.sqrt(_trapz(z[:, i] ** 2, t) / 3.0) for i in range(8)],
                               rtol=1e-12)
    # never below the tolerance for good: inf
    m2 = metrics(_result(t, x, u, z, np.full((5, 2), 0.1)), HalfCar(), sigma_tol=0.01)
    assert np.isinf(float(m2["reaching_time"]))


def test_mass_spring_metrics_by_hand():
    t = np.array([0.0, 1.0, 1.5, 4.0])
    x = np.array([[0.2, 0.0, 0.1, 0.0], [0.1, 0.3, 0.0, 0.1], [0.05, 0.1, 0.0, 0.0], [0.01, 0.02, -0.03, 0.0]])
    x_d = np.array([[0.0, 0.15, 0.1, 0.0], [0.14, 0.13, 0.0, 0.0], [0.2, 0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 0.04]])
    u = np.array([[1.0], [-2.0], [0.5], [0.0]])
    z = np.zeros((4, 3))
    m = metrics(_result(t, x, u, z, np.zeros((4, 1)), x_d), MassSpring())
    assert float(m["ise_X1"]) == pytest.approx(_trapz((x[:, 0] - x_d[:, 0]) ** 2, t), rel=1e-12)
    assert float(m["final_error"]) == pytest.approx(np.linalg.norm(x[-1] - x_d[-1]), rel=1e-12)
    assert float(m["chattering"]) == pytest.approx(3.0 + 2.5 + 0.5)
    assert float(m["control_energy"]) == pytest.approx(_trapz(u[:, 0] ** 2, t), rel=1e-12)


def _half_car_outputs(x, u, ms, muf, mur):
    """z of eq. (83) by hand: heave (Ff + Fr)/ms, pitch (-l1 Ff + l2 Fr)/I, strokes / 0.1 m,
    dynamic tire loads / static loads at the TRUE masses, forces / 2000 N."""
    I, l1, l2 = 1222.0, 1.3, 1.5
    Ff = -18000 * x[..., 0] - 1000 * (x[..., 4] - x[..., 6]) + u[..., 0]
    Fr = -22000 * x[..., 1] - 1000 * (x[..., 5] - x[..., 7]) + u[..., 1]
    Fsf = (ms * l2 / (l1 + l2) + muf) * G0
    Fsr = (ms * l1 / (l1 + l2) + mur) * G0
    return np.stack([(Ff + Fr) / ms, (-l1 * Ff + l2 * Fr) / I, x[..., 0] / 0.1, x[..., 1] / 0.1,
                     2e5 * x[..., 2] / Fsf, 2e5 * x[..., 3] / Fsr, u[..., 0] / 2000, u[..., 1] / 2000], axis=-1)


def test_half_car_outputs_by_hand():
    rng = np.random.default_rng(1)
    for ms, muf, mur in ((690.0, 40.0, 45.0), (621.0, 40.4, 44.55), (759.0, 39.6, 45.45)):
        p = HalfCar(ms=ms, muf=muf, mur=mur)
        x, u = rng.normal(size=8) * 0.02, rng.normal(size=2) * 500
        np.testing.assert_allclose(np.asarray(p.outputs(jnp.asarray(x), jnp.asarray(u))),
                                   _half_car_outputs(x, u, ms, muf, mur), rtol=1e-12, atol=1e-14)


def test_metrics_of_simulated_load_cases(hc_placement):
    """Batched load cases: every metric from the saved trajectory by NumPy, with the outputs
    recomputed by hand at each case's own masses (tire loads depend on them)."""
    masses = np.array([[630.0, 39.7, 44.6], [750.0, 40.3, 45.4]])
    plants = as_batch(HalfCar(ms=jnp.asarray(masses[:, 0]), muf=jnp.asarray(masses[:, 1]),
                              mur=jnp.asarray(masses[:, 2])))
    res = simulate(plants, make_law("smc", hc_placement), make_config(1.5, n_save=76))
    m = metrics(res, plants)
    t = np.asarray(res.t[0])
    for c in range(2):
        x, u = np.asarray(res.x[c]), np.asarray(res.u[c])
        z = _half_car_outputs(x, u, *masses[c])
        np.testing.assert_allclose(np.asarray(res.z[c]), z, rtol=1e-10, atol=1e-12)
        assert float(m["rms_heave"][c]) == pytest.approx(np.sqrt(_trapz(z[:, 0] ** 2, t) / 1.5), rel=1e-10)
        assert float(m["rms_pitch"][c]) == pytest.approx(np.sqrt(_trapz(z[:, 1] ** 2, t) / 1.5), rel=1e-10)
        assert float(m["max_tire_load_ratio"][c]) == pytest.approx(np.max(np.abs(z[:, 4:6])), rel=1e-10)
        assert float(m["max_stroke_ratio"][c]) == pytest.approx(np.max(np.abs(x[:, :2])) / 0.1, rel=1e-10)
        assert float(m["max_force_ratio"][c]) == pytest.approx(np.max(np.abs(u)) / 2000, rel=1e-10)
        assert float(m["control_energy"][c]) == pytest.approx(_trapz((u**2).sum(1), t), rel=1e-10)
        assert float(m["chattering"][c]) == pytest.approx(np.abs(np.diff(u, axis=0)).sum(), rel=1e-10)
    assert float(m["rms_heave"][0]) != pytest.approx(float(m["rms_heave"][1]), rel=1e-3)
