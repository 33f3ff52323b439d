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
  rate_bounds=None: phi_k derived from the plant on the certified invariant ellipsoid of
  its region of validity (synthesis/rates.py); a certificate with this class holds only
  for trajectories that stay in that set (the region certificate says for which initial
  states and disturbances they do). `rate_source` records where phi came from.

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
    """V = x' (sum_k h_k P_k) x with |dh_k/dt| <= phi_k on the set the certificate covers.

    rate_bounds: None (phi_k derived from the plant on the region of validity, the
    default) or one bound phi_k >= 0 per membership function. rate_source: how they were
    obtained ("" with rate_bounds given: the user's claim, not checked; the derivation
    writes "sampled: ..." with the set and the sample count)."""

    name: ClassVar[str] = "membership"
    rate_bounds: tuple[float, ...] | None = None
    rate_source: str = ""

    def __post_init__(self):
        if not isinstance(self.rate_source, str):
            raise ValueError(f"rate_source: expected a string, got {self.rate_source!r}")
        if self.rate_bounds is None:
            if self.rate_source:
                raise ValueError("rate_source: given without rate_bounds")
            return
        try:
            v = np.atleast_1d(np.asarray(self.rate_bounds, dtype=float))
        except (TypeError, ValueError):
            raise ValueError(f"rate_bounds: expected numbers (one per membership), got {self.rate_bounds!r}") from None
        if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ValueError(f"rate_bounds: expected finite numbers >= 0, one per membership, got {self.rate_bounds!r}")
        object.__setattr__(self, "rate_bounds", tuple(float(x) for x in v))

    @property
    def holds_for(self) -> str:
        """Which trajectories a certificate of this class covers (the record's sentence)."""
        if self.rate_bounds is None:
            return "trajectories in the region of validity (rates not derived yet)"
        phi = ", ".join(f"{v:.4g}" for v in self.rate_bounds)
        src = self.rate_source or "given by the user, not checked"
        return (f"trajectories with w = 0 whose memberships vary no faster than |dh_k/dt| <= phi_k = [{phi}] "
                f"({src}); only while the state stays in that set")

    def __str__(self) -> str:
        if self.rate_bounds is None:
            return "MembershipDependent()"
        return "MembershipDependent(rate_bounds=(" + ", ".join(f"{v:.4g}" for v in self.rate_bounds) + "))"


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
        return MembershipDependent(rate_bounds=None if rb is None else tuple(rb),
                                   rate_source=str(d.get("rate_source") or ""))
    return LYAPUNOVS[kind]()
