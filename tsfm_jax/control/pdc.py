"""Parallel distributed compensation u = sum_j h_j K_j x (eq. (6))."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..plants import AbstractPlant
from ._algebra import matvec
from ._design import design_arrays
from ._interface import AbstractLaw, BoundLaw, LawOutput, blend, check_gains


class PDCTables(eqx.Module):
    """The tables of `PDC`: with frozen memberships the blended gain Kb = sum_j h_j K_j,
    else None (blended at each x)."""

    Kb: Float[Array, "m n"] | None


class PDC(AbstractLaw):
    """u = sum_j h_j(mu) K_j x (eq. (6)). K "r m n" (or "B r m n" for a stack of designs)."""

    K: Float[Array, "*B r m n"]
    lam: Float[Array, "*B"]
    ctrl_plant: AbstractPlant | None = None

    def __check_init__(self):
        check_gains(self.K, None, self.lam, "PDC")

    @classmethod
    def from_design(cls, design, *, ctrl_plant: AbstractPlant | None = None) -> PDC:
        """The PDC law of `design` (a Design, a dict with K, lam, or a list of those)."""
        K, _, lam = design_arrays(design)
        return cls(K=K, lam=lam, ctrl_plant=ctrl_plant)

    def tables(self, ctrl, h0) -> PDCTables:
        return PDCTables(Kb=None if h0 is None else blend(h0, self.K))

    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        Kb = bound.tab.Kb if bound.tab.Kb is not None else blend(bound.memberships(x), self.K)
        u = matvec(Kb, x)
        return LawOutput(u=u, sigma=jnp.zeros_like(u), x_d=jnp.zeros_like(x))
