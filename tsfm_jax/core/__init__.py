"""The bottom layer: signals and records shared by every layer above it (fuzzy, plants,
design, control, sim, refine, the applications). It imports nothing from them.

- signals: safe norms, the trapezoid rule, the reaching time;
- reference: reference signals and desired-state generators for tracking (eqs. (71)-(72));
- result: the simulation record `SimResult` and its per-case status;
- metrics: the per-case metrics of a SimResult;
- costs: the refinement costs built on those metrics (plants name their default one);
- initial_set: the set of initial states a peak input bound is certified for;
- relaxation: how the rule sums of an LMI family become finitely many LMIs;
- lyapunov: how a certificate's Lyapunov matrix depends on the memberships.
"""

from .costs import (
    AbstractCost as AbstractCost,
    CallableCost as CallableCost,
    HalfCarCost as HalfCarCost,
    TrackingCost as TrackingCost,
    half_car_metrics as half_car_metrics,
    resolve_cost as resolve_cost,
    tracking_metrics as tracking_metrics,
)
from .initial_set import InitialSet as InitialSet
from .lyapunov import (
    AbstractLyapunov as AbstractLyapunov,
    Common as Common,
    MembershipDependent as MembershipDependent,
    ParameterDependent as ParameterDependent,
)
from .metrics import case_metrics as case_metrics
from .reference import (
    ChainGenerator as ChainGenerator,
    Sinusoid as Sinusoid,
    example1_generator as example1_generator,
    example1_reference as example1_reference,
)
from .relaxation import (
    AbstractRelaxation as AbstractRelaxation,
    Condition as Condition,
    EveryPair as EveryPair,
    Polya as Polya,
    Tanaka as Tanaka,
    Tuan as Tuan,
)
from .result import (
    STATUS_NAMES as STATUS_NAMES,
    SimResult as SimResult,
    Status as Status,
    status_code as status_code,
    status_from_code as status_from_code,
)
from .signals import (
    reaching_time as reaching_time,
    safe_norm as safe_norm,
    safe_sqrt as safe_sqrt,
    sum_sq as sum_sq,
    trapezoid as trapezoid,
)
