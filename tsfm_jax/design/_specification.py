"""The specification a design (or an analysis of fixed gains) was solved for (the record
lives in the bottom layer, core.specification, so plants can return one), and how a
`design` call's arguments and an optional specification combine."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .._aliases import renamed
from ..core.initial_set import InitialSet
from ..core.specification import FORMS, Specification

__all__ = ["DESIGN_FORMS", "FORMS", "Specification", "design_inputs"]

#: the forms `design` solves (an "analysis" specification records fixed gains' check)
DESIGN_FORMS = ("dilated", "common")


def design_inputs(where: str, objective, bounds, spec, options: dict, **keywords) -> tuple:
    """The objective, bounds and `keywords` (form, structured, relaxed, eps, peak,
    input_bound, initial_set; None: not given) of a `design` call, from its own arguments and an optional `spec`
    (Specification, or a deprecated dict; also accepted as the third positional argument
    in place of `objective`). `options` (the call's other keywords) loses a deprecated
    `channels=` (the objective channels; a DeprecationWarning). A spec's fields fill the
    keywords not given; a keyword that disagrees with the spec is a ValueError naming it,
    as is an objective or bounds given beside a spec, or a spec of form "analysis".
    Returns (objective, bounds, {keyword: value})."""
    if "channels" in options:
        renamed(where, "channels", stacklevel=4)
        if objective is not None:
            raise TypeError(f"{where}: got both 'channels' (deprecated) and 'objective'")
        objective = options.pop("channels")
    if isinstance(objective, (Specification, Mapping)):
        if spec is not None:
            raise ValueError(f"{where}: got a specification both as the objective argument and as spec=")
        objective, spec = None, objective
    out = dict(keywords)
    if spec is None:
        return objective, bounds, out
    spec = Specification.of(spec, "spec", stacklevel=5)
    if objective is not None or bounds is not None:
        raise ValueError("spec: given together with objective / bounds; put them in the Specification")
    if spec.form not in DESIGN_FORMS:
        raise ValueError(f"spec: form {spec.form!r} is not a design form ({DESIGN_FORMS}); an 'analysis' "
                         f"specification records a check of fixed gains (certify.certify_gains)")
    for k in ("form", "structured", "relaxed", "eps"):
        if k not in out:
            continue
        mine = getattr(spec, k)
        if out[k] is None:
            out[k] = mine
        elif mine is not None and not _same(out[k], mine):
            raise ValueError(f"{k}: {out[k]!r} disagrees with the spec's {k} {mine!r}")
    # the peak specification: the spec's where the call gives none; both given: must agree
    for k in ("peak", "input_bound", "initial_set"):
        if k not in out:
            continue
        mine = getattr(spec, k)
        if k == "peak":
            mine = tuple(mine) or None
        if out[k] is None:
            out[k] = mine
        elif mine is not None and _peak_key(k, out[k]) != _peak_key(k, mine):
            raise ValueError(f"{k}: {out[k]!r} disagrees with the spec's {k} {mine!r}")
    return (tuple(spec.objective) or None), dict(spec.bounds), out


def _peak_key(k, v):
    if k == "peak":
        return (v,) if isinstance(v, str) else tuple(v)
    if k == "input_bound":
        return tuple(float(x) for x in np.ravel(v))
    return repr(InitialSet.from_dict(v).to_dict())


def _same(a, b) -> bool:
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(np.allclose(np.ravel(x), np.ravel(y)) for x, y in zip(a, b, strict=True))
    return a == b
