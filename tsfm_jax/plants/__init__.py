"""The two example plants: physics in JAX, their T-S models and performance channels."""

from . import half_car as half_car, mass_spring as mass_spring, road as road
from ._base import (
    AbstractPlant as AbstractPlant,
    Cases as Cases,
    Parameter as Parameter,
    as_batch as as_batch,
)
from .half_car import HalfCar as HalfCar
from .mass_spring import MassSpring as MassSpring
