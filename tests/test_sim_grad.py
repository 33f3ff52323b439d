"""Gradients of a batch-mean closed-loop cost w.r.t. K and the free H/L/F entries (boundary
layer) match central finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.control import (
    Blended,
    BoundaryLayer,
    LemmaOneGain,
    gains_from_free_jax,
    make_law,
    placement_design,
)
from tsfm_jax.plants import MassSpring
from tsfm_jax.sim import batch_rollout, make_config, metrics
from tsfm_jax.synthesis.eigenstructure import null_basis

CFG = make_config(2.0, n_save=41, rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def setup():
    # w = 0: Example 1's disturbance jumps where X1 crosses 0.1; AD through the solver does not
    # see the crossing-time sensitivity of that jump, finite differences do (about 3e-4 relative).
    plant = MassSpring(w_amplitude=0.0)
    d = placement_design(plant.ts_model(), -10.0)
    # the blended form: u applies K itself (eq. (24), the default, reads K only through S)
    law = make_law("smc", d, switch=BoundaryLayer(0.05), gain=LemmaOneGain(floor=0.05), mixing=Blended())
    x0 = jnp.array([[0.2, 0.0, 0.1, 0.0], [-0.1, 0.1, 0.0, 0.0]])
    return plant, d, law, x0


def cost_of(plant, law, x0):
    res = batch_rollout(plant, law, CFG, x0)
    m = metrics(res, plant)
    return jnp.mean(m["tracking_ise"] + 1e-3 * m["control_energy"])


def test_grad_through_the_simulator_fast(setup):
    """CI's fast path: the gradient of a short closed-loop cost (0.4 s, one case, the sliding
    mode law with boundary layer on the nonlinear plant) w.r.t. K and w.r.t. the initial
    state matches central finite differences."""
    plant, d, law, _ = setup
    cfg = make_config(0.4, n_save=9, rtol=1e-10, atol=1e-12)

    def f(K, x0):
        res = batch_rollout(plant, law.__class__(**{**law.__dict__, "K": K}), cfg, x0)
        m = metrics(res, plant)
        return m["tracking_ise"] + 1e-3 * m["control_energy"]

    K, x0 = law.K, jnp.array([0.2, 0.0, 0.1, 0.0])
    gK, gx = jax.jit(jax.grad(f, argnums=(0, 1)))(K, x0)
    rng = np.random.default_rng(2)
    vK = jnp.asarray(rng.standard_normal(K.shape)) * jnp.abs(K) * 1e-2
    vx = jnp.asarray(rng.standard_normal(4)) * 1e-2
    h = 1e-3
    jf = jax.jit(f)
    fK = (jf(K + h * vK, x0) - jf(K - h * vK, x0)) / (2 * h)
    fx = (jf(K, x0 + h * vx) - jf(K, x0 - h * vx)) / (2 * h)
    assert abs(float(fK)) > 1e-8 and abs(float(fx)) > 1e-8
    np.testing.assert_allclose(float(jnp.vdot(gK, vK)), float(fK), rtol=1e-5)
    np.testing.assert_allclose(float(jnp.vdot(gx, vx)), float(fx), rtol=1e-5)


@pytest.mark.slow
def test_grad_wrt_K_matches_fd(setup):
    plant, d, law, x0 = setup

    def f(K):
        return cost_of(plant, law.__class__(**{**law.__dict__, "K": K}), x0)

    K = law.K
    g = jax.jit(jax.grad(f))(K)
    rng = np.random.default_rng(0)
    v = jnp.asarray(rng.standard_normal(K.shape)) * jnp.abs(K) * 1e-2
    h = 1e-3
    fd = (f(K + h * v) - f(K - h * v)) / (2 * h)
    np.testing.assert_allclose(float(jnp.vdot(g, v)), float(fd), rtol=1e-4)


@pytest.mark.slow
def test_grad_wrt_free_entries_matches_fd(setup):
    plant, d, law, x0 = setup
    model = plant.ts_model()
    r, n, m = model.B1.shape
    M, N = zip(*[null_basis(np.asarray(model.A[j]), np.asarray(model.B1[j]), -10.0) for j in range(r)],
               strict=True)
    M, N = jnp.asarray(np.stack(M)), jnp.asarray(np.stack(N))
    # free entries reproducing the placement gains: G = [M H, L], Y = [N H, K L]
    rng = np.random.default_rng(1)
    H = jnp.ones((r, m, m))
    L = jnp.asarray(rng.standard_normal((r, n, n - m)))
    F = jnp.asarray(d["K"]) @ L
    np.testing.assert_allclose(np.asarray(gains_from_free_jax(M, N, H, L, F)), d["K"], rtol=1e-6, atol=1e-8)

    def f(free):
        K = gains_from_free_jax(M, N, *free)
        return cost_of(plant, law.__class__(**{**law.__dict__, "K": K}), x0)

    free = (H, L, F)
    g = jax.jit(jax.grad(f))(free)
    v = jax.tree_util.tree_map(lambda a: jnp.asarray(rng.standard_normal(a.shape)) * 1e-2, free)
    h = 1e-3
    plus = jax.tree_util.tree_map(lambda a, b: a + h * b, free, v)
    minus = jax.tree_util.tree_map(lambda a, b: a - h * b, free, v)
    fd = (f(plus) - f(minus)) / (2 * h)
    dot = sum(float(jnp.vdot(a, b)) for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(v),
                                                      strict=True))
    np.testing.assert_allclose(dot, float(fd), rtol=1e-4)
