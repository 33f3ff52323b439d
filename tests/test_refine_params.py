"""Free entries -> G, Y, K (eqs. (49)-(50), (55)); Lemma 3 for every parameter value;
guards against independent references (NumPy eigenvalues, SciPy Lyapunov H2)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax import TSModel
from tsfm_jax.refinement import (
    FreeEntries,
    Objective,
    Optimizer,
    Parametrization,
    adam_loop,
    guards,
    lam_residuals_jax,
    make_objective,
)
from tsfm_jax.synthesis import Specification, design, h2_squared

LAM = -2.0


def small_model(seed=0, r=2, n=4, m=2):
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n))
    A = np.stack([A0 + 0.3 * rng.normal(size=(n, n)) for _ in range(r)])
    B1 = np.stack([rng.normal(size=(n, m))] * r)
    B2 = rng.normal(size=(r, n, 1))
    C = np.stack([np.vstack([np.eye(n), np.zeros((m, n))])] * r)
    D = np.stack([np.vstack([np.zeros((n, m)), 0.5 * np.eye(m)])] * r)
    return TSModel(A=jnp.asarray(A), B1=jnp.asarray(B1), B2=jnp.asarray(B2), C=jnp.asarray(C),
                   D=jnp.asarray(D))


@pytest.fixture(scope="module")
def setup():
    model = small_model()
    d = design(model, LAM, Specification(objective="z", lmi_surfaces=False))
    return model, d, Parametrization.from_design(d, *[np.asarray(v) for v in d.spec.scaling])


def random_theta(p, key, size):
    ks = jax.random.split(key, 3)
    th = p.init()
    return FreeEntries(*(size * jax.random.normal(k, x.shape) for k, x in zip(ks, (th.dH, th.dL, th.dF),
                                                                                  strict=True)))


def check_lemma3(model, K, m, tol=1e-8):
    res, gap = lam_residuals_jax(model.A, model.B1, K, LAM, m)
    assert np.all(np.asarray(res) <= tol), res
    assert np.all(np.asarray(gap) > 1e3 * tol), gap  # multiplicity exactly m, not more


def test_zero_offsets_reproduce_design(setup):
    model, d, p = setup
    K = np.asarray(p.gains(p.init()))
    np.testing.assert_allclose(K, d.K, rtol=1e-9, atol=1e-9 * np.abs(d.K).max())
    G, Y = p.slack(p.init())
    np.testing.assert_allclose(np.asarray(G), d.G, atol=1e-9 * np.abs(d.G).max())


@pytest.mark.parametrize("size", [0.1, 0.5, 2.0])
def test_lemma3_for_any_parameter(setup, size):
    model, d, p = setup
    for s in range(5):
        th = random_theta(p, jax.random.PRNGKey(s), size)
        K = p.gains(th)
        check_lemma3(model, K, model.m)
        # (A_j + B1_j K_j) M_j H_j = lam M_j H_j (Lemma 3, directly)
        H, _, _ = p.free(th)
        V = p.M @ H
        R = (model.A + model.B1 @ K) @ V - LAM * V
        assert float(jnp.max(jnp.abs(R))) <= 1e-9 * float(jnp.max(jnp.abs(model.A + model.B1 @ K)))


def test_lemma3_after_every_step(setup):
    model, d, p = setup
    loss = make_objective(p, model, Objective(h2_weight=1.0), h2_channels=("z",))
    seen = []

    def cb(k, theta, value, aux):
        check_lemma3(model, p.gains(theta), model.m)
        seen.append(k)

    res = adam_loop(loss, p.init(), Optimizer.adam(steps=15, lr=0.05), progress=False, callback=cb)
    assert len(seen) == int(res.accepted.sum()) >= 10
    check_lemma3(model, p.gains(res.best_theta), model.m)


def test_pair_h2_matches_scipy(setup):
    model, d, p = setup
    K = p.gains(random_theta(p, jax.random.PRNGKey(3), 0.05))
    B2, C, D = model.channel("z")
    got = np.asarray(guards.pair_h2_squared_jax(model.A, model.B1, B2, C, D, K))
    A, B1, B2, C, D, K = (np.asarray(x) for x in (model.A, model.B1, B2, C, D, K))
    for i in range(2):
        for j in range(2):
            ref = h2_squared(A[i] + B1[i] @ K[j], B2[i], C[i] + D[i] @ K[j])
            assert got[i, j] == pytest.approx(ref, rel=1e-9)


def test_lyapunov_residual():
    A = jnp.asarray(np.random.default_rng(1).normal(size=(6, 6))) - 4 * jnp.eye(6)
    Q = jnp.eye(6)
    P = guards.lyapunov(A, Q)
    assert float(jnp.max(jnp.abs(A @ P + P @ A.T + Q))) < 1e-12


def test_abscissa_value_and_gradient():
    rng = np.random.default_rng(2)
    A, E = jnp.asarray(rng.normal(size=(5, 5))), jnp.asarray(rng.normal(size=(5, 5)))
    assert float(guards.abscissa(A)) == pytest.approx(np.max(np.linalg.eigvals(np.asarray(A)).real), rel=1e-12)
    h = 1e-6
    fd = (guards.abscissa(A + h * E) - guards.abscissa(A - h * E)) / (2 * h)
    assert float(jnp.sum(jax.grad(guards.abscissa)(A) * E)) == pytest.approx(float(fd), rel=1e-6)
    # a repeated eigenvalue elsewhere (as Lemma 3 makes in the own loops) keeps the gradient finite
    V = jnp.asarray(rng.normal(size=(4, 4)))
    A2 = V @ jnp.diag(jnp.array([-1.0, -3.0, -3.0, -5.0])) @ jnp.linalg.inv(V)
    assert bool(jnp.all(jnp.isfinite(jax.grad(guards.abscissa)(A2))))


def test_gradient_matches_finite_differences(setup):
    model, d, p = setup
    loss = make_objective(p, model, Objective(h2_weight=1.0), h2_channels=("z",), bounds={"z": 50.0})
    th = random_theta(p, jax.random.PRNGKey(7), 0.1)
    f = lambda t: loss(t, None)[0]  # noqa: E731
    g = jax.grad(f)(th)
    v = random_theta(p, jax.random.PRNGKey(8), 1.0)
    h = 1e-5
    plus = jax.tree_util.tree_map(lambda a, b: a + h * b, th, v)
    minus = jax.tree_util.tree_map(lambda a, b: a - h * b, th, v)
    fd = (f(plus) - f(minus)) / (2 * h)
    an = sum(jnp.sum(a * b) for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(v),
                                            strict=True))
    assert float(an) == pytest.approx(float(fd), rel=1e-6)


def test_guards_penalties_zero_inside():
    G = jnp.stack([jnp.eye(3), jnp.diag(jnp.array([1.0, 1.0, 1e-3]))])
    np.testing.assert_allclose(np.asarray(guards.cond_numbers(G)), [1.0, 1e3], rtol=1e-12)
    assert float(guards.cond_penalty(G, 1e4)) == 0.0
    assert float(guards.cond_penalty(G, 10.0)) == pytest.approx(np.log(100.0) ** 2)


def test_rejects_unstructured_and_inconsistent(setup):
    model, d, p = setup
    with pytest.raises(ValueError, match="structured"):
        Parametrization.from_design(d.replace(gains=dataclasses.replace(d.gains, H=None)))
    with pytest.raises(ValueError, match="inconsistent"):
        Parametrization.from_design(d.replace(gains=dataclasses.replace(d.gains, H=2 * d.H)))
