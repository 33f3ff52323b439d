"""The Design record: specification + gains + certificate, the one interface between the
offline design layer and the rest; and its file format (design.json).

design.json, format 2: {"format": 2, "spec": Specification.to_dict(), "gains":
Gains.to_dict(), "certificate": Certificate.to_dict(), "seconds": {...}} plus, for readers
of format 1, the flat keys "lam", "K", "S", "gamma", "verified" (written from the records;
never read back). Non-finite numbers are the strings "inf", "-inf", "nan" (_io.py).
Files without "format" are format 1 (the flat layout with a `checks` dict) and are
converted on load (`from_dict`).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from .._io import read_document, write_json
from ._certificate import Certificate, ChannelCertificate, RuleLemma3, SurfaceCheck
from ._gains import Gains
from ._specification import Specification
from .solver import SolverOutcome

FORMAT = 2

@dataclasses.dataclass(frozen=True)
class Design:
    """Result of Algorithm 1 steps 1-8 (`tsfm_jax.design.design`), of a refinement or of an
    analysis of fixed gains. All arrays unscaled.

    spec: the `Specification` solved for. gains: the `Gains` (lam, K, S, S_lmi, G, Y, M, N,
    H, L, F). certificate: the `Certificate` of the a-posteriori checks; `verified` and
    `reasons` are derived from it. seconds: build, compile, solve, certify, total.

    Shortcuts: lam, K "r m n", S "r m n", S_lmi, G, Y, M, N, H, L, F (from gains); gamma
    (channel -> the bound the LMIs prove), X (channel -> "n n"), verified, reasons (from the
    certificate); structured, solver, status. A gamma with verified False is a solver's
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
    def verified(self) -> bool:
        return self.certificate.verified

    @property
    def reasons(self) -> list[str]:
        return self.certificate.reasons

    @property
    def solver(self) -> str:
        return self.certificate.solver.solver

    @property
    def status(self) -> str:
        return self.certificate.solver.status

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
        """A design.json document (either format). An ill-formed one raises ONE ValueError
        line naming the key (`_io.read_document`)."""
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
        return _from_format1(d)
    if fmt != FORMAT:
        raise ValueError(f"format: unknown design file format {fmt!r} (this version reads 1 and {FORMAT})")
    return Design(spec=Specification.from_dict(d["spec"]), gains=Gains.from_dict(d["gains"]),
                  certificate=Certificate.from_dict(d["certificate"]), seconds=dict(d.get("seconds") or {}))


def _from_format1(d: dict) -> Design:
    """A format-1 file (flat arrays, `spec` dict, `checks` dict) as typed records."""
    spec = dict(d.get("spec") or {})
    sc = spec.get("scaling")
    known = ("objective", "bounds", "form", "structured", "relaxed", "scaling", "eps", "text")
    form = spec.get("form", "dilated")
    if spec.get("refined") or spec.get("gamma_source"):
        form = "analysis"
    specification = Specification(
        objective=tuple(spec.get("objective") or tuple(d.get("gamma") or ())),
        bounds={str(k): float(v) for k, v in (spec.get("bounds") or {}).items()}, form=form,
        structured=bool(d.get("structured", spec.get("structured", False))), relaxed=bool(spec.get("relaxed", False)),
        scaling=None if not sc else (np.asarray(sc["t"], float), np.asarray(sc["tu"], float)),
        eps=spec.get("eps"), text=str(spec.get("text", "")), extra={k: v for k, v in spec.items() if k not in known})
    gains = Gains.from_dict(d)  # the flat keys lam, K, S, ... are Gains.to_dict's
    ch = dict(d.get("checks") or {})
    X = {k: np.asarray(v, float) for k, v in (d.get("X") or {}).items()}
    status = str(d.get("status", ""))
    per = ch.get("status")
    if isinstance(per, dict) and per:  # analysis LMI (refined): one status per channel
        sts = [str(v).split(";")[0] for v in per.values()]
        status = next((s for s in sts if s != "optimal"), "optimal")
    elif status == "refined_uncertified":
        status = "not_solved"
    outcome = SolverOutcome(solver=str(d.get("solver", "")), status=status,
                            iterations=spec.get("iterations"))
    if not ch.get("lmi") or not ch.get("h2"):
        return Design(spec=specification, gains=gains,
                      certificate=Certificate.uncertified(str(ch.get("note") or "format-1 file without checks"),
                                                          outcome), seconds=dict(d.get("seconds") or {}))
    bounds = specification.bounds
    chans = {}
    for c, h in ch["h2"].items():
        lm = ch["lmi"].get(c, {})
        pair = None if h.get("pair_h2sq") is None else np.asarray(h["pair_h2sq"], float)
        chans[c] = ChannelCertificate(
            name=c, gamma=float(lm.get("lmi_gamma", h["gamma"])), solver_gamma=float(h["gamma"]),
            lmi_margin=float(lm.get("main_margin", float("nan"))),
            gram_margin=None if lm.get("gram_margin") is None else float(lm["gram_margin"]),
            trace_Z=None if lm.get("trace_Z") is None else float(lm["trace_Z"]),
            worst_pair=float(h["worst_pair"]), worst_blend=float(h["worst_blend"]), pair=pair,
            n_grid=int(h.get("n_grid", 0)), bound=bounds.get(c), X=X.get(c))
    eig = ch.get("eig") or {}
    lem = tuple(RuleLemma3(float(p["residual"]), float(p["gap"]), int(p["multiplicity"]))
                for p in eig.get("per_rule") or ())
    m = gains.K.shape[1]
    sl = ch.get("sliding")
    surfaces = SurfaceCheck.from_dict(sl) if sl else None
    if surfaces is None and ch.get("surface_residual") is not None:
        lr = ch.get("surface_residual_lmi")
        surfaces = SurfaceCheck(tuple(float(v) for v in ch["surface_residual"]), (),
                                None if lr is None else tuple(float(v) for v in lr))
    cert = Certificate(channels=chans, solver=outcome, lam=gains.lam, m=m, lemma3=lem,
                       lemma3_required=bool(lem) and eig.get("required", True) is not False,
                       abscissa=float(ch.get("stability", {}).get("max_real_part", float("nan"))),
                       stability_over="grid" if specification.relaxed else "pairs", surfaces=surfaces,
                       cond_G=tuple(float(v) for v in ch.get("cond_G") or ()))
    return Design(spec=specification, gains=gains, certificate=cert, seconds=dict(d.get("seconds") or {}))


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
