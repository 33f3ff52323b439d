"""Refinement of the half-car LMI design (Example 2) on held-out load cases.

Designs the structured H2 LMI controller (tsfm_jax.synthesis.design; minimize gamma_ride +
gamma_constraint at --lam), refines its free entries (H_j, L_j, F_j, eqs. (49)-(50)) by
Adam on the simulated SMC closed loop over --cases training load cases (masses in the
T-S box), re-certifies the refined gains (analysis LMI, K fixed) and compares before /
after on --heldout-cases cases drawn with another seed.

Writes results/refine_half_car/{table.json, table.md, learning_curve.png}.
Run: python experiments/refine_half_car.py [--steps 60 --cases 8 ...]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

import tsfm_jax  # noqa: E402,F401  (float64)
from tsfm_jax._io import write_json, write_text  # noqa: E402
from tsfm_jax.plants import HalfCar  # noqa: E402
from tsfm_jax.refinement import Checkpoint, Objective, Optimizer, Sampling, refine  # noqa: E402
from tsfm_jax.synthesis import design  # noqa: E402

ROWS = (("rms_heave", "RMS heave acc (m/s^2), mean"), ("rms_pitch", "RMS pitch acc (rad/s^2), mean"),
        ("stroke_ratio_max", "max stroke ratio (worst case)"),
        ("tire_load_ratio_max", "max tire-load ratio (worst case)"),
        ("force_ratio_max", "max force ratio (worst case)"), ("cost", "cost, mean"),
        ("cost_max", "cost, worst case"))


def table_md(res, args, perf) -> str:
    hb, ha = res.heldout.before.to_dict(), res.heldout.after.to_dict()
    c = res.certificate.to_dict()
    lines = [f"# Half-car refinement (lam = {args.lam:g}, SMC law, {res.heldout.n} held-out load cases, "
             f"seed {res.heldout.seed}; trained on {args.cases} cases, seed {args.seed}, {args.steps} steps)",
             "", "| quantity | LMI design | refined | change |", "|---|---|---|---|"]
    for k, label in ROWS:
        lines.append(f"| {label} | {hb[k]:.4g} | {ha[k]:.4g} | {100 * (ha[k] / hb[k] - 1):+.1f}% |")
    lines.append(f"| ride part of cost (0.5 (heave/ref + pitch/ref)), mean | {perf['before']:.4g} | "
                 f"{perf['after']:.4g} | {100 * (perf['after'] / perf['before'] - 1):+.1f}% |")
    for ch in c["after"]["gamma"]:
        b, a = c["before"]["gamma"][ch], c["after"]["gamma"][ch]
        lines.append(f"| certified gamma[{ch}] (analysis LMI, K fixed) | {b:.4g} | {a:.4g} | "
                     f"{100 * (a / b - 1):+.1f}% |")
    lines.append(f"| verified | {c['before']['verified']} | {c['after']['verified']} | |")
    lines += ["", f"Synthesis gamma of the LMI design (dilated form, eq. (51)): "
              f"{ {k: round(v, 4) for k, v in c['design_lmi_gamma'].items()} } (verified {c['design_verified']}).",
              "gamma = bound on the squared H2 norm from unit-intensity road velocity; the certified column "
              "uses the same analysis LMI for both gain sets, so it compares like with like.",
              "Cost = 0.5 (rms_heave / ref + rms_pitch / ref) + 100 sum relu(ratio - 0.97)^2 over the stroke, "
              "tire-load and force ratios; refs = the LMI design's training means.",
              "Lemma 3 holds for each rule's own loop A_j + B1_j K_j (checked), not for cross pairs or the "
              "blended loop."]
    return "\n".join(lines) + "\n"


def learning_curve(res, path):
    import matplotlib.pyplot as plt

    h = res.history
    k = np.arange(len(h))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(k[np.isfinite(h)], h[np.isfinite(h)], ".-", label="training objective (accepted steps)")
    ax.axhline(res.heldout.before.cost, color="C1", ls="--", label="held-out mean cost, LMI design")
    ax.axhline(res.heldout.after.cost, color="C2", ls="--", label="held-out mean cost, refined")
    ax.set_yscale("log")
    ax.set_xlabel("Adam step")
    ax.set_ylabel("cost")
    ax.set_title("Half-car: refinement of the free entries (H, L, F)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lam", type=float, default=-30.0, help="sliding pole (paper: -30)")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--heldout-cases", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lr", type=float, default=0.02)
    ap.add_argument("--agg", choices=("mean", "cvar", "max"), default="mean")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--out", default="results/refine_half_car")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    plant = HalfCar()
    d = design(plant, args.lam, plant.design_spec())
    t1 = time.perf_counter()
    ck = None if args.checkpoint is None else Checkpoint(args.checkpoint)
    res = refine(plant, d, optimizer=Optimizer.adam(steps=args.steps, lr=args.lr, checkpoint=ck),
                 cases=Sampling(train=args.cases, heldout=args.heldout_cases, seed=args.seed),
                 objective=Objective(agg=args.agg))
    hb, ha = res.heldout.before.to_dict(), res.heldout.after.to_dict()
    perf = {tag: 0.5 * (s["rms_heave"] / res.config.cost["ref_heave"]
                        + s["rms_pitch"] / res.config.cost["ref_pitch"]) for tag, s in (("before", hb), ("after", ha))}
    ratios_ok = all(ha[k] <= 1.0 for k in ("stroke_ratio_max", "tire_load_ratio_max", "force_ratio_max"))
    reduction = 1 - ha["cost"] / hb["cost"]
    summary = {
        "heldout": res.heldout.to_dict(), "train": res.train.to_dict(), "certificate": res.certificate.to_dict(),
        "config": res.config.to_dict(),
        "ride_part": perf, "history": res.history,
        "target": {"heldout_cost_reduction": reduction, "meets_15pct": bool(reduction >= 0.15),
                   "ratios_le_1_after": ratios_ok,
                   "ratios_le_1_before": all(hb[k] <= 1.0 for k in ("stroke_ratio_max", "tire_load_ratio_max",
                                                                      "force_ratio_max")),
                   "recertified": bool(res.certificate.after.verified)},
        "lemma3_after": [r.to_dict() for r in res.design.certificate.lemma3],
        "reasons_after": res.design.reasons,
        "seconds": {"design": t1 - t0, **res.seconds, "total": time.perf_counter() - t0},
        "refined_design": res.design.to_dict(),
    }
    write_json(out / "table.json", summary)
    write_text(out / "table.md", table_md(res, args, perf))
    learning_curve(res, out / "learning_curve.png")
    print((out / "table.md").read_text())
    print(f"target: {summary['target']}; total {summary['seconds']['total']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
