"""The switching gain rho(x) of the sliding-mode laws (Lemma 1; eqs. (13), (24), (75)).

Lemma 1: with rho >= ||S_i B1_i fbar_i|| for every rule i, V = sigma' sigma / 2 decreases
as V' <= lambda ||sigma||^2 on the sliding variable. The package's matched term is the
controller plant's actuator term fbar = g(x) (`AbstractPlant.actuator_term`), so the
smallest admissible gain at x is max_i ||S_i B1_i g(x)||.

A gain is an `equinox.Module` called with the bound law (controller plant `bound.ctrl`,
its tables `bound.tab`, an `AbstractSlidingTables` with `bound.tab.SB1` = S_i B1_i "r m m")
and the state; write another by subclassing `AbstractGain` and implementing `__call__`.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING

import equinox as eqx
from jaxtyping import Array, Float

from ..core.signals import safe_sqrt, sum_sq
from ._algebra import matvec, max_first
from ._scalars import check_scalar, scalar

if TYPE_CHECKING:
    from ._interface import BoundLaw


class AbstractGain(eqx.Module):
    """rho(x) >= 0, the size of the switching term -rho unit(sigma)."""

    @abc.abstractmethod
    def __call__(self, bound: BoundLaw, x: Float[Array, " n"]) -> Float[Array, ""]:
        """rho at the plant state x."""


class LemmaOneGain(AbstractGain):
    """rho(x) = (1 + margin) max_i ||S_i B1_i g(x)|| + floor (Lemma 1).

    margin >= 0: the relative margin over Lemma 1's lower bound max_i ||S_i B1_i g(x)||
    (0.1: ten percent above it). floor >= 0: a constant added to rho, so rho >= floor
    everywhere; floor > 0 turns V' <= lambda ||sigma||^2 into finite-time reaching,
    d||sigma||/dt <= lambda ||sigma|| - floor (away from sigma = 0), and keeps a switching
    term where g(x) = 0. Defaults (0.1, 0): the gain of the CLI, `refine` and `reproduce`.
    With margin = floor = 0 it is `AbstractPlant.rho_bound(x, S)` of the controller plant.
    """

    margin: Float[Array, "*B"] = eqx.field(default=0.1, converter=scalar)
    floor: Float[Array, "*B"] = eqx.field(default=0.0, converter=scalar)

    def __check_init__(self):
        check_scalar("margin", self.margin, positive=False)
        check_scalar("floor", self.floor, positive=False)

    def __call__(self, bound, x):
        g = bound.ctrl.actuator_term(x)
        v = matvec(bound.tab.SB1, g)  # (r, m): S_i B1_i g(x)
        # max_i ||v_i|| = sqrt(max_i ||v_i||^2) (sqrt is monotone and correctly rounded)
        return (1.0 + self.margin) * safe_sqrt(max_first(sum_sq(v))) + self.floor
