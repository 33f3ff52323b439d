"""`refine`: gradient refinement of the free eigenstructure entries of an LMI design
(Algorithm 1's free (H_j, L_j, F_j), eqs. (49)-(50)) on a simulated cost, followed by
new surfaces S_j (eqs. (56)-(59)), a new certificate (analysis LMI with K fixed) and a
before/after comparison on held-out load cases drawn with a different seed.

Four steps, one function each: `_setup` (every argument checked, what the plant decides
filled in; nothing solved or compiled), `_problem` (the start's certificate, the
parametrization, the normalized cost and the loss), `_solve` (the optimizer loop) and
`_recertify` (the refined design and its certificate); `_trained` and `_compare` read the
trained point and the before / after summaries between them.
"""

from __future__ import annotations

import dataclasses
import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..core.costs import resolve_cost
from ..core.lyapunov import Common, ParameterDependent
from ..core.relaxation import EveryPair
from ..plants import AbstractPlant, Cases
from ..sim import SimConfig, make_config
from ..synthesis import (
    AbstractSDPSolver,
    Auto,
    Certificate,
    Design,
    DesignError,
    as_solver,
    as_system,
    compute_scaling,
)
from .capped import (
    CertifiedSteps,
    certified_objective,
    certified_parametrization,
    check_caps_given,
    check_carried,
    check_carried_region,
    resolve_caps,
)
from .cases import train_and_heldout
from .config import AbstractCertification, Certified, Objective, Sampling, TrainLam, default_simulation
from .lam import TunedParametrization, check_box, rederive
from .law import describe as describe_law, law_kind, training_law
from .loop import LoopResult, StepControl, adam_loop, compiled_feasible
from .objective import make_objective
from .optimizer import Optimizer
from .params import AbstractParametrization, Parametrization
from .recertify import certify_fixed, design_bounds, refined_design
from .result import (
    CaseSummary,
    CertificateComparison,
    CertifiedRun,
    Comparison,
    GainsCheck,
    RefineConfig,
    RefineResult,
    describe_cost,
    describe_simulation,
)
from .simulated import batch_metrics, case_cost as simulated_cost, case_metrics

__all__ = ["RefineResult", "refine", "summarize"]


def summarize(mt: dict, costs, names) -> CaseSummary:
    """Means (and maxima) over a batch of per-case metrics and costs."""
    return CaseSummary(cost=float(jnp.mean(costs)), cost_max=float(jnp.max(costs)), n_ok=int(jnp.sum(mt["ok"])),
                       n=int(costs.shape[0]), metrics={k: float(jnp.mean(mt[k])) for k in names},
                       metrics_max={k: float(jnp.max(mt[k])) for k in names})


def refine(plant: AbstractPlant, design: Design, *, optimizer: Optimizer = Optimizer.adam(),
           cases: Sampling = Sampling(), simulation: SimConfig | None = None, objective: Objective = Objective(),
           certification: AbstractCertification = Certified(), law=None, lam: TrainLam | None = None,
           solver: AbstractSDPSolver = Auto(), progress: bool = True, callback=None) -> RefineResult:
    """Refine `design` (structured, with M, N, H, L, F) on `plant`'s simulated cost.

    Configured in the manner of optimistix's `minimise(fn, solver, y0, ...)` and diffrax's
    `diffeqsolve(terms, solver, ..., saveat=, stepsize_controller=)`: every option is an
    object.
    - optimizer: an `Optimizer` (an optax transform and its step count, checkpoint and
      resume; default `Optimizer.adam()`: Adam, lr 0.02, cosine schedule, 100 steps).
    - cases: a `Sampling` (training / held-out load cases from the plant's sampler
      `plant.sample`, with different seeds).
    - simulation: the rollouts' `sim.SimConfig` (None: `config.default_simulation(plant)`,
      make_config over the plant's `default_horizon()` with 401 saved points, rtol 1e-5,
      atol 1e-8; config.SIMULATION says why these differ from make_config's defaults).
    - objective: an `Objective` (per-case cost, default the plant's `default_cost(kind)`;
      aggregate mean / cvar / max, minibatch, H2 weight; the guards; `train_steps`, fixed
      RK4 steps of the training cost).
    - certification: `Certified(caps=..., mu=...)` (the default: every accepted iterate
      carries its own certificate within the caps; capped.py, barrier.py) or `Uncapped()`
      (the certificate is only redone at the end).
    - law: an `AbstractSlidingLaw` template whose parts (switch, gain, mixing, generator) the
      training keeps while K, S and lambda are the trained ones (law.py), e.g.
      `SlidingMode.from_design(design, switch=BoundaryLayer(0.05))`; None: the plant's
      `default_law()` kind with the package's default parts (eq. (24)).
    - lam: None (lambda fixed at the design's) or `TrainLam(box=...)`: lambda trained
      inside the box (lam.py; Lemma 3 holds for every value), the returned design
      re-derived at the trained lambda by the design layer's NumPy maps and certified there.
    - solver: the `AbstractSDPSolver` of the certificates (default `Auto()`).
    progress: a progress bar and a line on rejected steps; callback(step, theta, value,
    aux): called at every accepted point (loop.adam_loop).

    Training: the objective's aggregate of the per-case cost, normalized by the LMI design's
    training means; plus h2_weight times the worst pair squared H2 of the design's objective
    channels; plus the guards' penalties (objective.py). Result (`RefineResult`, typed
    summaries in result.py): the best accepted point, with new S_j and the certificate of
    the analysis LMI with K fixed, Lemma 3 and the design's bounds as clauses (the LMI
    design's gains are certified the same way for the "before" column); held-out comparison
    on cases drawn with another seed. A certified run returns the best certified iterate,
    re-certified by the analysis SDP, and the (X, Z) its steps carried checked in NumPy.
    Bad input is a ValueError naming the argument, raised before any solve or compile.
    """
    t_start = time.perf_counter()
    s = _setup(plant, design, optimizer, cases, simulation, objective, certification, law, lam, solver)
    notes: list[str] = []
    p = _problem(s, notes)
    t_train = time.perf_counter()
    res = _solve(s, p, progress, callback)
    t_trained = time.perf_counter()
    tr = _trained(s, p, res, notes)
    heldout, trainsum = _compare(s, p, tr, s.held, n=s.held.size, seed=s.cases.heldout_seed), \
        _compare(s, p, tr, s.train, before=p.mt0)
    t_cert = time.perf_counter()
    new, certificate, crun, n_sdp = _recertify(s, p, tr, res, notes)
    t_end = time.perf_counter()
    seconds = {"setup": t_train - t_start, "train": t_trained - t_train, "evaluate": t_cert - t_trained,
               "certify": t_end - t_cert, "total": t_end - t_start}
    rejected = res.rejected()
    if progress and (rejected or notes):
        print(f"refine: {sum(rejected.values())} rejected step(s)"
              + "".join(f", {k} {v}" for k, v in rejected.items()) + "".join(f"; {n}" for n in notes))
    return RefineResult(design=new, initial=s.design, history=res.history, accepted=res.accepted,
                        heldout=heldout, train=trainsum, certificate=certificate, config=p.config,
                        seconds=seconds, theta=res.best_theta, reasons=np.asarray(res.reasons), rejected=rejected,
                        improved=tr.improved, notes=tuple(notes), certified=crun, scales=res.scales,
                        sdp_solves=n_sdp)


class _Setup(NamedTuple):
    """The checked arguments and what the plant decided: the law template and its kind,
    the rollouts' configs (adaptive; the training cost's, fixed-step when asked), the
    resolved (not yet normalized) cost, the sampled cases (`cases` with its held-out seed)."""

    plant: AbstractPlant
    design: Design
    model: object
    optimizer: Optimizer
    cases: Sampling
    objective: Objective
    certification: AbstractCertification
    law: object
    lam: TrainLam | None
    solver: AbstractSDPSolver
    simulation: SimConfig
    training: SimConfig
    cost: object
    train: Cases
    held: Cases


def _a(name: str) -> str:
    return f"{'an' if name[0] in 'AEIOU' else 'a'} {name}"


def _setup(plant, design, optimizer, cases, simulation, objective, certification, law, lam, solver) -> _Setup:
    """Every argument checked (ValueError naming it) before anything is solved or compiled."""
    solver = as_solver(solver)
    for name, v, cls in (("plant", plant, AbstractPlant), ("design", design, Design),
                         ("optimizer", optimizer, Optimizer), ("cases", cases, Sampling),
                         ("objective", objective, Objective), ("certification", certification, AbstractCertification)):
        if not isinstance(v, cls):
            raise ValueError(f"{name}: expected {_a(cls.__name__)}, got {type(v).__name__}")
    for name, v, cls in (("simulation", simulation, SimConfig), ("lam", lam, TrainLam)):
        if v is not None and not isinstance(v, cls):
            raise ValueError(f"{name}: expected None or {_a(cls.__name__)}, got {type(v).__name__}")
    if not design.structured or design.H is None:
        raise ValueError("design: refinement needs a structured design (eqs. (49)-(50)) with H, L, F")
    model = plant.ts_model()
    if design.K.shape != (model.r, model.m, model.n):
        raise ValueError(f"design: K has shape {design.K.shape}, the plant's model needs "
                         f"{(model.r, model.m, model.n)}")
    if isinstance(certification, Certified):
        check_caps_given(certification.caps, tuple(design.gamma) or design.spec.channels)
        if isinstance(certification.lyapunov, ParameterDependent) and not model.constant_premises:
            raise ValueError("certification: lyapunov ParameterDependent() needs premises that are constant "
                             f"parameters; the model of {type(plant).__name__} has state premises")
        if isinstance(certification.lyapunov, ParameterDependent) and design.spec.peak:
            raise ValueError("certification: lyapunov ParameterDependent() carries H2 channels only; the design "
                             f"has peak channels {tuple(design.spec.peak)}")
    if lam is not None and lam.box is not None:
        check_box(lam.box, np.asarray(model.A, float), float(design.lam))
    law = training_law(plant, design, law)
    kind = law_kind(law)
    if objective.cost is None and kind is None:
        raise ValueError(f"objective: the law {type(law).__name__} is none of the built-in kinds, so the plant's "
                         f"default_cost(kind) does not apply; give objective.cost")
    sim = default_simulation(plant) if simulation is None else simulation
    training = sim
    if objective.train_steps is not None:  # the training cost's integrator: fixed RK4 steps
        n = int(sim.ts.shape[0]) - 1
        if objective.train_steps % max(n, 1):
            raise ValueError(f"objective: train_steps {objective.train_steps}: the simulation's n_save - 1 = {n} "
                             f"must divide it (the saved points lie on the step grid)")
        training = make_config(sim.t1, ts=np.asarray(sim.ts), t0=sim.t0, x_max=sim.x_max,
                               steps=objective.train_steps, saturate=sim.saturate)
    cost = resolve_cost(objective.cost, plant, kind)
    train, held, heldout_seed = train_and_heldout(plant, cases.train, cases.seed, cases.heldout, cases.heldout_seed)
    return _Setup(plant, design, model, optimizer, dataclasses.replace(cases, heldout_seed=heldout_seed), objective,
                  certification, law, lam, solver, sim, training, cost, train, held)


class _Problem(NamedTuple):
    """The trained parametrization (`param`; `inner`: without the certificate variables),
    the loss and the loop's control, the metrics of a batch, the normalized cost, the
    start's gains, training metrics and (certified) certificate, and the run's config and
    checkpoint fingerprint."""

    param: AbstractParametrization
    inner: AbstractParametrization
    loss: object
    control: StepControl
    batch_metrics: object
    cost: object
    K0: jax.Array
    S0: jax.Array
    mt0: dict
    cert_before: Certificate | None
    config: RefineConfig
    fingerprint: dict
    region_start: object = None
    region_note: str | None = None


def _scaling(design: Design, model):
    if design.spec.scaling is not None:
        return tuple(np.asarray(v, float) for v in design.spec.scaling)
    s = compute_scaling(as_system(model), "auto")
    return s.t, s.tu


def _problem(s: _Setup, notes: list) -> _Problem:
    """The start's certificate (an SDP, before anything is compiled), the parametrization,
    the start's training metrics (which must all finish), the cost normalized by them, the
    loss (certified: with the barrier) and the config the run records."""
    design, model = s.design, s.model
    A, B1 = model.A, model.B1
    t, tu = _scaling(design, model)
    inner = (Parametrization.from_design(design, t, tu) if s.lam is None
             else TunedParametrization.from_design(design, model, t, tu, box=s.lam.box))
    batch, _ = _metrics(s)
    K0, S0, *_ = _readout(inner, inner.init(), A, B1)
    param, control, cert_before = inner, StepControl(), None
    region_start, region_note = None, None
    if isinstance(s.certification, Certified):
        try:
            cert_before = certify_fixed(model, np.asarray(K0), design, solver=s.solver)
        except DesignError as e:
            raise ValueError(f"design: the starting gains have no certificate of the analysis LMI (gains fixed): "
                             f"{e}; a certified refinement needs one (certification=Uncapped())") from None
        caps = resolve_caps(s.certification.caps, cert_before, design.spec)
        scaling = compute_scaling(as_system(model), "auto")
        region_start, region_note = _start_region(s, model, np.asarray(K0))
        cls = _class(s.certification)
        cert_start = cert_before if not cls else _class_start(s, model, K0, caps, cls)
        param = certified_parametrization(inner, model, cert_start, caps, scaling, region=region_start, **cls)
        if region_start is not None and not _start_feasible(s, param):
            without = certified_parametrization(inner, model, cert_start, caps, scaling, **cls)
            if _start_feasible(s, without):
                param, region_start = without, None
                region_note = ("dropped: the start's region point is not strictly inside the region barrier's set, "
                               "so the steps do not carry the region (the final gains are re-checked)")
        if not _start_feasible(s, param):
            notes.append("the start's analysis point is not strictly inside the barrier's set")
        if region_note is not None and region_note.startswith("dropped"):
            notes.append(f"region of validity {region_note}")
        control = _certified_steps(s, param)
    mt0 = batch(K0, S0, s.train)
    if not bool(jnp.all(mt0["ok"])):
        raise ValueError("design: the LMI design's closed loop does not finish on every training case "
                         "(diverged or max_steps); refinement needs a working start")
    cost = s.cost.normalized(mt0)

    training = case_metrics(s.law, s.cost, s.training, design.lam)  # on the training cost's integrator
    bounds = design_bounds(design)
    loss = make_objective(param, model, s.objective, case_cost=simulated_cost(training, cost), cases=s.train,
                          h2_channels=tuple(c for c in design.gamma if c not in bounds), bounds=bounds,
                          lam0=design.lam)
    if param is not inner:
        loss = certified_objective(param, loss, s.certification.mu)
    config = RefineConfig(optimizer=s.optimizer.describe(), cases=s.cases, simulation=describe_simulation(s.simulation),
                          objective=s.objective, certification=s.certification, law=describe_law(s.law),
                          lam=None if s.lam is None else TrainLam(box=(float(inner.lo), float(inner.hi))),
                          plant=type(s.plant).__name__, cost=describe_cost(cost))
    # a checkpoint belongs to the run of these settings (and these initial gains and caps)
    fingerprint = {k: v for k, v in _flat(config.to_dict()).items() if k not in ("cases.heldout", "cases.heldout_seed")}
    fingerprint["K0"] = float(np.sum(np.abs(design.K)))
    if param is not inner:
        fingerprint["caps"] = ",".join(f"{c}={v!r}" for c, v in zip(param.channels, param.caps(), strict=True))
    if region_start is not None:
        fingerprint["region"] = "carried"
    return _Problem(param, inner, loss, control, batch, cost, K0, S0, mt0, cert_before, config, fingerprint,
                    region_start, region_note)


@eqx.filter_jit
def _readout(inner: AbstractParametrization, theta, A, B1):
    """(K, S, G, Y, H, L, F) of the inner parametrization at theta (gains, surfaces, slack,
    free entries) in one compiled call, module-level: the start's gains and the trained
    point's share it (a certified run reads its inner entries, theta.free), and op by op
    the gains' solve and the surfaces' pseudo-inverse were a few dozen small compiles."""
    return (inner.gains(theta), inner.surfaces(theta, A, B1), *inner.slack(theta), *inner.free(theta))


def _certified_steps(s: _Setup, param) -> CertifiedSteps:
    """The loop's control of a certified run (the line search inside `param`'s barrier set)."""
    return CertifiedSteps(param, project_updates=s.certification.project, max_halvings=s.certification.max_halvings)


def _start_feasible(s: _Setup, param) -> bool:
    """Whether param's start point is strictly inside the barrier's set: the loop's own
    compiled feasibility test (loop.compiled_feasible) on the control the loop will get, so
    the loop finds it compiled (op by op, the Cholesky factors were about a hundred small
    compiles)."""
    return bool(compiled_feasible(_certified_steps(s, param), param.init()))


def _class(cfg) -> dict:
    """{"relaxation": ..., "lyapunov": ...} of a Certified config's carried class, only the
    ones given ({}: every ordered pair, common X)."""
    return {k: getattr(cfg, k) for k in ("relaxation", "lyapunov") if getattr(cfg, k, None) is not None}


def _class_start(s: _Setup, model, K0, caps: dict, cls: dict) -> Certificate:
    """The start gains' certificate in the carried class (the barrier's start point); each
    capped channel's gamma must be at or below its cap (ValueError naming `certification`)."""
    try:
        cert = certify_fixed(model, np.asarray(K0), s.design, solver=s.solver, **cls)
    except DesignError as e:
        raise ValueError(f"certification: the starting gains have no certificate of the class {cls}: {e}") from None
    for c, cap in caps.items():
        if not cert.gamma.get(c, np.inf) <= cap:
            raise ValueError(f"certification: channel {c!r}: the class {cls} certifies {cert.gamma.get(c)} at the "
                             f"start, above its cap {cap:.6g}")
    return cert


def _start_region(s: _Setup, model, K0):
    """(the region certificate the steps carry, or None; a line saying what happens to the
    region): None, None when the design asks no region; the fixed-gain analysis of the
    start gains (synthesis.region.certify_region, a peak bound at the start certificate's
    decay rate alpha) when it verifies and `Certified.region` is on; otherwise None and the
    reason it is dropped."""
    req = s.design.spec.region
    if req is None:
        return None, None
    if not s.certification.region:
        return None, "dropped: not carried through the steps (Certified(region=False)); the final gains are re-checked"
    from ..synthesis.region import certify_region

    dist = req.disturbance
    start = s.design.certificate.region
    if dist is not None and dist.kind == "peak" and dist.alpha is None and start is not None:
        req = dataclasses.replace(req, disturbance=dataclasses.replace(dist, alpha=float(start.alpha)))
    rc = certify_region(model, K0, req, solver=s.solver, bisect=False)
    if not rc.verified:
        return None, ("dropped: the start gains have no certified region of validity ("
                      + "; ".join(rc.reasons) + "), so the steps cannot carry one")
    return rc, "carried: every accepted step keeps an invariant ellipsoid inside the region (region barrier)"


def _flat(d: dict, prefix: str = "") -> dict:
    """{"a.b": leaf} of a nested dict."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _metrics(s: _Setup):
    """(batch_metrics(K, S, cases[, lam]), case_metrics): the cost's metrics of the law at
    gains (K, S) (and lambda: None, the design's) on one case on the adaptive solve (a
    `simulated.CaseMetrics`), and over a batch by the module-level compiled
    `simulated.batch_metrics`: the law, the cost, the config and lambda are its arguments,
    so another design of the same shapes compiles nothing new."""
    cm = case_metrics(s.law, s.cost, s.simulation, s.design.lam)

    def batch(K, S, cs, lam=None):  # lambda always an argument: fixed and trained runs share one compile
        return batch_metrics(cm, K, S, cs, jnp.asarray(float(s.design.lam if lam is None else lam), dtype=jnp.float64))

    return batch, cm


def _solve(s: _Setup, p: _Problem, progress: bool, callback) -> LoopResult:
    """The optimizer loop (loop.adam_loop) from the start, with the problem's control."""
    return adam_loop(p.loss, p.param.init(), s.optimizer, seed=s.cases.seed, fingerprint=p.fingerprint,
                     progress=progress, callback=callback, control=p.control)


class _Trained(NamedTuple):
    """The returned point: gains, surfaces, slack, free entries (re-derived at a trained
    lambda), the lambda the law used (None: the design's), the design whose lambda, M, N
    the gains use, the refined design's spec extras, whether a step improved, and the gains
    as the JAX maps gave them (what the law ran with, K_jax; K is re-derived at a trained
    lambda)."""

    K: object
    S: object
    G: object
    Y: object
    H: object
    L: object
    F: object
    lam: float | None
    at: Design
    extra: dict
    improved: bool
    K_jax: object


def _trained(s: _Setup, p: _Problem, res: LoopResult, notes: list) -> _Trained:
    """What the loop returned, read by the parametrization, with the notes on why."""
    design, param, theta = s.design, p.param, res.best_theta
    A, B1 = s.model.A, s.model.B1
    th_free = theta if param is p.inner else theta.free
    K1, S1, G1, Y1, H1, L1, F1 = _readout(p.inner, th_free, A, B1)
    if res.stopped:
        notes.append(f"stopped early: {res.stopped}")
    improved = res.best_step is not None and res.best_step > 0
    if res.best_step is None:
        notes.append("no step could be certified: returning the starting design"
                     if param is not p.inner else "no step was accepted: returning the starting design")
    elif not improved:
        notes.append("no step improved the training objective: returning the starting design")
    extra = {"refine": {"from_gamma": dict(design.gamma), "steps": int(s.optimizer.steps), "seed": int(s.cases.seed)}}
    if s.lam is None:
        return _Trained(K1, S1, G1, Y1, H1, L1, F1, None, design, extra, improved, K1)
    lam1 = float(p.inner.lam(th_free))
    M_jax, N0 = p.inner.bases(th_free)
    M1n, N1n, H1n, K1n, G1n, Y1n, err = rederive(design, s.model, lam1, H1, L1, F1, M_jax, N0)
    kdiff = float(np.max(np.abs(K1n - np.asarray(K1))) / max(np.max(np.abs(K1n)), 1e-300))
    if not (err <= 1e-8 and kdiff <= 1e-8):
        notes.append(f"lambda re-derivation: the NumPy maps differ from the JAX ones (M H {err:.1e}, "
                     f"K {kdiff:.1e}, relative)")
    extra["refine"].update({"lam_from": float(design.lam), "lam": lam1, "lam_box": [float(p.inner.lo), float(p.inner.hi)],
                            "rederive_rel_diff": max(err, kdiff)})
    at = dataclasses.replace(design, gains=dataclasses.replace(design.gains, lam=lam1, M=M1n, N=N1n))
    return _Trained(K1n, S1, G1n, Y1n, H1n, L1, F1, lam1, at, extra, improved, K1)


def _compare(s: _Setup, p: _Problem, tr: _Trained, cs: Cases, before=None, **where) -> Comparison:
    """Before / after summaries on `cs` (the adaptive solve); `before`: the LMI design's
    metrics on them if known."""
    out = {}
    for tag, (K, S) in (("before", (p.K0, p.S0)), ("after", (tr.K_jax, tr.S))):
        if tag == "before" and before is not None:
            mt = before
        elif s.lam is not None:
            mt = p.batch_metrics(K, S, cs, s.design.lam if tag == "before" else tr.lam)
        else:
            mt = p.batch_metrics(K, S, cs)
        out[tag] = summarize(mt, jax.vmap(p.cost.from_metrics)(mt), p.cost.names)
    return Comparison(**out, **where)


def _recertify(s: _Setup, p: _Problem, tr: _Trained, res: LoopResult, notes: list):
    """(refined design, CertificateComparison, CertifiedRun or None, SDP solves): the refined
    gains certified by the analysis SDP (recertify.refined_design); a certified run's
    carried certificate checked in NumPy and kept where the SDP's is above a cap."""
    design, model = s.design, s.model
    cert_before = p.cert_before
    if cert_before is None:
        try:
            cert_before = certify_fixed(model, np.asarray(p.K0), design, solver=s.solver)
        except DesignError as e:
            cert_before = Certificate.uncertified(f"analysis of the initial gains found no point: {e}")
    cls = _class(s.certification)
    new = refined_design(model, tr.at, tr.K, tr.G, tr.Y, tr.H, tr.L, tr.F, solver=s.solver, extra_spec=tr.extra,
                         **cls)
    n_sdp = sdp_solves(cert_before) + sdp_solves(new.certificate)
    crun = None
    if p.param is not p.inner:
        new, crun = _certified_after(model, tr.at, new, p.param, res.best_theta, res, s.certification, notes,
                                     p.region_start, p.region_note)
    after = new.certificate
    certificate = CertificateComparison(
        before=GainsCheck(gamma=cert_before.gamma, verified=cert_before.verified, reasons=tuple(cert_before.reasons)),
        after=GainsCheck(gamma=dict(new.gamma), verified=bool(new.verified), reasons=tuple(new.reasons),
                         within_bounds={c: ch.within_bound for c, ch in after.channels.items() if ch.bound is not None}),
        design_lmi_gamma=dict(design.gamma), design_verified=bool(design.verified))
    return new, certificate, crun, n_sdp


def sdp_solves(cert: Certificate) -> int:
    """SDP solves behind a fixed-gain certificate (design.certify_gains): one per channel per
    solver attempt (`Auto` may try two), plus each back-off re-solve its note records."""
    out = cert.solver
    if out is None or not cert.channels:
        return 0
    return len(cert.channels) * max(1, len(getattr(out, "attempts", ()) or ())) + str(out.note or "").count("backoff")


def _certified_after(model, design: Design, new: Design, cparam, theta, res, cfg: Certified, notes: list,
                     region_start=None, region_note=None):
    """The returned design of a certified run and its `CertifiedRun`: the carried
    certificate checked in NumPy on the returned gains; the analysis SDP's certificate
    kept when it verifies within every cap, else the carried one (when it verifies). A
    carried region is checked in NumPy on the returned gains too, and it replaces the
    re-derived region (the fixed-gain analysis) when that one does not verify."""
    K = np.asarray(new.K)
    new, region = _region_after(model, K, new, cparam, theta, res, region_start, region_note, notes)
    cls = _class(cfg)
    carried = check_carried(model, K, cparam, theta, **cls)
    caps = dict(zip(cparam.channels, (float(v) for v in cparam.caps()), strict=True))
    sdp = new.certificate
    sdp_ok = bool(new.verified) and all(c in sdp.gamma and sdp.gamma[c] <= caps[c] for c in caps)
    source = "analysis SDP (gains fixed)"
    if not sdp_ok:
        over = {c: sdp.gamma.get(c) for c in caps if c not in sdp.gamma or sdp.gamma[c] > caps[c]}
        msg = (f"the analysis SDP's re-certification is not within the caps ({over}; verified "
               f"{bool(new.verified)})")
        if all(v["ok"] for v in carried.values()):
            cert = _carried_certificate(model, design, K, carried, cparam, theta, sdp, **cls)
            if cert.verified:
                new = dataclasses.replace(new, certificate=cert)
                source = "carried (X, Z) of the certified refinement, checked in NumPy"
                msg += "; the returned design carries the refinement's own certificate instead"
        notes.append(msg)
    g = np.asarray(res.recorded)[:, :len(caps)]
    run = CertifiedRun(caps=caps, mu=float(cfg.mu), gamma={c: g[:, k].tolist() for k, c in enumerate(caps)},
                       barrier=np.asarray(res.recorded)[:, len(caps)].tolist(), final=carried, source=source,
                       region=region, relaxation=str(cfg.relaxation or EveryPair()),
                       lyapunov=str(cfg.lyapunov or Common()))
    return new, run


def _region_after(model, K, new: Design, cparam, theta, res, region_start, region_note, notes: list):
    """(design, the run's region record or None). With a carried region: its NumPy check on
    the returned gains (capped.check_carried_region); when the re-derived region of `new`
    does not verify and the carried one does, the design holds the carried one."""
    if region_note is None:
        return new, None
    out = {"carried": region_start is not None, "note": region_note}
    if region_start is None:
        return new, out
    rc = check_carried_region(model, K, cparam, theta, region_start)
    rec = np.asarray(res.recorded)
    out.update({"face_ratio": rec[:, rec.shape[1] - 1].tolist(), "final_verified": bool(rc.verified),
                "final_face_ratios": list(rc.face_ratios), "final_set_values": list(rc.set_values),
                "final_decay_margin": float(rc.decay_margin), "source": "re-derived (fixed-gain analysis SDP)"})
    sdp = new.certificate.region
    if (sdp is None or not sdp.verified) and rc.verified:
        new = dataclasses.replace(new, certificate=dataclasses.replace(new.certificate, region=rc))
        out["source"] = "carried (X_region, mu) of the certified refinement, checked in NumPy"
        notes.append("the re-derived region of validity does not verify; the returned design carries the "
                     "refinement's own region certificate instead")
    elif not rc.verified:
        notes.append("the carried region fails its NumPy check on the returned gains: " + "; ".join(rc.reasons))
    return new, out


def _carried_certificate(model, design: Design, K, carried: dict, cparam, theta, sdp: Certificate,
                         relaxation=None, lyapunov=None) -> Certificate:
    """The certificate assembled from the carried (X, Z, gamma) of the capped channels (and
    the SDP's point for the others: peak channels and the input bound as the SDP certified
    them), by the design layer's one assembly (design.certificate)."""
    from ..synthesis import SolverOutcome, certificate
    from ..synthesis.certify import analysis_margins

    sys = as_system(model)
    X, Z = cparam.points(theta)
    gam = {c: v["gamma"] for c, v in carried.items()}
    peak = tuple(design.spec.peak or ())
    for c, ch in sdp.channels.items():
        if c not in gam and ch.X is not None:
            X[c], gam[c] = ch.X, ch.solver_gamma
            if c not in peak:
                Z[c] = ch.Z
    relaxation, lyapunov = relaxation or EveryPair(), lyapunov or Common()
    margins = analysis_margins(sys, K, X, Z, {c: g for c, g in gam.items() if c not in peak}, relaxation, lyapunov)
    out = SolverOutcome(solver="certified refinement (carried point)", status="optimal", iterations=0,
                        solve_seconds=0.0, wall_seconds=0.0, note="no SDP: the refinement's own (X, Z) at these gains")
    cert = certificate(sys, K, gam, margins, out, lam=design.lam, lemma3_required=True,
                       bounds=dict(design.spec.bounds), X=X, Z=Z, pairs=isinstance(relaxation, EveryPair),
                       peak=peak, input_bound=sdp.input_bound, relaxation=relaxation, lyapunov=lyapunov)
    return dataclasses.replace(cert, surfaces=sdp.surfaces, cond_G=sdp.cond_G, region=sdp.region)
