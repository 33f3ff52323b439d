"""What `refine` returns: the refined Design and typed summaries of the run (in the manner
of diffrax's `Solution`), each with `to_dict` / `from_dict` for the refined design file.

A refined design file is a design file (`Design.to_dict`) plus
- "heldout": `Comparison.to_dict()` on the held-out cases, {"before", "after", "n", "seed"};
- "history": the training objective per step (NaN where a step was rejected);
- "refine": {"train": Comparison, "certificate": CertificateComparison, "config":
  RefineConfig, "accepted": [bool per step], "seconds": {...}, "mode" ("certified" /
  "uncapped"), "rejected" ({reason: count}), "improved", "notes", "reasons" (loop.REASONS
  code per step) and, for a certified run, "certified" (CertifiedRun)}.
`from_dict(x.to_dict()) == x` for every record here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._io import write_json
from ..synthesis import ANALYSIS_LMI as ANALYSIS_LMI, DESIGN_LMI as DESIGN_LMI, Design
from .config import AbstractCertification, Objective, Sampling, TrainLam, certification_from_dict

_COUNTS = ("cost", "cost_max", "n_ok", "n")


@dataclasses.dataclass(frozen=True)
class CaseSummary:
    """Means and maxima over a batch of load cases: the normalized cost (`cost`, `cost_max`),
    how many cases finished (`n_ok` of `n`), and each metric of the cost (name -> mean in
    `metrics`, name -> max in `metrics_max`)."""

    cost: float
    cost_max: float
    n_ok: int
    n: int
    metrics: dict[str, float] = dataclasses.field(default_factory=dict)
    metrics_max: dict[str, float] = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict:
        out = {"cost": self.cost, "cost_max": self.cost_max, "n_ok": self.n_ok, "n": self.n}
        for k, v in self.metrics.items():
            out[k] = v
            out[k + "_max"] = self.metrics_max[k]
        return out

    @classmethod
    def from_dict(cls, d: dict) -> CaseSummary:
        names = [k for k in d if k not in _COUNTS and not (k.endswith("_max") and k[:-4] in d)]
        return cls(cost=float(d["cost"]), cost_max=float(d["cost_max"]), n_ok=int(d["n_ok"]), n=int(d["n"]),
                   metrics={k: float(d[k]) for k in names}, metrics_max={k: float(d[k + "_max"]) for k in names})


@dataclasses.dataclass(frozen=True)
class Comparison:
    """The LMI design (`before`) and the refined gains (`after`) on the same load cases;
    `n` cases drawn with `seed` (held-out cases; None for the training cases)."""

    before: CaseSummary
    after: CaseSummary
    n: int | None = None
    seed: int | None = None

    @property
    def change(self) -> float:
        """Relative change of the mean cost, after / before - 1."""
        return self.after.cost / self.before.cost - 1

    def to_dict(self) -> dict:
        out = {"before": self.before.to_dict(), "after": self.after.to_dict()}
        if self.n is not None:
            out["n"] = self.n
        if self.seed is not None:
            out["seed"] = self.seed
        return out

    @classmethod
    def from_dict(cls, d: dict) -> Comparison:
        return cls(before=CaseSummary.from_dict(d["before"]), after=CaseSummary.from_dict(d["after"]),
                   n=None if d.get("n") is None else int(d["n"]),
                   seed=None if d.get("seed") is None else int(d["seed"]))


@dataclasses.dataclass(frozen=True)
class GainsCheck:
    """The analysis LMI with the gains fixed (certify.certify_gains): certified gamma per
    channel, the verdict and its failed clauses; `within_bounds` (bounded channel -> gamma
    <= its bound) for the refined gains (None for the LMI design's)."""

    gamma: dict[str, float]
    verified: bool
    reasons: tuple[str, ...] = ()
    within_bounds: dict[str, bool] | None = None

    def to_dict(self) -> dict:
        out = {"gamma": dict(self.gamma), "verified": bool(self.verified), "reasons": list(self.reasons)}
        if self.within_bounds is not None:
            out["within_bounds"] = dict(self.within_bounds)
        return out

    @classmethod
    def from_dict(cls, d: dict) -> GainsCheck:
        wb = d.get("within_bounds")
        return cls(gamma={str(k): float(v) for k, v in d["gamma"].items()}, verified=bool(d["verified"]),
                   reasons=tuple(str(r) for r in d.get("reasons") or ()),
                   within_bounds=None if wb is None else {str(k): bool(v) for k, v in wb.items()})


@dataclasses.dataclass(frozen=True)
class CertificateComparison:
    """`before`: the LMI design's gains, `after`: the refined gains, each certified by the
    analysis LMI with K fixed (None: not certified); and the design LMI's own gamma and
    verdict, for reference."""

    before: GainsCheck | None = None
    after: GainsCheck | None = None
    design_lmi_gamma: dict[str, float] | None = None
    design_verified: bool | None = None

    def to_dict(self) -> dict:
        out = {"before": None if self.before is None else self.before.to_dict(),
               "after": None if self.after is None else self.after.to_dict()}
        if self.design_lmi_gamma is not None:
            out["design_lmi_gamma"] = dict(self.design_lmi_gamma)
        if self.design_verified is not None:
            out["design_verified"] = bool(self.design_verified)
        return out

    @classmethod
    def from_dict(cls, d: dict) -> CertificateComparison:
        g = d.get("design_lmi_gamma")
        return cls(before=None if d.get("before") is None else GainsCheck.from_dict(d["before"]),
                   after=None if d.get("after") is None else GainsCheck.from_dict(d["after"]),
                   design_lmi_gamma=None if g is None else {str(k): float(v) for k, v in g.items()},
                   design_verified=None if d.get("design_verified") is None else bool(d["design_verified"]))


@dataclasses.dataclass(frozen=True)
class CertifiedRun:
    """What a certified refinement carried (capped.py): the caps per channel, the barrier
    weight mu, each capped channel's carried certified gamma per step (`gamma`, NaN where
    a step was rejected; every accepted entry is below its cap), the barrier per step, the
    NumPy check of the carried certificate on the returned gains (`final`: channel ->
    {gamma, cap, lmi_margin, gram_margin, trace_Z, ok}) and which certificate the
    returned design holds (`source`). region: None when the design asks no region of
    validity; else {"carried": whether every accepted step carried it, "note": why or why
    not, and when carried the carried face ratio per step ("face_ratio", NaN where
    rejected), the NumPy check on the returned gains ("final_verified",
    "final_face_ratios", "final_set_values", "final_decay_margin") and which region the
    returned design holds ("source")}. relaxation, lyapunov: the class of the carried
    certificate (Certified.relaxation / .lyapunov)."""

    caps: dict[str, float]
    mu: float
    gamma: dict[str, list]
    barrier: list
    final: dict
    source: str
    region: dict | None = None
    relaxation: str = "EveryPair()"
    lyapunov: str = "Common()"

    def max_over_caps(self) -> float:
        """max over accepted steps and channels of carried gamma / cap (< 1 when every
        accepted iterate was certified within its cap)."""
        vals = [np.nanmax(np.asarray(g, float) / self.caps[c]) for c, g in self.gamma.items()
                if np.any(np.isfinite(np.asarray(g, float)))]
        return float(max(vals)) if vals else float("nan")

    def to_dict(self) -> dict:
        return {"caps": dict(self.caps), "mu": self.mu, "gamma": {c: list(v) for c, v in self.gamma.items()},
                "barrier": list(self.barrier), "final": {c: dict(v) for c, v in self.final.items()},
                "source": self.source, "gamma_source": ANALYSIS_LMI,
                "region": None if self.region is None else dict(self.region),
                "relaxation": self.relaxation, "lyapunov": self.lyapunov}

    @classmethod
    def from_dict(cls, d: dict) -> CertifiedRun:
        return cls(caps={str(k): float(v) for k, v in d["caps"].items()}, mu=float(d["mu"]),
                   gamma={str(k): [float(x) for x in v] for k, v in d["gamma"].items()},
                   barrier=[float(x) for x in d["barrier"]], final={str(k): dict(v) for k, v in d["final"].items()},
                   source=str(d["source"]), region=None if d.get("region") is None else dict(d["region"]),
                   relaxation=str(d.get("relaxation", "EveryPair()")), lyapunov=str(d.get("lyapunov", "Common()")))


def describe_simulation(cfg) -> dict:
    """The JSON form of a `sim.SimConfig`: its static settings, the number of saved times
    (and the times themselves when they are not equally spaced from t0 to t1), and the
    diffrax solver, step-size controller and adjoint by class name (None: the PID controller
    of rtol / atol)."""
    ts = np.asarray(cfg.ts, float)
    out = {"t0": cfg.t0, "t1": cfg.t1, "n_save": int(ts.size), "rtol": cfg.rtol, "atol": cfg.atol,
           "max_steps": cfg.max_steps, "dt0": cfg.dt0, "x_max": cfg.x_max, "steps": cfg.steps,
           "saturate": bool(cfg.saturate), "solver": type(cfg.solver).__name__,
           "controller": None if cfg.controller is None else type(cfg.controller).__name__,
           "adjoint": type(cfg.adjoint).__name__}
    if not np.array_equal(ts, np.linspace(cfg.t0, cfg.t1, ts.size)):
        out["ts"] = ts.tolist()
    return out


def describe_cost(cost) -> dict | str:
    """The JSON form of a resolved cost: numbers as floats, anything else as str."""
    if dataclasses.is_dataclass(cost):
        return {k: float(v) if isinstance(v, (int, float)) else str(v) for k, v in dataclasses.asdict(cost).items()}
    return repr(cost)


#: the keys of a refined file's "config", in order
CONFIG_KEYS = ("optimizer", "cases", "simulation", "objective", "certification", "law", "lam", "plant", "cost")


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """What a refinement ran with, as the refined file records it. The records `cases`,
    `objective`, `certification` and `lam` (None: lambda fixed) with what the run decided
    filled in (the held-out seed, the lambda box); and JSON descriptions of the objects no
    file can hold: `optimizer` (`Optimizer.describe()`: steps and the transform's
    settings), `simulation` (`describe_simulation` of the SimConfig), `law` (law.describe
    of the template: its class and parts), `plant` (the class name) and `cost` (the
    resolved, normalized per-case cost, `describe_cost`). The objective's own `cost` field
    is not written (None when read back). The checkpoint settings are not part of it."""

    optimizer: dict
    cases: Sampling
    simulation: dict
    objective: Objective
    certification: AbstractCertification
    law: dict
    lam: TrainLam | None
    plant: str
    cost: dict | str

    def to_dict(self) -> dict:
        return {"optimizer": dict(self.optimizer), "cases": dataclasses.asdict(self.cases),
                "simulation": dict(self.simulation), "objective": self.objective.to_dict(),
                "certification": self.certification.to_dict(), "law": dict(self.law),
                "lam": None if self.lam is None else self.lam.to_dict(), "plant": self.plant, "cost": self.cost}

    @classmethod
    def from_dict(cls, d: dict) -> RefineConfig:
        """The record `to_dict` wrote; ValueError naming the key for anything else (e.g. a
        file of an earlier format: refine the design again to get one of this format)."""
        missing = [k for k in CONFIG_KEYS if k not in d] if isinstance(d, dict) else list(CONFIG_KEYS)
        if missing:
            raise ValueError(f"config: missing {missing} (not a refined file of this format; refine the design "
                             f"again to write one)")
        try:
            lam = None if d["lam"] is None else TrainLam(box=None if d["lam"]["box"] is None else
                                                         tuple(float(v) for v in d["lam"]["box"]))
            return cls(optimizer=dict(d["optimizer"]), cases=Sampling(**d["cases"]), simulation=dict(d["simulation"]),
                       objective=Objective(**d["objective"]), certification=certification_from_dict(d["certification"]),
                       law=dict(d["law"]), lam=lam, plant=str(d["plant"]), cost=d["cost"])
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"config: not a refined file's config of this format ({type(e).__name__}: {e})") from None


@dataclasses.dataclass(frozen=True)
class RefineResult:
    """design: the refined, re-certified Design; initial: the LMI design it started from.
    history: training objective per step (NaN where a step was rejected); accepted: which
    steps were. heldout / train: `Comparison` of the LMI design and the refined gains.
    certificate: `CertificateComparison` (analysis LMI with K fixed, before and after).
    config: the `RefineConfig` it ran with. seconds: setup, train, evaluate, certify,
    total. theta: the trained PyTree at the returned point (params.FreeEntries, or the
    TunedEntries / CertifiedEntries of the parametrization that was trained)."""

    design: Design
    initial: Design
    history: np.ndarray
    accepted: np.ndarray
    heldout: Comparison
    train: Comparison
    certificate: CertificateComparison
    config: RefineConfig
    seconds: dict
    theta: object
    reasons: np.ndarray | None = None  # per step: loop.REASONS code (0 accepted, -1 not run)
    rejected: dict = dataclasses.field(default_factory=dict)  # {reason: count}
    improved: bool = True  # some accepted step had a lower training objective than the start
    notes: tuple = ()  # why the run returned what it did (no step improved, stopped early, ...)
    certified: CertifiedRun | None = None  # the certified refinement's record (None: uncapped)
    scales: np.ndarray | None = None  # the loop's step scale after each step run
    sdp_solves: int | None = None  # SDP solves of the run (start and final certificates)

    def to_dict(self) -> dict:
        """A design file (Design.to_dict keys) plus heldout, history and refine (see the
        module docstring)."""
        d = self.design.to_dict()
        d["heldout"] = self.heldout.to_dict()
        d["history"] = np.asarray(self.history, float)
        d["refine"] = {"train": self.train.to_dict(), "certificate": self.certificate.to_dict(),
                       "config": self.config.to_dict(), "accepted": [bool(a) for a in self.accepted],
                       "seconds": dict(self.seconds), "mode": "uncapped" if self.certified is None else "certified",
                       "rejected": dict(self.rejected), "improved": bool(self.improved), "notes": list(self.notes),
                       "gamma_sources": {"certificate": ANALYSIS_LMI, "design_lmi_gamma": DESIGN_LMI,
                                         "gamma": ANALYSIS_LMI}}
        if self.sdp_solves is not None:
            d["refine"]["sdp_solves"] = int(self.sdp_solves)
        if self.scales is not None:
            d["refine"]["scales"] = [float(x) for x in self.scales]
        if self.reasons is not None:
            d["refine"]["reasons"] = [int(x) for x in self.reasons]
        if self.certified is not None:
            d["refine"]["certified"] = self.certified.to_dict()
        return d

    def to_json(self, path) -> None:
        write_json(path, self.to_dict())
