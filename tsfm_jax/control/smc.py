"""Fuzzy sliding mode control (eqs. (8), (12)-(13), (21)-(25), Lemma 1).

Rule surfaces sigma_i = S_i x (eq. (8)) with S_i B1_i = I and S_i (A_i + B1_i K_i - lambda I)
= 0 (section 6), so (S_i B1_i)^-1 S_i (lambda I - A_i) = K_i: the equivalent control of
rule i is K_i x.

form="blended" (the class's and `make_law`'s default, kept for code written against it;
eqs. (22)-(25) read with S = sum_i h_i S_i):
    u = sum_j h_j K_j x - rho(x) unit(sigma),   sigma = (sum_i h_i S_i) x.
form="rule" (eq. (24): eqs. (12)-(13) per rule, blended by eq. (22); the paper's law and the
default of `tsfm-jax reproduce`, `simulate`, `sweep` and `refine`, docs/READING.md #17):
    u = sum_i h_i (S_i B1_i)^-1 [S_i (lambda I - A_i) x - rho(x) unit(S_i x)],
    with the rule's own A_i (not K_i), so it differs from "blended" when the surfaces are
    not exact.
rho(x) = (1 + margin) max_i ||S_i B1_i g(x)|| + eta (Lemma 1). unit() is the exact unit
vector or the boundary layer sigma/(||sigma|| + eps) (`unit_switch`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..plants import AbstractPlant
from ._algebra import matvec
from ._interface import AbstractLaw, BoundLaw, LawOutput, blend, check_gains
from .switch import SWITCHES, sliding_gain, unit_switch

FORMS = ("blended", "rule")


class SlidingMode(AbstractLaw):
    """Fuzzy sliding mode law (see the module docstring). Gains "r m n" or "B r m n"."""

    K: Float[Array, "*B r m n"]
    S: Float[Array, "*B r m n"]
    lam: Float[Array, "*B"]
    eps: Float[Array, ""] | float = 1e-2
    margin: Float[Array, ""] | float = 0.1
    eta: Float[Array, ""] | float = 0.0
    switch: str = eqx.field(static=True, default="boundary")
    form: str = eqx.field(static=True, default="blended")
    ctrl_plant: AbstractPlant | None = None

    rule_leaves = ("K", "S")

    def __check_init__(self):
        check_gains(self.K, self.S, self.lam, "SlidingMode")
        if self.switch not in SWITCHES:
            raise ValueError(f"switch: must be one of {SWITCHES}, got {self.switch!r}")
        if self.form not in FORMS:
            raise ValueError(f"form: must be one of {FORMS}, got {self.form!r}")

    def tables(self, ctrl, h0):
        model = ctrl.ts_model()
        n = model.A.shape[-1]
        SB1 = self.S @ model.B1  # (r, m, m)
        tab = {"SB1": SB1}
        if self.form == "rule":
            W = jnp.linalg.inv(SB1)
            tab["W"] = W
            tab["E"] = W @ self.S @ (self.lam * jnp.eye(n) - model.A)
            if h0 is not None:
                tab["Eb"] = blend(h0, tab["E"])
        elif h0 is not None:
            tab["Kb"] = blend(h0, self.K)
            tab["Sb"] = blend(h0, self.S)
        return tab

    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        tab = bound.tab
        rho = sliding_gain(bound, x, self.margin, self.eta)
        if self.form == "blended":
            if "Kb" in tab:
                Kb, Sb = tab["Kb"], tab["Sb"]
            else:
                h = bound.memberships(x)
                Kb, Sb = blend(h, self.K), blend(h, self.S)
            sigma = matvec(Sb, x)
            u = matvec(Kb, x) - rho * unit_switch(sigma, self.switch, self.eps)
        else:
            h = bound.memberships(x)
            sig_i = self.S @ x  # (r, m)
            unit_i = unit_switch(sig_i, self.switch, self.eps)
            Eb = tab["Eb"] if "Eb" in tab else blend(h, tab["E"])
            u = Eb @ x - rho * blend(h, jnp.einsum("rmk,rk->rm", tab["W"], unit_i))
            sigma = blend(h, sig_i)
        return LawOutput(u=u, sigma=sigma, x_d=jnp.zeros_like(x))
