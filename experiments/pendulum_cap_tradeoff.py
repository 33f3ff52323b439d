"""The pendulum's cost against its certified angle bound (docs/METHOD.md section 13): how
much held-out cost certified refinement buys for each cap on gamma_angle.

From the LMI design at lambda = -4 (objective: the angle channel; effort bounded by 1), the
certified refinement runs with the angle channel capped at c times the start's certified
gamma (analysis LMI (gains fixed)) for each factor c, and effort at its bound; then the
uncapped refinement. Same optimizer, cases and seeds as experiments/refine_certified.py
(40 steps, 16 training and 128 held-out cases). Every certified run's returned design gets
the independent Lyapunov check of that script (SciPy, every rule pair below the certified
gamma).

    python experiments/pendulum_cap_tradeoff.py --out results/pendulum_caps [--factors 1,2,5]

Writes --out/summary.json and --out/tradeoff.png (held-out change against the cap factor).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402
from refine_certified import SETTINGS, lyapunov_check  # noqa: E402

import tsfm_jax  # noqa: E402,F401  (float64)
from tsfm_jax._io import write_json  # noqa: E402
from tsfm_jax.plants import InvertedPendulum  # noqa: E402
from tsfm_jax.refinement import Certified, Optimizer, Sampling, Uncapped, refine  # noqa: E402
from tsfm_jax.refinement.recertify import certify_fixed  # noqa: E402
from tsfm_jax.synthesis import design  # noqa: E402


def one(plant, d, s, caps) -> dict:
    t0 = time.perf_counter()
    r = refine(plant, d, optimizer=Optimizer.adam(steps=s["steps"]),
               cases=Sampling(train=s["cases"], heldout=s["heldout_cases"]),
               certification=Uncapped() if caps is None else Certified(caps=caps), progress=False)
    return {"caps": caps, "seconds": time.perf_counter() - t0, "heldout_before": r.heldout.before.cost,
            "heldout_after": r.heldout.after.cost, "heldout_change": r.heldout.change,
            "gamma_source": "analysis LMI (gains fixed)", "gamma_before": dict(r.certificate.before.gamma),
            "gamma_after": dict(r.certificate.after.gamma), "verified_after": bool(r.design.verified),
            "rejected": dict(r.rejected), "notes": list(r.notes),
            "lyapunov": lyapunov_check(plant.ts_model(), r.design) if r.design.verified else None}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/pendulum_caps")
    ap.add_argument("--factors", default="1,1.5,3,10,30,100", help="comma list of cap factors c >= 1")
    ap.add_argument("--steps", type=int, default=None)
    args = ap.parse_args(argv)
    factors = [float(f) for f in args.factors.split(",")]
    if any(not f >= 1.0 for f in factors):
        ap.error(f"--factors: every factor must be >= 1 (a cap below the start is not certifiable), got {factors}")
    out = Path(args.out)
    plant = InvertedPendulum()
    s = dict(SETTINGS["pendulum"])
    if args.steps is not None:
        s["steps"] = args.steps
    d = design(plant, plant.default_lam(), plant.design_spec())
    effort_bound = float(plant.design_spec().bounds["effort"])
    # the start's certified angle gamma, as refine computes it (analysis LMI, gains fixed)
    g0 = float(certify_fixed(plant.ts_model(), d.K, d).gamma["angle"])
    rows = []
    for f in factors + [None]:
        # c = 1: caps "spec" (angle at the start's own gamma, effort at its bound)
        caps = None if f is None else "spec" if f == 1.0 else {"angle": f * g0, "effort": effort_bound}
        row = one(plant, d, s, caps)
        row["factor"] = f
        rows.append(row)
        print(f"cap factor {f}: held-out {row['heldout_before']:.4g} -> {row['heldout_after']:.4g} "
              f"({100 * row['heldout_change']:+.1f}%), gamma_angle {row['gamma_before']['angle']:.4g} -> "
              f"{row['gamma_after']['angle']:.4g}, verified {row['verified_after']}, rejected {row['rejected']}",
              flush=True)
        write_json(out / "summary.json", {"settings": {k: s[k] for k in ("steps", "cases", "heldout_cases")}, "runs": rows})
    capped = [r for r in rows if r["factor"] is not None]
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    ax.semilogx([r["gamma_after"]["angle"] / g0 for r in capped], [100 * r["heldout_change"] for r in capped],
                "o-", label="certified (cap = factor x start)")
    unc = rows[-1]
    ax.semilogx([unc["gamma_after"]["angle"] / g0], [100 * unc["heldout_change"]], "s", label="uncapped")
    ax.axhline(-20, color="0.5", ls=":", lw=1, label="issue target -20%")
    ax.set_xlabel("certified gamma_angle after / at the start (analysis LMI)")
    ax.set_ylabel("held-out cost change (%)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "tradeoff.png", dpi=120)
    return {"runs": rows}


if __name__ == "__main__":
    main()
