"""The Design record: specification + gains + certificate, the one interface between the
offline design layer and the rest; and its file format (design.json).

design.json, format 2: {"format": 2, "spec": Specification.to_dict(), "gains":
Gains.to_dict(), "certificate": Certificate.to_dict(), "seconds": {...}} plus the flat keys
"lam", "K", "S", "gamma", "verified" for a quick look with other tools (written from the
records; never read back). Non-finite numbers are the strings "inf", "-inf", "nan"
(_io.py). A file without "format" is of the older format 1, which is not read: loading one
raises one ValueError line saying to re-run the design.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from .._io import read_document, write_json
from ._certificate import Certificate, CertifiedRecord
from ._gains import Gains
from ._specification import Specification

FORMAT = 2

@dataclasses.dataclass(frozen=True)
class Design(CertifiedRecord):
    """Result of Algorithm 1 steps 1-8 (`tsfm_jax.synthesis.design`), of a refinement or of an
    analysis of fixed gains. All arrays unscaled.

    spec: the `Specification` solved for. gains: the `Gains` (lam, K, S, S_lmi, G, Y, M, N,
    H, L, F). certificate: the `Certificate` of the a-posteriori checks; `verified` and
    `reasons` are derived from it. seconds: build, compile, solve, certify, total.

    Shortcuts: lam, K "r m n", S "r m n", S_lmi, G, Y, M, N, H, L, F (from gains); gamma
    (channel -> the bound the LMIs prove), X (channel -> "n n"), verified, reasons (from the
    certificate); structured, solver_name (who produced the point), status. A gamma with verified False is a solver's
    claim, not a certificate.
    """

    spec: Specification
    gains: Gains
    certificate: Certificate
    seconds: dict = dataclasses.field(default_factory=dict)

    # ---- shortcuts -------------------------------------------------------------------------
    lam = property(lambda self: self.gains.lam)
    K = property(lambda self: self.gains.K)
    S = property(lambda self: self.gains.S)
    S_lmi = property(lambda self: self.gains.S_lmi)
    G = property(lambda self: self.gains.G)
    Y = property(lambda self: self.gains.Y)
    M = property(lambda self: self.gains.M)
    N = property(lambda self: self.gains.N)
    H = property(lambda self: self.gains.H)
    L = property(lambda self: self.gains.L)
    F = property(lambda self: self.gains.F)

    @property
    def structured(self) -> bool:
        return bool(self.spec.structured)

    @property
    def gamma(self) -> dict[str, float]:
        return self.certificate.gamma

    @property
    def X(self) -> dict[str, np.ndarray]:
        return self.certificate.X

    @property
    def r(self) -> int:
        return self.K.shape[0]

    def replace(self, **kw) -> Design:
        return dataclasses.replace(self, **kw)

    # ---- files -----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The design.json content (see the module docstring)."""
        return {"format": FORMAT, "spec": self.spec.to_dict(), "gains": self.gains.to_dict(),
                "certificate": self.certificate.to_dict(), "seconds": dict(self.seconds),
                "lam": float(self.lam), "K": np.asarray(self.K).tolist(), "S": np.asarray(self.S).tolist(),
                "gamma": self.gamma, "verified": self.verified}

    def to_json(self, path) -> None:
        """Atomic write (temp file + os.replace)."""
        write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, d: dict, where: str = "design") -> Design:
        """A design.json document. An ill-formed one, or one of format 1, raises ONE
        ValueError line naming the key (`_io.read_document`)."""
        return read_document(_from_document, d, where)

    @classmethod
    def from_json(cls, path) -> Design:
        where = f"design file {str(path)!r}"
        try:
            data = json.loads(Path(path).read_bytes())
        except (OSError, UnicodeDecodeError) as e:
            if isinstance(e, FileNotFoundError):
                raise
            raise ValueError(f"{where}: cannot be read ({type(e).__name__}: {e})") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"{where}: not valid JSON ({e})") from None
        return cls.from_dict(data, where)


def _from_document(d: dict) -> Design:
    if not isinstance(d, dict):
        raise ValueError(f"expected a JSON object, got {type(d).__name__}")
    fmt = d.get("format", 1)
    if fmt == 1:
        raise ValueError(f"format: an old design file (format 1, no \"format\" key); this version reads format "
                         f"{FORMAT} only: re-run the design (`tsfm-jax design PLANT --out FILE`, or `design(...)` "
                         f"and `Design.to_json`) to write the current format")
    if fmt != FORMAT:
        raise ValueError(f"format: unknown design file format {fmt!r} (this version reads {FORMAT})")
    return Design(spec=Specification.from_dict(d["spec"]), gains=Gains.from_dict(d["gains"]),
                  certificate=Certificate.from_dict(d["certificate"]), seconds=dict(d.get("seconds") or {}))


@dataclasses.dataclass(frozen=True)
class FailedDesign:
    """A `design_sweep` entry whose lam gave no design: the error message and status."""

    lam: float
    error: str
    status: str

    @property
    def verified(self) -> bool:
        return False

    @property
    def reasons(self) -> list[str]:
        return [f"no design: {self.error}"]

    def to_dict(self) -> dict:
        return {"lam": self.lam, "error": self.error, "status": self.status, "verified": False}
