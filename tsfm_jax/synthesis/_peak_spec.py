"""The checks of a peak specification (energy-to-peak channels, the input bound and its
initial set), beside `_system.check_channels`: each raises ValueError naming the argument,
before any solver runs."""

from __future__ import annotations

from ..core.initial_set import InitialSet
from ..core.specification import check_input_bound
from ._system import System


def check_peak_spec(sys: System, channels, bounds, peak, input_bound, initial_set):
    """-> (peak names, u_max tuple | None, InitialSet | None) for `sys` with objective
    `channels` and `bounds` (already checked)."""
    if isinstance(peak, str):
        peak = (peak,)
    peak = tuple(peak or ())
    names = tuple(channels) + tuple(bounds)
    for c in peak:
        if c not in sys.channels:
            raise ValueError(f"peak: no channel named {c!r}; the model has {tuple(sys.channels)}")
        if c not in names:
            raise ValueError(f"peak: channel {c!r} is neither an objective nor a bounded channel "
                             f"(objective {tuple(channels)}, bounded {tuple(bounds)})")
    if len(set(peak)) != len(peak):
        raise ValueError(f"peak: duplicate names in {peak}")
    if input_bound is None:
        if initial_set is not None:
            raise ValueError("initial_set: given without input_bound (the u_max it certifies)")
        iset = None
    else:
        input_bound = check_input_bound(input_bound, sys.m)
        if initial_set is None:
            raise ValueError("initial_set: required with input_bound (box vertices or an ellipsoid of initial "
                             "states; a plant may declare it: initial_set())")
        iset = InitialSet.from_dict(initial_set).check_states(sys.n)
    return peak, input_bound, iset
