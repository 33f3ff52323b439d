"""The offline design layer (NumPy + cvxpy): H2 LMIs with generalized partial eigenstructure
assignment (Lemma 2, Lemma 3, eqs. (33)-(59)) and a-posteriori certificates."""

from ._errors import DesignError as DesignError
from ._result import Design as Design, FailedDesign as FailedDesign
from ._system import System as System, as_system as as_system
from .algorithm import design as design, design_sweep as design_sweep, pdc_h2 as pdc_h2
from .certify import (
    certify_design as certify_design,
    certify_gains as certify_gains,
    h2_squared as h2_squared,
    membership_grid as membership_grid,
)
from .eigenstructure import (
    gains as gains,
    lam_multiplicity as lam_multiplicity,
    null_basis as null_basis,
    structured_gy as structured_gy,
)
from .h2 import DesignProblem as DesignProblem
from .interop import closed_loop_statespace as closed_loop_statespace
from .scaling import Scaling as Scaling, compute_scaling as compute_scaling
from .sliding import sliding_exact as sliding_exact, sliding_lmi as sliding_lmi
