"""`make_law`: a law from a Design by the name of its kind, and the one table of law kinds.

The kind names ("pdc", "smc", "tracking") are what plants return from `default_law()`
and what the command line's --law takes; everything else is an object:

    make_law("smc", d)                                   # SlidingMode.from_design(d): eq. (24)
    make_law("smc", d, switch=ExactSwitch(), form=Blended())
    make_law("tracking", d)                              # the plant's tracking generator
"""

from __future__ import annotations

from .. import _aliases
from ..core.reference import ChainGenerator
from ._interface import AbstractLaw
from .form import FORM_NAMES, AbstractForm, form_named
from .gain import AbstractGain, LemmaOneGain
from .pdc import PDC
from .smc import AbstractSlidingLaw, SlidingMode
from .switch import SWITCH_NAMES, AbstractSwitch, switch_named
from .tracking import Tracking

#: the law kinds by name: the one table (plants' `default_law()`, `make_law`, the CLI's --law)
LAWS: dict[str, type[AbstractLaw]] = {"pdc": PDC, "smc": SlidingMode, "tracking": Tracking}
#: every kind name
LAW_KINDS: tuple[str, ...] = tuple(LAWS)
#: the kinds with sliding surfaces S (what `refine` trains through)
SLIDING_LAW_KINDS: tuple[str, ...] = tuple(k for k, c in LAWS.items() if issubclass(c, AbstractSlidingLaw))

_MISSING = object()


def _legacy_parts(switch, form, gain, eps, margin, eta):
    """Parts from the earlier keywords (switch / form strings, eps, margin, eta), each one
    warning through the alias table; the same law as the old spelling."""
    where = "make_law"
    if eps is not _MISSING:
        _aliases.renamed(where, "eps", stacklevel=4)
        if isinstance(switch, AbstractSwitch):
            raise TypeError("make_law: got both eps= (deprecated) and a switch object; set eps in BoundaryLayer(eps)")
    if isinstance(switch, str):
        if switch not in SWITCH_NAMES:
            switch_named(switch)  # the ValueError naming `switch`
        _aliases.renamed(where, f"switch={switch!r}", stacklevel=4)
        switch = switch_named(switch, *(() if eps is _MISSING else (eps,)))
    elif switch is None and eps is not _MISSING:
        switch = switch_named("boundary", eps)
    if isinstance(form, str):
        if form not in FORM_NAMES:
            form_named(form)  # the ValueError naming `form`
        _aliases.renamed(where, f"form={form!r}", stacklevel=4)
        form = form_named(form)
    if margin is not _MISSING or eta is not _MISSING:
        kw = {}
        if margin is not _MISSING:
            _aliases.renamed(where, "margin", stacklevel=4)
            kw["margin"] = margin
        if eta is not _MISSING:
            _aliases.renamed(where, "eta", stacklevel=4)
            kw["floor"] = eta
        if gain is not None:
            raise TypeError("make_law: got both margin= / eta= (deprecated) and gain=; set them in LemmaOneGain")
        gain = LemmaOneGain(**kw)
    return switch, form, gain


def make_law(kind: str, design, *, switch: AbstractSwitch | None = None, gain: AbstractGain | None = None,
             form: AbstractForm | None = None, generator: ChainGenerator | None = None, ctrl_plant=None,
             eps=_MISSING, margin=_MISSING, eta=_MISSING) -> AbstractLaw:
    """The law of kind `kind` for `design`: "pdc" (`PDC`, eq. (6)), "smc" (`SlidingMode`,
    eqs. (12)-(13), (22)-(25)) or "tracking" (`Tracking`, eqs. (60)-(75)).

    design: a `Design`, a dict with K, S, lam (lists are fine), or a list of those (a stack
    of designs: a leading batch axis, for lambda sweeps). switch, gain, form: the parts of
    the sliding-mode laws; None takes the paper's defaults (`BoundaryLayer(0.01)`,
    `LemmaOneGain(margin=0.1, floor=0)`, `PerRule()` = eq. (24)); `form` is for "smc" only
    (the tracking law's eq. (75) is per rule). generator: the tracking law's desired-state
    generator (None: the plant's `tracking_generator()`). ctrl_plant: the plant the
    controller believes in (None: the simulated plant).

    Deprecated (a DeprecationWarning naming the new spelling; the same law): switch /
    form as strings ("boundary", "exact"; "rule", "blended"), eps= (BoundaryLayer(eps)),
    margin= and eta= (LemmaOneGain(margin=, floor=)).
    """
    if kind not in LAWS:
        raise ValueError(f"kind: must be one of {LAW_KINDS}, got {kind!r}")
    # parts given as objects that this kind has no place for are a mistake; the deprecated
    # spellings keep their old meaning (ignored where the kind has no such part)
    unused = {"pdc": ("switch", "gain", "form"), "smc": (), "tracking": ("form",)}[kind]
    for name, v in (("switch", switch), ("gain", gain), ("form", form)):
        if name in unused and v is not None and not isinstance(v, str):
            raise ValueError(f"{name}: the {LAWS[kind].__name__} law has no {name}, got {v!r}")
    if generator is not None and kind != "tracking":
        raise ValueError(f"generator: only the tracking law has a desired-state generator (kind {kind!r})")
    switch, form, gain = _legacy_parts(switch, form, gain, eps, margin, eta)
    for name, v, cls in (("switch", switch, AbstractSwitch), ("gain", gain, AbstractGain),
                         ("form", form, AbstractForm)):
        if v is not None and not isinstance(v, cls):
            raise ValueError(f"{name}: must be an {cls.__name__}, got {v!r}")
    if kind == "pdc":
        return PDC.from_design(design, ctrl_plant=ctrl_plant)
    if kind == "smc":
        return SlidingMode.from_design(design, switch=switch, gain=gain, form=form, ctrl_plant=ctrl_plant)
    return Tracking.from_design(design, generator=generator, switch=switch, gain=gain, ctrl_plant=ctrl_plant)
