"""`tsfm-jax plot SWEEP --metric NAME [--x P --y P] [--out fig.png]`: a heatmap of what
`tsfm-jax sweep` wrote (tsfm_jax.plot.sweep_heatmap on sweep.json and its .npz).

One panel per --design of the sweep, on one colour scale, over two uncertain parameters of
the plant (the .npz's param_<name> arrays; default: the first two). Scattered cases are
binned (--bins cells per axis, the --agg of each cell); cases whose status is not ok are
left out. The metrics are those of the sweep's summary (docs/formats.md#sweep-json).
"""

from __future__ import annotations

import argparse

from ._common import HelpFormatter, UserError


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("plot", help="heatmap of a sweep's metric over two parameters (PNG)",
                              description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("sweep", metavar="SWEEP", help="the sweep.json of `tsfm-jax sweep` (or its .npz)")
    p.add_argument("--metric", required=True, help="the metric drawn, e.g. rms_heave or saturated_fraction")
    p.add_argument("--x", default=None, help="parameter on the x axis (default: the sweep's first parameter)")
    p.add_argument("--y", default=None, help="parameter on the y axis (default: the sweep's second parameter)")
    p.add_argument("--bins", type=int, default=None,
                   help="cells per axis for scattered cases (default: a full grid as it is, else about sqrt(cases/4))")
    p.add_argument("--agg", choices=("max", "mean", "median"), default="max", help="the value of a cell")
    p.add_argument("--hatch-saturated", action="store_true", help="hatch the cells holding a case that "
                   "reached an actuator limit")
    p.add_argument("--out", default="sweep.png", help="output PNG")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    if not Path(args.sweep).is_file():
        raise UserError(f"SWEEP: file {args.sweep!r} does not exist")
    if args.bins is not None and args.bins < 1:
        raise UserError(f"--bins: must be >= 1, got {args.bins}")
    from ..plot import read_sweep, save, sweep_heatmap

    try:
        summaries, params = read_sweep(args.sweep)
    except (ValueError, FileNotFoundError) as e:
        raise UserError(f"SWEEP: {e}") from None
    names = list(params)
    x = args.x if args.x is not None else (names[0] if names else None)
    y = args.y if args.y is not None else (names[1] if len(names) > 1 else None)
    for opt, v in (("--x", x), ("--y", y)):
        if v is None or v not in params:
            raise UserError(f"{opt}: expected one of the sweep's parameters {names}, got {v!r}" if v is not None else
                            f"{opt}: the sweep has the parameters {names}; a heatmap needs two")
    try:
        fig = sweep_heatmap(summaries, params, metric=args.metric, x=x, y=y, bins=args.bins, agg=args.agg,
                            hatch_saturated=args.hatch_saturated)
    except ValueError as e:
        msg = str(e)
        raise UserError("--metric: " + msg.removeprefix("metric: ") if msg.startswith("metric:") else msg) from None
    print(f"plot: {args.metric} over {x}, {y} ({len(summaries)} panel(s)) -> {save(fig, args.out)}")
    return 0
