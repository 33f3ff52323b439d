"""The specification of an H2 design: which channels are minimized, which are bounded, how
the LMIs are posed (eqs. (33), (43)-(47), (49)-(51)), the peak limits (docs/METHOD.md
section 12) and how the result is certified. A record of the bottom layer: a plant's
`design_spec()` returns one, `design` solves one, a `Design` carries the one it was solved
for (with `text` and `extra` filled in)."""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Mapping

import numpy as np

from .initial_set import InitialSet
from .lyapunov import AbstractLyapunov, Common, MembershipDependent, ParameterDependent, lyapunov_from_dict
from .region import RegionRequest
from .relaxation import AbstractRelaxation, EveryPair, Tanaka, relaxation_from_dict

#: "dilated" (Lemma 2 (c)), "common" (Lemma 2 (b)), "analysis" (fixed gains, form (b))
FORMS = ("dilated", "common", "analysis")


@dataclasses.dataclass(frozen=True)
class Specification:
    """What a design is asked: minimize the sum of gamma over the `objective` channels
    with `bounds` {channel: bound on gamma} on others (eqs. (43)-(47), (51)), and how.
    `design(plant, lam, Specification(objective=("z",), bounds={"effort": 1.0}))`; every
    field has a default, and `Specification()` asks for the model's only channel.

    Channels:
    - objective: the channels whose gammas are summed and minimized (eq. (51)); None (the
      default): the model's only channel, or its only channel not in `bounds`; (): none
      (a feasibility problem: the bounds alone).
    - bounds: {channel: b}: gamma_channel <= b (eq. (47)); a channel is either an objective
      or a bounded one. `channels` is both, the objective first.

    The LMIs:
    - form: "dilated" (Lemma 2 (c), eq. (33), the default), "common" (Lemma 2 (b)) or
      "analysis" (form (b) with the gains fixed: the record of certify.certify_gains, not a
      design form).
    - structured: G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eqs. (49)-(50); form
      "dilated" only); False is the plain PDC H2 baseline, whose lam only enters the
      sliding gains.
    - relaxation: an `AbstractRelaxation` (core/relaxation.py): how the rule sums of every
      LMI family become finitely many LMIs. `EveryPair()` (the default, the paper's: every
      ordered pair (i, j) separately; default designs are these), `Tanaka()` (Phi_ii and
      (Phi_ij + Phi_ji)/2; the former `relaxed=True`), `Tuan()`, `Polya(degree=d)`. Form
      "dilated" has a slack G_j per gain rule, so pair sums Phi_ij + Phi_ji are not the
      PDC loop's: with `Common()` it takes `EveryPair()` only (with `ParameterDependent()`
      the relaxation acts on the plant x Lyapunov index pair, for each gain rule).
    - lyapunov: an `AbstractLyapunov` (core/lyapunov.py): `Common()` (one X per channel,
      the default) or `ParameterDependent()` (X(h) = sum_k h_k X_k, for models whose
      premises are constant parameters: the certificate holds for each constant h, not for
      time-varying memberships; H2 channels only, no peak channels or input bound).
    - eps: strictness margin of every "< 0" LMI, in the scaled data (-Phi >= eps I); None:
      design.h2.EPS.
    - scaling: the power-of-two diagonals (t "n", tu "m") of synthesis/scaling.py, as tuples;
      None: computed from the model (`compute_scaling(sys, "auto")`). A `Design` records
      the ones it used.
    - alternations: after the design SDP, up to this many rounds of the alternating gain
      and Lyapunov steps (docs/METHOD.md section 14, synthesis/alternation.py): the
      analysis LMI of `lyapunov` and `relaxation` with the gains fixed (X-step), then the
      same LMIs with X fixed and the gains free on the affine set K_j M_j = N_j of Lemma 3
      (K-step); the returned certificate is the last X-step's (the analysis LMI of the
      returned gains). 0 (the default): the design SDP's own certificate. Structured H2
      designs only (no peak channels, input bound or region).

    Peak limits (docs/METHOD.md section 12):
    - peak: the channels (each an objective or a bounded one) measured by their
      energy-to-peak gain sup_t |z_k(t)| / ||w||_2 from x(0) = 0, row by row (the largest
      over the channel's rows k), instead of the squared H2 norm; their gamma and bound are
      that gain itself, not its square. None (the default): the channels the model marks
      `peak` among the objective and bounded ones; (): none.
    - input_bound: u_max "m" (one number: the same for every input) or None: certify
      |u_k(t)| <= u_max_k for the PDC law u = sum_j h_j K_j x from every initial state of
      `initial_set`, w = 0 (Tanaka & Wang ch. 3).
    - initial_set: an `InitialSet`; None with an input bound: the plant's `initial_set()`.
    - peak_beta, peak_steps (form (c) only): the row blocks of the peak channels and the
      input bound use F' G_j + G_j' F - F' X F <= G_j' X^-1 G_j with F = peak_beta I
      (None: 1 / (1 + |lam|)), then up to `peak_steps` re-solves with F = X^-1 G_j of the
      last point (each keeps the last point feasible, so the objective cannot increase).
    - peak_dilation (form (c) only): the time scales s of the peak and input decay blocks,
      tried in order until one gives a point (None: (|lam|/2, |lam|/8, 1)).

    The certificate (design.certify):
    - blend_samples: how many random memberships (Dirichlet(1), fixed seed) join the
      vertices, pair midpoints and centroid at which the true H2 norm of the blended loop
      is checked (certify.membership_grid).
    - lmi_surfaces: also solve the sliding gains of eq. (58) (B1_j' P_j B1_j = I), recorded
      beside the exact ones for comparison with the paper (not a clause).

    The region of validity (docs/METHOD.md section 15):
    - region: a `RegionRequest` (initial set, disturbance size) or None: the design also
      keeps every trajectory from that set, under that disturbance, inside the sector
      region of a plant with state premises (an invariant ellipsoid inside its faces); the
      certificate checks it (`Certificate.region`).

    Records (filled in by `design`): text, a one-line statement; extra, anything else worth
    recording (SDP size, iterations, the peak tangents used, refinement provenance, ...).

    Each field is checked here (ValueError naming it); what needs the model (channel names,
    one u_max per input, the initial set's dimension) is checked by `design` before any
    solver runs.
    """

    objective: tuple[str, ...] | None = None
    bounds: dict[str, float] = dataclasses.field(default_factory=dict)
    form: str = "dilated"
    structured: bool = True
    relaxation: AbstractRelaxation = EveryPair()
    lyapunov: AbstractLyapunov = Common()
    scaling: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    eps: float | None = None
    text: str = ""
    extra: dict = dataclasses.field(default_factory=dict)
    peak: tuple[str, ...] | None = None
    input_bound: tuple[float, ...] | None = None
    initial_set: InitialSet | None = None
    peak_beta: float | None = None
    peak_dilation: tuple[float, ...] | None = None
    peak_steps: int = 3
    blend_samples: int = 32
    lmi_surfaces: bool = True
    region: RegionRequest | None = None
    alternations: int = 0

    def __post_init__(self):
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if self.objective is not None:
            put("objective", _names(self.objective, "objective"))
        if not isinstance(self.bounds, Mapping):
            raise ValueError(f"bounds: expected a mapping {{channel: bound}}, got {type(self.bounds).__name__}")
        put("bounds", {_name(k, "bounds"): _positive(v, "bounds", f"bound for {k!r}") for k, v in self.bounds.items()})
        both = sorted(set(self.objective or ()) & set(self.bounds))
        if both:
            raise ValueError(f"bounds: {both} are both objective and bounded")
        if self.form not in FORMS:
            raise ValueError(f"form: expected one of {FORMS}, got {self.form!r}")
        for k in ("structured", "lmi_surfaces"):
            put(k, _flag(getattr(self, k), k))
        if not isinstance(self.relaxation, AbstractRelaxation):
            raise ValueError(f"relaxation: expected a relaxation object (EveryPair(), Tanaka(), Tuan(), "
                             f"Polya(degree=d)), got {self.relaxation!r}")
        if not isinstance(self.lyapunov, AbstractLyapunov):
            raise ValueError(f"lyapunov: expected a Lyapunov class object (Common(), ParameterDependent()), "
                             f"got {self.lyapunov!r}")
        if not isinstance(self.lyapunov, Common | ParameterDependent) and not (
                isinstance(self.lyapunov, MembershipDependent) and self.form == "analysis"):
            raise ValueError(f"lyapunov: {self.lyapunov} is not supported by the design LMIs (Common() or "
                             f"ParameterDependent()); MembershipDependent() is supported by the H2 analysis of "
                             f"fixed gains (certify_gains(..., region=...))")
        if self.structured and self.form == "common":
            raise ValueError("structured: the eigenstructure (eqs. (49)-(50)) needs the free X of form "
                             "'dilated'; use structured=False with form='common'")
        if self.form == "dilated" and isinstance(self.lyapunov, Common) \
                and not isinstance(self.relaxation, EveryPair):
            raise ValueError(f"relaxation: {self.relaxation} needs form 'common' (Lemma 2 (b)); the dilated form "
                             f"has a slack G_j per gain rule, so Phi_ij + Phi_ji is not the PDC loop's LMI "
                             f"(EveryPair() only, or lyapunov=ParameterDependent())")
        if isinstance(self.lyapunov, ParameterDependent) and self.form == "common":
            raise ValueError("lyapunov: ParameterDependent() X_k per rule needs form 'dilated' (Lemma 2 (c)); "
                             "form 'common' has Y_j = K_j X with one X")
        if self.scaling is not None:  # plain tuples: comparable, JSON-able
            try:
                t, tu = self.scaling
                t, tu = (tuple(float(v) for v in np.ravel(x)) for x in (t, tu))
            except (TypeError, ValueError):
                raise ValueError(f"scaling: expected (t, tu), two sequences of positive numbers, "
                                 f"got {self.scaling!r}") from None
            if not all(np.isfinite(v) and v > 0 for v in t + tu):
                raise ValueError("scaling: every diagonal entry must be finite and > 0")
            put("scaling", (t, tu))
        if self.eps is not None:
            put("eps", _positive(self.eps, "eps", zero=True))
        if not isinstance(self.text, str):
            raise ValueError(f"text: expected a string, got {type(self.text).__name__}")
        if not isinstance(self.extra, Mapping):
            raise ValueError(f"extra: expected a mapping, got {type(self.extra).__name__}")
        put("extra", dict(self.extra))
        if self.peak is not None:
            put("peak", _names(self.peak, "peak"))
            names = set(self.objective or ()) | set(self.bounds)
            unknown = [c for c in self.peak if c not in names]
            if unknown and self.objective is not None and names:
                raise ValueError(f"peak: channel(s) {unknown} are neither an objective nor a bounded channel "
                                 f"(objective {self.objective}, bounded {tuple(self.bounds)})")
        if self.input_bound is not None:
            put("input_bound", check_input_bound(self.input_bound))
        if self.initial_set is not None:
            put("initial_set", InitialSet.from_dict(self.initial_set))
        if isinstance(self.lyapunov, ParameterDependent) and (self.peak or self.input_bound is not None):
            raise ValueError("lyapunov: ParameterDependent() covers H2 channels only; peak channels and the input "
                             "bound need Common()")
        if self.peak_beta is not None:
            put("peak_beta", _positive(self.peak_beta, "peak_beta"))
        if self.peak_dilation is not None:
            try:
                dil = np.atleast_1d(np.asarray(self.peak_dilation, dtype=float))
            except (TypeError, ValueError):
                raise ValueError(f"peak_dilation: expected a number or a sequence of numbers, "
                                 f"got {self.peak_dilation!r}") from None
            if dil.ndim != 1 or dil.size == 0 or not np.all(np.isfinite(dil)) or np.any(dil <= 0):
                raise ValueError(f"peak_dilation: every time scale must be finite and > 0, got {dil.tolist()}")
            put("peak_dilation", tuple(float(v) for v in dil))
        put("peak_steps", _count(self.peak_steps, "peak_steps"))
        if self.region is not None:
            put("region", RegionRequest.from_dict(self.region))
        put("blend_samples", _count(self.blend_samples, "blend_samples"))
        put("alternations", _count(self.alternations, "alternations"))

    @property
    def channels(self) -> tuple[str, ...]:
        """Objective channels, then bounded ones."""
        objective = tuple(self.objective or ())
        return objective + tuple(c for c in self.bounds if c not in objective)

    def to_dict(self) -> dict:
        sc = None if self.scaling is None else {"t": list(self.scaling[0]), "tu": list(self.scaling[1])}
        return {"objective": None if self.objective is None else list(self.objective), "bounds": dict(self.bounds),
                "form": self.form, "structured": self.structured,
                "relaxation": self.relaxation.to_dict(), "lyapunov": self.lyapunov.to_dict(), "scaling": sc, "eps": self.eps,
                "text": self.text, "extra": dict(self.extra),
                "peak": None if self.peak is None else list(self.peak),
                "input_bound": None if self.input_bound is None else list(self.input_bound),
                "initial_set": None if self.initial_set is None else self.initial_set.to_dict(),
                "peak_beta": self.peak_beta,
                "peak_dilation": None if self.peak_dilation is None else list(self.peak_dilation),
                "peak_steps": self.peak_steps, "blend_samples": self.blend_samples,
                "lmi_surfaces": self.lmi_surfaces,
                "region": None if self.region is None else self.region.to_dict(),
                "alternations": self.alternations}

    @classmethod
    def from_dict(cls, d: dict) -> Specification:
        """`to_dict`'s document; a key it lacks takes the field's default (a file without
        "peak" has no peak channels; without "structured", an unstructured design; without
        "relaxation", `EveryPair()`, and a file of the former format with "relaxed": true,
        `Tanaka()`)."""
        sc = d.get("scaling")
        scaling = None if not sc else (np.asarray(sc["t"], dtype=float), np.asarray(sc["tu"], dtype=float))
        opt = lambda k, f: None if d.get(k) is None else f(d[k])  # noqa: E731
        return cls(objective=opt("objective", tuple),
                   bounds={str(k): float(v) for k, v in (d.get("bounds") or {}).items()},
                   form=str(d.get("form", "dilated")), structured=bool(d.get("structured", False)),
                   relaxation=_relaxation_of(d), lyapunov=lyapunov_from_dict(d.get("lyapunov")), scaling=scaling, eps=opt("eps", float),
                   text=str(d.get("text", "")), extra=dict(d.get("extra") or {}),
                   peak=() if "peak" not in d else opt("peak", tuple),
                   input_bound=opt("input_bound", tuple), initial_set=opt("initial_set", InitialSet.from_dict),
                   peak_beta=opt("peak_beta", float), peak_dilation=opt("peak_dilation", tuple),
                   peak_steps=int(d.get("peak_steps", 3)), blend_samples=int(d.get("blend_samples", 32)),
                   lmi_surfaces=bool(d.get("lmi_surfaces", True)), region=opt("region", RegionRequest.from_dict),
                   alternations=int(d.get("alternations", 0)))


def _relaxation_of(d: dict) -> AbstractRelaxation:
    """A document's relaxation: its "relaxation" record, else the former flag "relaxed"
    (true: `Tanaka()`, Phi_ii and Phi_ij + Phi_ji), else `EveryPair()`."""
    if d.get("relaxation") is not None:
        return relaxation_from_dict(d["relaxation"])
    return Tanaka() if d.get("relaxed", False) else EveryPair()


def _name(c, arg: str) -> str:
    if not isinstance(c, str) or not c:
        raise ValueError(f"{arg}: channel names are non-empty strings, got {c!r}")
    return c


def _names(v, arg: str) -> tuple[str, ...]:
    """A channel name or a sequence of them as a tuple without duplicates."""
    if isinstance(v, str):
        v = (v,)
    try:
        out = tuple(_name(c, arg) for c in v)
    except TypeError:
        raise ValueError(f"{arg}: expected channel names, got {v!r}") from None
    if len(set(out)) != len(out):
        raise ValueError(f"{arg}: duplicate names in {out}")
    return out


def _positive(v, arg: str, label: str = "", zero: bool = False) -> float:
    """v as a finite float > 0 (>= 0 with `zero`); ValueError "arg: [label] ..." otherwise."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ValueError(f"{arg}: {label} is not a number: {v!r}" if label else f"{arg}: expected a number, got {v!r}")
    v = float(v)
    if not np.isfinite(v) or v < 0 or (v == 0 and not zero):
        raise ValueError(f"{arg}: {label + ' ' if label else ''}must be finite and {'>=' if zero else '>'} 0, got {v}")
    return v


def _flag(v, arg: str) -> bool:
    if not isinstance(v, bool | np.bool_):
        raise ValueError(f"{arg}: expected True or False, got {v!r}")
    return bool(v)


def _count(v, arg: str) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 0:
        raise ValueError(f"{arg}: expected an integer >= 0, got {v!r}")
    return int(v)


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
