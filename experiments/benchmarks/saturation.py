"""Benchmark: the per-case cost of actuator saturation in the half-car sweep.

The setting of simulate.py (half-car, blended sliding-mode law with boundary layer, bump
road, 3 s, rtol 1e-6, atol 1e-9, 301 saved points), run as `tsfm_jax.sim.sweep` runs it
(`batch_rollout` + metrics, one chunk) on `--cases` load cases, in four variants timed
interleaved in the same process (median of `--reps` warm runs each):

- "no_limits": `HalfCar()` (no `actuator_limits()`: the loop without limits, the baseline);
- "limits_off": actuator limits declared, `make_config(..., saturate=False)` (the opt-out:
  the same computation as the baseline, so its ratio shows the timing noise);
- "limits_inactive": limits +-force_max (2000 N) applied; the clip runs in every stage;
- "limits_binding": limits at `--binding` x the largest commanded peak of the baseline,
  applied, so the cases do saturate (the dynamics change: the step count may change too).

Per variant: warm_s (median; the rounds rotate the order of the variants), per_case_ms,
ratio (its warm time over the baseline's), ratio_min (the same with the fastest run of each:
less sensitive to other load on the machine), compile_s,
mean accepted steps, saturated cases, mean saturated_fraction. Writes
results/benchmarks/saturation.json. Usage:
    python experiments/benchmarks/saturation.py [--cases 256] [--reps 3] [--binding 0.5]
"""

from __future__ import annotations

import argparse
import platform
import time

import equinox as eqx
import jax
import numpy as np
from grad import benchmark_law  # the sibling benchmark script (run from this folder or by path)

import tsfm_jax  # noqa: F401  (float64)
from tsfm_jax._io import write_json
from tsfm_jax.plants import HalfCar
from tsfm_jax.sim import batch_rollout, make_config, metrics, sample_load_cases

T1, RTOL, ATOL, NSAVE = 3.0, 1e-6, 1e-9, 301


def chunk(plant, law, cfg):
    """What one sweep chunk computes (`sim.sweep._chunk_fn`): rollout + metrics per case."""
    res = batch_rollout(plant, law, cfg)
    m = metrics(res, plant)
    return m["u_peak_commanded"], m["saturated_fraction"], res.saturated, res.n_steps, res.status_code


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=256)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--binding", type=float, default=0.5)
    ap.add_argument("--out", default="results/benchmarks/saturation.json")
    a = ap.parse_args(argv)
    law, d = benchmark_law(HalfCar())
    fn = eqx.filter_jit(chunk)
    cfg_on = make_config(T1, n_save=NSAVE, rtol=RTOL, atol=ATOL)
    cfg_off = make_config(T1, n_save=NSAVE, rtol=RTOL, atol=ATOL, saturate=False)

    def batch(plant):
        return sample_load_cases(plant, a.cases, seed=0)

    base = batch(HalfCar())
    t0 = time.perf_counter()
    out0 = jax.block_until_ready(fn(base, law, cfg_on))
    compile0 = time.perf_counter() - t0
    peak = float(np.max(np.asarray(out0[0])))
    bind = a.binding * peak
    limited = HalfCar(force_limit=2000.0)  # +-force_max on both forces
    variants = {"no_limits": (base, cfg_on), "limits_off": (batch(limited), cfg_off),
                "limits_inactive": (batch(limited), cfg_on),
                "limits_binding": (batch(HalfCar(force_limit=bind)), cfg_on)}
    compile_s, outs = {"no_limits": compile0}, {"no_limits": out0}
    for name, (p, c) in variants.items():
        if name == "no_limits":
            continue
        t0 = time.perf_counter()
        outs[name] = jax.block_until_ready(fn(p, law, c))
        compile_s[name] = time.perf_counter() - t0
    warm = {k: [] for k in variants}
    names = list(variants)
    for r in range(a.reps):  # interleaved: every variant once per round, the order rotated each round
        for name in names[r % len(names):] + names[:r % len(names)]:
            p, c = variants[name]
            t0 = time.perf_counter()
            jax.block_until_ready(fn(p, law, c))
            warm[name].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in warm.items()}
    res = {"device": str(jax.devices()[0]), "n_devices": len(jax.devices()), "platform": platform.platform(),
           "design": f"tsfm_jax.synthesis.design ({d.spec.text})", "law": "smc blended, boundary layer width 1e-2",
           "t1": T1, "rtol": RTOL, "atol": ATOL, "n_save": NSAVE, "cases": a.cases, "reps": a.reps,
           "baseline_peak_force_N": peak, "binding_limit_N": bind, "variants": {}}
    for name in variants:
        _, frac, sat, steps, status = (np.asarray(v) for v in outs[name])
        res["variants"][name] = {"warm_s": med[name], "per_case_ms": 1e3 * med[name] / a.cases,
                                 "ratio": med[name] / med["no_limits"],
                                 "ratio_min": min(warm[name]) / min(warm["no_limits"]), "compile_s": compile_s[name],
                                 "warm_runs_s": warm[name], "mean_steps": float(np.mean(steps)),
                                 "saturated_cases": int(np.sum(sat)),
                                 "mean_saturated_fraction": float(np.mean(frac)),
                                 "ok_cases": int(np.sum(status == 0))}
        print(name, res["variants"][name], flush=True)
    write_json(a.out, res)
    print("->", a.out)


if __name__ == "__main__":
    main()
