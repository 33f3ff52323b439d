"""Example 1 (two-mass spring, eq. (82), docs/METHOD.md section 8): Algorithm 1, the tracking
law of eqs. (60)-(75), Figs. 2-8, and the comparison with ref. [30] and the baselines.

Specifications (all with lambda = -10, the paper's):
- "ours": minimize gamma_z (z = (X1, X3)) with the effort channel u / u_max bounded by 1.
  The paper's own one-channel problem has D = 0 (cheap control): it is also solved and
  reported ("paper_spec"), with the size of its gains, but not simulated.
- "two_channel": minimize gamma_z1 with gamma_z2 <= 2.5891 (the paper's second scenario)
  and the effort channel bounded; the paper's version without the effort bound is reported
  too ("two_channel_paper_spec").
- baselines: the plain PDC H2 design (no eigenstructure), ref. [30] reconstructed
  (`baselines.hinf_pdc` + `baselines.IntegralAdaptiveSMC`), the open loop.
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ..baselines import hinf_pdc
from ..control import ExactSwitch, make_law
from ..core.reference import example1_reference
from ..plants import MassSpring
from ..synthesis import Specification, design, pdc_h2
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

EFFORT_BOUND = 1.0
#: the effort bound of the two-channel scenario: with gamma_z2 <= 2.5891 the effort channel
#: cannot be held to 1 or 2 (the phase-one diagnosis reports least ratios 1.74 and 1.31)
EFFORT_BOUND_TWO_CHANNEL = 4.0
#: ref. [30] reconstruction: poles of every blended loop kept in |s| < 50
REF30_POLE_RADIUS = 50.0


def _tau(res, plant: MassSpring):
    """tau of eq. (74) from the saved trajectory: u = tau - B^-1 (A(x)_bottom x_d - x_d,bottom')
    (eq. (73)) with B = 1 and the bottom row X2 for Example 1."""
    model = plant.ts_model()
    A_h = np.einsum("tr,rij->tij", np.asarray(res.h), np.asarray(model.A))
    t = np.asarray(res.t)
    _, _, r2 = example1_reference()(jnp.asarray(t))
    bottom = np.einsum("tj,tj->t", A_h[:, 1, :], np.asarray(res.x_d))
    return np.asarray(res.u)[:, 0] + bottom - np.asarray(r2)


def run(out: Path, quick: bool, progress) -> dict:
    out = Path(out)
    (out / "example1").mkdir(parents=True, exist_ok=True)
    timer = Timer()
    errors: dict = {}
    plant = MassSpring()
    model = plant.ts_model()
    lam = paper.EX1_LAM
    t1, n_save = (10.0, 1001) if quick else (20.0, 2001)  # 0.01 s: the initial transient is resolved
    #: the exact switch is saved at every fixed step, so its chattering is visible
    fine = int(round(t1 / 1e-3)) + 1
    res: dict = {"lam": lam, "horizon_s": t1, "designs": {}, "simulations": {}, "figures": [], "errors": errors}

    progress("example 1: designs")
    d = design(plant, lam, Specification(objective=("z",), bounds={"effort": EFFORT_BOUND}))
    d.to_json(out / "example1" / "design.json")
    res["designs"]["ours"] = design_record(
        d, f"minimize gamma_z s.t. gamma_effort <= {EFFORT_BOUND} (u_max = {plant.u_max} N)",
        "example1/design.json")
    res["designs"]["ours"]["lemma3"] = lemma3_record(d, model)
    res["design_file"] = "example1/design.json"

    specs = {
        "paper_spec": dict(objective=("z",), bounds={},
                           text="minimize gamma_z (the paper's one-channel problem, no effort bound)"),
        "two_channel": dict(objective=("z1",), bounds={"z2": paper.EX1_GAMMA_Z2_FIXED,
                                                      "effort": EFFORT_BOUND_TWO_CHANNEL},
                            text=f"minimize gamma_z1 s.t. gamma_z2 <= {paper.EX1_GAMMA_Z2_FIXED}, "
                                 f"gamma_effort <= {EFFORT_BOUND_TWO_CHANNEL}"),
        "two_channel_paper_spec": dict(objective=("z1",), bounds={"z2": paper.EX1_GAMMA_Z2_FIXED},
                                       text=f"minimize gamma_z1 s.t. gamma_z2 <= {paper.EX1_GAMMA_Z2_FIXED} "
                                            "(the paper's second scenario, no effort bound)"),
    }
    for name, sp in specs.items():
        dd = attempt(errors, name, design, plant, lam, Specification(objective=sp["objective"], bounds=sp["bounds"]))
        if dd is not None:
            res["designs"][name] = design_record(dd, sp["text"])
    pd = attempt(errors, "pdc_h2", pdc_h2, plant, lam, Specification(objective=("z",), bounds={"effort": EFFORT_BOUND}))
    if pd is not None:
        res["designs"]["pdc_h2"] = design_record(pd, f"plain PDC H2 (Lemma 2 (b), no eigenstructure), "
                                                     f"minimize gamma_z s.t. gamma_effort <= {EFFORT_BOUND}")
    h = attempt(errors, "ref30", hinf_pdc, model, "z", bounds={"effort": EFFORT_BOUND},
                pole_radius=REF30_POLE_RADIUS)
    if h is not None:
        res["designs"]["ref30"] = ref30_record(
            h, f"minimize ||T_wz||_inf s.t. ||T_w,effort||_inf <= {EFFORT_BOUND}, poles in |s| < {REF30_POLE_RADIUS}")
    timer.mark("designs")

    # --- tracking (Figs. 2-8) -------------------------------------------------------------
    progress("example 1: tracking simulations")
    runs = {}
    runs["ours"] = run_sim(plant, make_law("tracking", d), t1=t1, n_save=n_save)
    runs["ours (exact switch)"] = attempt(
        errors, "tracking_exact", run_sim, plant, make_law("tracking", d, switch=ExactSwitch()), t1=t1,
        n_save=fine, exact=True, dt=1e-3)
    sims = res["simulations"]
    sims["tracking"] = {k: scalar_metrics(v, plant) for k, v in runs.items() if v is not None}
    timer.mark("tracking")

    # --- regulation from X(0): the comparison with [30] and the baselines -----------------
    progress("example 1: regulation comparison")
    reg = {"ours": run_sim(plant, smc_law(d), t1=t1, n_save=n_save),
           "ours, PDC part only": run_sim(plant, make_law("pdc", d), t1=t1, n_save=n_save)}
    reg["ours (exact switch)"] = attempt(errors, "smc_exact", run_sim, plant,
                                         smc_law(d, switch=ExactSwitch()),
                                         t1=t1, n_save=fine, exact=True, dt=1e-3)
    reg.update(baseline_runs(plant, pd, h, lam, errors, t1=t1, n_save=n_save))
    reg = {k: v for k, v in reg.items() if v is not None}
    sims["regulation"] = {k: scalar_metrics(v, plant) for k, v in reg.items()}
    res["switch_forms"] = attempt(errors, "switch_forms", switch_comparison, plant, d, t1=t1, n_save=n_save,
                                  default_metrics=sims["regulation"]["ours"]) or {}
    timer.mark("regulation")

    # --- figures ---------------------------------------------------------------------------
    progress("example 1: figures")
    fdir = out / "example1"
    tr = {k: v for k, v in runs.items() if v is not None}

    def series(rs, f):
        return {k: (np.asarray(v.t), f(v)) for k, v in rs.items()}

    o = tr["ours"]
    figs = res["figures"]
    figs.append("example1/" + figures.time_plot(fdir / "fig02_x1_x3.png", "Fig. 2: X1, X3 and desired", [
        ("X1 [m]", {**series(tr, lambda v: np.asarray(v.x)[:, 0]), "desired": (o.t, np.asarray(o.x_d)[:, 0])}),
        ("X3 [m]", {**series(tr, lambda v: np.asarray(v.x)[:, 2]), "desired": (o.t, np.asarray(o.x_d)[:, 2])}),
    ]))
    figs.append("example1/" + figures.time_plot(fdir / "fig03_x2.png", "Fig. 3: X2 and desired", [
        ("X2 [m/s]", {**series(tr, lambda v: np.asarray(v.x)[:, 1]), "desired": (o.t, np.asarray(o.x_d)[:, 1])})]))
    figs.append("example1/" + figures.time_plot(fdir / "fig04_x4.png", "Fig. 4: X4 and desired", [
        ("X4 [m/s]", {**series(tr, lambda v: np.asarray(v.x)[:, 3]), "desired": (o.t, np.asarray(o.x_d)[:, 3])})]))
    figs.append("example1/" + figures.time_plot(fdir / "fig05_sigma.png", "Fig. 5: sliding variable", [
        ("sigma (tracking)", series(tr, lambda v: np.asarray(v.sigma)[:, 0])),
        # the laws without a sliding surface (PDC, passive) have sigma = 0: left out
        ("sigma (regulation)", series({k: v for k, v in reg.items() if np.any(np.asarray(v.sigma) != 0)},
                                      lambda v: np.asarray(v.sigma)[:, 0])),
    ]))
    figs.append("example1/" + figures.time_plot(fdir / "fig06_tau_u.png", "Fig. 6: tau (eq. (74)) and input u", [
        ("tau (tracking) [N]", series(tr, lambda v: _tau(v, plant))),
        ("u (regulation) [N]", series(reg, lambda v: np.asarray(v.u)[:, 0])),
    ]))
    figs.append("example1/" + figures.time_plot(fdir / "fig07_z1.png", "Fig. 7: z1 = X1", [
        ("z1 = X1, tracking [m]", series(tr, lambda v: np.asarray(v.z)[:, 0])),
        ("z1 = X1, regulation [m]", series(reg, lambda v: np.asarray(v.z)[:, 0])),
    ]))
    figs.append("example1/" + figures.time_plot(fdir / "fig08_z2.png", "Fig. 8: z2 = X3", [
        ("z2 = X3, tracking [m]", series(tr, lambda v: np.asarray(v.z)[:, 1])),
        ("z2 = X3, regulation [m]", series(reg, lambda v: np.asarray(v.z)[:, 1])),
    ]))
    figs.append("example1/" + figures.certificate_plot(fdir / "certificate.png", d, "Example 1 certificate"))
    timer.mark("figures")

    # --- the paper's qualitative claims, tested on our numbers -------------------------------
    ours, ex = sims["regulation"]["ours"], sims["regulation"].get("ours (exact switch)")
    claims = {}
    t_reach = sims["tracking"]["ours"]["reaching_time"]
    claims["finite_time_reaching"] = {
        "holds": bool(np.isfinite(t_reach) and t_reach < t1),
        "evidence": f"||sigma|| < 1e-2 from t = {t_reach:.3g} s on (tracking, boundary layer); "
                    + (f"exact switch: from t = {sims['tracking']['ours (exact switch)']['reaching_time']:.3g} s"
                       if "ours (exact switch)" in sims["tracking"] else "exact switch not run")}
    smooth = sims["regulation"]["ours, PDC part only"]
    claims["no_chattering"] = {
        "holds": bool(ours["chattering"] <= 1.25 * smooth["chattering"]),
        "evidence": f"total variation of u: sliding mode with boundary layer {ours['chattering']:.4g}, "
                    f"its smooth PDC part alone {smooth['chattering']:.4g}"
                    + (f", exact switch {ex['chattering']:.4g}" if ex is not None else "")
                    + " (the exact switch is saved at every step; the others on the coarse grid)"}
    if "[30] (reconstruction)" in sims["regulation"]:
        r30 = sims["regulation"]["[30] (reconstruction)"]
        claims["less_effort_than_30"] = {
            "holds": bool(ours["control_energy"] < r30["control_energy"]),
            "evidence": f"int u^2 dt: ours {ours['control_energy']:.4g}, [30] reconstruction "
                        f"{r30['control_energy']:.4g}; peak |u|: {ours['u_peak']:.4g} vs {r30['u_peak']:.4g}"}
    res["claims"] = claims
    res["seconds"] = timer.mark("total")
    res["timings"] = timer.marks
    return res
