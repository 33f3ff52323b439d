"""T-S fuzzy modelling: sector weights, product inference, the stacked rule model."""

from ._membership import (
    normalized_memberships as normalized_memberships,
    sector_weights as sector_weights,
)
from ._model import Channel as Channel, TSModel as TSModel
