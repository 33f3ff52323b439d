"""`tune`: choose lambda and the free entries (H_j, L_j, F_j) by gradient against the plant's
cost under certified caps, and compare with the dense route.

Gradient route: the plant's default lambda and specification -> one design SDP -> a
certified refinement with lambda trainable (refine(lam=TrainLam(box), certification=...):
every accepted iterate carries its certificate, Lemma 3 holds for every lambda of the box).

Dense route: `n_dense` lambdas log-spaced over the same box, each designed (one SDP each,
on one compiled DesignProblem), the one with the lowest training cost refined (certified,
lambda fixed) with the same optimizer.

Both routes' designs are evaluated on the same held-out cases with ONE cost normalization
(the start design's training means), so their held-out costs compare like with like; the
SDP solves of each route are counted (design SDPs, and the certificates' analysis SDPs,
one per channel and solver attempt).
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._io import write_json, write_text
from ..core.costs import resolve_cost
from ..plants import AbstractPlant
from ..sim import SimConfig
from ..synthesis import AbstractSDPSolver, Auto, Design, design, design_sweep
from .api import refine
from .cases import train_and_heldout
from .config import AbstractCertification, Certified, Objective, Sampling, TrainLam, default_simulation
from .lam import check_box, default_box
from .law import law_kind, training_law
from .optimizer import Optimizer
from .result import ANALYSIS_LMI, DESIGN_LMI, RefineResult
from .simulated import batch_metrics, case_metrics

#: the quick mode's settings (`tsfm-jax tune --quick`: tests, CI): tiny steps, cases and
#: horizon resolution
QUICK = {"steps": 2, "cases": 2, "heldout_cases": 2, "n_dense": 3, "n_save": 41}


def _design_solves(d) -> int:
    out = getattr(getattr(d, "certificate", None), "solver", None)
    return max(1, len(getattr(out, "attempts", ()) or ())) if out is not None else 1


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """design: the tuned, certified Design (gradient route); gradient: its RefineResult;
    start: the design at the plant's default lambda; dense: one row per swept lambda
    ({lam, train_cost, gamma, verified} or {lam, error}); dense_refined: the refinement of
    the dense route's best point (None if no point designed); heldout: mean held-out cost
    (one normalization) of "start", "tuned", "dense_best", "dense_refined"; gamma: the
    certified gamma (analysis LMI (gains fixed)) of each of those; sdp_solves: per route;
    box: the lambda box; seconds: per route. The table and table.json say for each route
    whether every certified gamma is at or below the start's (`within_start`): the routes'
    costs compare fairly only where both are."""

    design: Design
    gradient: RefineResult
    start: Design
    dense: list
    dense_refined: RefineResult | None
    heldout: dict
    gamma: dict
    sdp_solves: dict
    box: tuple
    seconds: dict

    def within_start(self) -> dict[str, bool]:
        """{route key: every certified gamma at or below the start's (relative 1e-9)}: the
        gradient route keeps the caps (the start's gammas by default); the dense route's
        points have their own certificates and need not."""
        g0 = self.gamma.get("start", {})
        return {k: all(c in g0 and v <= g0[c] * (1 + 1e-9) for c, v in gs.items()) for k, gs in self.gamma.items()
                if gs}

    def to_dict(self) -> dict:
        return {"lam_start": float(self.start.lam), "lam_tuned": float(self.design.lam), "box": list(self.box),
                "within_start_gammas": self.within_start(),
                "heldout": dict(self.heldout), "gamma": {k: dict(v) for k, v in self.gamma.items()},
                "gamma_source": ANALYSIS_LMI, "start_design_lmi_gamma": dict(self.start.gamma),
                "start_design_lmi_gamma_source": DESIGN_LMI,
                "dense": list(self.dense), "sdp_solves": dict(self.sdp_solves), "seconds": dict(self.seconds),
                "verified": {"tuned": bool(self.design.verified),
                             "dense_refined": None if self.dense_refined is None
                             else bool(self.dense_refined.design.verified)},
                "lam_dense_best": None if self.dense_refined is None else float(self.dense_refined.design.lam),
                "rejected": dict(self.gradient.rejected), "notes": list(self.gradient.notes)}

    def table_md(self) -> str:
        """The comparison of the two routes as a Markdown table."""
        h, g, n = self.heldout, self.gamma, self.sdp_solves
        chans = list(g.get("tuned", {}))
        within = self.within_start()
        head = "| route | lambda | held-out cost | " + " | ".join(f"gamma[{c}] ({ANALYSIS_LMI})" for c in chans) \
            + " | every gamma <= start's | SDP solves |"
        lines = [head, "|" + "---|" * (5 + len(chans))]

        def row(name, lam, key, solves):
            gs = " | ".join(f"{g.get(key, {}).get(c, float('nan')):.4g}" for c in chans)
            ok = {True: "yes", False: "no"}.get(within.get(key), "n/a")
            lines.append(f"| {name} | {lam:.4g} | {h.get(key, float('nan')):.4g} | {gs} | {ok} | {solves} |")

        row("start (plant's default lambda, design SDP)", self.start.lam, "start", 1)
        row("gradient: certified refinement, lambda trained", self.design.lam, "tuned", n["tuned"])
        if self.dense_refined is not None:
            best = self.dense_refined.initial
            row(f"dense: best of {len(self.dense)} designs", best.lam, "dense_best", len(self.dense))
            row("dense: best point refined (certified)", best.lam, "dense_refined", n["dense"])
        return "\n".join(lines) + "\n"

    def write(self, out) -> dict:
        """tuned.json (the design file of the tuned design, RefineResult.to_json), table.json
        and table.md under the folder `out`; returns {name: path}."""
        from pathlib import Path

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        self.gradient.to_json(out / "tuned.json")
        write_json(out / "table.json", self.to_dict())
        write_text(out / "table.md", self.table_md())
        return {"design": str(out / "tuned.json"), "table": str(out / "table.json"), "table_md": str(out / "table.md")}


def tune(plant: AbstractPlant, *, optimizer: Optimizer = Optimizer.adam(), cases: Sampling = Sampling(),
         simulation: SimConfig | None = None, objective: Objective = Objective(),
         certification: AbstractCertification = Certified(), law=None, lam: TrainLam = TrainLam(),
         n_dense: int = 12, dense: bool = True, solver: AbstractSDPSolver = Auto(),
         progress: bool = False) -> TuneResult:
    """Gradient route vs dense route on `plant` (module docstring). The records are those of
    `refine` (and its defaults); both routes' refinements use them. law: refine's template
    (None: the plant's default kind); its gains are replaced by each design's. lam: the
    `TrainLam` of the gradient route, whose box (None: lam.default_box around the plant's
    default lambda) the dense route sweeps too. dense=False skips the dense route.
    ValueError (naming the argument) for a bad box or n_dense < 2, before any solve."""
    if not isinstance(plant, AbstractPlant):
        raise ValueError(f"plant: expected an AbstractPlant, got {type(plant).__name__}")
    if not isinstance(n_dense, int) or isinstance(n_dense, bool) or n_dense < 2:
        raise ValueError(f"n_dense: must be an integer >= 2, got {n_dense!r}")
    if not isinstance(lam, TrainLam):
        raise ValueError(f"lam: expected a TrainLam (tune trains lambda), got {type(lam).__name__}")
    lam0 = plant.default_lam()
    if lam0 is None:
        raise ValueError(f"plant: {type(plant).__name__}.default_lam() is None; tune starts from the plant's lambda")
    lam0 = float(lam0)
    model = plant.ts_model()
    A = np.asarray(model.A)
    box = default_box(A, lam0) if lam.box is None else check_box(lam.box, A, lam0)
    simulation = default_simulation(plant) if simulation is None else simulation
    spec = plant.design_spec()
    t0 = time.perf_counter()
    d0 = design(plant, lam0, spec, solver=solver)
    law = training_law(plant, d0, law)
    kw = dict(optimizer=optimizer, cases=cases, simulation=simulation, objective=objective,
              certification=certification, law=law, solver=solver, progress=progress)
    g = refine(plant, d0, lam=TrainLam(box=box), **kw)
    t1 = time.perf_counter()
    solves = {"tuned": _design_solves(d0) + int(g.sdp_solves or 0)}
    seconds = {"tuned": t1 - t0}

    # one evaluator for every design: the law's lambda is an argument, one normalization
    cost = resolve_cost(objective.cost, plant, law_kind(law))

    cm = case_metrics(law, cost, simulation, lam0)  # compiled once (simulated.batch_metrics), lambda an argument
    train, held, _ = train_and_heldout(plant, cases.train, cases.seed, cases.heldout, g.config.cases.heldout_seed)

    def metrics_of(d, cs):
        return batch_metrics(cm, jnp.asarray(d.K), jnp.asarray(d.S), cs, jnp.asarray(float(d.lam)))

    norm = cost.normalized(metrics_of(d0, train))

    def mean_cost(d, cs):
        mt = metrics_of(d, cs)
        return float(jnp.mean(jax.vmap(norm.from_metrics)(mt))) if bool(jnp.all(mt["ok"])) else float("inf")

    heldout = {"start": mean_cost(d0, held), "tuned": mean_cost(g.design, held)}
    gamma = {"start": dict(g.certificate.before.gamma) if g.certificate.before else {},
             "tuned": dict(g.design.gamma)}
    rows, dref = [], None
    if dense:
        t2 = time.perf_counter()
        lams = -np.geomspace(-box[1], -box[0], n_dense)[::-1]
        ds = design_sweep(plant, lams, spec=spec, solver=solver, progress=False)
        solves["dense"] = sum(_design_solves(d) if isinstance(d, Design) else 1 for d in ds)
        best, best_cost = None, float("inf")
        for lm, d in zip(lams, ds, strict=True):
            if not isinstance(d, Design):
                rows.append({"lam": float(lm), "error": str(getattr(d, "error", d))})
                continue
            c = mean_cost(d, train)
            rows.append({"lam": float(lm), "train_cost": c, "gamma": dict(d.gamma), "gamma_source": DESIGN_LMI,
                         "verified": bool(d.verified)})
            if d.verified and c < best_cost:
                best, best_cost = d, c
        if best is not None:
            dref = refine(plant, best, **kw)
            solves["dense"] += int(dref.sdp_solves or 0)
            heldout["dense_best"] = mean_cost(best, held)
            heldout["dense_refined"] = mean_cost(dref.design, held)
            gamma["dense_best"] = dict(dref.certificate.before.gamma) if dref.certificate.before else {}
            gamma["dense_refined"] = dict(dref.design.gamma)
        seconds["dense"] = time.perf_counter() - t2
    return TuneResult(design=g.design, gradient=g, start=d0, dense=rows, dense_refined=dref, heldout=heldout,
                      gamma=gamma, sdp_solves=solves, box=(float(box[0]), float(box[1])), seconds=seconds)


__all__ = ["QUICK", "TuneResult", "tune"]
