"""Each NumPy function of the design layer and its JAX twin of the same name agree (the
JAX ones are differentiable, for refinement; the NumPy ones feed the certificate). Both are
also checked against a hand-derived property, so agreeing on a wrong answer would fail."""

import importlib

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from tsfm_jax import control
from tsfm_jax.refinement import guards

# the design package (the name tsfm_jax.synthesis at the top level is the function tj.design)
D = importlib.import_module("tsfm_jax.synthesis")

R, N_, M_, LAM = 3, 4, 2, -2.0


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(R, N_, N_)) - 2 * np.eye(N_)
    B1 = rng.normal(size=(R, N_, M_))
    M, N = D.null_basis(A, B1, LAM)
    H = rng.normal(size=(R, M_, M_)) + 2 * np.eye(M_)
    L = rng.normal(size=(R, N_, N_ - M_))
    F = rng.normal(size=(R, M_, N_ - M_))
    return A, B1, M, N, H, L, F


def _j(*a):
    return [jnp.asarray(x) for x in a]


def test_structured_slack_twins(data):
    A, B1, M, N, H, L, F = data
    G, Y = D.structured_slack(M, N, H, L, F)
    Gj, Yj = control.structured_slack_jax(*_j(M, N, H, L, F))
    np.testing.assert_allclose(np.asarray(Gj), G, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(np.asarray(Yj), Y, rtol=1e-13, atol=1e-13)
    # eq. (48): (A - lam I) M H + B1 N H = 0 on the first m columns
    np.testing.assert_allclose((A - LAM * np.eye(N_)) @ G[:, :, :M_] + B1 @ Y[:, :, :M_], 0, atol=1e-12)


def test_gains_twins(data):
    A, B1, M, N, H, L, F = data
    G, Y = D.structured_slack(M, N, H, L, F)
    K = D.gains_from_slack(G, Y)
    np.testing.assert_allclose(np.asarray(control.gains_from_slack_jax(*_j(G, Y))), K, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(D.gains_from_free(M, N, H, L, F), K, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(control.gains_from_free_jax(*_j(M, N, H, L, F))), K, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(K @ G, Y, atol=1e-10)  # K_j G_j = Y_j by definition
    # Lemma 3: lam is an eigenvalue of each own loop, multiplicity m (scipy null space)
    for j in range(R):
        assert scipy.linalg.null_space(A[j] + B1[j] @ K[j] - LAM * np.eye(N_), rcond=1e-9).shape[1] == M_


def test_surfaces_and_residual_twins(data):
    A, B1, M, N, H, L, F = data
    K = D.gains_from_free(M, N, H, L, F)
    S, res = D.surfaces_from_gains(A, B1, K, LAM)
    Sj = np.asarray(control.surfaces_from_gains_jax(*_j(A, B1, K), LAM))
    np.testing.assert_allclose(Sj, S, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(S @ B1, np.broadcast_to(np.eye(M_), (R, M_, M_)), atol=1e-10)
    np.testing.assert_allclose(np.asarray(control.surface_residual_jax(*_j(A, B1, K, S), LAM)), res, atol=1e-12)
    # a surface that is off by a known amount: both report the same spectral norm (by hand)
    S2 = S + 1e-3 * np.eye(M_, N_)[None]
    ref = [np.linalg.norm(S2[j] @ (A[j] + B1[j] @ K[j] - LAM * np.eye(N_)), 2) for j in range(R)]
    np.testing.assert_allclose(D.surface_residual(A, B1, K, S2, LAM), ref, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(control.surface_residual_jax(*_j(A, B1, K, S2), LAM)), ref, rtol=1e-10)


def test_h2_squared_twins(data):
    A, B1, M, N, H, L, F = data
    K = D.gains_from_free(M, N, H, L, F)
    rng = np.random.default_rng(3)
    B2, C = rng.normal(size=(N_, 2)), rng.normal(size=(3, N_))
    Acl = A[0] + B1[0] @ K[0]
    assert np.max(np.linalg.eigvals(Acl).real) < 0
    W = scipy.linalg.solve_continuous_lyapunov(Acl, -B2 @ B2.T)  # independent reference
    ref = float(np.trace(C @ W @ C.T))
    assert D.h2_squared(Acl, B2, C) == pytest.approx(ref, rel=1e-9)
    assert float(guards.h2_squared_jax(*_j(Acl, B2, C))) == pytest.approx(ref, rel=1e-9)


def test_lam_residuals_twins(data):
    A, B1, M, N, H, L, F = data
    K = D.gains_from_free(M, N, H, L, F)
    K_off = K.copy()
    K_off[1] *= 1.01  # rule 1 loses lam
    for KK in (K, K_off):
        res, gap = D.lam_residuals(A, B1, KK, LAM, M_)
        rj, gj = guards.lam_residuals_jax(*_j(A, B1, KK), LAM, M_)
        np.testing.assert_allclose(np.asarray(rj), res, rtol=1e-8, atol=1e-14)
        np.testing.assert_allclose(np.asarray(gj), gap, rtol=1e-8)
    res, _ = D.lam_residuals(A, B1, K, LAM, M_)
    res_off, _ = D.lam_residuals(A, B1, K_off, LAM, M_)
    assert np.all(res < 1e-10) and res_off[1] > 1e-6 and res_off[0] < 1e-10
