"""REPORT.md from summary.json: the paper's numbers and claims beside ours, with the
specification behind each of ours and the reason for each difference."""

from __future__ import annotations

import math

from . import paper


def _f(x, nd=4):
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        if not math.isfinite(x):
            return str(x)
        return f"{x:.{nd}g}"
    return str(x)


def _table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_f(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _bump_lines(pk: dict) -> list[str]:
    """The peak section's lines on the certificate along the bump itself (summary key `bump`)."""
    bp = pk.get("bump")
    if not bp:
        return []
    if bp.get("error"):
        return [f"The certificate along the bump itself failed: {bp['error']}", ""]
    m = bp.get("by_metric", {})
    sims = pk.get("simulations", {})
    pdc = sims.get("peak design, PDC", {}).get("worst_constraint_ratio")
    smc = sims.get("peak design, sliding mode", {}).get("worst_constraint_ratio")
    status = "certified" if bp.get("verified") else "unverified (" + "; ".join(bp.get("reasons", [])) + ")"
    L = [f"Along the bump itself (the road as an exosystem, phase by phase; every constant mass of the box; "
         f"PDC law on the plant with its matched term; docs/METHOD.md, 'The bump itself'): every constraint "
         f"ratio <= {_f(bp.get('bound'))} (stroke {_f(m.get('max_stroke_ratio'))}, tire load "
         f"{_f(m.get('max_tire_load_ratio'))}, force {_f(m.get('max_force_ratio'))}), {status}; "
         f"{'x'.join(str(c) for c in bp.get('cells', []))} mass cells, step {_f(bp.get('dt'))} s, "
         f"{_f(bp.get('seconds'), 3)} s. Its gap to the PDC simulation's worst ratio {_f(pdc)}: the cells' "
         f"centres' own ratios reach {_f(bp.get('centre_worst'))}, the centre trajectories with their "
         f"first-order error over each cell {_f(bp.get('first_order_worst'))}, and the second-order "
         f"remainder adds up to {_f(bp.get('remainder'))}.", ""]
    if bp.get("holds") and isinstance(smc, float) and smc <= 1.0:
        L += [f"**Constraints on the bump: hold, certified** for the PDC law (bound {_f(bp.get('bound'))} "
              f"<= 1 on every ratio, every mass); the sliding-mode law's simulated worst ratio is "
              f"{_f(smc)} (its switching term is not covered by the certificate).", ""]
    return L


def _gamma(rec: dict | None, ch: str):
    return None if rec is None else rec.get("gamma", {}).get(ch)


def _cert(rec: dict | None) -> str:
    if rec is None:
        return "not solved"
    return "certified" if rec.get("verified") else "UNVERIFIED (solver claim only)"


def render(s: dict) -> str:
    e1, e2 = s.get("example1", {}), s.get("example2", {})
    d1, d2 = e1.get("designs", {}), e2.get("designs", {})
    L = [f"# tsfm_jax reproduction report ({'quick' if s['quick'] else 'full'} run)", "",
         f"Run on {s['date']} in {s['seconds']:.0f} s ({s['platform']}; jax {s['versions'].get('jax')}, "
         f"cvxpy {s['versions'].get('cvxpy')}). Every gamma below is a squared H2 bound from the design "
         "LMIs, re-checked a posteriori (LMI margins, Lyapunov H2 norms of every rule pair and of blended "
         "loops, Lemma 3 by singular values); 'certified' means all checks passed on the returned numbers.",
         "", "## The paper's numbers beside ours", ""]
    rows = [
        ["Ex. 1: gamma, one channel z = (X1, X3)", paper.EX1_GAMMA_ONE_CHANNEL,
         _gamma(d1.get("paper_spec"), "z"), _cert(d1.get("paper_spec")),
         d1.get("paper_spec", {}).get("spec", "")
         + f"; max |K| = {_f(d1.get('paper_spec', {}).get('max_abs_K'))} (cheap control, see below)"],
        ["Ex. 1: gamma, z with effort bounded (our well-posed default)", paper.EX1_GAMMA_ONE_CHANNEL,
         _gamma(d1.get("ours"), "z"), _cert(d1.get("ours")), d1.get("ours", {}).get("spec", "")],
        ["Ex. 1: gamma_z1 with gamma_z2 = 2.5891", paper.EX1_GAMMA_Z1,
         _gamma(d1.get("two_channel_paper_spec"), "z1"), _cert(d1.get("two_channel_paper_spec")),
         d1.get("two_channel_paper_spec", {}).get("spec", "")],
        ["Ex. 1: same, effort bounded", paper.EX1_GAMMA_Z1, _gamma(d1.get("two_channel"), "z1"),
         _cert(d1.get("two_channel")), d1.get("two_channel", {}).get("spec", e1.get("errors", {}).get("two_channel", ""))],
        ["Ex. 2: gamma (paper: one channel, 'less than 7.71')", paper.EX2_GAMMA,
         _gamma(d2.get("ours"), "ride"), _cert(d2.get("ours")),
         d2.get("ours", {}).get("spec", "") + f"; gamma_constraint = {_f(_gamma(d2.get('ours'), 'constraint'))}"],
    ]
    L.append(_table(["quantity", "paper", "ours", "certificate", "our specification"], rows))
    worst = [[name, ", ".join(f"{c} {_f(g)} / {_f(rec.get('true_worst_h2sq', {}).get(c))}"
                              for c, g in rec.get("gamma", {}).items())]
             for ex, dd in (("Ex. 1", d1), ("Ex. 2", d2)) for name0, rec in dd.items()
             if "gamma" in rec for name in [f"{ex} {name0}"]]
    L += ["", "Certified bound against the true worst squared H2 norm over every rule pair (i, j) "
          "(Lyapunov equations on the returned gains); the gap is the conservatism of the LMI relaxation:",
          "", _table(["design", "channel: gamma / true worst"], worst)]
    L += ["", "Why they differ:",
          "- Example 1: the paper omits k, ka, c, the masses and the sector region (our choices: "
          "`plants/mass_spring.py`). Its channel z has no input weight, so the H2 infimum is approached "
          "by unbounded gains; the solver's point is certified but its gains reach ~1e6 (max |K| above) and the loop "
          "is too stiff to simulate. We add an effort output u / u_max and bound it: that gamma is the one "
          "our simulations use.",
          "- Example 2: the one-channel problem is degenerate (each D_i is invertible, docs/METHOD.md section 9), "
          "so we minimize ride + constraint channels. Our numbers are squared H2 norms per unit-intensity "
          "white-noise road velocity; the paper's 7.71 is not on this scale and its units are not stated.",
          ""]
    lm = [(name, d.get("lemma3")) for name, d in (("Example 1", d1.get("ours")), ("Example 2", d2.get("ours")))
          if d and d.get("lemma3")]
    if lm:
        L += ["### Eigenvalues at lambda (Lemma 3), re-checked on the returned gains", "",
              _table(["example", "lambda", "holds", "multiplicity per rule (want m)", "max residual", "min gap",
                      "max |eig - lambda|"],
                     [[n, s[k]["lam"], r["ok"], f"{r['multiplicity']} (m = {r['m']})", r["max_residual"],
                       r["min_gap"], max(r["nearest_eig_distance"])] for (n, r), k in
                      zip(lm, ["example1", "example2"][:len(lm)], strict=False)]),
              "", "Lemma 3 holds for each rule's own loop A_j + B1_j K_j, not for cross pairs nor the blend.", ""]
    pg = e2.get("paper_printed_gains")
    if pg:
        L += ["### The paper's printed K and S (Example 2) on our model", "",
              _table(["reading of the garbled print", "max Re eig over rules", "all rules stable",
                      "min |eig - (-30)|"],
                     [[k, v["max_real_part_over_rules"], v["stable_all_rules"], v["min_distance_eig_to_lam"]]
                      for k, v in pg.items()]),
              "", "Neither reading stabilizes our reconstruction or places -30, and S B1 is far from "
              "invertible-normalized: the printout cannot be checked (layout lost, Table 1 missing). Our K and "
              "S are in `example2/design.json`.", ""]
    L += ["## The paper's claims, tested", ""]
    rows = []
    for ex, e in (("Example 1", e1), ("Example 2", e2), ("Example 2, peak design", s.get("example2_peak") or {})):
        for k, c in e.get("claims", {}).items():
            rows.append([ex, c.get("claim") or paper.CLAIMS.get(k, k.replace("_", " ")), c.get("holds"),
                         c.get("evidence", "")])
    L.append(_table(["example", "claim", "holds here", "evidence"], rows))
    pk = s.get("example2_peak")
    if pk:
        L += ["### Example 2's constraint claim with hard (peak) limits", ""]
        if pk.get("error") and not pk.get("simulations"):
            L += [f"The peak design failed: {pk['error']}", ""]
        else:
            sims = pk.get("simulations", {})
            L += [f"Beside the paper's H2 design (lambda = {_f(pk.get('h2_lam'))}): {pk.get('spec', '')}, at "
                  f"lambda = {_f(pk.get('lam'))}. The bump's road energy is "
                  f"||w||_2 = {_f(pk.get('road_energy'))}; a certified energy-to-peak gain gamma bounds every "
                  f"constraint ratio on the bump by gamma ||w||_2 (PDC law, T-S model, from rest).", "",
                  _table(["design", "certified gain", "certified bound on the bump ratios", "bound <= 1",
                          "design s"],
                         [["peak (constraint rows)", pk.get("certified_gain"), pk.get("bound_on_bump"),
                           pk.get("bound_holds"), (pk.get("design_seconds") or {}).get("peak")],
                          ["H2 design", None, None, None, (pk.get("design_seconds") or {}).get("h2")]]), "",
                  _table(["simulated over the bump", "cases", "finished", "max stroke", "max tire load",
                          "max force", "worst ratio"],
                         [[k, v.get("cases"), v.get("ok_cases"), v.get("max_stroke_ratio"),
                           v.get("max_tire_load_ratio"), v.get("max_force_ratio"), v.get("worst_constraint_ratio")]
                          for k, v in sims.items()]), ""]
            L += _bump_lines(pk)
            scan = pk.get("lambda_scan")
            if scan:
                L += [f"The peak design's lambda: the scan below, one peak design per lambda; the smallest true "
                      f"worst gain (Gramians of the rule pairs and the blended loops) is at lambda = "
                      f"{_f(pk.get('lambda_scan_pick'))}; the smallest certified bound along the bump "
                      f"(quick cells) at lambda = {_f(pk.get('lambda_scan_bump_pick'))}.", "",
                      _table(["lambda", "certified gain", "true worst gain", "verified", "bump bound (quick)",
                              "design s"],
                             [[r["lam"], r.get("certified_gain"), r.get("true_worst_gain"),
                               r.get("verified", r.get("error")), r.get("bump_bound"), r.get("seconds")]
                              for r in scan]), ""]
            if not pk.get("bound_holds"):
                tw, b = pk.get("true_worst_gain"), pk.get("bound")
                along = (" The certificate along the bump itself (above) does not have this limit."
                         if pk.get("bump_bound_holds") else "")
                own = (f", and the design's own loops (true worst gain {_f(tw)}) are above it too, so no "
                       "certificate of this kind can reach it for this design"
                       if isinstance(tw, float) and isinstance(b, float) and tw > b else "")
                L += [f"The energy-to-peak bound does not reach 1: the smallest certifiable gain is "
                      f"{_f(pk.get('certified_gain'))} against the {_f(b)} that ratio <= 1 on "
                      f"the bump needs{own}. It bounds the worst road input of the bump's energy, not only "
                      "the bump. "
                      "The sliding-mode law's switching term and the plant's matched term are not covered by "
                      f"it (docs/METHOD.md, 'Peak limits').{along}", ""]
    L += ["", "Comparisons with [30] use our reconstruction of it (`baselines/`): an H-infinity PDC LMI "
          "with an integral-type adaptive sliding mode term. The paper gives neither [30]'s matrices nor "
          "its LMIs, so a 'no' there is about that reconstruction.", ""]
    for ex, key, e in (("Example 1 (regulation from X(0))", "regulation", e1), ("Example 2 (bump)", "bump", e2)):
        sims = e.get("simulations", {}).get(key)
        if not sims:
            continue
        cols = ["control_energy", "u_peak", "chattering", "reaching_time"]
        cols += (["rms_heave", "rms_pitch", "max_stroke_ratio", "max_tire_load_ratio", "max_force_ratio"]
                 if key == "bump" else ["tracking_ise", "final_error"])
        L += [f"### {ex}", "", _table(["run"] + cols + ["status"],
                                      [[k] + [v.get(c) for c in cols] + [v.get("status")] for k, v in sims.items()]), ""]
    sw = [(ex, e.get("switch_forms")) for ex, e in
          (("Example 1 (regulation from X(0))", e1), ("Example 2 (bump)", e2))]
    sw = [(ex, v) for ex, v in sw if v and len(v) == 2]
    if sw:
        def pair(v, k):
            a, b = (v[n].get(k) for n in v)
            return f"{_f(a)} / {_f(b)}"

        (n1, n2) = next(iter(sw))[1].keys()
        L += [f"### Switching law: {n1} against {n2}", "",
              "Same design, boundary-layer width and horizon; each cell is default / blended "
              "(docs/READING.md #17).", "",
              _table(["example", "control_energy", "u_peak", "chattering", "reaching_time", "main figure",
                      "status"],
                     [[ex, pair(v, "control_energy"), pair(v, "u_peak"), pair(v, "chattering"),
                       pair(v, "reaching_time"),
                       ("RMS heave " + pair(v, "rms_heave") + ", worst constraint ratio "
                        + pair(v, "worst_constraint_ratio")) if "rms_heave" in next(iter(v.values()))
                       else "final error " + pair(v, "final_error"),
                       " / ".join(str(x.get("status")) for x in v.values())] for ex, v in sw]), ""]
    if "tracking" in e1.get("simulations", {}):
        tr = e1["simulations"]["tracking"]
        L += ["### Example 1, output tracking (eqs. (60)-(75)), reference X1_ref = 0.3 sin(0.5 t)", "",
              _table(["run", "ise_X1", "tracking_ise", "final_error", "reaching_time", "control_energy", "status"],
                     [[k, v.get("ise_X1"), v.get("tracking_ise"), v.get("final_error"), v.get("reaching_time"),
                       v.get("control_energy"), v.get("status")] for k, v in tr.items()]), ""]
    L += ["## Beyond the paper (Example 2)", ""]
    if e2.get("lambda_sweep"):
        L += ["### lambda sweep (certified gamma and bump response)", "",
              _table(["lambda", "gamma_ride", "gamma_constraint", "certified", "RMS heave", "RMS pitch",
                      "worst constraint ratio"],
                     [[r["lam"], r.get("gamma", {}).get("ride"), r.get("gamma", {}).get("constraint"),
                       r.get("verified"), r.get("rms_heave"), r.get("rms_pitch"), r.get("worst_constraint_ratio")]
                      if "gamma" in r else [r["lam"], "failed: " + r.get("error", "")[:80], None, None, None, None, None]
                      for r in e2["lambda_sweep"]]),
              "", "The assigned eigenvalue dominates ride comfort: a fast lambda forces large gains on the "
              "sliding dynamics and costs acceleration; the paper's -30 is not a good choice for this model.", ""]
    if e2.get("load_grid"):
        g = e2["load_grid"]
        L += [f"### Load sweep over the mass box (grid {len(g['ms'])} x {len(g['muf'])} in (ms, muf), "
              f"mur = {g['mur']}); premise mis-estimation", "",
              _table(["law", "cases", "mean RMS heave", "max RMS heave", "max worst constraint ratio",
                      "failed", "left region"],
                     [[k, v["cases"], v["rms_heave_mean"], v["rms_heave_max"], v["worst_constraint_ratio_max"],
                       v["failed_cases"], v["left_region_cases"]] for k, v in g["summary"].items()]), ""]
    if e2.get("load_uniform"):
        u = e2["load_uniform"]
        L += [f"Uniform draws over the whole (ms, muf, mur) box: {u['cases']} cases (seed {u['seed']}), "
              f"{u['ok_cases']} ok; mean RMS heave {_f(u['rms_heave_mean'])}, 95th percentile "
              f"{_f(u['rms_heave_p95'])}; worst constraint ratio {_f(u['worst_constraint_ratio_max'])}; "
              f"fraction of cases with a ratio > 1: {_f(u['fraction_violating'])}.", ""]
    if s.get("refined"):
        r = s["refined"]
        L += ["### Refined gains (gradient refinement of the free H/L/F entries)", ""]
        unc0 = r.get("uncapped") or {}
        if "error" in r:
            L.append(f"The certified refinement failed: {r['error']}")
            if unc0 and "error" not in unc0:
                L += ["", f"The uncapped refinement (for comparison, not certified by construction): held-out cost "
                      f"{_f(unc0.get('heldout_before'))} -> {_f(unc0.get('heldout_after'))}; analysis-LMI gammas "
                      f"{unc0.get('gamma_before')} -> {unc0.get('gamma_after')}; certificate of the refined gains: "
                      f"{'verified' if unc0.get('verified_after') else 'UNVERIFIED'}."]
        else:
            cert = r.get("certificate", {})

            def gam(g):
                return ", ".join(f"{k} {_f(v)}" for k, v in (g or {}).items())

            def ver(c):
                return "certified" if c.get("verified") else "UNVERIFIED"

            guard = f" every pair loop kept left of -{r['stab_margin']:g}." if r.get("stab_margin") else ""
            unc = r.get("uncapped") or {}
            rows = [["LMI design", r.get("heldout_before"), gam(r.get("gamma_before")), ver(cert.get("before", {}))],
                    [f"refined, {r.get('mode', 'certified')}", r.get("heldout_after"), gam(r.get("gamma_after")),
                     ver(cert.get("after", {}))]]
            if unc and "error" not in unc:
                rows.append(["refined, uncapped (for comparison)", unc.get("heldout_after"),
                             gam(unc.get("gamma_after")), ver((unc.get("certificate") or {}).get("after", {}))])
            L += [f"{r['steps']} Adam steps on {r['cases']} training load cases; {r['heldout_cases']} held-out "
                  f"cases;{guard} The certified run keeps every channel's analysis-LMI gamma at or below its "
                  f"cap (caps: {gam(r.get('caps'))}) at every accepted step; the uncapped run does not.",
                  "", _table(["", "held-out mean cost", "certified gamma (analysis LMI, K fixed)", "certificate"],
                             rows), ""]
            rej = r.get("rejected") or {}
            if rej:
                L += ["Rejected steps of the certified run: " + ", ".join(f"{k} {v}" for k, v in rej.items()) + "."]
            if r.get("notes"):
                L += ["Notes: " + "; ".join(r["notes"]) + "."]
            if unc.get("error"):
                L += [f"The uncapped comparison failed: {unc['error']}"]
            L += ["", r.get("note", "")]
            after = cert.get("after") or {}
            if not after.get("verified"):
                L += ["", "The refined gains are NOT certified: " + "; ".join(after.get("reasons") or ["not checked"])
                      + ". They are reported as refined, not as certified."]
            gb, ga = r.get("gamma_before") or {}, r.get("gamma_after") or {}
            worse = [f"{c} from {_f(gb[c])} to {_f(ga[c])}" for c in ga if c in gb and ga[c] > gb[c] * (1 + 1e-6)]
            if worse:
                L += ["", "The certified bound grew for " + "; ".join(worse) + ": the caps did not hold, which "
                      "a certified run must not do (an error of the package, please report it)."]
            if r.get("bump"):
                b = r["bump"]
                L += ["", "Nominal bump response of the refined gains (same law, width, horizon as above): "
                      f"RMS heave {_f(b['rms_heave'])}, RMS pitch {_f(b['rms_pitch'])}, stroke "
                      f"{_f(b['max_stroke_ratio'])}, tire load {_f(b['max_tire_load_ratio'])}, force "
                      f"{_f(b['max_force_ratio'])}, status {b['status']}."]
        L.append("")
    errs = {f"{ex}: {k}": v for ex, e in (("example1", e1), ("example2", e2))
            for k, v in e.get("errors", {}).items() if not k.endswith("_trace")}
    if errs:
        L += ["## Items that failed (recorded, the rest of the run went on)", ""]
        L += [f"- {k}: {v}" for k, v in errs.items()] + [""]
    L += ["## Figures", ""] + [f"- `{f}`" for f in s.get("figures", [])] + [""]
    L += ["## Timings (s)", "", _table(["step", "seconds"], [[k, v] for k, v in s.get("timings", {}).items()]), ""]
    L += processes_note(s)
    return "\n".join(L)


def processes_note(s: dict) -> list[str]:
    """REPORT.md's lines on a two-process run (none for one process): why the stage times
    add up to more than the total or, when the second process did not finish (summary.json's
    "second_process"), that its stages ran again in the first."""
    if s.get("jobs", 1) != 2:
        return []
    if s.get("second_process"):
        return [f"Two processes (`--jobs 2`), but the second did not finish: {s['second_process']}. "
                "Their seconds are the first process's, measured after its own stages, and the CPU "
                f"time ({s.get('cpu_seconds')} s) is the first process's alone.", ""]
    return ["Two processes (`--jobs 2`, the command line's default on two cores or more): example 1 and "
            "the peak stage ran beside example 2 and the refinement, so the stages' seconds (each its own "
            "wall time) add up to more than the total (the run's wall time). CPU time of both processes: "
            f"{s.get('cpu_seconds')} s.", ""]
