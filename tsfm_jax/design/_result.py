"""The Design object: the one interface between the offline design layer and the rest."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from .._io import atomic_open

_ARRAYS = ("K", "S", "S_lmi", "G", "Y", "M", "N", "H", "L", "F")


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        x = x.item()
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return str(x)  # "inf" / "nan": strict JSON has no such numbers; float() reads them back
    return x


def write_json_atomic(path, data) -> None:
    """json.dump to a temp file in the target directory, then os.replace."""
    with atomic_open(path, "w") as f:
        json.dump(_jsonable(data), f, indent=1, allow_nan=False)


@dataclasses.dataclass(frozen=True)
class Design:
    """Result of Algorithm 1 steps 1-8 (`tsfm_jax.design.design`). All arrays unscaled.

    lam: the sliding pole (Lemma 3 eigenvalue). K "r m n" = Y_j G_j^-1 (eq. (51)).
    S "r m n": exact left-eigenvector surfaces, S_j B1_j = I (section 6).
    S_lmi "r m n" | None: eq. (58) with the normalization B1' P B1 = I.
    gamma: squared-H2 bound per channel. X: channel -> "n n". G "r n n", Y "r m n".
    M "r n m", N "r m m": null-space bases (eq. (48)); H "r m m", L "r n n-m",
    F "r m n-m": the free entries (eqs. (49)-(50)); None when unstructured.
    verified: every a-posteriori check in `checks` holds (certify.py). A gamma with
    verified False is a solver's claim, not a certificate.
    seconds: compile, solve, certify, total. spec: form, channels, bounds, scaling,
    objective, ...
    """

    lam: float
    K: np.ndarray
    S: np.ndarray
    S_lmi: np.ndarray | None
    gamma: dict
    X: dict
    G: np.ndarray
    Y: np.ndarray
    M: np.ndarray | None
    N: np.ndarray | None
    H: np.ndarray | None
    L: np.ndarray | None
    F: np.ndarray | None
    structured: bool
    verified: bool
    checks: dict
    solver: str
    status: str
    seconds: dict
    spec: dict

    @property
    def r(self) -> int:
        return self.K.shape[0]

    def to_dict(self) -> dict:
        """JSON-able dict (arrays as nested lists, None kept as null)."""
        d = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            d[f.name] = _jsonable(v)
        return d

    def to_json(self, path) -> None:
        """Atomic write (temp file + os.replace)."""
        write_json_atomic(path, self.to_dict())

    @classmethod
    def from_dict(cls, d: dict) -> Design:
        kw = {}
        for f in dataclasses.fields(cls):
            v = d.get(f.name)
            if f.name in _ARRAYS:
                v = None if v is None else np.asarray(v, dtype=float)
            elif f.name == "X":
                v = {k: np.asarray(x, dtype=float) for k, x in (v or {}).items()}
            elif f.name == "gamma":
                v = {k: float(x) for k, x in (v or {}).items()}
            elif f.name == "lam":
                v = float(v)
            kw[f.name] = v
        return cls(**kw)

    @classmethod
    def from_json(cls, path) -> Design:
        return cls.from_dict(json.loads(Path(path).read_text()))


@dataclasses.dataclass(frozen=True)
class FailedDesign:
    """A `design_sweep` entry whose lam gave no design: the error message and status."""

    lam: float
    error: str
    status: str
    verified: bool = False

    def to_dict(self) -> dict:
        return {"lam": self.lam, "error": self.error, "status": self.status, "verified": False}
