"""Gradient refinement of the free eigenstructure entries (H_j, L_j, F_j) of an LMI design
(eqs. (49)-(50)): K_j = Y_j G_j^-1 in JAX keeps Lemma 3 for every parameter value; an optax
transform (Adam by default) on a simulated cost over load cases; new S_j, a new
certificate, held-out comparison. Certified by default (capped.py, barrier.py: every
accepted iterate carries its analysis-LMI certificate within the caps); lambda trainable
(lam.py); `tune` against the dense route.

    refine(plant, design, optimizer=Optimizer.adam(steps=40), cases=Sampling(train=16),
           certification=Certified(caps="spec"))"""

from .api import refine as refine
from .capped import (
    CertifiedEntries as CertifiedEntries,
    CertifiedParametrization as CertifiedParametrization,
    CertifiedSteps as CertifiedSteps,
)
from .cases import Cases as Cases, sample_cases as sample_cases, train_and_heldout as train_and_heldout
from .certified import certified_gamma_fn as certified_gamma_fn
from .config import (
    SIMULATION as SIMULATION,
    AbstractCertification as AbstractCertification,
    Certified as Certified,
    Objective as Objective,
    Sampling as Sampling,
    TrainLam as TrainLam,
    Uncapped as Uncapped,
    default_simulation as default_simulation,
)
from .guards import (
    abscissa as abscissa,
    cond_numbers as cond_numbers,
    h2_squared_jax as h2_squared_jax,
    lam_residuals_jax as lam_residuals_jax,
    lyapunov as lyapunov,
    pair_abscissa_jax as pair_abscissa_jax,
    pair_h2_squared_jax as pair_h2_squared_jax,
)
from .lam import TunedEntries as TunedEntries, TunedParametrization as TunedParametrization
from .law import training_law as training_law, with_gains as with_gains
from .loop import (
    REASONS as REASONS,
    LoopResult as LoopResult,
    StepControl as StepControl,
    adam_loop as adam_loop,
)
from .objective import aggregate as aggregate, make_objective as make_objective
from .optimizer import Checkpoint as Checkpoint, Optimizer as Optimizer, make_schedule as make_schedule
from .params import (
    AbstractParametrization as AbstractParametrization,
    FreeEntries as FreeEntries,
    Parametrization as Parametrization,
)
from .recertify import certify_fixed as certify_fixed, refined_design as refined_design
from .result import (
    ANALYSIS_LMI as ANALYSIS_LMI,
    DESIGN_LMI as DESIGN_LMI,
    CaseSummary as CaseSummary,
    CertificateComparison as CertificateComparison,
    CertifiedRun as CertifiedRun,
    Comparison as Comparison,
    GainsCheck as GainsCheck,
    RefineConfig as RefineConfig,
    RefineResult as RefineResult,
)
from .tuning import TuneResult as TuneResult, tune as tune

