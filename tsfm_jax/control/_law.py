"""Earlier home of the law interface, now split by job: _interface.py (AbstractLaw,
BoundLaw, LawOutput, blend, check_gains), _inspect.py (memberships_depend_on_state),
_algebra.py (unrolled algebra with custom derivatives), switch.py (unit_switch,
sliding_gain). Import from `tsfm_jax.control` instead."""

from ._algebra import matvec as matvec, max_first as max_first, safe_norm as safe_norm, sum_sq as sum_sq
from ._inspect import memberships_depend_on_state as memberships_depend_on_state
from ._interface import (
    AbstractLaw as AbstractLaw,
    BoundLaw as BoundLaw,
    LawOutput as LawOutput,
    blend as blend,
    check_gains as check_gains,
)
from .switch import SWITCHES as SWITCHES, sliding_gain as sliding_gain, unit_switch as unit_switch
