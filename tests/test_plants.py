"""Each example's T-S model equals its nonlinear plant inside the sector (notes 1, 8, 9)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.plants import HalfCar, MassSpring, as_batch
from tsfm_jax.plants.half_car import RULES as HC_RULES


def _ts_rhs(plant, t, x, u):
    model = plant.ts_model()
    h = plant.memberships(x)
    A, B1, B2, _, _ = model.blend(h)
    return A @ x + B1 @ (u + plant.actuator_term(x)) + B2 @ plant.disturbance(t, x)


def test_mass_spring_ts_equals_plant_in_sector():
    plant = MassSpring()
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = jnp.asarray(rng.uniform(-1, 1, 4))
        u = jnp.asarray(rng.normal(size=1))
        t = float(rng.uniform(0, 5))
        h = np.asarray(plant.memberships(x))
        assert np.all(h >= 0) and h.sum() == pytest.approx(1.0)
        np.testing.assert_allclose(_ts_rhs(plant, t, x, u), plant.vector_field(t, x, u), atol=1e-13)
        assert bool(plant.in_region(x))


def test_mass_spring_against_independent_numpy():
    plant = MassSpring(k=1.3, ka=0.7, c=0.2)
    x = np.array([0.05, -0.3, 0.4, 0.2])
    u = np.array([0.5])
    X1, X2, X3, X4 = x
    w = 0.01 * np.sin(np.pi * X1)
    g = 0.1 * X1
    s1 = 1.3 + 0.49 * X1**2
    s3 = 1.3 + 0.49 * X3**2
    ref = [X2, -s1 * X1 - 0.2 * X2 + u[0] + g - w, X4, s1 * X1 + 0.2 * X2 - s3 * X3 - 0.2 * X4 - w]
    np.testing.assert_allclose(plant.vector_field(0.0, jnp.asarray(x), jnp.asarray(u)), ref, atol=1e-14)
    # disturbance off outside 0 <= X1 <= 0.1
    assert float(plant.disturbance(0.0, jnp.array([0.2, 0, 0, 0]))[0]) == 0.0
    assert not bool(plant.in_region(jnp.array([1.2, 0, 0, 0])))


def test_half_car_ts_equals_plant_on_the_box():
    rng = np.random.default_rng(2)
    for _ in range(20):
        plant = HalfCar(ms=rng.uniform(621, 759), muf=rng.uniform(39.6, 40.4), mur=rng.uniform(44.55, 45.45))
        x = jnp.asarray(rng.normal(size=8) * 0.05)
        u = jnp.asarray(rng.normal(size=2) * 300)
        t = float(rng.uniform(0, 1))
        h = np.asarray(plant.memberships())
        assert np.all(h >= 0) and h.sum() == pytest.approx(1.0)
        np.testing.assert_allclose(_ts_rhs(plant, t, x, u), plant.vector_field(t, x, u), rtol=1e-12, atol=1e-10)
        model = plant.ts_model()
        _, _, _, C, D = model.blend(jnp.asarray(h))
        z = np.asarray(plant.outputs(x, u))
        np.testing.assert_allclose((C @ x + D @ u)[:4], z[:4], rtol=1e-12, atol=1e-12)
        assert bool(plant.in_region())


def test_half_car_against_independent_physics():
    """Newton's laws for body heave/pitch and the wheels, written from scratch."""
    p = HalfCar(ms=700.0, muf=40.2, mur=45.1)
    rng = np.random.default_rng(3)
    x = rng.normal(size=8) * 0.03
    u = np.array([250.0, -120.0])
    t = 0.1
    zr = np.asarray(p.road_velocity(t))
    Ff = -18000 * x[0] - 1000 * (x[4] - x[6]) + u[0] + 0.5 * x[0]
    Fr = -22000 * x[1] - 1000 * (x[5] - x[7]) + u[1] + 0.5 * x[0]
    zc_dd = (Ff + Fr) / 700.0
    phi_dd = (-1.3 * Ff + 1.5 * Fr) / 1222.0
    ref = [x[4] - x[6], x[5] - x[7], x[6] - zr[0], x[7] - zr[1],
           zc_dd - 1.3 * phi_dd, zc_dd + 1.5 * phi_dd,
           (-Ff - 200000 * x[2]) / 40.2, (-Fr - 200000 * x[3]) / 45.1]
    np.testing.assert_allclose(p.vector_field(t, jnp.asarray(x), jnp.asarray(u)), ref, rtol=1e-12)


def test_half_car_rule_order_is_the_papers():
    # rule 1 = M1 N1 O1: the lightest masses (upper premise values)
    p = HalfCar(ms=621.0, muf=39.6, mur=44.55)
    np.testing.assert_allclose(p.memberships(), np.eye(8)[0], atol=1e-12)
    p = HalfCar(ms=759.0, muf=40.4, mur=44.55)  # M2 N2 O1 = rule 4
    np.testing.assert_allclose(p.memberships(), np.eye(8)[3], atol=1e-12)
    assert HC_RULES.tolist()[4] == [0, 0, 0]  # M2 N2 O2


def test_half_car_vmaps_over_load_cases():
    ms = jnp.linspace(621, 759, 5)
    plants = as_batch(HalfCar(ms=ms))
    assert plants.ksf.shape == (5,)
    f = jax.vmap(lambda pl: pl.vector_field(0.0, jnp.ones(8) * 0.01, jnp.zeros(2)))
    out = f(plants)
    assert out.shape == (5, 8)
    np.testing.assert_allclose(out[2], HalfCar(ms=690.0).vector_field(0.0, jnp.ones(8) * 0.01, jnp.zeros(2)))
