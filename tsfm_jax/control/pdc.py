"""Parallel distributed compensation u = sum_j h_j K_j x (eq. (6))."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..plants import AbstractPlant
from ._algebra import matvec
from ._design import design_arrays
from ._interface import AbstractLaw, BoundLaw, LawOutput, blend, check_gains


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

    def tables(self, ctrl, h0):
        return {} if h0 is None else {"Kb": blend(h0, self.K)}

    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        Kb = bound.tab["Kb"] if "Kb" in bound.tab else blend(bound.memberships(x), self.K)
        u = matvec(Kb, x)
        return LawOutput(u=u, sigma=jnp.zeros_like(u), x_d=jnp.zeros_like(x))
