"""Does a plant's membership function read the state? Decided on its jaxpr (abstract
values), so it also works on traced or batched plants."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..plants import AbstractPlant


def _abstract(tree):
    return jax.tree_util.tree_map(
        lambda a: jax.ShapeDtypeStruct(jnp.shape(a), jnp.result_type(a)) if eqx.is_array_like(a) else a, tree
    )


def memberships_depend_on_state(plant: AbstractPlant, n: int) -> bool:
    """True unless `plant.memberships(x)` provably ignores x (checked on its jaxpr, with
    abstract values, so it also works on traced / batched plants)."""
    params, static = eqx.partition(plant, eqx.is_array_like)
    p_abs = _abstract(params)

    def f(p, xx):
        return eqx.combine(p, static).memberships(xx)

    closed = jax.make_jaxpr(f)(p_abs, jax.ShapeDtypeStruct((n,), jnp.float64))
    jaxpr = closed.jaxpr
    xvar = jaxpr.invars[-1]
    if xvar in jaxpr.outvars:
        return True
    for eqn in jaxpr.eqns:
        if any(v is xvar for v in eqn.invars):
            return True
    return False
