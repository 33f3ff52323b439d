"""Algorithm 1, steps 1-8, as one call: model + lam + specification -> certified `Design`.

Step 1: structured G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eqs. (48)-(50)).
Steps 2-3: the H2 SDP, one channel (eqs. (33)-(35)) or several (eqs. (44)-(47), (51)).
Steps 4-7: K_j = Y_j G_j^-1 (eq. (51)) and the sliding gains S_j (eqs. (56)-(59), exact
left eigenvectors and eq. (58) with the normalization B1_j' P_j B1_j = I).
Step 8: the a-posteriori certificate (certify.certify_design).

Our gammas against the paper's (13.4741, 2.7982, 7.71), with the specification behind
each, are computed by `tsfm-jax reproduce` (REPORT.md); why they differ is listed in
docs/READING.md (Example 1: cheap control unless the effort channel is bounded;
Example 2: the one-channel problem is degenerate, and the scales differ).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping

import numpy as np

from ._certificate import SurfaceCheck
from ._errors import DesignError
from ._gains import Gains
from ._peak_spec import check_peak_spec
from ._result import Design, FailedDesign
from ._specification import Specification, design_inputs
from ._system import as_system, check_channels, check_lam
from .certify import certify_design
from .eigenstructure import gains_from_slack, null_basis
from .h2 import EPS, DesignProblem
from .sliding import sliding_lmi, surfaces_from_gains
from .solver import AbstractSDPSolver, Auto, as_solver, deprecated_options


def default_channels(sys, channels, bounds):
    """Objective channels: as given, or the model's only channel; else ValueError."""
    if channels is not None:
        return (channels,) if isinstance(channels, str) else tuple(channels)
    if bounds:
        free = tuple(c for c in sys.channels if c not in bounds)
        if len(free) == 1:
            return free
    if len(sys.channels) == 1:
        return tuple(sys.channels)
    raise ValueError(f"channels: the model has several channels {tuple(sys.channels)}; "
                     f"choose the objective channel(s) (and optionally bounds for others)")


def model_peak_marks(model) -> tuple[str, ...]:
    """The channels a model marks as peak channels: a plant's or TSModel's channels with
    `peak=True` (a model file's "peak": true), a mapping's "peak" list; () otherwise."""
    if isinstance(model, Mapping):
        v = model.get("peak") or ()
        return (v,) if isinstance(v, str) else tuple(v)
    ts = getattr(model, "ts_model", None)
    if callable(ts):
        model = ts()
    chans = getattr(model, "all_channels", None)
    if not callable(chans):
        return ()
    return tuple(ch.name for ch in chans() if getattr(ch, "peak", False))


def peak_inputs(model, sys, channels, bounds, kw, relaxed) -> tuple:
    """(peak names, u_max | None, InitialSet | None) of a design call: `kw`'s (call and
    spec), else the model's peak marks among the specified channels; the initial set
    defaults to a plant's `initial_set()` when an input bound is asked for."""
    peak = kw.get("peak")
    if peak is None:
        used = set(channels) | set(bounds)
        peak = tuple(c for c in model_peak_marks(model) if c in used)
    input_bound, iset = kw.get("input_bound"), kw.get("initial_set")
    if input_bound is not None and iset is None:
        hook = getattr(model, "initial_set", None)
        if callable(hook):
            iset = hook()
    return check_peak_spec(sys, channels, bounds, peak, input_bound, iset, relaxed)


def _check_problem(problem: DesignProblem, sys, channels, bounds, form, structured, peak=(), input_bound=None):
    if not isinstance(problem, DesignProblem):
        raise ValueError(f"problem: expected a DesignProblem, got {type(problem).__name__}")
    same = all(np.array_equal(getattr(problem.sys, k), getattr(sys, k)) for k in ("A", "B1", "B2", "C", "D"))
    if not same or problem.sys.channels != sys.channels:
        raise ValueError("problem: was built for a different model")
    if problem.channels != tuple(channels) or set(problem.bounds) != set(bounds):
        raise ValueError(f"problem: was built for objective {problem.channels} and bounded "
                         f"{tuple(problem.bounds)}, not {tuple(channels)} and {tuple(bounds)}")
    if problem.form != form or problem.structured != bool(structured):
        raise ValueError(f"problem: was built for form={problem.form!r}, structured="
                         f"{problem.structured}, not form={form!r}, structured={structured}")
    if set(problem.peak) != set(peak) or problem.input_bound != input_bound:
        raise ValueError(f"problem: was built for peak channels {problem.peak} and input bound "
                         f"{problem.input_bound}, not {tuple(peak)} and {input_bound}")


def design(model, lam, objective=None, bounds=None, *, spec: Specification | None = None,
           solver: AbstractSDPSolver = Auto(),
           form: str | None = None, structured: bool | None = None, relaxed: bool | None = None, scaling="auto",
           problem: DesignProblem | None = None, n_random: int = 32, with_sliding_lmi: bool = True,
           eps: float | None = None, progress: bool | None = False, peak=None, input_bound=None,
           initial_set=None, peak_beta: float | None = None, peak_dilation=None, peak_steps: int = 3,
           **solver_opts) -> Design:
    """Algorithm 1 steps 1-8 (see module docstring) -> `Design` (all arrays unscaled).

    model: a TSModel, an AbstractPlant (its `ts_model()`), or a mapping A, B1, B2, C, D.
    lam: the sliding pole (< 0, a controllable mode of every (A_j, B1_j)).
    objective: objective channel names (default: the model's only channel, or the only
    channel not in `bounds`). bounds: {channel: bound on its gamma}. spec: a
    `Specification` (e.g. `plant.design_spec()`; also accepted in place of `objective`)
    giving the objective, bounds, form, structured, relaxed and eps at once; a keyword
    that disagrees with it is a ValueError. The keyword `channels=` (for `objective`) and a
    {"channels", "bounds"} dict for `spec` are deprecated aliases (tsfm_jax._aliases).
    form: "dilated" (Lemma 2 (c), eq. (33), the default) or "common" (Lemma 2 (b);
    unstructured only, `relaxed` for Phi_ij + Phi_ji). structured=False is the plain PDC H2 baseline; lam
    then only enters the sliding gains, whose residual shows Lemma 3 does not hold.
    problem: a DesignProblem built with the same model and specification, re-solved at
    this lam (DPP: no recompilation); `bounds` values may differ from its build values.
    eps: strictness margin of the LMIs (default h2.EPS).
    peak: channel names (objective or bounded) measured by their component-wise
    energy-to-peak gain sup_t |z_k(t)| / ||w||_2 (x(0) = 0) instead of the squared H2
    norm; their gamma and bound are the gain itself (docs/METHOD.md section 12). Default:
    the spec's, else the channels the model marks `peak` (()) to turn the marks off).
    input_bound: u_max (one number, or one per input): certify |u_k(t)| <= u_max_k for
    the PDC law u = sum_j h_j K_j x from every state of `initial_set` (an
    `core.initial_set.InitialSet`; default: the plant's `initial_set()`), w = 0.
    peak_beta, peak_steps, peak_dilation (form (c) only; docs/METHOD.md section 12): the
    row blocks of the peak channels and the input bound use F' G_j + G_j' F - F' X F <=
    G_j' X^-1 G_j with F = peak_beta I (default 1 / (1 + |lam|)) and then up to
    `peak_steps` re-solves with F = X^-1 G_j of the last point (each re-solve keeps the
    last point feasible); their decay blocks use the dilation time scale s, the first of
    `peak_dilation` (a number or a sequence; default (|lam|/2, |lam|/8, 1)) that gives a point.
    progress: one line per stage (build, solve, surfaces and certificate) with elapsed
    times. False (the default, for library use): never; None: on a terminal outside CI
    only (what `tsfm-jax design` passes); True: on a terminal or not (silent only where the
    CI or TSFM_QUIET environment variable is set), with the solver's own iteration
    log (the solver object's verbose=True, where it has that option).

    Raises ValueError on bad input (before any solver runs) and DesignError when the
    solver returns no point (message "infeasible: <specification> ..." etc.). A point
    with status optimal_inaccurate is returned with that status; it is `verified` only if
    every a-posteriori check holds on its numbers (the certificate is the check of the
    returned point, not the solver's own accuracy claim; `certificate.solver.optimal`
    records the latter). `Design.reasons` names every failed check.

    solver: an `AbstractSDPSolver` (solver.py): `Auto()` (default), `Clarabel()`, `IPM()`,
    `SCS()`, or a subclass of your own. `Auto` solves with its `small` solver (Clarabel)
    below its `threshold` of PSD cone dimension (`problem.conic_dimension`), `large` (IPM)
    from it, and, when that solve raises DesignError or its point is not verified,
    re-solves with the other solver and returns that design if it verifies. If neither
    verifies, the design with fewer failed clauses is returned (the first on a tie),
    unverified; if neither returns a point, DesignError names both. The certificate's
    `solver` outcome records who produced the point (`.solver`), `requested="auto"`,
    `attempts` (each solve: solver, status, verified, reasons or error), `fell_back`, and
    a `note` saying what happened; `seconds["total"]` includes every attempt. The sliding
    surfaces of eq. (58) are solved with the same solver object. solver_opts: deprecated
    (set the options on the solver object); with `Auto` they go to both solvers.
    """
    t0 = time.perf_counter()
    from .._progress import Stages, enabled

    st = Stages(quiet=not enabled(None if progress is None else not progress), prefix="design: ")
    objective, bounds, kw = design_inputs("design", objective, bounds, spec, solver_opts, form=form,
                                          structured=structured, relaxed=relaxed, eps=eps, peak=peak,
                                          input_bound=input_bound, initial_set=initial_set)
    solver = deprecated_options(as_solver(solver), "design", solver_opts)
    if progress is True:
        try:
            solver = solver.with_options(verbose=True)
        except TypeError:  # a solver of the user's own without a verbose option
            pass
    form, eps = kw["form"] or "dilated", kw["eps"]
    structured = True if kw["structured"] is None else kw["structured"]
    relaxed = bool(kw["relaxed"])
    sys = as_system(model)
    lam = check_lam(lam, sys)
    channels = default_channels(sys, objective, bounds)
    channels, bounds = check_channels(sys, channels, bounds)
    peak, input_bound, initial_set = peak_inputs(model, sys, channels, bounds, kw, relaxed)
    if problem is None:
        tb = time.perf_counter()
        with st("build the LMIs"):
            problem = DesignProblem(sys, channels, bounds, form=form, structured=structured,
                                    relaxed=relaxed, scaling=scaling, eps=EPS if eps is None else eps,
                                    peak=peak, input_bound=input_bound, initial_set=initial_set)
        build = time.perf_counter() - tb
    else:
        _check_problem(problem, sys, channels, bounds, form, structured, peak, input_bound)
        build = 0.0
    if peak_beta is None:
        peak_beta = 1.0 / (1.0 + abs(lam))
    elif not (np.isfinite(float(peak_beta)) and float(peak_beta) > 0):
        raise ValueError(f"peak_beta: must be finite and > 0, got {peak_beta}")
    if peak_dilation is None:
        peak_dilation = tuple(dict.fromkeys((abs(lam) / 2, abs(lam) / 8, 1.0)))
    peak_opts = {"beta": float(peak_beta), "tangent_steps": int(peak_steps), "dilation": peak_dilation}
    args = (sys, problem, lam, channels, bounds, structured, n_random, with_sliding_lmi, st, t0, build, solver,
            peak_opts)
    d, outcome = solver.run(lambda s: (x := _solve_certify(*args, s), x.certificate.solver, x.reasons),
                            problem.conic_dimension, say=st.say)
    if outcome is d.certificate.solver:
        return d
    cert = dataclasses.replace(d.certificate, solver=outcome)
    seconds = {**d.seconds, "total": time.perf_counter() - t0, "attempts": len(outcome.attempts)}
    return d.replace(certificate=cert, seconds=seconds)


def _solve_certify(sys, problem, lam, channels, bounds, structured, n_random, with_sliding_lmi, st, t0, build,
                   sliding_solver: AbstractSDPSolver, peak_opts: dict, solver: AbstractSDPSolver) -> Design:
    """Steps 2-8 with one solver on a built `problem` (eq. (58) with `sliding_solver`, the
    caller's: `Auto` sends those tiny SDPs to its small solver)."""
    with st(f"solve at lambda = {lam:g} ({solver.name}, {problem.n_psd} PSD blocks)"):
        out = problem.solve(lam if structured else None, solver=solver, bounds=bounds or None, **peak_opts)
    sc = problem.scaling
    G, Y = sc.unscale_gy(out["G"], out["Y"])
    X = {c: sc.unscale_x(x) for c, x in out["X"].items()}
    Z = out["Z"]
    X_input = sc.unscale_x(out["X_input"]) if "X_input" in out else None
    K = gains_from_slack(G, Y)
    m = sys.m
    if structured:
        M, N = null_basis(sys.A, sys.B1, lam)
        H = np.linalg.pinv(M) @ G[:, :, :m]  # H_j = M_j^+ V_j (M_j has full column rank)
        L, F = G[:, :, m:], Y[:, :, m:]
    else:
        M = N = H = L = F = None
    tc = time.perf_counter()
    st.say("sliding surfaces and a-posteriori certificate")
    S, res = surfaces_from_gains(sys.A, sys.B1, K, lam)
    S_lmi, res_lmi, st_lmi = None, None, ()
    if with_sliding_lmi:
        try:
            S_lmi, res_lmi, st_lmi = sliding_lmi(sys.A, sys.B1, K, lam, solver=sliding_solver)
        except DesignError as e:  # eq. (58) is a comparison with the paper, not a clause
            st_lmi = (f"no surface: {e}",)
    scale = [float(np.linalg.norm(sys.A[j] + sys.B1[j] @ K[j] - lam * np.eye(sys.n), 2)
                   * np.linalg.norm(S[j], 2)) for j in range(sys.r)]
    surfaces = SurfaceCheck(
        exact_residual=tuple(float(v) for v in res),
        exact_residual_rel=tuple(float(a / b) if b > 0 else float(a) for a, b in zip(res, scale, strict=True)),
        lmi_residual=None if res_lmi is None else tuple(float(v) for v in res_lmi), lmi_status=tuple(st_lmi))
    bound_values = {c: problem.bound_value(c) for c in problem.bounds}
    cert = certify_design(sys, problem.form, K, G, X, Z, out["gamma"], lam, out["outcome"],
                          structured=structured, relaxed=problem.relaxed, bounds=bound_values,
                          n_random=n_random, surfaces=surfaces, peak=problem.peak, X_input=X_input,
                          input_bound=problem.input_bound, initial_set=problem.initial_set)
    tcert = time.perf_counter() - tc
    st.say(f"certificate done in {tcert:.1f} s: "
           + ("verified" if cert.verified else "NOT verified: " + "; ".join(cert.reasons)))
    comp = out["seconds"]["compile"]
    seconds = {"build": build, "compile": comp, "solve": out["seconds"]["solve"],
               "solve_wall": out["seconds"]["wall"], "certify": tcert,
               "total": time.perf_counter() - t0, "recompiled": bool(out["seconds"]["first_solve"])}
    spec = Specification(
        objective=tuple(channels), bounds=bound_values, form=problem.form, structured=bool(structured),
        relaxed=problem.relaxed, scaling=(sc.t, sc.tu), eps=problem.eps, text=problem.spec_text(lam),
        extra={"n_psd": problem.n_psd, "iterations": out["iterations"],
               **({"peak_beta": peak_opts["beta"], "peak_dilation": out.get("dilation"),
                   "peak_solves": out.get("tangent_solves", 1)}
                  if problem.form == "dilated" and (problem.peak or problem.input_bound) else {}),
               "gamma_meaning": "bound on the squared H2 norm w -> z of every frozen membership"
               + ("; for the peak channels the energy-to-peak gain sup_t |z_k(t)| / ||w||_2 itself (not squared), "
                  "every row k" if problem.peak else "")},
        peak=problem.peak, input_bound=problem.input_bound, initial_set=problem.initial_set)
    gains = Gains(lam=lam, K=K, S=S, S_lmi=S_lmi, G=G, Y=Y, M=M, N=N, H=H, L=L, F=F)
    return Design(spec=spec, gains=gains, certificate=cert, seconds=seconds)


def design_sweep(model, lams, objective=None, bounds=None, *, spec: Specification | None = None,
                 problem: DesignProblem | None = None, progress: bool | None = None,
                 **kwargs) -> list[Design | FailedDesign]:
    """`design` at each lam of `lams` on ONE compiled DesignProblem (DPP re-solves);
    objective, bounds, spec and the keywords as in `design`.

    A lam whose solve raises DesignError (or ValueError, e.g. an uncontrollable mode of
    one rule) gives a FailedDesign entry recording the error; the others are kept.
    progress: a bar over the lambdas (None: on a terminal outside CI; False: never)."""
    objective, bounds, kw = design_inputs("design_sweep", objective, bounds, spec, kwargs,
                                          **{k: kwargs.pop(k, None) for k in ("form", "structured", "relaxed",
                                                                               "eps", "peak", "input_bound",
                                                                               "initial_set")})
    kwargs.update({k: v for k, v in kw.items() if v is not None})
    sys = as_system(model)
    channels = default_channels(sys, objective, bounds)
    channels, bounds = check_channels(sys, channels, bounds)
    peak, input_bound, initial_set = peak_inputs(model, sys, channels, bounds, kw, bool(kwargs.get("relaxed")))
    kwargs.update(peak=peak, input_bound=input_bound, initial_set=initial_set)
    if "solver" in kwargs:  # once here, not once per lambda
        kwargs["solver"] = as_solver(kwargs["solver"])
    lams = [float(v) for v in np.atleast_1d(np.asarray(lams, dtype=float))]
    for v in lams:
        check_lam(v)  # sign/finiteness up front; mode checks per lam below
    if problem is None:
        problem = DesignProblem(sys, channels, bounds, form=kwargs.get("form", "dilated"),
                                structured=kwargs.get("structured", True),
                                relaxed=kwargs.get("relaxed", False), scaling=kwargs.get("scaling", "auto"),
                                eps=EPS if kwargs.get("eps") is None else kwargs["eps"], peak=peak,
                                input_bound=input_bound, initial_set=initial_set)
    out = []
    from .._progress import bar

    for v in bar(lams, desc="lambda sweep", unit="lambda", quiet=None if progress is None else not progress):
        try:
            out.append(design(sys, v, channels, bounds, problem=problem, progress=False, **kwargs))
        except (DesignError, ValueError) as e:
            out.append(FailedDesign(lam=v, error=str(e), status=getattr(e, "status", "value_error")))
    return out


def pdc_h2(model, lam, objective=None, bounds=None, *, spec: Specification | None = None, form: str = "common",
           **kwargs) -> Design:
    """The plain PDC H2 baseline (no eigenstructure): `design(..., structured=False)`.
    form "common" (Lemma 2 (b)) or "dilated" (Lemma 2 (c)); lam only sets S. spec: as in
    `design`, of which only the objective and bounds are used (the form is this one's)."""
    objective, bounds, _ = design_inputs("pdc_h2", objective, bounds, spec, kwargs)
    return design(model, lam, objective, bounds, form=form, structured=False, **kwargs)
