"""The specification a design is solved for (the record lives in the bottom layer,
core.specification, so plants can return one) and how it meets its model: `resolve` fills
in what the model decides (its default specification, the default objective, its peak
marks and initial set) and checks what needs the model, before any solver runs."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from ..core.specification import FORMS, Specification
from ._peak_spec import check_peak_spec
from ._relax import check_model_lyapunov
from ._system import System, check_channels

__all__ = ["DESIGN_FORMS", "FORMS", "Specification", "resolve"]

#: the forms `design` solves (an "analysis" specification records fixed gains' check)
DESIGN_FORMS = ("dilated", "common")


def default_spec(model) -> Specification:
    """The specification of a call without one: the plant's `design_spec()` when the model
    has one, else `Specification()` (the model's only channel)."""
    hook = getattr(model, "design_spec", None)
    if not callable(hook):
        return Specification()
    spec = hook()
    if not isinstance(spec, Specification):
        raise ValueError(f"{type(model).__name__}.design_spec(): expected a Specification, got {type(spec).__name__}")
    return spec


def default_objective(sys: System, objective: tuple[str, ...] | None, bounds) -> tuple[str, ...]:
    """The objective channels: as given (() too: a feasibility problem), else (None) the
    model's only channel or its only channel not in `bounds`; else ValueError."""
    if objective is not None:
        return tuple(objective)
    if bounds:
        free = tuple(c for c in sys.channels if c not in bounds)
        if len(free) == 1:
            return free
    if len(sys.channels) == 1:
        return tuple(sys.channels)
    raise ValueError(f"objective: the model has several channels {tuple(sys.channels)}; choose the objective "
                     f"channel(s) (and optionally bounds for others) in the Specification")


def model_peak_marks(model) -> tuple[str, ...]:
    """The channels a model marks as peak channels: a plant's or TSModel's channels with
    `peak=True` (a model file's "peak": true), a mapping's "peak" list; () otherwise."""
    if isinstance(model, Mapping):
        v = model.get("peak") or ()
        return (v,) if isinstance(v, str) else tuple(v)
    ts = getattr(model, "ts_model", None)
    if callable(ts):
        model = ts()
    chans = getattr(model, "all_channels", None)
    if not callable(chans):
        return ()
    return tuple(ch.name for ch in chans() if getattr(ch, "peak", False))


def resolve(model, sys: System, spec: Specification | None, constant_premises: bool | None = None) -> Specification:
    """`spec` (None: `default_spec(model)`) with the objective, the peak channels (None:
    the model's marks among the specified channels) and the initial set (None with an input
    bound: the plant's `initial_set()`) filled in, and checked against `sys` (the model's
    `as_system`): ValueError naming the field. constant_premises: whether the model's
    premises are constant parameters (None: read from `model`; what `ParameterDependent()`
    needs)."""
    if spec is None:
        spec = default_spec(model)
    if not isinstance(spec, Specification):
        raise ValueError(f"spec: expected a Specification, got {type(spec).__name__}")
    if spec.form not in DESIGN_FORMS:
        raise ValueError(f"spec: form {spec.form!r} is not a design form ({DESIGN_FORMS}); an 'analysis' "
                         f"specification records a check of fixed gains (certify.certify_gains)")
    check_model_lyapunov(model, spec.lyapunov, constant_premises)
    objective = default_objective(sys, spec.objective, spec.bounds)
    objective, bounds = check_channels(sys, objective, spec.bounds, "objective")
    peak = spec.peak
    if peak is None:
        used = set(objective) | set(bounds)
        peak = tuple(c for c in model_peak_marks(model) if c in used)
    iset = spec.initial_set
    if spec.input_bound is not None and iset is None:
        hook = getattr(model, "initial_set", None)
        if callable(hook):
            iset = hook()
    peak, input_bound, iset = check_peak_spec(sys, objective, bounds, peak, spec.input_bound, iset)
    region = spec.region
    if region is not None:
        from .region import resolved

        region = resolved(model, region)
        if region.faces.n != sys.n:
            raise ValueError(f"region: faces of dimension {region.faces.n}, the model has n={sys.n} states")
    out = dataclasses.replace(spec, objective=objective, bounds=bounds, peak=peak, input_bound=input_bound,
                              initial_set=iset, region=region)
    check_alternation(out)
    return out


def check_alternation(spec) -> None:
    """ValueError naming `alternations` when the resolved `spec` asks for alternations the
    K-step does not carry (synthesis/alternation.py; before any solve)."""
    if not spec.alternations:
        return
    what = ("structured=False (the K-step keeps Lemma 3's K_j M_j = N_j)" if not spec.structured else
            f"peak channels {tuple(spec.peak)}" if spec.peak else
            "an input bound" if spec.input_bound is not None else
            "a region of validity" if spec.region is not None else
            "no objective channel (a feasibility problem has nothing to decrease)" if not spec.objective else None)
    if what is not None:
        raise ValueError(f"alternations: the alternating gain and Lyapunov steps carry structured H2 channels "
                         f"only; this specification has {what}")
