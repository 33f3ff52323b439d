"""The typed configuration of `refine` (in the manner of optimistix's
`minimise(fn, solver, y0, ...)`: the optimiser is an object, the rest are a few small
records). Every field is checked when the record is built (ValueError naming the field)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from .._aliases import ALIASES, renamed
from ..control import MIXING_NAMES, SLIDING_LAWS

SCHEDULES = ("cosine", "constant", "exponential")
AGGREGATES = ("mean", "cvar", "max")
LAW_FORMS = tuple(MIXING_NAMES)


def _pos(name, v, integer=False, allow_zero=False):
    ok = isinstance(v, int) if integer else isinstance(v, (int, float)) and math.isfinite(v)
    if not ok or isinstance(v, bool) or (v < 0 if allow_zero else v <= 0):
        raise ValueError(f"{name}: must be a {'non-negative' if allow_zero else 'positive'} "
                         f"{'integer' if integer else 'finite number'}, got {v!r}")


@dataclasses.dataclass(frozen=True)
class Adam:
    """optax Adam on a learning-rate schedule (loop.py): `steps` steps, rate `lr`, schedule
    "cosine" (linear `warmup`, cosine decay to lr/10), "constant" or "exponential".
    checkpoint: an .npz path written every `checkpoint_every` steps; `resume` continues a
    matching one. stop_after: stop after this global step (an interruption, for tests)."""

    steps: int = 100
    lr: float = 0.02
    schedule: str = "cosine"
    warmup: int = 0
    checkpoint: str | Path | None = None
    checkpoint_every: int = 10
    resume: bool = True
    stop_after: int | None = None

    def __post_init__(self):
        _pos("steps", self.steps, integer=True, allow_zero=True)
        _pos("lr", self.lr)
        if self.schedule not in SCHEDULES:
            raise ValueError(f"schedule: expected one of {SCHEDULES}, got {self.schedule!r}")
        _pos("warmup", self.warmup, integer=True, allow_zero=True)
        _pos("checkpoint_every", self.checkpoint_every, integer=True)
        if self.stop_after is not None:
            _pos("stop_after", self.stop_after, integer=True, allow_zero=True)


@dataclasses.dataclass(frozen=True)
class Sampling:
    """`cases` training load cases drawn with `seed`; `heldout` held-out cases drawn with
    `heldout_seed` (default seed + HELDOUT_SEED_OFFSET; never equal to `seed`)."""

    cases: int = 16
    heldout_cases: int = 32
    seed: int = 0
    heldout_seed: int | None = None

    def __post_init__(self):
        _pos("cases", self.cases, integer=True)
        _pos("heldout_cases", self.heldout_cases, integer=True)
        if self.heldout_seed is not None and self.heldout_seed == self.seed:
            raise ValueError("heldout_seed: must differ from seed (held-out cases are not used in training)")


@dataclasses.dataclass(frozen=True)
class Objective:
    """The training objective (objective.py): `agg` ("mean", "cvar" with `cvar_alpha`,
    "max") of the per-case `cost` (default: the plant's `default_cost(law)`; or a callable
    (SimResult of one case, plant) -> scalar) over a random `batch_size` subset per step (None: all), plus
    `h2_weight` times the worst pair squared H2 of the objective channels."""

    cost: object | None = None
    agg: str = "mean"
    cvar_alpha: float = 0.2
    batch_size: int | None = None
    h2_weight: float = 0.0

    def __post_init__(self):
        if self.agg not in AGGREGATES:
            raise ValueError(f"agg: expected one of {AGGREGATES}, got {self.agg!r}")
        if not 0 < self.cvar_alpha <= 1:
            raise ValueError(f"cvar_alpha: must be in (0, 1], got {self.cvar_alpha}")
        if self.batch_size is not None:
            _pos("batch_size", self.batch_size, integer=True)
        _pos("h2_weight", self.h2_weight, allow_zero=True)


@dataclasses.dataclass(frozen=True)
class Guards:
    """Penalties that keep a step meaningful (guards.py): cond(T^-1 G_j T^-1) <= cond_max,
    every pair loop left of -stab_margin, bounded channels' pair H2 inside their bounds
    (weight bound_weight)."""

    cond_max: float = 1e6
    stab_margin: float = 1e-2
    bound_weight: float = 10.0

    def __post_init__(self):
        _pos("cond_max", self.cond_max)
        _pos("stab_margin", self.stab_margin)
        _pos("bound_weight", self.bound_weight, allow_zero=True)


@dataclasses.dataclass(frozen=True)
class Simulation:
    """The rollouts of the cost: horizon t1 (default: the plant's `default_horizon()`),
    n_save saved points, diffrax tolerances rtol / atol, max_steps.

    train_steps: None (train through the adaptive diffrax solve) or a number of fixed RK4
    steps for the training cost and its gradient (`sim.fixed`: several times cheaper to
    compile and to differentiate); n_save - 1 must divide it. The start check, the cost
    normalization and the before / after summaries on the training and held-out cases
    always use the adaptive solve, so the reported figures do not depend on it.

    saturate: apply the plant's actuator limits in every rollout (`sim.make_config`)."""

    t1: float | None = None
    n_save: int = 401
    rtol: float = 1e-5
    atol: float = 1e-8
    max_steps: int = 16384
    train_steps: int | None = None
    saturate: bool = True

    def __post_init__(self):
        if self.t1 is not None:
            _pos("t1", self.t1)
        _pos("n_save", self.n_save, integer=True)
        _pos("rtol", self.rtol)
        _pos("atol", self.atol)
        _pos("max_steps", self.max_steps, integer=True)
        if self.train_steps is not None:
            _pos("train_steps", self.train_steps, integer=True)
            if self.train_steps % (self.n_save - 1):
                raise ValueError(f"train_steps: n_save - 1 = {self.n_save - 1} must divide it (the saved "
                                 f"points lie on the step grid), got {self.train_steps}")


@dataclasses.dataclass(frozen=True)
class Law:
    """The law trained through (control.make_law): kind "smc" or "tracking" (default:
    the plant's `default_law()`), form "rule" (eq. (24), the default) or
    "blended", boundary-layer width eps, rho margin."""

    kind: str | None = None
    form: str = "rule"
    eps: float = 1e-2
    margin: float = 0.1

    def __post_init__(self):
        if self.kind is not None and self.kind not in SLIDING_LAWS:
            raise ValueError(f"law: expected one of {tuple(SLIDING_LAWS)}, got {self.kind!r}")
        if self.form not in LAW_FORMS:
            raise ValueError(f"form: expected one of {LAW_FORMS}, got {self.form!r}")
        _pos("eps", self.eps)
        _pos("margin", self.margin, allow_zero=True)


@dataclasses.dataclass(frozen=True)
class Certified:
    """Certified refinement (capped.py, barrier.py): the barrier weight `mu` (the barrier
    is a sum of -log det over every analysis LMI block of the capped channels; mu sets how
    far from the cap the iterates stay, the smaller the closer) and the line search's
    `max_halvings` (a step with no certified candidate after that many halvings ends the
    run); `project`: remove from each step its component into the certified set's
    boundary (capped.CertifiedParametrization.project). Off by default: on the pendulum
    (40 steps) it gave a smoother but slower descent than the plain step with the line
    search (training objective 1.0947 vs 1.0923 from 1.100)."""

    mu: float = 1e-5
    max_halvings: int = 40
    project: bool = False

    def __post_init__(self):
        _pos("mu", self.mu)
        _pos("max_halvings", self.max_halvings, integer=True)


RECORDS = {"optimiser": Adam, "sampling": Sampling, "objective": Objective, "guards": Guards,
           "simulation": Simulation, "law": Law}

#: keyword -> (record, field) of the flat keywords the earlier refine() took: every field
#: of the six records under its own name, except Law.kind, which was `law=`
_FLAT = {("law" if (rec, f.name) == ("law", "kind") else f.name): (rec, f.name)
         for rec, cls in RECORDS.items() for f in dataclasses.fields(cls)}


def flat_keyword_hint(rec: str, field: str) -> str:
    """How a flat keyword is spelled now: `optimiser=Adam(steps=...)`."""
    return f"{rec}={RECORDS[rec].__name__}({field}=...)"


def resolve(where: str, given: dict, flat: dict, *, stacklevel: int = 4) -> dict:
    """The records named in `given` (name -> record or None; names of RECORDS), with the
    flat keywords `flat` of the earlier API folded in: each is a deprecated alias of
    `where` (tsfm_jax._aliases, one DeprecationWarning naming its record field) and fills
    that field of a record that was not given. TypeError for an unknown keyword (as
    Python's own), ValueError for a keyword whose record was also given or a record of the
    wrong type."""
    unknown = sorted(k for k in flat if (where, k) not in ALIASES or k not in _FLAT)
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword argument(s) {unknown}")
    fields: dict[str, dict] = {k: {} for k in given}
    for k, v in flat.items():
        rec, field = _FLAT[k]
        if rec not in given:
            raise TypeError(f"{where}() got an unexpected keyword argument {k!r}")
        renamed(where, k, stacklevel=stacklevel)
        if given[rec] is not None:
            raise ValueError(f"{where}: {k}= sets a field of `{rec}`, which was also given; set it there")
        fields[rec][field] = v
    out = {}
    for rec, obj in given.items():
        cls = RECORDS[rec]
        if obj is not None and not isinstance(obj, cls):
            raise ValueError(f"{rec}: expected a {cls.__name__}, got {type(obj).__name__}")
        out[rec] = obj if obj is not None else cls(**fields[rec])
    return out
