"""`tsfm-jax tune PLANT [--steps N] [--cases M] [--lam-box LO HI] [--cap NAME=VALUE] --out DIR`:
choose lambda and the free eigenstructure entries by gradient against the plant's cost,
under certified caps (tsfm_jax.refinement.tune).

From the plant's default lambda and specification: one design SDP, then a certified
refinement with lambda trainable (every accepted step carries its certificate, the analysis
LMI with the gains fixed; Lemma 3 holds for every lambda of the box). Compared with a
lambda-sweep baseline ("dense" in the flags): --n-dense lambdas log-spaced over the same box, each designed, the best (lowest
training cost) refined the same way. Each swept design's gains are certified by the
analysis LMI (gains fixed); where the best of them within the start's gammas is not the
start, a second certified refinement starts there, capped at the start's gammas, and the
tuned design is the better of the two runs by training cost. Every cost uses one
normalization.

Writes into --out: tuned.json (the certified design, a refined design file), table.json and
table.md (both routes: lambda, training and held-out cost, certified gammas, whether every
gamma is at or below the start's, SDP solves; which gradient run won) and
learning_curve.png. Prints the table, the rejected steps by reason, and notes (e.g. no step
improved). `--quick`: tiny settings for a smoke test.
"""

from __future__ import annotations

import argparse

from . import _compile_cache as compile_cache
from ._common import HelpFormatter, UserError, add_plant_args, add_quiet, load_plant
from .refine import add_class_arguments, class_args, parse_caps

#: the defaults of refine.Optimizer.adam / Sampling, spelled out so that parsing imports no JAX
_STEPS, _CASES, _HELD = 100, 16, 32


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "tune", help="choose lambda and the free entries by gradient under certified caps; vs a lambda sweep",
        description=__doc__, formatter_class=HelpFormatter)
    add_plant_args(p)
    p.add_argument("--steps", type=int, default=None, help=f"Adam steps of each refinement (default: {_STEPS})")
    p.add_argument("--cases", type=int, default=None, help=f"training cases (default: {_CASES})")
    p.add_argument("--heldout-cases", type=int, default=None, help=f"held-out cases (default: {_HELD})")
    p.add_argument("--seed", type=int, default=0, help="training seed (held-out: seed + 1000003)")
    p.add_argument("--lr", type=float, default=0.02, help="Adam learning rate")
    p.add_argument("--train-steps", type=int, default=None,
                   help="train through this many fixed RK4 steps (a multiple of n_save - 1; default: adaptive)")
    p.add_argument("--lam-box", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="box of the trained lambda, LO < HI < 0, free of the rules' open-loop eigenvalues "
                        "(default: 8x and 1/8x the plant's lambda, shrunk away from open-loop eigenvalues)")
    p.add_argument("--cap", action="append", default=None, metavar="NAME=VALUE",
                   help="cap of a channel's certified gamma (repeatable; 'spec': the specification's bounds; "
                        "default: each channel's gamma at the start)")
    add_class_arguments(p)
    p.add_argument("--n-dense", type=int, default=12, help="lambdas of the baseline's sweep")
    p.add_argument("--no-dense", action="store_true", help="skip the lambda-sweep baseline (and the second start)")
    p.add_argument("--no-multistart", action="store_true",
                   help="skip the second gradient run from the sweep's best point within the start's gammas")
    p.add_argument("--quick", action="store_true", help="tiny settings (2 steps, 2 cases, 3 dense lambdas)")
    add_quiet(p)
    p.add_argument("--out", default="tuned", help="output folder")
    compile_cache.add_argument(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    compile_cache.enable(args)  # before anything is compiled (the plant's premise bounds)
    plant = load_plant(args.model, args.params)
    for name, v, lo in (("--steps", args.steps, 0), ("--cases", args.cases, 1),
                        ("--heldout-cases", args.heldout_cases, 1), ("--n-dense", args.n_dense, 2)):
        if v is not None and v < lo:
            raise UserError(f"{name}: must be >= {lo}, got {v}")
    if not (args.lr > 0 and args.lr < float("inf")):
        raise UserError(f"--lr: must be finite and > 0, got {args.lr}")
    model_channels = tuple(c.name for c in plant.ts_model().channels)
    caps = parse_caps(args.cap, model_channels)
    if plant.default_lam() is None:
        raise UserError(f"PLANT: {type(plant).__name__}.default_lam() is None; tune starts from the plant's lambda")
    if args.lam_box is not None:
        import numpy as np

        from ..refinement.lam import check_box

        try:
            check_box(args.lam_box, np.asarray(plant.ts_model().A), float(plant.default_lam()))
        except ValueError as e:
            raise UserError(f"--lam-box: {str(e).removeprefix('box: ')}") from None
    from ..plot import learning_curve
    from ..refinement import (
        SIMULATION,
        Certified,
        Objective,
        Optimizer,
        Sampling,
        TrainLam,
        default_simulation,
        tune,
    )
    from ..refinement.tuning import QUICK

    q = args.quick
    opt = Optimizer.adam(args.steps if args.steps is not None else (QUICK["steps"] if q else _STEPS), args.lr)
    smp = Sampling(train=args.cases or (QUICK["cases"] if q else _CASES),
                   heldout=args.heldout_cases or (QUICK["heldout_cases"] if q else _HELD), seed=args.seed)
    sim = default_simulation(plant, n_save=QUICK["n_save"]) if q and args.train_steps is None else None
    if args.train_steps is not None:
        intervals = SIMULATION["n_save"] - 1
        if args.train_steps < 1 or args.train_steps % intervals:
            raise UserError(f"--train-steps: must be a positive multiple of {intervals}, got {args.train_steps}")
    res = tune(plant, optimizer=opt, cases=smp, simulation=sim, objective=Objective(train_steps=args.train_steps),
               certification=Certified(caps=caps, **class_args(args)), lam=TrainLam(box=None if args.lam_box is None else
                                                                tuple(args.lam_box)),
               n_dense=min(args.n_dense, QUICK["n_dense"]) if q else args.n_dense, dense=not args.no_dense,
               multistart=not args.no_multistart,
               progress=not args.quiet)
    paths = res.write(args.out)
    fig = learning_curve(res.gradient, title=f"tune {type(plant).__name__}: certified, lambda trained")
    from pathlib import Path

    png = Path(args.out) / "learning_curve.png"
    fig.savefig(png, dpi=110)
    print(summary(res, [*paths.values(), str(png)]))
    return 0


def summary(res, written=()) -> str:
    """The lines `tsfm-jax tune` prints for a TuneResult."""
    g = res.gradient
    rej = g.rejected
    lines = [f"tune: lambda {res.start.lam:.4g} -> {res.design.lam:.4g} (box {res.box[0]:.4g} .. {res.box[1]:.4g}); "
             f"verified {res.design.verified}"]
    if len(res.runs) > 1:  # the multi-start: which run the tuned design is, chosen on the training cases
        lines.append("  gradient runs (training cost; held-out cost): " + ", ".join(
            f"{k.replace('_', ' ')} {res.train.get(f'gradient_{k}', float('nan')):.4g}; "
            f"{res.heldout.get(f'gradient_{k}', float('nan')):.4g}" for k in res.runs)
            + f"; tuned = {res.won.replace('_', ' ')} (the lower training cost)")
    lines += [res.table_md().rstrip(),
             f"  rejected steps: {sum(rej.values())}" + (" (" + ", ".join(f"{k} {v}" for k, v in rej.items()) + ")"
                                                         if rej else "")]
    lines += [f"  note: {n}" for n in (*g.notes, *res.notes)]
    lines += [f"written: {w}" for w in written]
    return "\n".join(lines)
