"""`tsfm-jax simulate MODEL --design design.json ...`: closed-loop simulation of a design.

Writes JSON with t "T", x (cases, T, n), u (cases, T, m), metrics (per case), status (per
case) and left_region (per case). With --cases 1 the nominal parameters; with more, load
cases drawn uniformly from the plant's parameter boxes (--seed).
"""

from __future__ import annotations

import argparse

import numpy as np

from ._common import UserError, load_plant, read_json

LAWS = ("pdc", "smc", "tracking")


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", metavar="MODEL", help="mass-spring | half-car")
    p.add_argument("--law", choices=LAWS, default="smc", help="control law (default smc)")
    p.add_argument("--switch", choices=("exact", "boundary"), default="boundary",
                   help="unit-vector switch: exact or boundary layer (default)")
    p.add_argument("--eps", type=float, default=1e-2, help="boundary-layer width (default 1e-2)")
    p.add_argument("--cases", type=int, default=1, help="number of load cases (1: nominal)")
    p.add_argument("--seed", type=int, default=0, help="seed of the load-case draw")
    p.add_argument("--horizon", type=float, default=None,
                   help="final time in s (default: 3 for half-car, 10 for mass-spring)")
    p.add_argument("--n-save", type=int, default=301, help="saved time points (default 301)")
    p.add_argument("--rtol", type=float, default=1e-6)
    p.add_argument("--atol", type=float, default=1e-9)


def check_common(args) -> None:
    """Argument checks before any JIT (UserError naming the argument)."""
    if args.cases < 1:
        raise UserError(f"--cases: must be >= 1, got {args.cases}")
    if not (np.isfinite(args.eps) and args.eps > 0):
        raise UserError(f"--eps: must be finite and > 0, got {args.eps}")
    if args.horizon is not None and not (np.isfinite(args.horizon) and args.horizon > 0):
        raise UserError(f"--horizon: must be finite and > 0, got {args.horizon}")
    if args.n_save < 2:
        raise UserError(f"--n-save: must be >= 2, got {args.n_save}")
    for name in ("rtol", "atol"):
        v = getattr(args, name)
        if not (np.isfinite(v) and v > 0):
            raise UserError(f"--{name}: must be finite and > 0, got {v}")


def law_from_file(path, arg: str, kind: str, switch: str, eps: float):
    from ..control import make_law

    d = read_json(path, arg)
    try:
        return make_law(kind, d, switch=switch, eps=eps, form="rule")  # eq. (24), the paper's law
    except ValueError as e:
        raise UserError(f"{arg}: {path}: {e}") from None


def cases_of(plant, n: int, seed: int):
    from ..sim import sample_load_cases

    if n == 1:
        return plant
    try:
        return sample_load_cases(plant, n, seed=seed)
    except ValueError as e:
        raise UserError(f"--cases: {e}") from None


def horizon(args) -> float:
    return args.horizon if args.horizon is not None else (10.0 if args.model == "mass-spring" else 3.0)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("simulate", help="closed-loop simulation of a design", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common(p)
    p.add_argument("--design", required=True, help="Design JSON (from `tsfm-jax design`)")
    p.add_argument("--out", default="sim.json", help="output JSON (default sim.json)")
    p.set_defaults(func=run)
    return p


def _jsonable_metrics(m, cases: int) -> list[dict]:
    from ..sim.result import _json_list

    return [{k: _json_list(np.asarray(v)[i]) for k, v in m.items()} for i in range(cases)]


def run(args) -> int:
    check_common(args)
    plant = load_plant(args.model)
    law = law_from_file(args.design, "--design", args.law, args.switch, args.eps)
    try:
        law.check(plant)
    except ValueError as e:
        raise UserError(f"--law {args.law} / --design: {e}") from None
    batch = cases_of(plant, args.cases, args.seed)
    from ..design._result import write_json_atomic
    from ..sim import metrics, simulate
    from ..sim.result import _json_list

    res = simulate(batch, law, t1=horizon(args), n_save=args.n_save, rtol=args.rtol, atol=args.atol)
    if res.t.ndim == 1:  # one case: add the case axis
        import jax

        res = jax.tree_util.tree_map(lambda a: a[None], res)
    m = metrics(res, batch)
    out = {
        "model": args.model, "law": args.law, "switch": args.switch, "eps": args.eps,
        "cases": args.cases, "seed": args.seed,
        "t": _json_list(res.t[0]), "x": _json_list(res.x), "u": _json_list(res.u),
        "metrics": _jsonable_metrics(m, args.cases), "status": res.status_names(),
        "left_region": _json_list(res.left_region),
    }
    if hasattr(batch, "ms"):
        out["load_cases"] = {k: _json_list(np.broadcast_to(np.asarray(getattr(batch, k)), (args.cases,)))
                             for k in ("ms", "muf", "mur")}
    write_json_atomic(args.out, out)
    n_ok = sum(s == "ok" for s in out["status"])
    print(f"simulate: {args.cases} case(s), {n_ok} ok -> {args.out}")
    return 0
