"""Input normalization: a TSModel or plain arrays -> float64 NumPy rule stacks + channels.

Every check here raises `ValueError` naming the argument, before any solver runs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

_KEYS = ("A", "B1", "B2", "C", "D")


@dataclasses.dataclass(frozen=True)
class System:
    """Stacked rule matrices A (r,n,n), B1 (r,n,m), B2 (r,n,p), C (r,q,n), D (r,q,m) and
    the channels: name -> (z_rows, w_cols) (eq. (43))."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C: np.ndarray
    D: np.ndarray
    channels: dict[str, tuple[tuple[int, ...], tuple[int, ...]]]

    @property
    def r(self) -> int:
        return self.A.shape[0]

    @property
    def n(self) -> int:
        return self.A.shape[1]

    @property
    def m(self) -> int:
        return self.B1.shape[2]

    def channel(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(B2_psi (r,n,p_psi), C_psi (r,q_psi,n), D_psi (r,q_psi,m)) of channel `name`."""
        rows, cols = self.channels[name]
        return self.B2[:, :, list(cols)], self.C[:, list(rows), :], self.D[:, list(rows), :]


def as_system(model, arg: str = "model") -> System:
    """Accept a `TSModel`, a `System`, or a mapping with keys A, B1, B2, C, D (and optionally
    "channels": {name: (z_rows, w_cols)}); 2-D matrices are read as a single rule."""
    if isinstance(model, System):
        return model
    channels = None
    if hasattr(model, "numpy") and hasattr(model, "all_channels"):
        mats = model.numpy()
        channels = {ch.name: (tuple(ch.z_rows), tuple(ch.w_cols)) for ch in model.all_channels()}
    elif isinstance(model, Mapping):
        missing = [k for k in _KEYS if k not in model]
        if missing:
            raise ValueError(f"{arg}: missing key(s) {missing}; need A, B1, B2, C, D")
        mats = {}
        for k in _KEYS:
            try:
                mats[k] = np.asarray(model[k], dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"{arg}: {k} is not a numeric array ({e})") from None
        if model.get("channels") is not None:
            channels = {str(k): (tuple(int(a) for a in v[0]), tuple(int(b) for b in v[1]))
                        for k, v in dict(model["channels"]).items()}
    else:
        raise ValueError(f"{arg}: expected a TSModel or a mapping with keys A, B1, B2, C, D, "
                         f"got {type(model).__name__}")
    mats = {k: (v[None] if v.ndim == 2 else v) for k, v in mats.items()}
    for k, v in mats.items():
        if v.ndim != 3:
            raise ValueError(f"{arg}: {k} must be (r, rows, cols) or a single (rows, cols) "
                             f"matrix, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{arg}: {k} contains NaN or Inf entries")
    A, B1, B2, C, D = (mats[k] for k in _KEYS)
    r, n, n2 = A.shape
    if n != n2:
        raise ValueError(f"{arg}: A must be (r, n, n), got {A.shape}")
    m, p, q = B1.shape[2], B2.shape[2], C.shape[1]
    want = {"B1": (r, n, m), "B2": (r, n, p), "C": (r, q, n), "D": (r, q, m)}
    for k, shp in want.items():
        if mats[k].shape != shp:
            raise ValueError(f"{arg}: {k} has shape {mats[k].shape}, expected {shp} from "
                             f"A {A.shape}, B1 {B1.shape}, B2 {B2.shape}, C {C.shape}")
    if m > n:
        raise ValueError(f"{arg}: B1 has m={m} inputs > n={n} states")
    for j in range(r):
        if np.linalg.matrix_rank(B1[j]) < m:
            raise ValueError(f"{arg}: B1[{j}] does not have full column rank {m}")
    if channels is None:
        channels = {"z": (tuple(range(q)), tuple(range(p)))}
    for name, (rows, cols) in channels.items():
        if not rows or any(not 0 <= k < q for k in rows):
            raise ValueError(f"{arg}: channel {name!r} z_rows {rows} not in 0..{q - 1}")
        if not cols or any(not 0 <= k < p for k in cols):
            raise ValueError(f"{arg}: channel {name!r} w_cols {cols} not in 0..{p - 1}")
    return System(A, B1, B2, C, D, dict(channels))


def check_rule_gains(sys: System, K, arg: str = "K") -> np.ndarray:
    """PDC gains K "r m n" for `sys` (a 2-D K is read as a single rule), finite."""
    K = np.asarray(K, dtype=float)
    if K.ndim == 2:
        K = K[None]
    if K.shape != (sys.r, sys.m, sys.n):
        raise ValueError(f"{arg}: expected shape {(sys.r, sys.m, sys.n)}, got {K.shape}")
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


def check_channels(sys: System, channels, bounds) -> tuple[tuple[str, ...], dict[str, float]]:
    """Validate objective `channels` (names) and `bounds` {name: gamma_max}."""
    if isinstance(channels, str):
        channels = (channels,)
    channels = tuple(channels) if channels is not None else ()
    bounds = dict(bounds or {})
    for c in channels:
        if c not in sys.channels:
            raise ValueError(f"channels: no channel named {c!r}; the model has "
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
        raise ValueError(f"channels/bounds: {sorted(both)} are both objective and bounded")
    if not channels and not bounds:
        raise ValueError("channels: need at least one objective or bounded channel")
    if len(set(channels)) != len(channels):
        raise ValueError(f"channels: duplicate names in {channels}")
    return channels, bounds
