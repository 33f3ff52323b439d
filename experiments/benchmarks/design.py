"""Benchmark of the design layer (Algorithm 1 steps 1-8) -> results/benchmarks/design.json.

1. Example 2 (half-car, 8 rules, lam = -30, objective gamma_ride + gamma_constraint; the
   CLI's default specification) with each solver: seconds from the model to a certified
   `Design` (cvxpy build and compilation included), status, verified, gamma, iterations;
   solvers interleaved and repeated (`--repeats`), medians and the ratio to Clarabel
   reported, since the machine may be shared.
2. Clarabel settings on the compiled problem (direct solver faer / qdldl, chordal
   decomposition off, no equilibration), solve only.
3. A lam sweep on ONE compiled problem (DPP: the cost per value is the solver's).
4. Scaling in the number of rules: models of the half-car's size (n = 8, m = 2) with 4, 8,
   16 and 32 rules (premises 1/ms, 1/muf, then 1/mur, front damping csf, rear damping csr,
   each a sector of two vertices; deterministic), per solver, with status and verified;
   the growth factor t(r) / t(8).
5. Example 1 gammas next to the paper's.
6. Auto() (the default solver): which solver it chose and whether it fell back, on every
   design above (`solver_used`, `fell_back`, `note` of each run), plus the small models
   it decides on: the inverted pendulum (its design_spec, lam = -4) and Example 1's
   cheap-control lambda sweep (objective z alone, lam = -10, -5, -2) per solver, where
   ipm's points at -5 and -2 fail Lemma 3's multiplicity clause; and the sliding-surface
   (eq. (58)) and fixed-gain analysis (certify_gains) SDPs on Example 2's gains per solver.

7. The headline rows (`headline`): Example 2's verified design as
   `tsfm-jax design half-car` makes it (the plant's `design_spec()`, lam = -30: eq. (58)
   surfaces, 32 blended memberships), in one process, model to certified `Design`, with
   `auto` and with Clarabel interleaved (target: auto <= 2 s on an idle machine); and auto
   on `rules_model(8)` against `rules_model(16)` with the same specification (target:
   16 rules at most 4 x 8 rules). The process's CPU seconds are recorded beside each wall
   time (less sensitive to a shared machine's load), and `os.getloadavg()` before and after.
   Every timed design builds its SDP anew (`design`'s cache of compiled problems is off in
   this script, `DESIGN_CACHE_SIZE = 0`); the `*_again` rows are a second `design` of the
   same model and specification with the cache on (what a re-run notebook cell gets).

8. The profile (`--profile` only, written to docs/benchmarks/ipm_profile.json): where the
   time of item 7's designs goes, measured back to back in one process so that ratios
   survive a loaded machine: each design with `lmi.dilated_expr` and with its nine-block
   reference form (`lmi._dilated_expr_bmat`, same conic data), interleaved, and the SDP's
   build and cvxpy compilation alone per form (CPU clock, interleaved); the IPM's own
   time split by function (cProfile, CPU clock) on Example 2's and the 16-rule model's
   conic data; the wall and CPU seconds of the `tsfm-jax design inverted-pendulum`
   command; `os.getloadavg()` throughout.

Run: python experiments/benchmarks/design.py [--quick] [--headline] [--profile] [--solvers auto ipm clarabel scs]
(--headline: item 7 only, merged into the --out file when it exists; --profile: item 8 only.)
(quick: one repeat, no SCS, Clarabel settings reduced to the default, scaling up to 8
rules for Clarabel and 16 for ipm and auto, 4 sweep values; full: Clarabel up to 16 rules
(32 would take tens of minutes), ipm and auto up to 32).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from tsfm_jax._io import write_json
from tsfm_jax.fuzzy import TSModel
from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring
from tsfm_jax.plants.half_car import CHANNELS
from tsfm_jax.synthesis import (
    IPM,
    Auto,
    DesignError,
    DesignProblem,
    FailedDesign,
    Specification,
    algorithm,
    design,
    design_sweep,
)
from tsfm_jax.synthesis.certify import certify_gains
from tsfm_jax.synthesis.sliding import sliding_lmi
from tsfm_jax.synthesis.solver import from_name

LAM2 = -30.0
SPEC2 = (["ride", "constraint"], {})
SWEEP = [-30.0, -20.0, -15.0, -10.0, -7.0, -5.0, -3.0, -2.0]
algorithm.DESIGN_CACHE_SIZE = 0  # every timed design builds its SDP (item 7's `*_again` rows aside)


def _spec(channels, bounds, n_random=16) -> Specification:
    """The benchmark's specification: no eq. (58) surfaces, `n_random` blended memberships."""
    return Specification(objective=tuple(channels), bounds=dict(bounds), lmi_surfaces=False, blend_samples=n_random)


def _run(model, lam, channels, bounds, solver, problem=None, **opts):
    """`design` with the solver named `solver` (as on the command line) and options `opts`;
    with `problem`: one lam re-solved on that compiled DesignProblem (`design_sweep`)."""
    t0 = time.perf_counter()
    spec, sv = _spec(channels, bounds), from_name(solver).with_options(**opts)
    try:
        d = design(model, lam, spec, solver=sv) if problem is None else \
            design_sweep(model, [lam], spec, solver=sv, problem=problem, progress=False)[0]
    except DesignError as e:
        d = FailedDesign(lam=lam, error=str(e), status=e.status)
    if isinstance(d, FailedDesign):
        return {"seconds": time.perf_counter() - t0, "status": d.status, "verified": False,
                "error": d.error[:300]}
    out = d.certificate.solver
    return {"seconds": time.perf_counter() - t0, "status": d.status, "verified": bool(d.verified),
            "solver_used": d.solver_name, "fell_back": out.fell_back, "note": out.note,
            "reasons": list(d.reasons), "gamma": dict(d.gamma), "true_worst": {c: max(ch.worst_blend, ch.worst_blend if ch.worst_pair is None
                                                                         else ch.worst_pair)
                                                   for c, ch in d.certificate.channels.items()},
            "breakdown": dict(d.seconds), "iterations": d.spec.extra.get("iterations")}


def _fresh(model, solver, channels=SPEC2[0], bounds=SPEC2[1], lam=LAM2, **opts):
    """Model -> certified design on a NEW problem (build + compile + solve + certify)."""
    tb = time.perf_counter()
    prob = DesignProblem(model, _spec(channels, bounds))
    build = time.perf_counter() - tb
    r = _run(model, lam, channels, bounds, solver, problem=prob, **opts)
    r["seconds"] += build
    r["build_seconds"] = build
    return r, prob


def _size(prob: DesignProblem) -> dict:
    p = prob.problem
    return {"n_psd_blocks": prob.n_psd, "n_scalar_variables": int(sum(v.size for v in p.variables())),
            "psd_cone_dimension": prob.conic_dimension, "auto_solver": Auto().choose(prob.conic_dimension).name,
            "n_constraints": len(p.constraints),
            "psd_block_sizes": sorted({int(c.args[0].shape[0]) for c in p.constraints
                                       if c.__class__.__name__ == "PSD"})}


def rules_model(r: int) -> TSModel:
    """A T-S model of the half-car's size (n = 8, m = 2) with r in {4, 8, 16, 32} rules.

    The premises are 1/ms, 1/muf (4 rules), + 1/mur (8 rules: Example 2's model, rules in
    vertex order), + front damping csf in [0.8, 1.2] x nominal (16), + rear damping csr
    (32); every rule is a vertex of the premise box (A, B1, ... from `HalfCar._matrices`
    at that vertex), so each model is an exact sector model of a richer plant."""
    if r not in (4, 8, 16, 32):
        raise ValueError(f"r: expected 4, 8, 16 or 32, got {r}")
    hc = HalfCar()
    box = {p.name: p.box for p in hc.parameters()}
    inv = [(1.0 / hi, 1.0 / lo) for lo, hi in (box["ms"], box["muf"], box["mur"])]
    nom_mur = 2.0 / (box["mur"][0] + box["mur"][1])
    damp = [(0.8 * float(hc.csf), 1.2 * float(hc.csf)), (0.8 * float(hc.csr), 1.2 * float(hc.csr))]
    n_prem = {4: 2, 8: 3, 16: 4, 32: 5}[r]
    mats = []
    for v in itertools.product((0, 1), repeat=n_prem):
        ims, imuf = inv[0][v[0]], inv[1][v[1]]
        imur = inv[2][v[2]] if n_prem >= 3 else nom_mur
        csf = damp[0][v[3]] if n_prem >= 4 else float(hc.csf)
        csr = damp[1][v[4]] if n_prem >= 5 else float(hc.csr)
        p = HalfCar(csf=csf, csr=csr)
        mats.append([np.asarray(m) for m in p._matrices(ims, imuf, imur)])
    A, B1, B2, C, D = (np.stack(ms) for ms in zip(*mats, strict=True))
    return TSModel(A=A, B1=B1, B2=B2, C=C, D=D, channels=CHANNELS)


def _timed_design(model, solver: str, again: bool = False) -> dict:
    """Item 7: `design` of `model` at LAM2 with HalfCar's design_spec() and the solver named
    `solver`: wall and CPU seconds, and what the certificate says. again: the second of two
    designs with `design`'s cache of compiled problems on (the first untimed)."""
    spec = HalfCar().design_spec()
    if again:
        algorithm.DESIGN_CACHE_SIZE = 1
        try:
            design(model, LAM2, spec, solver=from_name(solver), progress=False)
            return _timed_design(model, solver)
        finally:
            algorithm.DESIGN_CACHE_SIZE = 0
            algorithm.clear_design_cache()
    t0, c0 = time.perf_counter(), time.process_time()
    d = design(model, LAM2, spec, solver=from_name(solver), progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"seconds": wall, "cpu_seconds": cpu, "verified": bool(d.verified), "solver_used": d.solver_name,
            "gamma": dict(d.gamma), "iterations": d.certificate.solver.iterations, "breakdown": dict(d.seconds)}


def headline(reps: int) -> dict:
    """Item 7 (module docstring): Example 2 auto vs Clarabel, auto on 8 vs 16 rules, every
    run interleaved and listed, medians."""
    hc = HalfCar().ts_model()
    models = {"example2": hc, "rules8": rules_model(8), "rules16": rules_model(16)}
    plan = [("example2", "auto"), ("example2", "clarabel"), ("rules8", "auto"), ("rules16", "auto"),
            ("example2", "auto_again"), ("rules8", "auto_again"), ("rules16", "auto_again")]
    _timed_design(rules_model(4), "auto")  # warm-up (untimed): first-call costs fall on no one
    _timed_design(rules_model(4), "clarabel")
    runs = {f"{m}:{s}": [] for m, s in plan}
    load0 = os.getloadavg()
    for _ in range(reps):
        for m, s in plan:
            r = _timed_design(models[m], s.removesuffix("_again"), again=s.endswith("_again"))
            runs[f"{m}:{s}"].append(r)
            print(f"headline {m:9s} {s:9s} {r['seconds']:7.2f} s wall {r['cpu_seconds']:7.2f} s CPU "
                  f"verified={r['verified']} used={r['solver_used']} gamma={r['gamma']}", flush=True)
    med = {k: {"median_seconds": statistics.median(r["seconds"] for r in v),
               "median_cpu_seconds": statistics.median(r["cpu_seconds"] for r in v),
               "verified": all(r["verified"] for r in v), "runs": v} for k, v in runs.items()}
    a, c = med["example2:auto"], med["example2:clarabel"]
    return {"repeats": reps, "loadavg_before": load0, "loadavg_after": os.getloadavg(),
            "goal": {"example2_auto_idle_seconds": 2.0, "rules16_over_rules8": 4.0},
            "example2_auto": a, "example2_clarabel": c,
            "example2_auto_over_clarabel": a["median_seconds"] / c["median_seconds"],
            "rules8_auto": med["rules8:auto"], "rules16_auto": med["rules16:auto"],
            "rules16_over_rules8": med["rules16:auto"]["median_seconds"] / med["rules8:auto"]["median_seconds"],
            "rules16_over_rules8_cpu": (med["rules16:auto"]["median_cpu_seconds"]
                                        / med["rules8:auto"]["median_cpu_seconds"]),
            "example2_auto_again": med["example2:auto_again"], "rules8_auto_again": med["rules8:auto_again"],
            "rules16_auto_again": med["rules16:auto_again"],
            "rules16_over_rules8_again": (med["rules16:auto_again"]["median_seconds"]
                                          / med["rules8:auto_again"]["median_seconds"])}


_IPM_PARTS = {"_schur": "schur_complement", "__init__": "nt_scaling", "_max_step": "step_length",
              "_kkt": "kkt_factor", "refine": "kkt_solves", "_direction": "directions"}


def _ipm_split(model) -> dict:
    """Item 8: `solve_lmi` on the conic data of `model`'s design (design_spec, LAM2),
    under cProfile with the CPU clock: cumulative CPU seconds of the IPM's parts."""
    import cProfile
    import pstats

    from tsfm_jax.synthesis import _ipm

    seen = []
    orig = _ipm.solve_lmi

    def spy(*a, **k):
        seen.append((a, k))
        return orig(*a, **k)

    _ipm.solve_lmi = spy
    try:
        design(model, LAM2, HalfCar().design_spec(), solver=from_name("ipm"), progress=False)
    finally:
        _ipm.solve_lmi = orig
    a, k = max(seen, key=lambda ak: len(ak[0][6]))  # the design SDP (the most PSD blocks), not eq. (58)'s
    pr = cProfile.Profile(timer=time.process_time)
    with _ipm.blas_threads(1):
        pr.enable()
        out = _ipm.solve_lmi(*a, **k)
        pr.disable()
    st = pstats.Stats(pr).stats
    total = next(v[3] for f, v in st.items() if f[2] == "solve_lmi")
    parts = {name: 0.0 for name in _IPM_PARTS.values()}
    for (file, _, fn), v in st.items():
        if file.endswith("_ipm.py") and fn in _IPM_PARTS:
            parts[_IPM_PARTS[fn]] += v[3]
    return {"cpu_seconds_profiled": total, "iterations": out["iterations"], "status": out["status"],
            "n_scalar_variables": int(a[3].shape[1]), "psd_blocks": len(a[6]),
            "cumulative_cpu_seconds": parts, "fractions": {k2: v / total for k2, v in parts.items()}}


def profile(reps: int) -> dict:
    """Item 8 (module docstring)."""
    import resource
    import subprocess
    import sys
    import tempfile

    from tsfm_jax.synthesis import lmi

    forms = {"compact": lmi.dilated_expr, "bmat_reference": lmi._dilated_expr_bmat}
    models = {"example2": HalfCar(), "rules8": rules_model(8), "rules16": rules_model(16)}
    _timed_design(rules_model(4), "auto")  # warm-up (untimed)
    out = {"loadavg_before": os.getloadavg(), "designs": {}}
    try:
        for _ in range(reps):
            for m, model in models.items():
                for f, fn in forms.items():
                    lmi.dilated_expr = fn
                    r = _timed_design(model, "auto")
                    out["designs"].setdefault(f"{m}:{f}", []).append(r)
                    print(f"profile {m:9s} {f:15s} {r['seconds']:7.2f} s wall {r['cpu_seconds']:7.2f} s CPU "
                          f"compile {r['breakdown'].get('compile', 0.0):6.2f} s verified={r['verified']} "
                          f"gamma={r['gamma']}", flush=True)
    finally:
        lmi.dilated_expr = forms["compact"]
    med = lambda k, key: statistics.median(r[key] for r in out["designs"][k])  # noqa: E731
    medc = lambda k: statistics.median(r["breakdown"].get("compile", 0.0) for r in out["designs"][k])  # noqa: E731
    out["ratios"] = {f: {"rules16_over_rules8_wall": med(f"rules16:{f}", "seconds") / med(f"rules8:{f}", "seconds"),
                         "rules16_over_rules8_cpu": (med(f"rules16:{f}", "cpu_seconds")
                                                     / med(f"rules8:{f}", "cpu_seconds")),
                         "compile_rules16_over_rules8": medc(f"rules16:{f}") / medc(f"rules8:{f}")}
                     for f in forms}
    out["compact_over_reference"] = {m: {"cpu": med(f"{m}:compact", "cpu_seconds") / med(f"{m}:bmat_reference",
                                                                                          "cpu_seconds"),
                                         "compile_wall": medc(f"{m}:compact") / medc(f"{m}:bmat_reference")}
                                     for m in models}
    # the SDP's build and cvxpy compilation alone (CPU clock), per form, interleaved
    comp = {}
    try:
        for _ in range(max(2, reps)):
            for m, model in models.items():
                for f, fn in forms.items():
                    lmi.dilated_expr = fn
                    c0 = time.process_time()
                    prob = DesignProblem(model, HalfCar().design_spec())
                    c1 = time.process_time()
                    prob.set_lam(LAM2)
                    prob.problem.get_problem_data(from_name("ipm").cvxpy_solver)
                    c2 = time.process_time()
                    comp.setdefault(f"{m}:{f}", []).append({"build_cpu": c1 - c0, "compile_cpu": c2 - c1})
                    print(f"compile {m:9s} {f:15s} build {c1 - c0:6.2f} s CPU, compile {c2 - c1:6.2f} s CPU", flush=True)
    finally:
        lmi.dilated_expr = forms["compact"]
    mc = {k: {q: statistics.median(r[q] for r in v) for q in ("build_cpu", "compile_cpu")} for k, v in comp.items()}
    out["compile_cpu"] = {"runs": comp, "medians": mc,
                          "compact_over_reference": {m: mc[f"{m}:compact"]["compile_cpu"]
                                                     / mc[f"{m}:bmat_reference"]["compile_cpu"] for m in models},
                          "rules16_over_rules8": {f: mc[f"rules16:{f}"]["compile_cpu"] / mc[f"rules8:{f}"]["compile_cpu"]
                                                  for f in forms}}
    out["ipm_split"] = {m: _ipm_split(models[m]) for m in ("example2", "rules16")}
    for m, v in out["ipm_split"].items():
        print(f"ipm split {m}: {v['cpu_seconds_profiled']:.2f} s CPU (profiled), {v['iterations']} iterations, "
              + ", ".join(f"{k} {x:.0%}" for k, x in v["fractions"].items()), flush=True)
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    tmp = tempfile.mkdtemp()
    cp_ = subprocess.run([os.path.join(os.path.dirname(sys.executable), "tsfm-jax"), "design", "inverted-pendulum",
                          "--out", os.path.join(tmp, "design.json")], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    out["pendulum_command"] = {"argv": "tsfm-jax design inverted-pendulum", "returncode": cp_.returncode,
                               "wall_seconds": wall,
                               "cpu_seconds": (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)}
    print(f"pendulum command: {wall:.2f} s wall, {out['pendulum_command']['cpu_seconds']:.2f} s CPU, "
          f"rc {cp_.returncode}", flush=True)
    out["loadavg_after"] = os.getloadavg()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None, help="interleaved repeats (default 3, quick 1)")
    ap.add_argument("--solvers", nargs="+", default=None,
                    help="Example 2 solvers (default: auto ipm clarabel scs; quick: auto ipm clarabel)")
    ap.add_argument("--headline", action="store_true", help="only item 7 (the headline rows)")
    ap.add_argument("--profile", action="store_true", help="only item 8 (the profile), to docs/benchmarks/"
                                                             "ipm_profile.json unless --out is given")
    ap.add_argument("--out", default=None, help="default results/benchmarks/design.json")
    args = ap.parse_args(argv)
    reps = args.repeats or (1 if args.quick else 3)
    if args.profile:
        t0 = time.perf_counter()
        out = {"machine": {"platform": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count()},
               "note": "back-to-back ratios in one process; absolute seconds depend on the machine's load "
                       "(loadavg recorded)", "profile": profile(args.repeats or 1)}
        out["total_seconds"] = time.perf_counter() - t0
        path = args.out or "docs/benchmarks/ipm_profile.json"
        write_json(path, out)
        print(f"written {path} ({out['total_seconds']:.0f} s)")
        return 0
    args.out = args.out or "results/benchmarks/design.json"
    if args.headline:  # merged into an existing --out file: its other items are kept
        t0 = time.perf_counter()
        path = Path(args.out)
        out = json.loads(path.read_text()) if path.exists() else {
            "machine": {"platform": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count()}}
        out["headline"] = headline(reps)
        out["headline"]["seconds"] = time.perf_counter() - t0
        write_json(path, out)
        print(f"written {path} (the headline item, {out['headline']['seconds']:.0f} s)")
        return 0
    solvers = args.solvers or (["auto", "ipm", "clarabel"] if args.quick else ["auto", "ipm", "clarabel", "scs"])
    t_all = time.perf_counter()
    out = {"machine": {"platform": platform.platform(), "processor": platform.processor()},
           "quick": bool(args.quick),
           "example2": {"lam": LAM2, "objective": SPEC2[0], "bounds": SPEC2[1], "repeats": reps}}
    hc = HalfCar().ts_model()

    # 1. Example 2 per solver, interleaved
    from tsfm_jax.synthesis import as_system
    from tsfm_jax.synthesis.certify import h2_checks
    pas = h2_checks(as_system(hc), np.zeros((hc.r, hc.m, hc.n)), {"ride": 1.0, "constraint": 1.0}, 0)
    out["example2"]["passive_h2sq"] = {c: v["worst_pair"] for c, v in pas.items()}
    # warm-up (untimed): the first solve in a process pays one-time costs (imports, cvxpy's
    # first canonicalization, the models' first evaluation), which would otherwise fall on
    # whichever solver is timed first
    ms = MassSpring()
    msm = ms.ts_model()
    for solver in [s for s in solvers if s != "scs"]:
        _run(msm, -10.0, ["z"], {"effort": 1.0}, solver)
        _fresh(rules_model(4), solver)
    runs = {s: [] for s in solvers}
    probs = {}
    for _ in range(reps):
        for solver in solvers:
            opts = {"time_limit_secs": 300.0} if solver == "scs" else {}
            r, prob = _fresh(hc, solver, **opts)
            r["options"] = opts
            runs[solver].append(r)
            probs[solver] = prob
            print(f"example 2 {solver:9s} {r['seconds']:8.2f} s  {r['status']:20s} verified={r['verified']} "
                  f"used={r.get('solver_used')} fell_back={r.get('fell_back')} gamma={r.get('gamma')} "
                  f"iterations={r.get('iterations')}", flush=True)
    summary = {}
    for s, rs in runs.items():
        summary[s] = {"median_seconds": statistics.median(r["seconds"] for r in rs),
                      "all_seconds": [r["seconds"] for r in rs],
                      "verified": all(r["verified"] for r in rs), "runs": rs}
    if "clarabel" in summary:
        for s in summary:
            summary[s]["ratio_to_clarabel"] = summary[s]["median_seconds"] / summary["clarabel"]["median_seconds"]
    out["example2"]["solvers"] = summary
    out["example2"]["size"] = _size(next(iter(probs.values())))
    ok = {s: v["median_seconds"] for s, v in summary.items() if v["verified"] and s != "auto"}
    out["example2"]["fastest_certified"] = min(ok, key=ok.get) if ok else None

    # 2. Clarabel settings on the compiled problem (solve only)
    if "clarabel" in probs:
        variants = {"default": {}, "qdldl": {"direct_solve_method": "qdldl"},
                    "no_chordal": {"chordal_decomposition_enable": False},
                    "no_equilibration": {"equilibrate_enable": False}}
        if args.quick:
            variants = {k: variants[k] for k in ("default",)}
        out["example2"]["clarabel_variants"] = {}
        for name, o in variants.items():
            r = _run(hc, LAM2, *SPEC2, "clarabel", problem=probs["clarabel"], **o)
            out["example2"]["clarabel_variants"][name] = {"options": o, **r}
            print(f"clarabel {name:20s} {r['seconds']:8.2f} s  {r['status']} verified={r['verified']}", flush=True)

    # 3. lam sweep on one compiled problem, fastest certified solver
    sw_solver = out["example2"]["fastest_certified"] or solvers[0]
    prob = probs.get(sw_solver) or DesignProblem(hc, _spec(*SPEC2))
    lams = SWEEP[:4] if args.quick else SWEEP
    sweep = []
    t0 = time.perf_counter()
    for lam in lams:
        r = _run(hc, lam, *SPEC2, sw_solver, problem=prob)
        sweep.append({"lam": lam, **r})
        print(f"sweep {sw_solver} lam={lam:6.1f} {r['seconds']:7.2f} s verified={r['verified']} "
              f"gamma={r.get('gamma')}", flush=True)
    out["example2"]["lam_sweep"] = {"solver": sw_solver, "designs": sweep,
                                    "seconds_per_value": (time.perf_counter() - t0) / len(lams),
                                    "compiles": prob.compiles}

    # 4. scaling in the number of rules
    caps = {"auto": 16 if args.quick else 32, "ipm": 16 if args.quick else 32, "clarabel": 8 if args.quick else 16,
            "scs": 8}
    scal = {}
    for solver in [s for s in solvers if s != "scs"]:
        scal[solver] = {}
        for r_ in (4, 8, 16, 32):
            if r_ > caps.get(solver, 32):
                scal[solver][str(r_)] = {"skipped": f"over the cap {caps[solver]} rules for this solver here"}
                continue
            m = rules_model(r_)
            r, prob = _fresh(m, solver)
            r["size"] = _size(prob)
            scal[solver][str(r_)] = r
            print(f"scaling {solver:9s} r={r_:2d} {r['seconds']:8.2f} s {r['status']:20s} verified={r['verified']} "
                  f"blocks={prob.n_psd} used={r.get('solver_used')} fell_back={r.get('fell_back')}", flush=True)
        base = scal[solver].get("8", {}).get("seconds")
        scal[solver]["growth_vs_8"] = {k: v["seconds"] / base for k, v in scal[solver].items()
                                       if isinstance(v, dict) and "seconds" in v and base}
    out["scaling"] = {"note": "half-car-size models (n=8, m=2), lam=-30, ride+constraint; seconds "
                              "from the model to a certified design (build, compile, solve, certify)",
                      "solvers": scal}

    # 5. Example 1 next to the paper
    ex1 = {}
    for solver in [s for s in solvers if s != "scs"] + (["scs"] if "scs" in solvers else []):
        for key, ch, b, paper in (("z", "z", {}, 13.4741), ("z1|z2<=2.5891", "z1", {"z2": 2.5891}, 2.7982)):
            r = _run(msm, -10.0, [ch], b, solver)
            r["paper"] = paper
            ex1[f"{solver}:{key}"] = r
            print(f"example 1 {solver} {key:14s} gamma={r.get('gamma')} verified={r['verified']} "
                  f"used={r.get('solver_used')} (paper {paper}) {r['seconds']:.2f} s", flush=True)
    out["example1"] = {"lam": -10.0, "designs": ex1}

    # 6. what Auto() decides on: small models, Example 1's cheap-control sweep, small SDPs
    small = [s for s in solvers if s != "scs"]
    auto = {"small_models": {}, "example1_cheap_sweep": {}, "small_sdps": {}}
    pend = InvertedPendulum()
    for name, model, lam, (ch, b) in (("pendulum", pend.ts_model(), pend.default_lam(), (["angle"], {"effort": 1.0})),
                                     ("example1", msm, -10.0, (["z"], {"effort": 1.0}))):
        auto["small_models"][name] = {"lam": lam, "objective": ch, "bounds": b}
        for solver in small:
            r, prob = _fresh(model, solver, ch, b, lam)
            r["size"] = _size(prob)
            auto["small_models"][name][solver] = r
            print(f"small {name:9s} {solver:9s} {r['seconds']:6.2f} s verified={r['verified']} "
                  f"used={r.get('solver_used')} dim={prob.conic_dimension}", flush=True)
    for solver in small:
        prob = DesignProblem(msm, _spec(["z"], {}))
        rows = [{"lam": lam, **_run(msm, lam, ["z"], {}, solver, problem=prob)} for lam in (-10.0, -5.0, -2.0)]
        auto["example1_cheap_sweep"][solver] = {"designs": rows, "compiles": prob.compiles}
        print(f"ex1 cheap sweep {solver:9s} verified={[r['verified'] for r in rows]} "
              f"used={[r.get('solver_used') for r in rows]} compiles={prob.compiles}", flush=True)
    d2 = design(hc, LAM2, _spec(*SPEC2, n_random=8), solver=IPM())
    sysm = as_system(hc)
    for solver in small:
        t0 = time.perf_counter()
        _, res, _ = sliding_lmi(sysm.A, sysm.B1, d2.K, LAM2, solver=from_name(solver))
        t1 = time.perf_counter()
        c = certify_gains(hc, d2.K, SPEC2[0], lam=LAM2, solver=from_name(solver), n_random=8)
        t2 = time.perf_counter()
        auto["small_sdps"][solver] = {"sliding_lmi_seconds": t1 - t0, "sliding_max_residual": float(res.max()),
                                      "certify_gains_seconds": t2 - t1, "certify_gains_verified": c.verified,
                                      "certify_gains_solver": c.solver.solver, "certify_gains_gamma": c.gamma}
        print(f"example 2 gains {solver:9s} sliding_lmi {t1 - t0:.2f} s, certify_gains {t2 - t1:.2f} s "
              f"({c.solver.solver}, verified={c.verified})", flush=True)
    out["auto"] = auto

    # 7. the headline rows
    out["headline"] = headline(reps)
    out["total_seconds"] = time.perf_counter() - t_all
    write_json(args.out, out)
    print(f"written {args.out} ({out['total_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
