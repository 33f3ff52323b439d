"""Which Lyapunov function a certificate uses: the Lyapunov classes.

The H2 and peak certificates of the package prove V(x) = x' P x decreasing along the
closed loop, with P = X^-1 in the design LMIs (Lemma 2). The class says how X may depend
on the memberships h:

- `Common()`: one X for every rule, V = x' X^-1 x; valid however fast h varies. The
  paper's, and the default.
- `ParameterDependent()`: X(h) = sum_i h_i X_i, for models whose premises are constant
  uncertain parameters (Example 2's masses): h does not vary in time, so no derivative
  term appears, and the certificate holds for each parameter value in the box.
- `MembershipDependent(rate_bounds=None)`: a fuzzy Lyapunov function
  V = x' (sum_k h_k P_k) x for premises that depend on the state (Tanaka, Hori and Wang
  2003), whose derivative term sum_k (dh_k/dt) P_k is bounded with |dh_k/dt| <= phi_k.
  rate_bounds=None: phi_k derived from the plant on its sector region; a certificate with
  this class holds only while the state stays in the region (the region certificate says
  for which initial states and disturbances it does).

A relaxation (core/relaxation.py) reduces the rule sums of each class: two-fold sums for
`Common` (pairs (i, j) of plant rule and gain), and for `ParameterDependent` with X_i
attached to the plant rule i; three-fold where the Lyapunov index is free.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np


@dataclasses.dataclass(frozen=True)
class AbstractLyapunov:
    """How the certificate's Lyapunov matrix depends on the memberships."""

    name: ClassVar[str] = ""

    def to_dict(self) -> dict:
        return {"kind": self.name, **{k: (list(v) if isinstance(v, tuple) else v)
                                      for k, v in dataclasses.asdict(self).items()}}

    def __str__(self) -> str:
        args = ", ".join(f"{k}={v}" for k, v in dataclasses.asdict(self).items() if v is not None)
        return f"{type(self).__name__}({args})"


@dataclasses.dataclass(frozen=True)
class Common(AbstractLyapunov):
    """One X for every rule (V = x' X^-1 x)."""

    name: ClassVar[str] = "common"


@dataclasses.dataclass(frozen=True)
class ParameterDependent(AbstractLyapunov):
    """X(h) = sum_i h_i X_i with h constant in time (premises that are uncertain
    parameters, not states)."""

    name: ClassVar[str] = "parameter"


@dataclasses.dataclass(frozen=True)
class MembershipDependent(AbstractLyapunov):
    """V = x' (sum_k h_k P_k) x with |dh_k/dt| <= phi_k on the region.

    rate_bounds: None (phi_k derived from the plant on its sector region, the default) or
    one bound phi_k >= 0 per membership function (the user's claim, recorded as such)."""

    name: ClassVar[str] = "membership"
    rate_bounds: tuple[float, ...] | None = None

    def __post_init__(self):
        if self.rate_bounds is None:
            return
        try:
            v = np.atleast_1d(np.asarray(self.rate_bounds, dtype=float))
        except (TypeError, ValueError):
            raise ValueError(f"rate_bounds: expected numbers (one per membership), got {self.rate_bounds!r}") from None
        if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ValueError(f"rate_bounds: expected finite numbers >= 0, one per membership, got {self.rate_bounds!r}")
        object.__setattr__(self, "rate_bounds", tuple(float(x) for x in v))


LYAPUNOVS: dict[str, type[AbstractLyapunov]] = {c.name: c for c in (Common, ParameterDependent, MembershipDependent)}


def lyapunov_from_name(text: str, arg: str = "lyapunov") -> AbstractLyapunov:
    """`common`, `parameter` or `membership` (the CLI's spelling) as an object."""
    if not isinstance(text, str) or text.strip().lower() not in LYAPUNOVS:
        raise ValueError(f"{arg}: expected one of {', '.join(LYAPUNOVS)}, got {text!r}")
    return LYAPUNOVS[text.strip().lower()]()


def lyapunov_from_dict(d: dict | None) -> AbstractLyapunov:
    """`AbstractLyapunov.to_dict`'s document (None: the default `Common()`)."""
    if d is None:
        return Common()
    kind = d.get("kind")
    if kind not in LYAPUNOVS:
        raise ValueError(f"lyapunov: unknown kind {kind!r} (expected one of {sorted(LYAPUNOVS)})")
    if kind == "membership":
        rb = d.get("rate_bounds")
        return MembershipDependent(rate_bounds=None if rb is None else tuple(rb))
    return LYAPUNOVS[kind]()
