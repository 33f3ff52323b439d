"""`make_law`: a law from a Design (or a dict with K, S, lam), and stacks of designs."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..core.reference import ChainGenerator, example1_generator
from ._interface import AbstractLaw
from .pdc import PDC
from .smc import FORMS, SlidingMode
from .switch import SWITCHES
from .tracking import Tracking

KINDS = ("pdc", "smc", "tracking")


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
    K, S, lam = _as_array(_get(design, "K")), _as_array(_get(design, "S", required=False)), \
        _as_array(_get(design, "lam"))
    concrete = [v for v in (K, S) if v is not None and not isinstance(v, jax.core.Tracer)]
    if not all(bool(np.all(np.isfinite(np.asarray(v)))) for v in concrete):
        raise ValueError("design: K and S must be finite")
    return K, S, lam


def _as_array(v):
    """float64 JAX array; JAX arrays (also traced ones, e.g. inside a refinement's jit) pass
    through unchanged, so `make_law` can be called on traced gains."""
    if v is None:
        return None
    if isinstance(v, jax.Array):
        return v
    return jnp.asarray(np.asarray(v, dtype=float))


def make_law(kind: str, design, *, switch: str = "boundary", eps: float = 1e-2, ctrl_plant=None,
             form: str = "blended", margin: float = 0.1, eta: float = 0.0,
             generator: ChainGenerator | None = None) -> AbstractLaw:
    """Build a law: kind "pdc" (eq. (6)), "smc" (eqs. (12)-(13), (22)-(25); `form` "rule" is
    eq. (24), the paper's per-rule switch that the CLI and `reproduce` use; "blended" is the
    switch -rho S(h)x / ||S(h)x||, the default here for code written against it) or
    "tracking" (eqs. (60)-(75); `generator` defaults to Example 1's).

    design: a `Design`, a dict with K, S, lam (lists are fine), or a list of those (a stack
    of designs: a leading batch axis, for lambda sweeps). eps: boundary-layer width
    (switch="boundary"); margin, eta: rho = (1 + margin) max_i ||S_i B1_i g(x)|| + eta.
    ctrl_plant: the plant the controller believes in (None: the simulated plant).
    """
    if kind not in KINDS:
        raise ValueError(f"kind: must be one of {KINDS}, got {kind!r}")
    if switch not in SWITCHES:
        raise ValueError(f"switch: must be one of {SWITCHES}, got {switch!r}")
    if form not in FORMS:
        raise ValueError(f"form: must be one of {FORMS}, got {form!r}")
    for name, v in (("eps", eps), ("margin", margin), ("eta", eta)):
        if not np.isfinite(v) or v < 0 or (name == "eps" and v == 0):
            raise ValueError(f"{name}: must be finite and {'> 0' if name == 'eps' else '>= 0'}, got {v}")
    K, S, lam = design_arrays(design)
    if kind == "pdc":
        return PDC(K=K, lam=lam, ctrl_plant=ctrl_plant)
    if S is None:
        raise ValueError(f"design: kind {kind!r} needs the sliding matrices S")
    common = dict(K=K, S=S, lam=lam, eps=jnp.asarray(eps), margin=jnp.asarray(margin),
                  eta=jnp.asarray(eta), switch=switch, ctrl_plant=ctrl_plant)
    if kind == "smc":
        return SlidingMode(form=form, **common)
    return Tracking(generator=example1_generator() if generator is None else generator, **common)
