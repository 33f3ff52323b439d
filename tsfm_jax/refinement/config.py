"""The typed configuration of `refine` and `tune` besides the optimizer (optimizer.py) and
the law (a `control.AbstractSlidingLaw`): which load cases, what the training objective is,
whether every step is certified, whether lambda is trained, and refine's rollout settings
(`default_simulation`, a `sim.SimConfig`). Every field is checked when the record is built
(ValueError naming the field)."""

from __future__ import annotations

import dataclasses
import math

from ..core.lyapunov import AbstractLyapunov, Common, ParameterDependent, lyapunov_from_dict
from ..core.relaxation import AbstractRelaxation, relaxation_from_dict
from ..sim import SimConfig, make_config

AGGREGATES = ("mean", "cvar", "max")


def _pos(name, v, integer=False, allow_zero=False):
    ok = isinstance(v, int) if integer else isinstance(v, (int, float)) and math.isfinite(v)
    if not ok or isinstance(v, bool) or (v < 0 if allow_zero else v <= 0):
        raise ValueError(f"{name}: must be a {'non-negative' if allow_zero else 'positive'} "
                         f"{'integer' if integer else 'finite number'}, got {v!r}")


@dataclasses.dataclass(frozen=True)
class Sampling:
    """The load cases (cases.py: the plant's sampler `plant.sample`): `train` training cases
    drawn with `seed`; `heldout` held-out cases drawn with `heldout_seed` (None: seed +
    cases.HELDOUT_SEED_OFFSET; never equal to `seed`)."""

    train: int = 16
    heldout: int = 32
    seed: int = 0
    heldout_seed: int | None = None

    def __post_init__(self):
        _pos("train", self.train, integer=True)
        _pos("heldout", self.heldout, integer=True)
        for name in ("seed", "heldout_seed"):
            v = getattr(self, name)
            if (v is not None or name == "seed") and (isinstance(v, bool) or not isinstance(v, int)):
                raise ValueError(f"{name}: must be an integer, got {v!r}")
        if self.heldout_seed is not None and self.heldout_seed == self.seed:
            raise ValueError("heldout_seed: must differ from seed (held-out cases are not used in training)")


@dataclasses.dataclass(frozen=True)
class Objective:
    """The training objective (objective.py) and its guards (guards.py).

    `agg` ("mean", "cvar" with `cvar_alpha`, "max") of the per-case `cost` (None: the
    plant's `default_cost(kind)` for the law's kind; a cost object; or a callable (SimResult
    of one case, plant) -> scalar, core.costs.resolve_cost) over a random `batch_size` subset
    per step (None: all), plus `h2_weight` times the worst pair squared H2 of the objective
    channels.

    Guards (penalties that keep a step meaningful): cond(T^-1 G_j T^-1) <= cond_max, every
    pair loop left of -stab_margin, bounded channels' pair H2 inside their bounds (weight
    bound_weight).

    train_steps: None (train through the adaptive diffrax solve of the simulation) or a
    number of fixed RK4 steps for the training cost and its gradient (`sim.fixed`: several
    times cheaper to compile and to differentiate); the simulation's n_save - 1 must divide
    it. The start check, the cost normalization and the before / after summaries on the
    training and held-out cases always use the adaptive solve, so the reported figures do
    not depend on it."""

    cost: object | None = None
    agg: str = "mean"
    cvar_alpha: float = 0.2
    batch_size: int | None = None
    h2_weight: float = 0.0
    cond_max: float = 1e6
    stab_margin: float = 1e-2
    bound_weight: float = 10.0
    train_steps: int | None = None

    def __post_init__(self):
        if self.agg not in AGGREGATES:
            raise ValueError(f"agg: expected one of {AGGREGATES}, got {self.agg!r}")
        if not (isinstance(self.cvar_alpha, (int, float)) and 0 < self.cvar_alpha <= 1):
            raise ValueError(f"cvar_alpha: must be in (0, 1], got {self.cvar_alpha!r}")
        if self.batch_size is not None:
            _pos("batch_size", self.batch_size, integer=True)
        _pos("h2_weight", self.h2_weight, allow_zero=True)
        _pos("cond_max", self.cond_max)
        _pos("stab_margin", self.stab_margin)
        _pos("bound_weight", self.bound_weight, allow_zero=True)
        if self.train_steps is not None:
            _pos("train_steps", self.train_steps, integer=True)

    def to_dict(self) -> dict:
        """Every field but `cost` (the resolved cost is written beside it, RefineConfig.cost)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "cost"}


class AbstractCertification:
    """Whether a refinement certifies every step: `Certified` or `Uncapped`."""


@dataclasses.dataclass(frozen=True)
class Certified(AbstractCertification):
    """Certified refinement (capped.py, barrier.py): every accepted iterate carries its own
    certificate, each capped channel's analysis LMI (gains fixed) with its gamma at or below
    its cap; the returned design is the best such iterate, re-certified by the analysis SDP.

    caps: None (each H2 channel's certified gamma at the start: no channel gets worse),
    "spec" (the specification's bounded channels at their bounds, the others at the start's
    gamma) or {channel: value} (the others at the start's gamma); a cap below what the start
    certifies is refused (capped.resolve_caps). mu: the barrier weight (the barrier is a sum
    of -log det over every analysis LMI block of the capped channels; mu sets how far from
    the cap the iterates stay, the smaller the closer). max_halvings: of the line search (a
    step with no certified candidate after that many halvings ends the run). project: remove
    from each step its component into the certified set's boundary
    (capped.CertifiedParametrization.project). Off by default: on the pendulum (40 steps) it
    gave a smoother but slower descent than the plain step with the line search (training
    objective 1.0947 vs 1.0923 from 1.100). region: when the start design has a region of
    validity (spec.region), carry it through every accepted step (region_barrier.py) as the
    caps are carried; False, or a start whose gains have no certified region, drops it
    during the steps (the result says so; the final gains are still re-checked).
    relaxation, lyapunov: the class of the certificate every iterate carries
    (docs/METHOD.md section 14; None, None: every ordered pair with one common X, the
    analysis LMI of eqs. (29)-(31)); e.g. `Tanaka()`, or `ParameterDependent()` for a model
    whose premises are constant parameters. The caps stay in the units of the default class
    (the start's certified gammas with every pair and a common X), so a tighter class starts
    below its caps: the room it proves is room the steps may use. The returned gains are
    re-certified in the same class."""

    caps: None | str | dict = None
    mu: float = 1e-5
    max_halvings: int = 40
    project: bool = False
    region: bool = True
    relaxation: object | None = None
    lyapunov: object | None = None

    def __post_init__(self):
        c = self.caps
        if isinstance(c, str):
            if c != "spec":
                raise ValueError(f"caps: expected None, 'spec' or {{channel: value}}, got {c!r}")
        elif c is not None:
            if not isinstance(c, dict):
                raise ValueError(f"caps: expected None, 'spec' or {{channel: value}}, got {c!r}")
            for k, v in c.items():
                if not isinstance(k, str):
                    raise ValueError(f"caps: channel names must be strings, got {k!r}")
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                    raise ValueError(f"caps: channel {k!r}: must be a positive finite number, got {v!r}")
        _pos("mu", self.mu)
        _pos("max_halvings", self.max_halvings, integer=True)
        if not isinstance(self.project, bool):
            raise ValueError(f"project: must be True or False, got {self.project!r}")
        if not isinstance(self.region, bool):
            raise ValueError(f"region: must be True or False, got {self.region!r}")
        if self.relaxation is not None and not isinstance(self.relaxation, AbstractRelaxation):
            raise ValueError(f"relaxation: expected None or a relaxation (EveryPair(), Tanaka(), Tuan(), "
                             f"Polya(d)), got {self.relaxation!r}")
        if self.lyapunov is not None and not isinstance(self.lyapunov, (Common, ParameterDependent)):
            why = ("the barrier carries Common() and ParameterDependent() certificates only"
                   if isinstance(self.lyapunov, AbstractLyapunov) else "expected None, Common() or ParameterDependent()")
            raise ValueError(f"lyapunov: {why}, got {self.lyapunov!r}")

    def to_dict(self) -> dict:
        return {"kind": "certified", "caps": self.caps if not isinstance(self.caps, dict) else dict(self.caps),
                "mu": self.mu, "max_halvings": self.max_halvings, "project": self.project, "region": self.region,
                "relaxation": None if self.relaxation is None else self.relaxation.to_dict(),
                "lyapunov": None if self.lyapunov is None else self.lyapunov.to_dict()}


@dataclasses.dataclass(frozen=True)
class Uncapped(AbstractCertification):
    """Uncapped refinement: no certificate during training; the refined gains are certified
    once at the end (the analysis LMI with the gains fixed), which may fail."""

    def to_dict(self) -> dict:
        return {"kind": "uncapped"}


def certification_from_dict(d: dict) -> AbstractCertification:
    """The record `Certified.to_dict` / `Uncapped.to_dict` wrote."""
    kind = d.get("kind")
    if kind == "uncapped":
        return Uncapped()
    if kind == "certified":
        cls = {k: (None if d.get(k) is None else f(d[k]))
               for k, f in (("relaxation", relaxation_from_dict), ("lyapunov", lyapunov_from_dict))}
        return Certified(**cls, caps=d["caps"], mu=float(d["mu"]), max_halvings=int(d["max_halvings"]),
                         project=bool(d["project"]), region=bool(d.get("region", True)))
    raise ValueError(f"certification: expected kind 'certified' or 'uncapped', got {kind!r}")


@dataclasses.dataclass(frozen=True)
class TrainLam:
    """Lambda trained too (lam.py: the null-space bases follow it in JAX, Lemma 3 holds for
    every value), inside `box` (lo, hi) with lo < hi < 0 (None: lam.default_box, a factor of
    eight either way of the design's lambda, kept off the rules' open-loop eigenvalues). The
    returned design is re-derived at the trained lambda by the design layer's NumPy maps and
    certified there."""

    box: tuple[float, float] | None = None

    def __post_init__(self):
        if self.box is None:
            return
        try:
            lo, hi = (float(v) for v in self.box)
        except (TypeError, ValueError):
            raise ValueError(f"box: expected (lo, hi), got {self.box!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi < 0):
            raise ValueError(f"box: need finite lo < hi < 0 (the sliding pole is negative), got {self.box!r}")

    def to_dict(self) -> dict:
        return {"box": None if self.box is None else [float(v) for v in self.box]}


#: refine's rollout settings (`sim.make_config` keywords): 401 saved points, because the
#: cost's peaks and integrals are taken over the saved grid (core.costs), and rtol 1e-5 /
#: atol 1e-8, looser than make_config's 1e-6 / 1e-9, because every accepted step of the
#: adaptive solve is differentiated (cheaper gradients at a resolution the saved grid does
#: not exceed)
SIMULATION = {"n_save": 401, "rtol": 1e-5, "atol": 1e-8, "max_steps": 16384}


def default_simulation(plant, t1: float | None = None, *, n_save: int = SIMULATION["n_save"],
                       saturate: bool = True) -> SimConfig:
    """refine's `SimConfig` for `plant` (what `simulation=None` means): `make_config` over the
    horizon t1 (None: `plant.default_horizon()`) with the settings of `SIMULATION` (which
    differ from make_config's defaults n_save 101, rtol 1e-6, atol 1e-9; see there why),
    n_save saved points and `saturate` (apply the plant's actuator limits)."""
    t1 = float(plant.default_horizon()) if t1 is None else t1
    return make_config(t1, n_save=n_save, rtol=SIMULATION["rtol"], atol=SIMULATION["atol"],
                       max_steps=SIMULATION["max_steps"], saturate=saturate)


__all__ = ["AGGREGATES", "SIMULATION", "AbstractCertification", "Certified", "Objective", "Sampling", "TrainLam",
           "Uncapped", "certification_from_dict", "default_simulation"]
