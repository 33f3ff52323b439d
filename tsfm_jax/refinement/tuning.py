"""`tune`: choose lambda and the free entries (H_j, L_j, F_j) by gradient against the plant's
cost under certified caps, and compare with the dense route.

Gradient route: the plant's default lambda and specification -> one design SDP -> a
certified refinement with lambda trainable (refine(lam=TrainLam(box), certification=...):
every accepted iterate carries its certificate, Lemma 3 holds for every lambda of the box).

Dense route: `n_dense` lambdas log-spaced over the same box, each designed (one SDP each,
on one compiled DesignProblem) and its gains certified by the analysis LMI (gains fixed:
the start's kind of gamma, recertify.certify_fixed), the one with the lowest training cost
refined (certified, lambda fixed) with the same optimizer. Its best point within the
start's gammas (every analysis gamma at or below the start's; the start itself a
candidate) is `dense_feasible`.

Multi-start: where the dense route ran and its feasible point is not the start, a second
certified refinement, lambda trained, starts from that design with the caps of the first
run (the start design's certified gammas by default, not the feasible design's own). The
tuned result is the better of the two runs by training cost (never the held-out cases).

Every design is evaluated on the same training and held-out cases with ONE cost
normalization (the start design's training means), so the costs compare like with like;
the SDP solves of each route are counted (design SDPs, and the certificates' analysis
SDPs, one per channel and solver attempt); the tuned route's count includes the sweep
that chose its second start.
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
from ..synthesis import AbstractSDPSolver, Auto, Design, DesignError, design, design_sweep
from .api import refine, sdp_solves
from .cases import train_and_heldout
from .config import AbstractCertification, Certified, Objective, Sampling, TrainLam, default_simulation
from .lam import check_box, default_box
from .law import law_kind, training_law
from .optimizer import Optimizer
from .recertify import certify_fixed
from .result import ANALYSIS_LMI, DESIGN_LMI, RefineResult
from .simulated import batch_metrics, case_metrics

#: the quick mode's settings (`tsfm-jax tune --quick`: tests, CI): tiny steps, cases and
#: horizon resolution
QUICK = {"steps": 2, "cases": 2, "heldout_cases": 2, "n_dense": 3, "n_save": 41}
_REL = 1e-9  # within the start's gammas: relative tolerance


def _design_solves(d) -> int:
    out = getattr(getattr(d, "certificate", None), "solver", None)
    return max(1, len(getattr(out, "attempts", ()) or ())) if out is not None else 1


#: table rows: (label, key of heldout / gamma / train)
_ROWS = (("start (plant's default lambda, design SDP)", "start"),
         ("gradient: certified refinement, lambda trained", "tuned"),
         ("gradient run from the start", "gradient_from_start"),
         ("gradient run from the dense feasible point (caps: the start's)", "gradient_from_feasible"),
         ("dense: best of {n} designs", "dense_best"),
         ("dense: best within the start's gammas", "dense_feasible"),
         ("dense: best point refined (certified)", "dense_refined"))


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """design: the tuned, certified Design (gradient route: the better of its runs by
    training cost); gradient: its RefineResult; start: the design at the plant's default
    lambda; dense: one row per swept lambda ({lam, train_cost, gamma (design LMI), verified,
    gamma_analysis (analysis LMI, gains fixed: the start's kind), within_start, sdp_solves}
    or {lam, error}); dense_refined: the refinement of the dense route's best point (None if
    no point designed); heldout: mean held-out cost (one normalization) of "start", "tuned",
    "gradient_from_start", "gradient_from_feasible", "dense_best", "dense_feasible",
    "dense_refined"; gamma: the certified gamma (analysis LMI (gains fixed)) of each of
    those; sdp_solves, seconds: per route and run; box: the lambda box. runs: the gradient
    runs by start ("from_start", and "from_feasible" where the dense route's best feasible
    point is not the start); won: which of them `design` is; train: the mean training cost
    (the same normalization) of each key; dense_feasible: the dense route's best point by
    training cost among those certified within the start's gammas (the start itself
    included: {lam, train_cost, heldout, gamma, from: "start" or "sweep"}), None without the
    dense route; notes: why a second start did not run, where it was refused. The table and table.json say for each route whether every certified gamma
    is at or below the start's (`within_start`): the routes' costs compare fairly only where
    both are."""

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
    runs: dict = dataclasses.field(default_factory=dict)
    won: str = "from_start"
    train: dict = dataclasses.field(default_factory=dict)
    dense_feasible: dict | None = None
    notes: tuple = ()

    def within_start(self) -> dict[str, bool]:
        """{route key: every certified gamma of the start's channels certified at or below the
        start's (relative 1e-9)}: the gradient runs keep the caps (the start's gammas by
        default); the dense route's points have their own certificates and need not."""
        g0 = self.gamma.get("start", {})
        return {k: within(gs, g0) for k, gs in self.gamma.items() if gs}

    def to_dict(self) -> dict:
        runs = {k: {"lam_start": float(r.initial.lam), "lam": float(r.design.lam),
                    "train_cost": self.train.get(f"gradient_{k}"), "heldout": self.heldout.get(f"gradient_{k}"),
                    "gamma": dict(self.gamma.get(f"gradient_{k}", {})), "verified": bool(r.design.verified),
                    "caps": None if r.certified is None else dict(r.certified.caps),
                    "sdp_solves": self.sdp_solves.get(f"gradient_{k}"), "seconds": self.seconds.get(f"gradient_{k}"),
                    "rejected": dict(r.rejected), "notes": list(r.notes)} for k, r in self.runs.items()}
        return {"lam_start": float(self.start.lam), "lam_tuned": float(self.design.lam), "box": list(self.box),
                "won": self.won, "selected_by": "training cost", "gradient_runs": runs,
                "within_start_gammas": self.within_start(), "train": dict(self.train),
                "heldout": dict(self.heldout), "gamma": {k: dict(v) for k, v in self.gamma.items()},
                "gamma_source": ANALYSIS_LMI, "start_design_lmi_gamma": dict(self.start.gamma),
                "start_design_lmi_gamma_source": DESIGN_LMI,
                "dense": list(self.dense), "dense_feasible": None if self.dense_feasible is None
                else dict(self.dense_feasible), "sdp_solves": dict(self.sdp_solves), "seconds": dict(self.seconds),
                "verified": {"tuned": bool(self.design.verified),
                             "dense_refined": None if self.dense_refined is None
                             else bool(self.dense_refined.design.verified)},
                "lam_dense_best": None if self.dense_refined is None else float(self.dense_refined.design.lam),
                "rejected": dict(self.gradient.rejected), "notes": list(self.gradient.notes),
                "tune_notes": list(self.notes)}

    def lams(self) -> dict[str, float]:
        """{row key: lambda} of the table's rows."""
        out = {"start": float(self.start.lam), "tuned": float(self.design.lam)}
        out.update({f"gradient_{k}": float(r.design.lam) for k, r in self.runs.items()})
        if self.dense_refined is not None:
            out["dense_best"] = out["dense_refined"] = float(self.dense_refined.initial.lam)
        if self.dense_feasible is not None:
            out["dense_feasible"] = float(self.dense_feasible["lam"])
        return out

    def _solves(self, key: str):
        n = self.sdp_solves
        return {"start": 1, "tuned": n.get("tuned"), "dense_best": n.get("dense_sweep", len(self.dense)),
                "dense_feasible": n.get("dense_sweep", len(self.dense)), "dense_refined": n.get("dense")}.get(
            key, n.get(key))

    def table_md(self) -> str:
        """The comparison of the routes as a Markdown table (the tuned row says which run won)."""
        h, g, tr = self.heldout, self.gamma, self.train
        chans = list(g.get("tuned", {}))
        ok_of = self.within_start()
        lams = self.lams()
        head = "| route | lambda | training cost | held-out cost | " + " | ".join(
            f"gamma[{c}] ({ANALYSIS_LMI})" for c in chans) + " | every gamma <= start's | SDP solves |"
        lines = [head, "|" + "---|" * (6 + len(chans))]
        nan = float("nan")
        for label, key in _ROWS:
            if key not in lams or (key.startswith("gradient_") and len(self.runs) < 2):
                continue
            label = label.format(n=len(self.dense))
            if key == "tuned" and len(self.runs) > 1:
                label += f" (the better by training cost: {self.won.replace('_', ' ')})"
            gs = " | ".join(f"{g.get(key, {}).get(c, nan):.4g}" for c in chans)
            ok = {True: "yes", False: "no"}.get(ok_of.get(key), "n/a")
            lines.append(f"| {label} | {lams[key]:.4g} | {tr.get(key, nan):.4g} | {h.get(key, nan):.4g} | {gs} | "
                         f"{ok} | {self._solves(key)} |")
        return "\n".join(lines) + "\n"

    def write(self, out) -> dict:
        """tuned.json (the design file of the tuned design, RefineResult.to_dict, with
        refine.tune: which gradient run it is, the runs' training and held-out costs), table.json
        and table.md under the folder `out`; returns {name: path}."""
        from pathlib import Path

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        d = self.gradient.to_dict()
        if self.runs:  # which gradient run the design is, and why
            d.setdefault("refine", {})["tune"] = {
                "won": self.won, "selected_by": "training cost",
                "train": {k: self.train.get(f"gradient_{k}") for k in self.runs},
                "heldout": {k: self.heldout.get(f"gradient_{k}") for k in self.runs},
                "lam_start": {k: float(r.initial.lam) for k, r in self.runs.items()}}
        write_json(out / "tuned.json", d)
        write_json(out / "table.json", self.to_dict())
        write_text(out / "table.md", self.table_md())
        return {"design": str(out / "tuned.json"), "table": str(out / "table.json"), "table_md": str(out / "table.md")}


def _analysis(model, d: Design, solver) -> tuple[dict | None, int, str | None]:
    """(gammas, SDP solves, error) of the analysis LMI (gains fixed) on design `d`'s gains:
    the start's kind of gamma (recertify.certify_fixed, every ordered pair, one common X)."""
    try:
        cert = certify_fixed(model, np.asarray(d.K), d, solver=solver)
    except DesignError as e:
        return None, len(d.gamma) or 1, str(e)
    return {c: float(v) for c, v in cert.gamma.items()}, sdp_solves(cert), None


def within(gamma: dict | None, start: dict) -> bool:
    """Every analysis gamma of the start's channels certified, at or below the start's
    (relative 1e-9)."""
    return bool(gamma) and bool(start) and all(c in gamma and gamma[c] <= g * (1 + _REL) for c, g in start.items())


def _second_caps(certification: AbstractCertification, g: RefineResult) -> AbstractCertification:
    """The certification of the run from the dense route's feasible point: the same record,
    its caps fixed at those the run from the start resolved (the start design's certified
    gammas by default), not the feasible design's own."""
    if not isinstance(certification, Certified) or g.certified is None:
        return certification
    return dataclasses.replace(certification, caps=dict(g.certified.caps))


def tune(plant: AbstractPlant, *, optimizer: Optimizer = Optimizer.adam(), cases: Sampling = Sampling(),
         simulation: SimConfig | None = None, objective: Objective = Objective(),
         certification: AbstractCertification = Certified(), law=None, lam: TrainLam = TrainLam(),
         n_dense: int = 12, dense: bool = True, multistart: bool = True, solver: AbstractSDPSolver = Auto(),
         progress: bool = False) -> TuneResult:
    """Gradient route vs dense route on `plant` (module docstring). The records are those of
    `refine` (and its defaults); both routes' refinements use them. law: refine's template
    (None: the plant's default kind); its gains are replaced by each design's. lam: the
    `TrainLam` of the gradient route, whose box (None: lam.default_box around the plant's
    default lambda) the dense route sweeps too. dense=False skips the dense route.
    multistart=False skips the gradient run from the dense route's feasible point.
    ValueError (naming the argument) for a bad box or n_dense < 2, before any solve."""
    if not isinstance(plant, AbstractPlant):
        raise ValueError(f"plant: expected an AbstractPlant, got {type(plant).__name__}")
    if not isinstance(n_dense, int) or isinstance(n_dense, bool) or n_dense < 2:
        raise ValueError(f"n_dense: must be an integer >= 2, got {n_dense!r}")
    if not isinstance(lam, TrainLam):
        raise ValueError(f"lam: expected a TrainLam (tune trains lambda), got {type(lam).__name__}")
    if not isinstance(multistart, bool):
        raise ValueError(f"multistart: must be True or False, got {multistart!r}")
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
    kw = dict(optimizer=optimizer, cases=cases, simulation=simulation, objective=objective, law=law, solver=solver,
              progress=progress)
    g = refine(plant, d0, lam=TrainLam(box=box), certification=certification, **kw)
    solves = {"gradient_from_start": _design_solves(d0) + int(g.sdp_solves or 0)}
    seconds = {"gradient_from_start": time.perf_counter() - t0}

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

    g0 = dict(g.certificate.before.gamma) if g.certificate.before else {}
    train_cost = {"start": mean_cost(d0, train), "gradient_from_start": mean_cost(g.design, train)}
    heldout = {"start": mean_cost(d0, held), "gradient_from_start": mean_cost(g.design, held)}
    gamma = {"start": g0, "gradient_from_start": dict(g.design.gamma)}
    runs, notes = {"from_start": g}, []
    rows, dref, feasible = [], None, None
    if dense:
        t2 = time.perf_counter()
        lams = -np.geomspace(-box[1], -box[0], n_dense)[::-1]
        ds = design_sweep(plant, lams, spec=spec, solver=solver, progress=False)
        sweep_solves = 0
        best, best_cost = None, float("inf")
        feasible = {"lam": lam0, "train_cost": train_cost["start"], "from": "start", "gamma": g0}
        feasible_design = d0
        for lm, d in zip(lams, ds, strict=True):
            if not isinstance(d, Design):
                sweep_solves += 1
                rows.append({"lam": float(lm), "error": str(getattr(d, "error", d)), "sdp_solves": 1})
                continue
            c = mean_cost(d, train)
            ga, n_an, err = _analysis(model, d, solver)
            n = _design_solves(d) + n_an
            sweep_solves += n
            ok = within(ga, g0)
            rows.append({"lam": float(lm), "train_cost": c, "gamma": dict(d.gamma), "gamma_source": DESIGN_LMI,
                         "verified": bool(d.verified), "gamma_analysis": ga, "gamma_analysis_source": ANALYSIS_LMI,
                         **({"analysis_error": err} if err else {}), "within_start": ok, "sdp_solves": n})
            if d.verified and c < best_cost:
                best, best_cost = d, c
            if d.verified and ok and c < feasible["train_cost"]:
                feasible, feasible_design = {"lam": float(lm), "train_cost": c, "from": "sweep", "gamma": ga}, d
        solves["dense_sweep"] = sweep_solves
        seconds["dense_sweep"] = time.perf_counter() - t2
        heldout["dense_feasible"] = feasible["heldout"] = mean_cost(feasible_design, held)
        gamma["dense_feasible"] = feasible["gamma"]
        train_cost["dense_feasible"] = feasible["train_cost"]
        solves["dense"] = sweep_solves
        if best is not None:
            t3 = time.perf_counter()
            dref = refine(plant, best, certification=certification, **kw)
            solves["dense"] += int(dref.sdp_solves or 0)
            seconds["dense"] = seconds["dense_sweep"] + time.perf_counter() - t3
            train_cost["dense_best"] = best_cost
            heldout["dense_best"] = mean_cost(best, held)
            heldout["dense_refined"] = mean_cost(dref.design, held)
            train_cost["dense_refined"] = mean_cost(dref.design, train)
            gamma["dense_best"] = dict(dref.certificate.before.gamma) if dref.certificate.before else {}
            gamma["dense_refined"] = dict(dref.design.gamma)
        else:
            seconds["dense"] = seconds["dense_sweep"]
        g2 = None
        if multistart and feasible_design is not d0:
            t4 = time.perf_counter()
            try:
                g2 = refine(plant, feasible_design, lam=TrainLam(box=box),
                            certification=_second_caps(certification, g), **kw)
            except ValueError as e:  # e.g. its N_j singular: lambda cannot be trained from it
                notes.append(f"no second start from lambda {feasible['lam']:.6g}: {e}")
        if g2 is not None:
            runs["from_feasible"] = g2
            solves["gradient_from_feasible"] = int(g2.sdp_solves or 0)
            seconds["gradient_from_feasible"] = time.perf_counter() - t4
            train_cost["gradient_from_feasible"] = mean_cost(g2.design, train)
            heldout["gradient_from_feasible"] = mean_cost(g2.design, held)
            gamma["gradient_from_feasible"] = dict(g2.design.gamma)
    won = pick_run(runs, train_cost)
    g_won = runs[won]
    key = f"gradient_{won}"
    train_cost["tuned"], heldout["tuned"], gamma["tuned"] = train_cost[key], heldout[key], gamma[key]
    # the tuned route's cost: the run from the start, and where a second start ran, the sweep that chose it
    solves["tuned"] = solves["gradient_from_start"] + (
        solves["dense_sweep"] + solves["gradient_from_feasible"] if "from_feasible" in runs else 0)
    seconds["tuned"] = seconds["gradient_from_start"] + (
        seconds["dense_sweep"] + seconds["gradient_from_feasible"] if "from_feasible" in runs else 0)
    return TuneResult(design=g_won.design, gradient=g_won, start=d0, dense=rows, dense_refined=dref, heldout=heldout,
                      gamma=gamma, sdp_solves=solves, box=(float(box[0]), float(box[1])), seconds=seconds,
                      runs=runs, won=won, train=train_cost, dense_feasible=feasible, notes=tuple(notes))


def pick_run(runs: dict, train_cost: dict) -> str:
    """The gradient run the tuned result is: the verified one with the lowest training cost
    (one normalization; never the held-out cases); ties and no verified run: "from_start"."""
    ok = [k for k, r in runs.items() if bool(r.design.verified) and np.isfinite(train_cost[f"gradient_{k}"])]
    return min(ok, key=lambda k: (train_cost[f"gradient_{k}"], k != "from_start")) if ok else "from_start"


__all__ = ["QUICK", "TuneResult", "pick_run", "tune", "within"]
