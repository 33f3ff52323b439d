"""Sharding the case axis over JAX devices: a 1-D mesh and the placement of batched leaves.
Imports nothing from the rest of `sim` (closed_loop.py's sharded rollout and sweep.py use it)."""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def case_mesh(devices=None) -> Mesh:
    """A 1-D mesh named "cases" over `devices` (default: all)."""
    return Mesh(np.asarray(jax.devices() if devices is None else devices), ("cases",))


def put_cases(tree, axes, mesh: Mesh):
    """device_put batched leaves sharded along "cases", the others replicated."""
    shard = NamedSharding(mesh, PartitionSpec("cases"))
    repl = NamedSharding(mesh, PartitionSpec())

    def put(leaf, ax):
        if not hasattr(leaf, "shape") or not hasattr(leaf, "dtype"):
            return leaf
        return jax.device_put(leaf, shard if ax == 0 else repl)

    return jax.tree_util.tree_map(put, tree, axes, is_leaf=lambda x: x is None)
