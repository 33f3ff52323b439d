"""Certified refinement of the half-car (Example 2 at lambda = -30) carrying a
parameter-dependent certificate (docs/METHOD.md sections 13-14): X(h) = sum_k h_k X_k with
Tanaka's relaxation over (plant, gain, Lyapunov) indices, for the half-car's constant mass
premises. The caps are the start's certified gammas in the default class (every ordered
pair, common X), so no channel's bound gets worse than the start's in those units, while the
carried class proves less at the start and leaves the steps that room. The default class
runs on the same settings for comparison.

    python experiments/halfcar_pd_refine.py --out results/halfcar_pd [--steps 60] [--cases 8] [--heldout 16]

Writes --out/summary.json.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import tsfm_jax  # noqa: F401  (float64)
from tsfm_jax._io import write_json
from tsfm_jax.core.lyapunov import ParameterDependent
from tsfm_jax.core.relaxation import Tanaka
from tsfm_jax.plants import HalfCar
from tsfm_jax.refinement import Certified, Objective, Optimizer, Sampling, refine
from tsfm_jax.synthesis import design

CLASSES = {"parameter": {"relaxation": Tanaka(), "lyapunov": ParameterDependent()},
           "default": {}}  # Tanaka() with X(h) = sum_k h_k X_k; every ordered pair with a common X


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/halfcar_pd")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--heldout", type=int, default=16)
    ap.add_argument("--classes", default=",".join(CLASSES), help="comma list of: " + ", ".join(CLASSES))
    bad = [c for c in ap.parse_args(argv).classes.split(",") if c not in CLASSES]
    if bad:
        ap.error(f"--classes: unknown {bad}; choose from {tuple(CLASSES)}")
    a = ap.parse_args(argv)
    plant = HalfCar()
    d = design(plant, plant.default_lam())
    rows = []
    for name in a.classes.split(","):
        t0 = time.perf_counter()
        r = refine(plant, d, optimizer=Optimizer.adam(steps=a.steps), cases=Sampling(train=a.cases, heldout=a.heldout),
                   objective=Objective(stab_margin=0.5), certification=Certified(**CLASSES[name]), progress=False)
        c = r.certified
        row = {"curve": name, "settings": {"steps": a.steps, "cases": a.cases, "heldout": a.heldout},
               "seconds": time.perf_counter() - t0, "heldout_before": r.heldout.before.cost,
               "heldout_after": r.heldout.after.cost, "heldout_change": r.heldout.change, "caps": dict(c.caps),
               "class": [c.relaxation, c.lyapunov], "gamma_before_default_class": dict(r.certificate.before.gamma),
               "gamma_after": dict(r.certificate.after.gamma),
               "gamma_after_source": r.design.spec.extra.get("gamma_source"),
               "within_caps": all(r.certificate.after.gamma[k] <= v for k, v in c.caps.items()),
               "certificate_source": c.source, "carried_check": c.final, "verified_after": bool(r.design.verified),
               "holds_for": r.design.certificate.holds_for, "reasons_after": list(r.design.reasons),
               "rejected": dict(r.rejected), "notes": list(r.notes)}
        rows.append(row)
        print(f"{name}: held-out {row['heldout_before']:.4g} -> {row['heldout_after']:.4g} "
              f"({100 * row['heldout_change']:+.2f}%), gamma after {row['gamma_after']} (caps {row['caps']}), "
              f"verified {row['verified_after']}, {row['seconds']:.0f} s", flush=True)
        write_json(Path(a.out) / "summary.json", {"runs": rows})
    return {"runs": rows}


if __name__ == "__main__":
    main()
