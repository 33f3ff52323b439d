"""Reproducer of the open bug of certified refinement on the 8-rule half-car (closing note
of stop 21): the first barrier centring (refine/loop.py, the jitted `center` of
refine.capped.CertifiedParametrization) never returns. The main thread waits in XLA's
BlockUntilReady, every XLA worker thread waits for work, the process uses no CPU.
Unchanged by one CPU device (TSFM_JAX_CPU_DEVICES=1), --xla_cpu_multi_thread_eigen=false,
--xla_cpu_parallel_codegen_split_count=1, OPENBLAS_NUM_THREADS=1. The pendulum and the
small test models finish.

Run: timeout 600 python experiments/certified_half_car_hang.py  (prints DONE when fixed)
"""

from __future__ import annotations

import time

from tsfm_jax.design import design
from tsfm_jax.plants import HalfCar
from tsfm_jax.refine import Adam, Sampling, refine

if __name__ == "__main__":
    t0 = time.perf_counter()
    plant = HalfCar()
    d = design(plant, -30.0, plant.design_spec())
    print(f"design {time.perf_counter() - t0:.1f} s, verified {d.verified}", flush=True)
    r = refine(plant, d, Adam(steps=1), sampling=Sampling(cases=2, heldout_cases=2, seed=0), progress=False)
    print("DONE", f"{time.perf_counter() - t0:.1f} s", r.rejected, r.notes, flush=True)
