"""The analysis-SDP gamma(K) of every channel as a JAX function with a custom VJP, so it
composes with `jax.grad`, `jax.jit` and `jax.vmap` (for a penalty or a constraint on the
certified bound during refinement).

The value is solved by `tsfm_jax.synthesis.gradient.GammaAnalysis` (NumPy + cvxpy: the design
layer stays free of JAX) through `jax.pure_callback`; the backward pass is the dual
gradient of that solve (envelope theorem, synthesis/gradient.py): for a cotangent
ct "c" over the channels, the K cotangent is sum_c ct_c d gamma_c/dK. The forward pass
solves once and keeps the gradient, so a `jax.value_and_grad` costs one SDP solve per
channel. Under `vmap` the callback runs the solves one case after the other.

The derivative is first order only (no Hessian: a second `grad` through the VJP sees the
stored gradient as a constant).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..synthesis.gradient import GammaAnalysis


def certified_gamma_fn(model, channels=None, *, relaxation=None, scaling="auto", eps: float | None = None,
                       solver=None):
    """A function K "r m n" -> gamma "c" (one entry per channel, in `channels` order;
    default all of the model's) with the dual gradient as its VJP.

    The analysis SDP is compiled once (a `GammaAnalysis`, reachable as `fn.analysis`;
    `fn.channels` names the output entries) and re-solved at each call. Raises (from the
    callback) DesignError when some pair loop has no certificate at K."""
    kw = ({} if eps is None else {"eps": eps}) | ({} if relaxation is None else {"relaxation": relaxation})
    analysis = GammaAnalysis(model, channels, scaling=scaling, solver=solver, **kw)
    names = analysis.channels
    r, m, n = analysis.sys.r, analysis.sys.m, analysis.sys.n
    nc = len(names)

    def host(K):
        out = analysis.solve(np.asarray(K, dtype=np.float64))
        return (np.array([out[c].gamma for c in names], dtype=np.float64),
                np.stack([out[c].grad for c in names]).astype(np.float64))

    shapes = (jax.ShapeDtypeStruct((nc,), jnp.float64), jax.ShapeDtypeStruct((nc, r, m, n), jnp.float64))

    def solve(K):
        return jax.pure_callback(host, shapes, K, vmap_method="sequential")

    @jax.custom_vjp
    def fn(K):
        return solve(K)[0]

    def fwd(K):
        gamma, grad = solve(K)
        return gamma, grad

    def bwd(grad, ct):
        return (jnp.einsum("c,crmn->rmn", ct, grad),)

    fn.defvjp(fwd, bwd)

    def checked(K):
        K = jnp.asarray(K, dtype=jnp.float64)
        if K.shape != (r, m, n):
            raise ValueError(f"K: expected shape {(r, m, n)}, got {K.shape}")
        return fn(K)

    checked.analysis = analysis
    checked.channels = names
    return checked
