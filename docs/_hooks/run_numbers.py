"""The run numbers of the README and the user pages, written from committed JSON files.

A page's part between `<!-- tsfm:numbers NAME -->` and `<!-- /tsfm:numbers -->` is the
rendering of block NAME (`BLOCKS`) from its source files (`SOURCES`): the last full
`tsfm-jax reproduce` run (docs/results/summary.json, with the paper's own values from
`tsfm_jax.reproduce.paper`) and the benchmark scripts' committed runs
(docs/benchmarks/NAME.json). `python docs/_hooks/generate.py` writes the parts;
tests/test_docs_numbers.py regenerates them and checks that every number a part shows is a
number of its sources, or one the rendering derived from them (a ratio, a percent change;
each rendering lists what it derived), so a figure typed by hand into a part fails.

To refresh the figures: run `tsfm-jax reproduce --out DIR`, copy DIR/summary.json and
DIR/REPORT.md to docs/results/, rerun a benchmark script into docs/benchmarks/ where it
changed, then `python docs/_hooks/generate.py`.
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HOOKS = Path(__file__).resolve().parent
MARKER = re.compile(r"(<!-- tsfm:numbers ([\w-]+) -->\n)(.*?)(<!-- /tsfm:numbers -->)", flags=re.S)

#: source name -> committed file (relative to the repository root)
SOURCES = {"summary": "docs/results/summary.json",
           **{n: f"docs/benchmarks/{n}.json" for n in ("simulate", "sweep", "grad", "saturation", "compile",
                                                        "refine_step", "suite")}}


def _bench():
    spec = importlib.util.spec_from_file_location("_tsfm_docs_benchmark_tables", HOOKS / "benchmark_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


num = _bench().num


def load(name: str):
    """The parsed JSON of source `name`; "paper": the paper's values (tsfm_jax.reproduce.paper)."""
    if name == "paper":
        from tsfm_jax.reproduce import paper

        return {k: v for k, v in vars(paper).items() if k.isupper() and isinstance(v, (int, float))}
    return json.loads((ROOT / SOURCES[name]).read_text())


class Derived:
    """The numbers a rendering computes from its sources (not stored in them): recorded, so
    the number check knows them, and formatted like the stored ones."""

    def __init__(self):
        self.values: list[float] = []

    def __call__(self, v: float, digits: int = 3) -> str:
        self.values.append(float(v))
        return num(float(v), digits)

    def pct(self, after: float, before: float) -> str:
        """The relative change in percent, one decimal, signed: '-95.7%'."""
        v = 100.0 * (after / before - 1.0)
        self.values.append(v)
        return f"{v:+.1f}%"


def _src(*names: str) -> str:
    return ", ".join(f"`{SOURCES[n]}`" if n in SOURCES else "`tsfm_jax/reproduce/paper.py`" for n in names)


def _table(rows: list[tuple[str, str, tuple[str, ...]]]) -> str:
    out = ["| what | figure | from |", "|---|---|---|"]
    out += [f"| {w} | {f} | {_src(*s)} |" for w, f, s in rows]
    return "\n".join(out)


def _cert(rec: dict) -> str:
    return "certified" if rec.get("verified") else "**not certified**"


# ---------------------------------------------------------------- the blocks
def _bump(pk: dict) -> str:
    """The peak stage's certificate along the bump itself, when the run has one."""
    b = pk.get("bump") or {}
    if "error" in b or "bound" not in b:
        return ""
    state = "certified" if b.get("verified") else "unverified"
    return (f"; along the bump itself (every mass of the box, PDC law) every constraint ratio <= "
            f"{num(b['bound'])}, {state}")


def headline(data: dict, dv: Derived) -> str:
    """README's headline figures."""
    s, rows = data["summary"], []
    sim, sw = data["simulate"], data["sweep"]
    big = max(sim["sizes"], key=int)
    rows.append((f"simulated half-car case, batched, {big} cases",
                 f"{num(sim['sizes'][big]['per_case_ms'])} ms per case; a streaming sweep of "
                 f"{sw['scale']['cases']} cases: {num(sw['scale']['ms_per_case'])} ms per case, peak memory "
                 f"{num(sw['scale']['peak_rss_gib'])} GiB", ("simulate", "sweep")))
    g = data["grad"]
    ratios = [v["grad_over_forward"] for v in g["settings"].values()]
    rows.append((f"gradient through the closed loop, half-car, {g['cases']} cases",
                 f"{num(min(ratios), 2)}-{num(max(ratios), 2)}x the forward time ({len(ratios)} integrator "
                 "settings)", ("grad",)))
    sat = data["saturation"]
    v = sat["variants"]
    rows.append((f"actuator limits in the loop, {sat['cases']} half-car cases",
                 f"{num(v['limits_off']['ratio'], 2)}x (limits off) and {num(v['limits_inactive']['ratio'], 2)}x "
                 f"(never reached) the time without limits; {num(v['limits_binding']['ratio'], 2)}x when binding at "
                 f"{num(sat['binding_limit_N'])} N (the unlimited peak: {num(sat['baseline_peak_force_N'])} N)",
                 ("saturation",)))
    e1, e2 = s["example1"]["designs"]["ours"], s["example2"]["designs"]["ours"]
    rows.append(("Example 1 and Example 2 designs (design LMI), the last full run",
                 f"Example 1 gamma_z {num(e1['gamma']['z'])}, {_cert(e1)}; Example 2 lambda = "
                 f"{num(s['example2']['lam'])}: gamma_ride {num(e2['gamma']['ride'])}, gamma_constraint "
                 f"{num(e2['gamma']['constraint'])}, {_cert(e2)}", ("summary",)))
    pk = s.get("example2_peak", {})
    if "error" not in pk and pk:
        sims = pk["simulations"]
        sm, h2 = sims["peak design, sliding mode"], sims["H2 design, sliding mode"]
        rows.append((f"Example 2 peak-constrained design (constraint rows as one peak channel, lambda = "
                     f"{num(pk['lam'])})",
                     f"{num(pk['design_seconds']['ratio'], 2)}x the design time of the H2 design, "
                     f"{_cert(pk['design'])}; energy-to-peak bound on the bump {num(pk['bound_on_bump'])} "
                     f"({'<= 1' if pk['bound_on_bump'] <= 1 else 'not <= 1'}){_bump(pk)}; over the bump on {pk['cases']} "
                     f"mass-box cases the worst constraint ratio is {num(sm['worst_constraint_ratio'])} (the H2 "
                     f"design's: {num(h2['worst_constraint_ratio'])})", ("summary",)))
    r = s.get("refined", {})
    if "error" not in r and r:
        gb, ga, unc = r["gamma_before"], r["gamma_after"], r["uncapped"]
        ch = " and ".join(f"{c} {num(gb[c])} -> {num(ga[c])}" for c in gb)
        extra = ""
        if "error" not in unc:
            extra = (f" (uncapped: held-out {num(unc['heldout_after'])}, "
                     + ", ".join(f"{c} {num(unc['gamma_after'][c])}" for c in unc["gamma_after"]) + ")")
        rows.append((f"certified refinement, half-car (Example 2, lambda = {num(s['example2']['lam'])}; "
                     f"{r['steps']} steps, {r['cases']} load cases, {r['heldout_cases']} held out)",
                     f"held-out cost {num(r['heldout_before'])} -> {num(r['heldout_after'])} "
                     f"({dv.pct(r['heldout_after'], r['heldout_before'])}); certified gammas (analysis LMI) "
                     f"{ch}, {_cert({'verified': r.get('verified_after')})}{extra}", ("summary",)))
    c = data["compile"]
    parts = [f"{k.replace(':', ' ')} {num(row['before']['second_s'])} -> {num(row['after']['second_s'])} s "
             f"({row['after']['second_compiles']} compiles)"
             for k, row in c["rows"].items() if k.startswith("refine:") and "after" in row]
    rows.append((f"a second `refine` (another design, same shapes) in one process, {c['settings']['steps']} steps",
                 "; ".join(parts), ("compile",)))
    cc = c["cli_cache"]
    rows.append(("a second `tsfm-jax refine inverted-pendulum` run, persistent compilation cache",
                 f"{num(cc['cache_warm_s'])} s against {num(cc['no_cache_s'])} s without "
                 f"({num(cc['warm_over_no_cache'], 2)}x)", ("compile",)))
    em = (c.get("emitters") or {}).get("rows", {}).get("refine:half-car:certified")
    if em:
        a, b, q = em["median"]["xla_default"], em["median"]["package"], em["package_over_xla_default"]
        rows.append((f"a first certified `refine` of Example 2 in a fresh process ({c['settings']['steps']} steps), "
                     "XLA's earlier CPU emitters (the package's setting) against XLA's default",
                     f"{num(b['first_s'])} s against {num(a['first_s'])} s ({num(q['first_s'], 2)}x); its compiles "
                     f"{num(b['first_compile_s'])} s against {num(a['first_compile_s'])} s", ("compile",)))
    st = data["refine_step"]
    rows.append((f"one certified refinement step on Example 2 against an uncapped one ({st['cases']} training cases)",
                 f"{num(st['ratio'], 2)}x ({num(st['certified']['median_step_s'], 2)} s against "
                 f"{num(st['uncapped']['median_step_s'], 2)} s); the certified run's first step, with the line "
                 f"search's compiles, {num(st['certified']['steps_s'][0], 2)} s; a first certified `refine` in a "
                 f"fresh process ({st['first_call']['steps']} steps, {st['first_call']['cases']} cases), every "
                 f"compile included, {num(st['first_call']['certified_wall_s'])} s", ("refine_step",)))
    t = s["timings"]
    rows.append(("`tsfm-jax reproduce`, the last full run",
                 f"{num(t['total'])} s{_jobs_clause(s)}: Example 1 {num(t['example1'])} s, Example 2 "
                 f"{num(t['example2'])} s, peak design {num(t.get('example2_peak'))} s, refinement "
                 f"{num(t.get('refinement'))} s{_load_clause(s)}",
                 ("summary",)))
    su, ref = data["suite"]["suite"], data["suite"].get("reference_before", {})
    # the reference workload (one fresh process: import, build the half-car, simulate once)
    # says how fast the machine was during the run: the wall time moves with it
    ref_clause = (f", {num(su['cpu_over_reference_cpu'])}x the {num(ref['cpu_seconds'])} CPU seconds of a fixed "
                  f"reference workload run just before it, which says how fast the machine was"
                  if ref.get("cpu_seconds") and su.get("cpu_over_reference_cpu") else "")
    rows.append(("the README's test command (2 workers), the last benchmark run",
                 f"{num(su['wall_seconds'])} s wall against the goal of {num(data['suite']['target_wall_seconds'])} s "
                 f"({num(su['cpu_seconds'])} CPU seconds{ref_clause}); slowest: `{su['slowest_tests'][0]['test']}` "
                 f"{num(su['slowest_tests'][0]['seconds'])} s", ("suite",)))
    return _table(rows)


def _jobs_clause(s: dict) -> str:
    """How the run's stages shared the machine (summary.json's `jobs`; older runs: one process)."""
    if s.get("jobs", 1) == 2:
        return " in two processes (Example 1 and the peak design beside Example 2 and the refinement)"
    return " in one process"


def _load_clause(s: dict) -> str:
    """What the wall times were measured beside, when the run recorded it (CPU seconds of the
    process, the machine's load average); else that the machine was a shared one."""
    m = s.get("machine_load")
    if "cpu_seconds" not in s or not m:
        return " (wall time on a shared 2-core machine; its load was not recorded)"
    return (f" (wall time; {num(s['cpu_seconds'])} CPU seconds, load average {num(m['start'])} at the start and "
            f"{num(m['end'])} at the end on {m['cpus']} cores)")


def reproduce_timings(data: dict, dv: Derived) -> str:
    """docs/reproduce.md: how long the last full run took, stage by stage (each example's
    marks are times since its start: a stage's duration is the difference of two marks)."""
    s = data["summary"]
    t = s["timings"]
    stages = [f"Example 1 {num(t['example1'])} s", f"Example 2 {num(t['example2'])} s"]
    if "example2_peak" in t:
        stages.append(f"Example 2's peak design {num(t['example2_peak'])} s")
    if "refinement" in t:
        stages.append(f"refinement {num(t['refinement'])} s")

    def parts(marks: dict) -> str:
        out, last = [], 0.0
        for k, v in marks.items():
            if k != "total":
                out.append(f"{k.replace('_', ' ')} {dv(v - last)}")
                last = v
        return ", ".join(out)

    return (f"The last full run (`docs/results/summary.json`, {s['date'][:10]}, {s['platform']}) took "
            f"{num(t['total'])} s{_load_clause(s)}{_jobs_clause(s)}: " + ", ".join(stages) + ". Inside Example 1 (s): "
            + parts(s["example1"]["timings"]) + "; inside Example 2 (s): " + parts(s["example2"]["timings"]) + ".")


def reproduce_designs(data: dict, dv: Derived) -> str:
    """docs/reproduce.md: the paper's gammas beside ours."""
    s, pp = data["summary"], data["paper"]
    d1, d2 = s["example1"]["designs"], s["example2"]["designs"]
    ps, ours, tc, o2 = d1["paper_spec"], d1["ours"], d1["two_channel_paper_spec"], d2["ours"]
    rows = ["| quantity | paper | ours | our specification |", "|---|---|---|---|",
            f"| Ex. 1 gamma (design LMI), one channel z = (X1, X3), lambda = {num(s['example1']['lam'])} | "
            f"{pp['EX1_GAMMA_ONE_CHANNEL']} | {num(ps['gamma']['z'])}, {_cert(ps)}, but max abs K "
            f"{num(ps['max_abs_K'], 1)} | the paper's problem: z has no input weight (cheap control), so gains grow "
            "without bound |",
            f"| Ex. 1 gamma (design LMI), well-posed (what we simulate) | {pp['EX1_GAMMA_ONE_CHANNEL']} | "
            f"{num(ours['gamma']['z'])}, {_cert(ours)} (true worst {num(ours['true_worst_h2sq']['z'])}) | minimize "
            f"gamma_z with gamma_effort <= {num(s['example1']['designs']['ours']['gamma']['effort'], 2)}, effort = "
            "u / u_max |",
            f"| Ex. 1 gamma_z1 (design LMI) with gamma_z2 = {pp['EX1_GAMMA_Z2_FIXED']} | {pp['EX1_GAMMA_Z1']} | "
            f"{num(tc['gamma']['z1'])}, {_cert(tc)} | the paper's second scenario (cheap control again) |",
            f"| Ex. 2 gamma (design LMI), lambda = {num(s['example2']['lam'])} | < {pp['EX2_GAMMA']} | ride "
            f"{num(o2['gamma']['ride'])} + constraint {num(o2['gamma']['constraint'])}, {_cert(o2)} | minimize "
            "gamma_ride + gamma_constraint (one channel is degenerate) |"]
    return "\n".join(rows)


def reproduce_findings(data: dict, dv: Derived) -> str:
    """docs/reproduce.md: the lambda sweep, the refinement and the claims, from the last full run."""
    s = data["summary"]
    e1, e2 = s["example1"], s["example2"]
    L = []
    sweep = [r for r in e2.get("lambda_sweep", []) if "rms_heave" in r]
    at = next((r for r in sweep if r["lam"] == e2["lam"]), None)
    if at and sweep:
        best = min(sweep, key=lambda r: r["rms_heave"])
        L.append(f"- **lambda = {num(e2['lam'])} is a poor choice for ride comfort.** Over the bump our Example 2 "
                 f"design's RMS heave is {num(at['rms_heave'])} (passive: "
                 f"{num(e2['simulations']['bump']['passive (u = 0)']['rms_heave'])}), its worst constraint ratio "
                 f"{num(at['worst_constraint_ratio'])}. The lambda sweep shows why: the assigned eigenvalue dominates "
                 f"ride comfort, and lambda = {num(best['lam'])} gives an RMS heave of {num(best['rms_heave'])}, "
                 f"{dv(at['rms_heave'] / best['rms_heave'], 2)} times lower.")
    r = s.get("refined", {})
    if r and "error" not in r:
        gb, ga, unc = r["gamma_before"], r["gamma_after"], r.get("uncapped", {})
        kept = r.get("verified_after") and all(ga[c] <= gb[c] * (1 + 1e-6) for c in gb)
        better = r["heldout_after"] < r["heldout_before"]
        head = ("Certified refinement keeps the H2 bounds" + (" and lowers the held-out cost." if better else
                                                                ", but does not lower the held-out cost.")
                if kept else "The certified refinement did not keep its caps (reported, not certified).")
        line = (f"- **{head}** Gradient refinement of the "
                f"free entries at lambda = {num(e2['lam'])} ({r['steps']} steps, {r['cases']} training load cases, "
                f"{r['heldout_cases']} held out, every pair loop kept left of -{num(r['stab_margin'])}) takes the "
                f"held-out mean cost from {num(r['heldout_before'])} to {num(r['heldout_after'])} "
                f"({dv.pct(r['heldout_after'], r['heldout_before'])}); each channel's certified gamma (analysis "
                "LMI) is capped at the start's: " + ", ".join(f"{c} {num(gb[c])} -> {num(ga[c])}" for c in gb)
                + f", {_cert({'verified': r.get('verified_after')})}.")
        b = r.get("bump")
        r30 = e2["simulations"]["bump"].get("[30] (reconstruction)")
        if b and r30:
            line += (f" Over the nominal bump the refined gains give RMS heave {num(b['rms_heave'])} (the [30] "
                     f"reconstruction: {num(r30['rms_heave'])}) and force ratio {num(b['max_force_ratio'])}.")
        if unc and "error" not in unc:
            line += (f" The uncapped run on the same settings reaches {num(unc['heldout_after'])} and lets the bounds "
                     "move: " + ", ".join(f"{c} {num(gb[c])} -> {num(unc['gamma_after'][c])}"
                                          for c in unc["gamma_after"]) + ".")
        L.append(line)
    reg, bump = e1["simulations"].get("regulation", {}), e2["simulations"].get("bump", {})
    claims = {(ex, k): c["holds"] for ex, e in (("1", e1), ("2", e2)) for k, c in e.get("claims", {}).items()}

    def holds(ex, k):
        return "holds" if claims.get((ex, k)) else "does not hold"

    L.append("- Claims checked from numbers (`REPORT.md`, with the evidence of each):")
    L.append(f"    - sigma reaches 0 in finite time: Example 1 {holds('1', 'finite_time_reaching')}, Example 2 "
             f"{holds('2', 'finite_time_reaching')} (in Example 2 only after the bump: the road enters unmatched "
             "and pushes sigma off the surface while the wheels are on it);")
    L.append(f"    - no chattering with the boundary layer: Example 1 {holds('1', 'no_chattering')}, Example 2 "
             f"{holds('2', 'no_chattering')};")
    if "[30] (reconstruction)" in reg:
        o, t = reg["ours"], reg["[30] (reconstruction)"]
        L.append(f"    - less control effort than [30]: Example 1 {holds('1', 'less_effort_than_30')}: the "
                 f"integral of u^2 is {dv.pct(o['control_energy'], t['control_energy'])} against our [30] "
                 f"reconstruction's, the peak |u| {dv.pct(o['u_peak'], t['u_peak'])};")
    if "[30] (reconstruction)" in bump:
        o, t = bump["ours"], bump["[30] (reconstruction)"]
        L.append(f"    - better ride than [30]: Example 2 at lambda = {num(e2['lam'])} "
                 f"{holds('2', 'better_ride_than_30')} (RMS heave {num(o['rms_heave'])} against "
                 f"{num(t['rms_heave'])}, RMS pitch {num(o['rms_pitch'])} against {num(t['rms_pitch'])}).")
    return "\n".join(L)


def method_refined_half_car(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 13: certified against uncapped refinement on Example 2."""
    s, st = data["summary"], data["refine_step"]
    r = s["refined"]
    if "error" in r:
        return f"The last full run's certified refinement failed (`docs/results/summary.json`): {r['error']}"
    gb, ga, unc = r["gamma_before"], r["gamma_after"], r.get("uncapped", {})
    down = all(ga[c] <= gb[c] for c in gb)
    text = (f"On the half-car (Example 2 at lambda = {num(s['example2']['lam'])}, `reproduce`'s settings: "
            f"{r['steps']} steps, {r['cases']} training load cases, {r['heldout_cases']} held-out ones, stability "
            f"guard {num(r['stab_margin'])}) the certified run of the last full `reproduce` "
            f"(`docs/results/summary.json`) takes the held-out cost from {num(r['heldout_before'], 4)} to "
            f"{num(r['heldout_after'])} ({dv.pct(r['heldout_after'], r['heldout_before'])}). "
            + ("Both certified gammas went down: " if down else "Its certified gammas: ")
            + " and ".join(f"{c} {num(gb[c], 5)} -> {num(ga[c], 5)}" for c in gb)
            + f" (analysis LMI, gains fixed; {'verified' if r.get('verified_after') else 'NOT verified'}).")
    if unc and "error" not in unc:
        text += (f" The uncapped run on the same settings reaches {num(unc['heldout_after'])} "
                 f"({dv.pct(unc['heldout_after'], unc['heldout_before'])}), with certified gammas "
                 + " and ".join(f"{c} {num(gb[c], 4)} -> {num(unc['gamma_after'][c], 4)}" for c in unc["gamma_after"])
                 + ".")
    text += (f" One certified step costs {num(st['ratio'], 2)}x an uncapped one on {st['cases']} training cases "
             f"(`experiments/benchmarks/refine_step.py`, `docs/benchmarks/refine_step.json`: "
             f"{num(st['certified']['median_step_s'], 2)} s against {num(st['uncapped']['median_step_s'], 2)} s; "
             "the barrier's work does not grow with the case count, so the ratio is smaller on more cases).")
    return text


# ------------------------------------------- METHOD 13 (certified refinement: caps and classes)
SOURCES["pendulum_cap_classes"] = "docs/benchmarks/pendulum_cap_classes.json"
SOURCES["halfcar_pd_refine"] = "docs/benchmarks/halfcar_pd_refine.json"
_DEFAULT_CURVE, _TANAKA_CURVE, _TRUTH_CURVE = ("default (every pair, common X)", "Tanaka(), common X",
                                               "truth-capped reference (certifies nothing)")


def _change(dv: Derived, frac: float) -> str:
    """A stored relative change (a fraction) in percent, two decimals, signed: '-11.37%'."""
    dv.values.append(100.0 * frac)
    return f"{100.0 * frac:+.2f}%"


def _curves(pc: dict) -> dict[float, dict[str, dict]]:
    """cap factor -> curve name -> its run (docs/benchmarks/pendulum_cap_classes.json)."""
    out: dict[float, dict[str, dict]] = {}
    for r in pc["runs"]:
        out.setdefault(r["factor"], {})[r["curve"]] = r
    return dict(sorted(out.items()))


def _carried(r: dict) -> str:
    return "carried (X, Z)" if r["certificate_source"].startswith("carried") else "analysis SDP"


def method_refine_pendulum_caps(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 13: the pendulum's held-out cost against the angle cap, default
    class (the default curve of experiments/pendulum_cap_classes.py)."""
    pc = data["pendulum_cap_classes"]
    st, g0 = pc["settings"], pc["start_gamma_angle"]["default"]
    runs = {c: v[_DEFAULT_CURVE] for c, v in _curves(pc).items() if _DEFAULT_CURVE in v}
    one = runs.get(1.0)
    L = [f"Pendulum ({st['steps']} Adam steps, {st['cases']} training cases and {st['heldout']} "
         f"held-out cases; the default curve of `experiments/pendulum_cap_classes.py`, "
         f"`docs/benchmarks/pendulum_cap_classes.json`, on the shared development machine). The angle is capped at c "
         f"times its start ({num(g0, 4)}, analysis LMI, gains fixed), the effort at its bound 1 (`caps=\"spec\"`)."]
    if one:
        rej = sum(one["rejected"].values())
        L[0] += (f" At c = 1 the certified run ends at a held-out change of {_change(dv, one['heldout_change'])}, its "
                 f"angle gamma {num(one['gamma_after']['angle'], 5)} (cap {num(one['caps']['angle'], 5)}; "
                 f"certificate: {_carried(one)}, checked in NumPy: "
                 f"{'yes' if all(v['ok'] for v in one['carried_check'].values()) else 'no'}); "
                 + ("no step was rejected." if rej == 0 else f"{rej} steps were rejected."))
    L += ["", "| angle cap / start | held-out change | gamma_angle after | gamma_effort after | certificate | verified |",
          "|---|---|---|---|---|---|"]
    for c, r in runs.items():
        ga = r["gamma_after"]  # the gammas of the certificate the returned design holds
        L.append(f"| {num(c)} | {_change(dv, r['heldout_change'])} | {num(ga['angle'])} | {num(ga['effort'])} | "
                 f"{_carried(r)} | {'yes' if r['verified_after'] else '**no**'} |")
    return "\n".join(L)


def method_refine_pendulum_classes(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 13: the pendulum's three curves, default and Tanaka() carried and
    the truth-capped reference (docs/benchmarks/pendulum_cap_classes.json)."""
    pc = data["pendulum_cap_classes"]
    st, g0 = pc["settings"], pc["start_gamma_angle"]
    curves = _curves(pc)
    truth0 = next((r["truth_start"]["angle"] for v in curves.values() for r in v.values() if "truth_start" in r), None)
    L = [f"Measured on the pendulum (`experiments/pendulum_cap_classes.py --steps {st['steps']} --cases {st['cases']} "
         f"--heldout {st['heldout']}` -> `docs/benchmarks/pendulum_cap_classes.json`; caps angle = c x "
         f"{num(g0['default'], 5)} and effort = 1). There are three curves. The first carries the default certificate. "
         f"The second carries `Tanaka()` with a common X, which certifies {num(g0['tanaka'], 5)} at the start. The "
         "third is a reference that certifies nothing: it puts the same caps on the true worst squared H2 norms over "
         "a blended membership grid (the rules, their midpoints and random blends; Lyapunov solves at every "
         "candidate, a log barrier and the same line search"
         + (f"; {num(truth0, 5)} at the start):" if truth0 is not None else "):"), "",
         "| angle cap / start | carried: default | carried: Tanaka() | truth-capped reference | share of the gap "
         "closed by Tanaka() |", "|---|---|---|---|---|"]
    shares, tan_g, all_ok = {}, [], True
    for c, v in curves.items():
        d, t, ref = v.get(_DEFAULT_CURVE), v.get(_TANAKA_CURVE), v.get(_TRUTH_CURVE)
        cells = [_change(dv, x["heldout_change"]) if x else "not in the run" for x in (d, t, ref)]
        share = "-"
        if d and t and ref and ref["heldout_change"] != d["heldout_change"]:
            shares[c] = 100.0 * (t["heldout_change"] - d["heldout_change"]) / (ref["heldout_change"] - d["heldout_change"])
            share = f"{dv(shares[c], 3)}%"
        L.append(f"| {num(c)} | " + " | ".join(cells) + f" | {share} |")
        for x in (d, t):
            if x:
                all_ok = all_ok and bool(x["verified_after"]) and all(
                    x["gamma_after"][k] <= x["caps"][k] for k in x["caps"])
        if t:
            tan_g.append(t["gamma_after"]["angle"])
    L.append("")
    text = ("Every returned design of the two certified curves is verified, each in its own class, with the "
            "certificate it holds at or below the caps" if all_ok else
            "**Not every returned design of the two certified curves is verified within its caps**")
    text += f" (Tanaka(), the angle gamma of the returned certificate: {', '.join(num(g, 4) for g in tan_g)})."
    if shares:
        lo, hi = min(shares.values()), max(shares.values())
        text += (f" Where the reference ran (c = {', '.join(num(c) for c in shares)}), carrying `Tanaka()` closes "
                 f"{dv(lo, 3)}% to {dv(hi, 3)}% of the gap between the default certificate and the truth-capped "
                 "reference. The reference is a local run of the same length, not a bound, so Tanaka() can pass it.")
    for c in (3.0, 10.0):
        v = curves.get(c, {})
        if _DEFAULT_CURVE in v and _TANAKA_CURVE in v:
            text += (f" At c = {num(c)} the held-out change is {_change(dv, v[_TANAKA_CURVE]['heldout_change'])} "
                     f"instead of {_change(dv, v[_DEFAULT_CURVE]['heldout_change'])}.")
    missing = [num(c) for c, v in curves.items() if _TRUTH_CURVE not in v]
    if missing:
        text += f" The committed run has no reference at c = {', '.join(missing)}."
    L.append(text)
    return "\n".join(L)


def method_refine_halfcar_pd(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 13: the half-car run carrying Tanaka() with ParameterDependent()
    (docs/benchmarks/halfcar_pd_refine.json)."""
    runs = data["halfcar_pd_refine"]["runs"]
    r = next((x for x in runs if x["curve"] == "parameter"), None)
    if r is None:
        return "`docs/benchmarks/halfcar_pd_refine.json` has no run carrying `ParameterDependent()`."
    s, caps, ga = r["settings"], r["caps"], r["gamma_after"]
    rej = sum(r["rejected"].values())
    within = all(ga[k] <= caps[k] for k in caps)
    return (f"On the half-car the steps carry `{r['class'][0]}` with `{r['class'][1]}` (`experiments/"
            f"halfcar_pd_refine.py --steps {s['steps']} --cases {s['cases']} --heldout {s['heldout']} --classes "
            f"parameter` -> `docs/benchmarks/halfcar_pd_refine.json`; a short run: {s['cases']} training and "
            f"{s['heldout']} held-out load cases, {num(r['seconds'])} s on the shared machine). The caps are the "
            f"start's default-class gammas, " + ", ".join(f"{k} {num(v, 5)}" for k, v in caps.items())
            + f". The held-out cost goes from {num(r['heldout_before'], 4)} to {num(r['heldout_after'])} "
            f"({_change(dv, r['heldout_change'])}). The returned gains are certified by the analysis SDP of the same "
            f"class (the returned certificate: {r['certificate_source']}): " + " and ".join(f"{k} {num(v, 4)}" for k, v in ga.items())
            + (", both below the caps." if within else ", **not all below the caps**.")
            + f" The design is {'verified' if r['verified_after'] else '**not verified**'}; its certificate holds "
            f"for {r['holds_for']}, not for time-varying memberships. " + ("No step was rejected." if rej == 0 else f"{rej} steps were rejected."))


BLOCKS_M13 = {
    "method-refine-pendulum-caps": (method_refine_pendulum_caps, ("pendulum_cap_classes",)),
    "method-refine-pendulum-classes": (method_refine_pendulum_classes, ("pendulum_cap_classes",)),
    "method-refine-halfcar-pd": (method_refine_halfcar_pd, ("halfcar_pd_refine",)),
}


# ------------------------------------------- METHOD 12 (peak design) and 14 (conservatism)
SOURCES["conservatism"] = "docs/benchmarks/conservatism.json"


def _peak_record(data: dict) -> dict | None:
    pk = data["summary"].get("example2_peak") or {}
    return None if (not pk or "error" in pk) else pk


def method_peak_scan(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12: the bump's energy, the peak design's lambda scan, and what an
    energy-to-peak certificate of these designs can prove (the last full run's example2_peak)."""
    pk = _peak_record(data)
    if pk is None:
        err = (data["summary"].get("example2_peak") or {}).get("error", "no peak stage in the run")
        return f"The last full run has no peak design (`docs/results/summary.json`): {err}"
    W, need, scan = pk["road_energy"], pk["bound"], pk["lambda_scan"]
    ok = [r for r in scan if "true_worst_gain" in r]
    best = min(ok, key=lambda r: r["true_worst_gain"]) if ok else None

    def cell(r, key):
        if key not in r:
            return "failed"
        v = num(r[key])
        v = f"**{v}**" if key == "true_worst_gain" and best is not None and r is best else v
        return v if r.get("verified", True) else f"{v} (not certified)"

    L = [f"The bump's road velocities have energy W = ||w||_2 = {num(W)} (closed form of the cosine bump: "
         f"h pi V / L sqrt(L / V)), so every bump ratio would be certified <= 1 by a gain <= 1 / W = {num(need)}.",
         "",
         f"Lambda is not the paper's {num(pk['h2_lam'])} here: that value was chosen for the H2 design. One peak "
         "design per lambda (full mode of `reproduce` re-runs this scan; the last full run, "
         "`docs/results/summary.json`) gives the smallest gain form (c) certifies and the true worst gain of the "
         "design's own loops (Gramians of the rule pairs and of the blended grid, a posteriori):",
         "",
         "| lambda | " + " | ".join(num(r["lam"]) for r in scan) + " |",
         "|---|" + "---|" * len(scan),
         "| certified gain | " + " | ".join(cell(r, "certified_gain") for r in scan) + " |",
         "| true worst gain | " + " | ".join(cell(r, "true_worst_gain") for r in scan) + " |",
         ""]
    pick, d = pk["lambda_scan_pick"], pk["design"]
    why = ("the smallest true worst gain" if best is not None and best["lam"] == pick
           else "not the scan's smallest true worst gain")
    text = (f"The peak design takes lambda = {num(pick)}, {why} (a choice made on the design's own loops, not on "
            f"the simulation); its design is {_cert(d)}. The certified bound on every ratio over the bump is "
            f"{num(pk['certified_gain'])} x {num(W)} = {num(pk['bound_on_bump'])}")
    if pk["bound_holds"]:
        text += ", <= 1: the goal (every ratio <= 1, certified) is reached by the energy-to-peak certificate."
    else:
        text += ", not <= 1, and the goal (every ratio <= 1, certified) is **not reached** by it"
        if best is not None and best["true_worst_gain"] > need:
            text += (f": no lambda's own loops get below {num(best['true_worst_gain'])} against the {num(need)} "
                     "needed, so no energy-to-peak certificate of these designs, however tight, can reach it")
        sims = pk.get("simulations", {})
        pdc = sims.get("peak design, PDC")
        text += "."
        if pdc:
            worst_in = pk["true_worst_gain"] * W
            text += (f" The reason is the certificate's kind: it bounds the peak for the worst road input of the "
                     f"bump's energy, which drives the design's own frozen loops to {dv(worst_in)} (true worst gain "
                     f"x W), while the bump itself gives at most {num(pdc['worst_constraint_ratio'])} in simulation "
                     f"(below), {dv(worst_in / pdc['worst_constraint_ratio'], 2)} times less. Proving the bump's "
                     "ratios <= 1 needs a certificate for that input, not for its energy: **the bump itself**, "
                     "below, is one.")
    L.append(text)
    return "\n".join(L)


def _worst_metric(rec: dict) -> str:
    names = {"max_stroke_ratio": "stroke", "max_tire_load_ratio": "tire load", "max_force_ratio": "force"}
    return names[max(names, key=lambda k: rec[k])]


def method_peak_simulated(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12: the peak design and the H2 design simulated over the bump on
    the mass box, and the design times (the last full run's example2_peak)."""
    pk = _peak_record(data)
    if pk is None:
        return "The last full run has no peak design (`docs/results/summary.json`)."
    sims = pk["simulations"]
    sm, pdc = sims["peak design, sliding mode"], sims["peak design, PDC"]
    h2 = sims["H2 design, sliding mode"]
    worst = max(sm["worst_constraint_ratio"], pdc["worst_constraint_ratio"])
    below = "keeps every ratio below 1" if worst < 1 else "does not keep every ratio below 1"
    done = ("every case finished" if sm["ok_cases"] == sm["cases"] and pdc["ok_cases"] == pdc["cases"]
            else f"{sm['ok_cases']} (sliding mode) and {pdc['ok_cases']} (PDC) of {sm['cases']} cases finished")
    left = sm["left_region_cases"] + pdc["left_region_cases"]
    left = "none left the region" if left == 0 else (f"{sm['left_region_cases']} (sliding mode) and "
                                                      f"{pdc['left_region_cases']} (PDC) left the region")
    frac = h2["fraction_violating"]
    past = ("every case past a limit" if frac == 1 else
            f"{dv(100 * frac)}% of the cases past a limit")
    ds = pk["design_seconds"]
    return (f"Simulated over the bump on all {pk['cases']} cases of the mass box (`docs/results/summary.json`), the "
            f"lambda = {num(pk['lam'])} peak design {below}: worst {num(sm['worst_constraint_ratio'])} with the "
            f"sliding-mode law (the {_worst_metric(sm)}; stroke {num(sm['max_stroke_ratio'])}, tire load "
            f"{num(sm['max_tire_load_ratio'])}) and {num(pdc['worst_constraint_ratio'])} with PDC, {done}, {left}. "
            f"The default H2 design (lambda = {num(pk['h2_lam'])}) gives {num(h2['worst_constraint_ratio'])} on the "
            f"same cases (the {_worst_metric(h2)}), {past}. The peak design minimizes the constraint rows only; its "
            f"ride channel is left free (the worst squared H2 norm over its blended grid is "
            f"{num(pk['ride_true_worst_h2sq'])}). Designing it took {num(ds['ratio'])}x the default Example 2 "
            f"design's time in the same run ({num(ds['peak'])} s against {num(ds['h2'])} s).")


#: the analysis classes of section 14's table, in its column order: (relaxation, lyapunov)
_CLASSES = [("EveryPair()", "Common()"), ("Tanaka()", "Common()"), ("Tuan()", "Common()"),
            ("Polya(degree=1)", "Common()"), ("Polya(degree=2)", "Common()"), ("Polya(degree=3)", "Common()"),
            ("Tanaka()", "ParameterDependent()"), ("Polya(degree=1)", "ParameterDependent()")]
_CASE_NAMES = {"ex1_mass_spring": "Ex. 1", "ex2_half_car": "Ex. 2", "pendulum": "pendulum"}


def _class_name(rel: str, ly: str) -> str:
    rel = rel.replace("(degree=", "(").replace("()", "")
    return rel if ly == "Common()" else f"{rel}, {ly.replace('()', '')}"


def _row(rows: list[dict], rel: str, ly: str, **match) -> dict | None:
    return next((r for r in rows if r["relaxation"] == rel and r["lyapunov"] == ly
                 and all(r.get(k) == v for k, v in match.items())), None)


def _gamma(rec: dict | None, ch: str, digits: int = 5) -> str:
    if rec is None:
        return "-"
    v = num(rec["channels"][ch]["gamma"], digits)
    return v if rec.get("verified") in (True, "True") else f"{v} (not certified)"


def _md_default(case: dict, rel: str = "Tanaka()") -> dict | None:
    return _row(case.get("membership", []), rel, "MembershipDependent()", solver_options="default")


def method_conservatism(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 14: each certificate class's analysis gamma of the default designs'
    gains against the true worst (docs/benchmarks/conservatism.json)."""
    c = data["conservatism"]
    D = c["designs"]
    ex1, ex2, pe = D.get("ex1_mass_spring"), D.get("ex2_half_car"), D.get("pendulum")
    L = ["**Measured** (`experiments/benchmarks/conservatism.py` -> `docs/benchmarks/conservatism.json`; the "
         f"default designs: Example 1 at lambda = {num(ex1['lam'])} with gamma_effort <= "
         f"{num(ex1['design']['effort']['gamma'], 5)}, Example 2 at lambda = {num(ex2['lam'])}, the pendulum's "
         f"design_spec at lambda = {num(pe['lam'])}; analysis gamma: the same gains fixed, the smallest gamma each "
         "class certifies; true worst: the certificate's Lyapunov solves over the rule pairs and the blended grid; "
         "`MembershipDependent` with Clarabel's default tolerances; the last column: the best class's analysis "
         "gamma over the grid's worst, against the default design gamma over it):", ""]
    cols = [_class_name(*k) for k in _CLASSES] + ["Tanaka, MembershipDependent"]
    L.append("| design, channel | design gamma (default class) | true worst: pairs / grid | " + " | ".join(cols)
             + " | best / grid (default design / grid) |")
    L.append("|---|---|---|" + "---|" * len(cols) + "---|")
    for key, case in D.items():
        md = _md_default(case)
        for ch, des in case["design"].items():
            cells = [_gamma(_row(case["analysis"], rel, ly), ch) for rel, ly in _CLASSES]
            constant = any(r["lyapunov"] == "ParameterDependent()" for r in case["analysis"])
            cells.append(_gamma(md, ch) if md else ("-" if constant else "not run"))
            best = num(case["best_ratio_to_blend"][ch], 5)
            if md:
                best = f"{num(md['channels'][ch]['ratio_to_blend'], 5)} membership, {best} common"
            L.append(f"| {_CASE_NAMES.get(key, key)}, {ch} | {num(des['gamma'], 5)} | {num(des['worst_pair'], 5)} / "
                     f"{num(des['worst_blend'], 5)} | " + " | ".join(cells)
                     + f" | {best} ({num(case['default_ratio_to_blend'][ch], 4)}) |")
    L.append("")
    L += _conservatism_findings(ex1, ex2, pe, dv)
    L += _alternation_lines(ex2, dv)
    return "\n".join(L)


def _alternation_class(row: dict) -> str:
    return f"{row['relaxation']}, {row['lyapunov']}".replace("()", "")


def _alternation_lines(ex2: dict, dv: Derived) -> list[str]:
    """Example 2's alternating gain and Lyapunov steps (`conservatism.py --alternation-only`, the
    rows "alternation" of the JSON): one table row per round and class, then the results."""
    rows = ex2.get("alternation") or []
    if not rows:
        return []
    today = rows[0]["today_sum"]
    L = ["", f"Example 2 with the alternating gain and Lyapunov steps (`Specification(alternations="
         f"{rows[0]['alternations']})`, `conservatism.py --alternation-only`; round 0 is the X-step of the design "
         "SDP's gains in the class, each later round a centred K-step then an X-step; gammas: the X-step's analysis "
         "LMI of that round's gains; true worst: those gains' blended grid; seconds: centring and K-step / X-step):",
         "", "| class | round | ride | constraint | sum (vs the default design, "
         f"{num(today, 4)}) | ride / its grid worst | constraint / its grid worst | s: K-step / X-step | taken |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        name = _alternation_class(r)
        for x in r["rounds"]:
            if "gamma" not in x:
                L.append(f"| {name} | {x['round']} | no point | | | | | {num(x['k_step_seconds'])} / - | no |")
                continue
            g, q = x["gamma"], x["ratio_to_blend"]
            L.append(f"| {name} | {x['round']} | {num(g['ride'], 5)} | {num(g['constraint'], 5)} | "
                     f"{num(x['sum'], 5)} ({dv.pct(x['sum'], today)}) | {num(q['ride'], 5)} | "
                     f"{num(q['constraint'], 5)} | {num(x['k_step_seconds'])} / {num(x['x_step_seconds'])} | "
                     f"{num(bool(x['taken']))} |")
    L.append("")
    for r in rows:
        ch = r["channels"]
        L.append(f"- {_alternation_class(r)}: {r['taken']} round(s) taken ({r['stopped']}); "
                 f"the returned design ({_cert(r)}) certifies ride {num(ch['ride']['gamma'], 5)} and constraint "
                 f"{num(ch['constraint']['gamma'], 5)}, a sum {dv.pct(r['sum'], today)} against the default design "
                 f"certificate's {num(today, 4)} (the design SDP of this class: "
                 f"{num(sum(r['start_gamma'].values()), 4)}), {num(ch['ride']['ratio_to_blend'], 4)}x and "
                 f"{num(ch['constraint']['ratio_to_blend'], 4)}x of its own loops' blended worst "
                 f"({num(ch['ride']['worst_blend'], 5)} / {num(ch['constraint']['worst_blend'], 5)}); Lemma 3 residual "
                 f"{num(r['lemma3_residual_max'], 2)}; {num(r['seconds'])} s in all, {num(r['alternation_seconds'])} s "
                 "of them alternating.")
    return L


def _same(values: list[float]) -> bool:
    return len({num(v, 5) for v in values}) == 1


def _conservatism_findings(ex1: dict, ex2: dict, pe: dict, dv: Derived) -> list[str]:
    L = []
    an2 = ex2["analysis"]
    ep, tpd, p1pd = (_row(an2, "EveryPair()", "Common()"), _row(an2, "Tanaka()", "ParameterDependent()"),
                     _row(an2, "Polya(degree=1)", "ParameterDependent()"))
    common = [r for r in an2 if r["lyapunov"] == "Common()" and r["relaxation"] != "EveryPair()"]
    stops = all(_same([r["channels"][ch]["gamma"] for r in common]) for ch in ("ride", "constraint"))
    tan = _row(an2, "Tanaka()", "Common()")
    rb = {ch: {k: r["channels"][ch]["ratio_to_blend"] for k, r in (("ep", ep), ("t", tpd), ("p1", p1pd))}
          for ch in ("ride", "constraint")}
    line = (f"- Example 2: with `Tanaka()` and `ParameterDependent()` the analysis is within {num(rb['ride']['t'], 5)}x "
            f"(ride) and {num(rb['constraint']['t'], 5)}x (constraint) of the blended grid's true worst (`Polya(1)`: "
            f"{num(rb['constraint']['p1'], 5)}x), against {num(rb['ride']['ep'], 4)}x and "
            f"{num(rb['constraint']['ep'], 4)}x for the default analysis class: the common X binds there, not the "
            "relaxation")
    line += (f" (every common-X relaxation stops at {num(tan['channels']['ride']['gamma'], 4)} / "
             f"{num(tan['channels']['constraint']['gamma'], 4)})." if stops else ".")
    pdd = (ex2.get("parameter_dependent_design") or [{}])[0]
    dflt = pdd.get("default_sum")
    if dflt:
        s = tpd["channels"]["ride"]["gamma"] + tpd["channels"]["constraint"]["gamma"]
        line += (f" Re-certifying the default design's gains this way gives a certified ride + constraint of "
                 f"{dv(s, 4)} ({dv.pct(s, dflt)} against the default design certificate, {num(dflt, 4)}; "
                 f"{_cert(tpd)}).")
    L.append(line)
    e1 = {k: _row(ex1["analysis"], k, "Common()") for k in ("EveryPair()", "Tanaka()")}
    p = {k: _row(pe["analysis"], k, "Common()") for k in ("EveryPair()", "Tanaka()")}
    pc = [r["channels"]["angle"]["gamma"] for r in pe["analysis"] if r["relaxation"] != "EveryPair()"]
    L.append(f"- Example 1 and the pendulum have state premises, so `ParameterDependent()` does not apply: with a "
             f"common X the best ratio is {num(ex1['best_ratio_to_blend']['z'], 3)}x (Example 1, z: every pair "
             f"{num(e1['EveryPair()']['channels']['z']['gamma'], 5)}, `Tanaka()` "
             f"{num(e1['Tanaka()']['channels']['z']['gamma'], 5)}) and {num(pe['best_ratio_to_blend']['angle'], 4)}x "
             f"(pendulum, angle: `Tanaka()` gives {num(p['Tanaka()']['channels']['angle']['gamma'], 5)}"
             + (", as every relaxation does," if _same(pc) else ",")
             + f" against {num(p['EveryPair()']['channels']['angle']['gamma'], 5)} for every pair). What binds "
             "there is the one X.")
    md = _md_default(pe)
    if md:
        L.append(_membership_findings(pe, md, dv))
    if pdd:
        ch = pdd["channels"]
        dsg = ex2["design"]
        L.append(f"- `ParameterDependent()` in the design (Example 2, form (c), `Tanaka()` over (plant, Lyapunov) for "
                 f"each gain rule, {pdd['n_psd']} PSD blocks, {num(pdd['seconds'])} s against "
                 f"{num(ex2['design_seconds'])} s for the default in the same run; {_cert(pdd)}): ride "
                 f"{num(ch['ride']['gamma'], 4)} and constraint {num(ch['constraint']['gamma'], 4)}, a certified sum "
                 f"{dv(-100 * pdd['sum_change'], 2)}% "
                 + ("below" if pdd["sum_change"] < 0 else "above")
                 + f" the default's {num(pdd['default_sum'], 4)}, {num(ch['ride']['ratio_to_blend'], 3)}x and "
                 f"{num(ch['constraint']['ratio_to_blend'], 3)}x of their own loops' blended worst (default "
                 f"{num(dsg['ride']['ratio_to_blend'], 3)}x and {num(dsg['constraint']['ratio_to_blend'], 3)}x). Its "
                 f"loops are about as good as the default's (blended worst {num(ch['ride']['worst_blend'], 4)} / "
                 f"{num(ch['constraint']['worst_blend'], 4)}, default {num(dsg['ride']['worst_blend'], 4)} / "
                 f"{num(dsg['constraint']['worst_blend'], 4)}); the design LMI's conservatism is in the slack of "
                 "form (c), not in X.")
    return L


def _membership_findings(pe: dict, md: dict, dv: Derived) -> str:
    """The pendulum's MembershipDependent rows (`conservatism.py --membership-only`)."""
    rows = pe["membership"]
    req, reg = md["region"]["request"], md["region"]
    box = req["initial_set"]["box"]
    m = re.search(r"over (\d+) points", md.get("rate_source", ""))
    phi = ", ".join(num(v, 3) for v in md["rate_bounds"])
    ang = md["channels"]["angle"]
    tan_c = _row(pe["analysis"], "Tanaka()", "Common()")
    ep_c = _row(pe["analysis"], "EveryPair()", "Common()")
    conds = md["n_blocks_per_channel"] / md["n_rate_vertices"]
    text = (f"- The pendulum with `MembershipDependent()` (`conservatism.py --membership-only`, the rows "
            f"\"membership\" of the JSON): the rates sampled on the invariant ellipsoid of the region certificate "
            f"for |theta|, |theta'| <= {num(max(box['hi']))} and a gust |w(t)| <= {num(req['disturbance']['size'])} "
            f"rad/s^2 (section 15; face ratio {num(max(reg['face_ratios']))}"
            + (f"; {m.group(1)} sampled points" if m else "")
            + f") are phi = ({phi}) 1/s ({md['n_rate_vertices']} vertices of D). With `Tanaka()` "
            f"({dv(conds, 3)} conditions x {md['n_rate_vertices']} vertices = {md['n_blocks_per_channel']} blocks "
            f"per channel) the angle gamma is {num(ang['gamma'], 5)}, **{num(ang['ratio_to_blend'], 5)}x** the "
            f"blended grid's true worst (common X: {num(tan_c['channels']['angle']['ratio_to_blend'], 4)}x), effort "
            f"{num(md['channels']['effort']['ratio_to_blend'], 5)}x; {num(md['seconds'], 2)} s for both channels "
            f"with the region and the rates (Clarabel, the default; the common-X analysis: "
            f"{num(tan_c['seconds'], 2)} s); {_cert({'verified': md.get('verified') in (True, 'True')})}.")
    ipm = next((r for r in rows if r["relaxation"] == "Tanaka()" and r["solver"] == "ipm"), None)
    tight = next((r for r in rows if r["relaxation"] == "Tanaka()" and r["solver"] == "clarabel"
                  and r["solver_options"] != "default"), None)
    if ipm and tight:
        ti = tight["channels"]["angle"]
        text += (f" On the same SDP the interior-point solver (`IPM(tol=1e-9)`) reaches "
                 f"{num(ipm['channels']['angle']['gamma'], 5)} and Clarabel at tight tolerances "
                 f"(`Clarabel(tol_gap_abs=1e-12, tol_gap_rel=1e-10, max_iter=500)`) {num(ti['gamma'], 5)} "
                 f"(**{num(ti['ratio_to_blend'], 5)}x**): Clarabel's default tolerances stop "
                 f"{dv(100 * (ang['gamma'] / ti['gamma'] - 1), 2)}% above the tight value there.")
        p1d = _md_default(pe, "Polya(degree=1)")
        p1t = next((r for r in rows if r["relaxation"] == "Polya(degree=1)" and r["solver_options"] != "default"), None)
        if p1d and p1t:
            text += (f" So does `Polya(1)`: {num(p1d['channels']['angle']['gamma'], 5)} at the defaults, "
                     f"{num(p1t['channels']['angle']['gamma'], 5)} tight (`Tanaka()` tight: {num(ti['gamma'], 5)}).")
    epm = _md_default(pe, "EveryPair()")
    if epm:
        text += (f" With `EveryPair()` the membership-dependent gamma is {num(epm['channels']['angle']['gamma'], 5)} "
                 f"(common: {num(ep_c['channels']['angle']['gamma'], 5)}): each block Phi_ijk alone must hold for "
                 "every Lyapunov index k, so every P_k must serve every pair loop, and the relaxation binds.")
    return text + (" This certificate is narrower than the common X's: free responses (w = 0) that stay in that "
                   "ellipsoid, with sampled rates.")


def method_conservatism_cost(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 14: the analysis SDP's cost per class on Example 2 and on the
    16-rule model (docs/benchmarks/conservatism.json)."""
    c = data["conservatism"]
    cost, D = c["cost"], c["designs"]
    r8, r16 = cost["ex2_8_rules"], cost.get("rules_16", {})
    a16 = r16.get("analysis", [])
    ep16 = _row(a16, "EveryPair()", "Common()")
    L = ["Cost of the analysis SDP (both channels, one wall time each, shared machine; "
         "`docs/benchmarks/conservatism.json`):", "",
         "| class | Ex. 2 (8 rules): blocks / channel | wall s | / EveryPair | 16 rules: blocks / channel | wall s | "
         "/ EveryPair | 16 rules: ride gamma |", "|---|---|---|---|---|---|---|---|"]
    for r in r8:
        rel, ly = r["relaxation"], r["lyapunov"]
        s = _row(a16, rel, ly)
        right = ("- | - | - | -" if s is None else
                 f"{s['n_blocks_per_channel']} | {num(s['seconds'], 2)} | {dv(s['seconds'] / ep16['seconds'], 2)} | "
                 f"{_gamma(s, 'ride')}")
        L.append(f"| {rel}, {ly} | {r['n_blocks_per_channel']} | {num(r['seconds'], 3)} | {num(r['time_ratio'], 2)} | "
                 f"{right} |")
    L.append("")
    deg = cost["largest_polya_degree_within_5x"]
    pol = {int(re.search(r"\d+", r["relaxation"]).group()): r for r in r8
           if r["relaxation"].startswith("Polya") and r["lyapunov"] == "Common()"}
    text = (f"`Polya({deg})` is the largest degree within five times `EveryPair()`'s time on Example 2 "
            f"({num(pol[deg]['time_ratio'], 2)}x" if deg in pol else f"`Polya` degree {deg} is the largest within "
            "five times `EveryPair()`'s time on Example 2 (")
    if deg + 1 in pol:
        text += f"; degree {deg + 1}: {num(pol[deg + 1]['time_ratio'], 2)}x"
    text += ")"
    gained = all(_same([r["channels"][ch]["gamma"] for r in case["analysis"]
                        if r["lyapunov"] == "Common()" and r["relaxation"] != "EveryPair()"])
                 for case in D.values() for ch in case["design"])
    text += (" and gained nothing over `Tanaka()` on the shipped plants (the same gamma to five digits)."
             if gained else ".")
    p16 = {int(re.search(r"\d+", r["relaxation"]).group()): r for r in a16
           if r["relaxation"].startswith("Polya") and r["lyapunov"] == "Common()"}
    if ep16 and 1 in p16:
        ratio = p16[1]["seconds"] / ep16["seconds"]
        text += (f" On the 16-rule model (the half-car with the front damping as a fourth premise, "
                 f"experiments/benchmarks/design.py's rules_model(16)) `Polya(1)` takes {dv(ratio, 2)}x")
        text += (", so no Polya degree of one or more stays within five times there." if ratio > 5 else ".")
    t16 = _row(a16, "Tanaka()", "ParameterDependent()")
    if t16 and ep16:
        d16 = r16["design"]["ride"]
        text += (f" On that model too `Tanaka()` with `ParameterDependent()` certifies ride {_gamma(t16, 'ride')} "
                 f"against a blended worst of {num(d16['worst_blend'], 5)} (its design's gamma: "
                 f"{num(d16['gamma'], 5)}; common X, every pair: {_gamma(ep16, 'ride')}), at "
                 f"{dv(t16['seconds'] / ep16['seconds'], 2)}x the time.")
    L.append(text)
    return "\n".join(L)


#: block name -> (rendering, source names)
BLOCKS: dict[str, tuple[Callable[[dict, Derived], str], tuple[str, ...]]] = {
    "headline": (headline, ("summary", "simulate", "sweep", "grad", "saturation", "compile", "refine_step",
                            "suite")),
    "reproduce-timings": (reproduce_timings, ("summary",)),
    "reproduce-designs": (reproduce_designs, ("summary", "paper")),
    "reproduce-findings": (reproduce_findings, ("summary",)),
    "method-refined-half-car": (method_refined_half_car, ("summary", "refine_step")),
    "method-peak-scan": (method_peak_scan, ("summary",)),
    "method-peak-simulated": (method_peak_simulated, ("summary",)),
    "method-conservatism": (method_conservatism, ("conservatism",)),
    "method-conservatism-cost": (method_conservatism_cost, ("conservatism",)),
}
BLOCKS.update(BLOCKS_M13)  # METHOD section 13's blocks, defined beside method_refined_half_car


def render(name: str) -> tuple[str, dict, list[float]]:
    """Block `name`'s Markdown, its parsed sources and the numbers the rendering derived."""
    fn, sources = BLOCKS[name]
    data = {n: load(n) for n in sources}
    dv = Derived()
    text = fn(data, dv)
    return text, data, dv.values


def regenerate(text: str) -> str:
    """`text` with every numbers block written again."""
    return MARKER.sub(lambda m: m.group(1) + "\n" + render(m.group(2))[0] + "\n\n" + m.group(4), text)


def leaves(obj) -> list[float]:
    """Every number in a parsed JSON value (booleans excluded)."""
    if isinstance(obj, bool):
        return []
    if isinstance(obj, (int, float)):
        return [float(obj)] if math.isfinite(obj) else []
    if isinstance(obj, dict):
        return [x for v in obj.values() for x in leaves(v)]
    if isinstance(obj, list):
        return [x for v in obj for x in leaves(v)]
    return []


# ---------------------------------------------------------------- docs/OWN_PLANT.md (docs/results/own_plant.json)
SOURCES["own_plant"] = "docs/results/own_plant.json"


def _own_run(o: dict) -> str:
    return f"`experiments/own_plant_guide.py`, its run of `{o['date'][:10]}` in `docs/results/own_plant.json`"


def own_plant_exactness(data: dict, dv: Derived) -> str:
    """docs/OWN_PLANT.md section 2: the exactness figures and premise bounds of the guide's plant."""
    o = data["own_plant"]
    e = o["exactness"]
    bounds = ", ".join(f"{k} in [{num(lo, 4)}, {num(hi, 4)}]" for k, (lo, hi) in e["bounds"].items())
    return (f"On the guide's plant ({_own_run(o)}) the check on {e['n_points']} points gives "
            f"{num(e['matrices_max_rel_error'], 2)} for the matrices and {num(e['vector_field_max_rel_error'], 2)} "
            f"for the vector field, and the premise bounds are {bounds}.")


def own_plant_region_size(data: dict, dv: Derived) -> str:
    """docs/OWN_PLANT.md section 3: which theta_max the default design certifies."""
    o = data["own_plant"]
    r = o["region_sizes"]
    parts = []
    for th, row in r["theta_max"].items():
        if row["status"] == "solved":
            parts.append(f"`theta_max` = {th}: {'certified' if row['verified'] else 'solved, not certified'} "
                         f"with effort gamma {num(row['gamma_effort'], 2)}")
        else:
            parts.append(f"`theta_max` = {th}: infeasible")
    return (f"For the pendulum (default box, lambda = {num(r['lam'])}, effort bound {num(r['effort_bound'])}; "
            f"{_own_run(o)}): " + "; ".join(parts) + ".")


def own_plant_peak(data: dict, dv: Derived) -> str:
    """docs/OWN_PLANT.md section 3: the peak design's certificate and its simulated peaks."""
    o = data["own_plant"]
    p = o["peak"]
    sim = p["simulated"]
    return (f"Here ({_own_run(o)}): effort gain {num(p['gamma_effort'])} {_cert(p)} (pairs "
            f"{num(p['worst_pair_effort'])}), |u| <= {num(p['input_bound_N'], 4)} N "
            f"{'certified' if p['verified'] else 'not certified'}. Over {p['cases']} cases of the uncertain box, "
            f"the calm plant started in the set peaks at {num(sim['pdc']['peak_u_N'], 4)} N with PDC and "
            f"{num(sim['smc']['peak_u_N'], 4)} N with the sliding-mode law."
            + (f" The switching term's share of the sliding-mode command, max_t |u - u_eq| / max_t |u| per case, "
               f"is at most {num(sw['max_percent'], 2)}% (median {num(sw['median_percent'], 2)}%), without a gust; "
               f"the equivalent-control part alone peaks at {num(sw['peak_u_eq_N'], 4)} N."
               if (sw := sim["smc"].get("switching_share")) else ""))


def own_plant_peak_infeasible(data: dict, dv: Derived) -> str:
    """docs/OWN_PLANT.md section 3: the error of an input bound no design of the form reaches."""
    o = data["own_plant"]
    q = o["peak_infeasible"]
    if q["feasible"]:
        return (f"With `input_bound={num(q['input_bound'])}` the design was feasible on this run "
                f"({_own_run(o)}): |u| <= {num(q['mu'])} N, {_cert(q)}.")
    msg = q["error"]
    i = msg.find("the smallest achievable")
    ph = re.search(r"phase one reached [\d.]+", msg)
    excerpt = msg[max(i, 0):ph.end() if ph else len(msg)]
    text = (f"With `input_bound={num(q['input_bound'])}` the error ends ({_own_run(o)}):\n\n"
            + "\n".join("    " + ln for ln in _wrap("... " + excerpt + " ...", 92)))
    if "phase_one" in q:
        text += (f"\n\nRead it as: with the effort bound kept at 1, no design of this form certifies less than "
                 f"{num(q['input_bound'])} N x sqrt({num(q['phase_one'], 4)}) = "
                 f"{dv(q['input_bound'] * math.sqrt(q['phase_one']), 2)} N on this initial set.")
    return text


def _wrap(text: str, width: int) -> list[str]:
    lines, cur = [], ""
    for w in text.split():
        if cur and len(cur) + 1 + len(w) > width:
            lines.append(cur)
            cur = w
        else:
            cur = f"{cur} {w}" if cur else w
    return lines + ([cur] if cur else [])


def own_plant_region(data: dict, dv: Derived) -> str:
    """docs/OWN_PLANT.md section 3: the region-of-validity certificate and its cross-check."""
    o = data["own_plant"]
    r = o["region"]
    ins, out = r["certified_box"], r["twice_certified_box"]
    return (f"The largest certified box is {num(r['largest_scale'])} x the declared one and the largest certified "
            f"gust from the declared box {num(r['largest_disturbance'])} rad/s^2 ({_cert(r)}). Measured on "
            f"{r['cases']} cases ({_own_run(o)}; the block above, t1 = {num(r['t1'])} s): "
            f"{'none' if ins['left'] == 0 else ins['left']} of {ins['n']} "
            f"{'leaves' if ins['left'] <= 1 else 'leave'} from the certified box (the worst reaches "
            f"{num(ins['worst_ratio'])} of theta_max), {out['left']} of {out['n']} from twice it.")


def own_plant_limits(data: dict, dv: Derived) -> str:
    """docs/OWN_PLANT.md, actuator limits: the H2 design of section 7 under a 40 N and a 30 N limit."""
    o = data["own_plant"]
    a, pk = o["actuator_limits"], o["peak"]
    free, l40, l30 = a["none"], a["40"], a["30"]

    def fate(row):
        return ("it leaves the region where the T-S model holds (`left_region`)" if row["left_region"]
                else "it stays in the region")

    return (f"From {num(a['x0'][0])} rad this design commands {num(free['u0_commanded_N'])} N at t = 0 "
            f"({_own_run(o)}): it is the H2 design of section 7, not the peak design of section 3, so nothing "
            f"bounds its command, and the {num(pk['input_bound_asked_N'])} N motor of section 3 would clip it at "
            f"the start (the peak design, certified at {num(pk['input_bound_N'], 4)} N from the same initial set, "
            f"never reaches that limit). To see what saturation does, take smaller motors than section 3's. "
            f"With a {num(l40['limit_N'])} N limit the command is at the limit until "
            f"t = {num(l40['last_saturated_s'], 2)} s ({num(l40['saturated_percent'], 2)}% of the "
            f"{num(a['horizon_s'])} s horizon); {fate(l40)}, its peak |theta| is {num(l40['max_abs_theta_rad'])} "
            f"rad and its reaching time (`metrics`' `reaching_time`) is {num(l40['reaching_time_s'])} s (without a limit: "
            f"{num(free['reaching_time_s'])} s). With {num(l30['limit_N'])} N the pendulum falls: {fate(l30)}, "
            f"the angle reaches {num(l30['max_abs_theta_rad'])} rad and the clipped command stays at its limit for "
            f"{num(l30['saturated_percent'], 3)}% of the horizon.")


BLOCKS.update({
    "own-plant-exactness": (own_plant_exactness, ("own_plant",)),
    "own-plant-region-size": (own_plant_region_size, ("own_plant",)),
    "own-plant-peak": (own_plant_peak, ("own_plant",)),
    "own-plant-peak-infeasible": (own_plant_peak_infeasible, ("own_plant",)),
    "own-plant-region": (own_plant_region, ("own_plant",)),
    "own-plant-limits": (own_plant_limits, ("own_plant",)),
})


# ---------------------------------------------------------------- docs/METHOD.md sections 12 and 15
SOURCES.update({n: f"docs/benchmarks/{n}.json" for n in ("peak_dilation", "region_of_validity")})


def method_peak_dilation(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12, form (c): Example 1's effort peak gain at two dilations
    (docs/benchmarks/peak_dilation.json)."""
    e1 = data["peak_dilation"]["example1"]
    s5, s1 = e1["dilation"]["5"], e1["dilation"]["1"]
    return (f"On Example 1 (`python experiments/peak_dilation.py` -> `docs/benchmarks/peak_dilation.json`; the "
            f"effort channel minimized as a peak channel, lambda = {num(e1['lam'])}), s = 5 certifies an effort "
            f"peak gain of {num(s5['gamma_effort'])} ({_cert(s5)}) where s = 1 gives {num(s1['gamma_effort'])} "
            f"({_cert(s1)}); the true worst gains of the two designs' pair loops are {num(s5['worst_pair_effort'])} "
            f"and {num(s1['worst_pair_effort'])}.")


def method_peak_pendulum_gain(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12, form (c)'s conservatism on the pendulum
    (docs/benchmarks/peak_dilation.json)."""
    pe = data["peak_dilation"]["pendulum"]
    fc, cx = pe["form_c"], pe["common_x"]
    return (f"On the pendulum (lambda = {num(pe['lam'])}, the same script), the certified peak gain of the effort "
            f"channel is {num(fc['gamma_effort'])} ({_cert(fc)}), against a common-X bound of "
            f"{num(cx['gamma_effort'])} for the same gains (`certify_gains`, form (b); {_cert(cx)}) and a true "
            f"worst of {num(fc['worst_pair_effort'])} over the pair loops ({num(fc['worst_blend_effort'])} over the "
            f"blended grid).")


def method_peak_input_bound(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12: the pendulum's certified input bound against simulated peaks."""
    o = data["own_plant"]
    p = o["peak"]
    sim = p["simulated"]
    hi = p["initial_box"][1]
    return (f"On the pendulum with u_max = {num(p['input_bound_asked_N'])} N and |theta| <= {num(hi[0])}, "
            f"|theta'| <= {num(hi[1])} (docs/OWN_PLANT.md; {_own_run(o)}), {p['cases']} cases of the nonlinear "
            f"plant without a gust peak at {num(sim['pdc']['peak_u_N'], 4)} N with PDC and "
            f"{num(sim['smc']['peak_u_N'], 4)} N with the sliding-mode law (saved times), against the certified "
            f"{num(p['input_bound_N'], 4)} N ({_cert(p)}).")


def method_switching_share(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12: the switching term's measured share of the sliding-mode command."""
    o = data["own_plant"]
    p = o["peak"]
    sim = p["simulated"]
    sw = sim["smc"].get("switching_share")
    if not sw:
        return f"The run ({_own_run(o)}) holds no switching share."
    return (f"The certified bound is {num(p['input_bound_N'], 4)} N; the peak of the equivalent-control part is "
            f"{num(sw['peak_u_eq_N'], 4)} N and of the whole command {num(sim['smc']['peak_u_N'], 4)} N. Per "
            f"case, max_t |u_sw| / max_t |u| has a median of {num(sw['median_percent'], 2)}% and a maximum of "
            f"{num(sw['max_percent'], 2)}% ({p['cases']} cases; {_own_run(o)}).")


def method_region_pendulum(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 15: the pendulum's region certificate and its simulated cross-check
    (docs/benchmarks/region_of_validity.json; the guide's run in docs/results/own_plant.json)."""
    r = data["region_of_validity"]
    pe = r["pendulum"]
    hi = pe["declared_box"][1]
    s = pe["largest_scale"]
    ins, out = pe["certified_box"], pe["twice_certified_box"]
    g = data["own_plant"]["region"]
    return (f"Measured (`python experiments/region_of_validity.py` -> `docs/benchmarks/region_of_validity.json`, "
            f"its run of `{r['date'][:10]}`; the pendulum's default design, declared box |theta|, |theta'| <= "
            f"{num(hi[0])}, gust peak W = {num(pe['disturbance']['size'])} rad/s^2): "
            f"{'certified' if pe['verified'] else '**not certified**'} with face ratio {num(max(pe['face_ratios']))} "
            f"at the line-searched alpha = {num(pe['alpha'])}; largest certified box {num(s)} x the declared one "
            f"(|theta|, |theta'| <= {dv(s * hi[0])}) at W = {num(pe['disturbance']['size'])}, largest certified gust "
            f"{num(pe['largest_disturbance'])} rad/s^2 from the declared box. Of {ins['n']} cases (masses uniform in "
            f"their box, initial states uniform in the largest certified box, its vertices first, the plant's "
            f"sin^2 gust of peak {num(pe['disturbance']['size'])}, PDC law, 5 s), "
            f"{'none leaves' if ins['left'] == 0 else str(ins['left']) + ' leave'} the region (the worst reaches "
            f"{num(ins['worst_ratio'])} of theta_max); from twice that box {out['left']} of {out['n']} do. The "
            f"guide's run (docs/OWN_PLANT.md; {_own_run(data['own_plant'])}) gives {g['certified_box']['left']} of "
            f"{g['certified_box']['n']} and {g['twice_certified_box']['left']} of {g['twice_certified_box']['n']}.")


def method_region_arm(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 15: the flexible arm's certified input bound against its simulated peak."""
    a = data["region_of_validity"]["flexible_arm"]
    lo, hi = a["initial_box"]
    return (f"For the arm it certifies |u| <= {num(a['certified_u'])} N m from the box |q1|, |q2| <= {num(hi[0])} rad, "
            f"|q1'|, |q2'| <= {num(hi[1])} rad/s; the simulated peak over {a['n']} cases from the box is "
            f"{num(a['simulated_peak_u'])} N m (ratio {num(a['ratio'], 3)}; `docs/benchmarks/region_of_validity.json`).")


BLOCKS.update({
    "method-peak-dilation": (method_peak_dilation, ("peak_dilation",)),
    "method-peak-pendulum-gain": (method_peak_pendulum_gain, ("peak_dilation",)),
    "method-peak-input-bound": (method_peak_input_bound, ("own_plant",)),
    "method-switching-share": (method_switching_share, ("own_plant",)),
    "method-region-pendulum": (method_region_pendulum, ("region_of_validity", "own_plant")),
    "method-region-arm": (method_region_arm, ("region_of_validity",)),
})


SOURCES["bump_certificate"] = "docs/benchmarks/bump_certificate.json"


def method_bump_measured(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12: the bump certificate's quick and full configurations
    (docs/benchmarks/bump_certificate.json)."""
    b = data["bump_certificate"]
    L = [f"**Measured** (`python experiments/bump_certificate.py` -> `docs/benchmarks/bump_certificate.json`; the "
         f"shipped lambda = {num(b['lam'])} peak design; wall seconds on a shared 2-core machine, loaded):", "",
         "| configuration | cells (1/ms x 1/muf x 1/mur) | step | stroke | tire load | force | seconds |",
         "|---|---|---|---|---|---|---|"]
    for name, label in (("quick", "quick (`reproduce --quick`)"), ("full", "full")):
        r = b[name]
        m = r["by_metric"]
        step = f"{r['dt']:.0e}".replace("e-0", "e-")
        L.append(f"| {label} | {' x '.join(str(c) for c in r['cells'])} | {step} s | "
                 f"{num(m['max_stroke_ratio'])} | {num(m['max_tire_load_ratio'])} | **{num(m['max_force_ratio'])}** | "
                 f"{num(r['seconds'])} |")
    return "\n".join(L)


_METRICS = (("stroke", "stroke"), ("tire load", "tire load"), ("force", "force"))


def _by_metric(names: list[str], values: list[float]) -> dict[str, float]:
    """The largest of a row list (the order of a record's `rows`) per metric."""
    return {m: max(v for n, v in zip(names, values, strict=True) if key in n) for m, key in _METRICS}


def method_bump_findings(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12: the bump certificate against dense solves and the simulation,
    and its split into the first-order term and the second-order remainder
    (docs/benchmarks/bump_certificate.json)."""
    b = data["bump_certificate"]
    q, f = b["quick"], b["full"]
    names = list(f["rows"])
    both = q["verified"] and f["verified"]
    dense = _by_metric(names, b["dense_worst"])
    at = {**b["dense_corners"], **b["dense_centres"]}
    heavy = max(at, key=lambda k: max(at[k]))
    heaviest = ", the heaviest body" if heavy.startswith("(0.0,") else ""
    pdc, sm = b["simulations"]["PDC"], b["simulations"]["sliding mode"]
    done = all(s["ok_cases"] == s["cases"] for s in (pdc, sm))
    above = sum(s["worst_constraint_ratio"] > f["bound"] for s in (pdc, sm))
    text = ("Both verified" if both else "**Not both verified**") + (
        f"; the energy-to-peak bound of the same design is {num(b['energy_to_peak_bound'])}.")
    if f["verified"] and f["bound"] <= 1:
        text += " Every constraint ratio on the bump is certified <= 1 for the PDC law and every mass of the box."
    text += (f" Dense DOP853 solves of the frozen loops at the {dv(len(b['dense_corners']))} corners of the box and the "
             f"{dv(len(b['dense_centres']))} full-mode cell centres give at most stroke {num(dense['stroke'])}, tire load "
             f"{num(dense['tire load'])}, force {num(dense['force'], 4)} (at the normalized premises {heavy}"
             f"{heaviest}). Over the bump on {b['cases']} mass-box cases the simulation gives "
             f"{num(pdc['worst_constraint_ratio'], 4)} with PDC (stroke {num(pdc['max_stroke_ratio'])}, tire load "
             f"{num(pdc['max_tire_load_ratio'])}) and {num(sm['worst_constraint_ratio'], 4)} with the sliding-mode law, "
             + ("every case finished" if done else "not every case finished")
             + (" and none above the bound." if above == 0 else ", **above the bound**."))
    text += (f" Of the full bound ({num(f['bound'], 4)}), the largest first-order part over the cells is "
             f"{num(f['first_order_worst'])} (pair rows and error pairs mixing one vertex's plant with another's "
             f"gain) and the largest second-order remainder {num(f['remainder'], 2)} (quick: "
             f"{num(q['first_order_worst'])} and {num(q['remainder'], 2)}).")
    cen = max(b["dense_centres"], key=lambda k: max(b["dense_centres"][k]))
    text += (f" At the full-mode cells' centres the exosystem solution's largest ratio is "
             f"{num(f['centre_worst'], 5)} and DOP853's {num(max(b['dense_centres'][cen]), 5)} (at {cen}).")
    return text


BLOCKS.update({"method-bump-measured": (method_bump_measured, ("bump_certificate",)),
               "method-bump-findings": (method_bump_findings, ("bump_certificate",))})


SOURCES["bump_scan"] = "docs/benchmarks/bump_scan.json"


def method_bump_scan(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 12: each scanned peak design's bump bound, the pick in bold, and
    which lambdas it certifies <= 1 (docs/benchmarks/bump_scan.json)."""
    b = data["bump_scan"]
    rows = b["lambda_scan"]
    pick = b["pick_bump_bound"]

    def cell(r):
        v = num(r["bump_bound"]) if r.get("bump_verified") else f"{num(r['bump_bound'])} (not certified)"
        return f"**{v}**" if r["lam"] == pick else v

    ok = [r["lam"] for r in rows if r.get("bump_verified") and r["bump_bound"] <= 1]
    tw = b["pick_true_worst_gain"]
    if ok == [tw]:
        text = (f"Only lambda = {num(tw)}, the scan's pick by the true worst energy-to-peak gain, is certified <= 1 on "
                "the bump")
    elif ok:
        text = (f"lambda = {', '.join(num(v) for v in ok)} {'is' if len(ok) == 1 else 'are'} certified <= 1 on the "
                f"bump (the scan's pick by the true worst energy-to-peak gain: {num(tw)})")
    else:
        text = f"No scanned lambda is certified <= 1 on the bump (the pick by the true worst gain: {num(tw)})"
    text += ("; by the bump bound the pick is the same." if pick == tw else
             f"; by the bump bound the pick is lambda = {num(pick)}.")
    text += (" The bump bound is not an LMI in the gains, so the design does not minimize it; it selects among the "
             "scanned designs.")
    return "\n".join(["| lambda | " + " | ".join(num(r["lam"]) for r in rows) + " |",
                      "|---|" + "---|" * len(rows),
                      "| certified bump bound | " + " | ".join(cell(r) for r in rows) + " |", "", text])


BLOCKS.update({"method-bump-scan": (method_bump_scan, ("bump_scan",))})


# ------------------------------------------- METHOD 13: `tune`'s routes (docs/benchmarks/tune_routes.json)
SOURCES["tune_routes"] = "docs/benchmarks/tune_routes.json"

#: the routes of the `tune` table, in order: (key in the file's rows, the table's name)
_TUNE_ROUTES = (("start", "start (plant's default lambda)"),
                ("gradient_from_start", "gradient from the start"),
                ("gradient_from_feasible", "gradient from the sweep's feasible point (caps: the start's)"),
                ("dense_best", "dense: best of the sweep"),
                ("dense_feasible", "dense: best within the start's gammas"),
                ("dense_refined", "dense: best point refined"))
_TUNE_PLANTS = (("pendulum", "pendulum"), ("half-car", "half-car"))


def _tune_cost(v) -> str:
    return num(v, 4) if isinstance(v, (int, float)) else "-"


def _tune_rows(plant: str, rec: dict) -> list[str]:
    s, rows = rec["settings"], {r["key"]: r for r in rec["rows"]}
    label = f"{plant} ({s['steps']} steps, {s['cases']} / {s['heldout']} cases, {s['n_dense']} lambdas swept)"
    out = []
    for key, name in _TUNE_ROUTES:
        r = rows.get(key)
        if r is None:
            continue
        name = f"**{name}** (tuned)" if rows.get("tuned") and key == f"gradient_{rec['won']}" else name
        gs = ", ".join(f"{c} {num(v, 4)}" for c, v in r["gamma"].items()) or "-"
        ok = {True: "yes", False: "**no**", None: "-"}[r["within_start"]]
        sec = num(r["seconds"]) if r.get("seconds") is not None else "-"
        out.append(f"| {label} | {name} | {num(r['lam'], 4)} | {_tune_cost(r['train_cost'])} | "
                   f"{_tune_cost(r['heldout_cost'])} | {gs} | {ok} | {num(r['sdp_solves'])} | {sec} |")
        label = ""
    return out


def _tune_verdict(name: str, rec: dict, dv: Derived) -> str:
    rows = {r["key"]: r for r in rec["rows"]}
    t, fe = rows.get("tuned"), rows.get("dense_feasible")
    if t is None or fe is None:
        return f"On the {name} the run has no feasible point of the sweep to compare with."
    won = "the run from the start" if rec["won"] == "from_start" else "the run from the feasible point"
    where = ("the start itself (no swept design is certified within the start's gammas with a lower training "
             "cost)" if rec["dense_feasible"]["from"] == "start" else f"the swept design at lambda {num(fe['lam'], 4)}")
    ok = rec["check"]["tuned_within_start"]
    below = rec["check"]["tuned_heldout_at_or_below_dense_feasible"]
    text = (f"On the {name} the sweep's best point within the start's gammas is {where}; the tuned design is "
            f"{won} (the lower training cost), "
            + ("every certified gamma at or below the start's" if ok else "**not within the start's gammas**")
            + f", and its held-out cost {_tune_cost(t['heldout_cost'])} is "
            + ("at or below" if below else "**above**") + f" the feasible point's {_tune_cost(fe['heldout_cost'])} "
            f"({dv.pct(t['heldout_cost'], fe['heldout_cost'])}).")
    ref = rows.get("dense_refined")
    if t.get("seconds") is not None:
        text += (f" The tuned route ran {num(t['sdp_solves'])} SDP solves in {num(t['seconds'])} s"
                 + (" (the sweep that chose its second start included)" if "gradient_from_feasible" in rows else "")
                 + (f"; the sweep with its best point refined, {num(ref['sdp_solves'])} in {num(ref['seconds'])} s."
                    if ref is not None and ref.get("seconds") is not None else "."))
    best = rows.get("dense_best")
    if best is not None and not best["within_start"]:
        over = [c for c, v in best["gamma"].items() if v > rows["start"]["gamma"].get(c, float("inf"))]
        text += (f" The sweep's best point (held-out {_tune_cost(best['heldout_cost'])}) is certified worse than "
                 f"the start on {', '.join(over)}, so it is not a point the gradient route may reach.")
    return text


def method_tune(data: dict, dv: Derived) -> str:
    """docs/METHOD.md section 13, the `tune` paragraph: each plant's routes (the start, the
    gradient runs from the start and from the dense feasible point, the dense route's best,
    best within the start's gammas and refined) and the check of the tuned design against the
    dense feasible point (experiments/tune_routes.py -> docs/benchmarks/tune_routes.json)."""
    tr = data["tune_routes"]
    plants = [(n, tr["plants"][k]) for k, n in _TUNE_PLANTS if k in tr["plants"]]
    commits = sorted({p["git"]["commit"][:10] + (" (uncommitted changes)" if p["git"]["dirty"] else "")
                      for _, p in plants})
    L = ["Measured (`python experiments/tune_routes.py` -> `docs/benchmarks/tune_routes.json`, package "
         f"`{tr['version']}`, commit " + ", ".join(f"`{c}`" for c in commits) + ", on the shared development "
         "machine). Costs are mean costs on one normalization (the start's training means); the tuned design is the "
         "gradient run with the lower training cost, in bold; the gammas are certified by the analysis LMI with the "
         "gains fixed; SDP solves and seconds (compiles included) count what each route ran (the tuned route's: its runs and, for the "
         "second start, the sweep that chose it):", "",
         "| plant (settings) | route | lambda | training cost | held-out cost | certified gammas | every gamma <= "
         "start's | SDP solves | seconds |", "|---|---|---|---|---|---|---|---|---|"]
    for n, p in plants:
        L += _tune_rows(n, p)
    L.append("")
    L.append(" ".join(_tune_verdict(n, p, dv) for n, p in plants)
             + " Wall time of each plant's run: " + ", ".join(f"{n} {num(p['seconds'])} s" for n, p in plants) + ".")
    return "\n".join(L)


BLOCKS.update({"method-tune": (method_tune, ("tune_routes",))})
