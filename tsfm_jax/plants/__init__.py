"""Plants: the plant contract (AbstractPlant), the two examples of the paper and the
inverted pendulum on a cart (docs/OWN_PLANT.md): physics in JAX, T-S models, channels."""

from . import (
    half_car as half_car,
    inverted_pendulum as inverted_pendulum,
    mass_spring as mass_spring,
    road as road,
)
from ._base import (
    AbstractPlant as AbstractPlant,
    BoundsRecord as BoundsRecord,
    Cases as Cases,
    Parameter as Parameter,
    as_batch as as_batch,
    leaf_fields as leaf_fields,
    param as param,
)
from ._limits import checked_actuator_limits as checked_actuator_limits
from .half_car import HalfCar as HalfCar
from .inverted_pendulum import InvertedPendulum as InvertedPendulum
from .mass_spring import MassSpring as MassSpring
