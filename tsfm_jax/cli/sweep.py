"""`tsfm-jax sweep PLANT --design d.json [--design d2.json ...] ...`: case sweep in chunks
(resumable with --dir), metrics and status per case; with several --design files a lambda
sweep (every design on every case). Cases are drawn by the plant's sampler
(`AbstractPlant.sample`, --seed).

Writes OUT (JSON: per design the summary {metric: mean, max}, status counts, the number
of saturated cases and the per-case metrics) and beside it OUT with suffix .npz: per
design i the per-case arrays `d{i}_<metric>`, `d{i}_status`, `d{i}_left_region`,
`d{i}_saturated`, and one `param_<name>` array per uncertain parameter. A plant with
actuator limits is simulated with its command saturated, unless --no-saturation. (A sweep streams metrics chunk by chunk and keeps no trajectories;
use `simulate` for trajectories.)
"""

from __future__ import annotations

import argparse

import numpy as np

from ._common import HelpFormatter, UserError, load_plant
from ._region import certified_starts
from .simulate import (
    add_common,
    cases_of,
    check_common,
    horizon,
    law_from_file,
    law_kind,
    limits_info,
    npz_path,
    saturation_note,
    summary_of,
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="case / lambda sweep with metrics", description=__doc__,
                              formatter_class=HelpFormatter)
    add_common(p)
    p.set_defaults(cases=64)
    for a in p._actions:
        if a.dest == "cases":
            a.help = "number of cases drawn by the plant's sampler (1: the plant as given)"
    p.add_argument("--design", action="append", required=True, dest="designs",
                   help="Design JSON (repeat for a lambda sweep)")
    p.add_argument("--chunk", type=int, default=256, help="cases per chunk")
    p.add_argument("--dir", default=None, help="directory for finished chunks, to resume (default: none)")
    p.add_argument("--shard", action="store_true", help="split chunks over all JAX devices")
    p.add_argument("--out", default="sweep.json", help="output JSON (per-case arrays: the same name with .npz)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    check_common(args)
    if args.chunk < 1:
        raise UserError(f"--chunk: must be >= 1, got {args.chunk}")
    plant = load_plant(args.model, args.params)
    kind = law_kind(args, plant)
    laws = [law_from_file(f, "--design", kind, args.switch, args.width, plant, args.mixing) for f in args.designs]
    for f, law in zip(args.designs, laws, strict=True):
        try:
            law.check(plant)
        except ValueError as e:
            raise UserError(f"--design {f}: {e}") from None
    batch, x0 = cases_of(plant, args.cases, args.seed)
    from ..plants import as_batch

    if args.cases == 1:
        batch = as_batch(plant, 1)
    from .._io import jsonable, save_npz_atomic, write_json
    from ..core.result import STATUS_NAMES
    from ..sim import make_config, sweep

    t1 = horizon(args, plant)
    cfg = make_config(t1, n_save=args.n_save, rtol=args.rtol, atol=args.atol, saturate=args.saturate)
    saturation = limits_info(plant, args.saturate)
    results, arrays = [], {}
    for p in plant.parameters():
        arrays[f"param_{p.name}"] = np.broadcast_to(np.asarray(getattr(batch, p.name), dtype=float), (args.cases,))
    for i, (f, law) in enumerate(zip(args.designs, laws, strict=True)):
        d = None if args.dir is None else f"{args.dir}/design_{i:03d}"
        r = sweep(batch, law, cfg, x0=x0, chunk=args.chunk, directory=d, shard=args.shard,
                  progress=not args.quiet)
        status = [STATUS_NAMES[int(s)] for s in r.status]
        results.append({
            "design": f, "lam": float(np.asarray(law.lam)),
            "summary": summary_of(r.metrics),
            "status_counts": {s: status.count(s) for s in STATUS_NAMES if s in status},
            "left_region_cases": int(np.sum(r.left_region)),
            "saturated_cases": int(np.sum(r.saturated)),
            "metrics": {k: jsonable(v) for k, v in r.metrics.items()},
            "status": status,
            "left_region": jsonable(r.left_region),
            "saturated": jsonable(r.saturated),
            "inside_certified_set": certified_starts(f, plant, x0, args.cases),
        })
        arrays.update({f"d{i}_{k}": np.asarray(v) for k, v in r.metrics.items()})
        arrays[f"d{i}_status"] = np.asarray(r.status)
        arrays[f"d{i}_left_region"] = np.asarray(r.left_region)
        arrays[f"d{i}_saturated"] = np.asarray(r.saturated)
    traj = npz_path(args.out)
    save_npz_atomic(traj, arrays)
    write_json(args.out, {"model": args.model, "plant": type(plant).__name__, "law": kind,
                                 "cases": args.cases, "seed": args.seed, "horizon": t1, "arrays": traj.name,
                                 "saturation": saturation, "designs": results})
    counts = [r["saturated_cases"] for r in results]
    sat = saturation_note(saturation, counts[0] if len(counts) == 1 else counts)
    print(f"sweep: {len(laws)} design(s) x {args.cases} case(s){sat} -> {args.out} (+ {traj})")
    return 0
