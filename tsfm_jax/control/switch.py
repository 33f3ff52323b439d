"""The switching part of the sliding-mode laws: the unit vector of eqs. (13), (25), (75)
(exact, or the boundary layer) and the gain rho(x) of Lemma 1."""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..core.signals import safe_sqrt, sum_sq
from ._algebra import matvec, max_first

if TYPE_CHECKING:
    from ._interface import BoundLaw

SWITCHES = ("exact", "boundary")


def unit_switch(sigma: Float[Array, "*b m"], switch: str, eps) -> Float[Array, "*b m"]:
    """The unit vector of eqs. (13), (25), (75): sigma/||sigma|| ("exact", 0 at sigma = 0)
    or the boundary layer sigma/(||sigma|| + eps) ("boundary"; continuous, for adaptive
    steps and gradients). Both are NaN-free, also in their derivatives, at sigma = 0."""
    sq = sum_sq(sigma)[..., None]
    safe = jnp.where(sq > 0, sq, 1.0)
    if switch == "boundary":
        return jnp.where(sq > 0, sigma / (jnp.sqrt(safe) + eps), sigma / eps)
    if switch == "exact":
        return jnp.where(sq > 0, sigma / jnp.sqrt(safe), 0.0)
    raise ValueError(f"switch: must be one of {SWITCHES}, got {switch!r}")


def sliding_gain(bound: BoundLaw, x, margin, eta):
    """rho(x) = (1 + margin) max_i ||S_i B1_i g(x)|| + eta (Lemma 1: rho >= ||S_i B1_i fbar_i||).

    g(x) is the controller plant's `actuator_term`; S_i B1_i is precomputed. `eta > 0` turns
    V' <= lambda ||sigma||^2 into finite-time reaching: d||sigma||/dt <= lambda ||sigma|| - eta
    (away from sigma = 0).
    """
    g = bound.ctrl.actuator_term(x)
    v = matvec(bound.tab["SB1"], g)  # (r, m): S_i B1_i g(x)
    # max_i ||v_i|| = sqrt(max_i ||v_i||^2) (sqrt is monotone and correctly rounded)
    return (1.0 + margin) * safe_sqrt(max_first(sum_sq(v))) + eta
