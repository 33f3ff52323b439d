"""Compile once per structure (issue 27) -> docs/benchmarks/compile.json.

Rows, each in a fresh process (`--row NAME`, so "first" includes every compile):
- refine:{plant}:{uncapped,certified}: `refine` of the plant's design at its default lambda,
  then of its design at 1.1x that lambda (same shapes), `--steps` Adam steps on `--cases`
  training / held-out cases (the CLI's tiny settings).
- simulate:{plant}: `simulate` of the default law of the two designs (one case, the plant's
  default horizon, 201 saved points).
- grad:half-car: d cost / d K of the half-car closed loop (experiments/benchmarks/grad.py's
  cost: mean rms_heave^2 + rms_pitch^2 over `--grad-cases` load cases, 3 s, 301 saved
  points, adaptive diffrax), by a module-level jitted gradient taking the law as an
  argument, at the two designs' gains.
Each row: first_s / second_s (wall), first_compiles / second_compiles (XLA executables
built: jax's backend-compile monitoring event) and first_compile_s / second_compile_s
(their summed backend-compile time).

--opt-off ROW: ROW with JAX_DISABLE_MOST_OPTIMIZATIONS=0 and =1 (XLA's cheap compile, which
the notebook tests' quick runs use: a quick run is mostly compiles).

--baseline DIR: run every row also with the package tree in DIR (e.g. `git archive` of
the commit before compile-once, unpacked), interleaved with the current tree's run of the
same row, so that both see the same machine load; rows then carry "before" and "after".

--emitters ROW [ROW ...]: each ROW in fresh processes with XLA's default CPU fusion emitters
(TSFM_JAX_FAST_COMPILE=0) and with the package's choice, the earlier emitters
(tsfm_jax/_compiler.py; =1), interleaved `--repeats` times: the row's walls and compile
seconds plus the process's CPU seconds (its designs included), and the medians' ratios.

--cli-cache: the persistent compilation cache for a user's second CLI run: `tsfm-jax
refine inverted-pendulum --design d.json --steps 3 --cases 2 --heldout-cases 2` (the
premise-bounds disk cache warmed first, so that every run finds it), run with
--no-compile-cache, then twice with the CLI's own cache in an empty folder (cold: writes
it; warm: the user's second run), then with --no-compile-cache again. Wall times.

    python experiments/benchmarks/compile.py [--baseline DIR] [--cli-cache] [--rows refine:pendulum:uncapped ...]
        [--emitters ROW ... [--repeats 2]] [--no-rows]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from suite import _children_cpu  # the sibling benchmark script (run from this folder or by path)

ROOT = Path(__file__).resolve().parents[2]
ROWS = ("refine:pendulum:uncapped", "refine:pendulum:certified", "refine:half-car:uncapped",
        "refine:half-car:certified", "simulate:pendulum", "simulate:half-car", "grad:half-car")
CLI = ["refine", "inverted-pendulum", "--steps", "3", "--cases", "2", "--heldout-cases", "2", "--no-progress"]


class Compiles:
    """XLA executables built (and their backend-compile seconds) since the last `take()`."""

    def __init__(self):
        import jax
        from jax._src import dispatch

        self.n, self.s, self._event = 0, 0.0, dispatch.BACKEND_COMPILE_EVENT
        jax.monitoring.register_event_duration_secs_listener(self._on)

    def _on(self, event, duration, **kw):
        if event == self._event:
            self.n += 1
            self.s += duration

    def take(self) -> tuple[int, float]:
        out = (self.n, self.s)
        self.n, self.s = 0, 0.0
        return out


def _plant(name):
    from tsfm_jax.plants import HalfCar, InvertedPendulum

    return {"pendulum": InvertedPendulum, "half-car": HalfCar}[name]()


def _designs(plant):
    from tsfm_jax.synthesis import design

    lam = plant.default_lam()
    return design(plant, lam, plant.design_spec()), design(plant, 1.1 * lam, plant.design_spec())


def _grad_cost(law, cases, cfg):
    import jax.numpy as jnp

    from tsfm_jax.sim import batch_rollout, metrics

    m = metrics(batch_rollout(cases, law, cfg, split=False), cases)
    return jnp.mean(m["rms_heave"] ** 2 + m["rms_pitch"] ** 2)


def run_row(row: str, steps: int, cases: int, grad_cases: int) -> dict:
    """One row in this process: the two calls' walls and compiles."""
    import equinox as eqx
    import jax

    import tsfm_jax  # noqa: F401  (float64)

    counter = Compiles()
    kind, name, *mode = row.split(":")
    plant = _plant(name)
    d1, d2 = _designs(plant)
    if kind == "refine":
        from tsfm_jax.refinement import Certified, Optimizer, Sampling, Uncapped, refine

        cert = Certified() if mode[0] == "certified" else Uncapped()

        def call(d):
            return refine(plant, d, optimizer=Optimizer.adam(steps=steps), cases=Sampling(train=cases, heldout=cases),
                          certification=cert, progress=False)
    elif kind == "simulate":
        from tsfm_jax.control import make_law
        from tsfm_jax.sim import make_config, simulate

        cfg = make_config(plant.default_horizon(), n_save=201)

        def call(d):
            return jax.block_until_ready(simulate(plant, make_law(plant.default_law(), d), cfg).x)
    else:
        from tsfm_jax.control import Blended, BoundaryLayer, SlidingMode
        from tsfm_jax.sim import make_config, sample_load_cases

        pg = sample_load_cases(plant, grad_cases, seed=1)
        cfg = make_config(3.0, n_save=301, rtol=1e-6, atol=1e-9)
        grad = eqx.filter_jit(jax.grad(_grad_cost))

        def call(d):
            law = SlidingMode.from_design(d, switch=BoundaryLayer(1e-2), mixing=Blended())
            return jax.block_until_ready(jax.tree_util.tree_leaves(grad(law, pg, cfg)))
    counter.take()  # the designs' own compiles are not the row's
    out = {}
    for tag, d in (("first", d1), ("second", d2)):
        t0 = time.perf_counter()
        call(d)
        out[f"{tag}_s"] = time.perf_counter() - t0
        n, s = counter.take()
        out[f"{tag}_compiles"], out[f"{tag}_compile_s"] = n, s
    return out


def _subprocess_row(row: str, src: str | None, a, env_extra: dict | None = None) -> dict:
    """`row` in a fresh process (with the package tree in `src`, None: this checkout, and
    `env_extra` in its environment); its figures and `process_cpu_s`."""
    env = dict(os.environ, TSFM_JAX_NO_CACHE="1", **(env_extra or {}))  # every run computes its premise bounds alike
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(Path(src).resolve()), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, __file__, "--row", row, "--steps", str(a.steps), "--cases", str(a.cases),
           "--grad-cases", str(a.grad_cases)]
    c0 = _children_cpu()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    cpu = _children_cpu() - c0
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode or not lines:
        raise RuntimeError(f"{row} ({src or 'current'}) failed:\n{res.stderr[-3000:]}")
    return {**json.loads(lines[-1]), "process_cpu_s": cpu}


def emitters(rows: list[str], a) -> dict:
    """--emitters (module docstring): per row, the runs with XLA's default CPU emitters
    ("xla_default") and with the package's ("package"), interleaved, and the ratios of
    the medians package / xla_default."""
    out = {"method": "fresh process per run, TSFM_JAX_FAST_COMPILE=0 (xla_default) and =1 (package), interleaved",
           "repeats": a.repeats, "rows": {}}
    for row in rows:
        runs = {"xla_default": [], "package": []}
        for _ in range(a.repeats):
            for tag, v in (("xla_default", "0"), ("package", "1")):
                runs[tag].append(_subprocess_row(row, None, a, {"TSFM_JAX_FAST_COMPILE": v}))
                print(row, tag, json.dumps(runs[tag][-1]), flush=True)
        med = {tag: {k: statistics.median(r[k] for r in rs) for k in ("first_s", "first_compile_s", "process_cpu_s")}
               for tag, rs in runs.items()}
        out["rows"][row] = {"runs": runs, "median": med,
                            "package_over_xla_default": {k: med["package"][k] / med["xla_default"][k]
                                                         for k in med["package"]}}
    return out


def cli_cache() -> dict:
    """Walls of the CLI refine run with --no-compile-cache, then cold and warm with the CLI's
    own cache (cli/_compile_cache.py: <TSFM_JAX_CACHE_DIR>/jax, an empty folder at first),
    then --no-compile-cache again (the two bracket the cached runs against load drift)."""
    tmp = Path(tempfile.mkdtemp(prefix="tsfm_compile_"))
    base = dict(os.environ, TSFM_JAX_CACHE_DIR=str(tmp / "tsfm"))
    for k in ("TSFM_JAX_NO_CACHE", "JAX_COMPILATION_CACHE_DIR"):
        base.pop(k, None)
    exe = [sys.executable, "-m", "tsfm_jax"]
    design = tmp / "design.json"
    # the premise-bounds disk cache warmed first: every timed run finds it
    subprocess.run(exe + ["design", "inverted-pendulum", "--out", str(design)], env=base, check=True,
                   capture_output=True)
    out = {"command": "tsfm-jax " + " ".join(CLI + ["--design", "d.json"]),
           "method": "CLI's own cache (<TSFM_JAX_CACHE_DIR>/jax, min compile time 0) against --no-compile-cache"}

    def run(tag, extra):
        t0 = time.perf_counter()
        subprocess.run(exe + CLI + ["--design", str(design), "--out", str(tmp / f"{tag}.json")] + extra, env=base,
                       check=True, capture_output=True)
        out[f"{tag}_s"] = time.perf_counter() - t0
        print(tag, round(out[f"{tag}_s"], 2), flush=True)

    run("no_cache", ["--no-compile-cache"])
    run("cache_cold", [])
    run("cache_warm", [])
    run("no_cache_again", ["--no-compile-cache"])
    folder = tmp / "tsfm" / "jax"
    out["cache_mb"] = sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) / 2**20
    out["warm_over_no_cache"] = out["cache_warm_s"] / (0.5 * (out["no_cache_s"] + out["no_cache_again_s"]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--row", help=argparse.SUPPRESS)
    ap.add_argument("--rows", nargs="*", default=list(ROWS))
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--cases", type=int, default=2)
    ap.add_argument("--grad-cases", type=int, default=16)
    ap.add_argument("--baseline", help="a package tree to compare with (its tsfm_jax/ inside)")
    ap.add_argument("--cli-cache", action="store_true", help="measure the persistent compilation cache")
    ap.add_argument("--opt-off", metavar="ROW", help="also run ROW with JAX_DISABLE_MOST_OPTIMIZATIONS=1 and =0 "
                    "(what the notebook tests' quick runs set)")
    ap.add_argument("--emitters", nargs="*", metavar="ROW", help="also run each ROW with XLA's default CPU fusion "
                    "emitters and with the package's (TSFM_JAX_FAST_COMPILE=0 / 1), interleaved")
    ap.add_argument("--repeats", type=int, default=2, help="runs per setting of --emitters")
    ap.add_argument("--no-rows", action="store_true", help="only --cli-cache / --opt-off / --emitters")
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks" / "compile.json"))
    a = ap.parse_args(argv)
    if a.row:
        print(json.dumps(run_row(a.row, a.steps, a.cases, a.grad_cases)), flush=True)
        return 0
    out = {"machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                       "load_avg_at_start": list(os.getloadavg())},
           "settings": {"steps": a.steps, "cases": a.cases, "grad_cases": a.grad_cases}, "rows": {}}
    if Path(a.out).exists():  # keep the rows of an earlier run that this one does not redo
        old = json.loads(Path(a.out).read_text())
        out["rows"], out["cli_cache"], out["opt_off"] = old.get("rows", {}), old.get("cli_cache"), old.get("opt_off")
        out["emitters"] = old.get("emitters")
    for row in ([] if a.no_rows else a.rows):
        r = {}
        if a.baseline:
            r["before"] = _subprocess_row(row, a.baseline, a)
        r["after"] = _subprocess_row(row, None, a)
        out["rows"][row] = r
        print(row, json.dumps(r), flush=True)
    if a.opt_off:
        r = {"row": a.opt_off}
        for tag, v in (("optimized", "0"), ("most_optimizations_off", "1")):
            os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = v
            r[tag] = _subprocess_row(a.opt_off, None, a)
        os.environ.pop("JAX_DISABLE_MOST_OPTIMIZATIONS")
        out["opt_off"] = r
        print("opt_off", json.dumps(r), flush=True)
    if a.emitters:
        out["emitters"] = emitters(a.emitters, a)
        print("emitters", json.dumps(out["emitters"]["rows"][a.emitters[-1]]["package_over_xla_default"]), flush=True)
    if a.cli_cache:
        out["cli_cache"] = cli_cache()
        print("cli_cache", json.dumps(out["cli_cache"]), flush=True)
    out["machine"]["load_avg_at_end"] = list(os.getloadavg())
    from tsfm_jax._io import write_json

    write_json(a.out, out)
    print("->", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
