"""`tsfm-jax design PLANT [--lam L] [--channel NAME ...] [--bound NAME=VALUE ...]`:
Algorithm 1 steps 1-7 (tsfm_jax.synthesis.design: the structured slack, the H2 LMIs, the
gains and the sliding surfaces) and the a-posteriori certificate, written to a Design JSON file.

PLANT is a built-in plant, package.module:Class, path/to/file.py:Class (docs/OWN_PLANT.md)
or a model JSON file. --lam defaults to the plant's `default_lam()`.
Default specification (used when no --channel/--bound is given): the plant's
`design_spec()`. For the built-in plants:
- mass-spring: minimize gamma on channel "z" = (X1, X3) with the effort channel u / u_max
  bounded by 1. The paper's channel z alone has D = 0 (cheap control: gains of order 1e5);
  `--channel z` alone gives that design.
- half-car: minimize gamma_ride + gamma_constraint. The ride channel alone is degenerate
  (D_i invertible: infimum 0, no stabilizing minimizer; docs/METHOD.md section 9), so a
  constraint channel must enter. Bounding it by 1 (the |.| <= 1 of ref. [30] read as a
  squared H2 bound) is infeasible at lam = -30: the smallest constraint gamma there (design LMI) is
  about 4.8e2 for unit-intensity white road velocity. Minimizing the sum is feasible
  whenever any structured design exists and needs no scale-dependent bound; give
  --channel ride --bound constraint=VALUE for the bounded form.
- inverted-pendulum: minimize gamma_angle with the effort channel u / 200 N bounded by 1.
A model file carries its channels; with one channel it is the default objective, with
several give --channel (and --bound).

Peak limits (docs/METHOD.md section 12): --peak NAME=BOUND bounds channel NAME's
energy-to-peak gain sup_t |z_k(t)| / ||w||_2 (every row k, from x(0) = 0; the gain itself,
not squared) by BOUND; without --channel the rest of the plant's design_spec() is kept
(e.g. `tsfm-jax design inverted-pendulum --peak effort=1`). A model file's channels may be
marked "peak": true. --input-bound U certifies |u_k(t)| <= U_k for the PDC law from every
state of the initial set (--initial-box, else the plant's initial_set() or the model
file's "initial_set"), with w = 0.

The plant's premise bounds and JAX's compiled functions are kept on disk for the next run
(under $TSFM_JAX_CACHE_DIR, else ~/.cache/tsfm_jax; TSFM_JAX_NO_CACHE=1 turns both off;
docs/usage.md, "Disk caches").
"""

from __future__ import annotations

import argparse

from .. import registry
from . import _compile_cache as compile_cache
from ._common import HelpFormatter, UserError, add_plant_args, load_model, parse_assignments
from ._region import add_region_args, region_lines, region_request, with_largest

#: Auto's AUTO_IPM_MIN_CONIC_DIM, spelled out so that parsing needs no cvxpy
#: (tests/test_cli_startup.py checks it against tsfm_jax.synthesis.solver); the --solver
#: values are the registry's solver names (`tsfm_jax.registry`)
AUTO_IPM_MIN_CONIC_DIM = 2500


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "design", help="H2 design with eigenstructure assignment (Algorithm 1 steps 1-7) and its certificate",
        description=__doc__, formatter_class=HelpFormatter)
    add_plant_args(p, model_file=True)
    p.add_argument("--lam", type=float, default=None,
                   help="sliding pole lambda < 0 (default: the plant's default_lam(); required for a model file)")
    p.add_argument("--channel", action="append", dest="channels", metavar="NAME",
                   help="objective channel (repeatable); gamma of these is minimized (summed) "
                        "(default: the plant's design_spec())")
    p.add_argument("--bound", action="append", dest="bounds", metavar="NAME=VALUE",
                   help="bound a channel's gamma (squared H2) by VALUE (repeatable) (default: the plant's "
                        "design_spec() when no --channel is given)")
    p.add_argument("--peak", action="append", dest="peaks", metavar="NAME=BOUND",
                   help="bound channel NAME's energy-to-peak gain (not squared) by BOUND (repeatable) "
                        "(default: none; a model file's channels marked peak are peak channels)")
    p.add_argument("--input-bound", dest="input_bound", metavar="U[,U...]", default=None,
                   help="certify |u_k| <= U_k for the PDC law from the initial set (one value, or one per "
                        "input) (default: no input bound)")
    p.add_argument("--initial-box", dest="initial_box", metavar="LO:HI[,LO:HI...]", default=None,
                   help="the initial set of --input-bound: a box, one LO:HI per state, written --initial-box=LO:HI,... "
                        "(a value starting with - needs the =) (default: the plant's "
                        "initial_set(), or the model file's \"initial_set\"); for a plant whose premises read the "
                        "state it also certifies the region of validity (docs/METHOD.md section 15)")
    add_region_args(p)
    p.add_argument("--solver", choices=registry.names("solver"), default="auto",
                   help=f"SDP solver (auto, the default: ipm for SDPs of size >= {AUTO_IPM_MIN_CONIC_DIM}, the sum of "
                        "k(k+1)/2 over their k x k matrix blocks (the half-car and larger), clarabel below (Example 1, "
                        "the pendulum), and a re-solve with the other one when the first point is not verified or no point is "
                        "returned; the design file records which solver produced the point; clarabel: the "
                        "general-purpose conic solver; ipm: the structure-exploiting interior-point route, "
                        "about 5x faster on Example 2; scs: first-order, slow)")
    p.add_argument("--unstructured", action="store_true",
                   help="plain PDC H2 baseline (no eigenstructure assignment)")
    p.add_argument("--relaxation", default="every-pair", metavar="every-pair|tanaka|tuan|polya:D",
                   help="how the rule-pair sums become LMIs (default every-pair, the paper's); tanaka, tuan and "
                        "polya:D need a common slack: with --lyapunov common they use form (b), so give "
                        "--unstructured; with --lyapunov parameter they act on (plant, Lyapunov) pairs")
    p.add_argument("--lyapunov", default="common", choices=("common", "parameter", "membership"),
                   help="common: one X for every rule (default); parameter: X(h) = sum_k h_k X_k, for plants whose "
                        "premises are constant parameters (the half-car's masses); membership: "
                        "P(h) = sum_k h_k P_k with derived rate bounds, supported by the H2 analysis of fixed gains "
                        "only (certify_gains), so the design refuses it")
    p.add_argument("--alternations", type=int, default=0, metavar="N",
                   help="after the design SDP, up to N rounds of alternating gain and Lyapunov steps in the class of "
                        "--lyapunov / --relaxation (docs/METHOD.md section 14); the gammas are then the analysis "
                        "LMI's of the returned gains (default 0: the design SDP's own certificate; H2 channels, "
                        "structured designs only)")
    p.add_argument("--out", default="design.json", help="output Design JSON")
    p.add_argument("--quiet", action="store_true", help="no stage messages (they are shown on a terminal only)")
    p.add_argument("--verbose", action="store_true", help="stage messages always, and the solver's iteration log")
    compile_cache.add_argument(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    compile_cache.enable(args)  # before JAX is imported (it reads the options then)
    import dataclasses

    from ..core.lyapunov import Common, lyapunov_from_name
    from ..core.relaxation import EveryPair, relaxation_from_name
    from ..synthesis import Specification, design
    from ..synthesis.solver import from_name

    try:
        relaxation = relaxation_from_name(args.relaxation, "--relaxation")
        lyapunov = lyapunov_from_name(args.lyapunov, "--lyapunov")
    except ValueError as e:
        raise UserError(str(e)) from None
    if lyapunov.name == "membership":
        raise UserError("--lyapunov: membership (MembershipDependent()) is supported by the H2 analysis of fixed "
                        "gains only (synthesis.certify_gains(..., lyapunov=MembershipDependent(), region=...)); "
                        "the design LMIs take common or parameter")
    classes = {"relaxation": relaxation, "lyapunov": lyapunov}
    if args.unstructured and lyapunov == Common() and relaxation != EveryPair():
        classes["form"] = "common"  # the relaxations of a common X need form (b)

    plant, model = load_model(args.model, args.params)
    lam = args.lam
    if lam is None:
        lam = plant.default_lam() if plant is not None else None
        if lam is None:
            raise UserError("--lam: required (the " + ("model file" if plant is None else
                            f"plant {type(plant).__name__} has no default_lam()") + ")")
    bounds = parse_assignments(args.bounds, "--bound")
    peaks = parse_peaks(args.peaks, bounds, model)
    input_bound, initial_set = parse_input_bound(args, plant, model)
    region = region_request(args, plant, initial_set if args.initial_box is not None else None)
    if args.initial_box is not None and input_bound is None and region is None:
        raise UserError("--initial-box: the initial set is only used with --input-bound, or by the region "
                        "certificate of a plant whose premises read the state")
    initial_set = initial_set if input_bound is not None else None
    channels = args.channels
    base, peak = Specification(), None
    if channels is None and not bounds and plant is not None:
        base = plant.design_spec()
        if not isinstance(base, Specification):
            raise UserError(f"{type(plant).__name__}.design_spec(): expected a Specification, got "
                            f"{type(base).__name__}")
        channels, bounds = None if base.objective is None else list(base.objective), dict(base.bounds)
        peak = base.peak
        if peaks:  # --peak NAME=BOUND replaces NAME's role in the plant's specification
            channels = None if channels is None else [c for c in channels if c not in peaks]
            bounds = {c: b for c, b in bounds.items() if c not in peaks}
            if not channels and not bounds:
                channels = None
    if peaks:
        bounds = {**bounds, **peaks}
        used = set(channels or ()) | set(bounds)
        marks = [c for c in (_marks(model) if peak is None else peak) if c in used and c not in peaks]
        peak = (*marks, *peaks)
    spec = dataclasses.replace(base, objective=None if channels is None else tuple(channels), bounds=bounds,
                               peak=peak, structured=not args.unstructured, input_bound=input_bound,
                               initial_set=initial_set, region=region, alternations=args.alternations, **classes)
    d = design(plant if region is not None else model, lam, spec, solver=from_name(args.solver, "--solver"),
               progress=False if args.quiet else (True if args.verbose else None))
    if region is not None:
        d = with_largest(d, plant)
    d.to_json(args.out)
    print(summary(d, args.out))
    return 0


def _marks(model) -> list[str]:
    return [ch.name for ch in model.all_channels() if ch.peak]


def parse_peaks(items, bounds: dict, model) -> dict[str, float]:
    """--peak NAME=BOUND items -> {NAME: BOUND}; UserError (one line, before any solve) on a
    bound that is not finite and > 0, an unknown channel, or a name also given to --bound."""
    import math

    peaks = parse_assignments(items, "--peak")
    names = model.channel_names
    for c, b in peaks.items():
        if c not in names:
            raise UserError(f"--peak: no channel named {c!r}; the model has {tuple(names)}")
        if not (math.isfinite(b) and b > 0):
            raise UserError(f"--peak: the bound of {c!r} must be finite and > 0, got {b}")
        if c in bounds:
            raise UserError(f"--peak: channel {c!r} is also given to --bound (a channel is either an H2 or a peak "
                            f"bound)")
    return peaks


def parse_input_bound(args, plant, model):
    """(u_max tuple | None, InitialSet | None) from --input-bound / --initial-box, the plant's
    initial_set() or a model file's "initial_set" and "input_bound"; UserError on bad input."""
    from ..core.initial_set import InitialSet
    from ..core.specification import check_input_bound

    doc = {}
    if plant is None:  # a model file: its optional "initial_set" and "input_bound"
        import json
        from pathlib import Path

        doc = json.loads(Path(args.model).read_bytes())
    u = args.input_bound
    try:
        if u is not None:
            u = check_input_bound([float(v) for v in u.split(",")], model.m, "--input-bound")
        elif doc.get("input_bound") is not None:
            u = check_input_bound(doc["input_bound"], model.m, "MODEL: input_bound")
    except ValueError as e:
        raise UserError(str(e)) from None
    iset = None
    if args.initial_box is not None:
        try:
            pairs = [it.split(":") for it in args.initial_box.split(",")]
            lo, hi = [float(a) for a, _ in pairs], [float(b) for _, b in pairs]
            iset = InitialSet.box(lo, hi).check_states(model.n, "--initial-box")
        except ValueError as e:
            msg = str(e).removeprefix("initial_set: ").removeprefix("--initial-box: ")
            raise UserError(f"--initial-box: {msg} (expected LO:HI per state, e.g. --initial-box=-0.3:0.3,-1:1)") \
                from None
    elif doc.get("initial_set") is not None:
        try:
            iset = InitialSet.from_dict(doc["initial_set"], "MODEL: initial_set").check_states(model.n,
                                                                                            "MODEL: initial_set")
        except ValueError as e:
            raise UserError(str(e)) from None
    elif plant is not None and u is not None:
        iset = plant.initial_set()
    if u is not None and iset is None:
        raise UserError("--input-bound: needs an initial set: --initial-box, the plant's initial_set() or the "
                        "model file's \"initial_set\"")
    return u, iset


def summary(d, out: str | None = None) -> str:
    """One screen: specification, gamma per channel vs true worst squared H2, checks."""
    cert = d.certificate
    lines = [f"design: {d.spec.text}",
             f"solver {d.solver_name}: status {d.status}; verified: {d.verified}",
             f"certificate: {cert.relaxation}, {cert.lyapunov}; holds for {cert.holds_for}"]
    for c, g in d.gamma.items():
        ch = cert.channels[c]
        worst_pair = ch.worst_pair if ch.worst_pair is not None else ch.worst_blend
        role = "objective" if c in d.spec.objective else f"bound {d.spec.bounds.get(c, '')}"
        what = "energy-to-peak gain (not squared)" if ch.norm == "peak" else "squared H2"
        lines.append(f"  gamma[{c}] = {g:.6g}  ({role}; true worst {what}: pairs "
                     f"{worst_pair:.6g}, blended {ch.worst_blend:.6g})")
    alt = d.spec.extra.get("alternation")
    if alt:
        lines.append(f"  gammas: {alt['gamma_source']} after {alt['taken']} alternation(s) ({alt['stopped']}); the "
                     f"design SDP's ({alt['start_gamma_source']}): "
                     + ", ".join(f"{c} {g:.6g}" for c, g in alt["start_gamma"].items()))
    ib = cert.input_bound
    if ib is not None:
        lines.append("  input bound from the initial set: |u| <= (" + ", ".join(f"{v:.6g}" for v in ib.mu)
                     + ") certified, u_max (" + ", ".join(f"{v:g}" for v in ib.u_max) + ")")
    lines += region_lines(d)
    if cert.lemma3:
        lines.append(f"  Lemma 3 (lam={d.lam:g} multiplicity m on each A_j + B1_j K_j): "
                     f"{cert.lemma3_ok}, max residual {max(r.residual for r in cert.lemma3):.2e}")
    sl = cert.surfaces
    if sl is not None and sl.exact_residual:
        lines.append(f"  sliding S residual: exact {max(sl.exact_residual):.2e}"
                     + (f", eq. (58) {max(sl.lmi_residual):.2e}" if sl.lmi_residual else ""))
    s = d.seconds
    lines.append(f"  seconds: total {s['total']:.2f} (compile {s['compile']:.2f}, solve {s['solve']:.2f}, "
                 f"certify {s['certify']:.2f})")
    if not d.verified:
        lines.append("  NOT VERIFIED: gamma above is the solver's claim, not a certificate")
    if out:
        lines.append(f"  written: {out}")
    return "\n".join(lines)
