"""Benchmark of gradients through the closed loop -> results/benchmarks/grad.json.

The cost of simulate.py's gradient figure: mean over `--cases` (256) half-car load cases
of rms_heave^2 + rms_pitch^2, 3 s bump road, 301 saved points, gradient w.r.t. the rule
gains K. For each setting: forward_s (warm), grad_s (warm), grad_compile_s,
grad_over_forward (the same setting's forward), grad_over_default_forward (over the
default adaptive forward on the same devices), cost_rel_dev (the setting's cost against the
default adaptive cost: a training integrator's own error) and the agreement of the
directional derivative <grad, v> with a central finite difference of the SAME cost (step
1e-4 relative to |K|, random direction v), fd_rel_err.

Settings (all on one device, `batch_rollout(split=False)`, unless named "split"):
- "default": diffrax Tsit5, PID rtol 1e-6 / atol 1e-9, RecursiveCheckpointAdjoint().
- "fixed_tsit5": diffrax Tsit5 with ConstantStepSize (as many steps as the adaptive solve),
  checkpoints = steps.
- "rk4_steps=300": the fixed-step RK4 training integrator (`make_config(steps=300)`,
  sim/fixed.py: lax.scan, no interpolation, plain reverse mode).
- "rk4_steps=300+n_save=31": the same with 31 saved points.
- "default split" / "rk4_steps=300 split": the batch divided over this process's devices
  (one per CPU core, `tsfm_jax._cores`), as `simulate` and sweeps run it; their
  grad_over_default_forward is over the split default forward.

Run: python experiments/benchmarks/grad.py [--quick] [--cases 256] (quick: 64 cases).
"""

from __future__ import annotations

import argparse
import platform
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import tsfm_jax  # noqa: F401  (float64)
from tsfm_jax._io import write_json
from tsfm_jax.control import Blended, BoundaryLayer, SlidingMode
from tsfm_jax.plants import HalfCar
from tsfm_jax.sim import batch_rollout, make_config, metrics, sample_load_cases
from tsfm_jax.synthesis import IPM, design

T1, RTOL, ATOL, NSAVE, LAM, WIDTH = 3.0, 1e-6, 1e-9, 301, -10.0, 1e-2


def benchmark_law(plant):
    """(law, design) shared by the simulation benchmarks: the design layer's structured H2
    design of `plant` with its default specification (`design_spec()`) at lambda = LAM, solver
    ipm, checked verified; the sliding-mode law with boundary layer width WIDTH in the blended
    mixing (the law these benchmarks have always timed; simulate.py's NumPy reference is it)."""
    d = design(plant, LAM, plant.design_spec(), solver=IPM())
    if not d.verified:
        raise RuntimeError(f"benchmark design at lam={LAM} is not verified: {d.status}")
    return SlidingMode.from_design(d, switch=BoundaryLayer(WIDTH), mixing=Blended()), d


def measure(law, pg, cfg, reps=3, fd=True, split=False):
    def cost(K, p):
        lw = law.__class__(**{**law.__dict__, "K": K})
        m = metrics(batch_rollout(p, lw, cfg, split=split), p)
        return jnp.mean(m["rms_heave"] ** 2 + m["rms_pitch"] ** 2)

    fcost = jax.jit(cost)
    gcost = jax.jit(jax.grad(cost))
    t0 = time.perf_counter()
    c0 = float(fcost(law.K, pg))
    fcomp = time.perf_counter() - t0
    t0 = time.perf_counter()
    g = gcost(law.K, pg).block_until_ready()
    gcomp = time.perf_counter() - t0
    tf, tg = [], []
    for _ in range(reps):  # interleaved forward / gradient
        t0 = time.perf_counter()
        fcost(law.K, pg).block_until_ready()
        tf.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        gcost(law.K, pg).block_until_ready()
        tg.append(time.perf_counter() - t0)
    out = {"cost": c0, "forward_compile_s": fcomp, "grad_compile_s": gcomp, "forward_s": float(np.median(tf)),
           "grad_s": float(np.median(tg)), "grad_over_forward": float(np.median(tg) / np.median(tf)),
           "grad_finite": bool(np.all(np.isfinite(np.asarray(g))))}
    if fd:
        rng = np.random.default_rng(0)
        v = jnp.asarray(rng.standard_normal(law.K.shape)) * jnp.abs(law.K)
        h = 1e-4
        fdv = (float(fcost(law.K + h * v, pg)) - float(fcost(law.K - h * v, pg))) / (2 * h)
        ad = float(jnp.vdot(g, v))
        out.update(directional_ad=ad, directional_fd=fdv, fd_rel_err=abs(ad - fdv) / max(abs(fdv), 1e-300))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cases", type=int, default=None)
    ap.add_argument("--out", default="results/benchmarks/grad.json")
    a = ap.parse_args(argv)
    n = a.cases or (64 if a.quick else 256)
    plant = HalfCar()
    law, _ = benchmark_law(plant)
    pg = sample_load_cases(plant, n, seed=1)
    base = make_config(T1, n_save=NSAVE, rtol=RTOL, atol=ATOL)
    steps = int(np.max(np.asarray(jax.jit(lambda p: batch_rollout(p, law, base, split=False).n_steps)(pg))))
    out = {"device": str(jax.devices()[0]), "n_devices": len(jax.devices()), "platform": platform.platform(),
           "cases": n, "t1": T1, "rtol": RTOL, "atol": ATOL, "n_save": NSAVE, "max_accepted_steps": steps,
           "settings": {}}
    rk4 = make_config(T1, n_save=NSAVE, steps=300)
    settings = {
        "default": (base, False),
        "fixed_tsit5": (make_config(T1, n_save=NSAVE, dt0=T1 / steps, solver=diffrax.Tsit5(),
                                    controller=diffrax.ConstantStepSize(), max_steps=steps + 8,
                                    adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=steps + 8)), False),
        "rk4_steps=300": (rk4, False),
        "rk4_steps=300+n_save=31": (make_config(T1, n_save=31, steps=300), False),
        "default split": (base, True),
        "rk4_steps=300 split": (rk4, True),
    }
    for name, (cfg, split) in settings.items():
        r = measure(law, pg, cfg, reps=2 if a.quick else 3, split=split)
        r["split"] = split
        out["settings"][name] = r
        print(name, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
    c_ref = out["settings"]["default"]["cost"]
    for r in out["settings"].values():
        r["cost_rel_dev"] = abs(r["cost"] - c_ref) / abs(c_ref)
        # a training gradient against the evaluation (default, adaptive) forward pass on the same devices
        f_ref = out["settings"]["default split" if r["split"] else "default"]["forward_s"]
        r["grad_over_default_forward"] = r["grad_s"] / f_ref
    write_json(a.out, out)
    print("->", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
