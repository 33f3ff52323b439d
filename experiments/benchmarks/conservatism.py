"""The conservatism of a certificate class, measured -> docs/benchmarks/conservatism.json.

For the shipped plants' default designs (Example 1: mass-spring, lam = -10, gamma_z with
gamma_effort <= 1; Example 2: half-car, lam = -30, gamma_ride + gamma_constraint; the
inverted pendulum's design_spec at lam = -4), per channel:

- the design gamma (the default certificate: form (c), every ordered pair, common X);
- the analysis gamma of the same gains (certify_gains: the gains fixed, the smallest
  certified gamma) for each relaxation x Lyapunov class that applies (ParameterDependent
  only where the premises are constant parameters: Example 2), with its wall time;
- the true worst squared H2 norm over the rule pairs and over the blended grid (the
  certificate's own Lyapunov solves), and each gamma's ratio to the blended worst.

Example 2 with `ParameterDependent()` in the design (form (c), slack G_j per gain rule,
the relaxation over (plant rule, Lyapunov index)): design gammas, their sum against
the default design's certified sum, and each channel's ratio to its own loops' blended worst.

Cost: wall time and LMI block count of the analysis SDP per class on Example 2 (8 rules)
and on a 16-rule model of the half-car's size (experiments/benchmarks/design.py's
rules_model(16): front damping as a fourth premise), and the largest Polya degree whose
time stays within 5x of `EveryPair()`'s (the default's) on Example 2.

Example 2 with the alternating gain and Lyapunov steps (`Specification.alternations`,
synthesis/alternation.py) for `ParameterDependent()` with `Tanaka()` and for `Common()` with
`EveryPair()`: per round the certified ride and constraint gammas (analysis LMI of that
round's gains), their sum against the default design certificate's, each channel's ratio
to its own loops' blended worst, and the K-step / X-step seconds; the rows
"alternation" of Example 2.

The pendulum with `MembershipDependent()` (its premises read the state): the analysis
gamma of the same gains with P(h) = sum_k h_k P_k, the rates |dh_k/dt| <= phi_k sampled on
the invariant ellipsoid of the region certificate of REGION (|theta|, |theta'| <= 0.1, gust
|w(t)| <= 1 rad/s^2, as docs/METHOD.md section 15), per relaxation, with the default solver
with the interior-point one (IPM(tol=1e-9)) and with Clarabel at tight tolerances; the rows
"membership" of the pendulum.

Run: python experiments/benchmarks/conservatism.py [--quick] [--cost-only] [--cost-degree D]
[--membership-only] [--alternation-only] [--alternations N] [--out PATH] (quick: Example 1 and the pendulum only, Polya up to degree 2;
cost-only: the designs read from PATH, only the cost table recomputed; cost-degree: the largest
Polya degree on the 16-rule model, default 1: degree 2 has 3876 blocks per channel there;
membership-only: the designs read from PATH, only the pendulum's MembershipDependent rows
recomputed and merged in; alternation-only: likewise Example 2's alternation rows, N rounds,
default 12).
Times are wall seconds on a shared machine: read them as ratios within one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import time
from pathlib import Path

from tsfm_jax._io import write_json
from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.core.lyapunov import Common, MembershipDependent, ParameterDependent
from tsfm_jax.core.region import Disturbance, RegionRequest
from tsfm_jax.core.relaxation import EveryPair, Polya, Tanaka, Tuan
from tsfm_jax.fuzzy import TSModel
from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring
from tsfm_jax.synthesis import Specification, certify_gains, design
from tsfm_jax.synthesis._relax import lyapunov_q, premises_constant

sys.path.insert(0, str(Path(__file__).parent))
from design import rules_model  # noqa: E402

OUT = Path(__file__).resolve().parents[2] / "docs" / "benchmarks" / "conservatism.json"
#: the region of validity the pendulum's membership rates are derived on
REGION = RegionRequest(InitialSet.box([-0.1, -0.1], [0.1, 0.1]), Disturbance(1.0, "peak"))


def _cases(quick: bool):
    out = [("ex1_mass_spring", MassSpring(), -10.0, Specification(objective=("z",), bounds={"effort": 1.0})),
           ("pendulum", InvertedPendulum(), -4.0, None)]
    if not quick:
        out.insert(1, ("ex2_half_car", HalfCar(), -30.0, None))
    return out


def _classes(model, max_degree: int):
    rels = [EveryPair(), Tanaka(), Tuan()] + [Polya(degree=d) for d in range(1, max_degree + 1)]
    lys = [Common()] + ([ParameterDependent()] if premises_constant(model) else [])
    return [(r, ly) for ly in lys for r in rels
            if not (isinstance(ly, ParameterDependent) and isinstance(r, Polya) and r.degree > 1)]


def _channels(cert) -> dict:
    return {c: {"gamma": ch.gamma, "worst_pair": ch.worst_pair, "worst_blend": ch.worst_blend,
                "ratio_to_blend": ch.gamma / ch.worst_blend} for c, ch in cert.channels.items()}


def _analysis(model, K, channels, rel, ly) -> dict:
    t0 = time.perf_counter()
    cert = certify_gains(model, K, channels, relaxation=rel, lyapunov=ly)
    wall = time.perf_counter() - t0
    return {"relaxation": str(rel), "lyapunov": str(ly), "verified": cert.verified, "reasons": cert.reasons,
            "seconds": wall, "n_blocks_per_channel": rel.n_conditions(K.shape[0], lyapunov_q(ly)),
            "channels": {c: {"gamma": ch.gamma, "ratio_to_blend": ch.gamma / ch.worst_blend}
                         for c, ch in cert.channels.items()}}


def _design_row(name, model, lam, spec, max_degree):
    t0 = time.perf_counter()
    d = design(model, lam, spec)
    row = {"lam": lam, "spec": d.spec.text, "verified": d.verified, "design_seconds": time.perf_counter() - t0,
           "design": _channels(d.certificate), "analysis": []}
    chans = tuple(d.certificate.channels)
    for rel, ly in _classes(model, max_degree):
        row["analysis"].append(_analysis(model, d.K, chans, rel, ly))
        a = row["analysis"][-1]
        print(f"{name}: {a['relaxation']} {a['lyapunov']}: {a['seconds']:.1f} s, "
              + ", ".join(f"{c} {v['gamma']:.5g} ({v['ratio_to_blend']:.4f}x)" for c, v in a["channels"].items()),
              flush=True)
    best = {c: min(a["channels"][c]["ratio_to_blend"] for a in row["analysis"] if a["verified"]) for c in chans}
    row["best_ratio_to_blend"] = best
    row["default_ratio_to_blend"] = {c: row["design"][c]["gamma"] / row["design"][c]["worst_blend"] for c in chans}
    return row, d


def _pd_design(model, lam, default, relaxations) -> list:
    out = []
    for rel in relaxations:
        spec = dataclasses.replace(model.design_spec(), relaxation=rel, lyapunov=ParameterDependent())
        t0 = time.perf_counter()
        d = design(model, lam, spec)
        wall = time.perf_counter() - t0
        ch = _channels(d.certificate)
        total = sum(v["gamma"] for v in ch.values())
        default_sum = sum(v["gamma"] for v in default.values())
        out.append({"relaxation": str(rel), "lyapunov": "ParameterDependent()", "verified": d.verified,
                    "reasons": d.reasons, "seconds": wall, "n_psd": d.spec.extra.get("n_psd"), "channels": ch,
                    "sum": total, "default_sum": default_sum, "sum_change": total / default_sum - 1.0})
        print(f"PD design {rel}: {wall:.1f} s, verified {d.verified}, "
              + ", ".join(f"{c} {v['gamma']:.5g} ({v['ratio_to_blend']:.3f}x)" for c, v in ch.items())
              + f", sum {total / default_sum - 1:+.1%}", flush=True)
    return out


def _alternation_rows(model, lam, today_sum: float, rounds: int) -> list:
    """Example 2's alternating designs (module docstring), one row per class."""
    out = []
    for rel, ly in ((Tanaka(), ParameterDependent()), (EveryPair(), Common())):
        spec = dataclasses.replace(model.design_spec(), relaxation=rel, lyapunov=ly, alternations=rounds)
        t0 = time.perf_counter()
        d = design(model, lam, spec)
        wall = time.perf_counter() - t0
        alt = d.spec.extra["alternation"]
        rows = []
        for r in alt["rounds"]:
            if "gamma" not in r:
                rows.append(r)
                continue
            total = sum(r["gamma"].values())
            rows.append({**r, "sum": total, "sum_change": total / today_sum - 1.0,
                         "ratio_to_blend": {c: r["gamma"][c] / r["worst_blend"][c] for c in r["gamma"]}})
        ch = _channels(d.certificate)
        total = sum(v["gamma"] for v in ch.values())
        out.append({"relaxation": str(rel), "lyapunov": str(ly), "alternations": rounds, "verified": d.verified,
                    "reasons": d.reasons, "gamma_source": alt["gamma_source"], "start_gamma": alt["start_gamma"],
                    "start_gamma_source": alt["start_gamma_source"], "design_seconds": d.seconds.get("solve_wall"),
                    "alternation_seconds": d.seconds["alternation"], "seconds": wall, "stopped": alt["stopped"],
                    "taken": alt["taken"], "channels": ch, "sum": total, "today_sum": today_sum,
                    "sum_change": total / today_sum - 1.0, "rounds": rows,
                    "lemma3_residual_max": max(x.residual for x in d.certificate.lemma3)})
        print(f"alternation {rel} {ly}: {wall:.1f} s ({alt['stopped']}), verified {d.verified}, "
              + ", ".join(f"{c} {v['gamma']:.5g} ({v['ratio_to_blend']:.4f}x)" for c, v in ch.items())
              + f", sum {total / today_sum - 1:+.1%}", flush=True)
    return out


def _membership_rows(model, lam) -> list:
    """The pendulum's MembershipDependent analysis rows (module docstring)."""
    from tsfm_jax.synthesis.rates import rate_vertices
    from tsfm_jax.synthesis.solver import IPM, Clarabel

    d = design(model, lam)
    chans = tuple(d.certificate.channels)
    out = []
    tight = Clarabel(tol_gap_abs=1e-12, tol_gap_rel=1e-10, max_iter=500)
    for rel, solver in ((EveryPair(), None), (Tanaka(), None), (Polya(degree=1), None), (Tanaka(), IPM(tol=1e-9)),
                        (Tanaka(), tight), (Polya(degree=1), tight)):
        kw = {} if solver is None else {"solver": solver}
        t0 = time.perf_counter()
        cert = certify_gains(model, d.K, chans, relaxation=rel, lyapunov=MembershipDependent(), region=REGION, **kw)
        wall = time.perf_counter() - t0
        r = cert.region
        row = {"relaxation": str(rel), "lyapunov": "MembershipDependent()", "solver": cert.solver.solver,
               "solver_options": "default" if solver is None else str(solver),
               "verified": cert.verified, "reasons": cert.reasons, "seconds": wall,
               "rate_bounds": list(cert.lyapunov.rate_bounds), "rate_source": cert.lyapunov.rate_source,
               "holds_for": cert.holds_for, "region": {"request": REGION.to_dict(), "verified": r.verified,
                                                       "face_ratios": list(r.face_ratios), "alpha": r.alpha},
               "n_rate_vertices": len(rate_vertices(cert.lyapunov.rate_bounds)),
               "n_blocks_per_channel": rel.n_conditions(d.K.shape[0], 3) * len(rate_vertices(cert.lyapunov.rate_bounds)),
               "channels": {c: {"gamma": ch.gamma, "worst_blend": ch.worst_blend,
                                "ratio_to_blend": ch.gamma / ch.worst_blend} for c, ch in cert.channels.items()}}
        out.append(row)
        print(f"pendulum: {rel} MembershipDependent() ({row['solver']}): {wall:.1f} s, phi "
              + ", ".join(f"{v:.3g}" for v in row["rate_bounds"]) + "; "
              + ", ".join(f"{c} {v['gamma']:.5g} ({v['ratio_to_blend']:.4f}x)" for c, v in row["channels"].items()),
              flush=True)
    return out


def _cost_16(max_degree: int) -> dict:
    m = rules_model(16)
    m = TSModel(A=m.A, B1=m.B1, B2=m.B2, C=m.C, D=m.D, channels=m.channels, constant_premises=True)
    t0 = time.perf_counter()
    d = design(m, -30.0, Specification(objective=("ride", "constraint")))
    out = {"design_seconds": time.perf_counter() - t0, "design_verified": d.verified,
           "design": _channels(d.certificate), "analysis": []}
    rels = [EveryPair(), Tanaka(), Tuan()] + [Polya(degree=d) for d in range(1, max_degree + 1)]
    for rel, ly in [(r, Common()) for r in rels] + [(Tanaka(), ParameterDependent())]:
        out["analysis"].append(_analysis(m, d.K, ("ride", "constraint"), rel, ly))
        a = out["analysis"][-1]
        print(f"16 rules: {a['relaxation']} {a['lyapunov']}: {a['seconds']:.1f} s, {a['n_blocks_per_channel']} blocks",
              flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--cost-only", action="store_true")
    ap.add_argument("--cost-degree", type=int, default=1)
    ap.add_argument("--membership-only", action="store_true")
    ap.add_argument("--alternation-only", action="store_true")
    ap.add_argument("--alternations", type=int, default=12)
    args = ap.parse_args(argv)
    max_degree = 2 if args.quick else 3
    res = {"platform": platform.platform(), "python": platform.python_version(), "quick": args.quick,
           "designs": {}}
    if args.cost_only or args.membership_only or args.alternation_only:
        import json

        res = json.loads(args.out.read_text())
    if args.membership_only:
        res["designs"]["pendulum"]["membership"] = _membership_rows(InvertedPendulum(), -4.0)
        res["membership_platform"] = platform.platform()
        write_json(args.out, res)
        print(f"written: {args.out}")
        return 0
    if args.alternation_only:
        ex2 = res["designs"]["ex2_half_car"]
        today = sum(v["gamma"] for v in ex2["design"].values())
        ex2["alternation"] = _alternation_rows(HalfCar(), ex2["lam"], today, args.alternations)
        res["alternation_platform"] = platform.platform()
        write_json(args.out, res)
        print(f"written: {args.out}")
        return 0
    for name, model, lam, spec in ([] if args.cost_only else _cases(args.quick)):
        row, d = _design_row(name, model, lam, spec, max_degree)
        res["designs"][name] = row
        if name == "ex2_half_car":
            row["parameter_dependent_design"] = _pd_design(model, lam, row["design"], [Tanaka()])
            row["alternation"] = _alternation_rows(model, lam, sum(v["gamma"] for v in row["design"].values()),
                                                   args.alternations)
        if name == "pendulum":
            row["membership"] = _membership_rows(model, lam)
        write_json(args.out, res)
    if not args.quick:
        ex2 = res["designs"]["ex2_half_car"]["analysis"]
        base = next(a["seconds"] for a in ex2 if a["relaxation"] == "EveryPair()" and a["lyapunov"] == "Common()")
        within = [a for a in ex2 if a["lyapunov"] == "Common()" and a["relaxation"].startswith("Polya")
                  and a["seconds"] <= 5 * base]
        res["cost"] = {"ex2_8_rules": [{k: a[k] for k in ("relaxation", "lyapunov", "seconds", "n_blocks_per_channel")}
                                       | {"time_ratio": a["seconds"] / base} for a in ex2],
                       "largest_polya_degree_within_5x": max((int(a["relaxation"].split("=")[1].rstrip(")"))
                                                              for a in within), default=0),
                       "rules_16": _cost_16(args.cost_degree)}
    write_json(args.out, res)
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
