"""Benchmark of the test suite -> results/benchmarks/suite.json.

Runs the README's test command (`python -m pytest -m "not slow" -n 2 --durations=15`, plus
a JUnit XML file for the per-test seconds) in this checkout and records:

1. its wall seconds and CPU seconds (user + system of pytest and every process under it:
   the pytest-xdist workers, the notebook kernels, the `tsfm-jax` subprocesses), the
   outcome counts, and the target (600 s wall, issue 27);
2. the slowest tests and the slowest files (seconds of their test calls, as each worker
   measured them), and the sum over all tests;
3. the collection alone (`pytest --collect-only`, one process): every worker pays it;
4. a machine-speed reference: one fixed workload (import the package, build the half-car,
   simulate it once: mostly tracing and XLA compiles, like the suite) in a fresh process,
   CPU seconds before and after the suite. On this 2-core machine the suite took 733 s
   wall (22.7 CPU-minutes) in one run and 1061 s (32.2 CPU-minutes, 1% more tests) four
   hours later: the machine's speed moves that much. The reference is one process: it
   says how fast one core was, not how much slower two busy cores (the suite's case) were,
   so it is read beside a run, not used to convert one run into another.

Run: python experiments/benchmarks/suite.py [--out results/benchmarks/suite.json] [--top 20]
(about 13-18 minutes on 2 cores). Nothing here is timed inside a test.
"""

from __future__ import annotations

import argparse
import collections
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COMMAND = [sys.executable, "-m", "pytest", "-m", "not slow", "-n", "2", "--durations=15"]
TARGET_S = 600.0

#: the reference workload (run in a fresh interpreter, its CPU seconds recorded)
REFERENCE = """
import jax
import tsfm_jax
from tsfm_jax.control import make_law, placement_design
from tsfm_jax.plants import HalfCar
from tsfm_jax.sim import make_config, simulate
p = HalfCar()
r = simulate(p, make_law("smc", placement_design(p.ts_model(), -10.0)), make_config(1.0, n_save=101))
jax.block_until_ready(r.x)
"""


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(cmd: list[str], env: dict | None = None,
         timeout: float = 5400) -> tuple[subprocess.CompletedProcess, float, float]:
    """(result, wall seconds, CPU seconds of the process and everything it waited for)."""
    c0, t0 = _children_cpu(), time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    return r, time.perf_counter() - t0, _children_cpu() - c0


def reference() -> dict:
    env = dict(os.environ, TSFM_JAX_NO_CACHE="1")  # the premise bounds computed, as in the suite
    r, wall, cpu = _run([sys.executable, "-c", REFERENCE], env=env, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"reference workload failed:\n{r.stderr[-2000:]}")
    return {"wall_seconds": round(wall, 2), "cpu_seconds": round(cpu, 2)}


def durations(xml: Path, top: int) -> dict:
    """Per-test and per-file seconds from pytest's JUnit XML."""
    cases = list(ET.parse(xml).getroot().iter("testcase"))
    per_test = sorted(((float(c.get("time", 0.0)), f"{c.get('classname', '')}::{c.get('name', '')}") for c in cases),
                      reverse=True)
    per_file: collections.Counter = collections.Counter()
    for c in cases:
        per_file[c.get("classname", "").rsplit(".", 1)[-1]] += float(c.get("time", 0.0))
    return {"tests": len(cases), "sum_test_seconds": round(sum(t for t, _ in per_test), 1),
            "slowest_tests": [{"test": name.removeprefix("tests."), "seconds": round(t, 1)} for t, name in per_test[:top]],
            "slowest_files": [{"file": f, "seconds": round(t, 1)} for f, t in per_file.most_common(top)]}


def outcome(stdout: str) -> dict:
    """The counts of pytest's last summary line ("1011 passed, 1 xfailed in 890.16s")."""
    line = next((ln for ln in reversed(stdout.splitlines()) if re.search(r"\d+ (passed|failed)", ln)), "")
    return {k: int(v) for v, k in re.findall(r"(\d+) (passed|failed|xfailed|skipped|errors?|xpassed)", line)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks" / "suite.json")
    ap.add_argument("--top", type=int, default=20, help="how many of the slowest tests and files to keep")
    args = ap.parse_args(argv)
    if args.top < 1:
        ap.error(f"--top: must be a positive integer, got {args.top}")
    out: dict = {"command": " ".join(["python"] + COMMAND[1:]), "target_wall_seconds": TARGET_S,
                 "machine": {"cpus": os.cpu_count(), "usable_cpus": len(os.sched_getaffinity(0)),
                             "python": platform.python_version(), "loadavg_before": list(os.getloadavg())}}
    try:
        out["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                       text=True).stdout.strip()
    except OSError:
        out["commit"] = None
    out["reference_before"] = reference()
    _, wall, cpu = _run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", "not slow"])
    out["collection"] = {"wall_seconds": round(wall, 1), "cpu_seconds": round(cpu, 1)}
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "suite.xml"
        r, wall, cpu = _run(COMMAND + [f"--junitxml={xml}"])
        out["suite"] = {"returncode": r.returncode, "wall_seconds": round(wall, 1), "cpu_seconds": round(cpu, 1),
                        "outcome": outcome(r.stdout), "met": bool(r.returncode == 0 and wall <= TARGET_S)}
        if xml.exists():
            out["suite"].update(durations(xml, args.top))
    out["reference_after"] = reference()
    ref = 0.5 * (out["reference_before"]["cpu_seconds"] + out["reference_after"]["cpu_seconds"])
    out["suite"]["cpu_over_reference_cpu"] = round(out["suite"]["cpu_seconds"] / ref, 1)
    out["machine"]["loadavg_after"] = list(os.getloadavg())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    from tsfm_jax._io import write_json

    write_json(args.out, out)
    s = out["suite"]
    print(f"suite: rc {s['returncode']}, {s['wall_seconds']} s wall (target {TARGET_S:g}), {s['cpu_seconds']} CPU-s, "
          f"{s['cpu_over_reference_cpu']} x the reference workload's CPU; wrote {args.out}")
    if r.returncode != 0:
        print(r.stdout[-3000:])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
