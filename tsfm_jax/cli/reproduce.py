"""`tsfm-jax reproduce [--quick] [--out DIR]`: both examples of the paper end to end (docs/reproduce.md)."""

from __future__ import annotations

import argparse

from . import _compile_cache as compile_cache
from ._common import HelpFormatter


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's examples, baselines, sweeps and figures",
                       description="Run Algorithm 1 on Examples 1 and 2, simulate the nonlinear plants "
                       "with the paper's laws and the baselines, sweep loads and lambda, refine the gains, "
                       "and write figures, summary.json and REPORT.md.", formatter_class=HelpFormatter)
    p.add_argument("--quick", action="store_true", help="short horizons and coarse sweeps (the CI setting)")
    p.add_argument("--out", default="results", help="output directory")
    p.add_argument("--no-refine", action="store_true", help="skip the gradient refinement step")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                   help="1: one process; 2: example 1 and the peak stage in a second process beside example 2 "
                        "and the refinement, about half the wall time (default: 2 on two cores or more)")
    compile_cache.add_argument(p)
    p.set_defaults(func=_run)


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"a whole number >= 1, got {text!r}")
    return n


def _run(args) -> int:
    # before JAX is imported: the second process (spawned) inherits the cache's settings
    compile_cache.enable(args)
    from ..reproduce import reproduce

    s = reproduce(args.out, quick=args.quick, refine=not args.no_refine, quiet=args.quiet,
                  jobs=args.jobs)
    claims = [(ex, k, c["holds"]) for ex in ("example1", "example2") for k, c in s[ex].get("claims", {}).items()]
    print(f"Example 1 gamma: {s['example1']['designs']['ours']['gamma']} "
          f"({'certified' if s['example1']['designs']['ours']['verified'] else 'UNVERIFIED'})")
    print(f"Example 2 gamma: {s['example2']['designs']['ours']['gamma']} "
          f"({'certified' if s['example2']['designs']['ours']['verified'] else 'UNVERIFIED'})")
    for ex, k, h in claims:
        print(f"  {ex}: {k}: {'holds' if h else 'does not hold' if h is not None else 'n/a'}")
    print(f"see {args.out}/REPORT.md")
    return 0
