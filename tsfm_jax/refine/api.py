"""`refine`: gradient refinement of the free eigenstructure entries of an LMI design
(Algorithm 1's free (H_j, L_j, F_j), eqs. (49)-(50)) on a simulated cost, followed by
new surfaces S_j (eqs. (56)-(59)), a new certificate (analysis LMI with K fixed) and a
before/after comparison on held-out load cases drawn with a different seed.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._io import write_json
from ..control import SLIDING_LAW_KINDS, BoundaryLayer, LemmaOneGain, form_named, make_law
from ..core.costs import resolve_cost
from ..design import (
    AbstractSDPSolver,
    Auto,
    Certificate,
    Design,
    DesignError,
    Gains,
    as_solver,
    as_system,
    compute_scaling,
)
from ..plants import AbstractPlant
from ..sim import make_config, rollout
from .cases import HELDOUT_SEED_OFFSET, Cases, train_and_heldout
from .config import Adam, Guards, Law, Objective, Sampling, Simulation, resolve
from .loop import adam_loop
from .objective import make_objective
from .params import FreeEntries, Parametrization
from .recertify import certify_fixed, design_bounds, refined_design

LAWS = SLIDING_LAW_KINDS
__all__ = ["HELDOUT_SEED_OFFSET", "LAWS", "RefineResult", "make_law_fn", "refine", "summarize"]


@dataclasses.dataclass(frozen=True)
class RefineResult:
    """design: the refined, re-certified Design; initial: the LMI design it started from.
    history "steps": training objective per step (NaN where a step was rejected).
    heldout / train: {"before", "after"} summaries (mean cost, mean and max metrics).
    certificate: {"before", "after"} analysis-LMI gamma and verified for the fixed gains."""

    design: Design
    initial: Design
    history: np.ndarray
    accepted: np.ndarray
    heldout: dict
    train: dict
    certificate: dict
    config: dict
    seconds: dict
    theta: FreeEntries

    def to_dict(self) -> dict:
        """A design file (Design.to_dict keys) plus heldout, history and refine."""
        d = self.design.to_dict()
        d["heldout"] = self.heldout
        d["history"] = np.asarray(self.history, float)
        d["refine"] = {"train": self.train, "certificate": self.certificate, "config": self.config,
                       "accepted": [bool(a) for a in self.accepted], "seconds": self.seconds}
        return d

    def to_json(self, path) -> None:
        write_json(path, self.to_dict())


def _scaling(design: Design, model):
    if design.spec.scaling is not None:
        return tuple(np.asarray(v, float) for v in design.spec.scaling)
    s = compute_scaling(as_system(model), "auto")
    return s.t, s.tu


def make_law_fn(plant: AbstractPlant, lam: float, law: str, eps: float, margin: float,
                form: str = "rule"):
    """(K, S) -> law, traceable (`control.make_law` on the gains as JAX arrays): switch
    `BoundaryLayer(eps)`, gain `LemmaOneGain(margin)`, form by name ("rule" = eq. (24)) for
    "smc"; a tracking law takes the plant's generator."""
    if law not in LAWS:
        raise ValueError(f"law: expected one of {LAWS}, got {law!r}")
    lam = jnp.asarray(lam)
    if law == "tracking" and plant.tracking_generator() is None:
        raise ValueError(f"law: 'tracking' needs a reference; {type(plant).__name__}.tracking_generator() "
                         f"returns None")
    parts = {"switch": BoundaryLayer(eps), "gain": LemmaOneGain(margin=margin)}
    if law == "smc":
        parts["form"] = form_named(form)
    return lambda K, S: make_law(law, {"K": K, "S": S, "lam": lam}, **parts)


def summarize(mt: dict, costs, names) -> dict:
    """Means (and maxima) over a batch of per-case metrics and costs."""
    out = {"cost": float(jnp.mean(costs)), "cost_max": float(jnp.max(costs)),
           "n_ok": int(jnp.sum(mt["ok"])), "n": int(costs.shape[0])}
    for k in names:
        out[k] = float(jnp.mean(mt[k]))
        out[k + "_max"] = float(jnp.max(mt[k]))
    return out


def refine(plant: AbstractPlant, design: Design, optimiser: Adam | None = None, *,
           sampling: Sampling | None = None, objective: Objective | None = None, guards: Guards | None = None,
           simulation: Simulation | None = None, law: Law | str | None = None, certify: bool = True,
           solver: AbstractSDPSolver = Auto(), progress: bool = True, callback=None, **legacy) -> RefineResult:
    """Refine `design` (structured, with M, N, H, L, F) on `plant`'s simulated cost.

    Configured like optimistix's `minimise(fn, solver, y0, ...)`: the optimiser is an object
    (`Adam`: steps, lr, schedule, warmup, checkpoint / resume), and a few typed records say
    the rest (config.py): `sampling` (training / held-out load cases and seeds),
    `objective` (per-case cost, aggregate mean / cvar / max, minibatch, H2 weight),
    `guards` (cond(G_j), pair stability margin, bound penalty weight), `simulation`
    (horizon, saved points, tolerances), `law` (kind "smc" / "tracking", form "rule" =
    eq. (24) by default or "blended", eps, margin). The earlier flat keywords (steps=,
    cases=, lr=, t1=, eps=, law="smc", ...) are still accepted and fill the same records.
    Unset, the law kind, the horizon and the cost are the plant's (`default_law()`,
    `default_horizon()`, `default_cost(law)`); the cost may also be a callable
    (SimResult of one case, plant) -> scalar (costs.resolve_cost). Training and held-out
    cases come from the plant's sampler (`plant.sample`) with different seeds.

    Training: the objective's aggregate of the per-case cost, normalized by the LMI design's
    training means; plus h2_weight times the worst pair
    squared H2 of the design's objective channels; plus the guards' penalties
    (objective.py). Result: the best accepted point, with new S_j and (if `certify`) the
    certificate of the analysis LMI with K fixed, Lemma 3 and the design's bounds as
    clauses (the LMI design's gains are certified the same way for the "before" column);
    held-out comparison on cases drawn with another seed. solver: the `AbstractSDPSolver`
    of the re-certification (default `Auto()`).
    """
    solver = as_solver(solver)
    if isinstance(law, str):
        legacy["law"] = law
        law = None
    cfgs = resolve({"optimiser": optimiser, "sampling": sampling, "objective": objective, "guards": guards,
                    "simulation": simulation, "law": law}, legacy)
    opt, smp, obj, grd, sim_cfg, lw = (cfgs[k] for k in ("optimiser", "sampling", "objective", "guards",
                                                           "simulation", "law"))
    steps, lr, schedule, warmup = opt.steps, opt.lr, opt.schedule, opt.warmup
    cases, seed, heldout_cases, heldout_seed = smp.cases, smp.seed, smp.heldout_cases, smp.heldout_seed
    cost, agg, cvar_alpha, batch_size, h2_weight = obj.cost, obj.agg, obj.cvar_alpha, obj.batch_size, obj.h2_weight
    cond_max, stab_margin, bound_weight = grd.cond_max, grd.stab_margin, grd.bound_weight
    t1, n_save, rtol, atol, max_steps = sim_cfg.t1, sim_cfg.n_save, sim_cfg.rtol, sim_cfg.atol, sim_cfg.max_steps
    train_steps = sim_cfg.train_steps
    law, form, eps, margin = lw.kind, lw.form, lw.eps, lw.margin
    t_start = time.perf_counter()
    if not isinstance(plant, AbstractPlant):
        raise ValueError(f"plant: expected an AbstractPlant, got {type(plant).__name__}")
    if not isinstance(design, Design):
        raise ValueError(f"design: expected a Design, got {type(design).__name__}")
    if not design.structured or design.H is None:
        raise ValueError("design: refinement needs a structured design (eqs. (49)-(50)) with H, L, F")
    law = plant.default_law() if law is None else law
    t1 = plant.default_horizon() if t1 is None else t1
    cost = resolve_cost(cost, plant, law)
    model = plant.ts_model()
    A, B1 = model.A, model.B1
    if design.K.shape != (model.r, model.m, model.n):
        raise ValueError(f"design: K has shape {design.K.shape}, the plant's model needs "
                         f"{(model.r, model.m, model.n)}")
    param = Parametrization.from_design(design, *_scaling(design, model))
    law_fn = make_law_fn(plant, design.lam, law, eps, margin, form)
    cfg = make_config(t1, n_save=n_save, rtol=rtol, atol=atol, max_steps=max_steps)
    # the training cost's integrator: the adaptive solve, or fixed RK4 steps (Simulation.train_steps)
    cfg_train = cfg if train_steps is None else make_config(t1, n_save=n_save, steps=train_steps)
    train, held, heldout_seed = train_and_heldout(plant, cases, seed, heldout_cases, heldout_seed)

    def case_metrics(K, S, case: Cases, c=cfg):
        res = rollout(case.plant, law_fn(K, S), c, case.x0)
        return cost.metrics(res, case.plant)

    batch_metrics = jax.jit(jax.vmap(case_metrics, in_axes=(None, None, 0)))
    K0, S0 = param.gains(param.init()), param.surfaces(param.init(), A, B1)
    mt0 = batch_metrics(K0, S0, train)
    if not bool(jnp.all(mt0["ok"])):
        raise ValueError("design: the LMI design's closed loop does not finish on every training case "
                         "(diverged or max_steps); refinement needs a working start")
    cost = cost.normalized(mt0)

    def case_cost(K, S, case):
        return cost.from_metrics(case_metrics(K, S, case, cfg_train))

    bounds = design_bounds(design)
    h2_channels = tuple(c for c in design.gamma if c not in bounds)
    loss = make_objective(param, model, case_cost=case_cost, cases=train, agg=agg, cvar_alpha=cvar_alpha,
                          batch_size=batch_size, h2_weight=h2_weight, h2_channels=h2_channels,
                          bounds=bounds, bound_weight=bound_weight, cond_max=cond_max,
                          stab_margin=stab_margin)
    config = {"steps": int(steps), "cases": int(cases), "seed": int(seed), "heldout_cases": int(heldout_cases),
              "heldout_seed": heldout_seed, "lr": float(lr), "schedule": schedule, "warmup": int(warmup),
              "agg": agg, "cvar_alpha": float(cvar_alpha), "batch_size": batch_size,
              "h2_weight": float(h2_weight), "law": law, "t1": float(t1), "n_save": int(n_save),
              "rtol": rtol, "atol": atol, "train_steps": train_steps, "cond_max": cond_max, "stab_margin": stab_margin,
              "bound_weight": bound_weight, "eps": eps, "margin": margin, "form": form, "plant": type(plant).__name__,
              "cost": {k: float(v) if isinstance(v, (int, float)) else str(v)
                       for k, v in dataclasses.asdict(cost).items()} if dataclasses.is_dataclass(cost)
              else repr(cost)}
    fingerprint = {k: v for k, v in config.items() if k not in ("heldout_cases", "heldout_seed")
                   and not (k == "train_steps" and v is None)}  # checkpoints from before the option
    fingerprint["K0"] = float(np.sum(np.abs(design.K)))
    t_train = time.perf_counter()
    res = adam_loop(loss, param.init(), steps=steps, lr=lr, schedule=schedule, warmup=warmup, seed=seed,
                    checkpoint=opt.checkpoint, checkpoint_every=opt.checkpoint_every, resume=opt.resume,
                    fingerprint=fingerprint, progress=progress, stop_after=opt.stop_after, callback=callback)
    t_trained = time.perf_counter()
    theta = res.best_theta
    K1, S1 = param.gains(theta), param.surfaces(theta, A, B1)
    G1, Y1 = param.slack(theta)
    H1, L1, F1 = param.free(theta)

    def both(cs: Cases, before=None):
        """before / after summaries on `cs`; `before`: its LMI-design metrics if known."""
        out = {}
        for tag, (K, S) in (("before", (K0, S0)), ("after", (K1, S1))):
            mt = before if tag == "before" and before is not None else batch_metrics(K, S, cs)
            out[tag] = summarize(mt, jax.vmap(cost.from_metrics)(mt), cost.names)
        return out

    heldout, trainsum = both(held), both(train, before=mt0)
    heldout.update(n=held.size, seed=heldout_seed)
    extra = {"refine": {"from_gamma": dict(design.gamma), "steps": int(steps), "seed": int(seed)}}
    t_cert = time.perf_counter()
    if certify:
        try:
            cert_before = certify_fixed(model, np.asarray(K0), design, solver=solver)
        except DesignError as e:
            cert_before = Certificate.uncertified(f"analysis of the initial gains found no point: {e}")
        new = refined_design(model, design, K1, G1, Y1, H1, L1, F1, solver=solver, extra_spec=extra)
        after = new.certificate
        certificate = {
            "before": {"gamma": cert_before.gamma, "verified": cert_before.verified,
                       "reasons": cert_before.reasons},
            "after": {"gamma": dict(new.gamma), "verified": bool(new.verified), "reasons": new.reasons,
                      "within_bounds": {c: ch.within_bound for c, ch in after.channels.items()
                                        if ch.bound is not None}},
            "design_lmi_gamma": dict(design.gamma), "design_verified": bool(design.verified)}
    else:
        gains = Gains(lam=design.lam, K=np.asarray(K1), S=np.asarray(S1), G=np.asarray(G1), Y=np.asarray(Y1),
                      M=design.M, N=design.N, H=np.asarray(H1), L=np.asarray(L1), F=np.asarray(F1))
        spec = dataclasses.replace(design.spec, extra={**design.spec.extra, **extra})
        new = Design(spec=spec, gains=gains,
                     certificate=Certificate.uncertified("certify=False: the refined gains were not re-certified"))
        certificate = {"before": None, "after": None}
    t_end = time.perf_counter()
    seconds = {"setup": t_train - t_start, "train": t_trained - t_train, "evaluate": t_cert - t_trained,
               "certify": t_end - t_cert, "total": t_end - t_start}
    return RefineResult(design=new, initial=design, history=res.history, accepted=res.accepted,
                        heldout=heldout, train=trainsum, certificate=certificate, config=config,
                        seconds=seconds, theta=theta)
