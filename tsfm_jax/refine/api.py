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

from ..control import SLIDING_LAWS, BoundaryLayer, LemmaOneGain, make_law, mixing_named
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
from .capped import (
    certified_objective,
    certified_parametrization,
    check_caps_given,
    check_carried,
    resolve_caps,
)
from .cases import HELDOUT_SEED_OFFSET, Cases, train_and_heldout
from .config import Adam, Certified, Guards, Law, Objective, Sampling, Simulation, resolve
from .lam import TunedParametrization, rederive
from .loop import adam_loop
from .objective import make_objective
from .params import Parametrization
from .recertify import certify_fixed, design_bounds, refined_design
from .result import (
    CaseSummary,
    CertificateComparison,
    CertifiedRun,
    Comparison,
    GainsCheck,
    RefineConfig,
    RefineResult,
)

__all__ = ["HELDOUT_SEED_OFFSET", "RefineResult", "make_law_fn", "refine", "summarize"]


def _scaling(design: Design, model):
    if design.spec.scaling is not None:
        return tuple(np.asarray(v, float) for v in design.spec.scaling)
    s = compute_scaling(as_system(model), "auto")
    return s.t, s.tu


def make_law_fn(plant: AbstractPlant, lam: float, law: str, eps: float, margin: float,
                form: str = "rule"):
    """(K, S[, lam]) -> law, traceable (`control.make_law` on the gains as JAX arrays): switch
    `BoundaryLayer(eps)`, gain `LemmaOneGain(margin)`, form by name ("rule" = eq. (24)) for
    "smc"; a tracking law takes the plant's generator."""
    if law not in SLIDING_LAWS:
        raise ValueError(f"law: expected one of {tuple(SLIDING_LAWS)}, got {law!r}")
    lam = jnp.asarray(lam)
    if law == "tracking" and plant.tracking_generator() is None:
        raise ValueError(f"law: 'tracking' needs a reference; {type(plant).__name__}.tracking_generator() "
                         f"returns None")
    parts = {"switch": BoundaryLayer(eps), "gain": LemmaOneGain(margin=margin)}
    if law == "smc":
        parts["mixing"] = mixing_named(form)
    return lambda K, S, lam_=None: make_law(law, {"K": K, "S": S, "lam": lam if lam_ is None else lam_}, **parts)


def summarize(mt: dict, costs, names) -> CaseSummary:
    """Means (and maxima) over a batch of per-case metrics and costs."""
    return CaseSummary(cost=float(jnp.mean(costs)), cost_max=float(jnp.max(costs)), n_ok=int(jnp.sum(mt["ok"])),
                       n=int(costs.shape[0]), metrics={k: float(jnp.mean(mt[k])) for k in names},
                       metrics_max={k: float(jnp.max(mt[k])) for k in names})


def refine(plant: AbstractPlant, design: Design, optimiser: Adam | None = None, *,
           sampling: Sampling | None = None, objective: Objective | None = None, guards: Guards | None = None,
           simulation: Simulation | None = None, law: Law | str | None = None, certify: bool = True,
           solver: AbstractSDPSolver = Auto(), progress: bool = True, callback=None,
           certified: bool | Certified = True, caps=None, train_lam: bool = False, lam_box=None,
           **flat) -> RefineResult:
    """Refine `design` (structured, with M, N, H, L, F) on `plant`'s simulated cost.

    Configured like optimistix's `minimise(fn, solver, y0, ...)`: the optimiser is an object
    (`Adam`: steps, lr, schedule, warmup, checkpoint / resume) that the loop itself takes
    (loop.adam_loop), and a few typed records say the rest (config.py): `sampling`
    (training / held-out load cases and seeds), `objective` (per-case cost, aggregate
    mean / cvar / max, minibatch, H2 weight), `guards` (cond(G_j), pair stability margin,
    bound penalty weight), `simulation` (horizon, saved points, tolerances), `law` (kind
    "smc" / "tracking", form "rule" = eq. (24) by default or "blended", eps, margin). The
    earlier flat keywords (steps=, cases=, lr=, t1=, eps=, law="smc", ...) are deprecated
    aliases (tsfm_jax._aliases) that fill the same records.
    Unset, the law kind, the horizon and the cost are the plant's (`default_law()`,
    `default_horizon()`, `default_cost(law)`); the cost may also be a callable
    (SimResult of one case, plant) -> scalar (costs.resolve_cost). Training and held-out
    cases come from the plant's sampler (`plant.sample`) with different seeds.

    Training: the objective's aggregate of the per-case cost, normalized by the LMI design's
    training means; plus h2_weight times the worst pair
    squared H2 of the design's objective channels; plus the guards' penalties
    (objective.py). Result (`RefineResult`, typed summaries in result.py): the best
    accepted point, with new S_j and (if `certify`) the certificate of the analysis LMI
    with K fixed, Lemma 3 and the design's bounds as clauses (the LMI design's gains are
    certified the same way for the "before" column); held-out comparison on cases drawn
    with another seed. solver: the `AbstractSDPSolver` of the re-certification (default
    `Auto()`).

    certified (default True, or a `Certified` record with the barrier weight): every
    accepted iterate carries its own certificate, each capped channel's analysis LMI
    (gains fixed) with its gamma below its cap (capped.py, barrier.py); the returned
    design is the best such iterate, re-certified by the analysis SDP and its carried
    certificate checked in NumPy. caps: None (each channel's certified gamma at the start:
    no channel gets worse), "spec" (the specification's bounds) or {channel: value}.
    certified=False: the uncapped refinement (the certificate is only redone at the end).

    train_lam: lambda is trained too (lam.py: the null-space bases follow it in JAX, Lemma 3
    holds for every value), inside `lam_box` (lo, hi) (default lam.default_box: a factor of
    four either way); the returned design is re-derived at the trained lambda by the design
    layer's NumPy maps (null_basis, gains_from_free) and certified there.
    """
    solver = as_solver(solver)
    if isinstance(law, str):
        flat["law"] = law
        law = None
    cfgs = resolve("refine", {"optimiser": optimiser, "sampling": sampling, "objective": objective,
                              "guards": guards, "simulation": simulation, "law": law}, flat)
    opt, smp, obj, grd, sim_cfg, lw = (cfgs[k] for k in ("optimiser", "sampling", "objective", "guards",
                                                           "simulation", "law"))
    t_start = time.perf_counter()
    if not isinstance(plant, AbstractPlant):
        raise ValueError(f"plant: expected an AbstractPlant, got {type(plant).__name__}")
    if not isinstance(design, Design):
        raise ValueError(f"design: expected a Design, got {type(design).__name__}")
    if not design.structured or design.H is None:
        raise ValueError("design: refinement needs a structured design (eqs. (49)-(50)) with H, L, F")
    cert_cfg = Certified() if certified is True else certified
    if cert_cfg is not False and not isinstance(cert_cfg, Certified):
        raise ValueError(f"certified: expected a bool or a Certified record, got {type(certified).__name__}")
    if cert_cfg is False and caps is not None:
        raise ValueError("caps: only a certified refinement has caps (certified=False was given)")
    if cert_cfg is not False:
        check_caps_given(caps, tuple(design.gamma) or design.spec.channels)
    # what the plant decides, filled into the records that travel on
    lw = lw if lw.kind is not None else dataclasses.replace(lw, kind=plant.default_law())
    if sim_cfg.t1 is None:
        sim_cfg = dataclasses.replace(sim_cfg, t1=float(plant.default_horizon()))
    cost = resolve_cost(obj.cost, plant, lw.kind)
    model = plant.ts_model()
    A, B1 = model.A, model.B1
    if design.K.shape != (model.r, model.m, model.n):
        raise ValueError(f"design: K has shape {design.K.shape}, the plant's model needs "
                         f"{(model.r, model.m, model.n)}")
    if lam_box is not None and not train_lam:
        raise ValueError("lam_box: only with train_lam=True")
    if train_lam:
        param = TunedParametrization.from_design(design, model, *_scaling(design, model), box=lam_box)
    else:
        param = Parametrization.from_design(design, *_scaling(design, model))
    law_fn = make_law_fn(plant, design.lam, lw.kind, lw.eps, lw.margin, lw.form)
    cfg = make_config(sim_cfg.t1, n_save=sim_cfg.n_save, rtol=sim_cfg.rtol, atol=sim_cfg.atol,
                      max_steps=sim_cfg.max_steps, saturate=sim_cfg.saturate)
    # the training cost's integrator: the adaptive solve, or fixed RK4 steps (Simulation.train_steps)
    cfg_train = cfg if sim_cfg.train_steps is None else make_config(sim_cfg.t1, n_save=sim_cfg.n_save,
                                                                    steps=sim_cfg.train_steps,
                                                                    saturate=sim_cfg.saturate)
    train, held, heldout_seed = train_and_heldout(plant, smp.cases, smp.seed, smp.heldout_cases,
                                                  smp.heldout_seed)
    smp = dataclasses.replace(smp, heldout_seed=heldout_seed)

    def case_metrics(K, S, case: Cases, c=cfg, lam=None):
        res = rollout(case.plant, law_fn(K, S) if lam is None else law_fn(K, S, lam), c, case.x0)
        return cost.metrics(res, case.plant)

    if train_lam:  # lambda is an argument of the law (the trained one)
        _bm = jax.jit(jax.vmap(lambda K, S, case, lam: case_metrics(K, S, case, cfg, lam),
                               in_axes=(None, None, 0, None)))

        def batch_metrics(K, S, cs, lam=None):
            return _bm(K, S, cs, jnp.asarray(design.lam if lam is None else lam))
    else:
        batch_metrics = jax.jit(jax.vmap(case_metrics, in_axes=(None, None, 0)))
    K0, S0 = param.gains(param.init()), param.surfaces(param.init(), A, B1)
    cparam = None
    notes: list[str] = []
    if cert_cfg is not False:  # the start's certificate (an SDP) before anything is compiled
        try:
            cert_before = certify_fixed(model, np.asarray(K0), design, solver=solver)
        except DesignError as e:
            raise ValueError(f"design: the starting gains have no certificate of the analysis LMI (gains "
                             f"fixed): {e}; a certified refinement needs one (certified=False: uncapped)") from None
        cap_of = resolve_caps(caps, cert_before, design.spec)
        cparam = certified_parametrization(param, model, cert_before, cap_of, compute_scaling(as_system(model),
                                                                                               "auto"))
        if not bool(cparam.feasible(cparam.init())):
            notes.append("the start's analysis point is not strictly inside the barrier's set")
    mt0 = batch_metrics(K0, S0, train)
    if not bool(jnp.all(mt0["ok"])):
        raise ValueError("design: the LMI design's closed loop does not finish on every training case "
                         "(diverged or max_steps); refinement needs a working start")
    cost = cost.normalized(mt0)

    def case_cost(K, S, case, lam=None):
        return cost.from_metrics(case_metrics(K, S, case, cfg_train, lam))

    bounds = design_bounds(design)
    h2_channels = tuple(c for c in design.gamma if c not in bounds)
    loss = make_objective(param if cparam is None else cparam, model, obj, grd, case_cost=case_cost, cases=train,
                          h2_channels=h2_channels, bounds=bounds)
    if cparam is not None:
        loss = certified_objective(cparam, loss, cert_cfg.mu)
    config = RefineConfig(optimiser=opt, sampling=smp, objective=obj, guards=grd, simulation=sim_cfg, law=lw,
                          plant=type(plant).__name__, cost=RefineConfig.describe_cost(cost))
    # a checkpoint belongs to the run of these settings (and these initial gains)
    fingerprint = {k: v for k, v in config.to_dict().items() if k not in ("heldout_cases", "heldout_seed")
                   and not (k == "train_steps" and v is None)  # checkpoints from before the option
                   and not (k == "saturate" and v is True)}
    fingerprint["K0"] = float(np.sum(np.abs(design.K)))
    t_train = time.perf_counter()
    if cparam is None:
        res = adam_loop(loss, param.init(), opt, seed=smp.seed, fingerprint=fingerprint, progress=progress,
                        callback=callback)
        p_used = param
    else:
        fingerprint.update({"certified_mu": float(cert_cfg.mu),
                            "caps": ",".join(f"{c}={v!r}" for c, v in zip(cparam.channels, cparam.caps(), strict=True))})
        res = adam_loop(loss, cparam.init(), opt, seed=smp.seed, fingerprint=fingerprint, progress=progress,
                        callback=callback, feasible=cparam.feasible, record=("gamma", "barrier"), rank="objective",
                        max_halvings=cert_cfg.max_halvings, center=cparam.center,
                        predict=cparam.predict, project=cparam.project if cert_cfg.project else None)
        p_used = cparam
    t_trained = time.perf_counter()
    theta = res.best_theta
    K1, S1 = p_used.gains(theta), p_used.surfaces(theta, A, B1)
    G1, Y1 = p_used.slack(theta)
    H1, L1, F1 = p_used.free(theta)
    lam1 = None
    if train_lam:
        inner = p_used.inner if cparam is not None else p_used
        th_free = theta.free if cparam is not None else theta
        lam1 = float(inner.lam(th_free))
        M_jax, N0 = inner.bases(th_free)
    rejected = res.rejected()
    if res.stopped:
        notes.append(f"stopped early: {res.stopped}")
    improved = res.best_step is not None and res.best_step > 0
    if res.best_step is None:
        notes.append("no step could be certified: returning the starting design"
                     if cparam is not None else "no step was accepted: returning the starting design")
    elif not improved:
        notes.append("no step improved the training objective: returning the starting design")

    def both(cs: Cases, before=None, **where) -> Comparison:
        """before / after summaries on `cs`; `before`: its LMI-design metrics if known."""
        out = {}
        for tag, (K, S) in (("before", (K0, S0)), ("after", (K1, S1))):
            if tag == "before" and before is not None:
                mt = before
            elif train_lam:
                mt = batch_metrics(K, S, cs, design.lam if tag == "before" else lam1)
            else:
                mt = batch_metrics(K, S, cs)
            out[tag] = summarize(mt, jax.vmap(cost.from_metrics)(mt), cost.names)
        return Comparison(**out, **where)

    heldout = both(held, n=held.size, seed=heldout_seed)
    trainsum = both(train, before=mt0)
    extra = {"refine": {"from_gamma": dict(design.gamma), "steps": int(opt.steps), "seed": int(smp.seed)}}
    d_at = design  # the design whose lambda, M, N the refined gains use
    if train_lam:
        M1n, N1n, H1n, K1n, G1n, Y1n, err = rederive(design, model, lam1, H1, L1, F1, M_jax, N0)
        kdiff = float(np.max(np.abs(K1n - np.asarray(K1))) / max(np.max(np.abs(K1n)), 1e-300))
        if not (err <= 1e-8 and kdiff <= 1e-8):
            notes.append(f"lambda re-derivation: the NumPy maps differ from the JAX ones (M H {err:.1e}, "
                         f"K {kdiff:.1e}, relative)")
        extra["refine"].update({"lam_from": float(design.lam), "lam": lam1, "lam_box": [inner.lo, inner.hi],
                                "rederive_rel_diff": max(err, kdiff)})
        d_at = dataclasses.replace(design, gains=dataclasses.replace(design.gains, lam=lam1, M=M1n, N=N1n))
        K1, G1, Y1, H1 = K1n, G1n, Y1n, H1n
    t_cert = time.perf_counter()
    crun = None
    if certify:
        if cparam is None:
            try:
                cert_before = certify_fixed(model, np.asarray(K0), design, solver=solver)
            except DesignError as e:
                cert_before = Certificate.uncertified(f"analysis of the initial gains found no point: {e}")
        new = refined_design(model, d_at, K1, G1, Y1, H1, L1, F1, solver=solver, extra_spec=extra)
        n_sdp = sdp_solves(cert_before) + sdp_solves(new.certificate)
        if cparam is not None:
            new, crun = _certified_after(model, d_at, new, cparam, theta, res, cert_cfg, notes)
        after = new.certificate
        certificate = CertificateComparison(
            before=GainsCheck(gamma=cert_before.gamma, verified=cert_before.verified,
                              reasons=tuple(cert_before.reasons)),
            after=GainsCheck(gamma=dict(new.gamma), verified=bool(new.verified), reasons=tuple(new.reasons),
                             within_bounds={c: ch.within_bound for c, ch in after.channels.items()
                                            if ch.bound is not None}),
            design_lmi_gamma=dict(design.gamma), design_verified=bool(design.verified))
    else:
        n_sdp = sdp_solves(cert_before) if cparam is not None else 0
        gains = Gains(lam=d_at.lam, K=np.asarray(K1), S=np.asarray(S1), G=np.asarray(G1), Y=np.asarray(Y1),
                      M=d_at.M, N=d_at.N, H=np.asarray(H1), L=np.asarray(L1), F=np.asarray(F1))
        spec = dataclasses.replace(design.spec, extra={**design.spec.extra, **extra})
        new = Design(spec=spec, gains=gains,
                     certificate=Certificate.uncertified("certify=False: the refined gains were not re-certified"))
        certificate = CertificateComparison()
    t_end = time.perf_counter()
    seconds = {"setup": t_train - t_start, "train": t_trained - t_train, "evaluate": t_cert - t_trained,
               "certify": t_end - t_cert, "total": t_end - t_start}
    if progress and (rejected or notes):
        print(f"refine: {sum(rejected.values())} rejected step(s)"
              + "".join(f", {k} {v}" for k, v in rejected.items()) + "".join(f"; {n}" for n in notes))
    return RefineResult(design=new, initial=design, history=res.history, accepted=res.accepted,
                        heldout=heldout, train=trainsum, certificate=certificate, config=config,
                        seconds=seconds, theta=theta, reasons=np.asarray(res.reasons), rejected=rejected,
                        improved=improved, notes=tuple(notes), certified=crun, scales=res.scales,
                        sdp_solves=n_sdp)


def sdp_solves(cert: Certificate) -> int:
    """SDP solves behind a fixed-gain certificate (design.certify_gains): one per channel per
    solver attempt (`Auto` may try two), plus each back-off re-solve its note records."""
    out = cert.solver
    if out is None or not cert.channels:
        return 0
    return len(cert.channels) * max(1, len(getattr(out, "attempts", ()) or ())) + str(out.note or "").count("backoff")


def _certified_after(model, design: Design, new: Design, cparam, theta, res, cfg: Certified, notes: list):
    """The returned design of a certified run and its `CertifiedRun`: the carried
    certificate checked in NumPy on the returned gains; the analysis SDP's certificate
    kept when it verifies within every cap, else the carried one (when it verifies)."""
    K = np.asarray(new.K)
    carried = check_carried(model, K, cparam, theta)
    caps = dict(zip(cparam.channels, (float(v) for v in cparam.caps()), strict=True))
    sdp = new.certificate
    sdp_ok = bool(new.verified) and all(c in sdp.gamma and sdp.gamma[c] <= caps[c] for c in caps)
    source = "analysis SDP (gains fixed)"
    if not sdp_ok:
        over = {c: sdp.gamma.get(c) for c in caps if c not in sdp.gamma or sdp.gamma[c] > caps[c]}
        msg = (f"the analysis SDP's re-certification is not within the caps ({over}; verified "
               f"{bool(new.verified)})")
        if all(v["ok"] for v in carried.values()):
            cert = _carried_certificate(model, design, K, carried, cparam, theta, sdp)
            if cert.verified:
                new = dataclasses.replace(new, certificate=cert)
                source = "carried (X, Z) of the certified refinement, checked in NumPy"
                msg += "; the returned design carries the refinement's own certificate instead"
        notes.append(msg)
    g = np.asarray(res.recorded)[:, :len(caps)]
    run = CertifiedRun(caps=caps, mu=float(cfg.mu), gamma={c: g[:, k].tolist() for k, c in enumerate(caps)},
                       barrier=np.asarray(res.recorded)[:, len(caps)].tolist(), final=carried, source=source)
    return new, run


def _carried_certificate(model, design: Design, K, carried: dict, cparam, theta, sdp: Certificate) -> Certificate:
    """The certificate assembled from the carried (X, Z, gamma) of the capped channels (and
    the SDP's point for the others: peak channels and the input bound as the SDP certified
    them), by the design layer's one assembly (design.certificate)."""
    from ..design import SolverOutcome, certificate
    from ..design.certify import analysis_margins

    sys = as_system(model)
    X, Z = cparam.points(theta)
    gam = {c: v["gamma"] for c, v in carried.items()}
    peak = tuple(getattr(design.spec, "peak", ()) or ())
    for c, ch in sdp.channels.items():
        if c not in gam and ch.X is not None:
            X[c], gam[c] = ch.X, ch.solver_gamma
            if c not in peak:
                Z[c] = ch.Z
    margins = analysis_margins(sys, K, X, Z, {c: g for c, g in gam.items() if c not in peak})
    out = SolverOutcome(solver="certified refinement (carried point)", status="optimal", iterations=0,
                        solve_seconds=0.0, wall_seconds=0.0, note="no SDP: the refinement's own (X, Z) at these gains")
    cert = certificate(sys, K, gam, margins, out, lam=design.lam, lemma3_required=True,
                       bounds=dict(design.spec.bounds), X=X, Z=Z, pairs=True, peak=peak,
                       input_bound=sdp.input_bound)
    return dataclasses.replace(cert, surfaces=sdp.surfaces, cond_G=sdp.cond_G)
