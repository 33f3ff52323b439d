"""The switching direction of the sliding-mode laws: unit(sigma) in eqs. (13), (25), (75).

The exact unit vector sigma/||sigma|| is discontinuous at sigma = 0; the boundary layer
sigma/(||sigma|| + width) is continuous (docs/METHOD.md section 2). The boundary layer is the
default everywhere (adaptive step sizes and gradients need a continuous right-hand side);
the exact switch is for checking finite-time reaching with a small fixed step.

A switch is an `equinox.Module` called on sigma "*b m" (one surface value, or one per rule
"r m"); write another by subclassing `AbstractSwitch` and implementing `__call__`.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Mapping

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import registry
from ..core.signals import sum_sq
from ._scalars import check_scalar, scalar


class AbstractSwitch(eqx.Module):
    """unit(sigma): the direction of the switching term -rho unit(sigma) (eqs. (13), (25),
    (75)). Must be NaN-free, also in its derivatives, at sigma = 0."""

    @abc.abstractmethod
    def __call__(self, sigma: Float[Array, "*b m"]) -> Float[Array, "*b m"]:
        """unit(sigma) over the last axis."""


class ExactSwitch(AbstractSwitch):
    """sigma/||sigma|| (the paper's, eq. (13)); 0 at sigma = 0. Discontinuous: use it with
    a fixed small step (finite-time reaching), not for gradients."""

    def __call__(self, sigma):
        sq = sum_sq(sigma)[..., None]
        safe = jnp.where(sq > 0, sq, 1.0)
        return jnp.where(sq > 0, sigma / jnp.sqrt(safe), 0.0)


class BoundaryLayer(AbstractSwitch):
    """sigma/(||sigma|| + width): the boundary layer of width `width` > 0 (continuous; the
    default of every law, the CLI and `refine`). Inside the layer the switch is the linear
    gain sigma/width, so the sliding variable settles where rho ||sigma|| / width balances
    the matched term instead of chattering."""

    width: Float[Array, "*B"] = eqx.field(default=1e-2, converter=scalar)

    def __check_init__(self):
        check_scalar("width", self.width, positive=True)

    def __call__(self, sigma):
        sq = sum_sq(sigma)[..., None]
        safe = jnp.where(sq > 0, sq, 1.0)
        return jnp.where(sq > 0, sigma / (jnp.sqrt(safe) + self.width), sigma / self.width)


#: the switches by name (`tsfm-jax simulate --switch NAME`): a live view of the registry's
#: kind "switch" (`tsfm_jax.registry`), so a switch registered later is listed too
SWITCH_NAMES: Mapping[str, type[AbstractSwitch]] = registry.Table("switch")


def switch_named(name: str, width: float = 1e-2) -> AbstractSwitch:
    """The switch called `name` in the registry ("boundary": `BoundaryLayer(width)`,
    "exact": `ExactSwitch()`): a switch class with a `width` field gets `width`, any other
    is built with its defaults. ValueError naming `switch` for an unknown name or a row that
    is not an AbstractSwitch. For the command line: the Python API takes objects."""
    cls = registry.load("switch", name, "switch")
    if not (isinstance(cls, type) and issubclass(cls, AbstractSwitch)):
        raise ValueError(f"switch: {name!r} is registered as {registry.entry('switch', name).target!r}, "
                         f"which is not an AbstractSwitch subclass")
    if "width" in {f.name for f in dataclasses.fields(cls)}:
        return cls(width=width)
    return cls()
