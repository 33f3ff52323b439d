"""Control laws in pure JAX: PDC (eq. (6)), fuzzy sliding mode (eqs. (12)-(13), (22)-(25))
built from its parts (switch, gain, form), output tracking (eqs. (60)-(75)); `make_law`
builds them from a Design by kind name."""

from ._design import design_arrays as design_arrays
from ._inspect import memberships_depend_on_state as memberships_depend_on_state
from ._interface import (
    AbstractLaw as AbstractLaw,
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
from .form import (
    FORM_NAMES as FORM_NAMES,
    AbstractForm as AbstractForm,
    Blended as Blended,
    PerRule as PerRule,
    form_named as form_named,
)
from .gain import AbstractGain as AbstractGain, LemmaOneGain as LemmaOneGain
from .make import (
    LAW_KINDS as LAW_KINDS,
    LAWS as LAWS,
    SLIDING_LAW_KINDS as SLIDING_LAW_KINDS,
    make_law as make_law,
)
from .pdc import PDC as PDC
from .placement import placement_design as placement_design
from .smc import AbstractSlidingLaw as AbstractSlidingLaw, SlidingMode as SlidingMode
from .switch import (
    SWITCH_NAMES as SWITCH_NAMES,
    AbstractSwitch as AbstractSwitch,
    BoundaryLayer as BoundaryLayer,
    ExactSwitch as ExactSwitch,
    switch_named as switch_named,
)
from .tracking import Tracking as Tracking


def __getattr__(name: str):
    """The JAX eigenstructure maps' earlier names (one name, one meaning: the NumPy twins
    of tsfm_jax.design keep the plain names), warned through the alias table."""
    from .. import _aliases

    if ("tsfm_jax.control", name) in _aliases.ALIASES:
        return globals()[_aliases.renamed("tsfm_jax.control", name)]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
