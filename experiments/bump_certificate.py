"""Example 2's constraint ratios certified along the bump itself (synthesis/bump.py,
reproduce/example2_peak.py `bump_certificate`) for the shipped peak design (lambda = PEAK_LAM),
in the quick and the full configuration of the reproduce stage, against dense DOP853 solves
of the frozen loop at the 8 corners of the mass box and the cells' centres, and against the
PDC and sliding-mode simulations over the bump on n mass-box cases (seed 0, as the stage).
Writes docs/benchmarks/bump_certificate.json. --scan: instead, the full-mode lambda scan of
the peak design (reproduce/example2_peak.py `lambda_scan`) with each design's bump bound in
the quick configuration -> docs/benchmarks/bump_scan.json.

    python experiments/bump_certificate.py [--n 4096] [--scan]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np
import scipy.integrate

ROOT = Path(__file__).resolve().parents[1]


def dense_rows(p, K, th, t1=4.0):
    """max_t of the six constraint ratios (tire rows at the true static loads) of the frozen
    loop at normalized premises th, DOP853 between the road's events."""
    from tsfm_jax.reproduce import example2_peak as ep
    from tsfm_jax.synthesis import as_system
    from tsfm_jax.synthesis.bump import memberships

    sysm, sec, road, G = as_system(p), p.sector(), ep.bump_road(p), ep.matched_gain(p)
    h = memberships(sec.rules, th)
    Kh = np.tensordot(h, K, 1)
    Acl = np.tensordot(h, sysm.A, 1) + np.tensordot(h, sysm.B1, 1) @ (Kh + G)
    rows = (sysm.C[0] + sysm.D[0] @ Kh)[list(ep.BUMP_ROWS)]
    ev = sorted({0.0, t1, *road.delays, *(t + road.duration for t in road.delays)})
    x, worst = np.zeros(8), np.zeros(6)
    for a, c in itertools.pairwise(ev):
        s = scipy.integrate.solve_ivp(lambda t, x: Acl @ x + sysm.B2[0] @ road(t), (a, c), x, method="DOP853",
                                      rtol=1e-10, atol=1e-12, t_eval=np.linspace(a, c, 8001))
        worst = np.maximum(worst, np.abs(rows @ s.y).max(axis=1))
        x = s.y[:, -1]
    return worst * ep._row_scale(p)(np.asarray(th)[None])[0]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--out", default=None)
    ap.add_argument("--scan", action="store_true")
    a = ap.parse_args()
    if a.scan:
        from tsfm_jax.plants import HalfCar
        from tsfm_jax.reproduce import example2_peak as ep

        p = HalfCar()
        rows = ep.lambda_scan(p, progress=print, bump=lambda d: ep._scan_bump(p, d))
        res = {"lambda_scan": rows, "pick_true_worst_gain": ep.scan_pick(rows),
               "pick_bump_bound": ep.scan_pick(rows, "bump_bound")}
        Path(a.out or ROOT / "docs" / "benchmarks" / "bump_scan.json").write_text(json.dumps(res, indent=1))
        print(json.dumps(res, indent=1))
        return
    a.out = a.out or str(ROOT / "docs" / "benchmarks" / "bump_certificate.json")
    from tsfm_jax.control import make_law
    from tsfm_jax.plants import HalfCar
    from tsfm_jax.reproduce import example2_peak as ep
    from tsfm_jax.reproduce._common import smc_law
    from tsfm_jax.reproduce.example2 import T1
    from tsfm_jax.sim import sample_load_cases
    from tsfm_jax.synthesis import design

    p = HalfCar()
    t0 = time.perf_counter()
    d = design(p, ep.PEAK_LAM, ep.PEAK_SPEC)
    out: dict = {"lam": ep.PEAK_LAM, "design_verified": bool(d.verified), "design_seconds": time.perf_counter() - t0,
                 "energy_to_peak_bound": d.certificate.channels["constraint"].gamma * ep.road_energy(p)}
    K = np.asarray(d.K)
    for quick in (True, False):
        out["quick" if quick else "full"] = ep.bump_certificate(p, K, quick)
    corners = {str(th): dense_rows(p, K, th).tolist() for th in itertools.product((0.0, 1.0), repeat=3)}
    cells = ep.BUMP_CELLS[False]
    centres = {}
    for i in range(cells[0]):
        th = ((i + 0.5) / cells[0], 0.5, 0.5)
        centres[str(th)] = dense_rows(p, K, th).tolist()
    out["dense_corners"], out["dense_centres"] = corners, centres
    out["dense_worst"] = np.max(np.array(list(corners.values()) + list(centres.values())), axis=0).tolist()
    cases = sample_load_cases(p, a.n, seed=0)
    n_save = ep.N_SAVE[False]
    t0 = time.perf_counter()
    sims = {"PDC": ep._ratios(cases, make_law("pdc", d), T1, n_save),
            "sliding mode": ep._ratios(cases, smc_law(d), T1, n_save)}
    out["simulations"], out["cases"], out["sim_seconds"] = sims, a.n, time.perf_counter() - t0
    for k in ("quick", "full"):
        out[k] = ep.check_against_simulation(out[k], sims["PDC"], "PDC")
    Path(a.out).write_text(json.dumps(out, indent=1))
    print(json.dumps({k: out[k] for k in ("quick", "full")}, indent=1)[:3000])
    print("dense worst", out["dense_worst"], "sims", {k: v["worst_constraint_ratio"] for k, v in sims.items()})


if __name__ == "__main__":
    main()
