"""The simulated per-case cost of a refinement as PyTrees, compiled once per structure.

`CaseMetrics` holds the law template (law.py), the cost (core.costs) and the rollout's
`SimConfig`; `CaseCost` adds the normalized cost. Their arrays (the law's parts, the
cost's references, the saved times, the design's lambda) are leaves, their settings
static, so `batch_metrics` (a module-level `equinox.filter_jit`) and the loop's
value-and-gradient (loop.py) compile once per (plant type, law structure, cost, static
settings, shapes): a second refinement of another design of the same shapes, or a re-run
in a notebook, reuses the compiled rollout.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..sim import SimConfig, rollout
from .law import with_gains


def as_leaves(tree):
    """`tree` with its Python float leaves as float64 arrays (equinox's jit treats a Python
    float as a constant of the compile; a cost's references, set from the LMI design's
    training metrics, then recompile for every design)."""
    return jax.tree_util.tree_map(
        lambda v: jnp.asarray(v, dtype=jnp.float64) if isinstance(v, float) else v, tree)


class CaseMetrics(eqx.Module):
    """The cost's metrics of the law at gains (K, S) and lambda on one load case (`Cases`
    without a case axis): rollout of `with_gains(law, K, S, lam)` on `config`, then
    `cost.metrics`. lam0: the design's lambda (used where lam is None)."""

    law: object
    cost: object
    config: SimConfig
    lam0: jax.Array

    def __call__(self, K, S, case, lam=None):
        lam = self.lam0 if lam is None else lam
        res = rollout(case.plant, with_gains(self.law, K, S, lam), self.config, case.x0)
        return self.cost.metrics(res, case.plant)


def case_metrics(law, cost, config: SimConfig, lam0) -> CaseMetrics:
    """A `CaseMetrics` with the cost's floats and lam0 as leaves."""
    return CaseMetrics(law, as_leaves(cost), config, jnp.asarray(float(lam0), dtype=jnp.float64))


@eqx.filter_jit
def batch_metrics(cm: CaseMetrics, K, S, cases, lam=None) -> dict:
    """`cm` on every case of `cases` (leading case axis), at one (K, S, lam): compiled once
    per structure of its arguments."""
    return jax.vmap(lambda case: cm(K, S, case, lam))(cases)


class CaseCost(eqx.Module):
    """case_cost(K, S, case, lam) -> scalar of objective.make_objective: the normalized
    cost's `from_metrics` of `metrics` (a `CaseMetrics`, on the training integrator)."""

    metrics: CaseMetrics
    cost: object

    def __call__(self, K, S, case, lam=None):
        return self.cost.from_metrics(self.metrics(K, S, case, lam))


def case_cost(metrics: CaseMetrics, cost) -> CaseCost:
    """A `CaseCost` with the (normalized) cost's floats as leaves."""
    return CaseCost(metrics, as_leaves(cost))


__all__ = ["CaseCost", "CaseMetrics", "as_leaves", "batch_metrics", "case_cost", "case_metrics"]
