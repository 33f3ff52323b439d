"""Measured: the region-of-validity certificate of the pendulum's default design
(synthesis/region.py) against 4096 simulated cases, and the flexible arm's input bound
(tests/_flexible_arm.py) against 1024. Writes docs/benchmarks/region_of_validity.json (committed; the source of
docs/METHOD.md section 15's figures).

Pendulum: declared box |theta|, |theta'| <= 0.1, gust |w(t)| <= 1 rad/s^2 (the plant's
default sin^2 pulse of peak `gust` = 1). The fixed-gain analysis bisects the largest
certified scale s of the box; 4096 cases (masses uniform in their box, initial states from
s x box, vertices first) are simulated with the PDC law on the nonlinear plant, and again
from 2 s x box. Arm: the H2 design's fixed-gain input bound from the declared box against
the simulated peak |u| over 1024 cases (gust 0).

    python experiments/region_of_validity.py [--n 4096] [--n-arm 1024]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--n-arm", type=int, default=1024)
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks" / "region_of_validity.json"))
    a = ap.parse_args()
    t_start = time.perf_counter()
    from _flexible_arm import FlexibleArm

    from tsfm_jax.control import PDC
    from tsfm_jax.core.initial_set import InitialSet
    from tsfm_jax.core.region import Disturbance, RegionRequest
    from tsfm_jax.plants.inverted_pendulum import InvertedPendulum
    from tsfm_jax.sim import make_config, simulate
    from tsfm_jax.sim.region import crosscheck
    from tsfm_jax.sim.sweep import sample_load_cases
    from tsfm_jax.synthesis import certify_gains, design
    from tsfm_jax.synthesis.region import certify_region, scaled_set

    out: dict = {"date": time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime()),
                 "command": " ".join(["python experiments/region_of_validity.py", *sys.argv[1:]])}
    p = InvertedPendulum()
    d = design(p, p.default_lam())
    box = InitialSet.box([-0.1, -0.1], [0.1, 0.1])
    t0 = time.perf_counter()
    c = certify_region(p, d.K, RegionRequest(box, Disturbance(1.0, "peak")))
    out["pendulum"] = {"declared_box": [list(box.box_lo), list(box.box_hi)], "disturbance": c.disturbance.to_dict(),
                       "verified": c.verified, "face_ratios": list(c.face_ratios), "alpha": c.alpha,
                       "largest_scale": c.largest_scale, "largest_disturbance": c.largest_disturbance,
                       "certify_seconds": time.perf_counter() - t0}
    plants = sample_load_cases(p, a.n, seed=0)
    for name, fac in (("certified_box", 1.0), ("twice_certified_box", 2.0)):
        cc = crosscheck(plants, d, c, scaled_set(box, c.largest_scale * fac), a.n, seed=1, t1=5.0)
        out["pendulum"][name] = cc.to_dict()
        print(name, cc)
    arm = FlexibleArm()
    da = design(arm, arm.default_lam())
    ca = certify_gains(arm, da.K, ("angle",), lam=da.lam, input_bound=(200.0,), initial_set=arm.initial_set())
    x0 = arm.initial_set().sample(np.random.default_rng(0), a.n_arm)
    res = simulate(arm.sample(a.n_arm, seed=0).plant, PDC.from_design(da), make_config(5.0), x0=x0)
    peak = float(np.max(np.abs(np.asarray(res.u))))
    out["flexible_arm"] = {"certified_u": ca.input_bound.mu[0], "simulated_peak_u": peak, "n": a.n_arm,
                           "initial_box": [list(map(float, arm.initial_set().box_lo)), list(map(float, arm.initial_set().box_hi))],
                           "ratio": ca.input_bound.mu[0] / peak}
    out["seconds"] = time.perf_counter() - t_start
    print(json.dumps(out, indent=1))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
