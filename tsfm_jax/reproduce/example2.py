"""Example 2 (half-car active suspension, eqs. (83)-(84), docs/METHOD.md section 9): Algorithm 1
at the paper's lambda = -30, the bump response (Figs. 10-20) against the baselines, and
what the paper did not do: a load sweep over the whole mass box, premise mis-estimation,
a lambda sweep, and a check of the paper's printed gains on our reconstructed model.

Specification (docs/METHOD.md section 9: the one-channel problem is degenerate): minimize
gamma_ride + gamma_constraint, the squared H2 norms from the road velocities (w, as unit
white noise) to the accelerations and to the constraint outputs (strokes / 0.1 m, tire
loads / static load, forces / 2000 N). `HalfCar.design_spec()` is that default.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..baselines import hinf_pdc, passive_law
from ..control import ExactSwitch, make_law
from ..plants import HalfCar, as_batch
from ..sim import make_config, metrics, sample_load_cases, simulate
from ..synthesis import Design, DesignError, DesignProblem, as_system, design_sweep, pdc_h2
from . import figures, paper
from ._common import (
    Timer,
    attempt,
    baseline_runs,
    design_record,
    lemma3_record,
    ref30_record,
    run_sim,
    scalar_metrics,
    smc_law,
    switch_comparison,
)

#: ref. [30] reconstruction: H-infinity of the constraint channel <= 3 (<= 1 is infeasible:
#: the least achievable level is about 1.7), poles of every blended loop in |s| < 300
REF30_CONSTRAINT_HINF = 3.0
REF30_POLE_RADIUS = 300.0
#: bump horizon [s] and saved points (quick, full) of every Example 2 simulation
T1 = 3.0
N_SAVE = {True: 301, False: 601}


def worst_ratio(met: dict):
    """The largest of the three constraint ratios (each must be <= 1)."""
    return np.maximum(np.maximum(np.asarray(met["max_stroke_ratio"]), np.asarray(met["max_tire_load_ratio"])),
                      np.asarray(met["max_force_ratio"]))


def printed_gains_check(model, lam: float) -> dict:
    """The paper's printed K and S on our model, for both readings of the garbled layout."""
    sys = as_system(model)
    out = {}
    for reading, (K, S) in paper.half_car_printed_gains().items():
        absc = [float(np.max(np.linalg.eigvals(sys.A[j] + sys.B1[j] @ K).real)) for j in range(sys.r)]
        near = [float(np.min(np.abs(np.linalg.eigvals(sys.A[j] + sys.B1[j] @ K) - lam))) for j in range(sys.r)]
        SB = [np.asarray(S @ sys.B1[j]) for j in range(sys.r)]
        out[reading] = {
            "max_real_part_over_rules": max(absc),
            "stable_all_rules": bool(max(absc) < 0),
            "min_distance_eig_to_lam": min(near),
            "S_B1_rule1": SB[0].tolist(),
        }
    return out


def _grid_plant(nominal: HalfCar, n_ms: int, n_muf: int):
    box = {p.name: p.box for p in nominal.parameters()}
    ms = np.linspace(*box["ms"], n_ms)
    muf = np.linspace(*box["muf"], n_muf)
    MS, MUF = np.meshgrid(ms, muf, indexing="xy")  # (n_muf, n_ms)
    p = nominal.with_parameters(ms=MS.ravel(), muf=MUF.ravel())
    return as_batch(p, MS.size), ms, muf


def h2_design(out: Path, seconds):
    """(Design, seconds) of the H2 design `run` wrote to out/example2/design.json, for the
    peak stage; None when seconds is None (run did not get that far) or there is no file."""
    f = Path(out) / "example2" / "design.json"
    return None if seconds is None or not f.exists() else (Design.from_json(f), float(seconds))


def run(out: Path, quick: bool, progress, on_design=None) -> dict:
    """Example 2 (see the module docstring); on_design: called with the H2 design's seconds
    once example2/design.json is written (`reproduce`'s second process waits for it)."""
    out = Path(out)
    fdir = out / "example2"
    fdir.mkdir(parents=True, exist_ok=True)
    timer = Timer()
    errors: dict = {}
    plant = HalfCar()
    model = plant.ts_model()
    lam = paper.EX2_LAM
    spec = plant.design_spec()
    t1, n_save = T1, N_SAVE[bool(quick)]
    #: the exact switch is saved at every fixed step, so its chattering is visible
    fine = int(round(t1 / 1e-4)) + 1
    res: dict = {"lam": lam, "horizon_s": t1, "designs": {}, "simulations": {}, "figures": [], "errors": errors}
    spec_text = ("minimize " + " + ".join(f"gamma_{c}" for c in spec.objective)
                 + "".join(f" s.t. gamma_{c} <= {b}" for c, b in spec.bounds.items()))

    progress("example 2: designs")
    # one compiled SDP (DPP, lam a Parameter) serves this design and the lambda sweep below
    problem = DesignProblem(model, spec)
    t0 = time.perf_counter()
    (d,) = design_sweep(plant, [lam], spec, problem=problem, progress=False)
    res["design_seconds"] = time.perf_counter() - t0
    if not isinstance(d, Design):
        raise DesignError(d.error, status=d.status)
    d.to_json(fdir / "design.json")
    res["design_file"] = "example2/design.json"
    if on_design is not None:
        on_design(res["design_seconds"])
    res["designs"]["ours"] = design_record(d, spec_text, "example2/design.json")
    res["designs"]["ours"]["lemma3"] = lemma3_record(d, model)
    pd = attempt(errors, "pdc_h2", pdc_h2, plant, lam, spec=spec)
    if pd is not None:
        res["designs"]["pdc_h2"] = design_record(pd, "plain PDC H2 (Lemma 2 (b), no eigenstructure), " + spec_text)
    h = attempt(errors, "ref30", hinf_pdc, model, "ride", bounds={"constraint": REF30_CONSTRAINT_HINF},
                pole_radius=REF30_POLE_RADIUS)
    if h is not None:
        res["designs"]["ref30"] = ref30_record(
            h, f"minimize ||T_w,ride||_inf s.t. ||T_w,constraint||_inf <= {REF30_CONSTRAINT_HINF}, "
               f"poles in |s| < {REF30_POLE_RADIUS}")
    res["paper_printed_gains"] = printed_gains_check(model, lam)
    timer.mark("designs")

    # --- bump response (Figs. 10-20) ------------------------------------------------------
    progress("example 2: bump response")
    runs = {"ours": run_sim(plant, smc_law(d), t1=t1, n_save=n_save)}
    runs["ours (exact switch)"] = attempt(errors, "smc_exact", run_sim, plant, smc_law(d, switch=ExactSwitch()),
                                          t1=t1, n_save=fine, exact=True, dt=1e-4)
    runs["ours, PDC part only"] = run_sim(plant, make_law("pdc", d), t1=t1, n_save=n_save)
    runs.update(baseline_runs(plant, pd, h, lam, errors, t1=t1, n_save=n_save))
    runs = {k: v for k, v in runs.items() if v is not None}
    bump = {}
    for k, v in runs.items():
        m = scalar_metrics(v, plant)
        m["worst_constraint_ratio"] = float(worst_ratio(m))
        bump[k] = m
    res["simulations"]["bump"] = bump

    def _ratio(m):
        m["worst_constraint_ratio"] = float(worst_ratio(m))

    res["switch_forms"] = attempt(errors, "switch_forms", switch_comparison, plant, d, t1=t1,
                                  n_save=n_save, default_metrics=bump["ours"], extra=_ratio) or {}
    timer.mark("bump")

    progress("example 2: figures")
    figs = res["figures"]

    def col(f):
        return {k: (np.asarray(v.t), f(v)) for k, v in runs.items()}

    def fig(name, title, panels, **kw):
        figs.append("example2/" + figures.time_plot(fdir / name, title, panels, **kw))

    x = lambda i: (lambda v: np.asarray(v.x)[:, i])  # noqa: E731
    z = lambda i: (lambda v: np.asarray(v.z)[:, i])  # noqa: E731
    fig("fig10_front_stroke.png", "Fig. 10: front suspension stroke / 0.1 m", [("x1 / 0.1", col(z(2)))], hlines=(1.0,))
    fig("fig11_rear_stroke.png", "Fig. 11: rear suspension stroke / 0.1 m", [("x2 / 0.1", col(z(3)))], hlines=(1.0,))
    fig("fig12_front_tire.png", "Fig. 12: front dynamic tire load / static load",
        [("ktf x3 / F_static", col(z(4)))], hlines=(1.0,))
    fig("fig13_rear_tire.png", "Fig. 13: rear dynamic tire load / static load",
        [("ktr x4 / F_static", col(z(5)))], hlines=(1.0,))
    fig("fig14_front_body_velocity.png", "Fig. 14: front body vertical velocity", [("x5 [m/s]", col(x(4)))])
    fig("fig15_rear_body_velocity.png", "Fig. 15: rear body vertical velocity", [("x6 [m/s]", col(x(5)))])
    fig("fig16_front_wheel_velocity.png", "Fig. 16: front wheel vertical velocity", [("x7 [m/s]", col(x(6)))])
    fig("fig17_rear_wheel_velocity.png", "Fig. 17: rear wheel vertical velocity", [("x8 [m/s]", col(x(7)))])
    fig("fig18_forces.png", "Fig. 18: actuator forces / 2000 N",
        [("uf / 2000", col(z(6))), ("ur / 2000", col(z(7)))], hlines=(1.0,))
    sm = {k: v for k, v in runs.items() if k in ("ours", "ours (exact switch)", "[30] (reconstruction)")}
    figs.append("example2/" + figures.time_plot(fdir / "fig19_sigma.png", "Fig. 19: sliding variables", [
        ("sigma_1", {k: (np.asarray(v.t), np.asarray(v.sigma)[:, 0]) for k, v in sm.items()}),
        ("sigma_2", {k: (np.asarray(v.t), np.asarray(v.sigma)[:, 1]) for k, v in sm.items()}),
    ]))
    fig("fig20_accelerations.png", "Fig. 20: heave and pitch accelerations",
        [("heave [m/s²]", col(z(0))), ("pitch [rad/s²]", col(z(1)))])
    timer.mark("figures")

    # --- lambda sweep -------------------------------------------------------------------------
    progress("example 2: lambda sweep")
    lams = [-5.0, -30.0] if quick else [-2.0, -5.0, -10.0, -20.0, -30.0, -50.0]
    others = iter(design_sweep(plant, [v for v in lams if v != lam], spec, problem=problem))
    ds = [d if v == lam else next(others) for v in lams]
    ok = [dd for dd in ds if isinstance(dd, Design)]
    rows = []
    rms = {}
    if ok:
        law = smc_law(ok)
        r = simulate(plant, law, make_config(t1, n_save=n_save, max_steps=200_000))
        met = metrics(r, plant)
        for i, dd in enumerate(ok):
            rms[dd.lam] = {"rms_heave": float(met["rms_heave"][i]), "rms_pitch": float(met["rms_pitch"][i]),
                           "worst_constraint_ratio": float(worst_ratio(met)[i]),
                           "status": r.status_names()[i]}
    for lm, dd in zip(lams, ds, strict=True):
        row = {"lam": lm}
        if isinstance(dd, Design):
            row.update({"gamma": dict(dd.gamma), "verified": bool(dd.verified), **rms.get(dd.lam, {})})
        else:
            row["error"] = str(getattr(dd, "error", dd))
        rows.append(row)
    res["lambda_sweep"] = rows
    good = [r_ for r_ in rows if "gamma" in r_]
    if good:
        figs.append("example2/" + figures.lambda_plot(
            fdir / "lambda_sweep.png", "lambda trade-off (bump, sliding mode with boundary layer)",
            ok,
            {"RMS heave [m/s²]": [rms.get(dd.lam, {}).get("rms_heave", np.nan) for dd in ok],
             "RMS pitch [rad/s²]": [rms.get(dd.lam, {}).get("rms_pitch", np.nan) for dd in ok]},
            metric_label="RMS acceleration on the bump"))
        figs.append("example2/" + figures.eigen_plot(fdir / "lambda_eigenvalues.png", ok, model,
                                                     "closed-loop eigenvalues of every rule against lambda"))
    figs.append("example2/" + figures.certificate_plot(fdir / "certificate.png", d, "Example 2 certificate"))
    timer.mark("lambda_sweep")

    # --- load sweep over the mass box, true and mis-estimated premises -------------------
    progress("example 2: load sweep")
    n_ms, n_muf = (5, 3) if quick else (15, 9)
    grid, ms_axis, muf_axis = _grid_plant(plant, n_ms, n_muf)
    laws = {"ours, true premises": smc_law(d),
            "ours, nominal premises (mis-estimated)": smc_law(d, ctrl_plant=HalfCar()),
            "passive (u = 0)": passive_law(plant)}
    heat_rms, heat_ratio, load = {}, {}, {}
    for name, law in laws.items():
        r = simulate(grid, law, make_config(t1, n_save=n_save, max_steps=200_000))
        met = metrics(r, grid)
        wr = np.where(np.asarray(r.ok), worst_ratio(met), np.nan)
        rh = np.where(np.asarray(r.ok), np.asarray(met["rms_heave"]), np.nan)
        heat_rms[name] = rh.reshape(n_muf, n_ms)
        heat_ratio[name] = wr.reshape(n_muf, n_ms)
        load[name] = {"rms_heave_mean": float(np.nanmean(rh)), "rms_heave_max": float(np.nanmax(rh)),
                      "worst_constraint_ratio_max": float(np.nanmax(wr)),
                      "cases": int(rh.size), "failed_cases": int(np.sum(~np.asarray(r.ok))),
                      "left_region_cases": int(np.sum(np.asarray(r.left_region)))}
    res["load_grid"] = {"ms": ms_axis.tolist(), "muf": muf_axis.tolist(), "mur": float(plant.mur), "summary": load}
    figs.append("example2/" + figures.heatmap(fdir / "load_sweep_rms_heave.png", "RMS heave acceleration over the mass box",
                                              ms_axis, muf_axis, heat_rms, xlabel="ms [kg]", ylabel="muf [kg]",
                                              cbar="RMS heave [m/s²]", mark=(plant.ms, plant.muf)))
    figs.append("example2/" + figures.heatmap(fdir / "load_sweep_worst_ratio.png", "worst constraint ratio over the mass box",
                                              ms_axis, muf_axis, heat_ratio, xlabel="ms [kg]", ylabel="muf [kg]",
                                              cbar="max(stroke, tire load, force) ratio",
                                              mark=(plant.ms, plant.muf)))
    # uniform draws over the whole 3-D box (ms, muf, mur)
    n_uni = 64 if quick else 1024
    cases = sample_load_cases(plant, n_uni, seed=0)
    r = simulate(cases, smc_law(d), make_config(t1, n_save=n_save, max_steps=200_000))
    met = metrics(r, cases)
    okm = np.asarray(r.ok)
    wr = worst_ratio(met)[okm]
    res["load_uniform"] = {"cases": n_uni, "seed": 0, "ok_cases": int(okm.sum()),
                           "rms_heave_mean": float(np.mean(np.asarray(met["rms_heave"])[okm])),
                           "rms_heave_p95": float(np.percentile(np.asarray(met["rms_heave"])[okm], 95)),
                           "worst_constraint_ratio_max": float(np.max(wr)),
                           "fraction_violating": float(np.mean(wr > 1.0))}
    timer.mark("load_sweep")

    # --- claims -------------------------------------------------------------------------------
    ours = bump["ours"]
    sigma_peak = float(np.max(np.linalg.norm(np.asarray(runs["ours"].sigma), axis=-1)))
    bump_end = float(plant.bump_length / plant.speed + (plant.l1 + plant.l2) / plant.speed)
    claims = {"finite_time_reaching": {
        "holds": bool(np.isfinite(ours["reaching_time"]) and ours["reaching_time"] < t1),
        "evidence": f"||sigma|| < 1e-2 from t = {ours['reaching_time']:.3g} s (boundary layer). The road "
                    f"enters through B2, not matched with u, so the bump pushes sigma off the surface (peak "
                    f"||sigma|| = {sigma_peak:.3g}) until the rear wheel has left it (t = {bump_end:.2f} s); "
                    "Lemma 1 covers the matched term only"}}
    if "[30] (reconstruction)" in bump:
        r30 = bump["[30] (reconstruction)"]
        claims["better_ride_than_30"] = {
            "holds": bool(ours["rms_heave"] < r30["rms_heave"] and ours["rms_pitch"] < r30["rms_pitch"]),
            "evidence": f"RMS heave {ours['rms_heave']:.4g} vs [30] {r30['rms_heave']:.4g} m/s^2; RMS pitch "
                        f"{ours['rms_pitch']:.4g} vs {r30['rms_pitch']:.4g} rad/s^2"}
        claims["less_effort_than_30"] = {
            "holds": bool(ours["control_energy"] < r30["control_energy"]),
            "evidence": f"int ||u||^2 dt: ours {ours['control_energy']:.4g}, [30] {r30['control_energy']:.4g}"}
    smooth = bump["ours, PDC part only"]
    claims["no_chattering"] = {
        "holds": bool(ours["chattering"] <= 1.25 * smooth["chattering"]),
        "evidence": f"total variation of u: boundary layer {ours['chattering']:.4g}, smooth PDC part "
                    f"{smooth['chattering']:.4g}"
                    + (f", exact switch {bump['ours (exact switch)']['chattering']:.4g}"
                       if "ours (exact switch)" in bump else "")}
    claims["constraints_hold"] = {
        "holds": bool(ours["worst_constraint_ratio"] <= 1.0),
        "evidence": f"H2 design, nominal masses, simulated: stroke {ours['max_stroke_ratio']:.3g}, tire load "
                    f"{ours['max_tire_load_ratio']:.3g}, force {ours['max_force_ratio']:.3g} (each must be <= 1)"}
    res["claims"] = claims
    res["seconds"] = timer.mark("total")
    res["timings"] = timer.marks
    return res
