"""T-S fuzzy modelling: sector weights, product inference, the stacked rule model and the
automatic sector-nonlinearity construction (docs/METHOD.md section 1)."""

from ._membership import (
    normalized_memberships as normalized_memberships,
    sector_weights as sector_weights,
)
from ._model import Channel as Channel, TSModel as TSModel
from .sector import (
    Premise as Premise,
    PremiseBounds as PremiseBounds,
    SectorModel as SectorModel,
    SectorSpec as SectorSpec,
    default_rules as default_rules,
    sector_model as sector_model,
)
