"""The interface the control laws share, and the per-case binding used by the simulator.

A law is an `equinox.Module` whose gains are array leaves (K "r m n", S "r m n", lam); a
stack of designs is a leading batch axis on them ("B r m n", "B"), so `jax.vmap` runs a
lambda sweep. A law may carry a *controller plant*: the plant whose T-S model and
memberships the controller uses. `None` means "the simulated plant itself"; a nominal
plant while the simulated one varies models premise mis-estimation.

`bind(plant)` is called once per case, outside the ODE: it builds the law's tables (a
record, an `equinox.Module`, of rule inverses and products) and, when the memberships do
not depend on the state (the half-car: the premises are the masses), evaluates them once
and blends the gains once. The bound law is what the vector field calls.

No `from __future__ import annotations` here: equinox reads the `AbstractVar` annotations
at class creation.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from equinox import AbstractVar
from jaxtyping import Array, Float

from ..plants import AbstractPlant
from ._inspect import memberships_depend_on_state


class LawOutput(eqx.Module):
    """What a law returns at (t, x, aux): the input u, the blended surface value sigma
    (zeros for PDC) and the desired state x_d (zeros when not tracking)."""

    u: Float[Array, " m"]
    sigma: Float[Array, " m"]
    x_d: Float[Array, " n"]


class AbstractSlidingTables(eqx.Module):
    """The tables of a law with sliding surfaces: at least SB1 = S_i B1_i "r m m" (what the
    switching gain reads, `LemmaOneGain`)."""

    SB1: AbstractVar[Float[Array, "r m m"]]


class AbstractLaw(eqx.Module):
    """A state-feedback law. Subclasses define the fields `K`, `lam`, `ctrl_plant` and
    implement `from_design`, `tables` and `evaluate`; laws with an internal ODE state (the
    tracking law's desired state generator) also override `init_aux` and `aux_rhs`.

    `rule_leaves` names the fields stacked per rule ("r m n"); they carry a batch axis iff
    their ndim is 4. Every other array leaf is batched iff its ndim >= 1 (so keep
    scalar parameters scalar).
    """

    K: AbstractVar[Float[Array, "*B r m n"]]
    lam: AbstractVar[Float[Array, "*B"]]
    ctrl_plant: AbstractVar[AbstractPlant | None]

    rule_leaves = ("K",)

    @classmethod
    @abc.abstractmethod
    def from_design(cls, design, *, ctrl_plant: AbstractPlant | None = None, **parts) -> "AbstractLaw":
        """The law of `design` (a Design, a dict with K, S, lam, or a list of those: a stack
        of designs; `design_arrays` reads them), with the parts this law has (keywords; None:
        the default). What `make_law(name, design, ...)` calls: it passes `ctrl_plant` and
        only the parts given, and refuses a part this signature does not name."""

    @abc.abstractmethod
    def tables(self, ctrl: AbstractPlant, h0: Array | None) -> eqx.Module:
        """The law's tables, a record (an `equinox.Module` of arrays), built once per case
        from the controller plant's T-S model; h0 are the frozen memberships (None when they
        depend on the state)."""

    @abc.abstractmethod
    def evaluate(self, bound: "BoundLaw", t, x, aux) -> LawOutput:
        """u, sigma and x_d at (t, x, aux)."""

    def init_aux(self, bound: "BoundLaw", t0, x0):
        """The law's extra ODE state at t0 (none by default)."""
        return jnp.zeros((0,), dtype=x0.dtype)

    def aux_rhs(self, bound: "BoundLaw", t, x, aux):
        """Its time derivative (none by default)."""
        return jnp.zeros((0,), dtype=x.dtype)

    def check(self, plant: AbstractPlant) -> None:
        """Eager structural checks against one (unbatched) plant; raise ValueError."""
        model = (self.ctrl_plant if self.ctrl_plant is not None else plant).ts_model()
        r, n, m = model.B1.shape
        for name in self.rule_leaves:
            v = getattr(self, name)
            if v is not None and tuple(v.shape[-3:]) != (r, m, n):
                raise ValueError(f"{type(self).__name__}: {name} must be (r, m, n) = {(r, m, n)} for "
                                 f"this plant, got {tuple(v.shape)}")

    def bind(self, plant: AbstractPlant) -> "BoundLaw":
        """Attach the controller plant (default: `plant`), decide whether its memberships
        depend on x, and build the rule tables (once per case, outside the ODE)."""
        ctrl = self.ctrl_plant if self.ctrl_plant is not None else plant
        n = jax.eval_shape(ctrl.initial_state).shape[-1]  # the state dimension, nothing traced
        frozen = not memberships_depend_on_state(ctrl, n)
        h0 = ctrl.memberships(jnp.zeros(n)) if frozen else None
        tab = self.tables(ctrl, h0)
        if not isinstance(tab, eqx.Module):
            raise TypeError(f"{type(self).__name__}.tables: must return a record (an equinox.Module), "
                            f"got {type(tab).__name__}")
        return BoundLaw(law=self, ctrl=ctrl, tab=tab, h0=h0)


class BoundLaw(eqx.Module):
    """A law bound to one case: controller plant, the law's tables (the record its
    `tables` returned), optional frozen h."""

    law: AbstractLaw
    ctrl: AbstractPlant
    tab: eqx.Module
    h0: Array | None

    def memberships(self, x):
        return self.h0 if self.h0 is not None else self.ctrl.memberships(x)

    def __call__(self, t, x, aux) -> LawOutput:
        return self.law.evaluate(self, t, x, aux)

    def init_aux(self, t0, x0):
        return self.law.init_aux(self, t0, x0)

    def aux_rhs(self, t, x, aux):
        return self.law.aux_rhs(self, t, x, aux)


def blend(h: Float[Array, " r"], M: Float[Array, "r ..."]) -> Array:
    """sum_i h_i M_i (eqs. (6), (23))."""
    return jnp.tensordot(h, M, axes=1)


def check_gains(K, S, lam, name: str) -> None:
    """Shape checks (before any solver runs). K, S: (..., r, m, n); lam scalar or (...,)."""
    if K.ndim not in (3, 4):
        raise ValueError(f"{name}: K must be stacked rule gains (r, m, n) or a stack of designs "
                         f"(B, r, m, n), got shape {K.shape}")
    if S is not None and S.shape != K.shape:
        raise ValueError(f"{name}: S must have the shape of K {K.shape}, got {S.shape}")
    if lam is not None and jnp.ndim(lam) != K.ndim - 3:
        raise ValueError(f"{name}: lam must be a scalar per design (shape {K.shape[:-3]}), "
                         f"got shape {jnp.shape(lam)}")
