"""The specification of an H2 design: which channels are minimized, which are bounded, and
how the LMIs are posed (eqs. (33), (43)-(47), (49)-(51)). A record of the bottom layer: a
plant's `design_spec()` returns one, `design` solves one, a `Design` carries the one it was
solved for."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from .._aliases import renamed

#: "dilated" (Lemma 2 (c)), "common" (Lemma 2 (b)), "analysis" (fixed gains, form (b))
FORMS = ("dilated", "common", "analysis")


@dataclasses.dataclass(frozen=True)
class Specification:
    """What was asked: minimize sum of gamma over the `objective` channels with `bounds`
    {channel: bound on gamma} on others (eqs. (43)-(47), (51)). `channels` are both, the
    objective first. A plant's default (`design_spec()`) is one of these, and `design`
    takes one: `design(plant, lam, Specification(objective=("z",), bounds={"effort": 1.0}))`.

    form: "dilated" (Lemma 2 (c), eq. (33)), "common" (Lemma 2 (b)) or "analysis" (form
    (b) with the gains fixed: certify.certify_gains). relaxed: Phi_ii, Phi_ij + Phi_ji
    (form (b) only). structured: G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eqs.
    (49)-(50)). scaling: the power-of-two diagonals (t "n", tu "m") of scaling.py, as tuples. eps:
    strictness margin of the LMIs (in the scaled data). text: a one-line statement.
    extra: anything else worth recording (SDP size, refinement provenance, ...).
    """

    objective: tuple[str, ...]
    bounds: dict[str, float] = dataclasses.field(default_factory=dict)
    form: str = "dilated"
    structured: bool = True
    relaxed: bool = False
    scaling: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    eps: float | None = None
    text: str = ""
    extra: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"form: expected one of {FORMS}, got {self.form!r}")
        if self.scaling is not None:  # plain tuples: comparable, hashable, JSON-able
            t, tu = self.scaling
            object.__setattr__(self, "scaling", (tuple(float(v) for v in np.ravel(t)),
                                                 tuple(float(v) for v in np.ravel(tu))))
        object.__setattr__(self, "objective", (self.objective,) if isinstance(self.objective, str)
                           else tuple(self.objective))
        object.__setattr__(self, "bounds", {str(k): float(v) for k, v in dict(self.bounds).items()})

    @property
    def channels(self) -> tuple[str, ...]:
        """Objective channels, then bounded ones."""
        return tuple(self.objective) + tuple(c for c in self.bounds if c not in self.objective)

    def to_dict(self) -> dict:
        sc = None if self.scaling is None else {"t": list(self.scaling[0]), "tu": list(self.scaling[1])}
        return {"objective": list(self.objective), "bounds": dict(self.bounds), "form": self.form,
                "structured": self.structured, "relaxed": self.relaxed, "scaling": sc, "eps": self.eps,
                "text": self.text, "extra": dict(self.extra)}

    @classmethod
    def from_dict(cls, d: dict) -> Specification:
        sc = d.get("scaling")
        scaling = None if not sc else (np.asarray(sc["t"], dtype=float), np.asarray(sc["tu"], dtype=float))
        return cls(objective=tuple(d.get("objective") or ()),
                   bounds={str(k): float(v) for k, v in (d.get("bounds") or {}).items()},
                   form=str(d.get("form", "dilated")), structured=bool(d.get("structured", False)),
                   relaxed=bool(d.get("relaxed", False)), scaling=scaling,
                   eps=None if d.get("eps") is None else float(d["eps"]), text=str(d.get("text", "")),
                   extra=dict(d.get("extra") or {}))

    @classmethod
    def of(cls, spec, where: str = "spec", *, stacklevel: int = 3) -> Specification:
        """`spec` as a Specification: a Specification as it is; a {"channels" (the
        objective channels), "bounds"} mapping, the form `design_spec()` returned before,
        with a DeprecationWarning (tsfm_jax._aliases); anything else: ValueError naming
        `where`."""
        if isinstance(spec, Specification):
            return spec
        if isinstance(spec, Mapping):
            renamed("specification", "dict", stacklevel=stacklevel)
            unknown = sorted(set(spec) - {"channels", "objective", "bounds"})
            if unknown:
                raise ValueError(f"{where}: unknown key(s) {unknown} (a specification dict has channels, bounds)")
            obj = spec.get("objective", spec.get("channels"))
            return cls(objective=() if obj is None else obj, bounds=dict(spec.get("bounds") or {}))
        raise ValueError(f"{where}: expected a Specification, got {type(spec).__name__}")
