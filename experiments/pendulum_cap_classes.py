"""The pendulum's held-out cost against the cap on its certified angle bound, for each class
of the certificate the certified refinement carries (docs/METHOD.md section 13).

From the LMI design at lambda = -4 (the plant's design_spec: objective angle, effort bounded
by 1), certified refinement with the angle capped at c times the start's certified gamma in
the default class (every ordered pair, one common X: the caps' units) and the effort at its
bound, for each factor c and each carried class: the default (`Certified()`) and `Tanaka()`
with a common X (`Certified(relaxation=Tanaka())`), which proves a smaller gamma at the
same start gains and so starts below its caps. Same optimizer and seeds for every run.

A third curve is a reference that certifies nothing: the same caps imposed on the true worst
squared H2 norm of each channel over a blended membership grid (vertices, midpoints and 32
Dirichlet points; Lyapunov solves at every candidate, a log barrier and the same line search),
so it shows what the cost would be if a certificate were exact on that grid.

    python experiments/pendulum_cap_classes.py --out results/pendulum_cap_classes \
        [--factors 1,1.5,3,10] [--steps 20] [--cases 8] [--heldout 32] [--update]

Writes --out/summary.json and --out/cap_classes.png.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import sys  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import tsfm_jax  # noqa: E402,F401  (float64)
from tsfm_jax._io import write_json  # noqa: E402
from tsfm_jax.core.relaxation import Tanaka  # noqa: E402
from tsfm_jax.plants import InvertedPendulum  # noqa: E402
from tsfm_jax.refinement import Certified, Optimizer, Sampling, StepControl, adam_loop, refine  # noqa: E402
from tsfm_jax.refinement.guards import h2_squared_jax  # noqa: E402
from tsfm_jax.refinement.recertify import certify_fixed  # noqa: E402
from tsfm_jax.synthesis import Auto, design  # noqa: E402

TRUTH = {"reference": "truth"}
CLASSES = {"Tanaka(), common X": {"relaxation": Tanaka()}, "default (every pair, common X)": {},
           "truth-capped reference (certifies nothing)": TRUTH}


def one(plant, d, s, caps, cls) -> dict:
    t0 = time.perf_counter()
    r = refine(plant, d, optimizer=Optimizer.adam(steps=s["steps"]),
               cases=Sampling(train=s["cases"], heldout=s["heldout"]),
               certification=Certified(caps=caps, **cls), progress=False)
    c = r.certified
    accepted = [g for g in c.gamma["angle"] if g == g]
    return {"seconds": time.perf_counter() - t0, "heldout_before": r.heldout.before.cost,
            "heldout_after": r.heldout.after.cost, "heldout_change": r.heldout.change,
            "caps": dict(c.caps), "class": [c.relaxation, c.lyapunov],
            "carried_gamma_angle_first": accepted[0] if accepted else None,
            "carried_gamma_angle_last": accepted[-1] if accepted else None,
            "gamma_after": dict(r.certificate.after.gamma), "gamma_after_source": r.design.spec.extra.get("gamma_source"),
            "certificate_source": c.source, "carried_check": c.final, "verified_after": bool(r.design.verified),
            "reasons_after": list(r.design.reasons), "rejected": dict(r.rejected), "notes": list(r.notes)}


class TruthCap(StepControl):
    """The line search inside {true worst squared H2 over the blended grid < cap} per channel
    (Lyapunov solves at every candidate: a reference that certifies nothing)."""

    fn: object
    caps: object
    line_search = True

    def feasible(self, theta):
        return jnp.all(self.fn(theta) < self.caps)


def blended_h2(model, param, channels, n_random: int):
    """theta -> the true worst squared H2 "c" of each channel over the blended membership grid
    (the rules' vertices, pairwise midpoints and n_random Dirichlet points; the PDC loop
    A(h) + B1(h) K(h), B2(h), C(h) + D(h) K(h))."""
    import _reference as ref

    H = jnp.asarray(ref.blend_grid(model.r, n_random, seed=7))
    A, B1 = jnp.asarray(model.A), jnp.asarray(model.B1)
    chans = [tuple(jnp.asarray(x) for x in model.channel(c)) for c in channels]

    def fn(theta):
        K = param.gains(theta)

        def at(h):
            bl = lambda M: jnp.einsum("r,r...->...", h, M)  # noqa: E731
            Kh = bl(K)
            Acl = bl(A) + bl(B1) @ Kh
            return jnp.stack([h2_squared_jax(Acl, bl(B2), bl(C) + bl(D) @ Kh) for B2, C, D in chans])

        return jnp.max(jax.vmap(at)(H), axis=0)

    return fn


def truth_capped(plant, d, s, caps: dict, mu: float = 1e-5, n_random: int = 32) -> dict:
    """The reference curve: the uncapped objective plus mu * sum_c -log(1 - g_c / cap_c), g_c
    the true worst squared H2 of channel c over the blended grid, with the line search
    keeping g_c < cap_c at every accepted step. No certificate: the returned gains are then
    certified (or not) by the analysis SDP like any refined gains."""
    from tsfm_jax.refinement import Objective, Uncapped
    from tsfm_jax.refinement.api import _problem, _setup

    t0 = time.perf_counter()
    st = _setup(plant, d, Optimizer.adam(steps=s["steps"]), Sampling(train=s["cases"], heldout=s["heldout"]), None,
                Objective(), Uncapped(), None, None, Auto())
    pr = _problem(st, [])
    names = tuple(caps)
    fn = blended_h2(plant.ts_model(), pr.param, names, n_random)
    capv = jnp.asarray([caps[c] for c in names])

    def loss(theta, key):
        J, aux = pr.loss(theta, key)
        g = fn(theta)
        B = -jnp.sum(jnp.log1p(-g / capv))
        ok = jnp.all(g < capv) & jnp.isfinite(B)
        return J + mu * B, {**aux, "objective": J, "feasible": aux["feasible"] & ok, "feasible_cert": ok,
                            "truth": jax.lax.stop_gradient(g)}

    res = adam_loop(loss, pr.param.init(), st.optimizer, seed=st.cases.seed, progress=False,
                    control=TruthCap(fn, capv, record=("truth",), rank="objective"))
    th = res.best_theta
    A, B1 = st.model.A, st.model.B1
    K1, S1 = pr.param.gains(th), pr.param.surfaces(th, A, B1)
    costs = {}
    for tag, (K, S) in (("before", (pr.K0, pr.S0)), ("after", (K1, S1))):
        mt = pr.batch_metrics(K, S, st.held)
        costs[tag] = float(jnp.mean(jax.vmap(pr.cost.from_metrics)(mt)))
    g0 = np.asarray(fn(pr.param.init()))
    g1 = np.asarray(fn(th))
    dense = blended_h2(plant.ts_model(), pr.param, names, 512)(th)
    rec = np.asarray(res.recorded)
    return {"seconds": time.perf_counter() - t0, "heldout_before": costs["before"], "heldout_after": costs["after"],
            "heldout_change": costs["after"] / costs["before"] - 1, "caps": dict(caps),
            "truth_start": dict(zip(names, (float(v) for v in g0), strict=True)),
            "truth_after": dict(zip(names, (float(v) for v in g1), strict=True)),
            "truth_after_dense_grid": dict(zip(names, (float(v) for v in np.asarray(dense)), strict=True)),
            "truth_max_over_caps_accepted": float(np.nanmax(rec[res.accepted] / np.asarray(capv))),
            "rejected": dict(res.rejected()), "certifies": "nothing (a reference: caps on true norms)"}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/pendulum_cap_classes")
    ap.add_argument("--factors", default="1,1.5,3,10")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--heldout", type=int, default=32)
    ap.add_argument("--update", action="store_true",
                    help="replace only these factors' rows in --out/summary.json (same settings), keep the others")
    args = ap.parse_args(argv)
    factors = [float(f) for f in args.factors.split(",")]
    if any(not f >= 1.0 for f in factors):
        ap.error(f"--factors: every factor must be >= 1, got {factors}")
    out = Path(args.out)
    s = {"steps": args.steps, "cases": args.cases, "heldout": args.heldout}
    plant = InvertedPendulum()
    d = design(plant, plant.default_lam(), plant.design_spec())
    effort_bound = float(plant.design_spec().bounds["effort"])
    model = plant.ts_model()
    g0 = float(certify_fixed(model, d.K, d).gamma["angle"])
    g_tanaka = float(certify_fixed(model, d.K, d, relaxation=Tanaka()).gamma["angle"])
    rows, kept = [], []
    if args.update:  # keep the other factors' rows of an earlier run with the same settings
        prev = json.loads((out / "summary.json").read_text())
        if prev["settings"] != s:
            ap.error(f"--update: {out / 'summary.json'} has settings {prev['settings']}, this run {s}")
        kept = [r for r in prev["runs"] if r["factor"] not in factors]

    def merged(rows):
        return sorted(kept + rows, key=lambda r: (r["factor"], list(CLASSES).index(r["curve"])))

    def save(rows):  # after every row: an interrupted run keeps what it has computed
        write_json(out / "summary.json", {"settings": s, "start_gamma_angle": {"default": g0, "tanaka": g_tanaka},
                                          "runs": merged(rows)})

    for f in factors:
        caps = {"angle": f * g0, "effort": effort_bound}
        for name, cls in CLASSES.items():
            if cls is TRUTH:
                row = {"factor": f, "curve": name, **truth_capped(plant, d, s, caps)}
                rows.append(row)
                print(f"c {f:g} {name}: held-out {row['heldout_before']:.4g} -> {row['heldout_after']:.4g} "
                      f"({100 * row['heldout_change']:+.2f}%), true angle after {row['truth_after']['angle']:.5g} "
                      f"(dense grid {row['truth_after_dense_grid']['angle']:.5g}), {row['seconds']:.0f} s", flush=True)
                save(rows)
                continue
            row = {"factor": f, "curve": name, **one(plant, d, s, caps, cls)}
            rows.append(row)
            print(f"c {f:g} {name}: held-out {row['heldout_before']:.4g} -> {row['heldout_after']:.4g} "
                  f"({100 * row['heldout_change']:+.2f}%), angle after {row['gamma_after']['angle']:.5g} "
                  f"(cap {f * g0:.5g}), verified {row['verified_after']}, {row['seconds']:.0f} s", flush=True)
            save(rows)
    rows = merged(rows)
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for name in CLASSES:
        pts = [(r["factor"], 100 * r["heldout_change"]) for r in rows if r["curve"] == name]
        ax.semilogx(*zip(*pts, strict=True), "o-" if CLASSES[name] is not TRUTH else "s--",
                    label=name if CLASSES[name] is TRUTH else f"carried: {name}")
    ax.set_xlabel("angle cap / start's certified gamma_angle (every pair, common X)")
    ax.set_ylabel("held-out cost change (%)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "cap_classes.png", dpi=120)
    return {"runs": rows}


if __name__ == "__main__":
    main()
