"""Benchmark of gradients through the closed loop -> results/benchmarks/grad.json.

The cost of simulate.py's gradient figure: mean over `--cases` (256) half-car load cases
of rms_heave^2 + rms_pitch^2, 3 s bump road, rtol 1e-6 / atol 1e-9, 301 saved points,
gradient w.r.t. the rule gains K. For each adjoint / solver setting:
forward_s (warm), grad_s (warm), grad_compile_s, grad_over_forward, and the agreement of
the directional derivative <grad, v> with a central finite difference of the SAME cost
(step 1e-4 relative to |K|, random direction v), fd_rel_err.

Settings:
- "default": RecursiveCheckpointAdjoint() (checkpoints = O(sqrt(max_steps)) = 180 for
  max_steps 16384: online binomial checkpointing, steps beyond that are recomputed).
- "checkpoints=N": as many checkpoints as the solve takes steps (N = 1.25 x the largest
  number of accepted steps seen in the forward pass, rounded up to 64): no recomputation.
- "fixed_tsit5" (training option): diffrax.ConstantStepSize with dt0 = T / steps (steps as
  the adaptive solve), checkpoints = steps; its cost differs from the adaptive one by the
  integrator's error, reported as cost_rel_dev.
- "n_save=31" (training option): the cost from 31 saved points instead of 301.
- "fixed_tsit5+n_save=31": both training options.
grad_over_default_forward: each setting's gradient time over the default forward time.

Run: python experiments/benchmarks/grad.py [--quick] [--cases 256] (quick: 64 cases).
"""

from __future__ import annotations

import argparse
import math
import platform
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import tsfm_jax  # noqa: F401  (float64)
from tsfm_jax._io import write_json
from tsfm_jax.control import make_law
from tsfm_jax.design import design
from tsfm_jax.plants import HalfCar
from tsfm_jax.sim import batch_rollout, make_config, metrics, sample_load_cases

T1, RTOL, ATOL, NSAVE, LAM, EPS = 3.0, 1e-6, 1e-9, 301, -10.0, 1e-2


def measure(law, pg, cfg, reps=3, fd=True):
    def cost(K, p):
        lw = law.__class__(**{**law.__dict__, "K": K})
        m = metrics(batch_rollout(p, lw, cfg), p)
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
    d = design(plant, LAM, **plant.design_spec(), solver="ipm")
    law = make_law("smc", d, switch="boundary", eps=EPS)
    pg = sample_load_cases(plant, n, seed=1)
    base = make_config(T1, n_save=NSAVE, rtol=RTOL, atol=ATOL)
    steps = int(np.max(np.asarray(jax.jit(lambda p: batch_rollout(p, law, base).n_steps)(pg))))
    ck = int(math.ceil(1.25 * steps / 64) * 64)
    out = {"device": str(jax.devices()[0]), "platform": platform.platform(), "cases": n, "t1": T1,
           "rtol": RTOL, "atol": ATOL, "n_save": NSAVE, "max_accepted_steps": steps, "settings": {}}
    settings = {
        "default": base,
        f"checkpoints={ck}": make_config(T1, n_save=NSAVE, rtol=RTOL, atol=ATOL,
                                         adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=ck)),
        "fixed_tsit5": make_config(T1, n_save=NSAVE, dt0=T1 / steps, solver=diffrax.Tsit5(),
                                 controller=diffrax.ConstantStepSize(), max_steps=steps + 8,
                                 adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=steps + 8)),
        "n_save=31": make_config(T1, n_save=31, rtol=RTOL, atol=ATOL,
                                 adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=ck)),
        "fixed_tsit5+n_save=31": make_config(T1, n_save=31, dt0=T1 / steps, solver=diffrax.Tsit5(),
                                             controller=diffrax.ConstantStepSize(), max_steps=steps + 8,
                                             adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=steps + 8)),
    }
    for name, cfg in settings.items():
        r = measure(law, pg, cfg, reps=2 if a.quick else 3)
        out["settings"][name] = r
        print(name, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
    c_ref = out["settings"]["default"]["cost"]
    f_ref = out["settings"]["default"]["forward_s"]
    for r in out["settings"].values():
        r["cost_rel_dev"] = abs(r["cost"] - c_ref) / abs(c_ref)
        # a training gradient against the evaluation (default, adaptive) forward pass
        r["grad_over_default_forward"] = r["grad_s"] / f_ref
    write_json(a.out, out)
    print("->", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
