"""Certified against uncapped refinement (docs/METHOD.md section 13) on the pendulum and the
half-car, with an independent Lyapunov check of every returned design.

For each plant: the LMI design at its default lambda, then `refine` twice from it, certified
(the default; the pendulum's caps "spec": angle at its start gamma, effort at its bound) and
uncapped, with the same optimiser and load cases. Reported per run: the held-out mean cost
before / after, each channel's certified gamma (analysis LMI (gains fixed)) before / after,
`verified`, the rejected steps, and the independent check: for every rule pair (i, j) the
squared H2 norm of (A_i + B1_i K_j, B2_i, C_i + D_i K_j) from scipy.linalg.
solve_continuous_lyapunov, which must lie below the certified gamma.

Settings: the half-car as `reproduce` refines Example 2 (60 steps, 32 training and 64
held-out cases, Objective(stab_margin=0.5)); the pendulum as experiments/pendulum.py (40 steps,
16 and 128 cases). --steps / --cases / --heldout-cases override both (a shorter run).

    python experiments/refine_certified.py --out results/refine_certified [--plant pendulum]

Writes --out/summary.json.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402

import tsfm_jax  # noqa: E402,F401  (float64)
from tsfm_jax._io import write_json  # noqa: E402
from tsfm_jax.plants import HalfCar, InvertedPendulum  # noqa: E402
from tsfm_jax.refinement import Certified, Objective, Optimizer, Sampling, Uncapped, refine  # noqa: E402
from tsfm_jax.synthesis import design  # noqa: E402

SETTINGS = {"half-car": {"steps": 60, "cases": 32, "heldout_cases": 64, "objective": Objective(stab_margin=0.5),
                         "caps": None},
            "pendulum": {"steps": 40, "cases": 16, "heldout_cases": 128, "objective": Objective(), "caps": "spec"}}


def lyapunov_check(model, d) -> dict:
    """{channel: (max pair squared H2 by SciPy, certified gamma, below)}."""
    A, B1, K = np.asarray(model.A), np.asarray(model.B1), np.asarray(d.K)
    out = {}
    for c, g in d.gamma.items():
        B2, C, D = (np.asarray(x) for x in model.channel(c))
        worst = 0.0
        for i in range(A.shape[0]):
            for j in range(A.shape[0]):
                Acl = A[i] + B1[i] @ K[j]
                if np.max(np.linalg.eigvals(Acl).real) >= 0:
                    worst = float("inf")
                    continue
                W = scipy.linalg.solve_continuous_lyapunov(Acl, -B2[i] @ B2[i].T)
                Ccl = C[i] + D[i] @ K[j]
                worst = max(worst, float(np.trace(Ccl @ W @ Ccl.T)))
        out[c] = {"pair_h2sq_max": worst, "gamma": float(g), "below": bool(worst <= g)}
    return out


def run(name, plant, s, certified) -> dict:
    d = design(plant, plant.default_lam(), plant.design_spec())
    t0 = time.perf_counter()
    r = refine(plant, d, optimizer=Optimizer.adam(steps=s["steps"]),
               cases=Sampling(train=s["cases"], heldout=s["heldout_cases"]), objective=s["objective"],
               certification=Certified(caps=s["caps"]) if certified else Uncapped(), progress=False)
    c = r.certificate
    return {"plant": name, "mode": "certified" if certified else "uncapped", "seconds": time.perf_counter() - t0,
            "heldout_before": r.heldout.before.cost, "heldout_after": r.heldout.after.cost,
            "heldout_change": r.heldout.change, "gamma_source": "analysis LMI (gains fixed)",
            "gamma_before": dict(c.before.gamma), "gamma_after": dict(c.after.gamma),
            "design_lmi_gamma": dict(d.gamma), "verified_after": bool(r.design.verified),
            "caps": None if r.certified is None else r.certified.caps,
            "certified_source": None if r.certified is None else r.certified.source,
            "max_carried_over_cap": None if r.certified is None else r.certified.max_over_caps(),
            "rejected": dict(r.rejected), "notes": list(r.notes), "sdp_solves": r.sdp_solves,
            "lyapunov": lyapunov_check(plant.ts_model(), r.design) if r.design.verified else None,
            "history": [float(h) for h in r.history]}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/refine_certified")
    ap.add_argument("--plant", choices=("both", "half-car", "pendulum"), default="both")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--cases", type=int, default=None)
    ap.add_argument("--heldout-cases", type=int, default=None)
    ap.add_argument("--modes", default="certified,uncapped", help="comma list of certified, uncapped")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rows = []
    for name, plant in (("pendulum", InvertedPendulum()), ("half-car", HalfCar())):
        if args.plant not in ("both", name):
            continue
        s = dict(SETTINGS[name])
        for k in ("steps", "cases", "heldout_cases"):
            if getattr(args, k) is not None:
                s[k] = getattr(args, k)
        for mode in args.modes.split(","):
            row = run(name, plant, s, mode == "certified")
            row["settings"] = {k: s[k] for k in ("steps", "cases", "heldout_cases")}
            rows.append(row)
            print(f"{name} {row['mode']}: held-out {row['heldout_before']:.4g} -> {row['heldout_after']:.4g} "
                  f"({100 * row['heldout_change']:+.1f}%), gamma (analysis LMI (gains fixed)) "
                  f"{row['gamma_before']} -> {row['gamma_after']}, verified {row['verified_after']}, "
                  f"Lyapunov check {row['lyapunov']}, rejected {row['rejected']}, notes {row['notes']}")
            write_json(out / "summary.json", {"runs": rows})
    return {"runs": rows}


if __name__ == "__main__":
    main()
