"""Control laws in pure JAX: PDC (eq. (6)), fuzzy sliding mode (eqs. (12)-(13), (22)-(25)),
output tracking (eqs. (60)-(75)); `make_law` builds them from a Design."""

from ._inspect import memberships_depend_on_state as memberships_depend_on_state
from ._interface import (
    AbstractLaw as AbstractLaw,
    BoundLaw as BoundLaw,
    LawOutput as LawOutput,
    blend as blend,
    check_gains as check_gains,
)
from .eigenstructure import (
    gains_from_free as gains_from_free,
    gains_from_slack as gains_from_slack,
    structured_slack as structured_slack,
    surface_residual as surface_residual,
    surfaces_from_gains as surfaces_from_gains,
)
from .make import KINDS as KINDS, design_arrays as design_arrays, make_law as make_law
from .pdc import PDC as PDC
from .placement import placement_design as placement_design
from .smc import FORMS as FORMS, SlidingMode as SlidingMode
from .switch import SWITCHES as SWITCHES, sliding_gain as sliding_gain, unit_switch as unit_switch
from .tracking import Tracking as Tracking
