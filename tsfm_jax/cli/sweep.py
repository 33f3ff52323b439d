"""`tsfm-jax sweep MODEL --design d.json [--design d2.json ...] ...`: load-case sweep in
chunks (resumable with --dir), metrics and status per case; with several --design files a
lambda sweep (every design on every load case)."""

from __future__ import annotations

import argparse

import numpy as np

from ._common import UserError, load_plant
from .simulate import add_common, cases_of, check_common, horizon, law_from_file


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="load-case / lambda sweep with metrics", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common(p)
    p.set_defaults(cases=64)
    p.add_argument("--design", action="append", required=True, dest="designs",
                   help="Design JSON (repeat for a lambda sweep)")
    p.add_argument("--chunk", type=int, default=256, help="cases per chunk (default 256)")
    p.add_argument("--dir", default=None, help="directory for finished chunks (resume)")
    p.add_argument("--shard", action="store_true", help="split chunks over all JAX devices")
    p.add_argument("--out", default="sweep.json", help="output JSON (default sweep.json)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    check_common(args)
    if args.chunk < 1:
        raise UserError(f"--chunk: must be >= 1, got {args.chunk}")
    plant = load_plant(args.model)
    laws = [law_from_file(f, "--design", args.law, args.switch, args.eps) for f in args.designs]
    for f, law in zip(args.designs, laws, strict=True):
        try:
            law.check(plant)
        except ValueError as e:
            raise UserError(f"--design {f}: {e}") from None
    batch = cases_of(plant, args.cases, args.seed)
    if args.cases == 1:
        from ..plants import as_batch

        batch = as_batch(plant, 1)
    from ..design._result import write_json_atomic
    from ..sim import make_config, sweep
    from ..sim.result import STATUS_NAMES, _json_list

    cfg = make_config(horizon(args), n_save=args.n_save, rtol=args.rtol, atol=args.atol)
    results = []
    for i, (f, law) in enumerate(zip(args.designs, laws, strict=True)):
        d = None if args.dir is None else f"{args.dir}/design_{i:03d}"
        r = sweep(batch, law, cfg, chunk=args.chunk, directory=d, shard=args.shard)
        results.append({
            "design": f, "lam": float(np.asarray(law.lam)),
            "metrics": {k: _json_list(v) for k, v in r["metrics"].items()},
            "status": [STATUS_NAMES[int(s)] for s in r["status"]],
            "left_region": _json_list(r["left_region"]),
            "summary": {k: {"mean": float(np.nanmean(v)), "max": float(np.nanmax(v))}
                        for k, v in r["metrics"].items() if np.ndim(v) == 1},
        })
    write_json_atomic(args.out, {"model": args.model, "law": args.law, "cases": args.cases, "seed": args.seed,
                                 "horizon": horizon(args), "designs": results})
    print(f"sweep: {len(laws)} design(s) x {args.cases} case(s) -> {args.out}")
    return 0
