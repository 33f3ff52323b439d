"""The certificate: what was checked a posteriori on a design's returned numbers, as typed
records whose `verified` is DERIVED from the checked numbers (never stored, never set by
hand). `reasons` names every clause that fails; `verified` is `not reasons`.

Clauses (docs/METHOD.md sections 3-6; docs/READING.md #4, #16):
- solver: the status carries a point (cvxpy.settings.SOLUTION_PRESENT; solver.py);
- per channel: every LMI block of the solved form is definite on the returned point
  (margins > 0, lmi.definiteness_margin); the true norm of every frozen pair loop (when
  the form certifies pairs) and of the blended loop on a membership grid is <= gamma
  (1 + H2_RTOL); a bounded channel's gamma is <= its bound (1 + H2_RTOL);
- Lemma 3 (when required): lam is an eigenvalue of each rule's own loop A_j + B1_j K_j of
  geometric multiplicity m (singular values, relative tolerance LAM_RTOL);
- stability: every checked loop (pairs, or the blended grid) has spectral abscissa < 0;
- peak channels (norm "peak"): the energy-to-peak Lyapunov inequality on the returned X
  and K for every pair, and the Gramian gains of the pairs and the grid <= gamma;
- the input bound (when specified): `InputBoundCertificate`.

`gamma` of an H2 channel is the bound the LMIs prove: the solver's gamma times
max(trace Z, 1). Of a peak channel: the gain itself (not its square),
sqrt(max(solver gamma^2, max over pairs and rows of (C_ij X C_ij')_kk)). The LMIs (eqs. (31)/(33), (34)) are jointly homogeneous in (X, G, Y,
gamma) and [[X, B2], [B2', Z]] > 0 is kept by X -> t X, Z -> Z / t, so a point with
trace Z = t > 1 is a point with trace 1 and gamma t.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..core.lyapunov import (
    AbstractLyapunov,
    Common,
    MembershipDependent,
    ParameterDependent,
    lyapunov_from_dict,
)
from ..core.relaxation import AbstractRelaxation, EveryPair, relaxation_from_dict
from .region import RegionCertificate
from .solver import SolverOutcome

#: relative tolerance of the true-norm and bound clauses (well above a Lyapunov solve's
#: rounding, well below any design-relevant difference)
H2_RTOL = 1e-6
#: relative singular-value tolerance of the Lemma 3 clause
LAM_RTOL = 1e-7

NORMS = ("h2sq", "hinf", "peak")

#: the problem each gamma comes from, as every output labels it: the design SDP (form (c)
#: with the structured slack) or the analysis SDP of the gains fixed (certify_gains; the
#: refinement's certificates and the alternating design's, synthesis/alternation.py)
DESIGN_LMI = "design LMI (structured slack)"
ANALYSIS_LMI = "analysis LMI (gains fixed)"

_WHAT = {"h2sq": "squared H2 norm", "hinf": "H-infinity norm", "peak": "energy-to-peak gain"}


def _f(x):
    return None if x is None else float(x)


def _arr(x):
    return None if x is None else np.asarray(x, dtype=float)


@dataclasses.dataclass(frozen=True)
class ChannelCertificate:
    """The checks of one channel.

    gamma: the bound proved by the LMIs (solver_gamma * max(trace_Z, 1); for "hinf" the
    H-infinity level itself; for "peak" the energy-to-peak gain, not squared:
    sqrt(max(solver_gamma^2, max_ijk (C_ij X C_ij')_kk))). lmi_margin: smallest
    definiteness margin of the main LMI blocks (> 0 required; for "peak": of the
    Lyapunov inequality A_ij X + X A_ij' + B2_i B2_i' < 0 evaluated on X and K directly); gram_margin: of eq. (34) (None when the form has none);
    trace_Z: trace of Z (eq. (35)). worst_pair: largest true norm over the frozen pair loops
    (A_i + B1_i K_j, ...) (None when the form does not certify pairs); pair "r r": those
    norms; worst_blend: largest over the blended loops of the membership grid (n_grid
    points). bound: the specification's bound on gamma (None: objective channel).
    norm: "h2sq" (squared H2), "hinf" or "peak" (component-wise energy-to-peak gain,
    sup_t |z_k(t)| / ||w||_2 from x(0) = 0, largest over the rows k; Gramian:
    peak.peak_rows). X "n n", Z: the LMI witness (unscaled). rtol: the relative tolerance of the norm and bound clauses (the Certificate's own, set by it).
    """

    name: str
    gamma: float
    solver_gamma: float
    lmi_margin: float
    gram_margin: float | None
    trace_Z: float | None
    worst_pair: float | None
    worst_blend: float
    pair: np.ndarray | None
    n_grid: int
    bound: float | None = None
    norm: str = "h2sq"
    X: np.ndarray | None = None
    Z: np.ndarray | None = None
    rtol: float = H2_RTOL

    @property
    def within_bound(self) -> bool:
        return self.bound is None or self.gamma <= self.bound * (1 + self.rtol)

    @property
    def reasons(self) -> list[str]:
        """One line per failed clause of this channel (empty iff they all hold)."""
        c, g, out, rtol = self.name, self.gamma, [], self.rtol
        what = _WHAT.get(self.norm, self.norm)
        if not self.lmi_margin > 0:
            if self.norm == "peak":
                out.append(f"channel {c}: the energy-to-peak Lyapunov inequality A_ij X + X A_ij' + B2_i B2_i' < 0 "
                           f"does not hold on the returned X and K (margin {self.lmi_margin:.3g} <= 0)")
            else:
                out.append(f"channel {c}: an LMI block is not definite (margin {self.lmi_margin:.3g} <= 0)")
        if self.gram_margin is not None and not self.gram_margin > 0:
            out.append(f"channel {c}: a [[X, B2_i], [B2_i', Z]] block (eq. (34)) is not positive "
                       f"definite (margin {self.gram_margin:.3g} <= 0)")
        if self.worst_pair is not None and not (math.isfinite(self.worst_pair)
                                                and self.worst_pair <= g * (1 + rtol)):
            i, j = np.unravel_index(np.nanargmax(np.where(np.isfinite(self.pair), self.pair, np.inf)),
                                    self.pair.shape) if self.pair is not None else (-1, -1)
            out.append(f"channel {c}: pair loop ({i}, {j}) has {what} {self.worst_pair:.6g} above "
                       f"gamma {g:.6g}")
        if not (math.isfinite(self.worst_blend) and self.worst_blend <= g * (1 + rtol)):
            out.append(f"channel {c}: a blended loop of the membership grid has {what} "
                       f"{self.worst_blend:.6g} above gamma {g:.6g}")
        if not self.within_bound:
            out.append(f"channel {c}: gamma {g:.6g} is above its bound {self.bound:.6g}")
        return out

    def to_dict(self) -> dict:
        return {"name": self.name, "gamma": self.gamma, "solver_gamma": self.solver_gamma,
                "lmi_margin": self.lmi_margin, "gram_margin": self.gram_margin, "trace_Z": self.trace_Z,
                "worst_pair": self.worst_pair, "worst_blend": self.worst_blend,
                "pair": None if self.pair is None else np.asarray(self.pair).tolist(), "n_grid": self.n_grid,
                "bound": self.bound, "norm": self.norm, "within_bound": self.within_bound,
                "X": None if self.X is None else np.asarray(self.X).tolist(),
                "Z": None if self.Z is None else np.asarray(self.Z).tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> ChannelCertificate:
        return cls(name=str(d["name"]), gamma=float(d["gamma"]), solver_gamma=float(d["solver_gamma"]),
                   lmi_margin=float(d["lmi_margin"]), gram_margin=_f(d.get("gram_margin")),
                   trace_Z=_f(d.get("trace_Z")), worst_pair=_f(d.get("worst_pair")),
                   worst_blend=float(d["worst_blend"]), pair=_arr(d.get("pair")), n_grid=int(d["n_grid"]),
                   bound=_f(d.get("bound")), norm=str(d.get("norm", "h2sq")), X=_arr(d.get("X")),
                   Z=_arr(d.get("Z")))


@dataclasses.dataclass(frozen=True)
class InputBoundCertificate:
    """The peak input bound from a set of initial states (docs/METHOD.md section 12),
    checked on the returned X_input and K alone: the decrease A_ij X + X A_ij' < 0 of every
    pair loop (w = 0; `decay_margin` > 0 required, `decay_pair` the worst (i, j)), the
    initial set inside x' X^-1 x <= 1 (`set_values`: v' X^-1 v per vertex, or for an
    ellipsoid the one value max x' X^-1 x; each <= 1 (1 + rtol)), and
    `mu` "m": sqrt(max_j (K_j X K_j')_kk), the certified bound on |u_k(t)| for
    u = sum_j h_j K_j x, each <= u_max_k (1 + rtol). vertices "k n": the set's vertices
    (None for an ellipsoid)."""

    u_max: tuple[float, ...]
    mu: tuple[float, ...]
    decay_margin: float
    decay_pair: tuple[int, int]
    set_kind: str
    set_values: tuple[float, ...]
    vertices: np.ndarray | None = None
    X: np.ndarray | None = None
    rtol: float = H2_RTOL

    @property
    def reasons(self) -> list[str]:
        out, rtol = [], self.rtol
        if not self.decay_margin > 0:
            i, j = self.decay_pair
            out.append(f"input bound: the decrease A_ij X + X A_ij' < 0 (w = 0) fails at pair loop ({i}, {j}) "
                       f"(margin {self.decay_margin:.3g} <= 0)")
        for k, (mu, um) in enumerate(zip(self.mu, self.u_max, strict=True)):
            if not (math.isfinite(mu) and mu <= um * (1 + rtol)):
                out.append(f"input bound: input {k}: K_j X K_j' certifies |u_{k}| <= {mu:.6g}, above u_max {um:.6g}")
        for v, val in enumerate(self.set_values):
            if not (math.isfinite(val) and val <= 1 + rtol):
                if self.set_kind == "vertices":
                    x0 = "" if self.vertices is None else \
                        " (x0 = [" + ", ".join(f"{a:.4g}" for a in np.asarray(self.vertices)[v]) + "])"
                    out.append(f"input bound: initial-set vertex {v}{x0} has x0' X^-1 x0 = {val:.6g} > 1")
                else:
                    out.append(f"input bound: the initial ellipsoid is not inside x' X^-1 x <= 1 "
                               f"(max x' X^-1 x = {val:.6g} > 1)")
        return out

    def to_dict(self) -> dict:
        return {"u_max": list(self.u_max), "mu": list(self.mu), "decay_margin": self.decay_margin,
                "decay_pair": list(self.decay_pair), "set_kind": self.set_kind, "set_values": list(self.set_values),
                "vertices": None if self.vertices is None else np.asarray(self.vertices).tolist(),
                "X": None if self.X is None else np.asarray(self.X).tolist(), "within_bound": not self.reasons}

    @classmethod
    def from_dict(cls, d: dict | None) -> InputBoundCertificate | None:
        if not d:
            return None
        return cls(u_max=tuple(float(v) for v in d["u_max"]), mu=tuple(float(v) for v in d["mu"]),
                   decay_margin=float(d["decay_margin"]), decay_pair=tuple(int(v) for v in d["decay_pair"]),
                   set_kind=str(d["set_kind"]), set_values=tuple(float(v) for v in d["set_values"]),
                   vertices=_arr(d.get("vertices")), X=_arr(d.get("X")))


@dataclasses.dataclass(frozen=True)
class RuleLemma3:
    """Lemma 3 on rule j's own loop: the m-th and (m+1)-th smallest singular values of
    A_j + B1_j K_j - lam I relative to max(||.||_2, 1), and how many are <= LAM_RTOL."""

    residual: float
    gap: float
    multiplicity: int

    def to_dict(self) -> dict:
        return {"residual": self.residual, "gap": self.gap, "multiplicity": self.multiplicity}


@dataclasses.dataclass(frozen=True)
class SurfaceCheck:
    """The sliding matrices' residuals ||S_j (A_j + B1_j K_j - lam I)||_2 (exact left
    eigenvectors, and eq. (58) with its normalization); informational, not a clause
    (Lemma 3 is the clause that makes the exact residual vanish)."""

    exact_residual: tuple[float, ...]
    exact_residual_rel: tuple[float, ...]
    lmi_residual: tuple[float, ...] | None = None
    lmi_status: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {"exact_residual": list(self.exact_residual), "exact_residual_rel": list(self.exact_residual_rel),
                "lmi_residual": None if self.lmi_residual is None else list(self.lmi_residual),
                "lmi_status": list(self.lmi_status)}

    @classmethod
    def from_dict(cls, d: dict | None) -> SurfaceCheck | None:
        if not d:
            return None
        lr = d.get("lmi_residual")
        return cls(tuple(float(v) for v in d.get("exact_residual") or ()),
                   tuple(float(v) for v in d.get("exact_residual_rel") or ()),
                   None if lr is None else tuple(float(v) for v in lr),
                   tuple(str(v) for v in d.get("lmi_status") or ()))


@dataclasses.dataclass(frozen=True)
class Certificate:
    """Every a-posteriori check of one design (see the module docstring).

    channels: name -> ChannelCertificate. lam, m: the Lemma 3 target (lam None: no Lemma 3
    checked). lemma3: one RuleLemma3 per rule (empty when lam is None); lemma3_required:
    whether Lemma 3 is a clause (structured designs; refinement). abscissa: the largest
    spectral abscissa over the checked loops (`stability_over`: "pairs" or "grid").
    solver: the SolverOutcome of the SDP. surfaces: sliding residuals (informational).
    cond_G: cond(G_j) (informational). note: why a certificate is empty (e.g. a design
    that was not re-certified). rtol, lam_rtol: the tolerances used. relaxation, lyapunov:
    the classes whose LMIs the margins were recomputed for (core/relaxation.py,
    core/lyapunov.py); `holds_for` says which memberships the certificate covers.
    """

    channels: dict[str, ChannelCertificate]
    solver: SolverOutcome
    lam: float | None = None
    m: int = 0
    lemma3: tuple[RuleLemma3, ...] = ()
    lemma3_required: bool = False
    abscissa: float = float("nan")
    stability_over: str = "pairs"
    surfaces: SurfaceCheck | None = None
    cond_G: tuple[float, ...] = ()
    note: str = ""
    rtol: float = H2_RTOL
    lam_rtol: float = LAM_RTOL
    input_bound: InputBoundCertificate | None = None
    relaxation: AbstractRelaxation = EveryPair()
    lyapunov: AbstractLyapunov = Common()
    #: the region of validity (synthesis/region.py), a clause when given
    region: RegionCertificate | None = None

    @property
    def holds_for(self) -> str:
        """Which memberships the LMI certificate covers: any time-varying blend (one
        common X per channel), or constant memberships only (X(h) = sum_k h_k X_k: the
        Lyapunov function of each frozen h; premises that are constant parameters)."""
        if isinstance(self.lyapunov, ParameterDependent):
            return "constant memberships h (premises that are parameters): one X(h) per h"
        if isinstance(self.lyapunov, MembershipDependent):
            return self.lyapunov.holds_for
        return "any memberships, also time-varying (one common X per channel)"

    def __post_init__(self):
        # every channel judged with this certificate's tolerance
        object.__setattr__(self, "channels", {c: ch if ch.rtol == self.rtol else dataclasses.replace(ch, rtol=self.rtol)
                                              for c, ch in dict(self.channels).items()})
        if self.input_bound is not None and self.input_bound.rtol != self.rtol:
            object.__setattr__(self, "input_bound", dataclasses.replace(self.input_bound, rtol=self.rtol))

    # ---- derived -------------------------------------------------------------------------
    @property
    def lemma3_ok(self) -> bool:
        return bool(self.lemma3) and all(r.multiplicity == self.m for r in self.lemma3)

    @property
    def reasons(self) -> list[str]:
        """One line per failed clause (empty iff verified)."""
        out = []
        if self.note:
            out.append(f"not certified: {self.note}")
        if not self.solver.solution_present:
            out.append(f"solver: status {self.solver.status!r} carries no solution")
        if not self.channels:
            out.append("no channel was certified")
        for ch in self.channels.values():
            out.extend(ch.reasons)
        if self.input_bound is not None:
            out.extend(self.input_bound.reasons)
        if self.region is not None:
            out.extend(self.region.reasons)
        if self.lemma3_required:
            if not self.lemma3:
                out.append("Lemma 3: not checked")
            for j, r in enumerate(self.lemma3):
                if r.multiplicity != self.m:
                    out.append(f"Lemma 3: rule {j}: lam={self.lam:g} has geometric multiplicity "
                               f"{r.multiplicity} in A_j + B1_j K_j, not m={self.m} (residual "
                               f"{r.residual:.2e}, gap {r.gap:.2e})")
        if not self.abscissa < 0:
            out.append(f"stability: a closed loop ({self.stability_over}) has spectral abscissa "
                       f"{self.abscissa:.6g} >= 0")
        return out

    @property
    def verified(self) -> bool:
        return not self.reasons

    @property
    def gamma(self) -> dict[str, float]:
        """channel -> the bound the LMIs prove."""
        return {c: ch.gamma for c, ch in self.channels.items()}

    @property
    def X(self) -> dict[str, np.ndarray]:
        return {c: ch.X for c, ch in self.channels.items() if ch.X is not None}

    @property
    def Z(self) -> dict[str, np.ndarray]:
        return {c: ch.Z for c, ch in self.channels.items() if ch.Z is not None}

    @classmethod
    def uncertified(cls, note: str, solver: SolverOutcome | None = None) -> Certificate:
        """An empty certificate (verified False, reason `note`)."""
        return cls(channels={}, solver=solver or SolverOutcome(solver="", status="not_solved"), note=note)

    # ---- files ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"verified": self.verified, "reasons": self.reasons,
                "channels": {c: ch.to_dict() for c, ch in self.channels.items()},
                "solver": self.solver.to_dict(), "lam": self.lam, "m": self.m,
                "lemma3": [r.to_dict() for r in self.lemma3], "lemma3_required": self.lemma3_required,
                "abscissa": self.abscissa, "stability_over": self.stability_over,
                "surfaces": None if self.surfaces is None else self.surfaces.to_dict(),
                "cond_G": list(self.cond_G), "note": self.note, "rtol": self.rtol, "lam_rtol": self.lam_rtol,
                "input_bound": None if self.input_bound is None else self.input_bound.to_dict(),
                "relaxation": self.relaxation.to_dict(), "lyapunov": self.lyapunov.to_dict(),
                "region": None if self.region is None else self.region.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> Certificate:
        return cls(channels={c: ChannelCertificate.from_dict(v) for c, v in (d.get("channels") or {}).items()},
                   solver=SolverOutcome.from_dict(d.get("solver") or {}), lam=_f(d.get("lam")),
                   m=int(d.get("m") or 0),
                   lemma3=tuple(RuleLemma3(float(r["residual"]), float(r["gap"]), int(r["multiplicity"]))
                                for r in d.get("lemma3") or ()),
                   lemma3_required=bool(d.get("lemma3_required", False)),
                   abscissa=float(d.get("abscissa", float("nan"))),
                   stability_over=str(d.get("stability_over", "pairs")),
                   surfaces=SurfaceCheck.from_dict(d.get("surfaces")),
                   cond_G=tuple(float(v) for v in d.get("cond_G") or ()), note=str(d.get("note", "")),
                   rtol=float(d.get("rtol", H2_RTOL)), lam_rtol=float(d.get("lam_rtol", LAM_RTOL)),
                   input_bound=InputBoundCertificate.from_dict(d.get("input_bound")),
                   relaxation=relaxation_from_dict(d.get("relaxation")), lyapunov=lyapunov_from_dict(d.get("lyapunov")),

                   region=RegionCertificate.from_dict(d.get("region")))


class CertifiedRecord:
    """The verdicts a record derives from its `certificate` field (a `Certificate`), never
    stored: `verified`, `reasons`, `status` and `solver_name` (who produced the point). The
    design record (`Design`) and the H-infinity baseline's (`baselines.HinfDesign`) share it."""

    @property
    def verified(self) -> bool:
        return self.certificate.verified

    @property
    def reasons(self) -> list[str]:
        return self.certificate.reasons

    @property
    def status(self) -> str:
        return self.certificate.solver.status

    @property
    def solver_name(self) -> str:
        """The name of the solver that produced the point (`certificate.solver.solver`)."""
        return self.certificate.solver.solver
