"""`make_law`: a law from a Design by the name of its kind, read from the registry.

The kind names ("pdc", "smc", "tracking", and any law registered with
`tsfm_jax.registry.register("law", name, "module:Class")`) are what plants return from
`default_law()` and what the command line's --law takes; everything else is an object:

    make_law("smc", d)                                   # SlidingMode.from_design(d): eq. (24)
    make_law("smc", d, switch=ExactSwitch(), mixing=Blended())
    make_law("tracking", d)                              # the plant's tracking generator
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping

from .. import registry
from ..core.reference import ChainGenerator
from ._interface import AbstractLaw
from .gain import AbstractGain
from .mixing import AbstractMixing
from .smc import AbstractSlidingLaw
from .switch import AbstractSwitch

#: the law classes by kind name (plants' `default_law()`, `make_law`, the CLI's --law): a live
#: view of the registry's kind "law", so a law registered later is listed too
LAWS: Mapping[str, type[AbstractLaw]] = registry.Table("law")
#: the laws with sliding surfaces S (registry tag "sliding"; what `refine` trains through)
SLIDING_LAWS: Mapping[str, type[AbstractSlidingLaw]] = registry.Table("law", tag="sliding")


def law_class(kind: str) -> type[AbstractLaw]:
    """The law class registered as `kind`; ValueError naming `kind` for an unknown name, a
    row that is not an AbstractLaw subclass, or one whose "sliding" tag disagrees with the
    class (tagged iff an AbstractSlidingLaw)."""
    cls = registry.load("law", kind, "kind")
    target = registry.entry("law", kind).target
    if not (isinstance(cls, type) and issubclass(cls, AbstractLaw)):
        raise ValueError(f"kind: {kind!r} is registered as {target!r}, which is not an AbstractLaw subclass")
    sliding, tagged = issubclass(cls, AbstractSlidingLaw), kind in SLIDING_LAWS
    if sliding and not tagged:
        raise ValueError(f"kind: {kind!r} ({cls.__name__}) is an AbstractSlidingLaw; register it with "
                         f"tags=('sliding',)")
    if tagged and not sliding:
        raise ValueError(f"kind: {kind!r} ({cls.__name__}) is registered with the tag 'sliding' but is not an "
                         f"AbstractSlidingLaw")
    return cls


def make_law(kind: str, design, *, switch: AbstractSwitch | None = None, gain: AbstractGain | None = None,
             mixing: AbstractMixing | None = None, generator: ChainGenerator | None = None,
             ctrl_plant=None) -> AbstractLaw:
    """The law of kind `kind` for `design`: `LAWS[kind].from_design(design, ...)`; built in:
    "pdc" (`PDC`, eq. (6)), "smc" (`SlidingMode`, eqs. (12)-(13), (22)-(25)) and
    "tracking" (`Tracking`, eqs. (60)-(75)).

    design: a `Design`, a dict with K, S, lam (lists are fine), or a list of those (a stack
    of designs: a leading batch axis, for lambda sweeps). switch, gain, mixing: the parts of
    the sliding-mode laws; None takes the paper's defaults (`BoundaryLayer(0.01)`,
    `LemmaOneGain(margin=0.1, floor=0)`, `PerRule()` = eq. (24)); `mixing` is for "smc"
    only (the tracking law's eq. (75) is per rule). generator: the tracking law's
    desired-state generator (None: the plant's `tracking_generator()`). ctrl_plant: the
    plant the controller believes in (None: the simulated plant). A part given to a law
    whose `from_design` has no such keyword is a ValueError naming the part.
    """
    cls = law_class(kind)
    parts = {"switch": switch, "gain": gain, "mixing": mixing, "generator": generator}
    for name, v, base in (("switch", switch, AbstractSwitch), ("gain", gain, AbstractGain),
                          ("mixing", mixing, AbstractMixing), ("generator", generator, ChainGenerator)):
        if v is not None and not isinstance(v, base):
            raise ValueError(f"{name}: must be an {base.__name__}, got {v!r}")
    params = inspect.signature(cls.from_design).parameters
    open_ended = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    for name, v in parts.items():
        if v is not None and not open_ended and name not in params:
            raise ValueError(f"{name}: the {cls.__name__} law (kind {kind!r}) has no {name}, got {v!r}")
    given = {k: v for k, v in parts.items() if v is not None}
    return cls.from_design(design, ctrl_plant=ctrl_plant, **given)
