"""Algorithm 1, steps 1-7, and the certificate as one call: model + lam + specification -> certified `Design`.

Step 1: structured G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eqs. (48)-(50)).
Steps 2-3: the H2 SDP, one channel (eqs. (33)-(35)) or several (eqs. (44)-(47), (51)).
Steps 4-7: K_j = Y_j G_j^-1 (eq. (51)) and the sliding gains S_j (eqs. (56)-(59), exact
left eigenvectors and eq. (58) with the normalization B1_j' P_j B1_j = I).
Then the a-posteriori certificate (certify.certify_design; not a step of the paper's Algorithm 1,
whose steps 8-12 are the laws).

Our gammas against the paper's (13.4741, 2.7982, 7.71), with the specification behind
each, are computed by `tsfm-jax reproduce` (REPORT.md); why they differ is listed in
docs/READING.md (Example 1: cheap control unless the effort channel is bounded;
Example 2: the one-channel problem is degenerate, and the scales differ).
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import json
import time

import numpy as np

from ._errors import DesignError
from ._gains import Gains
from ._relax import constant_if_needed
from ._result import Design, FailedDesign
from ._specification import Specification, default_spec, resolve
from ._system import as_system, check_lam
from .certify import certify_design
from .eigenstructure import gains_from_slack, null_basis, structured_slack
from .h2 import EPS, DesignProblem
from .input_bound import design_input_bound_fallback
from .region import region_check_of
from .sliding import surface_record
from .solver import AbstractSDPSolver, Auto, as_solver


def design(model, lam, spec: Specification | None = None, *, solver: AbstractSDPSolver = Auto(),
           progress: bool | None = False) -> Design:
    """Algorithm 1 steps 1-7 and the certificate (see module docstring) -> `Design` (all arrays unscaled).

    model: a TSModel, an AbstractPlant (its `ts_model()`), or a mapping A, B1, B2, C, D.
    lam: the sliding pole (< 0, a controllable mode of every (A_j, B1_j)).
    spec: the `Specification`: objective channels, bounds, LMI form, structured, relaxation,
    lyapunov,
    eps, scaling, the peak limits (peak channels, input bound and initial set, the form
    (c) tangents and dilations) and the certificate's options (core/specification.py
    documents each field). None: the plant's `design_spec()` when the model has one, else
    `Specification()` (the model's only channel). What the spec leaves to the model is
    filled in from it: the objective (the only channel, or the only one not bounded), the
    peak channels (None: the channels the model marks `peak` among the specified ones) and
    the initial set of an input bound (None: the plant's `initial_set()`). structured=False
    is the plain PDC H2 baseline (`pdc_h2`); lam then only enters the sliding gains, whose
    residual shows Lemma 3 does not hold.

    solver: an `AbstractSDPSolver` (solver.py): `Auto()` (default), `Clarabel()`, `IPM()`,
    `SCS()`, or a subclass of your own; its options are its fields. `Auto` solves with
    its `small` solver (Clarabel) below its `threshold` of PSD cone dimension
    (`DesignProblem.conic_dimension`), `large` (IPM) from it, and, when that solve raises
    DesignError or its point is not verified, re-solves with the other solver and returns
    that design if it verifies. If neither verifies, the design with fewer failed clauses
    is returned (the first on a tie), unverified; if neither returns a point, DesignError
    names both. The certificate's `solver` outcome records who produced the point
    (`Design.solver_name`), `requested="auto"`, `attempts` (each solve: solver, status,
    verified, reasons or error), `fell_back`, and a `note` saying what happened;
    `seconds["total"]` includes every attempt. The sliding surfaces of eq. (58) are solved
    with the same solver object.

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
    records the latter). `Design.reasons` names every failed check. To solve one
    specification at many lams on one compiled SDP, use `design_sweep`.

    Re-use: the compiled SDP of the last `DESIGN_CACHE_SIZE` (model data, specification)
    pairs is kept, so a second `design` of the same model and specification (another lam or
    other bound values included; a re-run notebook cell) builds and compiles nothing and
    returns the same numbers as a fresh build (`seconds["build"]` ~0, `seconds["recompiled"]`
    False). Changed model arrays or a changed specification field build anew.
    `clear_design_cache()` frees them.
    """
    t0 = time.perf_counter()
    from .._progress import Stages, enabled

    st = Stages(quiet=not enabled(None if progress is None else not progress), prefix="design: ")
    solver = as_solver(solver)
    if progress is True:
        try:
            solver = solver.with_options(verbose=True)
        except TypeError:  # a solver of the user's own without a verbose option
            pass
    sys = as_system(model)
    spec = resolve(model, sys, spec)
    const = constant_if_needed(model, spec.lyapunov)
    lam = check_lam(lam, sys)
    tb = time.perf_counter()
    with st("build the LMIs"):
        problem = _problem(sys, spec, const)
    try:
        return _design_on(problem, spec, lam, solver, st, t0, time.perf_counter() - tb)
    except DesignError as e:
        if spec.input_bound is None or spec.form != "dilated":
            raise
        st.say("the form (c) input-bound design has no point: the design without it, gains fixed")
        return design_input_bound_fallback(design, model, sys, spec, lam, solver, e)


#: the SDPs `design` built, most recently used last: a second `design` of the same model
#: data and specification (another lam or bound values included: they are Parameters) re-uses
#: the compiled problem instead of building and compiling it again (`clear_design_cache`)
_PROBLEMS: collections.OrderedDict[str, DesignProblem] = collections.OrderedDict()
#: how many problems `_PROBLEMS` keeps (measured as the process's resident memory after the
#: first design: about 23 MB for Example 2's problem, about 100 MB for the 16-rule model's)
DESIGN_CACHE_SIZE = 4


def clear_design_cache() -> None:
    """Forget the SDPs `design` keeps for re-use (a later `design` builds and compiles again)."""
    _PROBLEMS.clear()


def _problem_key(sys, spec: Specification, const) -> str:
    """The model's data (A, B1, B2, C, D bytes, shapes, channels), the resolved spec with its
    bound values left out, and the premises' constancy, hashed."""
    h = hashlib.sha256()
    for k in ("A", "B1", "B2", "C", "D"):
        a = np.ascontiguousarray(getattr(sys, k), dtype=float)
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    d = spec.to_dict()
    d["bounds"] = sorted(d.get("bounds", {}) or {})
    h.update(repr(sys.channels).encode())
    h.update(json.dumps(d, sort_keys=True, default=repr).encode())
    h.update(repr(const).encode())
    return h.hexdigest()


def _problem(sys, spec: Specification, const) -> DesignProblem:
    """`DesignProblem(sys, spec)`, from `_PROBLEMS` when one was built for the same key."""
    key = _problem_key(sys, spec, const)
    problem = _PROBLEMS.pop(key, None)
    if problem is None:
        problem = DesignProblem(sys, spec, constant_premises=const)
    _PROBLEMS[key] = problem
    while len(_PROBLEMS) > DESIGN_CACHE_SIZE:
        _PROBLEMS.popitem(last=False)
    return problem


def _check_problem(problem: DesignProblem, sys, spec: Specification) -> None:
    """ValueError unless `problem` was built for the model `sys` and the structure of the
    resolved `spec` (its bound values may differ: they are Parameters)."""
    if not isinstance(problem, DesignProblem):
        raise ValueError(f"problem: expected a DesignProblem, got {type(problem).__name__}")
    same = all(np.array_equal(getattr(problem.sys, k), getattr(sys, k)) for k in ("A", "B1", "B2", "C", "D"))
    if not same or problem.sys.channels != sys.channels:
        raise ValueError("problem: was built for a different model")
    if problem.channels != tuple(spec.objective) or set(problem.bounds) != set(spec.bounds):
        raise ValueError(f"problem: was built for objective {problem.channels} and bounded "
                         f"{tuple(problem.bounds)}, not {tuple(spec.objective)} and {tuple(spec.bounds)}")
    mine = (problem.form, problem.structured, problem.relaxation, problem.lyapunov, problem.eps)
    theirs = (spec.form, spec.structured, spec.relaxation, spec.lyapunov, EPS if spec.eps is None else spec.eps)
    if mine != theirs:
        raise ValueError("problem: was built for form={!r}, structured={}, relaxation={}, lyapunov={}, eps={:g}, "
                         "not form={!r}, structured={}, relaxation={}, lyapunov={}, eps={:g}".format(*mine, *theirs))
    if spec.scaling is not None and not (np.array_equal(problem.scaling.t, spec.scaling[0])
                                         and np.array_equal(problem.scaling.tu, spec.scaling[1])):
        raise ValueError("problem: was built with another scaling than the spec's")
    iset = lambda v: None if v is None else repr(v.to_dict())  # noqa: E731
    if set(problem.peak) != set(spec.peak) or problem.input_bound != spec.input_bound \
            or iset(problem.initial_set) != iset(spec.initial_set):
        raise ValueError(f"problem: was built for peak channels {problem.peak}, input bound {problem.input_bound} "
                         f"and its initial set, not {tuple(spec.peak)}, {spec.input_bound} and the spec's")


def _design_on(problem: DesignProblem, spec: Specification, lam: float, solver: AbstractSDPSolver, st, t0: float,
               build: float) -> Design:
    """Steps 2-7 and the certificate at `lam` on a built `problem` for the resolved `spec` (its bound values,
    peak tangents and certificate options), with `solver`'s strategy (`Auto`: fall back)."""
    beta = 1.0 / (1.0 + abs(lam)) if spec.peak_beta is None else spec.peak_beta
    dilation = spec.peak_dilation or tuple(dict.fromkeys((abs(lam) / 2, abs(lam) / 8, 1.0)))
    # the form (c) row blocks need beta (G_j + G_j') - beta^2 X >= 0 at the first solve: a
    # default beta too large for the X an initial set needs leaves no point at all (issue 26's
    # flexible arm: beta = 1/6 infeasible for every u_max, 1/60 certified), so a default beta
    # is retried at 1/10 and 1/100 of itself before the error is raised
    retry = spec.peak_beta is None and problem.form == "dilated" and (problem.peak or problem.input_bound)
    betas = (beta, beta / 10, beta / 100) if retry else (beta,)
    errors = []
    for k, b in enumerate(betas):
        peak_opts = {"beta": float(b), "tangent_steps": spec.peak_steps, "dilation": dilation}
        try:
            d, outcome = solver.run(lambda s, o=peak_opts: (x := _solve_certify(problem, spec, lam, st, t0, build,
                                                                                solver, o, s),
                                                            x.certificate.solver, x.reasons),
                                    problem.conic_dimension, say=st.say)
            break
        except DesignError as e:
            errors.append((b, e))
            if k + 1 == len(betas):
                # the first error that says by how much the bounds fail (phase one), else the first
                b0, e = next(((v, x) for v, x in errors if "smallest achievable" in str(x)), errors[0])
                others = ", ".join(f"{v:.4g}" for v in betas if v != b0)
                raise DesignError(f"{e} (at peak_beta {b0:.4g}; no point either at {others})" if len(betas) > 1
                                  else str(e), status=e.status, spec=e.spec) from None
            st.say(f"no point with peak_beta {b:.4g}; retrying with {betas[k + 1]:.4g}")
    if outcome is not d.certificate.solver:
        cert = dataclasses.replace(d.certificate, solver=outcome)
        seconds = {**d.seconds, "total": time.perf_counter() - t0, "attempts": len(outcome.attempts)}
        d = d.replace(certificate=cert, seconds=seconds)
    if spec.alternations:  # the alternating gain and Lyapunov steps from this design (alternation.py)
        from .alternation import alternate

        d = alternate(problem.sys, d, lam, solver, solver, say=st.say)
    return d


def _solve_certify(problem: DesignProblem, spec: Specification, lam, st, t0, build, sliding_solver: AbstractSDPSolver,
                   peak_opts: dict, solver: AbstractSDPSolver) -> Design:
    """Steps 2-7 and the certificate with one solver on a built `problem` (eq. (58) with `sliding_solver`, the
    caller's: `Auto` sends those tiny SDPs to its small solver)."""
    sys, structured = problem.sys, problem.structured
    with st(f"solve at lambda = {lam:g} ({solver.name}, {problem.n_psd} PSD blocks)"):
        out = problem.solve(lam if structured else None, solver=solver, bounds=spec.bounds or None, **peak_opts)
    sc = problem.scaling
    G, Y = sc.unscale_gy(out.G, out.Y)
    X = {c: sc.unscale_x(x) for c, x in out.X.items()}
    Z = out.Z
    X_input = None if out.X_input is None else sc.unscale_x(out.X_input)
    m = sys.m
    if structured:
        # eq. (49) holds in the SDP's equality form (h2.py) only to the solver's tolerance, in its
        # basis form to the rounding of the scaled basis: project V_j onto range(M_j) of the
        # unscaled data (H_j = M_j^+ V_j, M_j has full column rank) and rebuild G_j, Y_j by
        # eq. (50), so that Lemma 3 holds for K = Y G^-1 to rounding; the certificate then checks the LMIs on these
        M, N = null_basis(sys.A, sys.B1, lam)
        H = np.linalg.pinv(M) @ G[:, :, :m]
        L, F = G[:, :, m:], Y[:, :, m:]
        G, Y = structured_slack(M, N, H, L, F)
    else:
        M = N = H = L = F = None
    K = gains_from_slack(G, Y)
    tc = time.perf_counter()
    st.say("sliding surfaces and a-posteriori certificate")
    S, S_lmi, surfaces = surface_record(sys.A, sys.B1, K, lam, spec.lmi_surfaces, sliding_solver)
    bound_values = {c: problem.bound_value(c) for c in problem.bounds}
    cert = certify_design(sys, problem.form, K, G, X, Z, out.gamma, lam, out.outcome,
                          structured=structured, relaxation=problem.relaxation, lyapunov=problem.lyapunov,
                          bounds=bound_values,
                          n_random=spec.blend_samples, surfaces=surfaces, peak=problem.peak, X_input=X_input,
                          input_bound=problem.input_bound, initial_set=problem.initial_set)
    if problem.region_data is not None:  # the region of validity, on the returned X_region and K
        cert = dataclasses.replace(cert, region=region_check_of(problem, sys, K))
    tcert = time.perf_counter() - tc
    st.say(f"certificate done in {tcert:.1f} s: "
           + ("verified" if cert.verified else "NOT verified: " + "; ".join(cert.reasons)))
    seconds = {"build": build, "compile": out.seconds["compile"], "solve": out.seconds["solve"],
               "solve_wall": out.seconds["wall"], "certify": tcert,
               "total": time.perf_counter() - t0, "recompiled": bool(out.seconds["first_solve"])}
    record = dataclasses.replace(
        spec, objective=tuple(problem.channels), bounds=bound_values, scaling=(sc.t, sc.tu), eps=problem.eps,
        text=problem.spec_text(lam),
        extra={"n_psd": problem.n_psd, "iterations": out.iterations,
               **({"peak_beta": peak_opts["beta"], "peak_dilation": out.dilation,
                   "peak_solves": out.tangent_solves}
                  if problem.form == "dilated" and (problem.peak or problem.input_bound
                                                    or problem.region_data is not None) else {}),
               "gamma_meaning": "bound on the squared H2 norm w -> z of every frozen membership"
               + ("; for the peak channels the energy-to-peak gain sup_t |z_k(t)| / ||w||_2 itself (not squared), "
                  "every row k" if problem.peak else "")})
    gains = Gains(lam=lam, K=K, S=S, S_lmi=S_lmi, G=G, Y=Y, M=M, N=N, H=H, L=L, F=F)
    return Design(spec=record, gains=gains, certificate=cert, seconds=seconds)


def design_sweep(model, lams, spec: Specification | None = None, *, solver: AbstractSDPSolver = Auto(),
                 problem: DesignProblem | None = None, progress: bool | None = None) -> list[Design | FailedDesign]:
    """`design` at each lam of `lams` on ONE compiled DesignProblem (DPP re-solves); model,
    spec and solver as in `design`.

    problem: a `DesignProblem` to re-solve (built here when None), e.g. one kept from an
    earlier sweep of the same model; it must have been built for the model and the
    structure of `spec` (objective and bounded channels, form, structured, relaxation,
    lyapunov, eps,
    scaling, peak channels, input bound), else ValueError; the spec's bound values, peak
    tangents and certificate options are this call's. spec=None with a problem: the
    problem's `spec`. A lam whose solve raises DesignError (or ValueError, e.g. an
    uncontrollable mode of one rule) gives a FailedDesign entry recording the error; the
    others are kept. progress: a bar over the lambdas (None: on a terminal outside CI;
    False: never)."""
    from .._progress import Stages, bar

    solver = as_solver(solver)
    sys = as_system(model)
    if problem is not None and not isinstance(problem, DesignProblem):
        raise ValueError(f"problem: expected a DesignProblem, got {type(problem).__name__}")
    spec = problem.spec if spec is None and problem is not None else spec
    spec = resolve(model, sys, spec)
    const = constant_if_needed(model, spec.lyapunov)
    lams = [float(v) for v in np.atleast_1d(np.asarray(lams, dtype=float))]
    for v in lams:
        check_lam(v)  # sign/finiteness up front; mode checks per lam below
    if problem is None:
        problem = DesignProblem(sys, spec, constant_premises=const)
    else:
        _check_problem(problem, sys, spec)
    out = []
    for v in bar(lams, desc="lambda sweep", unit="lambda", quiet=None if progress is None else not progress):
        t0 = time.perf_counter()
        try:
            out.append(_design_on(problem, spec, check_lam(v, sys), solver, Stages(quiet=True), t0, 0.0))
        except (DesignError, ValueError) as e:
            out.append(FailedDesign(lam=v, error=str(e), status=getattr(e, "status", "value_error")))
    return out


def pdc_h2(model, lam, spec: Specification | None = None, *, solver: AbstractSDPSolver = Auto()) -> Design:
    """The plain PDC H2 baseline of Lemma 2 (b) (no eigenstructure): `design` with the
    spec's form set to "common" and structured=False, both forced (the spec's own form and
    structured are not used; for the unstructured dilated form pass
    `Specification(structured=False)` to `design`). lam only sets the sliding gains S.
    spec: as in `design` (None: the plant's `design_spec()`, else the model's only
    channel); every relaxation (`Specification.relaxation`, e.g. `Tanaka()`: Phi_ii and
    (Phi_ij + Phi_ji)/2) is this form's."""
    spec = default_spec(model) if spec is None else spec
    if not isinstance(spec, Specification):
        raise ValueError(f"spec: expected a Specification, got {type(spec).__name__}")
    return design(model, lam, dataclasses.replace(spec, form="common", structured=False), solver=solver)
