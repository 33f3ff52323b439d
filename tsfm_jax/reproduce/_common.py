"""Helpers shared by the two examples' reproduction runs."""

from __future__ import annotations

import time
import traceback

import diffrax
import numpy as np

from ..sim import make_config, metrics, simulate
from ..synthesis import Design, as_system

#: the sliding-mode law of the reproduction: eq. (24)'s per-rule switch
#: -sum_i h_i (S_i B1_i)^-1 rho sigma_i / ||sigma_i|| (SlidingMode mixing "rule"); the blended
#: switch -rho S(h) x / ||S(h) x|| (mixing "blended") is run beside it for the comparison row
#: of REPORT.md (docs/READING.md #17)
SMC_MIXING = "rule"
MIXING_LABELS = {"rule": "eq. (24): per rule (default)", "blended": "blended: -rho S(h)x / ||S(h)x||"}


def smc_law(d, mixing: str = SMC_MIXING, **parts):
    """The reproduction's sliding-mode law of design(s) d: mixing `mixing` by name (default
    SMC_MIXING), boundary layer of width 0.01 and LemmaOneGain() unless `parts` say otherwise."""
    from ..control import make_law, mixing_named

    return make_law("smc", d, mixing=mixing_named(mixing), **parts)


def switch_comparison(plant, d, *, t1: float, n_save: int, default_metrics: dict, extra=None) -> dict:
    """The default law's metrics beside those of the blended switch (same design, width,
    horizon); `extra(metrics)` may add derived figures to the blended run's metrics."""
    other = "blended" if SMC_MIXING == "rule" else "rule"
    m = scalar_metrics(run_sim(plant, smc_law(d, other), t1=t1, n_save=n_save), plant)
    if extra is not None:
        extra(m)
    return {MIXING_LABELS[SMC_MIXING]: default_metrics, MIXING_LABELS[other]: m}


def design_record(d: Design, spec: str, file: str | None = None) -> dict:
    """What summary.json says about a design: the certificate's figures, re-derived where
    cheap (Lemma 3 on each rule's own loop, recomputed here from the returned K)."""
    rec = {
        "spec": spec,
        "lam": d.lam,
        "gamma": dict(d.gamma),
        "verified": bool(d.verified),
        "reasons": d.reasons,
        "status": d.status,
        "solver": d.solver_name,
        "structured": bool(d.structured),
        "seconds": {k: v for k, v in d.seconds.items() if isinstance(v, (int, float))},
        "max_abs_K": float(np.max(np.abs(d.K))),
        # the true squared H2 norms the bound covers (Lyapunov, every rule pair / blended grid)
        "true_worst_h2sq": {c: float(max(ch.worst_blend, ch.worst_pair if ch.worst_pair is not None else 0.0))
                            for c, ch in d.certificate.channels.items()},
    }
    if file is not None:
        rec["file"] = file
    return rec


def lemma3_record(d: Design, model) -> dict:
    """Lemma 3 as the design's certificate found it (`certificate.lemma3`: singular-value test
    per rule on the returned K), plus the closed-loop eigenvalue nearest to lam per rule."""
    sys = as_system(model)
    c = d.certificate
    nearest = [float(np.min(np.abs(np.linalg.eigvals(sys.A[j] + sys.B1[j] @ d.K[j]) - d.lam)))
               for j in range(sys.r)]
    return {"ok": c.lemma3_ok, "max_residual": max(r.residual for r in c.lemma3),
            "min_gap": min(r.gap for r in c.lemma3), "multiplicity": [r.multiplicity for r in c.lemma3],
            "m": sys.m, "nearest_eig_distance": nearest, "rtol": c.lam_rtol}


def scalar_metrics(res, plant) -> dict:
    """Scalar metrics of one simulated case as floats, plus its status."""
    met = metrics(res, plant)
    out = {k: float(v) for k, v in met.items() if np.ndim(v) == 0}
    out["status"] = res.status_names()
    out["left_region"] = bool(res.left_region)
    return out


def run_sim(plant, law, *, t1: float, n_save: int, exact: bool = False, dt: float = 1e-4,
            **kw):
    """simulate() with the defaults of the reproduction. exact=True: the exact unit-vector
    switch needs a fixed step (Heun, dt) - an adaptive controller would shrink the step
    at every crossing of sigma = 0 and stall."""
    if exact:
        n_steps = int(np.ceil(t1 / dt))
        return simulate(plant, law, make_config(t1, n_save=n_save, solver=diffrax.Heun(), dt0=dt,
                                                controller=diffrax.ConstantStepSize(), max_steps=n_steps + 16,
                                                **kw))
    return simulate(plant, law, make_config(t1, n_save=n_save, max_steps=200_000, **kw))


def ref30_record(h, text: str) -> dict:
    """What summary.json says about the ref. [30] reconstruction (`baselines.hinf_pdc`)."""
    return {"spec": "[30] reconstruction: PDC H-infinity LMI (common X, Tanaka relaxation), " + text,
            "hinf_bound": h.g, "hinf_worst_checked": {k: float(v) for k, v in h.worst.items()},
            "verified": h.verified, "status": h.status, "seconds": h.seconds,
            "max_abs_K": float(np.max(np.abs(h.K)))}


def baseline_runs(plant, pdc_design, ref30, lam: float, errors: dict, **sim_kw) -> dict:
    """The baselines every example runs: plain PDC H2, ref. [30] reconstructed, passive."""
    import jax.numpy as jnp

    from ..baselines import IntegralAdaptiveSMC, passive_law
    from ..control import make_law

    runs = {}
    if pdc_design is not None:
        runs["PDC H2 (no eigenstructure)"] = run_sim(plant, make_law("pdc", pdc_design), **sim_kw)
    if ref30 is not None:
        law = IntegralAdaptiveSMC(K=jnp.asarray(ref30.K), lam=jnp.asarray(lam))
        runs["[30] (reconstruction)"] = attempt(errors, "ref30_sim", run_sim, plant, law, **sim_kw)
    runs["passive (u = 0)"] = run_sim(plant, passive_law(plant), **sim_kw)
    return {k: v for k, v in runs.items() if v is not None}


class Timer:
    def __init__(self):
        self.t0 = time.perf_counter()
        self.marks: dict[str, float] = {}

    def mark(self, name: str):
        now = time.perf_counter()
        self.marks[name] = round(now - self.t0, 2)
        return self.marks[name]


def attempt(errors: dict, name: str, fn, *args, **kwargs):
    """Run one item of the reproduction; on failure record the error and go on, so one
    failing baseline never loses the other results."""
    try:
        return fn(*args, **kwargs)
    except Exception as e:  # noqa: BLE001 - recorded per item in summary.json
        errors[name] = f"{type(e).__name__}: {e}"
        errors[name + "_trace"] = traceback.format_exc(limit=3)
        return None
