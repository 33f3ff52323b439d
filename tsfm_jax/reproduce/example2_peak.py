"""Example 2 with hard constraints (beyond the paper; docs/METHOD.md section 12): the
suspension strokes, tire loads and actuator forces of the constraint channel (strokes /
0.1 m, tire loads / static load, forces / 2000 N) as ONE peak channel, every row bounded.

Lambda: the paper's -30 is chosen for its H2 design. The peak design takes PEAK_LAM = -15,
the lambda of LAM_SCAN whose design has the smallest true worst energy-to-peak gain (the
Gramian gains of its rule pairs and blended loops, computed a posteriori, not from a
simulation); full mode re-runs that scan and reports it, with the lambda it would pick.

The bound: the certified energy-to-peak gain gamma gives |z_k(t)| <= gamma ||w||_2 for every
constrained output k from rest. The road input of the bump (both wheels' road velocities,
the rear one delayed) has energy ||w||_2 = W, so gamma <= 1 / W would make every constraint
ratio <= 1 on the bump: certified for the PDC law on the T-S model (w the bump, matched term
g = 0); the sliding-mode law adds its switching term and the plant its matched term
0.5 x1, which the certificate does not cover, so both laws are simulated over the bump on
the mass box and their ratios reported beside the certified bound. The energy-to-peak bound
holds for the worst road input of the bump's energy, not only for the bump, so it can lie
far above the bump's own ratios.

The bump itself (`bump_certificate`, synthesis/bump.py; docs/METHOD.md section 12, "The bump
itself"): the bound on every constraint ratio along THIS road, for every constant mass in
the box, with the plant's linear matched term 0.5 x1 included (PDC law): the bump written as
an exosystem phase by phase, the mass box tiled by cells, each cell's centre trajectory and its
first-order error exact, the remainder bounded by a common-X energy-to-peak gain. The tire-load
rows are scaled by the true static loads (as the simulation's metrics are). The PDC
simulation's ratios on the mass box are checked against it (a simulated ratio above the bound
makes it unverified).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..control import make_law
from ..plants import HalfCar
from ..sim import make_config, metrics, sample_load_cases, simulate
from ..synthesis import (
    DesignError,
    Specification,
    as_system,
    blended_loop,
    design,
    h2_squared,
    membership_grid,
)
from ..synthesis.bump import SineBumps, bump_bound, grid_cells
from . import paper
from ._common import design_record, smc_law
from .example2 import T1, worst_ratio

#: mass-box cases of the bump simulation (quick, full)
CASES = {True: 64, False: 4096}
#: the peak design's lambda: LAM_SCAN's smallest true worst gain (measured: 8.46 at -15;
#: -5: 21.3, -10: 10.4, -20: 8.57, -30: 9.47, -50: 9.33)
PEAK_LAM = -15.0
#: the lambdas of the full-mode scan
LAM_SCAN = (-5.0, -10.0, -15.0, -20.0, -30.0, -50.0)
#: the peak design: the energy-to-peak gain of every row of the constraint channel minimized
PEAK_SPEC = Specification(objective=("constraint",), peak=("constraint",))
#: saved points of the bump simulations (the ratios are maxima over the saved times)
N_SAVE = {True: 301, False: 601}
#: the bump certificate's cells along (1/ms, 1/muf, 1/mur) and sampling step (quick, full)
BUMP_CELLS = {True: (2, 1, 1), False: (4, 1, 1)}
BUMP_DT = {True: 5e-4, False: 2e-4}
#: the constraint rows of the T-S model's outputs and the metric each belongs to
BUMP_ROWS = (2, 3, 4, 5, 6, 7)
BUMP_KINDS = {"max_stroke_ratio": (0, 1), "max_tire_load_ratio": (2, 3), "max_force_ratio": (4, 5)}


def road_energy(plant: HalfCar, t1: float = T1, n: int = 30001) -> float:
    """||w||_2 of the bump on [0, t1]: sqrt(int |w(t)|^2 dt), trapezoid rule on n points
    (the road does not depend on the state)."""
    import jax
    import jax.numpy as jnp

    ts = jnp.linspace(0.0, t1, n)
    x = jnp.zeros(8)
    w = np.asarray(jax.vmap(lambda t: plant.disturbance(t, x))(ts))
    return float(np.sqrt(np.trapezoid(np.sum(w**2, axis=1), np.asarray(ts))))


def bump_road(plant: HalfCar) -> SineBumps:
    """The plant's road as sine bumps: zr = (H/2)(1 - cos(2 pi V t / L)) has velocity
    (H pi V / L) sin(2 pi V t / L) for one period, the rear wheel delayed by (l1 + l2) / V."""
    v, L, H = float(plant.speed), float(plant.bump_length), float(plant.bump_height)
    return SineBumps(H * np.pi * v / L, 2 * np.pi * v / L, (0.0, (float(plant.l1) + float(plant.l2)) / v))


def matched_gain(plant: HalfCar) -> np.ndarray:
    """G with g(x) = G x (the plant's actuator term, its Jacobian at 0), checked linear at
    random states (ValueError otherwise)."""
    import jax
    import jax.numpy as jnp

    n = 8
    G = np.asarray(jax.jacfwd(plant.actuator_term)(jnp.zeros(n)))
    x = np.random.default_rng(0).normal(size=(4, n))
    g = np.stack([np.asarray(plant.actuator_term(jnp.asarray(xi))) for xi in x])
    if not np.allclose(g, x @ G.T, rtol=1e-12, atol=1e-12):
        raise ValueError("plant: the actuator term is not linear; the bump certificate needs g(x) = G x")
    return G


def _masses(plant: HalfCar, theta):
    """(ms, muf, mur) "v 3" of normalized premises theta "v 3" (1: the upper premise value)."""
    b = np.array([pr.bounds for pr in plant.sector().premises])
    return 1.0 / (b[:, 0] + np.asarray(theta) * (b[:, 1] - b[:, 0]))


def _row_scale(plant: HalfCar):
    """theta "v 3" -> "v 6": 1 on the strokes and forces; the tire-load rows times nominal /
    true static load (the metrics' normalization; decreasing in each mass, so monotone in
    each premise)."""
    ms0, muf0, mur0 = (p.nominal for p in plant.parameters())
    l1, l2 = float(plant.l1), float(plant.l2)

    def scale(theta):
        ms, muf, mur = np.atleast_2d(_masses(plant, theta)).T
        out = np.ones((len(ms), len(BUMP_ROWS)))
        out[:, 2] = (ms0 * l2 / (l1 + l2) + muf0) / (ms * l2 / (l1 + l2) + muf)
        out[:, 3] = (ms0 * l1 / (l1 + l2) + mur0) / (ms * l1 / (l1 + l2) + mur)
        return out

    return scale


def bump_certificate(plant: HalfCar, K, quick: bool) -> dict:
    """The certified bound on every constraint ratio along the bump (synthesis/bump.py) for
    PDC gains K, every constant mass of the box: summary dict with `bound` (the largest ratio),
    `by_metric` (stroke, tire load, force), `rows`, `verified`, `reasons`, `holds` (verified
    and bound <= 1), the parts of the gap (`centre_worst`: the cells' centres' own exact
    ratios, sampled; `first_order_worst`: the centre trajectory plus the first-order error over
    the cell; `remainder`: the second-order term; `tail`), `cells`, `dt`, `seconds` (wall) and
    `cpu_seconds` (the CPU time of the process, all its threads, over the call: on a loaded
    machine closer than the wall time to what an idle one takes)."""
    t0, c0 = time.perf_counter(), time.process_time()
    sec = plant.sector()
    names = [sec.output_names[k] for k in BUMP_ROWS]
    c = bump_bound(plant, K, sec.rules, bump_road(plant), BUMP_ROWS, cells=grid_cells(BUMP_CELLS[bool(quick)]),
                   G=matched_gain(plant), row_scale=_row_scale(plant), dt=BUMP_DT[bool(quick)])
    bound = [float(b) for b in c.bound]
    scale = _row_scale(plant)
    centre = np.max([cb.center_peak * scale((0.5 * (cb.lo + cb.hi))[None])[0] for cb in c.cells], axis=0)
    first = np.max([cb.peak * cb.scale for cb in c.cells], axis=0)
    rem = np.max([c.gamma * cb.v_norm * cb.scale for cb in c.cells], axis=0)
    tail = np.max([cb.tail * cb.scale for cb in c.cells], axis=0)
    return {"bound": max(bound), "rows": dict(zip(names, bound, strict=True)),
            "by_metric": {k: max(bound[i] for i in ix) for k, ix in BUMP_KINDS.items()},
            "verified": bool(c.verified), "reasons": list(c.reasons), "holds": bool(c.verified and max(bound) <= 1.0),
            "centre_worst": float(centre.max()), "first_order_worst": float(first.max()),
            "remainder": float(rem.max()), "tail": float(tail.max()),
            "error_gain": [float(g) for g in c.gamma], "decay_margin": c.decay_margin,
            "cells": list(BUMP_CELLS[bool(quick)]), "dt": c.dt, "t_end": c.t_end,
            "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0}


def check_against_simulation(bump: dict, sim: dict, law: str) -> dict:
    """A simulated ratio (maximum over saved times, so below the true peak) above the
    certified bound makes the certificate unverified (the reason names the metric); a metric
    without finished cases (NaN) is not compared."""
    out = dict(bump)
    bad = [f"{law} simulation: {k} {sim[k]:.4g} above the certified {b:.4g}"
           for k, b in bump["by_metric"].items()
           if np.isfinite(sim.get(k, np.nan)) and not sim[k] <= b * (1 + 1e-9)]
    if bad:
        out["reasons"] = list(bump["reasons"]) + bad
        out["verified"], out["holds"] = False, False
    return out


#: the label of the peak stage's claim in REPORT.md's claims table
BUMP_CLAIM = "constraints hold along the bump, certified (peak design, PDC law, every mass of the box)"


def bump_claim(res: dict) -> dict:
    """The claim row beside the paper's "constraints hold" (which is the H2 design's nominal
    simulation): `holds` is the bump certificate's `holds` (verified, checked against the PDC
    simulation, bound <= 1), `claim` its label, `evidence` the numbers it is decided on."""
    bp = res.get("bump") or {}
    lam = res.get("lam")
    if "error" in res or bp.get("error"):
        why = res.get("error") or bp.get("error")
        return {"holds": False, "claim": BUMP_CLAIM, "evidence": f"not certified: {why}"}
    m = bp.get("by_metric", {})
    pdc = (res.get("simulations") or {}).get("peak design, PDC", {})
    status = ("certified" if bp.get("verified") else
              "UNVERIFIED (" + "; ".join(bp.get("reasons", [])) + ")")
    return {"holds": bool(bp.get("holds")), "claim": BUMP_CLAIM,
            "evidence": f"peak design (lambda = {lam:g}, not the H2 design above): every constraint ratio along "
                        f"the bump <= {bp['bound']:.4g} (stroke {m.get('max_stroke_ratio', float('nan')):.3g}, "
                        f"tire load {m.get('max_tire_load_ratio', float('nan')):.3g}, force "
                        f"{m.get('max_force_ratio', float('nan')):.3g}; each must be <= 1), {status}, for every "
                        f"constant mass of the box with the plant's matched term; the PDC simulation's worst "
                        f"ratio on {pdc.get('cases', 0)} mass-box cases: "
                        f"{pdc.get('worst_constraint_ratio', float('nan')):.3g}"}


def _ratios(plant_batch, law, t1, n_save) -> dict:
    r = simulate(plant_batch, law, make_config(t1, n_save=n_save, max_steps=200_000))
    met = metrics(r, plant_batch)
    ok = np.asarray(r.ok)
    out = {"cases": int(ok.size), "ok_cases": int(ok.sum()),
           "left_region_cases": int(np.sum(np.asarray(r.left_region)))}
    for k in ("max_stroke_ratio", "max_tire_load_ratio", "max_force_ratio"):
        out[k] = float(np.max(np.asarray(met[k])[ok])) if ok.any() else float("nan")
    wr = worst_ratio(met)[ok]
    out["worst_constraint_ratio"] = float(np.max(wr)) if ok.any() else float("nan")
    out["fraction_violating"] = float(np.mean(wr > 1.0)) if ok.any() else float("nan")
    return out


def _true_worst(ch) -> float:
    return max(ch.worst_pair, ch.worst_blend)


def _scan_row(lam: float, d, seconds: float, bump=None) -> dict:
    ch = d.certificate.channels["constraint"]
    row = {"lam": lam, "certified_gain": ch.gamma, "true_worst_gain": _true_worst(ch),
           "verified": bool(d.verified), "seconds": seconds}
    if bump is not None:
        b = bump(d)
        row["bump_bound"] = b.get("bound") if b.get("verified") else None
        row["bump_verified"] = bool(b.get("verified"))
    return row


def _scan_bump(plant: HalfCar, d) -> dict:
    """The quick bump certificate of a scanned design ({"verified": False, "error"} if it fails)."""
    try:
        return bump_certificate(plant, np.asarray(d.K), quick=True)
    except (DesignError, ValueError, np.linalg.LinAlgError) as e:
        return {"error": f"{type(e).__name__}: {e}", "verified": False}


def lambda_scan(plant: HalfCar, lams=LAM_SCAN, progress=None, done=None, bump=None) -> list[dict]:
    """One peak design per lambda: its certified gain, its true worst gain (Gramians of the
    rule pairs and the blended grid), `verified` and the design seconds; a failed design is
    a row with its error (the other rows are kept). done: {lam: (design, seconds)} already
    designed (not designed again). bump: design -> `bump_certificate` dict (None: not
    computed); its verified bound is the row's `bump_bound` (None when unverified)."""
    rows = []
    for lam in lams:
        if done and lam in done:
            rows.append(_scan_row(lam, *done[lam], bump=bump))
            continue
        if progress is not None:
            progress(f"example 2 (peak): lambda scan, lambda = {lam:g}")
        t0 = time.perf_counter()
        try:
            d = design(plant, lam, PEAK_SPEC)
        except DesignError as e:
            rows.append({"lam": lam, "error": str(e), "seconds": time.perf_counter() - t0})
            continue
        rows.append(_scan_row(lam, d, time.perf_counter() - t0, bump=bump))
    return rows


def scan_pick(rows: list[dict], key: str = "true_worst_gain") -> float | None:
    """The lambda of the scan's smallest `key` (default: the true worst gain; "bump_bound":
    the certified bound along the bump); None if no row has it."""
    ok = [r for r in rows if "error" not in r and r.get(key) is not None]
    return min(ok, key=lambda r: r[key])["lam"] if ok else None


def run(out: Path, quick: bool, progress, h2: tuple | None = None) -> dict:
    """The peak design of Example 2, its certificate and the bump over the mass box.

    The constraint channel (every row) as the peak objective: the smallest certifiable
    energy-to-peak gain gamma, so gamma x W (W the bump's road energy) is the certified bound
    on every constraint ratio over the bump; it holds as a ratio <= 1 when gamma <= 1 / W.
    Returns the summary dict (`bound` = 1 / W, `road_energy`, `design`, `certified_gain`,
    `true_worst_gain` (Gramians), `bound_on_bump`, `bound_holds`, `ride_true_worst_h2sq`,
    `simulations` per law, `design_seconds` against the default Example 2 design, `bump` (the
    certificate along the bump itself, `bump_certificate`, checked against the PDC
    simulation), `bump_bound_holds`, `holds`: a certified bound <= 1 of either kind and the
    sliding-mode simulation's ratios <= 1 on every case), `claims` (`bump_claim`: the
    constraints along the bump certified for this design, beside the paper's claim).
    Full mode adds `lambda_scan` (one peak design per LAM_SCAN lambda, with its bump bound in
    the quick configuration, the same for every row), `lambda_scan_pick` (its
    smallest true worst gain) and `lambda_scan_bump_pick` (its smallest certified bump bound). Measured at lambda = -30 (not run
    here, 6 min): minimizing gamma_ride with the constraint gain bounded,
    even by 1.5 x the smallest, is infeasible: the ride channel's eq. (33) blocks (s = 1) and
    the peak blocks share G_j.

    h2: (design, seconds) of the default H2 design at lambda = -30 when example 2 has made it
    (not designed again); None: designed here."""
    out = Path(out)
    fdir = out / "example2_peak"
    fdir.mkdir(parents=True, exist_ok=True)
    plant = HalfCar()
    lam = PEAK_LAM
    wn = road_energy(plant)
    bound = 1.0 / wn
    res: dict = {"lam": lam, "h2_lam": paper.EX2_LAM, "road_energy": wn, "bound": bound,
                 "spec": "minimize the energy-to-peak gain of every row of the constraint channel (strokes, tire "
                         f"loads, forces; 1 / ||w_bump||_2 = {bound:.4g} would make every bump ratio <= 1)"}
    if h2 is None:
        progress("example 2 (peak): the default H2 design, for the time ratio")
        t0 = time.perf_counter()
        d_h2 = design(plant, paper.EX2_LAM, plant.design_spec())
        h2 = (d_h2, time.perf_counter() - t0)
    d_h2, t_h2 = h2
    progress("example 2 (peak): the constraint rows' peak gain minimized")
    t0 = time.perf_counter()
    try:
        d = design(plant, lam, PEAK_SPEC)
    except DesignError as e:
        res["error"] = str(e)
        res["design_seconds"] = {"h2": t_h2, "peak": time.perf_counter() - t0}
        res["holds"] = False
        res["claims"] = {"constraints_certified_along_bump": bump_claim(res)}
        return res
    t_pk = time.perf_counter() - t0
    d.to_json(fdir / "design.json")
    res["design_file"] = "example2_peak/design.json"
    res["design"] = design_record(d, res["spec"], res["design_file"])
    ch = d.certificate.channels["constraint"]
    res["certified_gain"] = ch.gamma
    res["true_worst_gain"] = _true_worst(ch)
    # the certified bound on every constraint ratio over the bump (PDC, T-S model, from rest)
    res["bound_on_bump"] = ch.gamma * wn
    res["bound_holds"] = bool(d.verified and ch.gamma <= bound)
    sys = as_system(plant)
    res["ride_true_worst_h2sq"] = float(max(h2_squared(*blended_loop(sys, d.K, h, "ride"))
                                            for h in membership_grid(sys.r, 0)))
    res["design_seconds"] = {"h2": t_h2, "peak": t_pk, "ratio": t_pk / t_h2}
    progress("example 2 (peak): the constraint ratios certified along the bump itself")
    try:
        res["bump"] = bump_certificate(plant, np.asarray(d.K), quick)
    except (DesignError, ValueError, np.linalg.LinAlgError) as e:
        res["bump"] = {"error": f"{type(e).__name__}: {e}", "verified": False, "holds": False}
    if not quick:
        res["lambda_scan"] = scan = lambda_scan(plant, progress=progress, done={lam: (d, t_pk)},
                                                bump=lambda dd: _scan_bump(plant, dd))
        res["lambda_scan_pick"] = scan_pick(scan)
        res["lambda_scan_bump_pick"] = scan_pick(scan, "bump_bound")

    progress("example 2 (peak): the bump over the mass box")
    n, n_save = CASES[bool(quick)], N_SAVE[bool(quick)]
    cases = sample_load_cases(plant, n, seed=0)
    sims = {"peak design, sliding mode": _ratios(cases, smc_law(d), T1, n_save),
            "peak design, PDC": _ratios(cases, make_law("pdc", d), T1, n_save),
            "H2 design, sliding mode": _ratios(cases, smc_law(d_h2), T1, n_save)}
    res["simulations"] = sims
    res["cases"], res["seed"] = n, 0
    if "error" not in res["bump"]:
        res["bump"] = check_against_simulation(res["bump"], sims["peak design, PDC"], "PDC")
    res["bump_bound_holds"] = bool(res["bump"]["holds"])
    res["claims"] = {"constraints_certified_along_bump": bump_claim(res)}
    sm = sims["peak design, sliding mode"]
    res["holds"] = bool((res["bound_holds"] or res["bump_bound_holds"]) and sm["worst_constraint_ratio"] <= 1.0
                        and sm["ok_cases"] == n)
    return res
