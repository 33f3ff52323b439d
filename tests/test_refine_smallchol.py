"""refinement/smallchol.py (plain-op Cholesky, log-det and forward substitution, used by the
barrier instead of LAPACK's batched kernels, which can deadlock inside compiled loops) against
NumPy/SciPy, and the barrier's closed-form gradient and Hessian in (Xs, Z)
(barrier.ChannelBarrier._grad_hess) against JAX's automatic ones."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
from hypothesis import given, settings, strategies as st
from test_refine_certified import cparam_of, start  # noqa: F401  (fixture)

from tsfm_jax.refinement import smallchol

_chol, _logdet, _solve_lower = (jax.jit(f) for f in (smallchol.cholesky, smallchol.logdet, smallchol.solve_lower))
_grad_logdet = jax.jit(jax.grad(lambda X: jnp.sum(smallchol.logdet(X))))
_jvp_logdet = jax.jit(lambda M, dM: jax.jvp(smallchol.logdet, (M,), (dM,))[1])


@settings(max_examples=8, deadline=None)  # each new (k, b) compiles: kept few
@given(k=st.integers(1, 9), b=st.integers(1, 3), seed=st.integers(0, 10_000))
def test_cholesky_logdet_solve_match_numpy(k, b, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(b, k, k))
    M = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(k)
    L = np.asarray(_chol(jnp.asarray(M)))  # jitted: one compile per shape, not one per plain op
    np.testing.assert_allclose(L, np.linalg.cholesky(M), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.asarray(_logdet(jnp.asarray(M))), np.linalg.slogdet(M)[1], rtol=1e-10)
    # the closed-form derivative (custom JVP): d log det M / dM = M^-1, in reverse and forward mode
    G = np.asarray(_grad_logdet(jnp.asarray(M)))
    np.testing.assert_allclose(G, np.linalg.inv(M), rtol=1e-7, atol=1e-9 * np.abs(np.linalg.inv(M)).max())
    dM = rng.normal(size=M.shape)
    dM = dM + np.swapaxes(dM, -1, -2)
    tan = _jvp_logdet(jnp.asarray(M), jnp.asarray(dM))
    h = 1e-6
    fd = (np.linalg.slogdet(M + h * dM)[1] - np.linalg.slogdet(M - h * dM)[1]) / (2 * h)
    np.testing.assert_allclose(np.asarray(tan), fd, rtol=1e-5, atol=1e-7)
    B = rng.normal(size=(b, k, 3))
    W = np.asarray(_solve_lower(jnp.asarray(L), jnp.asarray(B)))
    for i in range(b):
        np.testing.assert_allclose(W[i], scipy.linalg.solve_triangular(L[i], B[i], lower=True), rtol=1e-8, atol=1e-10)


def test_cholesky_is_nan_where_not_positive_definite():
    M = jnp.array([[[2.0, 0.0], [0.0, 1.0]], [[1.0, 2.0], [2.0, 1.0]]])  # the second is indefinite
    L = smallchol.cholesky(M)
    assert bool(jnp.all(jnp.isfinite(L[0]))) and not bool(jnp.all(jnp.isfinite(L[1])))
    assert not bool(jnp.isfinite(smallchol.logdet(M)[1]))


def test_barrier_closed_form_grad_hess_match_autodiff(start):  # noqa: F811
    cp_ = cparam_of(start)
    th = cp_.init()  # the SDP's point, not the centre: a gradient far from zero
    K = cp_.gains(th)
    for b, v in zip(cp_.barriers, th.cert, strict=True):
        x = b._pack(v)
        g, H = eqx.filter_jit(b._grad_hess)(K, x)
        f = lambda y, b=b: b.barrier(K, b._unpack(y))  # noqa: E731
        np.testing.assert_allclose(np.asarray(g), np.asarray(jax.jit(jax.grad(f))(x)), rtol=1e-7, atol=1e-9 * float(jnp.max(jnp.abs(g))))
        Hr = np.asarray(jax.jit(jax.hessian(f))(x))
        assert np.linalg.norm(np.asarray(H) - Hr) <= 1e-8 * np.linalg.norm(Hr)
        # the predictor's direction: d/dK of the gradient along a gain move, against JAX's own
        dK = 1e-3 * K
        _, dg = jax.jit(lambda K, dK, b=b, x=x: jax.jvp(lambda KK: b._grad(KK, x), (K,), (dK,)))(K, dK)
        _, fd = jax.jit(lambda K, dK, b=b, x=x: jax.jvp(lambda KK: jax.grad(lambda y: b.barrier(KK, b._unpack(y)))(x),
                                                       (K,), (dK,)))(K, dK)
        fd = np.asarray(fd)
        assert np.linalg.norm(np.asarray(dg) - fd) <= 1e-7 * np.linalg.norm(fd)
