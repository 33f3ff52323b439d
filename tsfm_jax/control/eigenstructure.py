"""Gains from the free eigenstructure entries, in JAX (eqs. (49)-(55), Lemma 3;
docs/METHOD.md sections 5 and 6).

These maps are differentiable, so a refinement can move the free entries (H_j, L_j, F_j)
by gradient steps while Lemma 3 (lambda is an eigenvalue of A_j + B1_j K_j of geometric
multiplicity m) keeps holding by construction.

Each function has a NumPy twin of the same name in the design layer
(tsfm_jax.synthesis: `structured_slack`, `gains_from_slack`, `gains_from_free`,
`surfaces_from_gains`, `surface_residual`); tests/test_twins.py checks that each pair agrees.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float


def structured_slack_jax(
    M: Float[Array, "r n m"],
    N: Float[Array, "r m m"],
    H: Float[Array, "r m m"],
    L: Float[Array, "r n nm"],
    F: Float[Array, "r m nm"],
) -> tuple[Float[Array, "r n n"], Float[Array, "r m n"]]:
    """G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eq. (50), Sigma_M / Sigma_N structure)."""
    G = jnp.concatenate([M @ H, L], axis=-1)
    Y = jnp.concatenate([N @ H, F], axis=-1)
    return G, Y


def gains_from_slack_jax(G: Float[Array, "r n n"], Y: Float[Array, "r m n"]) -> Float[Array, "r m n"]:
    """K_j = Y_j G_j^{-1} (eq. (51)), as a linear solve (K_j G_j = Y_j), not an inverse."""
    # K G = Y  <=>  G^T K^T = Y^T
    return jnp.swapaxes(jnp.linalg.solve(jnp.swapaxes(G, -1, -2), jnp.swapaxes(Y, -1, -2)), -1, -2)


def gains_from_free_jax(
    M: Float[Array, "r n m"],
    N: Float[Array, "r m m"],
    H: Float[Array, "r m m"],
    L: Float[Array, "r n nm"],
    F: Float[Array, "r m nm"],
) -> Float[Array, "r m n"]:
    """K_j = Y_j G_j^{-1} with G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eqs. (50), (55)).

    [M_j; N_j] spans null([A_j - lambda I, B1_j]); then (A_j + B1_j K_j) M_j H_j =
    lambda M_j H_j whenever G_j is invertible (Lemma 3). Works on one rule (no leading r
    axis) as well as on stacks. Computed as a linear solve (K_j G_j = Y_j), not an inverse.
    """
    return gains_from_slack_jax(*structured_slack_jax(M, N, H, L, F))


def surfaces_from_gains_jax(
    A: Float[Array, "r n n"],
    B1: Float[Array, "r n m"],
    K: Float[Array, "r m n"],
    lam: Float[Array, ""] | float,
) -> Float[Array, "r m n"]:
    """Sliding matrices S_j with S_j (A_j + B1_j K_j - lambda I) = 0 and S_j B1_j = I_m
    (eqs. (56)-(59), with the normalization of docs/METHOD.md section 6).

    Solves S_j [A_j + B1_j K_j - lambda I, B1_j] = [0, I_m] in the least-squares sense
    (exact when the left eigenspace of A_j + B1_j K_j at lambda has dimension m, e.g. for
    gains from `gains_from_free_jax`). Check the residual with `surface_residual_jax`.
    """
    n = A.shape[-1]
    m = B1.shape[-1]
    Acl = A + B1 @ K - lam * jnp.eye(n)
    Mat = jnp.concatenate([Acl, B1], axis=-1)  # (r, n, n+m)
    rhs = jnp.concatenate([jnp.zeros(Mat.shape[:-2] + (m, n)), jnp.broadcast_to(jnp.eye(m), Mat.shape[:-2] + (m, m))],
                          axis=-1)  # (r, m, n+m)
    # S Mat = rhs  <=>  Mat^T S^T = rhs^T  (least squares)
    MT = jnp.swapaxes(Mat, -1, -2)
    ST = jnp.linalg.pinv(MT) @ jnp.swapaxes(rhs, -1, -2)
    return jnp.swapaxes(ST, -1, -2)


def surface_residual_jax(A, B1, K, S, lam) -> Float[Array, " r"]:
    """||S_j (A_j + B1_j K_j - lambda I)||_2 per rule (0 when u_eq,j = K_j x exactly, eq. (57))."""
    n = A.shape[-1]
    R = S @ (A + B1 @ K - lam * jnp.eye(n))
    return jnp.linalg.norm(R, ord=2, axis=(-2, -1))
