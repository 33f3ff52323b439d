"""Guards that keep a refinement step meaningful: G_j invertible (Lemma 3 needs it) and
every rule-pair loop A_i + B1_i K_j Hurwitz; and the pair loops' squared H2 norms (the
quantity the analysis LMI of eqs. (29)-(31) bounds), all in JAX.

Each guard comes as a raw measure (for the accept/reject test of the loop and the report)
and a smooth penalty that is exactly 0 inside the guarded region.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def cond_numbers(G: Float[Array, "r n n"]) -> Float[Array, " r"]:
    """2-norm condition number of each G_j (eq. (50)); Lemma 3 needs G_j invertible."""
    s = jnp.linalg.svd(G, compute_uv=False)
    return s[..., 0] / s[..., -1]


def cond_penalty(G: Float[Array, "r n n"], cond_max: float) -> Float[Array, ""]:
    """sum_j relu(log cond(G_j) - log cond_max)^2: zero while every cond(G_j) <= cond_max."""
    return jnp.sum(jax.nn.relu(jnp.log(cond_numbers(G)) - jnp.log(cond_max)) ** 2)


def pair_closed_loops(A: Float[Array, "r n n"], B1: Float[Array, "r n m"],
                      K: Float[Array, "r m n"]) -> Float[Array, "r r n n"]:
    """A_i + B1_i K_j for every ordered pair (i, j) (index [i, j])."""
    return A[:, None] + jnp.einsum("ink,jkl->ijnl", B1, K)


@jax.custom_jvp
def abscissa(A: Float[Array, "n n"]) -> Float[Array, ""]:
    """Spectral abscissa max Re eig(A).

    Its derivative is that of the rightmost eigenvalue lambda_k alone, Re (V^-1 dA V)_kk
    (A = V diag(w) V^-1). JAX's own eigvals derivative divides by every gap w_i - w_j, so
    it is NaN whenever A has a repeated eigenvalue anywhere, which Lemma 3 makes the rule
    for the own loops (lam of multiplicity m)."""
    return jnp.max(jnp.real(jnp.linalg.eigvals(A)))


@abscissa.defjvp
def _abscissa_jvp(primals, tangents):
    (A,), (dA,) = primals, tangents
    w, V = jnp.linalg.eig(A)
    k = jnp.argmax(jnp.real(w))
    vk = V[:, k]
    uk = jnp.linalg.solve(V.T, jnp.eye(A.shape[-1], dtype=V.dtype)[k])  # row k of V^-1
    dlam = uk @ dA.astype(V.dtype) @ vk
    return jnp.real(w[k]), jnp.real(dlam)


def pair_abscissa_jax(A, B1, K) -> Float[Array, "r r"]:
    """Spectral abscissa max Re eig(A_i + B1_i K_j) of every pair loop (index [i, j])."""
    Acl = pair_closed_loops(A, B1, K)
    return jax.vmap(jax.vmap(abscissa))(Acl)


def stability_penalty(alpha: Float[Array, "r r"], margin: float) -> Float[Array, ""]:
    """sum_ij relu((alpha_ij + margin) / margin)^2, alpha_ij the pair abscissa
    (`pair_abscissa_jax`): zero while every pair loop has its eigenvalues left of -margin."""
    return jnp.sum(jax.nn.relu((alpha + margin) / margin) ** 2)


def lyapunov(A: Float[Array, "n n"], Q: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """P with A P + P A' + Q = 0, by the Kronecker linear solve (I (x) A + A (x) I) vec P =
    -vec Q (n^2 unknowns; fine for n <= 8). Differentiable; meaningful for Hurwitz A."""
    n = A.shape[-1]
    eye = jnp.eye(n, dtype=A.dtype)
    big = jnp.kron(eye, A) + jnp.kron(A, eye)
    P = jnp.linalg.solve(big, -Q.reshape(-1)).reshape(n, n)
    return 0.5 * (P + P.T)


def h2_squared_jax(Acl: Float[Array, "n n"], B2: Float[Array, "n p"], Ccl: Float[Array, "q n"]) -> Float[Array, ""]:
    """Squared H2 norm trace(Ccl Wc Ccl') with Acl Wc + Wc Acl' + B2 B2' = 0 (no feedthrough);
    JAX twin of design.h2_squared (meaningful for Hurwitz Acl; the NumPy twin returns inf
    otherwise)."""
    W = lyapunov(Acl, B2 @ B2.T)
    return jnp.trace(Ccl @ W @ Ccl.T)


def pair_h2_squared_jax(A, B1, B2, C, D, K) -> Float[Array, "r r"]:
    """Squared H2 norm of every frozen pair loop (A_i + B1_i K_j, B2_i, C_i + D_i K_j)
    (index [i, j]); the analysis LMI's gamma (eqs. (29)-(31)) bounds their maximum.
    B2 "r n p", C "r q n", D "r q m": one channel's rows and columns (eq. (43))."""
    Acl = pair_closed_loops(A, B1, K)
    Ccl = C[:, None] + jnp.einsum("iqm,jmn->ijqn", D, K)
    B2b = jnp.broadcast_to(B2[:, None], Acl.shape[:2] + B2.shape[1:])
    return jax.vmap(jax.vmap(h2_squared_jax))(Acl, B2b, Ccl)




def lam_residuals_jax(A, B1, K, lam: float, m: int) -> tuple[Float[Array, " r"], Float[Array, " r"]]:
    """Lemma 3 test per rule (JAX twin of design.lam_residuals): (m-th smallest, (m+1)-th smallest) singular value of
    A_j + B1_j K_j - lam I, both relative to max(||.||_2, 1). Multiplicity m <=> the first
    is ~0 (rounding) and the second is not."""
    n = A.shape[-1]
    s = jnp.linalg.svd(A + B1 @ K - lam * jnp.eye(n), compute_uv=False)
    scale = jnp.maximum(s[..., 0], 1.0)
    return s[..., n - m] / scale, s[..., n - m - 1] / scale
