"""`tsfm-jax export DESIGN [PLANT] --to npz|mat|csv|python-control [--out PATH]`: a design
file's numbers for other tools (tsfm_jax.synthesis.export_design).

DESIGN is a design.json (or a refined.json). Always written: lam, K (u = sum_j h_j K_j x)
and S. With PLANT (the plant or model file the design was made for): the rule matrices A,
B1, B2, C, D and the channels' rows and columns; with a plant, also the premise names and
bounds and the vertex table `rules` that give the memberships h(x), and reference states
check_x with their premises check_z, memberships check_h and commands check_u, to test a
re-implementation against (docs/recipes.md#export-a-design).

Formats: npz (numpy.load); mat (scipy.io.savemat: 3-D arrays with the rule index last, so
K(:,:,j) is rule j in MATLAB); csv (a folder, one file per array, 3-D arrays as stacked row
blocks); python-control (a Python file holding the data, with `memberships(z)`, `pdc(x, z)`
in NumPy and `closed_loops(channel)`, the control.ss objects of every rule pair; needs PLANT).
"""

from __future__ import annotations

import argparse

from ._common import HelpFormatter, UserError, load_model, plant_help

FORMATS = ("npz", "mat", "csv", "python-control")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("export", help="a design's K, S, lambda, rule matrices and memberships for MATLAB, "
                              "CSV or python-control", description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("design", metavar="DESIGN", help="design.json or refined.json")
    p.add_argument("model", metavar="PLANT", nargs="?", default=None,
                   help=plant_help() + "; or a model JSON file (rule matrices, no memberships) (default: none, "
                        "the gains only)")
    p.add_argument("--param", action="append", dest="params", metavar="NAME=VALUE", default=None,
                   help="override a plant parameter, as for design (repeatable) (default: none)")
    p.add_argument("--to", choices=FORMATS, required=True, help="the format")
    p.add_argument("--out", default=None, help="output file (a folder for csv) (default: beside DESIGN: "
                   "DESIGN.npz, DESIGN.mat, DESIGN_csv/, DESIGN_control.py)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from ..synthesis import Design
    from ..synthesis.export import default_path, export_design

    if not Path(args.design).is_file():
        raise UserError(f"DESIGN: file {args.design!r} does not exist")
    if args.model is None and args.params:
        raise UserError("--param: give the PLANT it applies to")
    if args.model is None and args.to == "python-control":
        raise UserError("PLANT: --to python-control builds the rule closed loops; give the plant or model file "
                        "the design was made for")
    try:
        d = Design.from_json(args.design)
    except ValueError as e:
        raise UserError(f"DESIGN: {e}") from None
    model = None
    if args.model is not None:
        plant, ts = load_model(args.model, args.params)
        model = plant if plant is not None else ts
    out = args.out if args.out is not None else default_path(args.design, args.to)
    try:
        files = export_design(d, out, to=args.to, model=model)
    except ValueError as e:
        raise UserError(f"PLANT: {e}" if str(e).startswith("design:") else str(e)) from None
    where = out if args.to == "csv" else files[0]
    print(f"export: {args.to} -> {where}" + (f" ({len(files)} files)" if args.to == "csv" else ""))
    return 0
