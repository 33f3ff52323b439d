"""Input normalization: a TSModel, a plant or plain arrays -> `System` (the one system type,
tsfm_jax/_system.py), and the checks of lam, channels and gains.

Every check here raises `ValueError` naming the argument, before any solver runs.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping

import numpy as np

from .._system import KEYS, System as System


def _loaded_class(module: str, name: str):
    """`module.name` if that module is already imported, else None. An object can only be
    an instance of a class whose module is loaded, so `isinstance` against the T-S model
    and plant classes needs no import of JAX here (the design layer stays JAX-free)."""
    mod = sys.modules.get(module)
    return getattr(mod, name, None) if mod is not None else None


def as_system(model, arg: str = "model") -> System:
    """Accept a `System`, a `fuzzy.TSModel` (its `to_system()`), a plant (`AbstractPlant`:
    its T-S model), or a mapping with keys A, B1, B2, C, D (and optionally "channels":
    {name: (z_rows, w_cols)}); 2-D matrices are read as a single rule. One validator:
    `System.from_arrays`."""
    if isinstance(model, System):
        return model
    plant_cls = _loaded_class("tsfm_jax.plants._base", "AbstractPlant")
    if plant_cls is not None and isinstance(model, plant_cls):
        model = model.ts_model()
    ts_cls = _loaded_class("tsfm_jax.fuzzy._model", "TSModel")
    if ts_cls is not None and isinstance(model, ts_cls):
        return model.to_system(arg)
    if isinstance(model, Mapping):
        missing = [k for k in KEYS if k not in model]
        if missing:
            raise ValueError(f"{arg}: missing key(s) {missing}; need A, B1, B2, C, D")
        return System.from_arrays(model, model.get("channels"), arg)
    raise ValueError(f"{arg}: expected a TSModel, a plant or a mapping with keys A, B1, B2, C, D, "
                     f"got {type(model).__name__}")


def check_rule_gains(sys: System, K, arg: str = "K") -> np.ndarray:
    """PDC gains K "r m n" for `sys` (a 2-D K is read as a single rule), finite."""
    K = np.asarray(K, dtype=float)
    if K.ndim == 2:
        K = K[None]
    if K.shape != (sys.r, sys.m, sys.n):
        raise ValueError(f"{arg}: expected shape (r, m, n) = {(sys.r, sys.m, sys.n)} (rules, inputs, states of the "
                         f"model), got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ValueError(f"{arg}: contains NaN or Inf entries")
    return K


def check_lam(lam, sys: System | None = None, arg: str = "lam") -> float:
    """lam must be a finite real < 0 and (given `sys`) a controllable mode of every
    (A_j, B1_j): rank [A_j - lam I, B1_j] = n (section 5)."""
    try:
        lam = float(lam)
    except (TypeError, ValueError):
        raise ValueError(f"{arg}: expected a real number, got {lam!r}") from None
    if not np.isfinite(lam):
        raise ValueError(f"{arg}: must be finite, got {lam}")
    if lam >= 0:
        raise ValueError(f"{arg}: the sliding pole must be negative (lam < 0), got {lam}")
    if sys is not None:
        n = sys.n
        for j in range(sys.r):
            Mj = np.hstack([sys.A[j] - lam * np.eye(n), sys.B1[j]])
            s = np.linalg.svd(Mj, compute_uv=False)
            if s[-1] <= 1e-10 * max(s[0], 1.0):
                raise ValueError(f"{arg}={lam} is an uncontrollable mode of (A[{j}], B1[{j}]): "
                                 f"rank [A_j - lam I, B1_j] < n={n}")
    return lam


def check_channels(sys: System, channels, bounds, arg: str = "channels") -> tuple[tuple[str, ...], dict[str, float]]:
    """Validate objective `channels` (names; `arg` in the messages) and `bounds` {name: gamma_max}."""
    if isinstance(channels, str):
        channels = (channels,)
    channels = tuple(channels) if channels is not None else ()
    bounds = dict(bounds or {})
    for c in channels:
        if c not in sys.channels:
            raise ValueError(f"{arg}: no channel named {c!r}; the model has "
                             f"{tuple(sys.channels)}")
    for c, b in bounds.items():
        if c not in sys.channels:
            raise ValueError(f"bounds: no channel named {c!r}; the model has "
                             f"{tuple(sys.channels)}")
        try:
            b = float(b)
        except (TypeError, ValueError):
            raise ValueError(f"bounds: bound for {c!r} is not a number: {b!r}") from None
        if not np.isfinite(b) or b <= 0:
            raise ValueError(f"bounds: bound for {c!r} must be finite and > 0, got {b}")
        bounds[c] = b
    both = set(channels) & set(bounds)
    if both:
        raise ValueError(f"{arg}/bounds: {sorted(both)} are both objective and bounded")
    if not channels and not bounds:
        raise ValueError(f"{arg}: need at least one objective or bounded channel")
    if len(set(channels)) != len(channels):
        raise ValueError(f"{arg}: duplicate names in {channels}")
    return channels, bounds
