"""`tsfm-jax design PLANT [--lam L] [--channel NAME ...] [--bound NAME=VALUE ...]`:
Algorithm 1 steps 1-8 (tsfm_jax.design.design), written to a Design JSON file.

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
  squared H2 bound) is infeasible at lam = -30: the smallest constraint gamma there is
  about 4.8e2 for unit-intensity white road velocity. Minimizing the sum is feasible
  whenever any structured design exists and needs no scale-dependent bound; give
  --channel ride --bound constraint=VALUE for the bounded form.
- inverted-pendulum: minimize gamma_angle with the effort channel u / 200 N bounded by 1.
A model file carries its channels; with one channel it is the default objective, with
several give --channel (and --bound).
"""

from __future__ import annotations

import argparse

from ._common import HelpFormatter, UserError, add_plant_args, load_model, parse_assignments

#: the --solver values ("auto" and the solvers tsfm_jax.design.solver registers) and its
#: AUTO_IPM_MIN_CONIC_DIM, spelled out so that parsing needs no cvxpy
#: (tests/test_cli_startup.py checks both against tsfm_jax.design.solver)
SOLVER_CHOICES = ("auto", "clarabel", "scs", "ipm")
AUTO_IPM_MIN_CONIC_DIM = 2500


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "design", help="H2 design with eigenstructure assignment (Algorithm 1 steps 1-8)",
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
    p.add_argument("--solver", choices=SOLVER_CHOICES, default="auto",
                   help=f"SDP solver (auto, the default: ipm for SDPs of PSD cone dimension >= "
                        f"{AUTO_IPM_MIN_CONIC_DIM} (the half-car and larger), clarabel below (Example 1, "
                        "the pendulum), and a re-solve with the other one when the first point is not verified or no point is "
                        "returned; the design file records which solver produced the point; clarabel: the "
                        "general-purpose conic solver; ipm: the structure-exploiting interior-point route, "
                        "about 5x faster on Example 2; scs: first-order, slow)")
    p.add_argument("--unstructured", action="store_true",
                   help="plain PDC H2 baseline (no eigenstructure assignment)")
    p.add_argument("--out", default="design.json", help="output Design JSON")
    p.add_argument("--quiet", action="store_true", help="no stage messages (they are shown on a terminal only)")
    p.add_argument("--verbose", action="store_true", help="stage messages always, and the solver's iteration log")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ..design import Specification, design
    from ..design.solver import from_name

    plant, model = load_model(args.model, args.params)
    lam = args.lam
    if lam is None:
        lam = plant.default_lam() if plant is not None else None
        if lam is None:
            raise UserError("--lam: required (the " + ("model file" if plant is None else
                            f"plant {type(plant).__name__} has no default_lam()") + ")")
    bounds = parse_assignments(args.bounds, "--bound")
    channels = args.channels
    if channels is None and not bounds and plant is not None:
        spec = Specification.of(plant.design_spec(), f"{type(plant).__name__}.design_spec()")
        channels, bounds = list(spec.objective), dict(spec.bounds)
    d = design(model, lam, channels, bounds, solver=from_name(args.solver, "--solver"), structured=not args.unstructured,
               progress=False if args.quiet else (True if args.verbose else None))
    d.to_json(args.out)
    print(summary(d, args.out))
    return 0


def summary(d, out: str | None = None) -> str:
    """One screen: specification, gamma per channel vs true worst squared H2, checks."""
    cert = d.certificate
    lines = [f"design: {d.spec.text}",
             f"solver {d.solver}: status {d.status}; verified: {d.verified}"]
    for c, g in d.gamma.items():
        ch = cert.channels[c]
        worst_pair = ch.worst_pair if ch.worst_pair is not None else ch.worst_blend
        role = "objective" if c in d.spec.objective else f"bound {d.spec.bounds.get(c, '')}"
        lines.append(f"  gamma[{c}] = {g:.6g}  ({role}; true worst squared H2: pairs "
                     f"{worst_pair:.6g}, blended {ch.worst_blend:.6g})")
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
