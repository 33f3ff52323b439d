"""Benchmark of the design layer (Algorithm 1 steps 1-8) -> results/benchmarks/design.json.

Example 2 (half-car, 8 rules, lam = -30, objective gamma_ride + gamma_constraint; see
tsfm_jax/cli/design.py for why this is the default specification) with each solver:
seconds (cvxpy compilation included), status, verified, gamma; Clarabel settings
variants on the compiled problem; a lam sweep on one compiled problem; and the
Example 1 gammas next to the paper's. Run: python experiments/benchmarks/design.py
[--quick] (quick: SCS capped at 60 s, 4 sweep values).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from tsfm_jax.design import DesignError, DesignProblem, design
from tsfm_jax.design._result import write_json_atomic
from tsfm_jax.plants import HalfCar, MassSpring

LAM2 = -30.0
SPEC2 = (["ride", "constraint"], {})
SWEEP = [-30.0, -20.0, -15.0, -10.0, -7.0, -5.0, -3.0, -2.0]


def _run(model, lam, channels, bounds, solver, problem=None, **opts):
    t0 = time.perf_counter()
    try:
        d = design(model, lam, channels, bounds, solver=solver, problem=problem, with_sliding_lmi=False,
                   n_random=16, **opts)
    except DesignError as e:
        return {"seconds": time.perf_counter() - t0, "status": e.status, "verified": False,
                "error": str(e)[:300]}
    return {"seconds": time.perf_counter() - t0, "status": d.status, "verified": d.verified,
            "gamma": d.gamma, "true_worst": {c: max(v["worst_pair"], v["worst_blend"])
                                             for c, v in d.checks["h2"].items()},
            "breakdown": d.seconds, "iterations": d.spec["iterations"]}


def _size(prob: DesignProblem) -> dict:
    p = prob.problem
    return {"n_psd_blocks": prob.n_psd, "n_scalar_variables": int(sum(v.size for v in p.variables())),
            "n_constraints": len(p.constraints),
            "psd_block_sizes": sorted({int(c.args[0].shape[0]) for c in p.constraints
                                       if c.__class__.__name__ == "PSD"})}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/benchmarks/design.json")
    args = ap.parse_args(argv)
    out = {"machine": {"platform": platform.platform(), "processor": platform.processor()},
           "example2": {"lam": LAM2, "objective": SPEC2[0], "bounds": SPEC2[1]}}
    hc = HalfCar().ts_model()

    # passive reference (u = 0)
    from tsfm_jax.design import as_system
    from tsfm_jax.design.certify import h2_checks
    pas = h2_checks(as_system(hc), np.zeros((hc.r, hc.m, hc.n)), {"ride": 1.0, "constraint": 1.0}, 0)
    out["example2"]["passive_h2sq"] = {c: v["worst_pair"] for c, v in pas.items()}

    solvers = {}
    probs = {}
    for solver, opts in (("clarabel", {}), ("scs", {"time_limit_secs": 60.0 if args.quick else 300.0})):
        tb = time.perf_counter()
        prob = DesignProblem(hc, SPEC2[0], SPEC2[1])
        build = time.perf_counter() - tb
        r = _run(hc, LAM2, *SPEC2, solver, problem=prob, **opts)
        r["seconds"] += build
        r["build_seconds"] = build
        r["options"] = opts
        solvers[solver] = r
        probs[solver] = prob
        print(f"example 2 {solver:9s} {r['seconds']:8.2f} s  {r['status']:20s} verified={r['verified']} "
              f"gamma={r.get('gamma')}")
    out["example2"]["solvers"] = solvers
    out["example2"]["size"] = _size(probs["clarabel"])
    ok = {s: r["seconds"] for s, r in solvers.items() if r["verified"]}
    out["example2"]["default_solver"] = min(ok, key=ok.get) if ok else None

    # Clarabel settings on the compiled problem (solve only: no recompilation)
    variants = {"default": {}, "tol_1e-7": {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7},
                "merge_parent_child": {"chordal_decomposition_merge_method": "parent_child"}}
    if args.quick:
        variants.pop("merge_parent_child")
    out["example2"]["clarabel_variants"] = {}
    for name, o in variants.items():
        r = _run(hc, LAM2, *SPEC2, "clarabel", problem=probs["clarabel"], **o)
        out["example2"]["clarabel_variants"][name] = {"options": o, **r}
        print(f"clarabel {name:20s} {r['seconds']:8.2f} s  {r['status']} verified={r['verified']}")

    # lam sweep on the compiled Clarabel problem
    lams = SWEEP[:4] if args.quick else SWEEP
    sweep = []
    t0 = time.perf_counter()
    for lam in lams:
        r = _run(hc, lam, *SPEC2, "clarabel", problem=probs["clarabel"])
        sweep.append({"lam": lam, **r})
        print(f"sweep lam={lam:6.1f} {r['seconds']:7.2f} s verified={r['verified']} gamma={r.get('gamma')}")
    out["example2"]["lam_sweep"] = sweep
    out["example2"]["lam_sweep_seconds_per_value"] = (time.perf_counter() - t0) / len(lams)
    out["example2"]["lam_sweep_compiles"] = probs["clarabel"].compiles

    # Example 1 next to the paper
    ms = MassSpring()
    ex1 = {}
    for key, ch, b, paper in (("z", "z", {}, 13.4741), ("z1|z2<=2.5891", "z1", {"z2": 2.5891}, 2.7982)):
        r = _run(ms, -10.0, ch, b, "clarabel")
        r["paper"] = paper
        ex1[key] = r
        print(f"example 1 {key:14s} gamma={r.get('gamma')} verified={r['verified']} (paper {paper})")
    out["example1"] = {"lam": -10.0, "designs": ex1}
    write_json_atomic(args.out, out)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
