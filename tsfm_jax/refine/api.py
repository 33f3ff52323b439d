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

from ..control import SlidingMode, Tracking
from ..design._result import Design, write_json_atomic
from ..design._system import as_system
from ..design.scaling import compute_scaling
from ..plants import AbstractPlant
from ..sim import make_config, rollout
from .cases import HELDOUT_SEED_OFFSET, Cases, train_and_heldout
from .costs import resolve_cost
from .loop import adam_loop
from .objective import make_objective
from .params import FreeEntries, Parametrization
from .recertify import certify_fixed, design_bounds, refined_design

LAWS = ("smc", "tracking")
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
        d["history"] = [None if not np.isfinite(v) else float(v) for v in self.history]
        d["refine"] = {"train": self.train, "certificate": self.certificate, "config": self.config,
                       "accepted": [bool(a) for a in self.accepted], "seconds": self.seconds}
        return d

    def to_json(self, path) -> None:
        write_json_atomic(path, self.to_dict())


def _scaling(design: Design, model):
    sc = (design.spec or {}).get("scaling")
    if isinstance(sc, dict) and "t" in sc and "tu" in sc:
        return np.asarray(sc["t"], float), np.asarray(sc["tu"], float)
    s = compute_scaling(as_system(model), "auto")
    return s.t, s.tu


def make_law_fn(plant: AbstractPlant, lam: float, law: str, eps: float, margin: float):
    """(K, S) -> law, traceable (no NumPy conversion of the gains)."""
    lam = jnp.asarray(lam)
    if law == "smc":
        return lambda K, S: SlidingMode(K=K, S=S, lam=lam, eps=jnp.asarray(eps), margin=jnp.asarray(margin))
    if law == "tracking":
        gen = plant.tracking_generator()
        if gen is None:
            raise ValueError(f"law: 'tracking' needs a reference; {type(plant).__name__}.tracking_generator() "
                             f"returns None")
        return lambda K, S: Tracking(K=K, S=S, lam=lam, generator=gen, eps=jnp.asarray(eps),
                                     margin=jnp.asarray(margin))
    raise ValueError(f"law: expected one of {LAWS}, got {law!r}")


def summarize(mt: dict, costs, names) -> dict:
    """Means (and maxima) over a batch of per-case metrics and costs."""
    out = {"cost": float(jnp.mean(costs)), "cost_max": float(jnp.max(costs)),
           "n_ok": int(jnp.sum(mt["ok"])), "n": int(costs.shape[0])}
    for k in names:
        out[k] = float(jnp.mean(mt[k]))
        out[k + "_max"] = float(jnp.max(mt[k]))
    return out


def refine(plant: AbstractPlant, design: Design, *, steps: int = 100, cases: int = 16, seed: int = 0,
           heldout_cases: int = 32, heldout_seed: int | None = None, lr: float = 0.02,
           schedule: str = "cosine", warmup: int = 0, checkpoint=None, checkpoint_every: int = 10,
           resume: bool = True, agg: str = "mean", cvar_alpha: float = 0.2, batch_size: int | None = None,
           h2_weight: float = 0.0, law: str | None = None, t1: float | None = None, n_save: int = 401,
           rtol: float = 1e-5, atol: float = 1e-8, max_steps: int = 16384, cost=None,
           cond_max: float = 1e6, stab_margin: float = 1e-2, bound_weight: float = 10.0,
           eps: float = 1e-2, margin: float = 0.1, certify: bool = True, solver: str = "clarabel",
           progress: bool = True, stop_after: int | None = None, callback=None) -> RefineResult:
    """Refine `design` (structured, with M, N, H, L, F) on `plant`'s simulated cost.

    Training: `cases` load cases (seed `seed`), objective `agg` (mean / cvar / max) of the
    per-case cost (`cost`: None -> plant.default_cost(law); or a callable (SimResult, plant)
    -> scalar; costs.resolve_cost), normalized by the LMI design's
    training means; plus `h2_weight` times the worst pair squared H2 of the design's
    objective channels; plus penalties keeping the bounded channels' pair H2 inside their
    bounds, cond(G_j) <= cond_max and every pair loop left of -stab_margin (objective.py).
    Adam on `schedule` (loop.py), checkpoint / resume via `checkpoint`.
    Result: the best accepted point, with new S_j and (if `certify`) a new certificate from
    the analysis LMI with K fixed (the LMI design's gains are certified the same way for the
    "before" column); held-out comparison on `heldout_cases` cases drawn with
    `heldout_seed` (default seed + HELDOUT_SEED_OFFSET, never equal to `seed`).
    """
    t_start = time.perf_counter()
    if not isinstance(plant, AbstractPlant):
        raise ValueError(f"plant: expected an AbstractPlant, got {type(plant).__name__}")
    if not getattr(design, "structured", False) or design.H is None:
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
    law_fn = make_law_fn(plant, design.lam, law, eps, margin)
    cfg = make_config(t1, n_save=n_save, rtol=rtol, atol=atol, max_steps=max_steps)
    train, held, heldout_seed = train_and_heldout(plant, cases, seed, heldout_cases, heldout_seed)

    def case_metrics(K, S, case: Cases):
        res = rollout(case.plant, law_fn(K, S), cfg, case.x0)
        return cost.metrics(res, case.plant)

    batch_metrics = jax.jit(jax.vmap(case_metrics, in_axes=(None, None, 0)))
    K0, S0 = param.gains(param.init()), param.surfaces(param.init(), A, B1)
    mt0 = batch_metrics(K0, S0, train)
    if not bool(jnp.all(mt0["ok"])):
        raise ValueError("design: the LMI design's closed loop does not finish on every training case "
                         "(diverged or max_steps); refinement needs a working start")
    cost = cost.normalized(mt0)

    def case_cost(K, S, case):
        return cost.from_metrics(case_metrics(K, S, case))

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
              "rtol": rtol, "atol": atol, "cond_max": cond_max, "stab_margin": stab_margin,
              "bound_weight": bound_weight, "eps": eps, "margin": margin, "plant": type(plant).__name__,
              "cost": {k: float(v) if isinstance(v, (int, float)) else str(v)
                       for k, v in dataclasses.asdict(cost).items()} if dataclasses.is_dataclass(cost)
              else repr(cost)}
    fingerprint = {k: v for k, v in config.items() if k not in ("heldout_cases", "heldout_seed")}
    fingerprint["K0"] = float(np.sum(np.abs(design.K)))
    t_train = time.perf_counter()
    res = adam_loop(loss, param.init(), steps=steps, lr=lr, schedule=schedule, warmup=warmup, seed=seed,
                    checkpoint=checkpoint, checkpoint_every=checkpoint_every, resume=resume,
                    fingerprint=fingerprint, progress=progress, stop_after=stop_after, callback=callback)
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
        cert_before = certify_fixed(model, np.asarray(K0), tuple(design.gamma), design.lam, solver=solver)
        new = refined_design(model, design, K1, G1, Y1, H1, L1, F1, solver=solver, extra_spec=extra)
        certificate = {
            "before": {"gamma": cert_before["gamma"], "verified": cert_before["verified"]},
            "after": {"gamma": dict(new.gamma), "verified": bool(new.verified),
                      "certificate_ok": bool(new.checks["certificate_ok"]),
                      "within_bounds": new.checks["bounds"]["within"]},
            "design_lmi_gamma": dict(design.gamma), "design_verified": bool(design.verified)}
    else:
        S_np = np.asarray(S1)
        new = dataclasses.replace(design, K=np.asarray(K1), S=S_np, S_lmi=None, G=np.asarray(G1),
                                  Y=np.asarray(Y1), H=np.asarray(H1), L=np.asarray(L1), F=np.asarray(F1),
                                  gamma={}, X={}, verified=False, status="refined_uncertified",
                                  checks={"verified": False, "note": "certify=False: not re-certified"},
                                  spec={**(design.spec or {}), **extra})
        certificate = {"before": None, "after": None}
    t_end = time.perf_counter()
    seconds = {"setup": t_train - t_start, "train": t_trained - t_train, "evaluate": t_cert - t_trained,
               "certify": t_end - t_cert, "total": t_end - t_start}
    return RefineResult(design=new, initial=design, history=res.history, accepted=res.accepted,
                        heldout=heldout, train=trainsum, certificate=certificate, config=config,
                        seconds=seconds, theta=theta)
