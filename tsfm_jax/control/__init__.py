"""Control laws in pure JAX: PDC (eq. (6)), fuzzy sliding mode (eqs. (12)-(13), (22)-(25))
built from its parts (switch, gain, mixing), output tracking (eqs. (60)-(75)); `make_law`
builds them from a Design by kind name (the names: `tsfm_jax.registry`)."""

from ._design import design_arrays as design_arrays
from ._inspect import memberships_depend_on_state as memberships_depend_on_state
from ._interface import (
    AbstractLaw as AbstractLaw,
    AbstractSlidingTables as AbstractSlidingTables,
    BoundLaw as BoundLaw,
    LawOutput as LawOutput,
    blend as blend,
    check_gains as check_gains,
)
from .eigenstructure import (
    gains_from_free_jax as gains_from_free_jax,
    gains_from_slack_jax as gains_from_slack_jax,
    structured_slack_jax as structured_slack_jax,
    surface_residual_jax as surface_residual_jax,
    surfaces_from_gains_jax as surfaces_from_gains_jax,
)
from .gain import AbstractGain as AbstractGain, LemmaOneGain as LemmaOneGain
from .make import (
    LAWS as LAWS,
    SLIDING_LAWS as SLIDING_LAWS,
    law_class as law_class,
    make_law as make_law,
)
from .mixing import (
    MIXING_NAMES as MIXING_NAMES,
    AbstractMixing as AbstractMixing,
    Blended as Blended,
    BlendedTables as BlendedTables,
    PerRule as PerRule,
    PerRuleTables as PerRuleTables,
    mixing_named as mixing_named,
)
from .pdc import PDC as PDC, PDCTables as PDCTables
from .placement import placement_design as placement_design
from .smc import (
    AbstractSlidingLaw as AbstractSlidingLaw,
    SlidingMode as SlidingMode,
    SlidingModeTables as SlidingModeTables,
)
from .switch import (
    SWITCH_NAMES as SWITCH_NAMES,
    AbstractSwitch as AbstractSwitch,
    BoundaryLayer as BoundaryLayer,
    ExactSwitch as ExactSwitch,
    switch_named as switch_named,
)
from .tracking import Tracking as Tracking, TrackingTables as TrackingTables
