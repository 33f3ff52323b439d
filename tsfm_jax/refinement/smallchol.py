"""Cholesky factors and triangular solves of small batched matrices in plain XLA ops.

Why not `jnp.linalg.cholesky`: on the CPU, jaxlib's LAPACK kernels (potrf, trsm, getrf)
split a large enough batch (batch x cost >= 2e5 flops) over XLA's intra-op thread pool and
wait for the pieces on a blocking counter. Inside a compiled loop (a `while` thunk that
itself runs on that pool) the wait can deadlock: the process sits at 0% CPU in
`BlockUntilReady` for ever (jax/jaxlib 0.10.2; unchanged by
`--xla_cpu_multi_thread_eigen=false`). The barrier's Newton centring (a Hessian of 64
rule-pair Choleskies, a vectorized line search, a `fori_loop`) builds exactly such batches
on the 8-rule half-car. Here every operation is an ordinary XLA op with no custom call.

Each factor or solve is one `lax.fori_loop` over the columns (rows) of the "k k" blocks,
whose body is a fixed handful of ops on the whole batch: the compiled program does not
grow with k. (An earlier version unrolled the loop in Python; the half-car's certified
refinement then spent about 60% of its XLA compile time on the unrolled factors, against
the same numbers to rounding.)

`cholesky(M)` returns NaN entries where M is not positive definite (the square root of a
non-positive pivot), as `jnp.linalg.cholesky` does, so a failed factor reads as infeasible.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Float


def cholesky(M: Float[Array, "*batch k k"]) -> Float[Array, "*batch k k"]:
    """The lower Cholesky factor L (M = L L') of each symmetric "k k" matrix of M, column by
    column (only the lower triangle of M is read); NaN where M is not positive definite.
    Column j of L is (M[:, j] - L L[j, :]') / sqrt(pivot) on rows >= j: the columns of L not
    yet computed are zero, so the product sums over the earlier columns only."""
    k = M.shape[-1]
    rows = jnp.arange(k)

    def column(j, L):
        Lj = lax.dynamic_index_in_dim(L, j, axis=-2, keepdims=False)  # row j of L, "*batch k"
        s = lax.dynamic_index_in_dim(M, j, axis=-1, keepdims=False) - jnp.einsum("...ia,...a->...i", L, Lj)
        d = jnp.sqrt(lax.dynamic_index_in_dim(s, j, axis=-1, keepdims=True))
        return lax.dynamic_update_index_in_dim(L, jnp.where(rows >= j, s / d, 0.0)[..., None], j, axis=-1)

    return lax.fori_loop(0, k, column, jnp.zeros_like(M))


@jax.custom_jvp
def logdet(M: Float[Array, "*batch k k"]) -> Float[Array, "*batch"]:
    """log det M of each positive definite "k k" matrix (by `cholesky`); NaN where M is not
    positive definite. Its derivative is given in closed form, d log det M = <M^-1, dM>
    (M^-1 = L^-T L^-1), so reverse-mode gradients do not run back through the
    factorization's loop (a much smaller compiled program)."""
    return _logdet_of_factor(cholesky(M))


def _logdet_of_factor(L):
    return 2.0 * jnp.sum(jnp.log(jnp.diagonal(L, axis1=-2, axis2=-1)), axis=-1)


@logdet.defjvp
def _logdet_jvp(primals, tangents):
    (M,), (dM,) = primals, tangents
    L = cholesky(M)
    return _logdet_of_factor(L), jnp.sum(inverse_spd(L) * dM, axis=(-2, -1))


def solve_lower(L: Float[Array, "*batch k k"], B: Float[Array, "*batch k c"]) -> Float[Array, "*batch k c"]:
    """W with L W = B for lower triangular L (forward substitution, row by row; the batch
    axes of L and B broadcast). Row i is (B[i] - L[i, :] W) / L[i, i]: the rows of W not yet
    computed are zero."""
    shape = jnp.broadcast_shapes(L.shape[:-2], B.shape[:-2]) + B.shape[-2:]
    B = jnp.broadcast_to(B, shape)

    def row(i, W):
        Li = lax.dynamic_index_in_dim(L, i, axis=-2, keepdims=False)  # row i of L, "*batch k"
        r = lax.dynamic_index_in_dim(B, i, axis=-2, keepdims=False) - jnp.einsum("...a,...ac->...c", Li, W)
        r = r / lax.dynamic_index_in_dim(Li, i, axis=-1, keepdims=True)
        return lax.dynamic_update_index_in_dim(W, r[..., None, :], i, axis=-2)

    return lax.fori_loop(0, L.shape[-1], row, jnp.zeros(shape, jnp.result_type(L, B)))


def inverse_lower(L: Float[Array, "*batch k k"]) -> Float[Array, "*batch k k"]:
    """L^-1 of each lower triangular "k k" matrix (`solve_lower` of the identity)."""
    k = L.shape[-1]
    return solve_lower(L, jnp.broadcast_to(jnp.eye(k, dtype=L.dtype), L.shape))


def inverse_spd(L: Float[Array, "*batch k k"]) -> Float[Array, "*batch k k"]:
    """M^-1 = L^-T L^-1 of M = L L' from its lower Cholesky factor L."""
    Li = inverse_lower(L)
    return jnp.swapaxes(Li, -1, -2) @ Li


__all__ = ["cholesky", "inverse_lower", "inverse_spd", "logdet", "solve_lower"]
