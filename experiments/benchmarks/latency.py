"""Latency of the things a user waits for -> results/benchmarks/latency.json (issue 19 item 5).

1. Model build: seconds to construct each plant (premise bounds, the exactness check at
   2000 points) in a FRESH interpreter with JAX already imported (so the figure is the
   build, not the import), for the inverted pendulum, the half-car and the mass-spring:
   "cold" with the disk cache off (TSFM_JAX_NO_CACHE=1: everything computed), "cached"
   with a disk cache a previous process wrote (loaded and checked); and the same build
   repeated in that interpreter (memoized: nothing is recomputed for an identical plant).
   The commands below run with a disk cache that a first, untimed run filled.
2. `tsfm-jax design inverted-pendulum` wall time (a fresh process each time, import
   included; target: <= 2.5 s on the 2-core machine, issue 27), beside
   `python -c "import jax, cvxpy"` (the floor any design through cvxpy pays) and
   `tsfm-jax --help` (target <= 1 s), the three interleaved in each repeat; also the
   children's CPU seconds (user + system) of each, less sensitive to a shared machine's
   load than the wall time, and the design's excess over the import floor.
3. The half-car design from the command line with `--solver auto` (the default) and with
   `--solver clarabel`, and their ratio (target auto <= 0.5 x clarabel).

Each figure is the median of `--repeats` runs (interleaved where two are compared), with
all runs listed, since the machine may be shared; `os.getloadavg()` is recorded before and
after. Run: python experiments/benchmarks/latency.py [--quick] [--commands] [--out ...]
(--commands: item 2 only).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tsfm_jax._io import write_json

BUILD = """
import time, jax
jax.config.update("jax_enable_x64", True)
from tsfm_jax.plants import {cls}
t0 = time.perf_counter(); {cls}(); t1 = time.perf_counter(); {cls}(); t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _python() -> list[str]:
    return [sys.executable]


def _cli() -> list[str]:
    return [sys.executable, "-m", "tsfm_jax"]


def _wall(cmd: list[str], env=None) -> tuple[float, subprocess.CompletedProcess]:
    w, _, proc = _timed(cmd, env)
    return w, proc


def _timed(cmd: list[str], env=None) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall seconds, CPU seconds user + system of the child, the finished process)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), proc


_CACHE = tempfile.mkdtemp(prefix="tsfm_jax_latency_cache_")


def _env(cache: bool = True):
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("TSFM_JAX_NO_CACHE", None)
    env["TSFM_JAX_CACHE_DIR"] = _CACHE
    if not cache:
        env["TSFM_JAX_NO_CACHE"] = "1"
    return env


def _build(cls: str, cache: bool) -> tuple[float, float]:
    _, proc = _wall(_python() + ["-c", BUILD.format(cls=cls)], env=_env(cache))
    if proc.returncode != 0:
        raise RuntimeError(f"building {cls} failed: {proc.stderr[-2000:]}")
    a, b = (float(v) for v in proc.stdout.split()[-2:])
    return a, b


def model_build(cls: str, repeats: int) -> dict:
    cold, cached, again = [], [], []
    _build(cls, True)  # fills the disk cache (untimed)
    for _ in range(repeats):  # interleaved
        cold.append(_build(cls, False)[0])
        a, b = _build(cls, True)
        cached.append(a)
        again.append(b)
    return {"cold_median_seconds": statistics.median(cold), "cold_all_seconds": cold,
            "cached_median_seconds": statistics.median(cached), "cached_all_seconds": cached,
            "again_median_seconds": statistics.median(again)}


def half_car(tmp: str, reps: int) -> dict:
    """Item 3: `tsfm-jax design half-car` with auto and with clarabel, interleaved."""
    runs = {"auto": [], "clarabel": []}
    _wall(_cli() + ["design", "half-car", "--out", f"{tmp}/h.json"], env=_env())  # fills the cache
    for _ in range(reps):  # interleaved
        for s in runs:
            w, proc = _wall(_cli() + ["design", "half-car", "--solver", s, "--out", f"{tmp}/h_{s}.json"], env=_env())
            if proc.returncode != 0:
                raise RuntimeError(f"design half-car --solver {s} failed: {proc.stderr[-2000:]}")
            runs[s].append(w)
    hc = {s: {"median_seconds": statistics.median(v), "all_seconds": v} for s, v in runs.items()}
    hc["ratio_auto_over_clarabel"] = hc["auto"]["median_seconds"] / hc["clarabel"]["median_seconds"]
    print(f"tsfm-jax design half-car: auto {hc['auto']['median_seconds']:.2f} s, clarabel "
          f"{hc['clarabel']['median_seconds']:.2f} s, ratio {hc['ratio_auto_over_clarabel']:.2f}", flush=True)
    return hc


#: the three commands of item 2, timed interleaved: name -> argv (after the interpreter)
def _commands(tmp: str) -> dict[str, list[str]]:
    return {"import_jax_cvxpy": ["-c", "import jax, cvxpy"],
            "design_pendulum": ["-m", "tsfm_jax", "design", "inverted-pendulum", "--quiet", "--out", f"{tmp}/p.json"],
            "help": ["-m", "tsfm_jax", "--help"]}


def commands(tmp: str, repeats: int) -> dict:
    """Item 2: each command once per repeat, interleaved, after one untimed round (it fills
    the disk caches and the page cache); medians, every run, and the design's excess over
    the import floor (median of the per-repeat differences)."""
    cmds = _commands(tmp)
    for argv in cmds.values():
        _wall(_python() + argv, env=_env())
    runs = {k: {"wall": [], "cpu": []} for k in cmds}
    for _ in range(repeats):
        for k, argv in cmds.items():
            w, c, proc = _timed(_python() + argv, env=_env())
            if proc.returncode != 0:
                raise RuntimeError(f"{' '.join(argv)} failed: {proc.stderr[-2000:]}")
            runs[k]["wall"].append(w)
            runs[k]["cpu"].append(c)
    out = {k: {"argv": ["python", *cmds[k]], "median_seconds": statistics.median(v["wall"]), "all_seconds": v["wall"],
               "median_cpu_seconds": statistics.median(v["cpu"]), "all_cpu_seconds": v["cpu"]}
           for k, v in runs.items()}
    d, b = runs["design_pendulum"], runs["import_jax_cvxpy"]
    out["design_pendulum"]["over_import_seconds"] = statistics.median(
        x - y for x, y in zip(d["wall"], b["wall"], strict=True))
    out["design_pendulum"]["over_import_cpu_seconds"] = statistics.median(
        x - y for x, y in zip(d["cpu"], b["cpu"], strict=True))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="one repeat each")
    ap.add_argument("--repeats", type=int, default=None, help="runs per figure (default 3, quick 1)")
    ap.add_argument("--commands", action="store_true", help="item 2 only (design, --help, the import floor)")
    ap.add_argument("--out", default="results/benchmarks/latency.json")
    args = ap.parse_args(argv)
    reps = args.repeats or (1 if args.quick else 3)
    out = {"machine": {"platform": platform.platform(), "processor": platform.processor(),
                       "cpus": os.cpu_count(), "loadavg_before": os.getloadavg()},
           "repeats": reps, "targets": {"pendulum_build_seconds": 0.5, "design_pendulum_wall_seconds": 2.5,
                                        "help_wall_seconds": 1.0, "half_car_auto_over_clarabel": 0.5}}
    builds = {}
    for cls in () if args.commands else ("InvertedPendulum", "HalfCar", "MassSpring"):
        builds[cls] = model_build(cls, reps)
        b = builds[cls]
        print(f"model build {cls:16s} cold {b['cold_median_seconds']:6.2f} s, cached {b['cached_median_seconds']:6.2f} "
              f"s, again in the same process {b['again_median_seconds']:.4f} s", flush=True)
    out["model_build"] = builds
    with tempfile.TemporaryDirectory() as tmp:
        out.update(commands(tmp, reps))
        for k in _commands(tmp):
            r = out[k]
            print(f"{' '.join(r['argv']):70s} {r['median_seconds']:6.2f} s wall, {r['median_cpu_seconds']:6.2f} s CPU",
                  flush=True)
        print(f"design over the import: {out['design_pendulum']['over_import_seconds']:.2f} s wall, "
              f"{out['design_pendulum']['over_import_cpu_seconds']:.2f} s CPU", flush=True)
        if not args.commands:
            out["design_half_car"] = half_car(tmp, reps)
    out["machine"]["loadavg_after"] = os.getloadavg()
    shutil.rmtree(_CACHE, ignore_errors=True)
    write_json(args.out, out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
