"""Sharding the case axis over all JAX devices (a 1-D mesh, padded to a multiple of the
device count by repeating the last case; the padding is cut off again)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .closed_loop import _unchunked_jit, batch_size, law_axes, pad_cases, plant_axes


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


def sharded_rollout(plant, law, cfg, x0=None, mesh: Mesh | None = None):
    """`batch_rollout` with the case axis split over `mesh` (default: all devices)."""
    mesh = case_mesh() if mesh is None else mesh
    B = batch_size(plant, law, x0)
    if B is None:
        raise ValueError("shard: nothing is batched")
    k = mesh.devices.size
    pa, la = plant_axes(plant), law_axes(law)
    Bp = -(-B // k) * k  # the next multiple of the device count
    plant, law = pad_cases(plant, pa, Bp), pad_cases(law, la, Bp)
    plant, law = put_cases(plant, pa, mesh), put_cases(law, la, mesh)
    if x0 is not None and jnp.ndim(x0) == 2:
        x0 = put_cases(pad_cases(x0, 0, Bp), 0, mesh)
    res = _unchunked_jit(plant, law, cfg, x0)
    return jax.tree_util.tree_map(lambda a: a[:B], res)
