"""Small dense algebra for the laws, written out (unrolled) with custom derivatives
(`sum_sq` and the safe norms are in `tsfm_jax.core.signals`).

Inside the vmapped ODE step every operand is tiny ("m n" with m, n <= 8) and carries the
case axis. XLA on CPU runs each batched dot / reduction over such axes as a separate,
slow kernel (the blended sliding gain alone was ~40 % of a half-car step); the unrolled
multiply-adds below fuse into the surrounding elementwise loop (same sums up to
floating-point reassociation). Their derivatives are given as dots / whole-array
products, because the transpose of an unrolled slice is a pad per column.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def _zero(v):
    return isinstance(v, jax.custom_derivatives.SymbolicZero)


@jax.custom_jvp
def matvec(M: Float[Array, "*b p n"], x: Float[Array, " n"]) -> Float[Array, "*b p"]:
    """M @ x for a small static n (unrolled over n)."""
    acc = M[..., 0] * x[0]
    for k in range(1, x.shape[-1]):
        acc = acc + M[..., k] * x[k]
    return acc


def _matvec_jvp(primals, tangents):
    M, x = primals
    dM, dx = tangents
    out = matvec(M, x)
    # tangents (and so the reverse pass) as dots: the transpose of the unrolled slices
    # would be one pad per column
    parts = []
    if not _zero(dM):
        parts.append(dM @ x)
    if not _zero(dx):
        parts.append(M @ dx)
    if not parts:
        return out, jnp.zeros_like(out)
    return out, sum(parts[1:], parts[0])


matvec.defjvp(_matvec_jvp, symbolic_zeros=True)


def max_first(v: Float[Array, "r ..."]) -> Array:
    """max over the leading (small, static) axis (unrolled)."""
    acc = v[0]
    for i in range(1, v.shape[0]):
        acc = jnp.maximum(acc, v[i])
    return acc
