"""The specification of an H2 design: which channels are minimized, which are bounded, and
how the LMIs are posed (eqs. (33), (43)-(47), (49)-(51)). A record of the bottom layer: a
plant's `design_spec()` returns one, `design` solves one, a `Design` carries the one it was
solved for."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from .._aliases import renamed
from .initial_set import InitialSet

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

    peak: the channels (each an objective or a bounded one) measured by their
    energy-to-peak gain, sup_t |z_k(t)| / ||w||_2 from x(0) = 0, row by row (the largest
    over the channel's rows k), instead of the squared H2 norm; their gamma and bound are
    that gain itself, not its square (docs/METHOD.md section 12).
    input_bound: u_max "m" (or None): certify |u_k(t)| <= u_max_k for the PDC law from
    every initial state of `initial_set` with w = 0 (Tanaka & Wang ch. 3; an
    `InitialSet`, required with input_bound).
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
    peak: tuple[str, ...] = ()
    input_bound: tuple[float, ...] | None = None
    initial_set: InitialSet | None = None

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"form: expected one of {FORMS}, got {self.form!r}")
        object.__setattr__(self, "peak", (self.peak,) if isinstance(self.peak, str) else tuple(self.peak or ()))
        if self.input_bound is not None:
            object.__setattr__(self, "input_bound", check_input_bound(self.input_bound))
        if self.initial_set is not None:
            object.__setattr__(self, "initial_set", InitialSet.from_dict(self.initial_set))
        if self.scaling is not None:  # plain tuples: comparable, hashable, JSON-able
            t, tu = self.scaling
            object.__setattr__(self, "scaling", (tuple(float(v) for v in np.ravel(t)),
                                                 tuple(float(v) for v in np.ravel(tu))))
        object.__setattr__(self, "objective", (self.objective,) if isinstance(self.objective, str)
                           else tuple(self.objective))
        object.__setattr__(self, "bounds", {str(k): float(v) for k, v in dict(self.bounds).items()})
        names = set(self.objective) | set(self.bounds)
        unknown = [c for c in self.peak if c not in names]
        if unknown and names:
            raise ValueError(f"peak: channel(s) {unknown} are neither objective nor bounded "
                             f"(objective {self.objective}, bounded {tuple(self.bounds)})")

    @property
    def channels(self) -> tuple[str, ...]:
        """Objective channels, then bounded ones."""
        return tuple(self.objective) + tuple(c for c in self.bounds if c not in self.objective)

    def to_dict(self) -> dict:
        sc = None if self.scaling is None else {"t": list(self.scaling[0]), "tu": list(self.scaling[1])}
        return {"objective": list(self.objective), "bounds": dict(self.bounds), "form": self.form,
                "structured": self.structured, "relaxed": self.relaxed, "scaling": sc, "eps": self.eps,
                "text": self.text, "extra": dict(self.extra), "peak": list(self.peak),
                "input_bound": None if self.input_bound is None else list(self.input_bound),
                "initial_set": None if self.initial_set is None else self.initial_set.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> Specification:
        sc = d.get("scaling")
        scaling = None if not sc else (np.asarray(sc["t"], dtype=float), np.asarray(sc["tu"], dtype=float))
        return cls(objective=tuple(d.get("objective") or ()),
                   bounds={str(k): float(v) for k, v in (d.get("bounds") or {}).items()},
                   form=str(d.get("form", "dilated")), structured=bool(d.get("structured", False)),
                   relaxed=bool(d.get("relaxed", False)), scaling=scaling,
                   eps=None if d.get("eps") is None else float(d["eps"]), text=str(d.get("text", "")),
                   extra=dict(d.get("extra") or {}), peak=tuple(d.get("peak") or ()),
                   input_bound=None if d.get("input_bound") is None else tuple(d["input_bound"]),
                   initial_set=None if d.get("initial_set") is None else InitialSet.from_dict(d["initial_set"]))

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


def check_input_bound(u_max, m: int | None = None, arg: str = "input_bound") -> tuple[float, ...]:
    """u_max as a tuple of finite positive floats (a scalar: one per input when m is
    given); ValueError naming `arg` otherwise."""
    try:
        v = np.atleast_1d(np.asarray(u_max, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{arg}: expected a number or one number per input, got {u_max!r}") from None
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"{arg}: expected a number or one number per input, got shape {v.shape}")
    if m is not None:
        if v.size == 1:
            v = np.full(m, float(v[0]))
        elif v.size != m:
            raise ValueError(f"{arg}: expected {m} values (one per input), got {v.size}")
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{arg}: every u_max must be finite and > 0, got {v.tolist()}")
    return tuple(float(x) for x in v)
