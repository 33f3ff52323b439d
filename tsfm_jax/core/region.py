"""The region-of-validity request: for which initial states and which disturbance size a
design must keep every trajectory inside the sector region of its T-S model (on that set
the T-S certificate holds for the nonlinear plant; docs/METHOD.md section 15). A record of
the bottom layer: a `Specification` carries one (`region=`), the design layer turns it
into LMIs and an a-posteriori check (synthesis/region.py).

- `Disturbance(size, kind)`: kind "energy" bounds ||w||_2 = sqrt(int_0^inf |w|^2 dt) by
  `size`; kind "peak" bounds |w(t)| (Euclidean) by `size` at every t, with the decay rate
  `alpha` of the invariant-ellipsoid argument (None: a line search picks it).
- `Faces(a, b, names)`: the region box as half-spaces a_l' x <= b_l.
- `RegionRequest(initial_set, disturbance, faces)`: the set of initial states (an
  `InitialSet`; None: the plant's `initial_set()`), the disturbance (None: w = 0) and the
  region's faces (None: the plant's sector region; `design` fills them in).
"""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np

from .initial_set import InitialSet

DISTURBANCE_KINDS = ("energy", "peak")


def positive_size(v, arg: str = "disturbance") -> float:
    """v as a finite float > 0; ValueError naming `arg` otherwise."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ValueError(f"{arg}: the disturbance size must be a number, got {v!r}")
    v = float(v)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{arg}: the disturbance size must be positive and finite, got {v}")
    return v


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """A bound on the disturbance w: ||w||_2 <= size (kind "energy") or |w(t)| <= size for
    every t (kind "peak", with decay rate alpha > 0 of the ellipsoid; None: line search)."""

    size: float
    kind: str = "energy"
    alpha: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "size", positive_size(self.size))
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f"disturbance: kind must be one of {DISTURBANCE_KINDS}, got {self.kind!r}")
        if self.alpha is not None:
            if self.kind != "peak":
                raise ValueError("disturbance: alpha (the decay rate) belongs to a peak bound only")
            a = self.alpha
            if isinstance(a, bool) or not isinstance(a, numbers.Real) or not (np.isfinite(a) and a > 0):
                raise ValueError(f"disturbance: alpha must be positive and finite, got {a!r}")
            object.__setattr__(self, "alpha", float(a))

    def with_size(self, size: float) -> Disturbance:
        return dataclasses.replace(self, size=size)

    def __str__(self) -> str:
        return f"||w||_2 <= {self.size:.4g}" if self.kind == "energy" else f"|w(t)| <= {self.size:.4g}"

    def to_dict(self) -> dict:
        return {"size": self.size, "kind": self.kind, "alpha": self.alpha}

    @classmethod
    def from_dict(cls, d) -> Disturbance:
        if isinstance(d, Disturbance):
            return d
        if not isinstance(d, dict) or "size" not in d:
            raise ValueError(f"disturbance: expected an object with size and kind, got {d!r}")
        return cls(size=d["size"], kind=str(d.get("kind", "energy")), alpha=d.get("alpha"))

    @classmethod
    def parse(cls, text: str, arg: str = "--disturbance") -> Disturbance:
        """The CLI's spelling: `energy=W`, `peak=W` or a bare number W (energy)."""
        kind, sep, val = str(text).partition("=")
        if not sep:
            kind, val = "energy", kind
        kind = kind.strip().lower()
        if kind not in DISTURBANCE_KINDS:
            raise ValueError(f"{arg}: expected energy=W, peak=W or a number, got {text!r}")
        try:
            size = float(val)
        except ValueError:
            raise ValueError(f"{arg}: the disturbance size must be a number, got {val!r}") from None
        return cls(size=positive_size(size, arg), kind=kind)


@dataclasses.dataclass(frozen=True)
class Faces:
    """Half-spaces a_l' x <= b_l (rows of a "L n", b "L" > 0) whose intersection is the
    region; names: one label per face (e.g. "theta <= 0.5")."""

    a: np.ndarray
    b: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self):
        a = np.atleast_2d(np.asarray(self.a, dtype=float))
        b = np.atleast_1d(np.asarray(self.b, dtype=float))
        if a.shape[0] != b.shape[0] or len(self.names) != b.shape[0]:
            raise ValueError(f"faces: {a.shape[0]} normals, {b.shape[0]} offsets and {len(self.names)} names")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ValueError("faces: normals and offsets must be finite")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "names", tuple(str(s) for s in self.names))

    @property
    def n(self) -> int:
        return int(self.a.shape[1])

    @classmethod
    def box(cls, region: dict, n: int, state_names=()) -> Faces:
        """The faces of a region box {state index: (lo, hi)} in R^n: x_i <= hi, -x_i <= -lo."""
        a, b, names = [], [], []
        for i, (lo, hi) in sorted(region.items()):
            nm = state_names[i] if i < len(state_names) and state_names[i] else f"x[{i}]"
            e = np.eye(n)[int(i)]
            a += [e, -e]
            b += [float(hi), -float(lo)]
            names += [f"{nm} <= {float(hi):.6g}", f"{nm} >= {float(lo):.6g}"]
        return cls(np.reshape(a, (len(b), n)), np.asarray(b, dtype=float), tuple(names))

    def contains(self, x, rtol: float = 1e-12) -> np.ndarray:
        """Per row of x "k n": every face holds (to rtol of b)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        return np.all(x @ self.a.T <= self.b * (1 + rtol) + rtol, axis=1)

    def to_dict(self) -> dict:
        return {"a": self.a.tolist(), "b": self.b.tolist(), "names": list(self.names)}

    @classmethod
    def from_dict(cls, d: dict) -> Faces:
        return cls(np.asarray(d["a"], dtype=float), np.asarray(d["b"], dtype=float), tuple(d["names"]))


@dataclasses.dataclass(frozen=True)
class RegionRequest:
    """Certify that trajectories from `initial_set` (None: the plant's `initial_set()`)
    under `disturbance` (None: w = 0) stay in the sector region."""

    initial_set: InitialSet | None = None
    disturbance: Disturbance | None = None
    faces: Faces | None = None

    def __post_init__(self):
        if self.faces is not None and not isinstance(self.faces, Faces):
            object.__setattr__(self, "faces", Faces.from_dict(self.faces))
        if self.initial_set is not None:
            object.__setattr__(self, "initial_set", InitialSet.from_dict(self.initial_set, "region.initial_set"))
        if self.disturbance is not None:
            object.__setattr__(self, "disturbance", Disturbance.from_dict(self.disturbance))

    def to_dict(self) -> dict:
        return {"initial_set": None if self.initial_set is None else self.initial_set.to_dict(),
                "disturbance": None if self.disturbance is None else self.disturbance.to_dict(),
                "faces": None if self.faces is None else self.faces.to_dict()}

    @classmethod
    def from_dict(cls, d) -> RegionRequest:
        if isinstance(d, RegionRequest):
            return d
        if not isinstance(d, dict):
            raise ValueError(f"region: expected an object with initial_set and disturbance, got {d!r}")
        return cls(initial_set=d.get("initial_set"), disturbance=d.get("disturbance"), faces=d.get("faces"))
