"""`tune`'s routes on the pendulum and the half-car (docs/METHOD.md section 13, the `tune`
paragraph): the start (the plant's default lambda), the gradient runs (certified, lambda
trained) from the start and from the dense route's best point within the start's gammas,
the dense route's best point, its best point within the start's gammas, and its best point
refined. Each row: lambda, training and held-out cost (one normalization: the start's
training means), the certified gammas (analysis LMI, gains fixed) and their source, whether
every gamma is at or below the start's, SDP solves and seconds.

    nice -n 5 python experiments/tune_routes.py --out docs/benchmarks/tune_routes.json \
        [--plants pendulum,half-car]

Settings per plant (`SETTINGS`): the pendulum 100 Adam steps, 16 training and 32 held-out
cases; the half-car 60 steps, 16 and 64; 12 swept lambdas, learning rate 0.02, seed 0 (the
`tsfm-jax tune` defaults otherwise). The file is rewritten after each plant, keeping the
other plants' entries, so `--plants` can rerun one.
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
import time
from pathlib import Path

import tsfm_jax
from tsfm_jax._io import write_json
from tsfm_jax.plants import HalfCar, InvertedPendulum
from tsfm_jax.refinement import Optimizer, Sampling, tune
from tsfm_jax.refinement.result import ANALYSIS_LMI

ROOT = Path(__file__).resolve().parents[1]
PLANTS = {"pendulum": InvertedPendulum, "half-car": HalfCar}
SETTINGS = {"pendulum": {"steps": 100, "cases": 16, "heldout": 32, "n_dense": 12, "lr": 0.02, "seed": 0},
            "half-car": {"steps": 60, "cases": 16, "heldout": 64, "n_dense": 12, "lr": 0.02, "seed": 0}}
#: row key of TuneResult -> the route's name in the file
ROUTES = {"start": "start", "gradient_from_start": "gradient from start",
          "gradient_from_feasible": "gradient from dense feasible", "tuned": "tuned (the better by training cost)",
          "dense_best": "dense best", "dense_feasible": "dense feasible", "dense_refined": "dense refined"}


def _git() -> dict:
    """The commit the run starts from, and whether the code it runs (tsfm_jax/, experiments/)
    differs from it."""
    def run(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    return {"commit": run("rev-parse", "HEAD"),
            "dirty": bool(run("status", "--porcelain", "--untracked-files=no", "--", "tsfm_jax", "experiments"))}


def rows_of(res) -> list[dict]:
    """One row per route of a TuneResult (module docstring)."""
    lams, ok, n, sec = res.lams(), res.within_start(), res.sdp_solves, res.seconds
    solves = {"start": 1, "gradient_from_start": n.get("gradient_from_start"),
              "gradient_from_feasible": n.get("gradient_from_feasible"), "tuned": n.get("tuned"),
              "dense_best": n.get("dense_sweep"), "dense_feasible": n.get("dense_sweep"), "dense_refined": n.get("dense")}
    secs = {"gradient_from_start": sec.get("gradient_from_start"), "gradient_from_feasible": sec.get(
        "gradient_from_feasible"), "tuned": sec.get("tuned"), "dense_best": sec.get("dense_sweep"),
        "dense_feasible": sec.get("dense_sweep"), "dense_refined": sec.get("dense")}
    out = []
    for key, name in ROUTES.items():
        if key not in lams:
            continue
        out.append({"route": name, "key": key, "lam": lams[key], "train_cost": res.train.get(key),
                    "heldout_cost": res.heldout.get(key), "gamma": dict(res.gamma.get(key, {})),
                    "gamma_source": ANALYSIS_LMI, "within_start": ok.get(key), "sdp_solves": solves[key],
                    "seconds": secs.get(key)})
    return out


def one(name: str, s: dict) -> dict:
    plant = PLANTS[name]()
    git, date = _git(), datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")  # where the run starts
    t0 = time.perf_counter()
    res = tune(plant, optimizer=Optimizer.adam(s["steps"], s["lr"]),
               cases=Sampling(train=s["cases"], heldout=s["heldout"], seed=s["seed"]), n_dense=s["n_dense"])
    wall = time.perf_counter() - t0
    d = res.to_dict()
    tuned_ok = res.within_start().get("tuned", False)
    fe = res.heldout.get("dense_feasible")
    return {"plant": type(plant).__name__, "settings": s, "seconds": wall, "version": tsfm_jax.__version__,
            "git": git, "date": date, "rows": rows_of(res),
            "won": res.won, "selected_by": "training cost", "box": list(res.box),
            "dense_feasible": d["dense_feasible"], "dense": d["dense"], "gradient_runs": d["gradient_runs"],
            "verified": d["verified"],
            # the claim, checked on the returned numbers: tuned within the start's gammas, and its measured
            # held-out cost at or below the dense route's best point within them
            "check": {"tuned_within_start": bool(tuned_ok),
                      "tuned_heldout_at_or_below_dense_feasible": None if fe is None
                      else bool(res.heldout["tuned"] <= fe)}}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/benchmarks/tune_routes.json")
    ap.add_argument("--plants", default=",".join(PLANTS))
    args = ap.parse_args(argv)
    names = [p.strip() for p in args.plants.split(",") if p.strip()]
    bad = [p for p in names if p not in PLANTS]
    if bad or not names:
        ap.error(f"--plants: expected names from {sorted(PLANTS)}, got {args.plants!r}")
    out = Path(args.out)
    for name in names:
        rec = one(name, SETTINGS[name])
        print(f"{name}: {rec['seconds']:.0f} s, won {rec['won']}, check {rec['check']}", flush=True)
        for r in rec["rows"]:
            print(f"  {r['route']}: lambda {r['lam']:.4g}, train {r['train_cost']}, held-out {r['heldout_cost']:.4g}, "
                  f"gamma {r['gamma']}, within {r['within_start']}, SDP {r['sdp_solves']}", flush=True)
        old = json.loads(out.read_text()) if out.exists() else {}
        plants = {**old.get("plants", {}), name: rec}
        write_json(out, {"command": f"python experiments/tune_routes.py --out {args.out} --plants {args.plants}",
                         "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                         "version": tsfm_jax.__version__, "git": _git(), "plants": plants})
    return json.loads(out.read_text())


if __name__ == "__main__":
    main()
