"""`tsfm-jax simulate PLANT --design design.json ...`: closed-loop simulation of a design.

Writes OUT (JSON: the summary, per-case metrics, status, left_region and saturated,
parameter values, the actuator limits) and the trajectories beside it as OUT with suffix
.npz (arrays t "T", x "cases T n", u "cases T m" (the law's command), u_applied (what the
plant received), sigma, z, x_d, h, in_region, at_limit "cases T", status, left_region,
saturated, n_steps "cases", and one array per uncertain parameter). A plant with actuator
limits (`actuator_limits()`) is simulated with its command saturated, unless
--no-saturation. With --cases 1 the plant as given (nominal unless
--param); with more, cases drawn by the plant's sampler (`AbstractPlant.sample`, --seed).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .. import registry
from . import _compile_cache as compile_cache
from ._common import HelpFormatter, UserError, add_plant_args, add_quiet, load_plant, read_json
from ._region import certified_note, certified_starts


def add_common(p: argparse.ArgumentParser) -> None:
    """The arguments simulate and sweep share; the --law, --switch and --mixing choices are
    the registry's names (`tsfm_jax.registry`, read without importing JAX)."""
    add_plant_args(p)
    p.add_argument("--law", choices=registry.names("law"), default=None,
                   help="control law: pdc (eq. (6)), smc (eqs. (22)-(25)), tracking (eqs. (60)-(75)) "
                        "(default: the plant's default_law())")
    p.add_argument("--switch", choices=registry.names("switch"), default="boundary",
                   help="unit-vector switch: exact or boundary layer")
    p.add_argument("--width", type=float, default=1e-2, help="boundary-layer width")
    p.add_argument("--mixing", choices=registry.names("mixing"), default="rule",
                   help="how the sliding-mode law (smc) mixes its rules: rule = eq. (24), the paper's per-rule "
                        "switch; blended = one blended surface")
    p.add_argument("--cases", type=int, default=1,
                   help="number of cases (1: the plant as given; more: drawn by the plant's sampler)")
    p.add_argument("--seed", type=int, default=0, help="seed of the case draw")
    p.add_argument("--horizon", type=float, default=None,
                   help="final time in s (default: the plant's default_horizon())")
    p.add_argument("--n-save", type=int, default=301, help="saved time points")
    p.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance of the ODE solver")
    p.add_argument("--atol", type=float, default=1e-9, help="absolute tolerance of the ODE solver")
    p.add_argument("--no-saturation", dest="saturate", action="store_false",
                   help="do not apply the plant's actuator limits (its actuator_limits()) in the loop; the "
                        "command is still reported against them (saturated, saturated_fraction)")
    add_quiet(p)


def check_common(args) -> None:
    """Argument checks before any JIT (UserError naming the argument)."""
    if args.cases < 1:
        raise UserError(f"--cases: must be >= 1, got {args.cases}")
    if not (np.isfinite(args.width) and args.width > 0):
        raise UserError(f"--width: must be finite and > 0, got {args.width}")
    if args.horizon is not None and not (np.isfinite(args.horizon) and args.horizon > 0):
        raise UserError(f"--horizon: must be finite and > 0, got {args.horizon}")
    if args.n_save < 2:
        raise UserError(f"--n-save: must be >= 2, got {args.n_save}")
    for name in ("rtol", "atol"):
        v = getattr(args, name)
        if not (np.isfinite(v) and v > 0):
            raise UserError(f"--{name}: must be finite and > 0, got {v}")


def law_kind(args, plant) -> str:
    return args.law if args.law is not None else plant.default_law()


def law_from_file(path, arg: str, kind: str, switch: str, width: float, plant=None, mixing: str = "rule"):
    """The law of kind `kind` for the design file `path`, its parts parsed from the command
    line's strings (--switch, --width, --mixing; the defaults are eq. (24)'s law), each
    given to the law only where its `from_design` takes it. A tracking law takes the
    plant's generator."""
    import inspect

    from ..control import law_class, make_law, mixing_named, switch_named

    d = read_json(path, arg)
    if kind == "tracking" and (plant is None or plant.tracking_generator() is None):
        raise UserError(f"--law tracking: the plant {type(plant).__name__} has no tracking_generator()")
    takes = inspect.signature(law_class(kind).from_design).parameters
    parts = {"switch": switch_named(switch, width), "mixing": mixing_named(mixing)}
    try:
        return make_law(kind, d, **{k: v for k, v in parts.items() if k in takes})
    except ValueError as e:
        raise UserError(f"{arg}: {path}: {e}") from None


def cases_of(plant, n: int, seed: int):
    """(plant or batched plant, x0 or None): n == 1 the plant as given, else its sampler."""
    if n == 1:
        return plant, None
    try:
        c = plant.sample(n, seed)
    except ValueError as e:
        raise UserError(f"--cases: {e}") from None
    return c.plant, c.x0


def horizon(args, plant) -> float:
    return args.horizon if args.horizon is not None else float(plant.default_horizon())


def npz_path(out) -> Path:
    """The trajectory file beside a JSON output: OUT with suffix .npz."""
    return Path(out).with_suffix(".npz")


def summary_of(metrics: dict) -> dict:
    """{name: {mean, max}} over the cases of every scalar-per-case metric (NaN-aware; all-NaN
    or infinite values give null / inf)."""
    out = {}
    for k, v in metrics.items():
        a = np.asarray(v, dtype=float)
        if a.ndim != 1:
            continue
        fin = a[np.isfinite(a)]
        out[k] = {"mean": float(np.mean(fin)) if fin.size else None,
                  "max": float(np.max(a[~np.isnan(a)])) if np.any(~np.isnan(a)) else None,
                  "finite_cases": int(fin.size)}
    return out


def limits_info(plant, saturate: bool) -> dict:
    """The "saturation" entry of the output files: the declared actuator limits (lo, hi per
    input, null for none; infinite entries as "inf" / "-inf") and whether the loop applied them."""
    from .._io import jsonable
    from ..plants import checked_actuator_limits

    lims = checked_actuator_limits(plant)
    return {"limits": None if lims is None else {"lo": jsonable(lims[0]), "hi": jsonable(lims[1])},
            "applied": bool(saturate and lims is not None)}


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("simulate", help="closed-loop simulation of a design", description=__doc__,
                              formatter_class=HelpFormatter)
    add_common(p)
    p.add_argument("--design", required=True, help="Design JSON (from `tsfm-jax design`)")
    p.add_argument("--out", default="sim.json", help="output JSON (trajectories: the same name with .npz)")
    compile_cache.add_argument(p)
    p.set_defaults(func=run)
    return p


def _jsonable_metrics(m, cases: int) -> list[dict]:
    from .._io import jsonable

    return [{k: jsonable(np.asarray(v)[i]) for k, v in m.items()} for i in range(cases)]


def run(args) -> int:
    compile_cache.enable(args)  # before anything is compiled (the plant's premise bounds)
    check_common(args)
    plant = load_plant(args.model, args.params)
    kind = law_kind(args, plant)
    law = law_from_file(args.design, "--design", kind, args.switch, args.width, plant, args.mixing)
    try:
        law.check(plant)
    except ValueError as e:
        raise UserError(f"--law {kind} / --design: {e}") from None
    batch, x0 = cases_of(plant, args.cases, args.seed)
    from .._io import jsonable, save_npz_atomic, write_json
    from ..sim import make_config, metrics, simulate

    t1 = horizon(args, plant)
    if not args.quiet:
        print(f"simulate: {args.cases} case(s) of {type(plant).__name__}, law {kind}, horizon {t1:g} s ...")
    cfg = make_config(t1, n_save=args.n_save, rtol=args.rtol, atol=args.atol, saturate=args.saturate)
    res = simulate(batch, law, cfg, x0=x0)
    if res.t.ndim == 1:  # one case: add the case axis
        import jax

        res = jax.tree_util.tree_map(lambda a: a[None], res)
    m = metrics(res, batch)
    params = {p.name: np.broadcast_to(np.asarray(getattr(batch, p.name), dtype=float), (args.cases,))
              for p in plant.parameters()}
    traj = npz_path(args.out)
    arrays = {k: np.asarray(getattr(res, k)) for k in ("x", "u", "u_applied", "sigma", "z", "x_d", "h",
                                                        "in_region", "at_limit", "left_region", "saturated",
                                                        "n_steps")}
    arrays["status"] = np.asarray(res.status_code)  # indices into tsfm_jax.core.STATUS_NAMES
    arrays["t"] = np.asarray(res.t[0])
    arrays.update({f"param_{k}": v for k, v in params.items()})
    save_npz_atomic(traj, arrays)
    out = {
        "model": args.model, "plant": type(plant).__name__, "law": kind, "switch": args.switch,
        "width": args.width, "mixing": args.mixing if kind == "smc" else None,
        "cases": args.cases, "seed": args.seed, "horizon": t1, "n_save": args.n_save,
        "trajectories": traj.name,
        "summary": summary_of(m),
        "metrics": _jsonable_metrics(m, args.cases), "status": res.status_names(),
        "left_region": jsonable(res.left_region),
        "saturation": limits_info(plant, args.saturate),
        "saturated": jsonable(res.saturated), "saturated_cases": int(np.sum(np.asarray(res.saturated))),
        "parameters": {k: jsonable(v) for k, v in params.items()},
    }
    out["inside_certified_set"] = certified_starts(args.design, plant, x0, args.cases)
    write_json(args.out, out)
    n_ok = sum(s == "ok" for s in out["status"])
    n_left = int(np.sum(np.asarray(res.left_region)))
    sat = saturation_note(out["saturation"], out["saturated_cases"])
    print(f"simulate: {args.cases} case(s), {n_ok} ok, {n_left} left the region{sat}"
          f"{certified_note(out['inside_certified_set'])} -> {args.out} (+ {traj})")
    return 0


def saturation_note(info: dict, n_sat) -> str:
    """", k saturated" (or ", k beyond the actuator limits (not applied)"); "" without limits.
    n_sat: the number of saturated cases (or a list of them, one per design)."""
    if info["limits"] is None:
        return ""
    return f", {n_sat} saturated" if info["applied"] else f", {n_sat} beyond the actuator limits (not applied)"
