"""The refinement objective: a simulated cost over a batch of load cases (mean, CVaR or
worst case), optionally plus the pair-loop squared H2 term, plus the guard penalties.

    J(theta) = agg_c cost(K(theta), S(theta), case_c)                 (simulated, vmapped)
             + h2_weight * sum_psi max_ij H2sq_psi,ij(K) / ref_psi       (objective channels)
             + bound_weight * sum_theta relu(max_ij H2sq_theta,ij / (b_theta (1 - margin)) - 1)^2
             + cond_weight * sum_j relu(log cond Gs_j - log cond_max)^2,  Gs_j = T^-1 G_j T^-1
             + stab_weight * sum_ij relu((alpha_ij + margin) / margin)^2

with K_j = Y_j G_j^-1 from the free entries (eqs. (49)-(50), (55)), S_j from eqs. (56)-(59),
H2sq_ij the squared H2 norm of the frozen pair loop (A_i + B1_i K_j, B2_i, C_i + D_i K_j)
(the analysis LMI of eqs. (29)-(31) bounds its max) and alpha_ij its spectral abscissa.
The max over pairs is a lower bound of the certified gamma: the certificate is redone
after refinement (recertify.py).
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import guards as checks
from .config import AGGREGATES, Objective
from .params import AbstractParametrization


def aggregate(costs: jax.Array, how: str = "mean", alpha: float = 0.2) -> jax.Array:
    """mean; cvar: mean of the worst ceil(alpha B) costs (CVaR_alpha); max: the worst."""
    if how == "mean":
        return jnp.mean(costs)
    if how == "max":
        return jnp.max(costs)
    if how == "cvar":
        k = max(1, int(np.ceil(alpha * costs.shape[0])))
        return jnp.mean(jax.lax.top_k(costs, k)[0])
    raise ValueError(f"aggregate: expected one of {AGGREGATES}, got {how!r}")


def _channel(model, name):
    """(B2, C, D) of channel `name` (fuzzy model's `channel`), sliced in NumPy (no compiled
    gather of its own)."""
    B2, C, D = jax.tree_util.tree_map(np.asarray, model).channel(name)
    return jnp.asarray(B2), jnp.asarray(C), jnp.asarray(D)


def make_objective(param: AbstractParametrization, model, objective: Objective = Objective(), *,
                   case_cost: Callable | None = None, cases=None, h2_channels=(), h2_ref: dict | None = None,
                   bounds: dict | None = None, bound_margin: float = 0.02, cond_weight: float = 1.0,
                   stab_weight: float = 1.0, cond_hard: float = 1e10, lam0: float | None = None) -> SimulatedObjective:
    """loss(theta, key) -> (J, aux) for `loop.adam_loop` (see module docstring): a
    `SimulatedObjective`, a PyTree whose arrays (the parametrization's, the model's, the
    cases', the normalizations) are leaves, so that the loop's one compiled value-and-gradient
    serves every objective of the same structure.

    objective: the `Objective` record (aggregate `agg` with `cvar_alpha`, `batch_size`,
    `h2_weight`, and the guards cond_max, stab_margin, bound_weight; its `cost` and
    `train_steps` are not read: `case_cost` is the resolved cost on the training
    integrator). case_cost(K "r m n", S "r m n", case, lam) -> scalar: the simulated cost of
    one load case, lam the parametrization's `law_lam(theta)` (None: the design's lambda);
    an equinox Module (e.g. refinement.simulated.CaseCost) keeps the compile cache across
    objectives, a plain function is a constant of its own compile. `cases` is a PyTree whose
    leaves have a leading batch axis (vmapped). batch_size: use a random subset of that many
    cases per step (drawn from `key`). lam0: the design's lambda, given to case_cost where the
    parametrization keeps lambda fixed (law_lam None) instead of None, so that refinements
    with a fixed and with a trained lambda call the simulated term with the same structure
    (and share its compile, loop.value_and_grad); None: case_cost gets None there.
    h2_ref: normalization of the H2 term per channel (default: its value at theta = 0).
    aux["feasible"]: every cond(T^-1 G_j T^-1) <= cond_hard, every pair loop Hurwitz and J
    finite.
    """
    if not isinstance(param, AbstractParametrization):
        raise ValueError(f"param: expected an AbstractParametrization, got {type(param).__name__}")
    if not isinstance(objective, Objective):
        raise ValueError(f"objective: expected an Objective, got {type(objective).__name__}")
    obj = objective
    if case_cost is None and obj.h2_weight == 0.0:
        raise ValueError("make_objective: give case_cost (with cases) or a positive h2_weight")
    if case_cost is not None and cases is None:
        raise ValueError("cases: required with case_cost")
    A, B1 = jnp.asarray(model.A), jnp.asarray(model.B1)
    h2_channels = tuple(h2_channels)
    bounds = {c: jnp.asarray(float(b)) for c, b in dict(bounds or {}).items()}
    chans = {c: _channel(model, c) for c in sorted(set(h2_channels) | set(bounds))}
    n_cases = None
    if case_cost is not None:
        n_cases = int(jax.tree_util.tree_leaves(cases)[0].shape[0])
        if obj.batch_size is not None and not 0 < obj.batch_size <= n_cases:
            raise ValueError(f"batch_size: must be in 1..{n_cases}, got {obj.batch_size}")
    else:
        cases = None
    if obj.h2_weight and h2_ref is None:
        K0 = param.gains(param.init())
        h2_ref = {c: _worst_h2(A, B1, chans[c], K0) for c in h2_channels}
    h2_ref = {c: jnp.asarray(h2_ref[c], dtype=float) for c in h2_channels} if obj.h2_weight else {}
    term = None if case_cost is None else SimulatedTerm(case_cost, cases, n_cases, obj.agg, float(obj.cvar_alpha),
                                                        obj.batch_size)
    return SimulatedObjective(
        param=param, A=A, B1=B1, chans=chans, term=term,
        lam0=None if lam0 is None else jnp.asarray(float(lam0), dtype=jnp.float64), h2_ref=h2_ref, bounds=bounds,
        h2_channels=h2_channels, h2_weight=float(obj.h2_weight), cond_max=float(obj.cond_max),
        stab_margin=float(obj.stab_margin), bound_weight=float(obj.bound_weight), bound_margin=float(bound_margin),
        cond_weight=float(cond_weight), stab_weight=float(stab_weight), cond_hard=float(cond_hard))


def _worst_h2(A, B1, chan, K):
    B2, C, D = chan
    return jnp.max(checks.pair_h2_squared_jax(A, B1, B2, C, D, K))


class SimulatedTerm(eqx.Module):
    """The simulated part of J: agg_c case_cost(K, S, case_c, lam) over `cases` (leading case
    axis, vmapped), or over a random `batch_size` subset of them drawn from `key`."""

    case_cost: object
    cases: object
    n_cases: int = eqx.field(static=True)
    agg: str = eqx.field(static=True)
    cvar_alpha: float = eqx.field(static=True)
    batch_size: int | None = eqx.field(static=True)

    def __call__(self, K, S, lam, key):
        sel = self.cases
        if self.batch_size is not None and self.batch_size < self.n_cases:
            idx = jax.random.choice(key, self.n_cases, (self.batch_size,), replace=False)
            sel = jax.tree_util.tree_map(lambda x: x[idx], sel)
        costs = jax.vmap(lambda case: self.case_cost(K, S, case, lam))(sel)
        return aggregate(costs, self.agg, self.cvar_alpha)


class LinearizedTerm(eqx.Module):
    """A simulated term already evaluated at (K0, S0, lam0): its `value` there and its
    gradient `grads` (dK, dS, dlam; None for an input that is None). Called at (K, S, lam)
    it returns value + <(K, S, lam) - stop_gradient(K, S, lam), grads>: the value itself,
    and, differentiated, the chain rule's term grads . d(K, S, lam). loop.value_and_grad
    puts it in place of the `SimulatedTerm` of a loss."""

    value: jax.Array
    grads: tuple

    def __call__(self, K, S, lam, key):
        out = self.value
        for x, g in zip((K, S, lam), self.grads, strict=True):
            if g is not None:
                out = out + jnp.sum((x - jax.lax.stop_gradient(x)) * g)
        return out


class SimulatedObjective(eqx.Module):
    """J(theta) of the module docstring, as a PyTree: the parametrization, the model's A, B1
    and channel matrices, the simulated term (its per-case cost and cases), the H2
    normalizations and the bounds are leaves (or PyTrees of leaves); the settings (weights,
    guards) are static. Call it as loss(theta, key) -> (J, aux)."""

    param: AbstractParametrization
    A: jax.Array
    B1: jax.Array
    chans: dict
    term: SimulatedTerm | LinearizedTerm | None
    lam0: jax.Array | None
    h2_ref: dict
    bounds: dict
    h2_channels: tuple = eqx.field(static=True)
    h2_weight: float = eqx.field(static=True)
    cond_max: float = eqx.field(static=True)
    stab_margin: float = eqx.field(static=True)
    bound_weight: float = eqx.field(static=True)
    bound_margin: float = eqx.field(static=True)
    cond_weight: float = eqx.field(static=True)
    stab_weight: float = eqx.field(static=True)
    cond_hard: float = eqx.field(static=True)

    def term_inputs(self, theta) -> tuple:
        """(K, S, lam) at theta: the simulated term's inputs (lam: the parametrization's
        law_lam, or lam0 where that is None; None: the design's, to the case cost)."""
        lam = self.param.law_lam(theta)
        return (self.param.gains(theta), self.param.surfaces(theta, self.A, self.B1), self.lam0 if lam is None else lam)

    def __call__(self, theta, key):
        param, A, B1 = self.param, self.A, self.B1
        G = param.scaled_slack(theta)
        K = param.gains(theta)
        aux = {}
        J = jnp.asarray(0.0)
        if self.term is not None:
            aux["sim"] = self.term(*self.term_inputs(theta), key)
            J = J + aux["sim"]
        if self.h2_weight:
            h2 = sum(_worst_h2(A, B1, self.chans[c], K) / self.h2_ref[c] for c in self.h2_channels)
            aux["h2"] = h2
            J = J + self.h2_weight * h2
        if self.bounds:
            pen = sum(jax.nn.relu(_worst_h2(A, B1, self.chans[c], K) / (b * (1 - self.bound_margin)) - 1.0) ** 2
                      for c, b in self.bounds.items())
            aux["bound_penalty"] = pen
            J = J + self.bound_weight * pen
        alpha = checks.pair_abscissa_jax(A, B1, K)
        cond = checks.cond_numbers(G)
        J = J + self.cond_weight * checks.cond_penalty(G, self.cond_max) + \
            self.stab_weight * checks.stability_penalty(alpha, self.stab_margin)
        aux["alpha_max"] = jnp.max(alpha)
        aux["cond_max"] = jnp.max(cond)
        aux["feasible"] = (jnp.max(cond) <= self.cond_hard) & (jnp.max(alpha) < 0) & jnp.isfinite(J)
        return J, aux


def simulated_part(loss) -> SimulatedObjective | None:
    """The `SimulatedObjective` of a loss: the loss itself, or the one it wraps as `base`
    (e.g. capped.CertifiedObjective); None for any other callable."""
    while loss is not None:
        if isinstance(loss, SimulatedObjective):
            return loss
        loss = getattr(loss, "base", None) if isinstance(loss, eqx.Module) else None
    return None


def with_term(loss, term):
    """`loss` with the term of its `simulated_part` replaced by `term`."""
    if isinstance(loss, SimulatedObjective):
        return eqx.tree_at(lambda o: o.term, loss, term, is_leaf=lambda x: x is None)
    return eqx.tree_at(lambda o: o.base, loss, with_term(loss.base, term))
