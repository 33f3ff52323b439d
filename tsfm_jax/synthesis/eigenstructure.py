"""Generalized partial eigenstructure assignment (eqs. (48)-(50), Lemma 3), in NumPy.

Twins: `structured_slack`, `gains_from_slack`, `gains_from_free` have JAX twins
(`structured_slack_jax`, ... in tsfm_jax.control.eigenstructure, differentiable, for
refinement); the NumPy `surfaces_from_gains` / `surface_residual` are in synthesis/sliding.py
(twins `surfaces_from_gains_jax`, `surface_residual_jax`), `lam_residuals` in
synthesis/certify.py (twin: tsfm_jax.refinement.guards.lam_residuals). They stay two
implementations because the design layer would pay for the JAX ones at every call: measured
on Example 2's shapes (r = 8, n = 8, m = 2; 2-core CPU), `gains_from_slack` takes 0.2 ms in
NumPy against 1.28 s for the JAX twin's first call (0.4 ms after), `surfaces_from_gains`
2.5 ms against 1.41 s (each eager JAX op compiles on first use), while `tsfm-jax design`
has a budget of about 2.5 s in all; and the layer order puts control above synthesis, so
one implementation would have to move into core. tests/test_twins.py keeps each pair equal."""

from __future__ import annotations

import numpy as np
import scipy.linalg


def null_basis(A, B1, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis [M; N] of null([A - lam I, B1]) (eq. (48)).

    A: Float[ndarray, "n n"] or "r n n"; B1: "n m" or "r n m". Returns M "(r) n m",
    N "(r) m m" with (A - lam I) M + B1 N = 0. The null space has dimension m when B1 has
    full column rank and lam is not an uncontrollable mode of (A, B1); otherwise ValueError.
    """
    A = np.asarray(A, float)
    B1 = np.asarray(B1, float)
    if A.ndim == 3:
        out = [null_basis(A[j], B1[j], lam) for j in range(A.shape[0])]
        return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])
    n, m = B1.shape
    W = np.hstack([A - lam * np.eye(n), B1])
    _, s, Vt = np.linalg.svd(W)
    if s[-1] <= 1e-10 * max(s[0], 1.0):
        raise ValueError(f"lam={lam}: rank [A - lam I, B1] < n (uncontrollable mode)")
    V = Vt[n:].T  # (n+m, m)
    return V[:n], V[n:]


def structured_slack(M, N, H, L, F) -> tuple[np.ndarray, np.ndarray]:
    """G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eqs. (49)-(50)).

    M "(r) n m", N "(r) m m", H "(r) m m", L "(r) n n-m", F "(r) m n-m" ->
    G "(r) n n", Y "(r) m n"."""
    G = np.concatenate([np.asarray(M) @ np.asarray(H), np.asarray(L)], axis=-1)
    Y = np.concatenate([np.asarray(N) @ np.asarray(H), np.asarray(F)], axis=-1)
    return G, Y


def gains_from_slack(G, Y) -> np.ndarray:
    """K_j = Y_j G_j^-1 (eq. (51)); G "(r) n n", Y "(r) m n" -> K "(r) m n"."""
    G = np.asarray(G, float)
    Y = np.asarray(Y, float)
    # K G = Y  <=>  G' K' = Y'
    return np.swapaxes(np.linalg.solve(np.swapaxes(G, -1, -2), np.swapaxes(Y, -1, -2)), -1, -2)


def gains_from_free(M, N, H, L, F) -> np.ndarray:
    """K_j = Y_j G_j^-1 with G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eqs. (50), (55))."""
    return gains_from_slack(*structured_slack(M, N, H, L, F))


def lam_multiplicity(Acl, lam: float, m: int, rtol: float = 1e-7) -> dict:
    """Singular-value test that lam is an eigenvalue of Acl "n n" of geometric
    multiplicity m (Lemma 3): the m smallest singular values of Acl - lam I are <= rtol *
    scale (scale = max(||Acl - lam I||_2, 1)) and the (m+1)-th smallest is not.

    Returns {"residual": m-th smallest / scale, "gap": (m+1)-th smallest / scale,
    "multiplicity": count below rtol, "ok": bool}."""
    n = Acl.shape[0]
    s = np.linalg.svd(Acl - lam * np.eye(n), compute_uv=False)
    scale = max(float(s[0]), 1.0)
    rel = s / scale
    mult = int(np.sum(rel <= rtol))
    res = float(rel[n - m]) if m <= n else 0.0
    gap = float(rel[n - m - 1]) if n - m - 1 >= 0 else float("inf")
    return {"residual": res, "gap": gap, "multiplicity": mult, "ok": mult == m}


def annihilators(B1) -> tuple[np.ndarray, np.ndarray]:
    """(B1_perp "n-m n", B1_pinv "m n") with B1_perp B1 = 0 and B1_pinv B1 = I. Used by the
    design SDP's equality form (h2.py) to write the first m columns of G_j as V_j with
    B1_perp (A_j - lam I) V_j = 0, i.e. V_j = M_j H_j for some H_j, with
    N_j H_j = -B1_pinv (A_j - lam I) V_j (eq. (49))."""
    B1 = np.asarray(B1, float)
    n, m = B1.shape
    Q = scipy.linalg.null_space(B1.T).T  # (n-m, n), orthonormal rows
    return Q.reshape(n - m, n), np.linalg.pinv(B1)
