"""The pendulum's held-out cost against the cap on its certified angle bound, for each class
of the certificate the certified refinement carries (docs/METHOD.md section 13).

From the LMI design at lambda = -4 (the plant's design_spec: objective angle, effort bounded
by 1), certified refinement with the angle capped at c times the start's certified gamma in
the default class (every ordered pair, one common X: the caps' units) and the effort at its
bound, for each factor c and each carried class: the default (`Certified()`) and `Tanaka()`
with a common X (`Certified(relaxation=Tanaka())`), which proves a smaller gamma at the
same start gains and so starts below its caps. Same optimizer and seeds for every run.

    python experiments/pendulum_cap_classes.py --out results/pendulum_cap_classes \
        [--factors 1,1.5,3,10] [--steps 20] [--cases 8] [--heldout 32]

Writes --out/summary.json and --out/cap_classes.png.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt  # noqa: E402

import tsfm_jax  # noqa: E402,F401  (float64)
from tsfm_jax._io import write_json  # noqa: E402
from tsfm_jax.core.relaxation import Tanaka  # noqa: E402
from tsfm_jax.plants import InvertedPendulum  # noqa: E402
from tsfm_jax.refinement import Certified, Optimizer, Sampling, refine  # noqa: E402
from tsfm_jax.refinement.recertify import certify_fixed  # noqa: E402
from tsfm_jax.synthesis import design  # noqa: E402

CLASSES = {"Tanaka(), common X": {"relaxation": Tanaka()}, "default (every pair, common X)": {}}


def one(plant, d, s, caps, cls) -> dict:
    t0 = time.perf_counter()
    r = refine(plant, d, optimizer=Optimizer.adam(steps=s["steps"]),
               cases=Sampling(train=s["cases"], heldout=s["heldout"]),
               certification=Certified(caps=caps, **cls), progress=False)
    c = r.certified
    accepted = [g for g in c.gamma["angle"] if g == g]
    return {"seconds": time.perf_counter() - t0, "heldout_before": r.heldout.before.cost,
            "heldout_after": r.heldout.after.cost, "heldout_change": r.heldout.change,
            "caps": dict(c.caps), "class": [c.relaxation, c.lyapunov],
            "carried_gamma_angle_first": accepted[0] if accepted else None,
            "carried_gamma_angle_last": accepted[-1] if accepted else None,
            "gamma_after": dict(r.certificate.after.gamma), "gamma_after_source": r.design.spec.extra.get("gamma_source"),
            "certificate_source": c.source, "carried_check": c.final, "verified_after": bool(r.design.verified),
            "reasons_after": list(r.design.reasons), "rejected": dict(r.rejected), "notes": list(r.notes)}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/pendulum_cap_classes")
    ap.add_argument("--factors", default="1,1.5,3,10")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--heldout", type=int, default=32)
    args = ap.parse_args(argv)
    factors = [float(f) for f in args.factors.split(",")]
    if any(not f >= 1.0 for f in factors):
        ap.error(f"--factors: every factor must be >= 1, got {factors}")
    out = Path(args.out)
    s = {"steps": args.steps, "cases": args.cases, "heldout": args.heldout}
    plant = InvertedPendulum()
    d = design(plant, plant.default_lam(), plant.design_spec())
    effort_bound = float(plant.design_spec().bounds["effort"])
    model = plant.ts_model()
    g0 = float(certify_fixed(model, d.K, d).gamma["angle"])
    g_tanaka = float(certify_fixed(model, d.K, d, relaxation=Tanaka()).gamma["angle"])
    rows = []
    for f in factors:
        caps = {"angle": f * g0, "effort": effort_bound}
        for name, cls in CLASSES.items():
            row = {"factor": f, "curve": name, **one(plant, d, s, caps, cls)}
            rows.append(row)
            print(f"c {f:g} {name}: held-out {row['heldout_before']:.4g} -> {row['heldout_after']:.4g} "
                  f"({100 * row['heldout_change']:+.2f}%), angle after {row['gamma_after']['angle']:.5g} "
                  f"(cap {f * g0:.5g}), verified {row['verified_after']}, {row['seconds']:.0f} s", flush=True)
            write_json(out / "summary.json", {"settings": s, "start_gamma_angle": {"default": g0, "tanaka": g_tanaka},
                                              "runs": rows})
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for name in CLASSES:
        pts = [(r["factor"], 100 * r["heldout_change"]) for r in rows if r["curve"] == name]
        ax.semilogx(*zip(*pts, strict=True), "o-", label=f"carried: {name}")
    ax.set_xlabel("angle cap / start's certified gamma_angle (every pair, common X)")
    ax.set_ylabel("held-out cost change (%)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "cap_classes.png", dpi=120)
    return {"runs": rows}


if __name__ == "__main__":
    main()
