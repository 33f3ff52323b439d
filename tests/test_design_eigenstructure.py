"""Lemma 3 (eqs. (48)-(50)): any free (H, L, F) with G invertible puts lam in the spectrum
of A + B1 K with geometric multiplicity m."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsfm_jax.synthesis import gains_from_slack, lam_multiplicity, null_basis, structured_slack


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 6), m=st.integers(1, 3),
       lam=st.floats(-20.0, -0.1))
def test_lemma3_random(seed, n, m, lam):
    m = min(m, n)
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B1 = rng.normal(size=(n, m))
    M, N = null_basis(A, B1, lam)
    assert M.shape == (n, m) and N.shape == (m, m)
    np.testing.assert_allclose((A - lam * np.eye(n)) @ M + B1 @ N, 0, atol=1e-10 * (1 + np.abs(A).max()))
    H = rng.normal(size=(m, m))
    L = rng.normal(size=(n, n - m))
    F = rng.normal(size=(m, n - m))
    G, Y = structured_slack(M, N, H, L, F)
    if np.linalg.cond(G) > 1e6:  # Lemma 3 needs G invertible
        return
    K = gains_from_slack(G, Y)
    np.testing.assert_allclose(K @ G, Y, atol=1e-8 * (1 + np.abs(Y).max()))
    Acl = A + B1 @ K
    np.testing.assert_allclose(Acl @ M @ H, lam * M @ H, atol=1e-7 * (1 + np.abs(Acl).max()) * np.abs(H).max())
    res = lam_multiplicity(Acl, lam, m, rtol=1e-7)
    assert res["ok"], res


def test_multiplicity_detects_a_missing_eigenvalue():
    A = np.diag([-1.0, -2.0, -3.0])
    assert not lam_multiplicity(A, -5.0, 1)["ok"]
    assert lam_multiplicity(A, -2.0, 1)["ok"]
    assert not lam_multiplicity(A, -2.0, 2)["ok"]


def test_null_basis_stacked_and_uncontrollable():
    A = np.stack([np.diag([-2.0, -3.0]), np.array([[0.0, 1.0], [-1.0, -1.0]])])
    B1 = np.stack([np.array([[1.0], [0.0]]), np.array([[0.0], [1.0]])])
    M, N = null_basis(A, B1, -1.0)
    assert M.shape == (2, 2, 1) and N.shape == (2, 1, 1)
    with pytest.raises(ValueError, match="uncontrollable"):
        null_basis(A[0], B1[0], -3.0)
