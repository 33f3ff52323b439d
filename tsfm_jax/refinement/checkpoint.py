"""Exact checkpoints of a PyTree of arrays: one .npz (every leaf, bit for bit) plus a JSON
fingerprint of the run configuration, written atomically (temp file + os.replace)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

from .._io import save_npz_atomic


def save(path, state, meta: dict) -> None:
    """Write the leaves of `state` and `meta` (JSON-able) to `path` (an .npz file)."""
    leaves = jax.tree_util.tree_leaves(state)
    arrays = {f"leaf_{k:04d}": np.asarray(x) for k, x in enumerate(leaves)}
    arrays["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    save_npz_atomic(path, arrays)


def load(path, like):
    """(state, meta) from `path`; `like` gives the PyTree structure, dtypes and shapes."""
    with np.load(Path(path)) as z:
        meta = json.loads(bytes(z["meta"]).decode())
        leaves, treedef = jax.tree_util.tree_flatten(like)
        got = [z[f"leaf_{k:04d}"] for k in range(len(leaves))]
        if len([k for k in z.files if k.startswith("leaf_")]) != len(leaves):
            raise ValueError(f"checkpoint {str(path)!r}: holds a different state structure")
    for k, (a, b) in enumerate(zip(got, leaves, strict=True)):
        if a.shape != np.shape(b) or a.dtype != np.asarray(b).dtype:
            raise ValueError(f"checkpoint {str(path)!r}: leaf {k} is {a.dtype}{a.shape}, expected "
                             f"{np.asarray(b).dtype}{np.shape(b)}")
    return jax.tree_util.tree_unflatten(treedef, [jax.numpy.asarray(a) for a in got]), meta
