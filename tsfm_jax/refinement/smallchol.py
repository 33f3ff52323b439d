"""Cholesky factors and triangular solves of small batched matrices in plain XLA ops.

Why not `jnp.linalg.cholesky`: on the CPU, jaxlib's LAPACK kernels (potrf, trsm, getrf)
split a large enough batch (batch x cost >= 2e5 flops) over XLA's intra-op thread pool and
wait for the pieces on a blocking counter. Inside a compiled loop (a `while` thunk that
itself runs on that pool) the wait can deadlock: the process sits at 0% CPU in
`BlockUntilReady` for ever (jax/jaxlib 0.10.2; unchanged by
`--xla_cpu_multi_thread_eigen=false`). The barrier's Newton centring (a Hessian of 64
rule-pair Choleskies, a vectorized line search, a `fori_loop`) builds exactly such batches
on the 8-rule half-car. These loops are unrolled over the (small) matrix size, so every
operation is an ordinary XLA op with no custom call. They are meant for the small blocks of
the analysis LMIs (k up to a few tens): the unrolled program grows with k.

`cholesky(M)` returns NaN entries where M is not positive definite (the square root of a
non-positive pivot), as `jnp.linalg.cholesky` does, so a failed factor reads as infeasible.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def cholesky(M: Float[Array, "*batch k k"]) -> Float[Array, "*batch k k"]:
    """The lower Cholesky factor L (M = L L') of each symmetric "k k" matrix of M, column by
    column (only the lower triangle of M is read); NaN where M is not positive definite."""
    k = M.shape[-1]
    cols = []
    for j in range(k):
        s = M[..., j:, j]
        if j:
            Lprev = jnp.stack(cols, axis=-1)  # "*batch k j"
            s = s - jnp.einsum("...ia,...a->...i", Lprev[..., j:, :], Lprev[..., j, :])
        d = jnp.sqrt(s[..., :1])
        col = s / d
        cols.append(jnp.concatenate([jnp.zeros(M.shape[:-2] + (j,), M.dtype), col], axis=-1))
    return jnp.stack(cols, axis=-1)


@jax.custom_jvp
def logdet(M: Float[Array, "*batch k k"]) -> Float[Array, "*batch"]:
    """log det M of each positive definite "k k" matrix (by `cholesky`); NaN where M is not
    positive definite. Its derivative is given in closed form, d log det M = <M^-1, dM>
    (M^-1 = L^-T L^-1), so reverse-mode gradients do not run back through the unrolled
    factorization (a much smaller compiled program)."""
    return _logdet_of_factor(cholesky(M))


def _logdet_of_factor(L):
    return 2.0 * jnp.sum(jnp.log(jnp.diagonal(L, axis1=-2, axis2=-1)), axis=-1)


@logdet.defjvp
def _logdet_jvp(primals, tangents):
    (M,), (dM,) = primals, tangents
    L = cholesky(M)
    return _logdet_of_factor(L), jnp.sum(inverse_spd(L) * dM, axis=(-2, -1))


def solve_lower(L: Float[Array, "*batch k k"], B: Float[Array, "*batch k c"]) -> Float[Array, "*batch k c"]:
    """W with L W = B for lower triangular L (forward substitution, row by row)."""
    k = L.shape[-1]
    rows = []
    for i in range(k):
        r = B[..., i, :]
        if i:
            W = jnp.stack(rows, axis=-2)  # "*batch i c"
            r = r - jnp.einsum("...a,...ac->...c", L[..., i, :i], W)
        rows.append(r / L[..., i, i][..., None])
    return jnp.stack(rows, axis=-2)


def inverse_lower(L: Float[Array, "*batch k k"]) -> Float[Array, "*batch k k"]:
    """L^-1 of each lower triangular "k k" matrix (`solve_lower` of the identity)."""
    k = L.shape[-1]
    return solve_lower(L, jnp.broadcast_to(jnp.eye(k, dtype=L.dtype), L.shape))


def inverse_spd(L: Float[Array, "*batch k k"]) -> Float[Array, "*batch k k"]:
    """M^-1 = L^-T L^-1 of M = L L' from its lower Cholesky factor L."""
    Li = inverse_lower(L)
    return jnp.swapaxes(Li, -1, -2) @ Li


__all__ = ["cholesky", "inverse_lower", "inverse_spd", "logdet", "solve_lower"]
