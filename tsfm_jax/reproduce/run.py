"""The whole reproduction in one call."""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import time
from pathlib import Path

import jax

from .._io import write_json, write_text
from .._progress import Stages
from . import example1, example2, example2_peak, report
from ._common import run_sim, scalar_metrics, smc_law


def _versions() -> dict:
    out = {}
    for pkg in ("jax", "diffrax", "equinox", "cvxpy", "clarabel", "scs", "optax", "numpy", "scipy"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = None
    return out


#: the refinement's stability guard (refine.Objective.stab_margin) in `reproduce`
STAB_MARGIN = 0.5


def _one_refinement(plant, d, out: Path, tag: str, steps, cases, held, certified: bool) -> tuple[dict, object]:
    from ..refinement import Certified, Objective, Optimizer, Sampling, Uncapped, refine

    # every pair loop kept left of -0.5 (the default guard, -0.01, let the 60 uncapped steps end
    # with a pair loop at -0.017 whose common-X analysis LMI has no point: refined, not certified)
    r = refine(plant, d, optimizer=Optimizer.adam(steps=steps), cases=Sampling(train=cases, heldout=held, seed=0),
               objective=Objective(stab_margin=STAB_MARGIN), certification=Certified() if certified else Uncapped(),
               progress=False)
    r.to_json(out / "example2" / f"{tag}.json")
    cert = r.certificate.to_dict()
    rec = {"file": f"example2/{tag}.json", "mode": "certified" if certified else "uncapped",
           "heldout": r.heldout.to_dict(), "certificate": cert,
           "heldout_before": r.heldout.before.cost, "heldout_after": r.heldout.after.cost,
           "gamma_before": cert.get("before", {}).get("gamma"), "gamma_after": cert.get("after", {}).get("gamma"),
           "verified_after": cert.get("after", {}).get("verified"), "history": r.history,
           "rejected": dict(r.rejected), "improved": bool(r.improved), "notes": list(r.notes),
           "caps": dict(r.certified.caps) if r.certified is not None else None,
           "seconds": dict(r.seconds)}
    return rec, r


def _figure_and_bump(plant, r, out: Path, quick: bool, title: str) -> dict:
    from . import figures

    fig = "example2/" + figures.learning_plot(out / "example2" / "refine_learning_curve.png", r, title)
    bump = scalar_metrics(run_sim(plant, smc_law(r.design), t1=example2.T1, n_save=example2.N_SAVE[bool(quick)]),
                          plant)
    return {"figures": [fig], "bump": bump}


def _refined(out: Path, quick: bool, progress) -> dict:
    """Gradient refinement of Example 2's free entries on held-out load cases: certified
    (every accepted iterate keeps each channel's analysis-LMI gamma at or below the start's:
    refine's default, docs/METHOD.md section 13) and, for comparison, uncapped."""
    from ..plants import HalfCar
    from ..synthesis import Design

    d = Design.from_json(out / "example2" / "design.json")
    steps, cases, held = (3, 4, 4) if quick else (60, 32, 64)
    plant = HalfCar()
    progress(f"refinement (uncapped, for comparison): {steps} steps on {cases} load cases")
    try:
        unc, r_unc = _one_refinement(plant, d, out, "refined_uncapped", steps, cases, held, certified=False)
    except Exception as e:  # noqa: BLE001 - recorded, the certified result is still tried
        unc, r_unc = {"error": f"{type(e).__name__}: {e}"}, None
    progress(f"refinement (certified): {steps} steps on {cases} load cases")
    try:
        rec, r = _one_refinement(plant, d, out, "refined", steps, cases, held, certified=True)
        rec.update(_figure_and_bump(plant, r, out, quick, f"certified refinement of Example 2: {steps} steps, "
                                    f"{cases} load cases"))
    except Exception as e:  # noqa: BLE001 - recorded with the uncapped result, the rest goes on
        extra = {} if r_unc is None else _figure_and_bump(plant, r_unc, out, quick, "uncapped refinement of "
                                                          f"Example 2 (the certified run failed): {steps} "
                                                          f"steps, {cases} load cases")
        return {"steps": steps, "cases": cases, "heldout_cases": held, "stab_margin": STAB_MARGIN,
                "error": f"{type(e).__name__}: {e}", "uncapped": unc, "figures": extra.get("figures", []),
                "bump": extra.get("bump")}
    return {"steps": steps, "cases": cases, "heldout_cases": held, "stab_margin": STAB_MARGIN, **rec,
            "uncapped": unc,
            "note": "held-out load cases are drawn with a different seed from the training cases; every gamma "
                    "here is the analysis LMI's with the gains fixed (the start's design-LMI gamma is in the "
                    "design file)."}


def _loadavg() -> float | None:
    """The 1-minute load average (None where the platform has none)."""
    try:
        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


def _jobs(jobs) -> int:
    """1 or 2 processes: `jobs` (None: 2 where this process may use two cores or more)."""
    if jobs is None:
        from .._cores import usable_cores

        return 2 if usable_cores() >= 2 else 1
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs: a whole number >= 1 (1: one process, 2 or more: two), got {jobs!r}")
    return min(jobs, 2)


def _example1(s: dict, st: Stages, out: Path, quick: bool) -> None:
    with st("example 1"):
        s["example1"] = example1.run(out, quick, st.say)


def _peak(s: dict, st: Stages, out: Path, quick: bool) -> None:
    """The peak stage on Example 2's H2 design (designed here when example 2 has none)."""
    with st("example 2 (peak)"):
        try:
            h2 = example2.h2_design(out, s["example2"].get("design_seconds"))
            s["example2_peak"] = example2_peak.run(out, quick, st.say, h2=h2)
        except Exception as e:  # noqa: BLE001 - recorded in summary.json and REPORT.md
            s["example2_peak"] = {"error": f"{type(e).__name__}: {e}", "holds": False}


def _stages(s: dict, st: Stages, out: Path, quick: bool, refine: bool, side) -> None:
    """The stages into `s`: all four here (side None), or example 2 and the refinement here
    while `side` (a `_side.SideProcess`) runs the other two."""
    if side is None:
        _example1(s, st, out, quick)
    with st("example 2"):
        try:
            s["example2"] = example2.run(out, quick, st.say, on_design=None if side is None else side.design_ready)
        finally:
            if side is not None:
                side.design_ready(None)  # the peak stage designs it itself when example 2 sent nothing
    if side is None:
        _peak(s, st, out, quick)
    if refine:
        with st("refinement"):
            try:
                s["refined"] = _refined(out, quick, st.say)
            except Exception as e:  # noqa: BLE001 - recorded in summary.json and REPORT.md
                s["refined"] = {"error": f"{type(e).__name__}: {e}"}


def _side_result(s: dict, st: Stages, out: Path, quick: bool, side) -> float:
    """The second process's stages into `s`; returns its CPU seconds. When it ended without
    a result (killed, crashed: `SideProcessLost`), its two stages run again here, after
    this process's own, and s["second_process"] says so: the first process's results are
    kept, and the run's numbers are those of one process."""
    from ._side import SideProcessLost

    try:
        r = side.result()
    except SideProcessLost as e:
        s["second_process"] = f"{e}; its stages (example 1, the peak stage) were run again in the first process"
        st.say(s["second_process"])
        _example1(s, st, out, quick)
        _peak(s, st, out, quick)
        return 0.0
    s["example1"], s["example2_peak"] = r["example1"], r["example2_peak"]
    st.seconds.update(r["seconds"])
    return r["cpu_seconds"]


def reproduce(out="results", *, quick: bool = False, progress=print, refine: bool = True,
              quiet: bool = False, jobs: int | None = 1) -> dict:
    """Run Examples 1 and 2 (designs, simulations, baselines, sweeps), write figures,
    `summary.json` and `REPORT.md` under `out`, and return the summary dict.

    quick: shorter horizons, coarser grids, fewer cases and lambdas (the CI setting).
    refine: also run the gradient refinement of Example 2's design (skipped with a note if
    it fails; every other item is kept).
    progress: a callable taking one line (default print): each stage and sub-stage is
    reported with the elapsed time since the start, "[  12.3 s] example 1: designs", and
    each stage's end with its duration. quiet=True or progress=None: nothing is printed
    (the stage durations are in summary.json's "timings" either way).
    jobs: 1 (the default here): everything in this process, in the order above; 2: Example 1
    and the peak stage of Example 2 in a second process, beside Example 2 and the refinement
    (the same numbers in about half the wall time; the stage times are each stage's own wall
    time in its process, the total is the run's); None: 2 where two cores are usable (the
    command line's default). The second process is started by multiprocessing's "spawn",
    which imports the caller's main script again: in a script, call `reproduce(jobs=2)`
    under `if __name__ == "__main__":` (a notebook needs nothing).
    """
    n_jobs = _jobs(jobs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0, c0 = time.perf_counter(), time.process_time()
    load0 = _loadavg()
    st = Stages(progress, quiet=quiet)
    wall0 = time.time() - st.elapsed()  # the wall clock at st's start (the second process's lines count from it)
    side = None
    if n_jobs == 2:
        from ._side import SideProcess, locked

        if st.report is not None:  # one line at a time: the second process's lines come from a thread
            st.report = locked(st.report)
        side = SideProcess(out, quick, wall0, st.report).start()
    say = st.say
    s = {"quick": bool(quick), "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
         "platform": f"{platform.machine()}, {jax.devices()[0].platform}, {len(jax.devices())} device(s)",
         "versions": _versions(), "jobs": n_jobs}
    try:
        _stages(s, st, out, quick, refine, side)
    except BaseException:
        if side is not None:
            side.stop()
        raise
    side_cpu = 0.0 if side is None else _side_result(s, st, out, quick, side)
    s["figures"] = s["example1"]["figures"] + s["example2"]["figures"] + s.get("refined", {}).get("figures", [])
    s["timings"] = {"example1": s["example1"]["seconds"], "example2": s["example2"]["seconds"]}
    if "example 2 (peak)" in st.seconds:
        s["timings"]["example2_peak"] = st.seconds["example 2 (peak)"]
    if "refinement" in st.seconds:
        s["timings"]["refinement"] = st.seconds["refinement"]
    s["seconds"] = time.perf_counter() - t0
    s["timings"]["total"] = round(s["seconds"], 1)
    # what the wall times were measured beside: the CPU seconds of the run's processes (every thread) and
    # the machine's 1-minute load average at the start and the end (a shared machine inflates
    # the wall times, not the CPU seconds as much)
    s["cpu_seconds"] = round(time.process_time() - c0 + side_cpu, 1)
    s["machine_load"] = {"start": load0, "end": _loadavg(), "cpus": os.cpu_count()}
    write_json(out / "summary.json", s)
    write_text(out / "REPORT.md", report.render(json.loads((out / "summary.json").read_text())))
    say(f"wrote {out / 'summary.json'} and {out / 'REPORT.md'} in {s['seconds']:.0f} s")
    return s
