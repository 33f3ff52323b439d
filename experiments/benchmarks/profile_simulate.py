"""Where the forward simulation's time goes -> results/benchmarks/profile_simulate.json.

Half-car, the benchmark law of simulate.py (SMC, boundary layer), 3 s, rtol 1e-6 /
atol 1e-9, 301 saved points, `--cases` (4096) load cases:

1. XLA's cost analysis of the compiled batch solve (flops, bytes accessed).
2. The ODE right-hand side alone (plant field + law, vmapped over the cases, jitted,
   called in a lax.fori_loop so per-call dispatch does not count): seconds per evaluation
   for the whole batch; times the number of evaluations the adaptive solve makes
   (Tsit5: 6 per attempted step after the first, FSAL) gives the share of the solve
   spent in the right-hand side; the rest is the solver's own work (error estimate, step
   control, dense output for the saved times, the divergence event, loop overhead).
3. Variants timed in the same run, interleaved: the default; without the divergence
   event; the per-chunk batch size CHUNK (128, 256, 512, one solve of all cases).

All on one device (`batch_rollout(split=False)`): the profile of one core's solve; simulate.py
times the cases divided over all cores.

Run: python experiments/benchmarks/profile_simulate.py [--quick] (quick: 1024 cases).
"""

from __future__ import annotations

import argparse
import platform
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from grad import benchmark_law  # the sibling benchmark script (run from this folder or by path)

import tsfm_jax  # noqa: F401
from tsfm_jax._io import write_json
from tsfm_jax.plants import HalfCar
from tsfm_jax.sim import batch_rollout, closed_loop, make_config, sample_load_cases

T1, RTOL, ATOL, NSAVE = 3.0, 1e-6, 1e-9, 301


def timed(f, *args, reps=3):
    f(*args)
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cases", type=int, default=None)
    ap.add_argument("--out", default="results/benchmarks/profile_simulate.json")
    a = ap.parse_args(argv)
    n = a.cases or (1024 if a.quick else 4096)
    plant = HalfCar()
    law, _ = benchmark_law(plant)
    cfg = make_config(T1, n_save=NSAVE, rtol=RTOL, atol=ATOL)
    p = sample_load_cases(plant, n, seed=0)
    out = {"device": str(jax.devices()[0]), "platform": platform.platform(), "cases": n}

    fwd = jax.jit(lambda p: batch_rollout(p, law, cfg, split=False))
    comp = fwd.lower(p).compile()
    ca = comp.cost_analysis()
    ca = ca[0] if isinstance(ca, (list, tuple)) else ca
    out["xla_cost_analysis"] = {k: float(v) for k, v in (ca or {}).items()
                                if k in ("flops", "bytes accessed", "transcendentals", "optimal_seconds")}
    res = fwd(p)
    steps = np.asarray(res.n_steps)
    t_solve = timed(fwd, p)
    out["solve_s"] = t_solve
    out["ms_per_case"] = 1e3 * t_solve / n
    out["accepted_steps"] = {"mean": float(steps.mean()), "max": int(steps.max())}

    # 2. right-hand side alone, for the whole batch, K evaluations in a fori_loop
    def rhs_all(pb, xs, t):
        def one(pl, x):
            bound = law.bind(pl)
            aux = bound.init_aux(0.0, x)
            return closed_loop._rhs(t, (x, aux), (closed_loop._field(pl), bound))[0]
        return jax.vmap(one, in_axes=(closed_loop.plant_axes(pb), 0))(pb, xs)

    K = 200

    @jax.jit
    def loop(pb, xs):
        def body(i, carry):
            return carry + 1e-9 * rhs_all(pb, carry, 0.01 * i)
        return jax.lax.fori_loop(0, K, body, xs)

    xs = jnp.asarray(np.asarray(res.x)[:, 50, :])
    t_rhs = timed(loop, p, xs) / K
    n_eval = float(6 * steps.mean() * 1.05)  # FSAL Tsit5, ~5% rejected steps (not counted by n_steps)
    out["rhs"] = {"seconds_per_batch_eval": t_rhs, "ns_per_case_eval": 1e9 * t_rhs / n,
                  "evaluations_per_case_est": n_eval,
                  "share_of_solve_est": t_rhs * n_eval / t_solve}

    # 3. variants, interleaved
    def no_event_rollout(pl, lw, c, x0=None):
        orig = diffrax.Event
        try:
            diffrax.Event = lambda *a_, **k_: None  # diffeqsolve(event=None)
            return batch_rollout(pl, lw, c, x0, split=False)
        finally:
            diffrax.Event = orig

    variants = {"default": fwd}
    ne = jax.jit(lambda p: no_event_rollout(p, law, cfg))
    variants["no_divergence_event"] = ne
    orig_chunk = closed_loop.CHUNK
    for ch in (128, 512, n):
        closed_loop.CHUNK = ch
        variants[f"CHUNK={ch}"] = jax.jit(lambda p: batch_rollout(p, law, cfg, split=False)).lower(p).compile()
    closed_loop.CHUNK = orig_chunk
    times = {k: [] for k in variants}
    for f in variants.values():
        jax.block_until_ready(f(p))
    for _ in range(2 if a.quick else 3):
        for k, f in variants.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(p))
            times[k].append(time.perf_counter() - t0)
    out["variants_s"] = {k: float(np.median(v)) for k, v in times.items()}
    out["variants_ratio_to_default"] = {k: v / out["variants_s"]["default"] for k, v in out["variants_s"].items()}
    print(out)
    write_json(a.out, out)
    print("->", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
