"""The gains of a law from a Design, a dict with K, S, lam, or a list of those (a stack)."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np


def _get(design, name, required=True):
    if isinstance(design, dict):
        v = design.get(name)
    else:
        v = getattr(design, name, None)
    if v is None and required:
        raise ValueError(f"design: missing {name!r} (needs K, S, lam)")
    return v


def design_arrays(design) -> tuple[jnp.ndarray, jnp.ndarray | None, jnp.ndarray]:
    """(K, S, lam) as float64 JAX arrays from a Design, a dict or a list of either (stacked
    along a leading design axis: K "B r m n", S "B r m n", lam "B")."""
    if isinstance(design, Sequence) and not isinstance(design, (dict, str)):
        if len(design) == 0:
            raise ValueError("design: empty list of designs")
        parts = [design_arrays(d) for d in design]
        shapes = {tuple(p[0].shape) for p in parts}
        if len(shapes) > 1:
            raise ValueError(f"design: designs in a stack must have equal K shapes, got {sorted(shapes)}")
        K = jnp.stack([p[0] for p in parts])
        S = None if any(p[1] is None for p in parts) else jnp.stack([p[1] for p in parts])
        return K, S, jnp.stack([p[2] for p in parts])
    K, S, lam = _as_array(_get(design, "K"), "K"), _as_array(_get(design, "S", required=False), "S"), \
        _as_array(_get(design, "lam"), "lam")
    if K.ndim != 3:
        raise ValueError(f"design: K must be a stack of rule gains \"r m n\", got shape {tuple(K.shape)}")
    if S is not None and S.shape != K.shape:
        raise ValueError(f"design: S must have K's shape {tuple(K.shape)} (r m n), got {tuple(S.shape)}")
    if lam.ndim != 0:
        raise ValueError(f"design: lam must be a scalar, got shape {tuple(lam.shape)}")
    concrete = [v for v in (K, S) if v is not None and not isinstance(v, jax.core.Tracer)]
    if not all(bool(np.all(np.isfinite(np.asarray(v)))) for v in concrete):
        raise ValueError("design: K and S must be finite")
    return K, S, lam


def sliding_arrays(design, law: str):
    """(K, S, lam) of `design_arrays`, with S required (ValueError naming the law)."""
    K, S, lam = design_arrays(design)
    if S is None:
        raise ValueError(f"design: {law} needs the sliding matrices S")
    return K, S, lam


def _as_array(v, name: str):
    """float64 JAX array; JAX arrays (also traced ones, e.g. inside a refinement's jit) pass
    through unchanged, so a law can be built on traced gains. ValueError naming the key when
    `v` is not a numeric array (a malformed design file)."""
    if v is None:
        return None
    if isinstance(v, jax.Array):
        return v
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"design: {name} is not a numeric array ({e})") from None
    return jnp.asarray(a)
