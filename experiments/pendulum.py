"""The inverted pendulum on a cart, end to end (docs/OWN_PLANT.md): exactness of the sector
model, design + certificate, a sweep of uncertain cases, tracking of an angle reference
(eqs. (60)-(75)), refinement against the plant's own cost with a held-out check.

    python experiments/pendulum.py --out results/pendulum            # 4096 cases
    python experiments/pendulum.py --out /tmp/p --quick              # CI-sized

Writes summary.json and one figure per stage into --out.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tsfm_jax.control import make_law  # noqa: E402
from tsfm_jax.core import STATUS_NAMES  # noqa: E402
from tsfm_jax.plants import InvertedPendulum  # noqa: E402
from tsfm_jax.refinement import Optimizer, Sampling, refine  # noqa: E402
from tsfm_jax.sim import make_config, simulate, sweep  # noqa: E402
from tsfm_jax.synthesis import design  # noqa: E402


def independent_checks(model, d) -> dict:
    """A posteriori, from the returned gains only: every pair loop A_i + B1_i K_j is Hurwitz
    (NumPy eigenvalues) and lambda is an eigenvalue of every A_j + B1_j K_j (Lemma 3)."""
    A, B1, K = np.asarray(model.A), np.asarray(model.B1), np.asarray(d.K)
    r = A.shape[0]
    absc = max(float(np.max(np.linalg.eigvals(A[i] + B1[i] @ K[j]).real)) for i in range(r) for j in range(r))
    lam_dist = max(float(np.min(np.abs(np.linalg.eigvals(A[j] + B1[j] @ K[j]) - d.lam))) for j in range(r))
    return {"max_pair_abscissa": absc, "all_pairs_hurwitz": absc < 0, "max_distance_lam_to_eig": lam_dist}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/pendulum", help="output directory (default: results/pendulum)")
    ap.add_argument("--quick", action="store_true", help="small batches (CI): 32 cases, 3 refinement steps")
    ap.add_argument("--cases", type=int, default=4096, help="uncertain cases of the sweep (default: 4096)")
    ap.add_argument("--steps", type=int, default=40, help="refinement steps (default: 40)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n_cases = 32 if args.quick else args.cases
    steps = 3 if args.quick else args.steps
    train, held = (4, 8) if args.quick else (16, 128)
    secs: dict = {}
    s: dict = {"quick": bool(args.quick)}

    plant = InvertedPendulum()
    t0 = time.perf_counter()
    s["exactness"] = plant.check_model(n_points=10_000, seed=0)
    s["premise_bounds"] = plant.sector_model().report()["premises"]
    secs["exactness"] = time.perf_counter() - t0

    # 1. design + certificate
    t0 = time.perf_counter()
    model = plant.ts_model()
    spec = plant.design_spec()
    d = design(model, plant.default_lam(), spec)
    d.to_json(out / "design.json")
    s["design"] = {"lam": d.lam, "spec": {"channels": list(spec.objective), "bounds": spec.bounds}, "gamma": d.gamma, "verified": bool(d.verified),
                   "independent": independent_checks(model, d)}
    secs["design"] = time.perf_counter() - t0

    # 2. uncertain cases: status, region, reaching time
    t0 = time.perf_counter()
    cases = plant.sample(n_cases, seed=0)
    law = make_law("smc", d)  # eq. (24), the paper's per-rule switch (the default)
    cfg = make_config(plant.default_horizon(), n_save=1001)
    r = sweep(cases.plant, law, cfg, x0=cases.x0, chunk=512, progress=False)
    st = np.asarray(r.status)
    rt = np.asarray(r.metrics["reaching_time"])
    s["sweep"] = {"cases": n_cases, "seed": 0, "status": {STATUS_NAMES[k]: int(np.sum(st == k)) for k in np.unique(st)},
                  "left_region_cases": int(np.sum(r.left_region)),
                  "reaching_time": {"mean": float(np.mean(rt)), "max": float(np.max(rt)),
                                    "finite": int(np.sum(np.isfinite(rt)))},
                  "max_abs_theta_max": float(np.max(r.metrics["max_abs_theta"])),
                  "max_force_max": float(np.max(r.metrics["max_force"]))}
    secs["sweep"] = time.perf_counter() - t0
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    ax[0].hist(rt[np.isfinite(rt)], bins=40)
    ax[0].set(xlabel="reaching time [s]", ylabel="cases", title=f"{n_cases} uncertain cases")
    sc = ax[1].scatter(np.asarray(cases.plant.m), np.asarray(cases.plant.M), c=rt, s=4)
    fig.colorbar(sc, ax=ax[1], label="reaching time [s]")
    ax[1].set(xlabel="m [kg]", ylabel="M [kg]", title="over the parameter box")
    fig.tight_layout()
    fig.savefig(out / "sweep_reaching_time.png", dpi=120)
    plt.close(fig)

    # 3. nominal regulation and tracking of theta_ref = 0.2 sin(t) (eqs. (60)-(75))
    t0 = time.perf_counter()
    res_smc = simulate(plant, law, make_config(plant.default_horizon(), n_save=501))
    gen = plant.tracking_generator()
    res_tr = simulate(plant, make_law("tracking", d), make_config(10.0, n_save=1001))  # the plant's generator
    ref = np.asarray(gen.reference(res_tr.t)[0])
    err = np.asarray(res_tr.x[:, 0]) - ref
    s["tracking"] = {"status": res_tr.status_names(), "left_region": bool(res_tr.left_region),
                     "max_abs_error_after_3s": float(np.max(np.abs(err[np.asarray(res_tr.t) >= 3.0]))),
                     "max_force": float(np.max(np.abs(np.asarray(res_tr.u))))}
    s["nominal_smc"] = {"status": res_smc.status_names(), "left_region": bool(res_smc.left_region),
                        "max_force": float(np.max(np.abs(np.asarray(res_smc.u))))}
    secs["simulate"] = time.perf_counter() - t0
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax[0].plot(res_tr.t, res_tr.x[:, 0], label="theta")
    ax[0].plot(res_tr.t, ref, "--", label="theta_ref = 0.2 sin t")
    ax[0].plot(res_smc.t, res_smc.x[:, 0], ":", label="regulation (SMC), from 0.3 rad")
    ax[0].set(ylabel="angle [rad]")
    ax[0].legend(fontsize=8)
    ax[1].plot(res_tr.t, res_tr.u[:, 0], label="tracking")
    ax[1].plot(res_smc.t, res_smc.u[:, 0], ":", label="regulation")
    ax[1].set(xlabel="t [s]", ylabel="cart force u [N]")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "tracking.png", dpi=120)
    plt.close(fig)

    # 4. refinement against the plant's own cost, held-out check
    t0 = time.perf_counter()
    rr = refine(plant, d, optimizer=Optimizer.adam(steps=steps), cases=Sampling(train=train, heldout=held, seed=0),
                progress=False)
    rr.to_json(out / "refined.json")
    s["refine"] = {"steps": steps, "train_cases": train, "heldout": rr.heldout.to_dict(),
                   "certificate": rr.certificate.to_dict(), "cost": rr.config.cost}
    secs["refine"] = time.perf_counter() - t0
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    ax[0].plot(rr.history, ".-")
    ax[0].set(xlabel="step", ylabel="training objective", title="refinement")
    hb, ha = rr.heldout.before.cost, rr.heldout.after.cost
    ax[1].bar(["LMI design", "refined"], [hb, ha])
    ax[1].set(ylabel="held-out mean cost", title=f"{rr.heldout.n} held-out cases (seed {rr.heldout.seed})")
    fig.tight_layout()
    fig.savefig(out / "refine.png", dpi=120)
    plt.close(fig)

    s["seconds"] = secs
    s["figures"] = ["sweep_reaching_time.png", "tracking.png", "refine.png"]
    (out / "summary.json").write_text(json.dumps(s, indent=1, default=float))
    print(json.dumps({k: s[k] for k in ("design", "sweep", "tracking")}, indent=1, default=float))
    print("held-out cost before / after:", hb, ha, "| certified after:", rr.certificate.after.verified)
    return s


if __name__ == "__main__":
    main()
