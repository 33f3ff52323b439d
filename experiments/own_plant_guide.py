"""The figures docs/OWN_PLANT.md quotes, from the guide's own plant file and blocks.

The plant is the guide's `my_pendulum.py`, read from the page itself (its `# file:` block),
and every figure is computed the way the guide's blocks compute it, at the sizes the page
states: the exactness check (section 2), the region sizes the design certifies (section
3), the peak design and its simulated peaks (section 3, hard limits), the infeasible input
bound's error, the region-of-validity certificate and its cross-check (section 3), and the
H2 design of section 7 under a 40 N and a 30 N force limit (actuator limits). Writes
docs/results/own_plant.json, which `docs/_hooks/run_numbers.py` renders into the page.

    python experiments/own_plant_guide.py [--peak-cases 1024] [--region-cases 4096] [--stages a,b]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib.util
import json
import platform
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "OWN_PLANT.md"


def guide_plant(workdir: Path):
    """The guide's plant class `MyPendulum`, from its `# file: my_pendulum.py` block."""
    (code,) = [c for c in re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.S)
               if c.startswith("# file: my_pendulum.py")]
    path = workdir / "my_pendulum.py"
    path.write_text(code)
    spec = importlib.util.spec_from_file_location("my_pendulum", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["my_pendulum"] = mod
    spec.loader.exec_module(mod)
    return mod.MyPendulum


def exactness(MyPendulum) -> dict:
    """Section 2: `check_model(n_points=10_000)` and the premise bounds."""
    plant = MyPendulum()
    rep = plant.check_model(n_points=10_000)
    return {"n_points": 10_000, "matrices_max_rel_error": float(rep["matrices_max_rel_error"]),
            "vector_field_max_rel_error": float(rep["vector_field_max_rel_error"]),
            "bounds": {b.name: [float(b.lo), float(b.hi)] for b in plant.sector_model().bounds}}


def region_sizes(MyPendulum, sizes=(0.5, 0.6, 0.7)) -> dict:
    """Section 3: the default design (lambda = -4, effort bound 1) for each theta_max."""
    from tsfm_jax.synthesis import design

    base = MyPendulum()
    out = {"lam": float(base.default_lam()), "effort_bound": float(base.design_spec().bounds["effort"]),
           "theta_max": {}}
    for th in sizes:
        p = MyPendulum(theta_max=th)
        try:
            d = design(p, p.default_lam(), p.design_spec())
            out["theta_max"][str(th)] = {"status": "solved", "verified": bool(d.verified),
                            "gamma_effort": float(d.gamma["effort"]), "gamma_angle": float(d.gamma["angle"])}
        except Exception as e:  # noqa: BLE001 - an infeasible design is a result here
            out["theta_max"][str(th)] = {"status": "infeasible", "verified": False, "error": str(e).splitlines()[0][:300]}
    return out


def switching_share(plants, law, res) -> dict:
    """The sliding-mode law's switching term against its command, per case: max_t |u - u_eq|
    / max_t |u|, u_eq the same law with rho = 0 evaluated on the simulated states (the
    method of experiments/switching_share.py)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from tsfm_jax.control.gain import AbstractGain

    class NoSwitching(AbstractGain):
        def __call__(self, bound, x):
            return jnp.zeros((), x.dtype)

    eq_law = eqx.tree_at(lambda lw: lw.gain, law, NoSwitching())

    def u_eq_case(p, xs, ts):
        bound = eq_law.bind(p)
        return jax.vmap(lambda t, x: bound(t, x, jnp.zeros((0,), x.dtype)).u)(ts, xs)

    u = np.asarray(res.u)
    u_eq = np.asarray(jax.jit(jax.vmap(u_eq_case))(plants, jnp.asarray(res.x), jnp.asarray(res.t)))
    ok = np.asarray(res.ok)
    pk = np.max(np.abs(u), axis=(1, 2))
    share = np.max(np.abs(u - u_eq), axis=(1, 2)) / np.where(pk > 0, pk, 1.0)
    return {"max_percent": 100.0 * float(np.max(share[ok])), "median_percent": 100.0 * float(np.median(share[ok])),
            "peak_u_eq_N": float(np.max(np.abs(u_eq[ok])))}


def peak_design(MyPendulum, n_cases: int) -> tuple[dict, object]:
    """Section 3, hard limits: the peak design on |theta| <= 0.3, |theta'| <= 0.5 and the
    simulated peak |u| of the calm plant (PDC and sliding mode) from `n_cases` initial states."""
    from tsfm_jax.control import PDC, SlidingMode
    from tsfm_jax.core.initial_set import InitialSet
    from tsfm_jax.sim import make_config, simulate
    from tsfm_jax.synthesis import design

    box = InitialSet.box([-0.3, -0.5], [0.3, 0.5])
    plant = MyPendulum()
    spec = dataclasses.replace(plant.design_spec(), peak=("effort",), input_bound=100.0, initial_set=box)
    t0 = time.perf_counter()
    d = design(plant, plant.default_lam(), spec)
    secs = time.perf_counter() - t0
    ch = d.certificate.channels["effort"]
    calm = dataclasses.replace(plant, gust=0.0)
    cases = calm.sample(n_cases, seed=0)
    x0 = box.sample(np.random.default_rng(0), n_cases)
    peaks = {}
    for name, law in (("pdc", PDC.from_design(d)), ("smc", SlidingMode.from_design(d))):
        res = simulate(cases.plant, law, make_config(5.0), x0=x0)
        ok = np.asarray(res.ok)
        peaks[name] = {"peak_u_N": float(np.max(np.abs(np.asarray(res.u)[ok]))), "finished": int(ok.sum())}
    peaks["smc"]["switching_share"] = switching_share(cases.plant, SlidingMode.from_design(d), res)
    mu = float(d.certificate.input_bound.mu[0])
    return ({"initial_box": [list(map(float, box.box_lo)), list(map(float, box.box_hi))],
             "input_bound_asked_N": 100.0, "u_max_N": float(plant.u_max), "verified": bool(d.verified), "gamma_effort": float(d.gamma["effort"]),
             "worst_pair_effort": float(ch.worst_pair if ch.worst_pair is not None else ch.worst_blend),
             "worst_blend_effort": float(ch.worst_blend), "input_bound_N": mu, "design_seconds": secs,
             "cases": n_cases, "simulated": peaks,
             "simulated_within_bound": bool(peaks["pdc"]["peak_u_N"] <= mu)}, d)


def peak_infeasible(MyPendulum, limit: float = 40.0) -> dict:
    """Section 3: the same peak specification with input_bound=40: its error message."""
    from tsfm_jax.core.initial_set import InitialSet
    from tsfm_jax.synthesis import design

    plant = MyPendulum()
    spec = dataclasses.replace(plant.design_spec(), peak=("effort",), input_bound=limit,
                               initial_set=InitialSet.box([-0.3, -0.5], [0.3, 0.5]))
    try:
        d = design(plant, plant.default_lam(), spec)
        return {"input_bound": limit, "feasible": True, "verified": bool(d.verified),
                "mu": float(d.certificate.input_bound.mu[0])}
    except Exception as e:  # noqa: BLE001 - the error is the result
        msg = str(e)
    m = re.search(r"smallest achievable .*? is ([\d.]+) > 1", msg, flags=re.S)
    ph = re.search(r"phase one reached ([\d.]+)", msg)
    out = {"input_bound": limit, "feasible": False, "error": msg}
    if m:
        out["smallest_ratio"] = float(m.group(1))
    if ph:
        out["phase_one"] = float(ph.group(1))
    return out


def region_of_validity(workdir: Path, MyPendulum, n_cases: int) -> dict:
    """Section 3, region of validity: the guide's command, then its Python block at `n_cases`."""
    from tsfm_jax.cli import main as cli
    from tsfm_jax.core.initial_set import InitialSet
    from tsfm_jax.sim.region import crosscheck
    from tsfm_jax.synthesis import Design
    from tsfm_jax.synthesis.region import scaled_set

    out = workdir / "region.json"
    argv = ["design", f"{workdir / 'my_pendulum.py'}:MyPendulum", "--initial-box=-0.1:0.1,-0.1:0.1",
            "--disturbance", "peak=1", "--out", str(out)]
    assert cli(argv) == 0, argv
    d = Design.from_json(out)
    rc = d.certificate.region
    box = InitialSet.box([-0.1, -0.1], [0.1, 0.1])
    cases = MyPendulum().sample(n_cases, seed=0).plant
    inside = crosscheck(cases, d, rc, scaled_set(box, rc.largest_scale), n_cases, t1=4.0)
    outside = crosscheck(cases, d, rc, scaled_set(box, 2 * rc.largest_scale), n_cases, t1=4.0)
    return {"declared_box": [[-0.1, -0.1], [0.1, 0.1]], "gust_peak": 1.0, "t1": 4.0,
            "verified": bool(rc.verified), "largest_scale": float(rc.largest_scale),
            "largest_disturbance": float(rc.largest_disturbance), "face_ratios": [float(v) for v in rc.face_ratios],
            "cases": n_cases, "certified_box": inside.to_dict(), "twice_certified_box": outside.to_dict()}


def _finite(v: float) -> float | str:
    """A number for the JSON file: non-finite ones as strings ("inf": never reached)."""
    return v if np.isfinite(v) else str(v)


def actuator_limits(MyPendulum) -> dict:
    """Actuator limits: the H2 design of section 7 (sliding mode, x0 = (0.3, 0)) without a
    limit and with the guide's 40 N and 30 N limits."""
    import equinox as eqx

    from tsfm_jax.control import SlidingMode
    from tsfm_jax.sim import make_config, metrics, simulate
    from tsfm_jax.synthesis import design

    class ForceLimitedPendulum(MyPendulum):
        u_limit: float = eqx.field(static=True, default=40.0)

        def actuator_limits(self):
            return np.array([-self.u_limit]), np.array([self.u_limit])

    plant = MyPendulum()
    d = design(plant.ts_model(), plant.default_lam(), plant.design_spec())
    law = SlidingMode.from_design(d)
    out = {"verified": bool(d.verified), "horizon_s": float(plant.default_horizon()),
           "x0": [float(v) for v in np.asarray(plant.initial_state())]}
    for name, p in (("none", plant), ("40", ForceLimitedPendulum(u_limit=40.0)),
                    ("30", ForceLimitedPendulum(u_limit=30.0))):
        res = simulate(p, law, make_config(p.default_horizon()))
        m = metrics(res, p)
        u, t = np.asarray(res.u)[:, 0], np.asarray(res.t)
        row = {"u0_commanded_N": float(abs(u[0])), "u_peak_commanded_N": float(m["u_peak_commanded"][0]),
               "u_peak_applied_N": float(m["u_peak_applied"][0]), "reaching_time_s": _finite(float(m["reaching_time"])),
               "max_abs_theta_rad": float(np.max(np.abs(np.asarray(res.x)[:, 0]))),
               "saturated": bool(res.saturated), "left_region": bool(res.left_region)}
        if name != "none":
            frac = float(m["saturated_fraction"])
            at = t[np.abs(u) >= float(name)]
            row.update({"limit_N": float(name), "saturated_fraction": frac,
                        "saturated_percent": 100.0 * frac,
                        "last_saturated_s": float(at.max()) if at.size else 0.0})
        out[name] = row
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--peak-cases", type=int, default=1024, help="cases of the peak design's simulation")
    ap.add_argument("--region-cases", type=int, default=4096, help="cases of the region cross-check")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "own_plant.json"))
    ap.add_argument("--stages", default=None,
                    help="comma-separated stages to run again into an existing --out (default: all)")
    args = ap.parse_args(argv)
    only = set(args.stages.split(",")) if args.stages else None
    prev = json.loads(Path(args.out).read_text()) if only and Path(args.out).exists() else {}
    out: dict = {**prev, "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                 "platform": f"{platform.system()} {platform.machine()}, Python {platform.python_version()}",
                 "commands": prev.get("commands", []) + [" ".join(["python experiments/own_plant_guide.py",
                                                                   *(argv if argv is not None else sys.argv[1:])])],
                 "seconds": prev.get("seconds", {})}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        MyPendulum = guide_plant(work)
        stages = [("exactness", lambda: exactness(MyPendulum)),
                  ("region_sizes", lambda: region_sizes(MyPendulum)),
                  ("peak", lambda: peak_design(MyPendulum, args.peak_cases)[0]),
                  ("peak_infeasible", lambda: peak_infeasible(MyPendulum)),
                  ("region", lambda: region_of_validity(work, MyPendulum, args.region_cases)),
                  ("actuator_limits", lambda: actuator_limits(MyPendulum))]
        for name, fn in stages:
            if only is not None and name not in only:
                continue
            t0 = time.perf_counter()
            out[name] = fn()
            out["seconds"][name] = time.perf_counter() - t0
            print(name, json.dumps(out[name], default=float)[:600], flush=True)
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
