"""The switching direction of the sliding-mode laws: unit(sigma) in eqs. (13), (25), (75).

The exact unit vector sigma/||sigma|| is discontinuous at sigma = 0; the boundary layer
sigma/(||sigma|| + eps) is continuous (docs/METHOD.md section 2). The boundary layer is the
default everywhere (adaptive step sizes and gradients need a continuous right-hand side);
the exact switch is for checking finite-time reaching with a small fixed step.

A switch is an `equinox.Module` called on sigma "*b m" (one surface value, or one per rule
"r m"); write another by subclassing `AbstractSwitch` and implementing `__call__`.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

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
    """sigma/(||sigma|| + eps): the boundary layer of width `eps` > 0 (continuous; the
    default of every law, the CLI and `refine`). Inside the layer the switch is the linear
    gain sigma/eps, so the sliding variable settles where rho ||sigma|| / eps balances the
    matched term instead of chattering."""

    eps: Float[Array, "*B"] = eqx.field(default=1e-2, converter=scalar)

    def __check_init__(self):
        check_scalar("eps", self.eps, positive=True)

    def __call__(self, sigma):
        sq = sum_sq(sigma)[..., None]
        safe = jnp.where(sq > 0, sq, 1.0)
        return jnp.where(sq > 0, sigma / (jnp.sqrt(safe) + self.eps), sigma / self.eps)


#: the switches by their command-line names (`tsfm-jax simulate --switch NAME`)
SWITCH_NAMES: dict[str, type[AbstractSwitch]] = {"boundary": BoundaryLayer, "exact": ExactSwitch}


def switch_named(name: str, eps: float = 1e-2) -> AbstractSwitch:
    """The switch called `name` ("boundary": `BoundaryLayer(eps)`, "exact": `ExactSwitch()`);
    ValueError naming `switch` for another name. For the command line and old spellings."""
    if name == "boundary":
        return BoundaryLayer(eps)
    if name == "exact":
        return ExactSwitch()
    raise ValueError(f"switch: must be one of {tuple(SWITCH_NAMES)}, got {name!r}")
