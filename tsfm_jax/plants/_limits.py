"""Actuator limits of a plant: the eager check of `AbstractPlant.actuator_limits()`.

A plant declares its actuator limits as two "m" arrays (lo, hi), or None (no limits, the
default). The simulation then applies u_applied = clip(u, lo, hi) inside the vector field
(`tsfm_jax.sim`, opt-out `SimConfig.saturate`). Infinite entries leave an input (or one
side of it) unlimited. The limits are constants of the plant (computed from static fields,
or numbers): they are read eagerly here, before any JIT.
"""

from __future__ import annotations

import numpy as np


def checked_actuator_limits(plant, m: int | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) of `plant.actuator_limits()` as float64 "m" arrays, or None when the plant
    declares none. Eager; one ValueError line naming the plant and `actuator_limits()` for:
    not a pair, not 1-D, lo and hi of different lengths, a length other than m (when m is
    given: the number of inputs), a NaN entry, or lo >= hi for some input."""
    name = type(plant).__name__
    where = f"{name}: actuator_limits()"
    lims = plant.actuator_limits()
    if lims is None:
        return None
    if not isinstance(lims, (tuple, list)) or len(lims) != 2:
        raise ValueError(f"{where}: must return None or a pair (lo, hi) of 'm' arrays, got {type(lims).__name__}")
    try:
        lo, hi = (np.asarray(v, dtype=float) for v in lims)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: lo and hi must be arrays of numbers ({e})") from None
    lo, hi = np.atleast_1d(lo), np.atleast_1d(hi)
    if lo.ndim != 1 or hi.ndim != 1:
        raise ValueError(f"{where}: lo and hi must be 1-D 'm' arrays, got shapes {lo.shape} and {hi.shape} "
                         f"(the limits are constants of the plant, not of a batched parameter)")
    if lo.shape != hi.shape:
        raise ValueError(f"{where}: lo has {lo.size} entries and hi {hi.size}; give one pair per input")
    if m is not None and lo.size != int(m):
        raise ValueError(f"{where}: {lo.size} limit pair(s), but the plant has m = {int(m)} input(s)")
    for side, a in (("lo", lo), ("hi", hi)):
        if np.any(np.isnan(a)):
            raise ValueError(f"{where}: {side}[{int(np.flatnonzero(np.isnan(a))[0])}] is NaN (use -inf / inf "
                             f"for an unlimited input)")
    bad = np.flatnonzero(~(lo < hi))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"{where}: input {k}: lo = {lo[k]:g} >= hi = {hi[k]:g}; need lo < hi")
    return lo, hi
