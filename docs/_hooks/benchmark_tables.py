"""mkdocs hook: the benchmark tables, generated from the benchmark scripts' JSON files.

The part of a page between `<!-- tsfm:benchmarks NAME -->` and `<!-- /tsfm:benchmarks -->`
(NAME one of design, simulate, profile_simulate, grad, sweep, latency, saturation,
refine_step, compile, suite) is committed, written from the committed JSON by
docs/_hooks/generate.py (a test checks it is current); when the site is built it is replaced
by the tables of `experiments/benchmarks/NAME.py`'s JSON file:
`results/benchmarks/NAME.json` when a local run left one, else the committed copy
`docs/benchmarks/NAME.json` (a real run of the same script; how it was run is in
`docs/benchmarks/runs.json`). Every figure on the page is read from those files; none is
typed by hand. A missing file, or one that cannot be read, is a warning (and so fails
`mkdocs build --strict`), except for a marker ending in ` optional -->`, where a missing
file gives a line saying how to produce it.
"""

from __future__ import annotations

import json
import logging
import math
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LOCAL = ROOT / "results" / "benchmarks"
COMMITTED = ROOT / "docs" / "benchmarks"
MARKER = re.compile(r"(<!-- tsfm:benchmarks (\w+)( optional)? -->\n)(.*?)(<!-- /tsfm:benchmarks -->)", flags=re.S)
log = logging.getLogger("mkdocs.hooks.benchmark_tables")


# ---------------------------------------------------------------- formatting
def num(x, digits: int = 3) -> str:
    """A number with `digits` significant digits (whole numbers below 1e6 in full); '-' for
    a missing value."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, str):  # non-finite numbers are stored as strings ("inf", "nan")
        return x
    if isinstance(x, int):
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 10**digits:
        return f"{x:.{digits}g}"
    if 10**digits <= abs(x) < 1e6:
        return f"{x:.0f}"
    return f"{x:.{digits - 1}e}"


def get(d, *keys, default=None):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def yes(v) -> str:
    return "-" if v is None else ("yes" if v else "**no**")


# ---------------------------------------------------------------- renderers
def design(d: dict) -> str:
    e2 = d.get("example2", {})
    parts = []
    rows = []
    for s, v in get(e2, "solvers", default={}).items():
        run = (v.get("runs") or [{}])[0]
        gam = run.get("gamma") or {}
        rows.append([f"`{s}`", num(v.get("median_seconds")), num(v.get("ratio_to_clarabel")),
                     yes(v.get("verified")), run.get("solver_used", "-"), num(run.get("iterations")),
                     num(gam.get("ride"), 5), num(gam.get("constraint"), 5)])
    size = e2.get("size", {})
    parts += [f"**Example 2, model to certified `Design`** (8 rules, lambda = {num(e2.get('lam'))}, "
              f"objective {' + '.join(e2.get('objective', []))}; {size.get('n_psd_blocks', '-')} PSD blocks, "
              f"PSD cone dimension {size.get('psd_cone_dimension', '-')}, "
              f"{size.get('n_scalar_variables', '-')} scalar variables; median of "
              f"{e2.get('repeats', '-')} interleaved repeat(s)):", "",
              table(["solver", "seconds", "ratio to Clarabel", "verified", "solver used", "iterations",
                     "gamma ride (design LMI)", "gamma constraint (design LMI)"], rows), ""]
    sw = e2.get("lam_sweep")
    if sw:
        rows = [[num(r.get("lam")), num(r.get("seconds")), yes(r.get("verified"))] for r in sw.get("designs", [])]
        parts += [f"**lambda sweep on one compiled problem** (solver `{sw.get('solver')}`, "
                  f"{sw.get('compiles', '-')} compilation(s), {num(sw.get('seconds_per_value'))} s per value):",
                  "", table(["lambda", "seconds", "verified"], rows), ""]
    scal = get(d, "scaling", "solvers", default={})
    if scal:
        sizes = ["4", "8", "16", "32"]
        rows = []
        for s, v in scal.items():
            cells = []
            for r in sizes:
                c = v.get(r, {})
                if "seconds" in c:
                    mark = "" if c.get("verified") else " (not verified)"
                    cells.append(num(c["seconds"]) + mark)
                else:
                    cells.append("skipped" if "skipped" in c else "-")
            g = v.get("growth_vs_8", {})
            rows.append([f"`{s}`", *cells, num(g.get("16"))])
        parts += ["**Scaling in the number of rules** (models of the half-car's size, n = 8, m = 2; "
                  "seconds from the model to a certified design):", "",
                  table(["solver", "4 rules", "8 rules", "16 rules", "32 rules", "16 rules / 8 rules"], rows), ""]
    tg = d.get("headline")
    if tg:
        goal = tg.get("goal", {})
        def fastest(k):  # the fastest of the interleaved runs (the machine's speed drifts between them)
            runs = get(tg, k, "runs", default=None) or []
            return num(min(r["seconds"] for r in runs)) if runs else "-"

        rows = [[label, num(get(tg, k, "median_seconds")), fastest(k), num(get(tg, k, "median_cpu_seconds")),
                 yes(get(tg, k, "verified")), target]
                for label, k, target in (("Example 2, `auto`", "example2_auto",
                                          f"<= {num(goal.get('example2_auto_idle_seconds'))} s idle"),
                                         ("Example 2, `clarabel`", "example2_clarabel", "-"),
                                         ("8 rules, `auto`", "rules8_auto", "-"),
                                         ("16 rules, `auto`", "rules16_auto", "-"),
                                         ("Example 2, `auto`, again (compiled SDP re-used)", "example2_auto_again", "-"),
                                         ("8 rules, `auto`, again", "rules8_auto_again", "-"),
                                         ("16 rules, `auto`, again", "rules16_auto_again", "-"))
                if k in tg]
        rows.append(["ratio Example 2 auto / Clarabel (wall)", num(tg.get("example2_auto_over_clarabel")), "-", "-",
                     "-", "-"])
        rows.append(["ratio 16 rules / 8 rules (wall; CPU)", num(tg.get("rules16_over_rules8")), "-",
                     num(tg.get("rules16_over_rules8_cpu")), "-", f"<= {num(goal.get('rules16_over_rules8'))}"])
        if "rules16_over_rules8_again" in tg:
            rows.append(["ratio 16 rules / 8 rules, again (wall)", num(tg["rules16_over_rules8_again"]), "-", "-", "-",
                         "-"])
        la = [num(v) for v in (get(tg, "loadavg_before", default=[None])[0], get(tg, "loadavg_after", default=[None])[0])]
        parts += [f"**The design command, Example 2 and 16 rules** (Example 2's own specification, `HalfCar().design_spec()`: "
                  f"eq. (58) surfaces and 32 blended memberships; model to certified `Design` in one process, the SDP built anew "
                  f"each time except in the rows marked again, a second `design` of the same model and specification; median "
                  f"of {tg.get('repeats', '-')} interleaved repeat(s); load average {la[0]} before, {la[1]} after):",
                  "", table(["design", "seconds (wall, median)", "fastest run (wall)", "CPU seconds", "verified",
                             "target"], rows), ""]
    ex1 = get(d, "example1", "designs", default={})
    if ex1:
        rows = []
        for key, r in ex1.items():
            solver, _, spec = key.partition(":")
            ch, _, bound = spec.partition("|")
            rows.append([f"`{solver}`", f"{ch}" + (f", bound {bound}" if bound else ""), num(get(r, "gamma", ch), 4), num(r.get("paper"), 6),
                         yes(r.get("verified")), num(r.get("seconds"))])
        parts += [f"**Example 1** (lambda = {num(get(d, 'example1', 'lam'))}; the paper's problems, "
                  "see [Readings](READING.md) #10 for why ours differ):", "",
                  table(["solver", "objective, bound", "gamma (design LMI)", "paper", "verified", "seconds"], rows), ""]
    auto = d.get("auto", {})
    small = auto.get("small_models", {})
    if small:
        rows = []
        for name, v in small.items():
            for s, r in v.items():
                if isinstance(r, dict) and "seconds" in r:
                    rows.append([name, f"`{s}`", num(r["seconds"]), yes(r.get("verified")), r.get("solver_used", "-"),
                                 num(get(r, "size", "psd_cone_dimension"))])
        parts += ["**Small models** (what `auto` chooses below its threshold):", "",
                  table(["model", "solver", "seconds", "verified", "solver used", "PSD cone dimension"], rows), ""]
    cheap = auto.get("example1_cheap_sweep", {})
    if cheap:
        rows = []
        for s, v in cheap.items():
            for r in v.get("designs", []):
                rows.append([f"`{s}`", num(r.get("lam")), yes(r.get("verified")), r.get("solver_used", "-"),
                             "; ".join(r.get("reasons", [])[:1]) or "-"])
        parts += ["**Example 1, cheap-control objective (z alone) over lambda** (why `auto` re-solves "
                  "with the other solver when a point does not verify):", "",
                  table(["solver", "lambda", "verified", "solver used", "first failed check"], rows), ""]
    sdps = auto.get("small_sdps", {})
    if sdps:
        rows = [[f"`{s}`", num(v.get("sliding_lmi_seconds")), num(v.get("sliding_max_residual")),
                 num(v.get("certify_gains_seconds")), yes(v.get("certify_gains_verified")),
                 v.get("certify_gains_solver", "-")] for s, v in sdps.items()]
        parts += ["**Example 2's gains: the sliding-surface SDP (eq. (58)) and the fixed-gain analysis SDP**:", "",
                  table(["solver", "sliding LMI s", "max residual", "certify_gains s", "verified", "solver used"],
                        rows), ""]
    parts.append(f"Total: {num(d.get('total_seconds'))} s; quick mode: {yes(d.get('quick'))}; "
                 f"machine: `{get(d, 'machine', 'platform', default='-')}`.")
    return "\n".join(parts)


def simulate(d: dict) -> str:
    rows = []
    for n, v in d.get("sizes", {}).items():
        rows.append([n, num(v.get("compile_s")), num(v.get("per_case_ms")), num(v.get("one_device_per_case_ms")),
                     num(v.get("split_speedup")), num(v.get("speedup_vs_scipy")), num(v.get("max_abs_dev_vs_ref")),
                     num(v.get("scipy_dev_vs_ref")), num(v.get("split_vs_one_device_max_abs_dev")),
                     yes(v.get("all_finite"))])
    g = d.get("grad", {})
    return "\n".join([
        f"Half-car, {d.get('law', '-')}, {num(d.get('t1'))} s, {d.get('n_save', '-')} saved points, "
        f"rtol {num(d.get('rtol'))}, atol {num(d.get('atol'))}; design: {d.get('design', '-')}; "
        f"{d.get('n_devices', '-')} JAX device(s) (`{d.get('device', '-')}`).", "",
        table(["cases", "compile s", "ms / case (all devices)", "ms / case (one device)", "split speed-up",
               "x SciPy RK45 loop", "error vs DOP853 reference", "SciPy's own error", "split vs one device",
               "all finite"], rows), "",
        f"Gradient of the mean cost over {g.get('cases', '-')} cases with respect to K, one device: "
        f"{num(g.get('grad_over_forward'))} x the forward time (forward {num(g.get('forward_s'))} s, gradient "
        f"{num(g.get('grad_s'))} s, gradient compilation {num(g.get('grad_compile_s'))} s).", "",
        f"*{d.get('deviation_note', '')}*"])


def profile_simulate(d: dict) -> str:
    ca = d.get("xla_cost_analysis", {})
    rhs = d.get("rhs", {})
    steps = d.get("accepted_steps", {})
    rows = [[f"`{k}`", num(v), num(get(d, "variants_ratio_to_default", k))]
            for k, v in d.get("variants_s", {}).items()]
    return "\n".join([
        f"One device, {d.get('cases', '-')} cases: solve {num(d.get('solve_s'))} s "
        f"({num(d.get('ms_per_case'))} ms per case), accepted steps mean {num(steps.get('mean'))}, "
        f"max {steps.get('max', '-')}. XLA cost analysis: {num(ca.get('flops'))} flops, "
        f"{num(ca.get('bytes accessed'))} bytes accessed. The right-hand side (plant + law) alone: "
        f"{num(rhs.get('ns_per_case_eval'))} ns per case and evaluation, about "
        f"{num(rhs.get('evaluations_per_case_est'))} evaluations per case, so its estimated share of the solve "
        f"is {num(rhs.get('share_of_solve_est'))} (what remains below 1 is diffrax's per-step work).", "",
        table(["variant", "seconds", "ratio to default"], rows)])


def grad(d: dict) -> str:
    rows = []
    for name, r in d.get("settings", {}).items():
        rows.append([f"`{name}`", num(r.get("forward_s")), num(r.get("grad_s")), num(r.get("grad_over_forward")),
                     num(r.get("grad_over_default_forward")), num(r.get("grad_compile_s")),
                     num(r.get("cost_rel_dev")), num(r.get("fd_rel_err"))])
    return "\n".join([
        f"Mean over {d.get('cases', '-')} half-car load cases of rms_heave^2 + rms_pitch^2 (3 s bump, "
        f"{d.get('n_save', '-')} saved points), gradient with respect to K; the adaptive solve took at most "
        f"{d.get('max_accepted_steps', '-')} steps; {d.get('n_devices', '-')} JAX device(s).", "",
        table(["setting", "forward s", "gradient s", "gradient / its forward", "gradient / default forward",
               "gradient compile s", "cost deviation from default", "finite-difference rel. error"], rows)])


def sweep(d: dict) -> str:
    cpu = d.get("throughput_cpu", {})
    sc = d.get("scale", {})
    res = sc.get("resume", {})
    counts = ", ".join(f"{k}: {v}" for k, v in (sc.get("status_counts") or {}).items()) or "-"
    gpu = d.get("throughput_gpu")
    gpu_text = (f"GPU `{d.get('gpu_device')}`: {num(get(gpu, 'cases_per_s'))} cases/s."
                if isinstance(gpu, dict) else f"GPU: {gpu}.")
    rows = [["throughput (CPU)", cpu.get("cases", "-"), num(cpu.get("first_chunk_s")), num(cpu.get("cases_per_s")),
             num(cpu.get("ms_per_case")), "-", yes(cpu.get("complete"))],
            ["streamed to disk", sc.get("cases", "-"), num(sc.get("first_chunk_s")), num(sc.get("cases_per_s")),
             num(sc.get("ms_per_case")), num(sc.get("peak_rss_gib")), yes(sc.get("complete"))]]
    return "\n".join([
        f"Half-car, {d.get('law', '-')}; t1 = {num(d.get('t1'))} s, {d.get('n_save', '-')} saved points, chunks "
        f"of {cpu.get('chunk', '-')} cases; quick mode: {yes(d.get('quick'))}.", "",
        table(["run", "cases", "first chunk s (compiles)", "cases / s", "ms / case", "peak RSS GiB", "complete"],
              rows), "",
        f"Started again on the same folder: {res.get('chunks_loaded', '-')} chunks loaded, "
        f"{res.get('chunks_run', '-')} run, {num(res.get('seconds'))} s. Cases per status code of the streamed "
        f"run (0 is ok): {counts}. {gpu_text}"])


def latency(d: dict) -> str:
    tg = d.get("headline", {})
    rows = []
    for cls, b in d.get("model_build", {}).items():
        target = num(tg.get("pendulum_build_seconds")) if cls == "InvertedPendulum" else "-"
        rows.append([f"build `{cls}()`, no disk cache", num(b.get("cold_median_seconds")), "-"])
        rows.append([f"build `{cls}()`, disk cache of an earlier process", num(b.get("cached_median_seconds")),
                     target])
        rows.append([f"build `{cls}()` again in the same process", num(b.get("again_median_seconds")), "-"])
    if "import_jax_cvxpy" in d:
        rows.append(['`python -c "import jax, cvxpy"` (the floor of a design through cvxpy; wall, CPU)',
                     f"{num(get(d, 'import_jax_cvxpy', 'median_seconds'))}, "
                     f"{num(get(d, 'import_jax_cvxpy', 'median_cpu_seconds'))}", "-"])
    rows.append(["`tsfm-jax design inverted-pendulum` (fresh process, wall)",
                 num(get(d, "design_pendulum", "median_seconds")), num(tg.get("design_pendulum_wall_seconds"))])
    if "over_import_seconds" in d.get("design_pendulum", {}):
        rows.append(["the same: CPU; its excess over the import (wall, CPU; median of the per-repeat differences)",
                     f"{num(get(d, 'design_pendulum', 'median_cpu_seconds'))}; "
                     f"{num(get(d, 'design_pendulum', 'over_import_seconds'))}, "
                     f"{num(get(d, 'design_pendulum', 'over_import_cpu_seconds'))}", "-"])
    rows.append(["`tsfm-jax --help` (fresh process, wall)", num(get(d, "help", "median_seconds")),
                 num(tg.get("help_wall_seconds"))])
    hc = d.get("design_half_car", {})
    rows.append(["`tsfm-jax design half-car`, `--solver auto`", num(get(hc, "auto", "median_seconds")), "-"])
    rows.append(["`tsfm-jax design half-car`, `--solver clarabel`", num(get(hc, "clarabel", "median_seconds")), "-"])
    rows.append(["ratio auto / clarabel", num(hc.get("ratio_auto_over_clarabel")),
                 num(tg.get("half_car_auto_over_clarabel"))])
    m = d.get("machine", {})
    return "\n".join([
        f"Median of {d.get('repeats', '-')} run(s) each; {m.get('cpus', '-')} CPUs, load average "
        f"{num(get(m, 'loadavg_before', default=[None])[0])} before and "
        f"{num(get(m, 'loadavg_after', default=[None])[0])} after.", "",
        table(["what", "seconds (or ratio)", "goal"], rows)])


def saturation(d: dict) -> str:
    names = {"no_limits": "no limits declared (baseline)",
             "limits_off": "limits declared, `saturate=False` (the baseline's computation: a noise control)",
             "limits_inactive": "limits declared, never reached", "limits_binding": "limits binding (half the peak force)"}
    rows = []
    for k, v in d.get("variants", {}).items():
        rows.append([names.get(k, f"`{k}`"), num(v.get("per_case_ms")), num(v.get("ratio")), num(v.get("ratio_min")),
                     num(v.get("mean_steps")), f"{v.get('saturated_cases', '-')} / {d.get('cases', '-')}",
                     num(v.get("mean_saturated_fraction"))])
    return "\n".join([
        f"{d.get('cases', '-')} half-car cases over the bump ({d.get('t1', '-')} s, {d.get('n_save', '-')} saved "
        f"points), {d.get('reps', '-')} interleaved rounds; the binding limit is half the baseline's peak force "
        f"({num(d.get('binding_limit_N'))} of {num(d.get('baseline_peak_force_N'))} N). Ratios are of the median "
        "warm time to the baseline's in the same run.", "",
        table(["variant", "ms / case", "ratio (median)", "ratio (min)", "mean accepted steps", "saturated cases",
               "mean saturated fraction"], rows)])


def refine_step(d: dict) -> str:
    rows = []
    for k, label in (("uncapped", "uncapped step (`certified=False`)"), ("certified", "certified step (the default)")):
        v = d.get(k, {})
        first = (v.get("steps_s") or [None])[0]
        rows.append([label, num(v.get("median_step_s")), num(first), str(v.get("accepted", "-")),
                     str(v.get("rejected", "-"))])
    rows.append(["ratio certified / uncapped", num(d.get("ratio")), "-", "-", "-"])
    return "\n".join([
        f"{d.get('plant', '-')} at lambda = {num(d.get('lam'))}, {d.get('steps', '-')} steps on {d.get('cases', '-')} "
        "training cases per mode; a step is the wall time between consecutive accepted points, median over the "
        "steps. The first step is also shown on its own: it holds the compiles of the step's update (and, "
        "certified, of the line search's feasibility test, centring and predictor); the loss's own compile comes "
        "before the first accepted point and is in neither column.", "",
        table(["mode", "seconds per step (median)", "first step s", "accepted steps", "rejected (reason: count)"],
              rows)] + _first_call(d.get("first_call")))


def _first_call(f: dict | None) -> list[str]:
    """refine_step's `first_call` sentence (none in runs before it was measured)."""
    if not f:
        return []
    return ["", f"What a user waits for the first time: one certified `refine` of the same design in a fresh "
            f"interpreter ({f['steps']} steps, {f['cases']} training and {f['heldout']} held-out cases), every "
            f"compile included, took {num(f['certified_wall_s'])} s wall ({num(f['certified_cpu_s'])} CPU "
            "seconds). Most of it is tracing and XLA compiles of the loss, its gradient and the certified "
            "step; JAX's persistent cache saves part of it on a second run ([usage](usage.md#disk-caches))."]


def compile_(d: dict) -> str:
    rows = []
    for name, r in d.get("rows", {}).items():
        for tag in ("before", "after"):
            v = r.get(tag)
            if v:
                rows.append([f"`{name}`", tag, num(v.get("first_s")), str(v.get("first_compiles", "-")),
                             num(v.get("second_s")), str(v.get("second_compiles", "-")), num(v.get("second_compile_s"))])
    out = ["Each row in a fresh process: a first call, then a second with another design of the same shapes "
           "(`before`: the package before compile-once, `after`: now, run one after the other). Compiles: XLA "
           "executables built (jax's backend-compile event).", "",
           table(["row", "code", "first call s", "first compiles", "second call s", "second compiles",
                  "second's compile s"], rows)]
    c = d.get("cli_cache")
    if c:
        out += ["", f"A user's second run of `{c.get('command')}` with JAX's persistent compilation cache "
                f"({c.get('method', '')}): without the cache {num(c.get('no_cache_s'))} s and "
                f"{num(c.get('no_cache_again_s'))} s, first run with it {num(c.get('cache_cold_s'))} s, second run "
                f"{num(c.get('cache_warm_s'))} s ({num(c.get('warm_over_no_cache'))}x; cache {num(c.get('cache_mb'))} MB)."]
    o = d.get("opt_off")
    if o:
        a, b = o.get("optimized", {}), o.get("most_optimizations_off", {})
        out += ["", f"`JAX_DISABLE_MOST_OPTIMIZATIONS=1` (the notebook tests' quick runs), `{o.get('row')}`: first call "
                f"{num(a.get('first_s'))} s -> {num(b.get('first_s'))} s, its compiles {num(a.get('first_compile_s'))} s "
                f"-> {num(b.get('first_compile_s'))} s."]
    e = d.get("emitters")
    if e:
        rows = []
        for name, r in e.get("rows", {}).items():
            med, q = r.get("median", {}), r.get("package_over_xla_default", {})
            for tag in ("xla_default", "package"):
                v = med.get(tag, {})
                rows.append([f"`{name}`", tag, num(v.get("first_s")), num(v.get("first_compile_s")),
                             num(v.get("process_cpu_s"))])
            rows.append([f"`{name}`", "package / xla_default", num(q.get("first_s")), num(q.get("first_compile_s")),
                         num(q.get("process_cpu_s"))])
        out += ["", "XLA's CPU fusion emitters ([Compile time](usage.md#compile-time)): each row in fresh processes "
                "with XLA's default emitters (`TSFM_JAX_FAST_COMPILE=0`) and with the package's choice, the "
                f"earlier emitters, interleaved, {e.get('repeats', '-')} runs each (medians; the process's CPU "
                "includes its designs).", "",
                table(["row", "emitters", "first call s", "its compiles s", "process CPU s"], rows)]
    return "\n".join(out)


def suite(d: dict) -> str:
    s, c = d.get("suite", {}), d.get("collection", {})
    rb, ra = d.get("reference_before", {}), d.get("reference_after", {})
    oc = ", ".join(f"{v} {k}" for k, v in s.get("outcome", {}).items()) or "-"
    rows = [["the README's test command (2 workers): wall", num(s.get("wall_seconds")),
             num(d.get("target_wall_seconds"))],
            ["the same: CPU of every process under it (workers, kernels, subprocesses)",
             num(s.get("cpu_seconds")), "-"],
            ["the sum of the tests' own seconds (as each worker timed them)", num(s.get("sum_test_seconds")), "-"],
            ["collection alone, one process (`pytest --collect-only`; every worker pays it)",
             num(c.get("wall_seconds")), "-"],
            ["reference workload (import, build the half-car, simulate it once; fresh process): CPU before, after",
             f"{num(rb.get('cpu_seconds'))}, {num(ra.get('cpu_seconds'))}", "-"],
            ["suite CPU / reference CPU",
             num(s.get("cpu_over_reference_cpu")), "-"]]
    m = d.get("machine", {})
    out = [f"Commit `{d.get('commit', '?')}`: {oc}; {m.get('usable_cpus', '-')} usable CPUs, load average "
           f"{num(get(m, 'loadavg_before', default=[None])[0])} before and "
           f"{num(get(m, 'loadavg_after', default=[None])[0])} after. Goal met: {yes(s.get('met'))}.", "",
           table(["what", "seconds (or ratio)", "goal"], rows)]
    for kind in ("test", "file"):  # the ten slowest of each
        top = [[f"`{r[kind]}`", num(r["seconds"])] for r in s.get(f"slowest_{kind}s", [])[:10]]
        out += ["", table([f"slowest {kind}s", "seconds"], top)]
    return "\n".join(out)


def nbclient_stall(d: dict) -> str:
    modes = d.get("modes", {})
    label = {"default": "nbclient's defaults (it is the Output widget's frontend)",
             "without_output_widget": "without the `jupyter.widget` comm handler (the notebook tests)"}
    rows = [[label.get(k, k), num(m.get("cells")), num(m.get("wall_seconds")), num(m.get("stalls")),
             num(m.get("max_gap_seconds"))] for k, m in modes.items()]
    return (f"nbclient {d.get('nbclient', '?')}, pyzmq {d.get('pyzmq', '?')}; {num(d.get('pairs'))} pairs of cells "
            f"on one kernel, cell timeout {num(d.get('timeout_seconds'))} s.\n\n"
            + table(["client", "cells", "wall s", "stalls", "largest gap between cells s"], rows))


RENDER = {"nbclient_stall": nbclient_stall, "refine_step": refine_step, "saturation": saturation, "latency": latency, "design": design, "simulate": simulate, "profile_simulate": profile_simulate, "grad": grad,
          "sweep": sweep, "compile": compile_, "suite": suite}


# ---------------------------------------------------------------- the hook
def provenance() -> dict:
    p = COMMITTED / "runs.json"
    return json.loads(p.read_text()) if p.exists() else {}


def block(name: str, optional: bool = False) -> str:
    if name not in RENDER:
        log.warning(f"benchmarks: unknown benchmark {name!r} (known: {', '.join(RENDER)})")
        return ""
    for path in (LOCAL / f"{name}.json", COMMITTED / f"{name}.json"):
        if not path.exists():
            continue
        try:
            body = RENDER[name](json.loads(path.read_text()))
        except Exception as e:  # a file of another layout: say so, try the next one
            log.warning(f"benchmarks: {path} could not be rendered ({type(e).__name__}: {e})")
            continue
        if path.parent == LOCAL:
            src = (f"Source: `results/benchmarks/{name}.json`, a local run of "
                   f"`experiments/benchmarks/{name}.py` (not the committed copy).")
        else:
            run = provenance().get(name, {})
            src = (f"Source: `docs/benchmarks/{name}.json` ([raw](benchmarks/{name}.json)), "
                   f"`{run.get('command', '?')}` at commit `{run.get('commit', '?')[:10]}`, "
                   f"{run.get('date', '?')}, {run.get('wall_s', '?')} s wall; {run.get('conditions', '')}")
        return f"{src}\n\n{body}"
    if optional:
        return (f"No run of this benchmark is committed. `python experiments/benchmarks/{name}.py [--quick]` "
                f"writes `results/benchmarks/{name}.json`; building the site again renders it here.")
    log.warning(f"benchmarks: neither results/benchmarks/{name}.json nor docs/benchmarks/{name}.json exists")
    return ""


def on_page_markdown(markdown, page, config, files):
    return MARKER.sub(lambda m: m.group(1) + block(m.group(2), optional=bool(m.group(3))) + "\n\n" + m.group(5),
                      markdown)
