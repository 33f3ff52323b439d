"""Output tracking by fuzzy sliding mode (eqs. (60)-(75), Theorem 1; docs/METHOD.md section 7).

Error x~ = x - x_d. With g1(x) = sum_i h_i B1_i = [0; B(x)] (eq. (68)) in the rows the input
enters ("input rows"; Example 1: the input enters X2, so the states are read in the
permuted order (X1, X3, X4 | X2): top rows = all but X2, bottom row = X2):

    desired state (eqs. (71)-(72)):  x_d,top' = A(x)_top x_d,   ybar = h(x_d) = reference,
    tau  = sum_i h_i K_i x~ + tau_n                                          (eq. (74)),
    tau_n = -sum_i h_i (S_i B1_i)^-1 rho unit(sigma_i),  sigma_i = S_i x~     (eq. (75)),
    u    = tau - B(x)^-1 (A(x)_bottom x_d - x_d,bottom')                      (eq. (73)),

with A(x) = sum_i h_i(x) A_i at the plant state and rho as in Lemma 1.

`ChainGenerator` (in `tsfm_jax.core.reference`, where the plants take it from) solves eqs. (71)-(72) when the tracked state y has derivative state v
(row y of every A_i is e_v, v an input row): x_d[y] = r, x_d[v] = r' (the row-y equation of
(71)), x_d,bottom' = r'', and the other top components of x_d are the ODE state
integrated beside the plant. That is Example 1 (y = X1, v = X2).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..core.reference import ChainGenerator
from ..plants import AbstractPlant
from ._interface import AbstractLaw, BoundLaw, LawOutput, blend, check_gains
from .switch import SWITCHES, sliding_gain, unit_switch


class Tracking(AbstractLaw):
    """Practical input eq. (73) with tau from eqs. (74)-(75). Gains "r m n" or "B r m n"."""

    K: Float[Array, "*B r m n"]
    S: Float[Array, "*B r m n"]
    lam: Float[Array, "*B"]
    generator: ChainGenerator
    eps: Float[Array, ""] | float = 1e-2
    margin: Float[Array, ""] | float = 0.1
    eta: Float[Array, ""] | float = 0.0
    switch: str = eqx.field(static=True, default="boundary")
    ctrl_plant: AbstractPlant | None = None

    rule_leaves = ("K", "S")

    def __check_init__(self):
        check_gains(self.K, self.S, self.lam, "Tracking")
        if self.switch not in SWITCHES:
            raise ValueError(f"switch: must be one of {SWITCHES}, got {self.switch!r}")

    def check(self, plant):
        super().check(plant)
        self.generator.check((self.ctrl_plant if self.ctrl_plant is not None else plant).ts_model())

    def tables(self, ctrl, h0):
        model = ctrl.ts_model()
        SB1 = self.S @ model.B1
        return {"SB1": SB1, "W": jnp.linalg.inv(SB1), "A": model.A, "B1": model.B1}

    def n_aux(self, n):
        return len(self.generator.free)

    def init_aux(self, bound, t0, x0):
        return self.generator.init(t0, x0)

    def aux_rhs(self, bound, t, x, aux):
        A_x = blend(bound.memberships(x), bound.tab["A"])
        return self.generator.rhs(t, aux, A_x)

    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        tab = bound.tab
        h = bound.memberships(x)
        xd, dxd_bot = self.generator.desired(t, aux)
        e = x - xd
        rho = sliding_gain(bound, x, self.margin, self.eta)
        sig_i = self.S @ e  # (r, m), sigma_i = S_i x~
        tau_n = -rho * blend(h, jnp.einsum("rmk,rk->rm", tab["W"], unit_switch(sig_i, self.switch, self.eps)))
        tau = blend(h, self.K) @ e + tau_n  # eq. (74)
        rows = jnp.array(self.generator.input_rows, dtype=int)
        A_x = blend(h, tab["A"])
        B_x = blend(h, tab["B1"])[rows]  # B(x) of eq. (68), (m, m)
        u = tau - jnp.linalg.solve(B_x, A_x[rows] @ xd - dxd_bot)  # eq. (73)
        return LawOutput(u=u, sigma=blend(h, sig_i), x_d=xd)
