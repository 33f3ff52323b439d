"""Benchmark: half-car, sliding-mode law (boundary layer), bump road, 3 s, rtol 1e-6, atol 1e-9.

For 1, 256 and 4096 load cases: compile_s, warm_s, per_case_ms (JAX, the cases divided over
this process's devices: one per CPU core, `tsfm_jax._cores`, as `simulate` runs them) and
one_device_per_case_ms / split_speedup (the same cases on one device, split=False, timed
interleaved with the split run);
the same cases with scipy solve_ivp (RK45, same tolerances, NumPy right-hand side) looped
over `--scipy-cases` cases: scipy_per_case_ms, speedup_vs_scipy (timed at the same tolerances),
max_abs_dev (JAX vs that same-tolerance SciPy run: the difference of two rtol-1e-6 integrators),
max_abs_dev_vs_ref (JAX vs a tight SciPy DOP853 reference, rtol 1e-10 / atol 1e-13: the JAX
solution's own error) and scipy_dev_vs_ref (the same-tolerance SciPy run's own error), all over
the states at the saved times; grad_over_forward: time of jax.grad of the mean cost over 256 cases divided
by the forward time, both on one device (grad.py has the other settings). Writes results/benchmarks/simulate.json. Usage:
    python experiments/benchmarks/simulate.py [--quick] [--sizes 1 256 4096] [--scipy-cases 8]
(quick: sizes 1 256 1024, 4 SciPy cases, gradient over 64 cases).
"""

from __future__ import annotations

import argparse
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np
from grad import benchmark_law, measure  # the sibling benchmark script (run from this folder or by path)
from scipy.integrate import solve_ivp

import tsfm_jax  # noqa: F401  (float64)
from tsfm_jax._io import write_json
from tsfm_jax.plants import HalfCar
from tsfm_jax.sim import batch_rollout, make_config, sample_load_cases

T1, RTOL, ATOL, NSAVE = 3.0, 1e-6, 1e-9, 301
REF_RTOL, REF_ATOL = 1e-10, 1e-13  # the accuracy reference (not timed)


def numpy_rhs(plant1, law):
    """Independent NumPy closed loop for one case (HalfCar equations, blended SMC)."""
    A, B1, B2, _, _ = (np.asarray(a) for a in plant1._true())
    m = plant1.ts_model()
    h = np.asarray(plant1.memberships())
    K, S = np.asarray(law.K), np.asarray(law.S)
    Kb, Sb = np.einsum("r,rmn->mn", h, K), np.einsum("r,rmn->mn", h, S)
    SB1 = S @ np.asarray(m.B1)
    fg, margin, eta, width = float(plant1.fault_gain), float(law.gain.margin), float(law.gain.floor), float(law.switch.width)
    V, L, H = float(plant1.speed), float(plant1.bump_length), float(plant1.bump_height)
    om, delay = 2 * np.pi * V / L, (float(plant1.l1) + float(plant1.l2)) / V

    def bump(t):
        return 0.5 * H * om * np.sin(om * t) if 0 <= t <= L / V else 0.0

    def f(t, x):
        g = fg * np.array([x[0], x[0]])
        rho = (1 + margin) * np.max(np.linalg.norm(SB1 @ g, axis=-1)) + eta
        sig = Sb @ x
        u = Kb @ x - rho * sig / (np.linalg.norm(sig) + width)
        return A @ x + B1 @ (u + g) + B2 @ np.array([bump(t), bump(t - delay)])

    return f


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--scipy-cases", type=int, default=None)
    ap.add_argument("--grad-cases", type=int, default=None)
    ap.add_argument("--out", default="results/benchmarks/simulate.json")
    a = ap.parse_args(argv)
    a.sizes = a.sizes or ([1, 256, 1024] if a.quick else [1, 256, 4096])
    a.scipy_cases = a.scipy_cases or (4 if a.quick else 8)
    a.grad_cases = a.grad_cases or (64 if a.quick else 256)
    plant = HalfCar()
    law, d = benchmark_law(plant)  # the half-car's default specification, verified
    source = f"tsfm_jax.synthesis.design ({d.spec.text})"
    cfg = make_config(T1, n_save=NSAVE, rtol=RTOL, atol=ATOL)
    fwd = jax.jit(lambda p, lw: batch_rollout(p, lw, cfg).x)
    fwd1 = jax.jit(lambda p, lw: batch_rollout(p, lw, cfg, split=False).x)
    out = {"device": str(jax.devices()[0]), "n_devices": len(jax.devices()), "platform": platform.platform(),
           "design": source, "law": "smc blended, boundary layer width 1e-2", "t1": T1, "rtol": RTOL, "atol": ATOL,
           "n_save": NSAVE,
           "deviation_note": ("speedup_vs_scipy times SciPy RK45 at the same rtol/atol as JAX. max_abs_dev "
                              "is JAX minus that same-tolerance SciPy run, i.e. the difference of two "
                              "rtol-1e-6 integrators (each has an error of that order: see "
                              "scipy_dev_vs_ref). max_abs_dev_vs_ref is JAX minus an untimed DOP853 "
                              f"reference at rtol {REF_RTOL:g} / atol {REF_ATOL:g}: the JAX solution's "
                              "own error. All: max over states and saved times of the first scipy_cases "
                              "cases."),
           "sizes": {}}
    for n in a.sizes:
        p = sample_load_cases(plant, n, seed=0) if n > 1 else plant
        t0 = time.perf_counter()
        x = fwd(p, law).block_until_ready()
        compile_s = time.perf_counter() - t0
        x1 = fwd1(p, law).block_until_ready()
        warms, warms1 = [], []
        for _ in range(3):  # interleaved: split (all devices) / one device
            t0 = time.perf_counter()
            x = fwd(p, law).block_until_ready()
            warms.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            fwd1(p, law).block_until_ready()
            warms1.append(time.perf_counter() - t0)
        warm, warm1 = float(np.median(warms)), float(np.median(warms1))
        split_dev = float(np.max(np.abs(np.asarray(x) - np.asarray(x1))))
        x = np.asarray(x).reshape(-1 if n > 1 else 1, NSAVE, 8)
        k = min(a.scipy_cases, n)
        ts = np.asarray(cfg.ts)
        t0 = time.perf_counter()
        refs = []
        for i in range(k):
            p1 = jax.tree_util.tree_map(lambda v, i=i: v[i] if jnp.ndim(v) else v, p)
            r = solve_ivp(numpy_rhs(p1, law), (0, T1), np.zeros(8), method="RK45", rtol=RTOL, atol=ATOL, t_eval=ts)
            refs.append(r.y.T)
        sc = (time.perf_counter() - t0) / k
        tight = []
        for i in range(k):
            p1 = jax.tree_util.tree_map(lambda v, i=i: v[i] if jnp.ndim(v) else v, p)
            r = solve_ivp(numpy_rhs(p1, law), (0, T1), np.zeros(8), method="DOP853", rtol=REF_RTOL,
                          atol=REF_ATOL, t_eval=ts)
            tight.append(r.y.T)
        refs, tight = np.stack(refs), np.stack(tight)
        dev = float(np.max(np.abs(x[:k] - refs)))
        out["sizes"][str(n)] = {"compile_s": compile_s, "warm_s": warm, "per_case_ms": 1e3 * warm / n,
                                "one_device_per_case_ms": 1e3 * warm1 / n, "split_speedup": warm1 / warm,
                                "split_vs_one_device_max_abs_dev": split_dev,
                                "scipy_cases": k, "scipy_per_case_ms": 1e3 * sc,
                                "speedup_vs_scipy": sc / (warm / n), "max_abs_dev": dev,
                                "max_abs_dev_vs_ref": float(np.max(np.abs(x[:k] - tight))),
                                "scipy_dev_vs_ref": float(np.max(np.abs(refs - tight))),
                                "all_finite": bool(np.all(np.isfinite(x)))}
        print(n, out["sizes"][str(n)], flush=True)
    # gradient of the mean cost over grad-cases load cases w.r.t. K
    ng = a.grad_cases
    pg = sample_load_cases(plant, ng, seed=1)

    g = measure(law, pg, cfg, fd=False, split=False)  # grad.py's measurement (interleaved, medians)
    out["grad"] = {"cases": ng, **{k: g[k] for k in ("forward_s", "grad_s", "grad_compile_s",
                                                     "grad_over_forward", "grad_finite")}}
    print(out["grad"], flush=True)
    write_json(a.out, out)
    print("->", a.out)


if __name__ == "__main__":
    main()
