"""The two sliding-mode switches side by side, at the full `reproduce` settings: eq. (24)'s
per-rule switch (the default since issue 9) and the blended switch, against the ref. [30]
reconstruction, on the runs the README's claims rest on (Example 1 regulation from X(0),
Example 2 bump at lambda = -30 and -5). Prints a table and writes
results/switch_forms.json.

    python experiments/switch_forms.py [--out results/switch_forms.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import tsfm_jax  # noqa: E402,F401  (float64)
from tsfm_jax._io import write_json  # noqa: E402
from tsfm_jax.baselines import IntegralAdaptiveSMC, hinf_pdc  # noqa: E402
from tsfm_jax.control import SlidingMode, form_named  # noqa: E402
from tsfm_jax.design import Specification, design  # noqa: E402
from tsfm_jax.plants import HalfCar, MassSpring  # noqa: E402
from tsfm_jax.reproduce import example1, example2  # noqa: E402
from tsfm_jax.sim import make_config, metrics, simulate  # noqa: E402

KEYS = ("control_energy", "u_peak", "chattering", "rms_heave", "rms_pitch", "max_force_ratio", "final_error")


def scalar_metrics(res, plant) -> dict:
    out = {k: float(v) for k, v in metrics(res, plant).items() if np.ndim(v) == 0}
    out["status"] = res.status_names()
    return out


def run_sim(plant, law, *, t1, n_save):
    """As `tsfm-jax reproduce` simulates (Tsit5, PID steps, max_steps 200000)."""
    return simulate(plant, law, make_config(t1, n_save=n_save, max_steps=200_000))


def runs(plant, d, h, lam, **sim):
    out = {}
    for form in ("rule", "blended"):
        out[form] = scalar_metrics(run_sim(plant, SlidingMode.from_design(d, form=form_named(form)), **sim), plant)
    law30 = IntegralAdaptiveSMC(K=jnp.asarray(h.K), lam=jnp.asarray(lam))
    out["[30] (reconstruction)"] = scalar_metrics(run_sim(plant, law30, **sim), plant)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/switch_forms.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = {}
    p1 = MassSpring()
    d1 = design(p1, -10.0, Specification(objective=("z",), bounds={"effort": example1.EFFORT_BOUND}, lmi_surfaces=False))
    h1 = hinf_pdc(p1.ts_model(), "z", bounds={"effort": example1.EFFORT_BOUND},
                  pole_radius=example1.REF30_POLE_RADIUS)
    res["example1_regulation"] = runs(p1, d1, h1, -10.0, t1=20.0, n_save=2001)
    p2 = HalfCar()
    h2 = hinf_pdc(p2.ts_model(), "ride", bounds={"constraint": example2.REF30_CONSTRAINT_HINF},
                  pole_radius=example2.REF30_POLE_RADIUS)
    for lam in (-30.0, -5.0):
        d2 = design(p2, lam, dataclasses.replace(p2.design_spec(), lmi_surfaces=False))
        res[f"example2_bump_lam{lam:g}"] = runs(p2, d2, h2, lam, t1=example2.T1, n_save=example2.N_SAVE[False])
        res[f"example2_bump_lam{lam:g}"]["verified"] = d2.verified
    res["seconds"] = time.perf_counter() - t0
    for k, v in res.items():
        if isinstance(v, dict):
            print(k)
            for name, m in v.items():
                if isinstance(m, dict):
                    print(f"  {name:24s}", "  ".join(f"{c} {m[c]:.4g}" for c in KEYS if c in m), m.get("status"))
    write_json(args.out, res)


if __name__ == "__main__":
    main()
