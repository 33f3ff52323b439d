"""Sweeps: load cases over the paper's mass boxes, chunked runs that resume.

`sample_load_cases(plant, n, seed, mode)` draws n cases from the plant's uncertain
parameters (`plant.parameters()`, through the plant's one sampler `plant.sample`).
`sweep(plant, law, cfg, ...)` runs `batch_rollout` + `metrics` in chunks of `chunk` cases;
each finished chunk is written to `directory/chunk_XXXXX.npz` (atomically), so an
interrupted sweep started again with the same inputs skips the finished chunks. A
manifest with a fingerprint of the inputs guards against mixing different sweeps.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .._io import atomic_open, save_npz_atomic
from ..plants import AbstractPlant
from .closed_loop import batch_rollout, batch_size, law_axes, pad_cases, plant_axes
from .config import SimConfig
from .metrics import metrics as _metrics


def parameter_boxes(plant: AbstractPlant) -> dict[str, tuple[float, float]]:
    """{name: (lo, hi)} of the plant's uncertain parameters (`plant.parameters()`)."""
    return {p.name: (float(p.box[0]), float(p.box[1])) for p in plant.parameters()}


def sample_load_cases(plant: AbstractPlant, n: int, seed: int = 0, mode: str = "uniform") -> AbstractPlant:
    """A batch of n load cases (every parameter leaf with a leading axis n), drawn by
    `plant.sample(n, seed, mode=mode)` (mode "uniform" or "grid", see there)."""
    if not plant.parameters():
        raise ValueError(f"plant: {type(plant).__name__} has no uncertain parameters (parameters())")
    return plant.sample(n, seed, mode=mode).plant


def _slice(tree, axes, lo, hi, size):
    """Cases lo:hi of every batched leaf, padded to `size` by repeating the last case."""
    part = jax.tree_util.tree_map(lambda leaf, ax: leaf if ax is None else leaf[lo:hi], tree, axes,
                                  is_leaf=lambda x: x is None)
    return pad_cases(part, axes, size)


def fingerprint(*trees) -> str:
    """sha256 over the array bytes and the static structure of the inputs."""
    hsh = hashlib.sha256()
    for tree in trees:
        arrays, static = eqx.partition(tree, eqx.is_array)
        hsh.update(repr(jax.tree_util.tree_structure(arrays)).encode())
        hsh.update(repr(static).encode())
        for leaf in jax.tree_util.tree_leaves(arrays):
            hsh.update(np.ascontiguousarray(np.asarray(leaf)).tobytes())
    return hsh.hexdigest()[:16]


@eqx.filter_jit
def _chunk_fn(plant, law, cfg, x0, sigma_tol):
    res = batch_rollout(plant, law, cfg, x0)
    m = _metrics(res, plant, sigma_tol=sigma_tol)
    return m, res.status, res.left_region, res.n_steps


def sweep(plant: AbstractPlant, law, cfg: SimConfig, *, x0=None, chunk: int = 256, directory=None,
          progress: bool = True, sigma_tol: float = 1e-2, shard: bool = False, max_chunks: int | None = None
          ) -> dict:
    """Run every case in chunks; returns {"metrics": {name: "B ..."}, "status": "B",
    "left_region": "B", "n_steps": "B", "chunks_run": int, "chunks_loaded": int}.

    directory: where finished chunks are kept (None: nothing is written, no resume).
    shard: split each chunk over all JAX devices (chunk is rounded up to a multiple of the
    device count). max_chunks: stop after running this many new chunks (to test resuming).
    """
    B = batch_size(plant, law, x0)
    if B is None:
        raise ValueError("sweep: nothing is batched (use sample_load_cases, a stack of designs or x0 'B n')")
    if int(chunk) < 1:
        raise ValueError(f"chunk: must be >= 1, got {chunk}")
    chunk = min(int(chunk), B)
    mesh = None
    if shard:
        from .sharding import case_mesh

        mesh = case_mesh()
        k = mesh.devices.size
        chunk = -(-chunk // k) * k
    pa, la = plant_axes(plant), law_axes(law)
    xa = 0 if (x0 is not None and jnp.ndim(x0) == 2) else None
    n_chunks = -(-B // chunk)
    d = None
    if directory is not None:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        fp = fingerprint(plant, law, cfg, x0, np.array([chunk, B, sigma_tol]))
        man = d / "manifest.json"
        if man.exists():
            try:
                old = json.loads(man.read_text())
            except json.JSONDecodeError:
                raise ValueError(f"directory: {str(d)!r} has an unreadable manifest.json; use another "
                                 f"directory") from None
            if old.get("fingerprint") != fp:
                raise ValueError(f"directory: {str(d)!r} holds a different sweep (fingerprint "
                                 f"{old.get('fingerprint')} != {fp}); use another directory")
        elif any(d.glob("chunk_*.npz")):
            # chunks without a manifest cannot be matched to these inputs; loading them could
            # mix another sweep's results into this one
            raise ValueError(f"directory: {str(d)!r} holds chunk files but no manifest.json, so they "
                             f"cannot be matched to this sweep; use another directory")
        else:
            with atomic_open(man, "w") as f:
                json.dump({"fingerprint": fp, "cases": B, "chunk": chunk, "chunks": n_chunks}, f)
    parts, run, loaded = [], 0, 0
    bar = tqdm(total=B, desc="sweep", unit="case", disable=not progress)
    for c in range(n_chunks):
        lo, hi = c * chunk, min((c + 1) * chunk, B)
        path = None if d is None else d / f"chunk_{c:05d}.npz"
        if path is not None and path.exists():
            with np.load(path) as f:
                parts.append({k: f[k] for k in f.files})
            loaded += 1
            bar.update(hi - lo)
            continue
        if max_chunks is not None and run >= max_chunks:
            break
        p_c = _slice(plant, pa, lo, hi, chunk)
        l_c = _slice(law, la, lo, hi, chunk)
        x_c = None if x0 is None else (_slice(x0, xa, lo, hi, chunk) if xa == 0 else x0)
        if mesh is not None:
            from .sharding import put_cases

            p_c, l_c = put_cases(p_c, pa, mesh), put_cases(l_c, la, mesh)
            if xa == 0:
                x_c = put_cases(x_c, 0, mesh)
        m, st, lr, ns = _chunk_fn(p_c, l_c, cfg, x_c, sigma_tol)
        n_real = hi - lo
        data = {f"m_{k}": np.asarray(v)[:n_real] for k, v in m.items()}
        data.update(status=np.asarray(st)[:n_real], left_region=np.asarray(lr)[:n_real],
                    n_steps=np.asarray(ns)[:n_real])
        if path is not None:
            save_npz_atomic(path, data)
        parts.append(data)
        run += 1
        bar.update(n_real)
    bar.close()
    keys = parts[0].keys() if parts else []
    cat = {k: np.concatenate([p[k] for p in parts]) for k in keys}
    return {
        "metrics": {k[2:]: v for k, v in cat.items() if k.startswith("m_")},
        "status": cat.get("status"), "left_region": cat.get("left_region"), "n_steps": cat.get("n_steps"),
        "cases": int(sum(len(p["status"]) for p in parts)), "chunks_run": run, "chunks_loaded": loaded,
        "complete": len(parts) == n_chunks,
    }
