"""The set of initial states a peak input bound is certified for (Tanaka & Wang, ch. 3):
the convex hull of a list of vertices (a box gives its 2^n corners), or an ellipsoid
{x : x' E^-1 x <= 1} centred at the equilibrium x = 0. A record of the bottom layer: a
plant's `initial_set()` returns one, a `Specification` carries one, the design layer
imposes x0' X^-1 x0 <= 1 on it (docs/METHOD.md section 12)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

KINDS = ("vertices", "ellipsoid")

#: how far outside the set the equilibrium may lie and still count as contained (rounding)
CONTAIN_TOL = 1e-12


def _contains_origin(V: np.ndarray) -> bool:
    """Whether 0 lies in the convex hull of the rows of V "k n" (a feasibility LP)."""
    import scipy.optimize

    k = V.shape[0]
    # find w >= 0, sum w = 1, V' w = 0
    A_eq = np.vstack([V.T, np.ones((1, k))])
    b_eq = np.concatenate([np.zeros(V.shape[1]), [1.0]])
    res = scipy.optimize.linprog(np.zeros(k), A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * k, method="highs")
    if res.status == 0:
        return bool(np.max(np.abs(V.T @ res.x)) <= 1e-9 * max(1.0, float(np.abs(V).max())))
    return False


@dataclasses.dataclass(frozen=True)
class InitialSet:
    """kind "vertices": `vertices` "k n", the set is their convex hull (it must contain 0);
    kind "ellipsoid": `E` "n n" symmetric positive definite, the set is {x : x' E^-1 x <= 1}.
    `box` records the (lo, hi) a box set was built from (None otherwise). Build with
    `InitialSet.box(lo, hi)`, `InitialSet.points(V)` or `InitialSet.ellipsoid(E)`; each
    raises ValueError naming its argument (non-finite entries, wrong shapes, a set that
    does not contain the equilibrium x = 0, E not positive definite)."""

    kind: str
    vertices: np.ndarray | None = None
    E: np.ndarray | None = None
    box_lo: tuple[float, ...] | None = None
    box_hi: tuple[float, ...] | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"initial_set: kind must be one of {KINDS}, got {self.kind!r}")
        if self.kind == "vertices":
            V = np.atleast_2d(np.asarray(self.vertices, dtype=float))
            if V.ndim != 2 or V.shape[0] < 1 or V.shape[1] < 1:
                raise ValueError(f"initial_set: vertices must be a (k, n) array, got shape {V.shape}")
            if not np.all(np.isfinite(V)):
                raise ValueError("initial_set: vertices contain NaN or Inf entries")
            if not _contains_origin(V):
                raise ValueError("initial_set: the convex hull of the vertices does not contain the "
                                 "equilibrium x = 0 (the certified input bound is for states around it)")
            object.__setattr__(self, "vertices", V)
        else:
            E = np.asarray(self.E, dtype=float)
            if E.ndim != 2 or E.shape[0] != E.shape[1]:
                raise ValueError(f"initial_set: E must be a square (n, n) matrix, got shape {E.shape}")
            if not np.all(np.isfinite(E)):
                raise ValueError("initial_set: E contains NaN or Inf entries")
            if not np.allclose(E, E.T, rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(E).max()))):
                raise ValueError("initial_set: E must be symmetric")
            E = 0.5 * (E + E.T)
            if not np.linalg.eigvalsh(E)[0] > 0:
                raise ValueError("initial_set: E must be positive definite (the ellipsoid x' E^-1 x <= 1)")
            object.__setattr__(self, "E", E)

    # ---- constructors -----------------------------------------------------------------------
    @classmethod
    def box(cls, lo, hi) -> InitialSet:
        """The box lo <= x <= hi (per state), as its 2^n corners; it must contain 0
        (lo_k <= 0 <= hi_k) and have lo_k < hi_k or lo_k = hi_k = 0 (a state fixed at 0)."""
        lo = np.atleast_1d(np.asarray(lo, dtype=float))
        hi = np.atleast_1d(np.asarray(hi, dtype=float))
        if lo.ndim != 1 or lo.shape != hi.shape:
            raise ValueError(f"initial_set: box lo and hi must be vectors of one length, got {lo.shape}, {hi.shape}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("initial_set: box bounds contain NaN or Inf entries")
        bad = [k for k in range(lo.size) if lo[k] > hi[k]]
        if bad:
            raise ValueError(f"initial_set: box lo > hi for state(s) {bad}")
        out = [k for k in range(lo.size) if not lo[k] <= 0 <= hi[k]]
        if out:
            raise ValueError(f"initial_set: the box does not contain the equilibrium x = 0: state(s) {out} have "
                             f"0 outside [lo, hi]")
        axes = [sorted({float(lo[k]), float(hi[k])}) for k in range(lo.size)]
        V = np.array(list(itertools.product(*axes)), dtype=float)
        return cls("vertices", vertices=V, box_lo=tuple(float(v) for v in lo), box_hi=tuple(float(v) for v in hi))

    @classmethod
    def points(cls, vertices) -> InitialSet:
        """The convex hull of the rows of `vertices` "k n" (it must contain 0)."""
        return cls("vertices", vertices=vertices)

    @classmethod
    def ellipsoid(cls, E) -> InitialSet:
        """{x : x' E^-1 x <= 1}, E "n n" symmetric positive definite."""
        return cls("ellipsoid", E=E)

    # ---- queries ------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self.vertices.shape[1] if self.kind == "vertices" else self.E.shape[0])

    def check_states(self, n: int, arg: str = "initial_set") -> InitialSet:
        """Self, or ValueError naming `arg` when the set is not of dimension n (the states)."""
        if self.n != n:
            raise ValueError(f"{arg}: the initial set has dimension {self.n}, the model has n={n} states")
        return self

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """k points "k n" of the set: the vertices first (kind "vertices"), then random
        convex combinations (Dirichlet(1) weights); for an ellipsoid, points
        E^(1/2) v with v uniform in the unit ball (its boundary included by v = e_1 first)."""
        n = self.n
        if self.kind == "vertices":
            V = self.vertices
            nv = min(k, V.shape[0])
            rest = rng.dirichlet(np.ones(V.shape[0]), size=max(k - nv, 0)) @ V
            return np.vstack([V[:nv], rest])
        L = np.linalg.cholesky(self.E)
        g = rng.standard_normal((k, n))
        g /= np.linalg.norm(g, axis=1, keepdims=True)
        rad = rng.uniform(size=(k, 1)) ** (1.0 / n)
        v = g * rad
        v[0] = np.eye(n)[0]
        return v @ L.T

    def to_dict(self) -> dict:
        d: dict = {"kind": self.kind}
        if self.box_lo is not None:
            d["box"] = {"lo": list(self.box_lo), "hi": list(self.box_hi)}
        if self.kind == "vertices":
            d["vertices"] = self.vertices.tolist()
        else:
            d["E"] = self.E.tolist()
        return d

    @classmethod
    def from_dict(cls, d, where: str = "initial_set") -> InitialSet:
        """A dict of `to_dict`, or of the model file's spelling: {"box": {"lo": [...], "hi":
        [...]}}, {"vertices": [[...], ...]} or {"ellipsoid": [[...], ...]} (E)."""
        if isinstance(d, InitialSet):
            return d
        if not isinstance(d, dict):
            raise ValueError(f"{where}: expected an object with box, vertices or ellipsoid, got {type(d).__name__}")
        try:
            if "box" in d:
                b = d["box"]
                if not isinstance(b, dict) or not {"lo", "hi"} <= set(b):
                    raise ValueError("box must be an object with lo and hi")
                return cls.box(b["lo"], b["hi"])
            if "vertices" in d:
                return cls.points(d["vertices"])
            if "ellipsoid" in d or "E" in d:
                return cls.ellipsoid(d.get("ellipsoid", d.get("E")))
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where}: {str(e).removeprefix('initial_set: ')}") from None
        raise ValueError(f"{where}: expected one of the keys box, vertices, ellipsoid, got {sorted(d)}")
