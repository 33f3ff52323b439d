"""Sweeps: load cases over the paper's mass boxes, chunked runs that resume.

`sample_load_cases(plant, n, seed, mode)` draws n cases from the plant's uncertain
parameters (`plant.parameters()`, through the plant's one sampler `plant.sample`).
`sweep(plant, law, cfg, ...)` runs `batch_rollout` + `metrics` in chunks of `chunk` cases;
each finished chunk is written to `directory/chunk_XXXXX.npz` (atomically), so an
interrupted sweep started again with the same inputs skips the finished chunks. A
manifest with a fingerprint of the inputs guards against mixing different sweeps.
`sweep` returns a `SweepResult`, `sweep_cases` a `SweepCasesResult`; both carry the
per-case arrays of `SweepArrays`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._io import save_npz_atomic, write_json
from .._progress import bar as progress_bar
from ..plants import AbstractPlant, checked_actuator_limits
from .closed_loop import batch_rollout, batch_size, case_axes, pad_cases
from .config import SimConfig
from .metrics import metrics as _metrics


@dataclasses.dataclass(frozen=True)
class SweepArrays:
    """The per-case arrays of a sweep, one entry per case ("B"), None where not collected:
    metrics {name: "B ..."} (`sim.metrics`), status (codes into `core.STATUS_NAMES`, 0 =
    ok), left_region (the case left the model's region), n_steps (accepted solver steps)
    and saturated (the command reached an actuator limit, `SimResult.saturated`; the
    metrics hold saturated_fraction and the peaks per input). What `plot.sweep_heatmap`
    draws."""

    metrics: Mapping[str, np.ndarray] | None = None
    status: np.ndarray | None = None
    left_region: np.ndarray | None = None
    n_steps: np.ndarray | None = None
    saturated: np.ndarray | None = None


@dataclasses.dataclass(frozen=True, kw_only=True)
class SweepResult(SweepArrays):
    """What `sweep` returns: the per-case arrays of the finished chunks (`SweepArrays`;
    None when no chunk finished), their number of cases, the chunks run and loaded from
    `directory` in this call, and whether every chunk is done."""

    cases: int
    chunks_run: int
    chunks_loaded: int
    complete: bool


@dataclasses.dataclass(frozen=True, kw_only=True)
class SweepCasesResult(SweepArrays):
    """What `sweep_cases` returns: the per-case arrays (`SweepArrays`, with collect=True and
    some chunk finished; else None) and the counts: cases (n, the stream's length), chunks,
    chunks_run / chunks_loaded (by this process in this call), complete (every chunk is on
    disk, or run here), seconds_run and cases_run (the chunks run here), status_counts
    {status code: cases}, saturated_cases."""

    cases: int
    chunks: int
    chunks_run: int
    chunks_loaded: int
    complete: bool
    seconds_run: float
    cases_run: int
    status_counts: Mapping[int, int]
    saturated_cases: int


def _arrays(parts: list[dict]) -> dict:
    """The `SweepArrays` fields from the chunks' per-case arrays, concatenated in order."""
    if not parts:
        return {}
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0].keys()}
    return {"metrics": {k[2:]: v for k, v in cat.items() if k.startswith("m_")}, "status": cat["status"],
            "left_region": cat["left_region"], "n_steps": cat["n_steps"], "saturated": cat.get("saturated")}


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


def _check_limits(plant: AbstractPlant) -> None:
    """The plant's actuator limits against its number of inputs (eager, before any JIT)."""
    if plant.actuator_limits() is None:
        return
    p1 = jax.tree_util.tree_map(lambda leaf: leaf[0] if eqx.is_array(leaf) and jnp.ndim(leaf) >= 1 else leaf, plant)
    checked_actuator_limits(p1, p1.ts_model().B1.shape[-1])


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
    return m, res.status_code, res.left_region, res.n_steps, res.saturated


def _chunk_data(out, n_real: int) -> dict:
    """The per-case arrays of a chunk's `_chunk_fn` output, cut to its n_real real cases."""
    m, st, lr, ns, sat = out
    data = {f"m_{k}": np.asarray(v)[:n_real] for k, v in m.items()}
    data.update(status=np.asarray(st)[:n_real], left_region=np.asarray(lr)[:n_real],
                n_steps=np.asarray(ns)[:n_real], saturated=np.asarray(sat)[:n_real])
    return data



def _open_chunk_dir(d: Path, fp: str, meta: dict) -> None:
    """Check or create the manifest of chunk folder `d` for the sweep with fingerprint `fp`.

    A manifest with another fingerprint, an unreadable one, or chunk files without a manifest
    (they cannot be matched to these inputs) are refused with a ValueError naming the folder,
    so two sweeps' results are never mixed. Otherwise the manifest {"fingerprint": fp, **meta}
    is written atomically: every process of a shared sweep writes the same content before its
    first chunk, so concurrent writers agree.
    """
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
        raise ValueError(f"directory: {str(d)!r} holds chunk files but no manifest.json, so they "
                         f"cannot be matched to this sweep; use another directory")
    else:
        write_json(man, {"fingerprint": fp, **meta}, indent=None)

def sweep(plant: AbstractPlant, law, cfg: SimConfig, *, x0=None, chunk: int = 256, directory=None,
          progress: bool = True, sigma_tol: float = 1e-2, shard: bool = False, max_chunks: int | None = None
          ) -> SweepResult:
    """Run every case in chunks; returns a `SweepResult` (the per-case metrics, status,
    left_region, n_steps and saturated of the finished chunks, and the chunk counts).

    directory: where finished chunks are kept (None: nothing is written, no resume).
    shard: split each chunk over all JAX devices (chunk is rounded up to a multiple of the
    device count). max_chunks: stop after running this many new chunks (to test resuming).
    """
    B = batch_size(plant, law, x0)
    if B is None:
        raise ValueError("sweep: nothing is batched (use sample_load_cases, a stack of designs or x0 'B n')")
    _check_limits(plant)
    if int(chunk) < 1:
        raise ValueError(f"chunk: must be >= 1, got {chunk}")
    chunk = min(int(chunk), B)
    mesh = None
    if shard:
        from .sharding import case_mesh

        mesh = case_mesh()
        k = mesh.devices.size
        chunk = -(-chunk // k) * k
    pa, la, xa = case_axes(plant, law, x0)
    n_chunks = -(-B // chunk)
    d = None
    if directory is not None:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        fp = fingerprint(plant, law, cfg, x0, np.array([chunk, B, sigma_tol]))
        _open_chunk_dir(d, fp, {"cases": B, "chunk": chunk, "chunks": n_chunks})
    parts, run, loaded = [], 0, 0
    bar = progress_bar(total=B, desc="sweep", unit="case", quiet=True if not progress else None)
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
        n_real = hi - lo
        data = _chunk_data(_chunk_fn(p_c, l_c, cfg, x_c, sigma_tol), n_real)
        if path is not None:
            save_npz_atomic(path, data)
        parts.append(data)
        run += 1
        bar.update(n_real)
    bar.close()
    return SweepResult(**_arrays(parts), cases=int(sum(len(p["status"]) for p in parts)), chunks_run=run,
                       chunks_loaded=loaded, complete=len(parts) == n_chunks)


# ---- streaming sweeps: cases drawn per chunk, chunks on disk, shared over processes --------
def chunk_cases(plant: AbstractPlant, n: int, chunk: int, index: int, seed: int = 0) -> tuple[AbstractPlant, int]:
    """Chunk `index` of an n-case uniform load-case stream: (a batch of exactly `chunk`
    cases, padded by repeating the last one, and the number of real cases in it).

    Chunk c draws its cases from jax.random.fold_in(PRNGKey(seed), c), so any chunk can
    be built alone (by any process, in any order) and the whole stream is never held in
    memory. (This is a different stream from `sample_load_cases(plant, n, seed)`.)"""
    from ..plants import as_batch

    boxes = parameter_boxes(plant)
    if not boxes:
        raise ValueError(f"plant: {type(plant).__name__} has no uncertain parameters (param(..., box=...) fields)")
    n, chunk, index = int(n), int(chunk), int(index)
    n_chunks = -(-n // chunk)
    if not 0 <= index < n_chunks:
        raise ValueError(f"index: must be in [0, {n_chunks}) for n={n}, chunk={chunk}, got {index}")
    lo, hi = index * chunk, min((index + 1) * chunk, n)
    names = list(boxes)
    key = jax.random.fold_in(jax.random.PRNGKey(int(seed)), index)
    u = np.asarray(jax.random.uniform(key, (hi - lo, len(names)), dtype=jnp.float64))
    u = np.concatenate([u, np.repeat(u[-1:], chunk - (hi - lo), axis=0)])
    vals = [boxes[k][0] + u[:, i] * (boxes[k][1] - boxes[k][0]) for i, k in enumerate(names)]
    batched = eqx.tree_at(lambda p: [getattr(p, k) for k in names], plant, [jnp.asarray(v) for v in vals])
    return as_batch(batched, chunk), hi - lo


def _processes(process_index, process_count) -> tuple[int, int]:
    if process_index is None and process_count is None:
        return jax.process_index(), jax.process_count()
    if process_index is None or process_count is None:
        raise ValueError("process_index, process_count: give both or neither")
    pi, pc = int(process_index), int(process_count)
    if pc < 1 or not 0 <= pi < pc:
        raise ValueError(f"process_index: must be in [0, process_count={pc}), got {pi}")
    return pi, pc


def sweep_cases(plant: AbstractPlant, law, cfg: SimConfig, n: int, *, seed: int = 0, chunk: int = 4096,
                directory=None, sigma_tol: float = 1e-2, progress: bool = False, collect: bool = True,
                max_chunks: int | None = None, process_index: int | None = None,
                process_count: int | None = None) -> SweepCasesResult:
    """n uniform load cases of `plant` (one unbatched `law`) in chunks with bounded memory.

    Each chunk's cases are drawn on the fly (`chunk_cases`), run with `batch_rollout` +
    `metrics` (only per-case metrics, status, left_region, n_steps and saturated leave the
    device) and,
    with `directory`, written to `directory/chunk_XXXXX.npz` atomically; a rerun with the
    same inputs skips finished chunks (resume). Across processes: with `jax.distributed`
    initialized (or explicit process_index / process_count), process p runs the chunks
    c = p (mod count), waits for the others (`multihost_utils.sync_global_devices`) and then
    every process can read the whole result from `directory` (required when count > 1).

    Returns a `SweepCasesResult`: the counts, and with collect=True the per-case arrays
    (metrics {name: "n"}, status, left_region, n_steps, saturated). collect=False keeps
    only the counts, so memory does not grow with n. max_chunks: stop after running this
    many new chunks (to test resuming).
    """
    import time

    n = int(n)
    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n}")
    if int(chunk) < 1:
        raise ValueError(f"chunk: must be >= 1, got {chunk}")
    if batch_size(plant, law, None) is not None:
        raise ValueError("plant, law: sweep_cases draws the cases itself; pass an unbatched plant and law")
    _check_limits(plant)
    pi, pc = _processes(process_index, process_count)
    if pc > 1 and directory is None:
        raise ValueError("directory: required when the sweep is shared by several processes")
    chunk = min(int(chunk), n)
    n_chunks = -(-n // chunk)
    d = None
    if directory is not None:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        fp = fingerprint(plant, law, cfg, np.array([n, chunk, seed, sigma_tol]))
        _open_chunk_dir(d, fp, {"cases": n, "chunk": chunk, "chunks": n_chunks, "seed": int(seed),
                               "kind": "sweep_cases"})
    run = loaded = cases_run = 0
    t_run = 0.0
    parts, counts, n_sat = [], {}, [0]
    bar = progress_bar(total=n, desc=f"sweep p{pi}", unit="case", quiet=True if not progress else None)

    def record(data):
        for s, k in zip(*np.unique(data["status"], return_counts=True), strict=True):
            counts[int(s)] = counts.get(int(s), 0) + int(k)
        n_sat[0] += int(np.sum(data["saturated"])) if "saturated" in data else 0
        if collect:
            parts.append(data)

    for c in range(pi, n_chunks, pc):
        path = None if d is None else d / f"chunk_{c:05d}.npz"
        if path is not None and path.exists():
            loaded += 1
            if pc == 1:
                with np.load(path) as f:
                    record({k: f[k] for k in f.files})
            bar.update(min(chunk, n - c * chunk))
            continue
        if max_chunks is not None and run >= max_chunks:
            break
        t0 = time.perf_counter()
        p_c, n_real = chunk_cases(plant, n, chunk, c, seed)
        data = _chunk_data(_chunk_fn(p_c, law, cfg, None, sigma_tol), n_real)
        t_run += time.perf_counter() - t0
        if path is not None:
            save_npz_atomic(path, data)
        if pc == 1:
            record(data)
        run += 1
        cases_run += n_real
        bar.update(n_real)
    bar.close()
    if pc > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(f"tsfm_jax sweep_cases {d}")
        # read every chunk that exists, in order (the other processes wrote theirs)
        parts, counts, n_sat[0] = [], {}, 0
        for c in range(n_chunks):
            path = d / f"chunk_{c:05d}.npz"
            if path.exists():
                with np.load(path) as f:
                    record({k: f[k] for k in f.files})
    have = sum(1 for c in range(n_chunks) if d is not None and (d / f"chunk_{c:05d}.npz").exists()) \
        if d is not None else run
    return SweepCasesResult(**_arrays(parts), cases=n, chunks=n_chunks, chunks_run=run,
                            chunks_loaded=loaded, complete=have == n_chunks, seconds_run=t_run, cases_run=cases_run,
                            status_counts=dict(sorted(counts.items())), saturated_cases=n_sat[0])
