"""Sector-nonlinearity construction of an exact T-S model (docs/METHOD.md section 1).

The user declares

- premise variables z_k = phi_k(x, theta), k = 1..p: scalar JAX functions of the state
  x "n" and of the uncertain parameters theta (a dict name -> scalar);
- the system matrices as a function of z "p": `matrices(z) -> {"A": (n,n), "B1": (n,m),
  "B2": (n,pw), "C": (q,n), "D": (q,m)}`, each entry affine (or multi-affine: affine in
  each z_k separately) in z. Uncertain parameters may enter the matrices ONLY through the
  premises (the rule matrices are constants);
- a region: a box on the states the premises depend on, {state index: (lo, hi)};
- the box of each uncertain parameter, {name: (lo, hi)}.

`sector_model` computes each premise's bounds [a_k, b_k] over region x parameter box (a
dense grid that holds the operating point, refined from the grid's extreme points by a
pattern search inside the box, then widened outward by a recorded margin; or the bounds
the user gives, which are checked to contain every grid value), all premises in one
compiled function, and builds the 2^p vertex rules

    rule i  <->  vertex v_i in {0, 1}^p,  matrices_i = matrices(z = (a or b per v_ik)),

with 0 = the lower bound a_k and 1 = the upper bound b_k. Default order: binary counting
with premise 1 the most significant digit (rule 1 = all lower bounds, rule 2^p = all
upper); pass `rules` (r, p) for another order. Memberships are product inference of the
sector weights (eqs. (4)-(5)): W_k,0 = (b_k - z_k)/(b_k - a_k), W_k,1 = 1 - W_k,0,
h_i = prod_k W_k,v_ik. Then sum_i h_i matrices_i = matrices(z) exactly for every z inside
the bounds, because a multi-affine function equals the multilinear interpolation of its
vertex values.

`SectorModel.validate` measures that identity (and, with a plant vector field, that the
T-S vector field equals the plant) at random points of the region and the box.
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
from collections.abc import Callable, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._membership import normalized_memberships, sector_weights
from ._model import Channel, TSModel, _is_concrete

MATRIX_KEYS = ("A", "B1", "B2", "C", "D")
#: premise values whose magnitude exceeds this on the region count as unbounded
UNBOUNDED = 1e12


@dataclasses.dataclass(frozen=True)
class Premise:
    """One premise variable z = fn(x, theta) (a scalar).

    fn(x "n", theta dict name -> scalar) -> scalar, written with jax.numpy (it is vmapped
    and differentiated; it must be finite on the whole region x parameter box).
    bounds: (lo, hi) known bounds of z over the region (checked), or None to compute them.
    """

    name: str
    fn: Callable
    bounds: tuple[float, float] | None = None


@dataclasses.dataclass(frozen=True)
class PremiseBounds:
    """Computed (or given) bounds of one premise, with how they were obtained."""

    name: str
    lo: float
    hi: float
    source: str  # "given" or "computed"
    grid_lo: float
    grid_hi: float
    margin: float  # outward margin added on each side (0 for given bounds)


def _box(name: str, box) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in box)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a box (lo, hi) of two numbers, got {box!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"{name}: box bounds must be finite, got ({lo}, {hi})")
    if not lo < hi:
        raise ValueError(f"{name}: empty or inverted box, need lo < hi, got ({lo}, {hi})")
    return lo, hi


def default_rules(p: int) -> np.ndarray:
    """(2^p, p) vertex table in the default order: row i is i in binary, premise 1 the most
    significant digit; 0 = lower bound, 1 = upper bound."""
    return np.array(list(itertools.product((0, 1), repeat=p)), dtype=int).reshape(2**p, p)


@dataclasses.dataclass(frozen=True)
class SectorSpec:
    """The declaration of a sector model (module docstring). n: number of states.

    region {state index: (lo, hi)}; parameters {name: (lo, hi)}; nominal {name: value}
    (default: the box centres). free_box: the box from which `validate` draws the states
    the premises do not depend on (default (-1, 1)), input_box the same for u.
    grid: grid points per dimension for the bounds (default: about 2e5 points in all).
    margin: relative outward margin of computed bounds (times max(hi - lo, |lo|, |hi|)).
    operating_point: the state "n" the region must contain and where every premise must
    be finite (default x = 0, the equilibrium the design regulates to); it is a point of
    the bounds grid.
    """

    premises: tuple[Premise, ...]
    matrices: Callable
    n: int
    region: Mapping[int, tuple[float, float]] = dataclasses.field(default_factory=dict)
    parameters: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    nominal: Mapping[str, float] | None = None
    rules: Sequence[Sequence[int]] | None = None
    channels: tuple[Channel, ...] = ()
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    free_box: tuple[float, float] = (-1.0, 1.0)
    input_box: tuple[float, float] = (-1.0, 1.0)
    grid: int | None = None
    margin: float = 1e-9
    operating_point: Sequence[float] | None = None


#: a premise whose range over region x box is narrower than this, relative to its
#: magnitude, is refused: its rules would be duplicates (1e-6: far above rounding, far below
#: any variation a design could use)
MIN_RELATIVE_WIDTH = 1e-6


class DegeneratePremiseError(ValueError):
    """A premise (index `k`) that is constant on the region x parameter box."""

    def __init__(self, msg: str, k: int):
        super().__init__(msg)
        self.k = k


class SectorModel:
    """The result of `sector_model`: premise bounds, the vertex table and the TSModel.

    premises(x, theta) "p", memberships(x, theta) "r", in_region(x, theta) "" and
    blended(x, theta) (the five blended matrices) are pure JAX (jit / vmap / grad work,
    theta values may be traced); `validate` and the constructor run eagerly.
    """

    def __init__(self, spec: SectorSpec, bounds: tuple[PremiseBounds, ...], guard: Callable | None = None):
        self.spec = spec
        self.bounds = tuple(bounds)
        # tree -> tree applied to every traced output (a plant's check that its bounds are not
        # stale, see plants/_bounds.py); the identity by default
        self._guard = guard if guard is not None else (lambda tree: tree)
        self.rules = _rules(spec)
        self._lo = np.array([b.lo for b in self.bounds])
        self._hi = np.array([b.hi for b in self.bounds])
        self._ts = None

    @classmethod
    def from_bounds(cls, spec: SectorSpec, bounds: tuple[PremiseBounds, ...],
                    guard: Callable | None = None) -> SectorModel:
        """The model of `spec` with premise bounds already known (traceable: the matrices
        may depend on traced plant fields). guard: tree -> tree, applied to the premises and
        the rule matrices (e.g. an `equinox.error_if` that the bounds belong to the fields)."""
        if len(bounds) != len(spec.premises):
            raise ValueError(f"bounds: {len(bounds)} premise bounds for {len(spec.premises)} premises")
        return cls(spec, bounds, guard)

    @property
    def ts(self) -> TSModel:
        """The TSModel of the vertex rules (built on first use; pure JAX in the matrices)."""
        if self._ts is None:
            self._ts = self._guard(_vertex_model(self.spec, self.bounds, self.rules))
        return self._ts

    @property
    def p(self) -> int:
        return len(self.bounds)

    def premises(self, x, theta) -> jax.Array:
        """z "p" at state x "n" and parameters theta (dict)."""
        if not self.spec.premises:
            return jnp.zeros((0,))
        return self._guard(jnp.stack([jnp.asarray(pr.fn(x, theta), dtype=float) for pr in self.spec.premises]))

    def memberships(self, x, theta) -> jax.Array:
        """h "r" by product inference of the sector weights (eqs. (4)-(5))."""
        if self.p == 0:
            return jnp.ones((1,))
        z = self.premises(x, theta)
        w = jnp.stack([sector_weights(z[k], float(self._lo[k]), float(self._hi[k])) for k in range(self.p)])
        return normalized_memberships(w, jnp.asarray(self.rules))

    def in_region(self, x, theta) -> jax.Array:
        """True where the region box holds and every premise is inside its bounds (there the
        T-S model equals the plant)."""
        ok = jnp.array(True)
        for i, (lo, hi) in self.spec.region.items():
            ok = ok & (x[i] >= lo) & (x[i] <= hi)
        if self.p:
            z = self.premises(x, theta)
            ok = ok & jnp.all(z >= jnp.asarray(self._lo)) & jnp.all(z <= jnp.asarray(self._hi))
        return ok

    def blended(self, x, theta):
        """sum_i h_i (A_i, B1_i, B2_i, C_i, D_i) at (x, theta) (eq. (3))."""
        return self.ts.blend(self.memberships(x, theta))

    def report(self) -> dict:
        """Bounds and their provenance, as a JSON-able dict."""
        return {"premises": [dataclasses.asdict(b) for b in self.bounds], "rules": self.rules.tolist(),
                "order": "rule i uses vertex rules[i]; 0 = lower bound, 1 = upper bound"}

    # validation ---------------------------------------------------------------------------
    def sample(self, n_points: int, seed: int = 0):
        """(x "N n", theta dict of "N" arrays): states uniform in the region (free states in
        free_box), parameters uniform in their boxes (numpy.random.default_rng(seed))."""
        rng = np.random.default_rng(int(seed))
        spec = self.spec
        x = rng.uniform(*spec.free_box, size=(n_points, spec.n))
        for i, (lo, hi) in spec.region.items():
            x[:, i] = rng.uniform(lo, hi, size=n_points)
        theta = {k: rng.uniform(lo, hi, size=n_points) for k, (lo, hi) in spec.parameters.items()}
        return x, theta

    def validate(self, vector_field: Callable | None = None, *, n_points: int = 10_000, seed: int = 0,
                 rtol_matrices: float = 1e-12, rtol_field: float = 1e-10, raise_on_fail: bool = True) -> dict:
        """Exactness figures at `n_points` random points (`sample`).

        matrices: max over points and entries of |sum_i h_i M_i - M(z(x))| / scale(entry),
        scale = the entry's largest magnitude over the points and the vertices; reported per
        matrix with the worst entry. vector_field(t, x, u, theta) -> (f "n", g "m", w "pw"):
        the plant's x' and its matched term g(x) and disturbance w; the T-S field
        A(x) x + B1(x)(u + g) + B2(x) w is compared with f, relative to
        ||A x|| + ||B1 (u + g)|| + ||B2 w|| + ||f|| per point. With raise_on_fail a figure
        above its tolerance raises ValueError naming the entry and the error.
        """
        x, theta = self.sample(int(n_points), seed)
        xs, ths = jnp.asarray(x), {k: jnp.asarray(v) for k, v in theta.items()}
        mats = self.spec.matrices
        ts_model = self.ts
        rng = np.random.default_rng(int(seed) + 1)
        u = jnp.asarray(rng.uniform(*self.spec.input_box, size=(n_points, ts_model.m)))
        t = jnp.asarray(rng.uniform(0.0, 1.0, size=n_points))

        def at(xi, th):
            z = self.premises(xi, th)
            true = mats(z)
            bl = ts_model.blend(self.memberships(xi, th))
            return tuple(jnp.asarray(true[k], dtype=float) for k in MATRIX_KEYS), bl

        def field(ti, xi, ui, th):
            f, g, w = vector_field(ti, xi, ui, th)
            A, B1, B2, _, _ = ts_model.blend(self.memberships(xi, th))
            terms = (A @ xi, B1 @ (ui + g), B2 @ w)
            ts = terms[0] + terms[1] + terms[2]
            scale = sum(jnp.linalg.norm(v) for v in terms) + jnp.linalg.norm(f)
            finite = jnp.stack([jnp.all(jnp.isfinite(f)), jnp.all(jnp.isfinite(g)), jnp.all(jnp.isfinite(w))])
            return jnp.linalg.norm(ts - f) / jnp.where(scale > 0, scale, 1.0), finite

        def run(t, xs, u, ths):  # one compiled function for every point
            out = jax.vmap(at)(xs, ths)
            return out + (jax.vmap(field)(t, xs, u, ths),) if vector_field is not None else out

        res = jax.jit(run)(t, xs, u, ths)
        true, bl = res[0], res[1]

        def where(i):
            return f"x={x[i].tolist()}, theta={ {k: float(v[i]) for k, v in theta.items()} }"

        out: dict = {"n_points": int(n_points), "seed": int(seed), "matrices": {}}
        worst = 0.0
        for k, T, B in zip(MATRIX_KEYS, true, bl, strict=True):
            T, B = np.asarray(T), np.asarray(B)
            V = np.asarray(getattr(ts_model, k))
            if raise_on_fail and not np.all(np.isfinite(T)):
                i = int(np.argmax(~np.all(np.isfinite(T.reshape(len(T), -1)), axis=1)))
                raise ValueError(f"matrices: {k} = matrices(z)[{k!r}] is not finite at {where(i)}")
            scale = np.maximum(np.max(np.abs(T), axis=0), np.max(np.abs(V), axis=0))
            err = np.max(np.abs(B - T), axis=0) / np.where(scale > 0, scale, 1.0)
            idx = np.unravel_index(int(np.argmax(err)), err.shape) if err.size else ()
            e = float(np.max(err)) if err.size else 0.0
            out["matrices"][k] = {"max_rel_error": e, "worst_entry": [int(i) for i in idx]}
            worst = max(worst, e)
            if raise_on_fail and not e <= rtol_matrices:
                ij = ",".join(str(int(i)) for i in idx)
                raise ValueError(f"matrices: entry {k}[{ij}] is not (multi-)affine in the premises: blended "
                                 f"rule matrices differ from matrices(z) by relative {e:.3e} "
                                 f"(tolerance {rtol_matrices:g}) at {n_points} random points")
        out["matrices_max_rel_error"] = worst
        if vector_field is not None:
            rel, finite = (np.asarray(a) for a in res[2])
            if raise_on_fail and not np.all(finite):
                i, j = (int(a[0]) for a in np.nonzero(~finite))
                name = ("vector_field(t, x, u)", "actuator_term(x)", "disturbance(t, x)")[j]
                raise ValueError(f"vector_field: the plant's {name} is not finite at t={float(t[i])}, "
                                 f"u={np.asarray(u[i]).tolist()}, {where(i)}")
            e = float(np.max(rel))
            out["vector_field_max_rel_error"] = e
            if raise_on_fail and not e <= rtol_field:
                i = int(np.nanargmax(np.where(np.isfinite(rel), rel, np.inf)))
                raise ValueError(f"vector_field: the T-S vector field differs from the plant's by relative "
                                 f"{e:.3e} (tolerance {rtol_field:g}), worst at {where(i)}")
        return out


def _check_spec(spec: SectorSpec) -> None:
    """Every bad input of the declaration, before anything is evaluated."""
    if not isinstance(spec.n, (int, np.integer)) or spec.n < 1:
        raise ValueError(f"n: number of states must be an integer >= 1, got {spec.n!r}")
    if not callable(spec.matrices):
        raise ValueError(f"matrices: must be a callable z -> dict of A, B1, B2, C, D, got {type(spec.matrices)}")
    names = set()
    for k, pr in enumerate(spec.premises):
        if not isinstance(pr, Premise):
            raise ValueError(f"premises[{k}]: expected a Premise, got {type(pr).__name__}")
        if not callable(pr.fn):
            raise ValueError(f"premises[{k}] ({pr.name!r}): fn must be callable (x, theta) -> scalar")
        if pr.name in names:
            raise ValueError(f"premises[{k}]: duplicate premise name {pr.name!r}")
        names.add(pr.name)
        if pr.bounds is not None:
            _box(f"premises[{k}] ({pr.name!r}).bounds", pr.bounds)
    for i, box in spec.region.items():
        if not isinstance(i, (int, np.integer)) or not 0 <= i < spec.n:
            raise ValueError(f"region: state index {i!r} is not in 0..{spec.n - 1}")
        _box(f"region[{i}]", box)
    for k, box in spec.parameters.items():
        _box(f"parameters[{k!r}]", box)
    for k, v in (spec.nominal or {}).items():
        if k not in spec.parameters:
            raise ValueError(f"nominal: {k!r} is not an uncertain parameter {tuple(spec.parameters)}")
        lo, hi = spec.parameters[k]
        if not lo <= float(v) <= hi:
            raise ValueError(f"nominal: {k}={v} is outside its box ({lo}, {hi})")
    _box("free_box", spec.free_box)
    _box("input_box", spec.input_box)
    if not (np.isfinite(spec.margin) and spec.margin >= 0):
        raise ValueError(f"margin: must be finite and >= 0, got {spec.margin}")
    if spec.grid is not None and int(spec.grid) < 2:
        raise ValueError(f"grid: need >= 2 points per dimension, got {spec.grid}")
    if spec.operating_point is not None:
        op = np.asarray(spec.operating_point, dtype=float)
        if op.shape != (spec.n,) or not np.all(np.isfinite(op)):
            raise ValueError(f"operating_point: expected {spec.n} finite numbers, got {spec.operating_point!r}")
    op = operating_point(spec)
    for i, (lo, hi) in spec.region.items():
        if not lo <= op[i] <= hi:
            what = "the equilibrium x = 0" if spec.operating_point is None else "the operating point"
            raise ValueError(f"region[{i}]: ({lo}, {hi}) does not contain {what} (x[{i}] = {op[i]}), where the "
                             f"design regulates to; widen the region, or declare the plant's operating point "
                             f"(AbstractPlant.operating_point) if it runs elsewhere")


def _rules(spec: SectorSpec) -> np.ndarray:
    p = len(spec.premises)
    if spec.rules is None:
        return default_rules(p)
    rules = np.asarray(spec.rules)
    if rules.shape != (2**p, p) or not np.all((rules == 0) | (rules == 1)):
        raise ValueError(f"rules: expected a (2^p, p) = {(2**p, p)} table of 0/1, got shape {rules.shape}")
    if len({tuple(r) for r in rules.tolist()}) != 2**p:
        raise ValueError("rules: every vertex must appear exactly once")
    return rules.astype(int)


def _nominal(spec: SectorSpec) -> dict[str, float]:
    nom = {k: 0.5 * (lo + hi) for k, (lo, hi) in spec.parameters.items()}
    nom.update({k: float(v) for k, v in (spec.nominal or {}).items()})
    return nom


def operating_point(spec: SectorSpec) -> np.ndarray:
    """The operating point "n" of `spec` (default x = 0)."""
    if spec.operating_point is None:
        return np.zeros(spec.n)
    return np.asarray(spec.operating_point, dtype=float).reshape(spec.n)


def _axes(spec: SectorSpec):
    """(region items, parameter items, grid axes): per dimension a linspace over its box,
    with the operating point's coordinate (region) or the nominal (parameter) inserted."""
    region, params = list(spec.region.items()), list(spec.parameters.items())
    d = len(region) + len(params)
    per = int(spec.grid) if spec.grid is not None else max(3, int(round(2e5 ** (1.0 / max(d, 1)))))
    per = min(per, 2001)
    op, nom = operating_point(spec), _nominal(spec)
    axes = []
    for j, (lo, hi) in enumerate([b for _, b in region] + [b for _, b in params]):
        special = op[region[j][0]] if j < len(region) else nom[params[j - len(region)][0]]
        axes.append(np.unique(np.concatenate([np.linspace(lo, hi, per), [special]])))
    return region, params, axes


def _grid_points(spec: SectorSpec):
    """Grid over (region states, parameters) that holds the operating point and the nominal:
    x "N n" (free states at the operating point), theta dict "N"."""
    region, params, axes = _axes(spec)
    op = operating_point(spec)
    if not axes:
        return op[None, :].copy(), {}
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
    x = np.broadcast_to(op, (mesh.shape[0], spec.n)).copy()
    for j, (i, _) in enumerate(region):
        x[:, i] = mesh[:, j]
    theta = {k: mesh[:, len(region) + j] for j, (k, _) in enumerate(params)}
    return x, theta


def _check_premise_output(spec: SectorSpec, k: int, pr: Premise, x0, th0) -> None:
    """fn(x, theta) must run and return a scalar (checked on abstract values: no compute)."""
    try:
        v = jax.eval_shape(lambda xx, th: pr.fn(xx, th), jnp.asarray(x0),
                           {kk: jnp.asarray(vv, dtype=float) for kk, vv in th0.items()})
    except Exception as e:  # noqa: BLE001 - report the user's function failure with its name
        raise ValueError(f"premises[{k}] ({pr.name!r}): evaluating fn(x, theta) failed: "
                         f"{type(e).__name__}: {e}") from None
    if not hasattr(v, "shape") or tuple(v.shape) != ():
        raise ValueError(f"premises[{k}] ({pr.name!r}): must return a scalar, got shape {getattr(v, 'shape', v)}")


#: local refinement of the grid's extreme points: pattern-search iterations (the step halves
#: each time: 45 halvings take a grid cell to ~1e-14 of itself) and the window of candidate
#: offsets per start (a full c^d window up to this many points, else along the axes)
_ZOOM_ITERS = 45
_ZOOM_POINTS = 4096


def _offsets(d: int) -> np.ndarray:
    for c in (5, 3):
        if c**d <= _ZOOM_POINTS:
            g = np.linspace(-1.0, 1.0, c)
            return np.stack(np.meshgrid(*([g] * d), indexing="ij"), axis=-1).reshape(-1, d)
    axis = [np.zeros(d)] + [s * np.eye(d)[j] * f for j in range(d) for s in (-1.0, 1.0) for f in (0.5, 1.0)]
    return np.stack(axis)


def _survey(spec: SectorSpec, region, params, axes):
    """One compiled function for every premise at once: the grid values, the Jacobians in x
    at probe points (which states a premise reads), and the refined extrema."""
    prems = spec.premises
    r_idx = [i for i, _ in region]
    names = [k for k, _ in params]
    d = len(axes)
    lo_box = np.array([a[0] for a in axes]) if d else np.zeros(0)
    hi_box = np.array([a[-1] for a in axes]) if d else np.zeros(0)
    step0 = np.array([np.max(np.diff(a)) if len(a) > 1 else 0.0 for a in axes])
    offs = _offsets(d) if d else np.zeros((1, 0))
    base = operating_point(spec)

    def F(x, th):
        return jnp.stack([jnp.asarray(pr.fn(x, th), dtype=float) for pr in prems])

    def unpack(v):
        x = jnp.asarray(base)
        if r_idx:
            x = x.at[jnp.asarray(r_idx)].set(v[:len(r_idx)])
        th = {k: v[len(r_idx) + j] for j, k in enumerate(names)}
        return x, th

    def Fv(v):
        return F(*unpack(v))

    def run(V, xprobe, thprobe):
        vals = jax.vmap(Fv)(V)  # (N, p)
        jac = jax.vmap(lambda xx: jax.jacfwd(lambda y: F(y, thprobe))(xx))(xprobe)  # (probes, p, n)
        if not d:
            return vals, jac, jnp.min(vals, axis=0), jnp.max(vals, axis=0)
        p = vals.shape[1]
        safe = jnp.where(jnp.isfinite(vals), vals, jnp.nan)
        # starts: per premise its grid argmin (sign +1: minimise) and argmax (sign -1)
        sgn = jnp.concatenate([jnp.ones(p), -jnp.ones(p)])
        col = jnp.concatenate([jnp.arange(p), jnp.arange(p)])
        score = jnp.nan_to_num(sgn[None, :] * safe[:, col], nan=jnp.inf)  # (N, 2p)
        v0 = V[jnp.argmin(score, axis=0)]  # (2p, d)

        def body(_, carry):
            v, h = carry
            cand = jnp.clip(v[:, None, :] + jnp.asarray(offs)[None] * h, lo_box, hi_box)  # (2p, c, d)
            fv = jax.vmap(jax.vmap(Fv))(cand)  # (2p, c, p)
            sc = sgn[:, None] * jnp.take_along_axis(fv, col[:, None, None], axis=2)[..., 0]
            sc = jnp.where(jnp.isfinite(sc), sc, jnp.inf)
            best = jnp.argmin(sc, axis=1)
            return cand[jnp.arange(2 * p), best], h * 0.5

        v, _ = jax.lax.fori_loop(0, _ZOOM_ITERS, body, (v0, jnp.asarray(step0)))
        fin = jax.vmap(Fv)(v)  # (2p, p)
        ext = fin[jnp.arange(2 * p), col]
        return vals, jac, ext[:p], ext[p:]

    return jax.jit(run)


def _premise_bounds(spec: SectorSpec, k: int, pr: Premise, xg, thg, vals, lo_ref, hi_ref) -> PremiseBounds:
    op = operating_point(spec)

    def where(i):
        at_op = all(xg[i, j] == op[j] for j in range(spec.n))
        return (f"x={xg[i].tolist()}{' (the operating point)' if at_op else ''}, "
                f"theta={ {kk: float(v[i]) for kk, v in thg.items()} }")

    bad = ~np.isfinite(vals)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(f"premises[{k}] ({pr.name!r}): not finite (value {vals[i]}) at {where(i)} on the region "
                         f"x parameter box; write it in a form that is finite everywhere, e.g. sin(q)/q as "
                         f"jnp.sinc(q / jnp.pi)")
    if np.max(np.abs(vals)) > UNBOUNDED:
        i = int(np.argmax(np.abs(vals)))
        raise ValueError(f"premises[{k}] ({pr.name!r}): unbounded on the region (abs(z) = {abs(vals[i]):.3e} at "
                         f"{where(i)})")
    glo, ghi = float(np.min(vals)), float(np.max(vals))
    scale = max(abs(glo), abs(ghi))
    if ghi - glo <= MIN_RELATIVE_WIDTH * scale or scale == 0.0:
        raise DegeneratePremiseError(
            f"premises[{k}] ({pr.name!r}): constant on the region x parameter box (range [{glo:.10g}, "
            f"{ghi:.10g}], relative width {(ghi - glo) / scale if scale else 0.0:.1e} < {MIN_RELATIVE_WIDTH:g}): "
            f"its rules would be duplicates; make it read a state of the region or an uncertain parameter "
            f"(theta), or move it into the matrices as a constant", k)
    if pr.bounds is not None:
        lo, hi = (float(b) for b in pr.bounds)
        tol = 1e-12 * max(1.0, abs(lo), abs(hi))
        if glo < lo - tol or ghi > hi + tol:
            i = int(np.argmin(vals)) if glo < lo - tol else int(np.argmax(vals))
            raise ValueError(f"premises[{k}] ({pr.name!r}).bounds: ({lo}, {hi}) do not contain the premise's "
                             f"range on the region, which reaches [{glo}, {ghi}] (at {where(i)})")
        return PremiseBounds(pr.name, lo, hi, "given", glo, ghi, 0.0)
    lo = min(glo, lo_ref) if np.isfinite(lo_ref) else glo
    hi = max(ghi, hi_ref) if np.isfinite(hi_ref) else ghi
    width = max(hi - lo, abs(lo), abs(hi), 1e-12)
    margin = spec.margin * width
    return PremiseBounds(pr.name, lo - margin, hi + margin, "computed", glo, ghi, margin)


class _UserFunctionError(Exception):
    """A message about the user's `matrices` function, raised from inside a trace."""


#: eagerly built vertex matrices by content (`_content_key` of `matrices` and the vertices):
#: a plant's `ts_model()` builds a new SectorSpec, and so a new `matrices` closure, at every
#: call; the same content gives the same matrices without a new compile
_VERTEX_MEMO: collections.OrderedDict = collections.OrderedDict()
_VERTEX_MEMO_SIZE = 64


class _NoKey(Exception):
    """The object has no content key (a tracer, an unhashable object)."""


def _content_key(obj, depth: int = 0):
    """A hashable key of `obj` by content: a function by its code, defaults and closure
    cells (each by content, recursively); anything else by its PyTree structure and leaves
    (arrays by shape, dtype and bytes; other leaves as themselves when hashable). Raises
    `_NoKey` for a traced leaf or an unhashable one, or past a small depth."""
    if depth > 4:
        raise _NoKey
    if callable(obj) and hasattr(obj, "__code__"):
        cells = tuple(_content_key(c.cell_contents, depth + 1) for c in (obj.__closure__ or ()))
        return ("fn", obj.__code__, _content_key(obj.__defaults__, depth + 1), cells)
    if hasattr(obj, "__func__") and hasattr(obj, "__self__"):  # a bound method
        return ("method", _content_key(obj.__func__, depth + 1), _content_key(obj.__self__, depth + 1))
    leaves, treedef = jax.tree_util.tree_flatten(obj)
    out = []
    for leaf in leaves:
        if isinstance(leaf, jax.core.Tracer):
            raise _NoKey
        if isinstance(leaf, (jax.Array, np.ndarray, np.generic)):
            a = np.asarray(leaf)
            out.append((a.shape, a.dtype.str, a.tobytes()))
        elif callable(leaf) and hasattr(leaf, "__code__") and leaf is not obj:
            out.append(_content_key(leaf, depth + 1))
        else:
            try:
                hash(leaf)
            except TypeError:
                raise _NoKey from None
            out.append((type(leaf), leaf))
    try:
        hash(treedef)
    except TypeError:
        raise _NoKey from None
    return treedef, tuple(out)


def _vertex_matrices(one, Z: np.ndarray, matrices) -> dict:
    """{key: "r . ."} = jax.vmap(one)(Z), compiled; memoized by the content of `matrices`
    (what `one` evaluates, `_content_key`) and Z when every leaf is concrete."""
    evaluate = jax.jit(jax.vmap(one))
    try:
        key = (_content_key(matrices), Z.shape, Z.tobytes())
    except _NoKey:
        key = None
    if key is None:
        return evaluate(jnp.asarray(Z))
    if key in _VERTEX_MEMO:
        _VERTEX_MEMO.move_to_end(key)
        return _VERTEX_MEMO[key]
    # every leaf is concrete: evaluate now even inside a caller's jit / grad trace, so that what
    # the memo keeps is an array and never that trace's tracer (which would leak into later
    # calls). Outside a trace the compiled call runs as it is: under ensure_compile_time_eval
    # its primitives ran one by one, each compiled on its own (HalfCar: 41 compiles, 1.2 s)
    def concrete(tree) -> bool:
        return all(_is_concrete(v) for v in jax.tree_util.tree_leaves(tree))

    stacked = evaluate(jnp.asarray(Z))
    if not concrete(stacked):
        with jax.ensure_compile_time_eval():
            stacked = evaluate(jnp.asarray(Z))
    if concrete(stacked):
        _VERTEX_MEMO[key] = stacked
        while len(_VERTEX_MEMO) > _VERTEX_MEMO_SIZE:
            _VERTEX_MEMO.popitem(last=False)
    return stacked


def _vertex_model(spec: SectorSpec, bounds, rules) -> TSModel:
    """The TSModel of the vertex rules: matrices(z) at every vertex z of the bounds, by one
    vmapped (and, eagerly, compiled) call, memoized by content (`_vertex_matrices`)."""
    p = len(bounds)
    Z = np.array([[bounds[k].hi if v[k] else bounds[k].lo for k in range(p)] for v in rules],
                 dtype=float).reshape(len(rules), p)

    def one(z):
        try:
            M = spec.matrices(z)
        except Exception as e:  # noqa: BLE001 - name the user's function
            raise _UserFunctionError(f"matrices: evaluating matrices(z) failed: {type(e).__name__}: {e}") from None
        if not isinstance(M, Mapping) or any(k not in M for k in MATRIX_KEYS):
            raise _UserFunctionError(f"matrices: must return a dict with keys {MATRIX_KEYS}")
        return {k: jnp.asarray(M[k], dtype=float) for k in MATRIX_KEYS}

    try:
        shapes = jax.eval_shape(one, jnp.asarray(Z[0]))
        for k in MATRIX_KEYS:
            if len(shapes[k].shape) != 2:
                raise _UserFunctionError(f"matrices: {k} must be a 2-D matrix, got shape {shapes[k].shape}")
        if shapes["A"].shape != (spec.n, spec.n):
            raise _UserFunctionError(f"matrices: A has shape {shapes['A'].shape}, but n = {spec.n}")
        stacked = _vertex_matrices(one, Z, spec.matrices)
    except _UserFunctionError as e:
        raise ValueError(str(e)) from None
    try:
        # no state region: the premises are functions of the parameters alone (constant in time)
        return TSModel(**stacked, channels=tuple(spec.channels), state_names=tuple(spec.state_names),
                       input_names=tuple(spec.input_names), output_names=tuple(spec.output_names),
                       constant_premises=not spec.region)
    except ValueError as e:
        raise ValueError(f"matrices: {e}") from None


def premise_bounds_of(spec: SectorSpec) -> tuple[PremiseBounds, ...]:
    """Eager: check the declaration and compute (or check) every premise's bounds.

    All premises are evaluated by one compiled function (`_survey`): on the grid (which
    holds the operating point), their Jacobians at probe points, and a pattern search from
    the grid's extreme points (the step halves 45 times, inside the box)."""
    if not isinstance(spec, SectorSpec):
        raise ValueError(f"spec: expected a SectorSpec, got {type(spec).__name__}")
    _check_spec(spec)
    _rules(spec)
    if not spec.premises:
        return ()
    nominal = _nominal(spec)
    op = operating_point(spec)
    for k, pr in enumerate(spec.premises):
        _check_premise_output(spec, k, pr, op, nominal)
    region, params, axes = _axes(spec)
    xg, thg = _grid_points(spec)
    # probe points for "which states does a premise read": the free states drawn in free_box
    free = [i for i in range(spec.n) if i not in spec.region]
    rng = np.random.default_rng(7)
    xprobe = np.broadcast_to(op, (3, spec.n)).copy()
    if free:
        xprobe[:, free] = rng.uniform(*spec.free_box, size=(3, len(free)))
    V = np.concatenate([xg[:, [i for i, _ in region]]] + [thg[k][:, None] for k, _ in params], axis=1)
    run = _survey(spec, region, params, axes)
    vals, jac, lo_ref, hi_ref = (np.asarray(a) for a in run(
        jnp.asarray(V), jnp.asarray(xprobe), {k: jnp.asarray(v, dtype=float) for k, v in nominal.items()}))
    out = []
    for k, pr in enumerate(spec.premises):
        dep = sorted({i for i in free if np.any(np.isfinite(jac[:, k, i]) & (jac[:, k, i] != 0.0))})
        if dep:
            raise ValueError(f"premises[{k}] ({pr.name!r}): depends on state(s) {dep}, which the region "
                             f"does not bound; add them to region")
        out.append(_premise_bounds(spec, k, pr, xg, thg, vals[:, k], float(lo_ref[k]), float(hi_ref[k])))
    return tuple(out)


def sector_model(spec: SectorSpec) -> SectorModel:
    """Build the exact T-S model of `spec` (module docstring); raises ValueError naming the
    argument for a bad declaration (empty/inverted box, non-scalar or non-finite premise,
    bounds that do not contain a premise's range, malformed matrices). Eager. Call
    `.validate()` on the result for the exactness figures."""
    sm = SectorModel(spec, premise_bounds_of(spec))
    sm.ts  # noqa: B018 - build (and check) the rule matrices now
    return sm
