"""Scalar knobs of the law parts (width, margin, floor): stored as float arrays, checked when
concrete.

Array leaves (not Python floats) so that a new value does not recompile a jitted
simulation and the knob can be differentiated or batched (a leading design axis, like the
gains). The check is skipped for traced values (a part built inside `jit`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def scalar(v) -> jax.Array:
    """v as a float JAX array (traced values pass through)."""
    if isinstance(v, jax.Array) and jnp.issubdtype(v.dtype, jnp.floating):
        return v
    return jnp.asarray(v, dtype=float)


def check_scalar(name: str, v, *, positive: bool) -> None:
    """ValueError naming `name` unless every entry of v is finite and > 0 (`positive`) or
    >= 0; nothing for traced values."""
    if isinstance(v, jax.core.Tracer):
        return
    a = np.asarray(v)
    bad = ~np.isfinite(a) | ((a <= 0) if positive else (a < 0))
    if np.any(bad):
        raise ValueError(f"{name}: must be finite and {'> 0' if positive else '>= 0'}, got {a.tolist()}")
