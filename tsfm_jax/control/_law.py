"""The interface the control laws share, and the per-case binding used by the simulator.

A law is an `equinox.Module` holding gains (arrays; a stack of designs is a leading batch
axis on them) and, optionally, a *controller plant*: the plant whose T-S model and
memberships the controller uses. `None` means "the simulated plant itself". Passing a
nominal plant while the simulated one varies models premise mis-estimation (the
controller assumes nominal masses).

`bind(plant)` is called once per case, outside the ODE: it builds the rule tables
(inverses, products) and, when the memberships do not depend on the state (the half-car:
premises are the masses), evaluates them once. The bound law is what the vector field
calls.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..plants import AbstractPlant

SWITCHES = ("exact", "boundary")


def _attr_or_key(obj, name):
    if isinstance(obj, dict):
        if name not in obj:
            raise ValueError(f"design: missing {name!r}")
        return obj[name]
    if not hasattr(obj, name):
        raise ValueError(f"design: object of type {type(obj).__name__} has no attribute {name!r}")
    return getattr(obj, name)


def memberships_depend_on_state(plant: AbstractPlant, x: Float[Array, " n"]) -> bool:
    """True unless `plant.memberships(x)` provably ignores x (checked on its jaxpr)."""
    jaxpr = jax.make_jaxpr(lambda p, xx: p.memberships(xx))(plant, x).jaxpr
    xvar = jaxpr.invars[-1]
    used = set()
    for eqn in jaxpr.eqns:
        for v in eqn.invars:
            if isinstance(v, jax.core.Var):
                used.add(v)
    return xvar in used or xvar in jaxpr.outvars


def unit_switch(sigma, switch: str, eps):
    """sigma/||sigma|| (exact, 0 at sigma = 0) or the boundary layer sigma/(||sigma|| + eps).

    The exact form uses a double-where so that it is NaN-free (also its derivative) at 0.
    """
    sq = jnp.sum(sigma**2, axis=-1, keepdims=True)
    if switch == "boundary":
        # sqrt(sq + tiny) keeps d/dsigma finite at sigma = 0
        return sigma / (jnp.sqrt(sq + 1e-300) + eps)
    safe = jnp.where(sq > 0, sq, 1.0)
    return jnp.where(sq > 0, sigma / jnp.sqrt(safe), 0.0)


class LawOutput(eqx.Module):
    u: Float[Array, " m"]
    sigma: Float[Array, " m"]
    x_d: Float[Array, " n"]


class AbstractLaw(eqx.Module):
    """Common fields: K (r,m,n), S (r,m,n) or None, lam (scalar), ctrl_plant."""

    @abc.abstractmethod
    def tables(self, ctrl: AbstractPlant) -> dict:
        """Rule tables built once per case from the controller plant's T-S model."""

    @abc.abstractmethod
    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        """u, sigma and x_d at (t, x, aux)."""

    def n_aux(self, n: int) -> int:
        """Number of extra ODE states the law integrates beside the plant (x_d)."""
        return 0

    def init_aux(self, bound: BoundLaw, t0, x0):
        return jnp.zeros((0,), dtype=x0.dtype)

    def aux_rhs(self, bound: BoundLaw, t, x, aux):
        return jnp.zeros((0,), dtype=x.dtype)

    def bind(self, plant: AbstractPlant, *, frozen_memberships: bool | None = None,
             x_example=None) -> BoundLaw:
        """Attach the controller plant (default: `plant`), build the rule tables and, if the
        memberships do not depend on x, evaluate them once (`frozen_memberships=None`: decide
        from the jaxpr of `memberships`)."""
        ctrl = self.ctrl_plant if self.ctrl_plant is not None else plant
        if frozen_memberships is None:
            xe = ctrl.initial_state() if x_example is None else x_example
            frozen_memberships = not memberships_depend_on_state(ctrl, xe)
        h0 = ctrl.memberships(ctrl.initial_state()) if frozen_memberships else None
        return BoundLaw(law=self, ctrl=ctrl, tab=self.tables(ctrl), h0=h0)


class BoundLaw(eqx.Module):
    """A law bound to one case: controller plant, rule tables, optional frozen h."""

    law: AbstractLaw
    ctrl: AbstractPlant
    tab: dict
    h0: Array | None

    def memberships(self, x):
        return self.h0 if self.h0 is not None else self.ctrl.memberships(x)

    def __call__(self, t, x, aux) -> LawOutput:
        return self.law.evaluate(self, t, x, aux)

    def init_aux(self, t0, x0):
        return self.law.init_aux(self, t0, x0)

    def aux_rhs(self, t, x, aux):
        return self.law.aux_rhs(self, t, x, aux)


def check_gains(K, S, lam, name: str):
    """Shape checks (before any solver runs). K, S: (..., r, m, n); lam scalar or (...,)."""
    if K.ndim < 3:
        raise ValueError(f"{name}: K must be stacked rule gains (r, m, n), got shape {K.shape}")
    if S is not None and S.shape != K.shape:
        raise ValueError(f"{name}: S must have the shape of K {K.shape}, got {S.shape}")
    if lam is not None and jnp.ndim(lam) != K.ndim - 3:
        raise ValueError(f"{name}: lam must be a scalar per design (shape {K.shape[:-3]}), "
                         f"got shape {jnp.shape(lam)}")


def sliding_gain(bound: BoundLaw, x, margin, eta):
    """rho(x) = (1 + margin) max_i ||S_i B1_i g(x)|| + eta (Lemma 1: rho >= ||S_i B1_i fbar_i||).

    Same number as `AbstractPlant.rho_bound(x, S)` of the controller plant, from the
    precomputed S_i B1_i. `eta > 0` turns the asymptotic bound V' <= lambda ||sigma||^2 into
    finite-time reaching: d||sigma||/dt <= lambda ||sigma|| - eta.
    """
    g = bound.ctrl.actuator_term(x)
    v = jnp.einsum("rmk,k->rm", bound.tab["SB1"], g)
    return (1.0 + margin) * jnp.max(jnp.linalg.norm(v, axis=-1)) + eta
