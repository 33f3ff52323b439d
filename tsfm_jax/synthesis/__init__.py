"""The offline design layer (NumPy + cvxpy): H2 LMIs with generalized partial eigenstructure
assignment (Lemma 2, Lemma 3, eqs. (33)-(59)), energy-to-peak channels and the peak input
bound (peak.py, docs/METHOD.md section 12), and a-posteriori certificates.

A `Design` holds a `Specification`, the `Gains` and a `Certificate` whose `verified` is
derived from the checked numbers; `certify_design`, `certify_gains` and `certificate` are
the one certify path (design, refinement, baselines); solver.py is the one solver module
(solver objects: `Auto`, `Clarabel`, `SCS`, `IPM`, or a subclass of `AbstractSDPSolver`).
The certificate classes every LMI family takes (`EveryPair`, `Tanaka`, `Tuan`, `Polya`;
`Common`, `ParameterDependent`) are core's records, re-exported here."""

from ..core.lyapunov import Common as Common, ParameterDependent as ParameterDependent
from ..core.relaxation import EveryPair as EveryPair, Polya as Polya, Tanaka as Tanaka, Tuan as Tuan
from ._certificate import (
    ANALYSIS_LMI as ANALYSIS_LMI,
    DESIGN_LMI as DESIGN_LMI,
    H2_RTOL as H2_RTOL,
    LAM_RTOL as LAM_RTOL,
    Certificate as Certificate,
    CertifiedRecord as CertifiedRecord,
    ChannelCertificate as ChannelCertificate,
    InputBoundCertificate as InputBoundCertificate,
    RuleLemma3 as RuleLemma3,
    SurfaceCheck as SurfaceCheck,
)
from ._errors import DesignError as DesignError
from ._gains import Gains as Gains
from ._result import Design as Design, FailedDesign as FailedDesign
from ._specification import Specification as Specification
from ._system import System as System, as_system as as_system, check_channels as check_channels
from .algorithm import (
    clear_design_cache as clear_design_cache,
    design as design,
    design_sweep as design_sweep,
    pdc_h2 as pdc_h2,
)
from .certify import (
    blended_loop as blended_loop,
    certificate as certificate,
    certify_design as certify_design,
    certify_gains as certify_gains,
    h2_squared as h2_squared,
    input_bound_check as input_bound_check,
    lam_residuals as lam_residuals,
    membership_grid as membership_grid,
    pair_abscissa as pair_abscissa,
    peak_channel_check as peak_channel_check,
)
from .eigenstructure import (
    gains_from_free as gains_from_free,
    gains_from_slack as gains_from_slack,
    lam_multiplicity as lam_multiplicity,
    null_basis as null_basis,
    structured_slack as structured_slack,
)
from .export import export_arrays as export_arrays, export_design as export_design
from .gradient import (
    ChannelGradient as ChannelGradient,
    GammaAnalysis as GammaAnalysis,
    certified_gamma as certified_gamma,
)
from .h2 import DesignProblem as DesignProblem, SDPSolution as SDPSolution
from .interop import closed_loop_statespace as closed_loop_statespace
from .lmi import definiteness_margin as definiteness_margin
from .peak import peak_gain as peak_gain, peak_rows as peak_rows
from .scaling import Scaling as Scaling, compute_scaling as compute_scaling
from .sensitivity import (
    DesignSensitivity as DesignSensitivity,
    FailedSensitivity as FailedSensitivity,
    design_sensitivity as design_sensitivity,
    sensitivity_sweep as sensitivity_sweep,
)
from .sliding import (
    sliding_lmi as sliding_lmi,
    surface_residual as surface_residual,
    surfaces_from_gains as surfaces_from_gains,
)
from .solver import (
    AUTO_IPM_MIN_CONIC_DIM as AUTO_IPM_MIN_CONIC_DIM,
    IPM as IPM,
    SCS as SCS,
    AbstractCvxpySolver as AbstractCvxpySolver,
    AbstractSDPSolver as AbstractSDPSolver,
    Auto as Auto,
    Clarabel as Clarabel,
    SolverOutcome as SolverOutcome,
    as_solver as as_solver,
    check_point as check_point,
    conic_dimension as conic_dimension,
)
