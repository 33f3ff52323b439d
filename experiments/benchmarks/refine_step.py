"""Cost of one certified refinement step against one uncapped step, on Example 2 (the
half-car at the paper's lambda = -30, its design specification).

One run per mode (refine's certified default, and Uncapped()), `--steps` steps on
`--cases` training cases; a step's time is the wall time between consecutive accepted
points (refine's callback), so the first step's compilation is excluded; the median over
the steps is reported, and their ratio. A certified step is an uncapped one plus the
barrier's value and gradient (Cholesky of every analysis LMI block), the line search's
feasibility tests and a few Newton steps that re-centre the carried (X, Z).

Beside them, what a user waits for the first time (`first_call`): one certified `refine`
of the design (2 steps, 2 training and 2 held-out cases) in a fresh interpreter, wall and
CPU seconds of that call, every compile included (JAX's persistent cache off).

    python experiments/benchmarks/refine_step.py [--steps 6 --cases 8]

Prints the figures and writes results/benchmarks/refine_step.json and
docs/benchmarks/refine_step.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

import tsfm_jax  # noqa: E402,F401  (float64)
from tsfm_jax._io import write_json  # noqa: E402
from tsfm_jax.plants import HalfCar  # noqa: E402
from tsfm_jax.refinement import Certified, Optimizer, Sampling, Uncapped, refine  # noqa: E402
from tsfm_jax.synthesis import design  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def step_times(plant, d, certified, steps, cases) -> dict:
    stamps = []
    r = refine(plant, d, optimizer=Optimizer.adam(steps=steps), cases=Sampling(train=cases, heldout=2), progress=False,
               certification=Certified() if certified else Uncapped(),
               callback=lambda *a: stamps.append(time.perf_counter()))
    dt = np.diff(np.asarray(stamps))
    return {"median_step_s": float(np.median(dt)) if dt.size else float("nan"), "steps_s": dt.tolist(),
            "accepted": int(np.sum(r.accepted)), "rejected": dict(r.rejected), "train_s": r.seconds["train"]}


FIRST_CALL = """
import json, time
import tsfm_jax
from tsfm_jax.plants import HalfCar
from tsfm_jax.refinement import Optimizer, Sampling, refine
from tsfm_jax.synthesis import design
plant = HalfCar()
d = design(plant, plant.default_lam(), plant.design_spec())
t0, c0 = time.perf_counter(), time.process_time()
refine(plant, d, optimizer=Optimizer.adam(steps=2), cases=Sampling(train=2, heldout=2), progress=False)
print("RESULT", json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}))
"""


def first_call() -> dict:
    """The first certified `refine` in a fresh interpreter (module docstring)."""
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    r = subprocess.run([sys.executable, "-c", FIRST_CALL], env=env, capture_output=True, text=True, timeout=1800)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-3000:])
    res = json.loads(r.stdout.split("RESULT", 1)[1])
    return {"steps": 2, "cases": 2, "heldout": 2, "certified_wall_s": res["wall_s"], "certified_cpu_s": res["cpu_s"]}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=6, help="steps per run (the first is not timed)")
    ap.add_argument("--cases", type=int, default=8, help="training cases")
    args = ap.parse_args(argv)
    plant = HalfCar()
    d = design(plant, plant.default_lam(), plant.design_spec())
    out = {"plant": "HalfCar", "lam": float(d.lam), "steps": args.steps, "cases": args.cases,
           "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform()}}
    out["uncapped"] = step_times(plant, d, False, args.steps, args.cases)
    out["certified"] = step_times(plant, d, True, args.steps, args.cases)
    out["ratio"] = out["certified"]["median_step_s"] / out["uncapped"]["median_step_s"]
    out["first_call"] = first_call()
    print(f"one step on Example 2 ({args.cases} cases): uncapped {out['uncapped']['median_step_s']:.3f} s, "
          f"certified {out['certified']['median_step_s']:.3f} s, ratio {out['ratio']:.2f}; a first certified "
          f"refine in a fresh process {out['first_call']['certified_wall_s']:.1f} s")
    for p in (ROOT / "results" / "benchmarks" / "refine_step.json", ROOT / "docs" / "benchmarks" / "refine_step.json"):
        write_json(p, out)
        print(f"written: {p}")
    return out


if __name__ == "__main__":
    main()
