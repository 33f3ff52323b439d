"""Fuzzy sliding mode control (eqs. (8), (12)-(13), (21)-(25), Lemma 1), built from its parts.

Rule surfaces sigma_i = S_i x (eq. (8)) with S_i B1_i = I and S_i (A_i + B1_i K_i - lambda I)
= 0 (section 6), so (S_i B1_i)^-1 S_i (lambda I - A_i) = K_i: the equivalent control of
rule i is K_i x. A sliding-mode law is the gains (K, S, lambda) and three parts, each an
`equinox.Module`:

- `switch`: unit(sigma), `BoundaryLayer(width)` (default, width = 0.01) or `ExactSwitch()`
  (switch.py);
- `gain`: rho(x), `LemmaOneGain(margin, floor)` (default margin 0.1, floor 0;
  rho = (1 + margin) max_i ||S_i B1_i g(x)|| + floor, gain.py);
- `mixing`: how the rules combine, `PerRule()` (eq. (24), the paper's law, default) or
  `Blended()` (mixing.py).

    law = SlidingMode.from_design(d)                                  # eq. (24), the defaults
    law = SlidingMode.from_design(d, switch=ExactSwitch(), mixing=Blended(),
                                  gain=LemmaOneGain(margin=0.2, floor=0.05))

The defaults are those of the CLI (`tsfm-jax simulate`), `refine` and `reproduce`.
"""

import equinox as eqx
import jax.numpy as jnp
from equinox import AbstractVar
from jaxtyping import Array, Float

from ..plants import AbstractPlant
from ._design import sliding_arrays
from ._interface import AbstractLaw, AbstractSlidingTables, BoundLaw, LawOutput, check_gains
from .gain import AbstractGain, LemmaOneGain
from .mixing import AbstractMixing, PerRule
from .switch import AbstractSwitch, BoundaryLayer


class AbstractSlidingLaw(AbstractLaw):
    """A law with rule surfaces S_i (sigma_i = S_i x or S_i x~), a switch unit(sigma) and a
    switching gain rho(x): the sliding-mode law and the tracking law."""

    S: AbstractVar[Float[Array, "*B r m n"]]
    switch: AbstractVar[AbstractSwitch]
    gain: AbstractVar[AbstractGain]

    rule_leaves = ("K", "S")

    def __check_init__(self):
        check_gains(self.K, self.S, self.lam, type(self).__name__)
        for name, cls in (("switch", AbstractSwitch), ("gain", AbstractGain)):
            v = getattr(self, name)
            if not isinstance(v, cls):
                raise ValueError(f"{name}: must be an {cls.__name__} (e.g. "
                                 f"{'BoundaryLayer(width)' if name == 'switch' else 'LemmaOneGain()'}), "
                                 f"got {v!r}")


class SlidingModeTables(AbstractSlidingTables):
    """The tables of `SlidingMode`: SB1 = S_i B1_i "r m m" and the mixing's own record."""

    SB1: Float[Array, "r m m"]
    mixing: eqx.Module


class SlidingMode(AbstractSlidingLaw):
    """Fuzzy sliding mode law from its parts (see the module docstring). Gains "r m n" or
    "B r m n" (a stack of designs); ctrl_plant: the plant the controller believes in (None:
    the simulated plant)."""

    K: Float[Array, "*B r m n"]
    S: Float[Array, "*B r m n"]
    lam: Float[Array, "*B"]
    switch: AbstractSwitch = eqx.field(default_factory=BoundaryLayer)
    gain: AbstractGain = eqx.field(default_factory=LemmaOneGain)
    mixing: AbstractMixing = eqx.field(default_factory=PerRule)
    ctrl_plant: AbstractPlant | None = None

    def __check_init__(self):
        if not isinstance(self.mixing, AbstractMixing):
            raise ValueError(f"mixing: must be an AbstractMixing (PerRule() or Blended()), got {self.mixing!r}")

    @classmethod
    def from_design(cls, design, *, switch: AbstractSwitch | None = None, gain: AbstractGain | None = None,
                    mixing: AbstractMixing | None = None, ctrl_plant: AbstractPlant | None = None) -> "SlidingMode":
        """The law of `design` (a Design, a dict with K, S, lam, or a list of those: a stack
        of designs); parts left None take their defaults (eq. (24))."""
        K, S, lam = sliding_arrays(design, cls.__name__)
        parts = {k: v for k, v in (("switch", switch), ("gain", gain), ("mixing", mixing)) if v is not None}
        return cls(K=K, S=S, lam=lam, ctrl_plant=ctrl_plant, **parts)

    def tables(self, ctrl, h0) -> SlidingModeTables:
        model = ctrl.ts_model()
        SB1 = self.S @ model.B1  # (r, m, m)
        return SlidingModeTables(SB1=SB1, mixing=self.mixing.tables(self, model, h0, SB1))

    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        u, sigma = self.mixing(self, bound, x, self.gain(bound, x))
        return LawOutput(u=u, sigma=sigma, x_d=jnp.zeros_like(x))
