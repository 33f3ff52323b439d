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

The law is built from the same parts as `SlidingMode` (switch, gain; its mixing is eq. (75)'s
per-rule switch). Its generator is the plant's: `generator=None` (the default) means the
controller plant's `tracking_generator()`, resolved when the law is checked or bound; a
plant without one is a ValueError naming it.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..core.reference import ChainGenerator
from ..plants import AbstractPlant
from ._design import sliding_arrays
from ._interface import AbstractSlidingTables, BoundLaw, LawOutput, blend
from .gain import AbstractGain, LemmaOneGain
from .smc import AbstractSlidingLaw
from .switch import AbstractSwitch, BoundaryLayer


class TrackingTables(AbstractSlidingTables):
    """The tables of `Tracking`: SB1 = S_i B1_i, W = (S_i B1_i)^-1 and the controller plant's
    rule matrices A_i, B1_i (blended at each x, eqs. (68), (71), (73))."""

    SB1: Float[Array, "r m m"]
    W: Float[Array, "r m m"]
    A: Float[Array, "r n n"]
    B1: Float[Array, "r n m"]


class Tracking(AbstractSlidingLaw):
    """Practical input eq. (73) with tau from eqs. (74)-(75). Gains "r m n" or "B r m n".

    generator: the desired-state generator of eqs. (71)-(72); None (default): the controller
    plant's `tracking_generator()` (ValueError naming the plant when it has none).
    switch, gain: as `SlidingMode` (defaults `BoundaryLayer(0.01)`, `LemmaOneGain()`)."""

    K: Float[Array, "*B r m n"]
    S: Float[Array, "*B r m n"]
    lam: Float[Array, "*B"]
    generator: ChainGenerator | None = None
    switch: AbstractSwitch = eqx.field(default_factory=BoundaryLayer)
    gain: AbstractGain = eqx.field(default_factory=LemmaOneGain)
    ctrl_plant: AbstractPlant | None = None

    @classmethod
    def from_design(cls, design, *, generator: ChainGenerator | None = None, switch: AbstractSwitch | None = None,
                    gain: AbstractGain | None = None, ctrl_plant: AbstractPlant | None = None) -> Tracking:
        """The tracking law of `design` (a Design, a dict with K, S, lam, or a list of those);
        parts left None take their defaults, the generator the plant's."""
        K, S, lam = sliding_arrays(design, cls.__name__)
        parts = {k: v for k, v in (("switch", switch), ("gain", gain)) if v is not None}
        return cls(K=K, S=S, lam=lam, generator=generator, ctrl_plant=ctrl_plant, **parts)

    def generator_for(self, plant: AbstractPlant):
        """The generator used with `plant` (the controller plant): the law's own, else the
        plant's `tracking_generator()`; ValueError naming the plant when there is none."""
        if self.generator is not None:
            return self.generator
        gen = plant.tracking_generator()
        if gen is None:
            raise ValueError(f"generator: the plant {type(plant).__name__} has no tracking task "
                             f"({type(plant).__name__}.tracking_generator() returns None); pass "
                             f"generator=ChainGenerator(reference, n, y_index, v_index) to the tracking law")
        return gen

    def _ctrl(self, plant):
        return self.ctrl_plant if self.ctrl_plant is not None else plant

    def check(self, plant):
        super().check(plant)
        ctrl = self._ctrl(plant)
        self.generator_for(ctrl).check(ctrl.ts_model())

    def bind(self, plant) -> BoundLaw:
        """As `AbstractLaw.bind`, with the generator resolved from the controller plant."""
        if self.generator is None:
            gen = self.generator_for(self._ctrl(plant))
            return eqx.tree_at(lambda law: law.generator, self, gen, is_leaf=lambda v: v is None).bind(plant)
        return super().bind(plant)

    def tables(self, ctrl, h0) -> TrackingTables:
        model = ctrl.ts_model()
        SB1 = self.S @ model.B1
        return TrackingTables(SB1=SB1, W=jnp.linalg.inv(SB1), A=model.A, B1=model.B1)

    def init_aux(self, bound, t0, x0):
        return self.generator.init(t0, x0)

    def aux_rhs(self, bound, t, x, aux):
        A_x = blend(bound.memberships(x), bound.tab.A)
        return self.generator.rhs(t, aux, A_x)

    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        tab = bound.tab
        h = bound.memberships(x)
        xd, dxd_bot = self.generator.desired(t, aux)
        e = x - xd
        rho = self.gain(bound, x)
        sig_i = self.S @ e  # (r, m), sigma_i = S_i x~
        tau_n = -rho * blend(h, jnp.einsum("rmk,rk->rm", tab.W, self.switch(sig_i)))  # eq. (75)
        tau = blend(h, self.K) @ e + tau_n  # eq. (74)
        rows = jnp.array(self.generator.input_rows, dtype=int)
        A_x = blend(h, tab.A)
        B_x = blend(h, tab.B1)[rows]  # B(x) of eq. (68), (m, m)
        u = tau - jnp.linalg.solve(B_x, A_x[rows] @ xd - dxd_bot)  # eq. (73)
        return LawOutput(u=u, sigma=blend(h, sig_i), x_d=xd)
