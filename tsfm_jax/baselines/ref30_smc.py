"""Ref. [30]'s law, reconstructed: T-S integral sliding mode with an adaptive switching gain.

The paper compares against ref. [30] (Li, Yu, Hilton, Liu, IEEE TIE 60(8), 2013) but states
only "an integral-type sliding surface" and "adaptive" (docs/METHOD.md section 10). This is
the textbook construction with those two features, on gains K_j from `hinf_pdc`; it is a
RECONSTRUCTION, labelled as such wherever it is plotted:

    sigma(t) = G x(t) - q(t),        q' = G (A(h) + B1(h) K(h)) x,   q(0) = G x(0),
    u = K(h) x - (rho_hat + eta) unit(sigma),                    rho_hat' = adapt ||sigma||,

with K(h) = sum_j h_j K_j, G = sum_i h_i B1_i^+ (so G B1 = I when B1 does not vary with
the rules, which holds for both examples: Example 1's B1 is constant and Example 2's
memberships are constant in time). Then sigma' = -(rho_hat + eta) unit(sigma) +
g(x) + G B2 w: sigma starts at 0 (no reaching phase: the integral-type surface) and the
adaptive gain grows until it dominates the matched term. The ODE carries q (m) and
rho_hat (1) beside the plant.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..control import (
    AbstractLaw,
    AbstractSwitch,
    BoundaryLayer,
    BoundLaw,
    LawOutput,
    blend,
    check_gains,
    design_arrays,
)
from ..plants import AbstractPlant


class IntegralAdaptiveTables(eqx.Module):
    """The tables of `IntegralAdaptiveSMC`: the rules' B1_i^+ (Gi), A_i and B1_i and, with
    frozen memberships, their blends G, Ab, B1b and the blended gain Kb (else None)."""

    Gi: Float[Array, "r m n"]
    A: Float[Array, "r n n"]
    B1: Float[Array, "r n m"]
    G: Float[Array, "m n"] | None
    Kb: Float[Array, "m n"] | None
    Ab: Float[Array, "n n"] | None
    B1b: Float[Array, "n m"] | None


class IntegralAdaptiveSMC(AbstractLaw):
    """Ref. [30]-style law (see the module docstring). K "r m n" (or "B r m n")."""

    K: Float[Array, "*B r m n"]
    lam: Float[Array, "*B"]
    adapt: Float[Array, ""] | float = 1.0
    eta: Float[Array, ""] | float = 1e-3
    switch: AbstractSwitch = eqx.field(default_factory=BoundaryLayer)
    ctrl_plant: AbstractPlant | None = None

    def __check_init__(self):
        check_gains(self.K, None, self.lam, "IntegralAdaptiveSMC")
        if not isinstance(self.switch, AbstractSwitch):
            raise ValueError(f"switch: must be an AbstractSwitch (BoundaryLayer(width) or ExactSwitch()), "
                             f"got {self.switch!r}")

    @classmethod
    def from_design(cls, design, *, switch: AbstractSwitch | None = None,
                    ctrl_plant: AbstractPlant | None = None) -> IntegralAdaptiveSMC:
        """The law on the gains K and lam of `design` (e.g. `hinf_pdc`'s), adapt and eta at
        their defaults; switch None: `BoundaryLayer()`."""
        K, _, lam = design_arrays(design)
        return cls(K=K, lam=lam, ctrl_plant=ctrl_plant, **({} if switch is None else {"switch": switch}))

    def tables(self, ctrl, h0) -> IntegralAdaptiveTables:
        model = ctrl.ts_model()
        Gi = jnp.linalg.pinv(model.B1)  # (r, m, n)
        frozen = h0 is not None
        return IntegralAdaptiveTables(
            Gi=Gi, A=model.A, B1=model.B1,
            G=blend(h0, Gi) if frozen else None, Kb=blend(h0, self.K) if frozen else None,
            Ab=blend(h0, model.A) if frozen else None, B1b=blend(h0, model.B1) if frozen else None)

    def _blended(self, bound: BoundLaw, x):
        tab = bound.tab
        if tab.G is not None:
            return tab.G, tab.Kb, tab.Ab, tab.B1b
        h = bound.memberships(x)
        return blend(h, tab.Gi), blend(h, self.K), blend(h, tab.A), blend(h, tab.B1)

    def init_aux(self, bound: BoundLaw, t0, x0):
        G, _, _, _ = self._blended(bound, x0)
        return jnp.concatenate([G @ x0, jnp.zeros((1,), dtype=x0.dtype)])

    def _sigma(self, bound, x, aux):
        G, Kb, Ab, B1b = self._blended(bound, x)
        m = Kb.shape[0]
        return G @ x - aux[:m], G, Kb, Ab, B1b

    def aux_rhs(self, bound: BoundLaw, t, x, aux):
        sigma, G, Kb, Ab, B1b = self._sigma(bound, x, aux)
        dq = G @ ((Ab + B1b @ Kb) @ x)
        sq = jnp.sum(sigma**2)
        nrm = jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)
        return jnp.concatenate([dq, (self.adapt * nrm)[None]])

    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        sigma, _, Kb, _, _ = self._sigma(bound, x, aux)
        m = Kb.shape[0]
        rho = aux[m] + self.eta
        u = Kb @ x - rho * self.switch(sigma)
        return LawOutput(u=u, sigma=sigma, x_d=jnp.zeros_like(x))
