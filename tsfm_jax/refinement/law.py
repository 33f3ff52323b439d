"""The law a refinement trains through: a sliding law (`control.AbstractSlidingLaw`: the
sliding-mode law of eqs. (22)-(25) or the tracking law of eqs. (60)-(75)) used as a
template. Its parts (switch, gain, mixing, generator, controller plant) stay; its gains K, S
and its lambda are replaced by the trained ones at every evaluation (`with_gains`), so
the template may be built from any design of the plant's shape:

    law = SlidingMode.from_design(design, switch=BoundaryLayer(0.05), gain=LemmaOneGain(0.2))
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import numpy as np

from ..control import LAWS, SLIDING_LAWS, AbstractSlidingLaw, make_law


def training_law(plant, design, law: AbstractSlidingLaw | None = None) -> AbstractSlidingLaw:
    """The template refine trains through: `law`, checked against the plant and the
    design's gain shape; None: `make_law(plant.default_law(), design)` (the package's
    default parts). ValueError naming `law` (or `plant` for a default law kind that has no
    sliding surface)."""
    if law is None:
        kind = plant.default_law()
        if kind not in SLIDING_LAWS:
            raise ValueError(f"plant: {type(plant).__name__}.default_law() is {kind!r}; refine trains through a "
                             f"sliding law ({', '.join(SLIDING_LAWS)}); pass law=")
        law = make_law(kind, design)
    elif not isinstance(law, AbstractSlidingLaw):
        raise ValueError(f"law: expected an AbstractSlidingLaw template (e.g. SlidingMode.from_design(design, "
                         f"switch=...)), got {type(law).__name__}")
    K = np.shape(design.K)
    if tuple(law.K.shape) != K or tuple(law.S.shape) != K or np.ndim(law.lam) != 0:
        raise ValueError(f"law: the template's gains K {tuple(law.K.shape)}, S {tuple(law.S.shape)} must have "
                         f"the design's shape {K} with a scalar lambda (one design, not a stack)")
    try:
        law.check(plant)
    except ValueError as e:
        raise ValueError(f"law: {e}") from None
    return law


def law_kind(law: AbstractSlidingLaw) -> str | None:
    """The kind name of `law` ("smc", "tracking"; control.LAWS), None for a class of its own
    (whose cost then cannot default to the plant's `default_cost(kind)`)."""
    return next((k for k, cls in LAWS.items() if type(law) is cls), None)


def with_gains(law: AbstractSlidingLaw, K, S, lam) -> AbstractSlidingLaw:
    """`law` with its gains K "r m n", S "r m n" and lambda replaced (traceable: the arrays
    may be JAX tracers inside a refinement's jit)."""
    return eqx.tree_at(lambda w: (w.K, w.S, w.lam), law, (K, S, lam))


def describe(v):
    """A JSON form of a law or one of its parts: eqx modules as {"type": class name, field:
    value, ...} (the gains K, S, lam left out), arrays as numbers or lists, anything else as
    its repr."""
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, (jax.Array, np.ndarray, np.generic)):
        a = np.asarray(v)
        return a.item() if a.ndim == 0 else a.tolist()
    if isinstance(v, eqx.Module):
        out = {"type": type(v).__name__}
        skip = ("K", "S", "lam") if isinstance(v, AbstractSlidingLaw) else ()
        for f in dataclasses.fields(v):
            if f.name not in skip:
                out[f.name] = describe(getattr(v, f.name))
        return out
    return repr(v)


__all__ = ["describe", "law_kind", "training_law", "with_gains"]
