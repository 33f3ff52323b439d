"""Signal helpers shared by every layer: safe norms, the trapezoid rule, the reaching time.

The norms are NaN-free in value and derivative at 0 (the sliding-mode switch and the
metrics differentiate through sigma = 0). `sum_sq` is written out (unrolled) with a
custom derivative: inside the vmapped ODE step its operand is tiny ("m" <= 8) and carries
the case axis, and XLA on CPU runs a batched reduction over such an axis as a separate,
slow kernel, while the unrolled multiply-adds fuse into the surrounding loop.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


@jax.custom_jvp
def sum_sq(v: Float[Array, "*b m"]) -> Float[Array, "*b"]:
    """sum(v**2, axis=-1) for a small static last axis (unrolled)."""
    acc = v[..., 0] ** 2
    for k in range(1, v.shape[-1]):
        acc = acc + v[..., k] ** 2
    return acc


@sum_sq.defjvp
def _sum_sq_jvp(primals, tangents):
    (v,), (dv,) = primals, tangents
    return sum_sq(v), 2.0 * jnp.sum(v * dv, axis=-1)


def safe_sqrt(sq):
    """sqrt with a zero (finite) derivative at 0."""
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def safe_norm(v: Float[Array, "*b m"]) -> Float[Array, "*b"]:
    """||v|| over the last axis with a finite (zero) derivative at v = 0."""
    sq = sum_sq(v)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def trapezoid(y, t):
    """int y dt over the leading (time) axis of y."""
    dt = jnp.diff(t)
    return jnp.tensordot(dt, 0.5 * (y[1:] + y[:-1]), axes=1)


def reaching_time(t, sigma, tol):
    """First t_k with ||sigma(t_j)|| < tol for all j >= k (inf if none; Lemma 1)."""
    below = safe_norm(sigma) < tol
    stays = jnp.flip(jnp.cumprod(jnp.flip(below).astype(jnp.int32)).astype(bool))
    return jnp.where(jnp.any(stays), t[jnp.argmax(stays)], jnp.inf)
