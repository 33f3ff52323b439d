"""Benchmark of streaming sweeps (sim.sweep_cases) -> results/benchmarks/sweep.json.

Half-car, the design layer's structured H2 design (lam = -10, the half-car's default
specification, solver ipm), sliding-mode law with boundary layer, bump road, rtol 1e-6 /
atol 1e-9 as in simulate.py but a shorter horizon (`--t1`, default 1 s: the bump is over
by then) and 11 saved points (metrics only leave the device).

- throughput: cases per second for 65,536 cases (chunks of `--chunk`), on the CPU, and on
  the first GPU beside it when JAX sees one (its name recorded; else "none available");
  the first chunk (compilation) is timed separately.
- scale: `--cases` cases (default 1e6; quick: 131,072) streamed to disk with
  collect=False, peak resident memory of the process (resource.getrusage ru_maxrss)
  recorded; then the sweep is started again on the same directory to show it resumes
  (every chunk loaded, none run).

Run: python experiments/benchmarks/sweep.py [--quick] [--cases N] [--t1 T] [--chunk C]
"""

from __future__ import annotations

import argparse
import platform
import resource
import shutil
import time
from pathlib import Path

import jax
from grad import benchmark_law  # the sibling benchmark script (run from this folder or by path)

import tsfm_jax  # noqa: F401  (float64)
from tsfm_jax._io import write_json
from tsfm_jax.plants import HalfCar
from tsfm_jax.sim import make_config, sweep_cases


def rss_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux


def timed_sweep(plant, law, cfg, n, chunk, directory, device=None):
    """sweep_cases on a fresh directory; the first chunk (compile) timed apart."""
    shutil.rmtree(directory, ignore_errors=True)
    ctx = jax.default_device(device) if device is not None else _null()
    with ctx:
        t0 = time.perf_counter()
        first = sweep_cases(plant, law, cfg, n, chunk=chunk, directory=directory, collect=False, max_chunks=1)
        t_first = time.perf_counter() - t0
        t0 = time.perf_counter()
        rest = sweep_cases(plant, law, cfg, n, chunk=chunk, directory=directory, collect=False)
        t_rest = time.perf_counter() - t0
    warm_cases = rest.cases_run
    return {"cases": n, "chunk": chunk, "first_chunk_s": t_first, "rest_s": t_rest,
            "cases_per_s": warm_cases / t_rest if t_rest > 0 else None,
            "ms_per_case": 1e3 * t_rest / warm_cases if warm_cases else None,
            "status_counts": {str(k): v for k, v in rest.status_counts.items()},
            "complete": rest.complete, "first_chunk_cases": first.cases_run}


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cases", type=int, default=None, help="scale run (default 1e6; quick 131072)")
    ap.add_argument("--throughput-cases", type=int, default=65_536)
    ap.add_argument("--t1", type=float, default=1.0)
    ap.add_argument("--chunk", type=int, default=4096)
    ap.add_argument("--dir", default="results/benchmarks/sweep_chunks")
    ap.add_argument("--out", default="results/benchmarks/sweep.json")
    a = ap.parse_args(argv)
    n_scale = a.cases or (131_072 if a.quick else 1_000_000)
    plant = HalfCar()
    law, _ = benchmark_law(plant)
    cfg = make_config(a.t1, n_save=11, rtol=1e-6, atol=1e-9)
    out = {"platform": platform.platform(), "cpu_devices": [str(x) for x in jax.devices("cpu")],
           "t1": a.t1, "n_save": 11, "rtol": 1e-6, "atol": 1e-9, "quick": a.quick,
           "law": "smc blended, boundary layer width 1e-2; design lam=-10 (ipm), half-car default spec"}
    base = Path(a.dir)
    print(f"throughput: {a.throughput_cases} cases on CPU", flush=True)
    out["throughput_cpu"] = timed_sweep(plant, law, cfg, a.throughput_cases, a.chunk, base / "cpu",
                                        device=jax.devices("cpu")[0])
    print(out["throughput_cpu"], flush=True)
    try:
        gpus = jax.devices("gpu")
    except RuntimeError:
        gpus = []
    if gpus:
        out["gpu_device"] = str(gpus[0].device_kind)
        out["throughput_gpu"] = timed_sweep(plant, law, cfg, a.throughput_cases, a.chunk, base / "gpu",
                                            device=gpus[0])
        print(out["throughput_gpu"], flush=True)
    else:
        out["gpu_device"] = None
        out["throughput_gpu"] = "no GPU available to JAX on this machine"
    print(f"scale: {n_scale} cases streamed to disk", flush=True)
    rss0 = rss_gib()
    cpu = jax.devices("cpu")[0]  # the same device context as above: the compiled chunk is re-used
    sc = timed_sweep(plant, law, cfg, n_scale, a.chunk, base / "scale", device=cpu)
    sc["peak_rss_gib"] = rss_gib()
    sc["peak_rss_gib_before"] = rss0
    t0 = time.perf_counter()
    with jax.default_device(cpu):
        again = sweep_cases(plant, law, cfg, n_scale, chunk=a.chunk, directory=base / "scale", collect=False)
    sc["resume"] = {"seconds": time.perf_counter() - t0, "chunks_run": again.chunks_run,
                    "chunks_loaded": again.chunks_loaded, "complete": again.complete}
    out["scale"] = sc
    out["peak_rss_gib"] = rss_gib()
    print(sc, flush=True)
    shutil.rmtree(base, ignore_errors=True)
    write_json(a.out, out)
    print("->", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
