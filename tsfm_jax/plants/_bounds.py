"""Premise bounds as data: computed once, eagerly, when a plant is built, and carried with it.

A plant's premise bounds [a_k, b_k] (docs/METHOD.md section 1) depend on its `sector()`
declaration: the premise functions, the region and the parameter boxes, and through them on
some of the plant's *fixed* fields (the non-uncertain ones; e.g. the pendulum's half length
l). `record_of(plant)` computes them (grid + pattern search, the exactness check) and
returns a `BoundsRecord`: the bounds together with the values of the fixed fields they were
computed for. `AbstractPlant.__post_init__` stores it in the plant's static field
`premise_bounds`, so it travels into jit / vmap / grad with the plant (as part of the tree
structure) and is never looked up in a table keyed by structure: two plants that differ in
a fixed field always carry their own bounds.

Which fixed fields the bounds depend on is read from the jaxpr of the declaration (a field
that reaches a premise value, a region end, a declared premise bound or a box), so a plant
batched over a field the premises do not read (the half-car's stiffnesses, a disturbance
amplitude) needs no check. A plant whose recorded fields were changed afterwards
(`eqx.tree_at`) is stale: eagerly its bounds are recomputed; under a trace the values are
compared with the record by `equinox.error_if` (`guard`), so stale bounds never pass
silently.

The only module-level state is `_MEMO`, a content-keyed memo (class, static fields, every
fixed leaf's bytes -> record) that saves the recomputation for an identical plant; a key
never matches a plant with other field values.

Across processes a record is kept on disk (`cache_dir()`: $TSFM_JAX_CACHE_DIR, else
$XDG_CACHE_HOME/tsfm_jax or ~/.cache/tsfm_jax, under premise_bounds/; TSFM_JAX_NO_CACHE=1
turns it off). The file name is a sha256 of everything the record is a function of: the
package code that computes it, the plant's class, its static fields and fixed leaves, and
the jaxprs (with their constants) of its premises, `matrices`, `vector_field`,
`actuator_term` and `disturbance`, i.e. the code that runs, wherever it lives. A loaded
file is never trusted as it is: its key, premise names and bounds are checked, and the
premises are evaluated again at the recorded probe points (the operating point and eight
random points of the region x box) and must reproduce the recorded values inside the
bounds; otherwise the record is recomputed (and the file rewritten).
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..fuzzy import sector as _sector
from ..fuzzy.sector import PremiseBounds, SectorModel, premise_bounds_of

#: field of AbstractPlant that holds the record (excluded from the memo key)
FIELD = "premise_bounds"

_MEMO: collections.OrderedDict = collections.OrderedDict()
_MEMO_SIZE = 64


@dataclasses.dataclass(frozen=True)
class BoundsRecord:
    """The premise bounds of one plant and the fixed-field values they were computed for.

    bounds: one `PremiseBounds` per premise of `sector()`, in order.
    computed_for: ((path, shape, values), ...): the plant's fixed leaves (by key path, e.g.
    ".l") that the bounds depend on, with their shape and flattened float values.
    Hashable (it is a static field of the plant, part of its tree structure)."""

    bounds: tuple[PremiseBounds, ...]
    computed_for: tuple[tuple[str, tuple[int, ...], tuple[float, ...]], ...] = ()

    def describe(self) -> str:
        """'l=0.5, g=9.8': the recorded fields and values, for messages."""
        parts = []
        for path, shape, vals in self.computed_for:
            v = vals[0] if shape == () else np.asarray(vals).reshape(shape).tolist()
            parts.append(f"{path.lstrip('.')}={v}")
        return ", ".join(parts) or "no fixed field"


def _leaf_paths(plant, everything: bool = False) -> list[tuple[str, int]]:
    """(key path, index into tree_leaves) of the fixed array-like leaves: every leaf not under
    an uncertain parameter's field (`plant.parameters()`); everything=True: all of them."""
    uncertain = set() if everything else {p.name for p in plant.parameters()}
    out = []
    flat, _ = jax.tree_util.tree_flatten_with_path(plant)
    for i, (path, leaf) in enumerate(flat):
        first = path[0] if path else None
        name = getattr(first, "name", None)
        if name in uncertain or not eqx.is_array_like(leaf):
            continue
        out.append((jax.tree_util.keystr(path), i))
    return out


def is_concrete(plant) -> bool:
    """True when no leaf of `plant` is a tracer (eager use, outside jit / vmap / grad)."""
    return not any(isinstance(v, jax.core.Tracer) for v in jax.tree_util.tree_leaves(plant))


def _memo_key(plant):
    """(class, static fields, every fixed leaf's path/shape/bytes), or None if unhashable."""
    statics = []
    for f in dataclasses.fields(plant):
        if f.metadata.get("static", False) and f.name != FIELD:
            statics.append((f.name, getattr(plant, f.name)))
    leaves = jax.tree_util.tree_leaves(plant)
    fixed = []
    for path, i in _leaf_paths(plant):
        a = np.asarray(leaves[i])
        fixed.append((path, a.shape, a.dtype.str, a.tobytes()))
    key = (type(plant), tuple(statics), tuple(fixed))
    try:
        hash(key)
    except TypeError:
        return None
    return key


def dependencies(plant, spec_of: Callable, premise: int | None = None, everything: bool = False) -> tuple[str, ...]:
    """Key paths of the fixed leaves that reach the bounds: a premise value at a symbolic
    (x, theta), a region end, a declared premise bound, a parameter box or nominal (with
    `premise` = k: premise k's value only). Read from the jaxpr (forward dataflow); if the
    declaration cannot be traced with its fixed fields abstract, every fixed leaf counts
    (the safe side). everything=True: over the uncertain fields' leaves too."""
    paths = _leaf_paths(plant, everything)
    if not paths:
        return ()
    leaves, treedef = jax.tree_util.tree_flatten(plant)
    spec = spec_of(plant)
    n = int(spec.n)
    names = list(spec.parameters)

    def f(fixed, x, theta):
        new = list(leaves)
        for (_, i), v in zip(paths, fixed, strict=True):
            new[i] = v
        sp = spec_of(jax.tree_util.tree_unflatten(treedef, new))
        th = dict(zip(names, theta, strict=True))
        if premise is not None:
            return [jnp.asarray(sp.premises[premise].fn(x, th), dtype=float)]
        outs = [pr.fn(x, th) for pr in sp.premises]
        outs += [pr.bounds for pr in sp.premises if pr.bounds is not None]
        outs += [sp.region, sp.parameters, sp.nominal, sp.operating_point]
        return [jnp.asarray(v, dtype=float) for v in jax.tree_util.tree_leaves(outs) if eqx.is_array_like(v)]

    fixed0 = [jnp.asarray(leaves[i], dtype=float) for _, i in paths]
    try:
        closed = jax.make_jaxpr(f)(fixed0, jnp.zeros(n), [jnp.zeros(()) for _ in names])
    except Exception:  # noqa: BLE001 - not traceable in its fixed fields: assume it depends on all
        return tuple(p for p, _ in paths)
    jaxpr = closed.jaxpr
    taint: dict = {}
    for k, v in enumerate(jaxpr.invars[:len(paths)]):
        taint[v] = {k}

    def of(v):
        try:
            return taint.get(v, ())
        except TypeError:  # a Literal
            return ()

    for eqn in jaxpr.eqns:
        src = set().union(*(of(v) for v in eqn.invars)) if eqn.invars else set()
        if src:
            for o in eqn.outvars:
                taint[o] = src
    used = set().union(*(of(v) for v in jaxpr.outvars)) if jaxpr.outvars else set()
    return tuple(paths[k][0] for k in sorted(used))


def _values(plant, path: str):
    flat, _ = jax.tree_util.tree_flatten_with_path(plant)
    for p, leaf in flat:
        if jax.tree_util.keystr(p) == path:
            return leaf
    raise KeyError(path)


def record_of(plant, spec_of: Callable, validate: Callable) -> BoundsRecord:
    """Eager: the BoundsRecord of `plant` (memo by content, then the disk cache, both
    checked). spec_of(plant) -> the completed SectorSpec; validate(SectorModel) raises
    ValueError if the model is not exact."""
    key = _memo_key(plant)
    if key is not None and key in _MEMO:
        _MEMO.move_to_end(key)
        return _MEMO[key]
    spec = spec_of(plant)
    deps = dependencies(plant, spec_of)
    computed_for = []
    for path in deps:
        a = np.asarray(_values(plant, path), dtype=float)
        computed_for.append((path, tuple(a.shape), tuple(float(v) for v in a.ravel())))
    folder = cache_dir()
    digest = _disk_key(plant, spec, key) if folder is not None and key is not None else None
    rec = _load(folder / f"{digest}.json", digest, spec, tuple(computed_for)) if digest else None
    if rec is None:
        _sector._check_spec(spec)  # declaration errors first, named as they are
        bounds = premise_bounds_of(spec)
        validate(SectorModel.from_bounds(spec, bounds))
        rec = BoundsRecord(tuple(bounds), tuple(computed_for))
        if digest:
            _save(folder / f"{digest}.json", digest, spec, rec)
    if key is not None:
        _MEMO[key] = rec
        while len(_MEMO) > _MEMO_SIZE:
            _MEMO.popitem(last=False)
    return rec


def matches(rec: BoundsRecord, plant) -> bool:
    """Eager: every recorded field of `plant` equals the recorded value (a batched field:
    every case does)."""
    for path, shape, vals in rec.computed_for:
        a = np.asarray(_values(plant, path), dtype=float)
        want = np.asarray(vals, dtype=float).reshape(shape)
        try:
            if not np.all(a == want):
                return False
        except ValueError:  # shapes that do not broadcast
            return False
    return True


def stale_fields(rec: BoundsRecord, plant) -> list[str]:
    """Eager: the recorded fields whose values differ (for messages)."""
    out = []
    for path, shape, vals in rec.computed_for:
        a = np.asarray(_values(plant, path), dtype=float)
        want = np.asarray(vals, dtype=float).reshape(shape)
        if a.shape != want.shape and not (a.ndim > want.ndim and a.shape[a.ndim - want.ndim:] == want.shape):
            out.append(path.lstrip("."))
        elif not np.all(a == want):
            out.append(path.lstrip("."))
    return out


def guard(rec: BoundsRecord, plant) -> Callable:
    """tree -> tree: under a trace, `equinox.error_if` on the tree when a recorded fixed field
    of `plant` differs from its recorded value (stale bounds); the identity when nothing is
    recorded."""
    if not rec.computed_for:
        return lambda tree: tree
    stale = jnp.array(False)
    for path, shape, vals in rec.computed_for:
        a = jnp.asarray(_values(plant, path), dtype=float)
        stale = stale | jnp.any(a != jnp.asarray(vals, dtype=float).reshape(shape))
    msg = (f"{type(plant).__name__}: the premise bounds were computed for {rec.describe()}, and this "
           f"plant has other values there (changed with eqx.tree_at?); bounds are not recomputed under "
           f"jit/vmap/grad: change fixed fields with the constructor or plant.with_parameters(...) "
           f"outside jit, or declare the field an uncertain parameter (param(..., box=...))")

    def apply(tree):
        return eqx.error_if(tree, stale, msg)

    return apply


# --- the disk cache -------------------------------------------------------------------------
_FORMAT = 1
_N_PROBES = 8


def cache_dir() -> Path | None:
    """The folder of the on-disk records, or None when TSFM_JAX_NO_CACHE is set (not '0')."""
    if os.environ.get("TSFM_JAX_NO_CACHE", "") not in ("", "0"):
        return None
    root = os.environ.get("TSFM_JAX_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "tsfm_jax")
    return Path(root) / "premise_bounds"


def _disk_key(plant, spec, key) -> str | None:
    """sha256 of what the record is a function of (module docstring), or None if the plant's
    functions cannot be traced at abstract inputs."""
    h = hashlib.sha256()
    h.update(f"format {_FORMAT} jax {jax.__version__} numpy {np.__version__}".encode())
    for f in (_sector.__file__, __file__, Path(__file__).with_name("_base.py")):
        h.update(Path(f).read_bytes())
    h.update(repr((type(plant).__module__, type(plant).__qualname__, key[1])).encode())
    for part in key[2]:
        h.update(repr(part[:3]).encode())
        h.update(part[3])
    data = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec) if f.name not in ("premises", "matrices")}
    data["premises"] = [(pr.name, pr.bounds) for pr in spec.premises]
    h.update(repr(data).encode())
    names = list(spec.parameters)
    p = len(spec.premises)
    try:
        m = jax.eval_shape(lambda z: jnp.asarray(spec.matrices(z)["B1"]), jnp.zeros(p)).shape[1]

        def code(x, th, z, t, u):
            q = plant.with_parameters(check=False, **th) if th else plant
            return ([pr.fn(x, th) for pr in spec.premises], spec.matrices(z), q.vector_field(t, x, u),
                    q.actuator_term(x), q.disturbance(t, x))

        closed = jax.make_jaxpr(code)(jnp.zeros(spec.n), {k: jnp.zeros(()) for k in names}, jnp.zeros(p),
                                      jnp.zeros(()), jnp.zeros(m))
    except Exception:  # noqa: BLE001 - not traceable at abstract inputs: no disk cache for it
        return None
    h.update(str(closed.jaxpr).encode())
    for c in closed.consts:
        a = np.asarray(c)
        h.update(repr((a.shape, a.dtype.str)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _probes(spec):
    """The operating point at the nominal, and _N_PROBES points of the region x box."""
    x, theta = SectorModel(spec, ()).sample(_N_PROBES, seed=12345)
    op = _sector.operating_point(spec)
    nom = _sector._nominal(spec)
    x = np.concatenate([op[None], x])
    theta = {k: np.concatenate([[nom[k]], v]) for k, v in theta.items()}
    return x, theta


def _premise_values(spec, x, theta) -> np.ndarray:
    def F(xi, th):
        return jnp.stack([jnp.asarray(pr.fn(xi, th), dtype=float) for pr in spec.premises])

    return np.asarray(jax.jit(jax.vmap(F))(jnp.asarray(x), {k: jnp.asarray(v) for k, v in theta.items()}))


def _save(path: Path, digest: str, spec, rec: BoundsRecord) -> None:
    from .._io import write_json

    x, theta = _probes(spec)
    z = _premise_values(spec, x, theta) if spec.premises else np.zeros((len(x), 0))
    data = {"format": _FORMAT, "key": digest, "bounds": [dataclasses.asdict(b) for b in rec.bounds],
            "computed_for": [[p, list(s), list(v)] for p, s, v in rec.computed_for],
            "probes": {"x": x.tolist(), "theta": {k: v.tolist() for k, v in theta.items()}, "z": z.tolist()}}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, data)
    except (OSError, ValueError):  # a read-only or full cache folder only costs the next build
        pass


def _load(path: Path, digest: str, spec, computed_for) -> BoundsRecord | None:
    """The record in `path` if it passes every check (module docstring), else None."""
    try:
        data = json.loads(path.read_text())
        if data.get("format") != _FORMAT or data.get("key") != digest:
            return None
        bounds = tuple(PremiseBounds(**b) for b in data["bounds"])
        if [b.name for b in bounds] != [pr.name for pr in spec.premises]:
            return None
        if not all(np.isfinite([b.lo, b.hi]).all() and b.lo < b.hi and b.lo <= b.grid_lo <= b.grid_hi <= b.hi
                   for b in bounds):
            return None
        if [[p, list(s), list(v)] for p, s, v in computed_for] != data["computed_for"]:
            return None
        x, theta = _probes(spec)
        pr = data["probes"]
        if (not np.array_equal(np.asarray(pr["x"]), x) or set(pr["theta"]) != set(theta)
                or any(not np.array_equal(np.asarray(pr["theta"][k]), v) for k, v in theta.items())):
            return None
        if spec.premises:
            z = _premise_values(spec, x, theta)
            want = np.asarray(pr["z"], dtype=float)
            lo, hi = np.array([b.lo for b in bounds]), np.array([b.hi for b in bounds])
            if (want.shape != z.shape or not np.allclose(z, want, rtol=1e-12, atol=0.0)
                    or not np.all((z >= lo) & (z <= hi))):
                return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return BoundsRecord(bounds, tuple(computed_for))
