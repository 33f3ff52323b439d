"""Sensitivities of the design SDP from its duals: d gamma*/d lambda and d gamma*/d b_theta
for each bounded channel theta, where gamma* = sum over the objective channels of gamma_psi
is the optimal value of the multi-channel design SDP (eqs. (44)-(47), (51); h2.DesignProblem).

Both come from the envelope theorem (_duals.py): with the primal-dual optimum held fixed,
d gamma*/d theta = dL/d theta, only the explicit dependence of the constraints on theta.

Bounds. The bound enters one constraint, gamma_theta <= b_theta, with dual mu_theta >= 0
(L += mu_theta (gamma_theta - b_theta)), so d gamma*/d b_theta = -mu_theta <= 0: loosening
a bound never costs, and an inactive bound (mu = 0) has slope zero.

Lambda. lambda enters through the eigenstructure maps (eqs. (48)-(50)): the design SDP
writes the first m columns of G_j and Y_j as M_j H_j and N_j H_j, [M_j; N_j] a basis of
null([A_j - lambda I, B1_j]) held in Parameters (h2.py's basis form; in its equality form,
lambda is one Parameter and `_duals.parameter_derivative` reads the same slope). Along the smooth basis
B_j(lambda) = [M_j; N_j](lambda) that projects the basis solved with onto the null space at
lambda, W_j B_j = 0 with W_j = [A_j - lambda I, B1_j] gives dB_j/dlambda = W_j^+ M_j =:
[dM_j; dN_j]. With the duals Lambda^{psi ij} >= 0 of the dilated blocks
-Phi_ij^psi - eps I >= 0 (the 3 x 3 partition of eq. (33): Phi11 = -(G_j + G_j'),
T21 = A_i G_j + B1_i Y_j + X + G_j, T31 = C_i G_j + D_i Y_j) and dG_j = [dM_j H_j, 0],
dY_j = [dN_j H_j, 0],

    d gamma*/d lambda = sum_{psi, i, j} 2 <Lambda21^{psi ij}, (A_i + I) dG_j + B1_i dY_j>
                                     + 2 <Lambda31^{psi ij}, C_i dG_j + D_i dY_j>
                                     - <Lambda11^{psi ij}, dG_j + dG_j'>.

The optimal value is the same function of lambda whatever the basis or the coordinates
of the feasible set, so any smooth basis gives the same slope. The code does not re-derive
these terms block by block: every constraint of the DPP problem is affine in the
Parameters for fixed variables, so `_duals.path_derivative` reads d expr/d lambda of each
constraint at the optimum along the path (a central difference, its error O(h^2) times the
path's curvature) and sums sign <y, d expr/d lambda>: the formula above, term by term,
whatever the constraint layout. The bounds' slopes use `_duals.parameter_derivative`.

A posteriori: the complementary slackness sum_k |<y_k, slack_k>| (relative to gamma*), the
smallest normalized eigenvalue of the PSD duals, and the solver status are recorded in
`DesignSensitivity.kkt`. The slopes are derivatives where gamma* is differentiable (unique
duals, a stable active set); at a kink they are one element of the set of one-sided slopes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ._duals import DualSolve, dual_psd_margin, kkt_gap, parameter_derivative, path_derivative
from ._errors import DesignError
from ._relax import constant_if_needed
from ._specification import Specification, default_spec, resolve
from ._system import as_system, check_lam
from .algorithm import _check_problem
from .h2 import DesignProblem


@dataclasses.dataclass(frozen=True)
class DesignSensitivity:
    """The design SDP's optimal value at one lambda and its slopes.

    value: gamma* = sum over `objective` of the channels' gammas (the SDP's optimal value,
    squared H2 bound). gamma: every channel's gamma (a bounded channel's is the solver's
    point, any value <= its bound the LMIs allow, not a minimum). bounds: the
    bounds b_theta solved with. d_lam: d gamma*/d lambda. d_bound: {theta: d gamma*/d b_theta}
    (= -mu_theta <= 0). kkt: {"complementarity": sum |<y, slack>| / value, "dual_margin":
    smallest normalized eigenvalue of the PSD duals}. status, iterations, solve_seconds:
    the solver's."""

    lam: float
    objective: tuple[str, ...]
    value: float
    gamma: dict[str, float]
    bounds: dict[str, float]
    d_lam: float
    d_bound: dict[str, float]
    kkt: dict
    status: str
    iterations: int | None
    solve_seconds: float

    def to_dict(self) -> dict:
        return {"lam": self.lam, "objective": list(self.objective), "value": self.value, "gamma": dict(self.gamma),
                "bounds": dict(self.bounds), "d_lam": self.d_lam, "d_bound": dict(self.d_bound),
                "kkt": dict(self.kkt), "status": self.status, "iterations": self.iterations,
                "solve_seconds": self.solve_seconds}


def _resolve(model, sys, spec: Specification | None) -> Specification:
    """The design spec of the sensitivities: `design`'s resolution with no peak channels
    unless asked (the H2 SDP's optimal value), which are then a ValueError."""
    spec = default_spec(model) if spec is None else spec
    if isinstance(spec, Specification) and spec.peak is None:
        spec = dataclasses.replace(spec, peak=())
    spec = resolve(model, sys, spec)
    if not spec.objective:
        raise ValueError("objective: the sensitivities are those of the objective (sum of gamma over the "
                         "objective channels); need at least one objective channel")
    if spec.peak or spec.input_bound is not None:
        raise ValueError("spec: the sensitivities are those of the H2 design SDP; peak channels and the input "
                         "bound are not supported")
    return spec


def _lam_derivative(problem: DesignProblem, lam: float) -> float:
    """d gamma*/d lambda of the solved `problem` (module docstring): the envelope derivative
    along lambda -> (M_j, N_j)(lambda), the basis solved with projected onto the null
    spaces at lambda (`DesignProblem.set_lam`'s anchor), a smooth path through it; in the
    equality form (h2.py) the derivative in its lam Parameter."""
    if problem.lam_parameter is not None:
        return parameter_derivative(problem.problem, problem.lam_parameter)
    anchor = (np.stack([p.value for p in problem.M]), np.stack([p.value for p in problem.N]))
    return path_derivative(problem.problem, problem.M + problem.N,
                           lambda t: problem.set_lam(t, anchor=anchor), lam)


def design_sensitivity(model, lam, spec: Specification | None = None, *, problem: DesignProblem | None = None,
                       solver=None, dual: DualSolve | None = None) -> DesignSensitivity:
    """Solve the design SDP at `lam` (and the spec's bounds) and return gamma* with
    d gamma*/d lambda and d gamma*/d b_theta from the duals (module docstring).

    model, lam, spec: as `design` (the spec's objective, bounds, form, structured,
    relaxation, lyapunov, eps and scaling; no peak channels, no input bound). problem: a DesignProblem
    built for this model and the spec's structure, re-solved (DPP); its bound values are
    replaced by the spec's. solver: a backend solver object, default `IPM(tol=1e-10)`
    (_duals.DUAL_IPM); dual: a `DualSolve` to re-use (a sweep passes one, so ipm's
    compiled program is kept). Raises ValueError on bad input before any solve,
    DesignError when no point returns. structured=False: lambda does not enter the SDP and
    d_lam is 0.
    """
    sys = as_system(model)
    spec = _resolve(model, sys, spec)
    channels, bounds = spec.objective, spec.bounds
    lam = check_lam(lam, sys if spec.structured else None)
    if problem is None:
        problem = DesignProblem(sys, spec, constant_premises=constant_if_needed(model, spec.lyapunov))
    else:
        _check_problem(problem, sys, spec)
    if dual is None:
        dual = DualSolve(solver)
    problem.set_lam(lam)
    for c, b in bounds.items():
        problem.bound_params[c].value = b
    prob = problem.problem
    info = dual.solve(prob, f"design SDP at lam={lam:g}" + "".join(f", {c} <= {b:g}" for c, b in bounds.items()))
    gamma = {c: float(g.value) for c, g in problem.gamma.items()}
    value = float(sum(gamma[c] for c in channels))
    d_lam = _lam_derivative(problem, lam) if problem.structured else 0.0
    d_bound = {c: parameter_derivative(prob, problem.bound_params[c]) for c in bounds}
    kkt = {"complementarity": kkt_gap(prob) / max(abs(value), 1e-300), "dual_margin": dual_psd_margin(prob)}
    return DesignSensitivity(lam=lam, objective=tuple(channels), value=value, gamma=gamma, bounds=dict(bounds),
                             d_lam=float(d_lam), d_bound=d_bound, kkt=kkt, status=info["status"],
                             iterations=info["iterations"], solve_seconds=info["solve_seconds"])




@dataclasses.dataclass(frozen=True)
class FailedSensitivity:
    """A lambda of `sensitivity_sweep` whose solve failed: the error and the cvxpy status."""

    lam: float
    error: str
    status: str


def sensitivity_sweep(model, lams: Sequence[float], spec: Specification | None = None, *,
                      solver=None) -> list[DesignSensitivity | FailedSensitivity]:
    """`design_sensitivity` at each lambda of `lams` on ONE compiled DesignProblem (DPP
    re-solves). A lambda whose solve raises DesignError, or ValueError (an uncontrollable
    mode of one rule), gives a FailedSensitivity; the others are kept."""
    sys = as_system(model)
    spec = _resolve(model, sys, spec)
    lams = [float(v) for v in np.atleast_1d(np.asarray(lams, dtype=float))]
    if not lams:
        raise ValueError("lams: empty")
    for v in lams:
        check_lam(v)
    problem = DesignProblem(sys, spec, constant_premises=constant_if_needed(model, spec.lyapunov))
    dual = DualSolve(solver)
    out = []
    for v in lams:
        try:
            out.append(design_sensitivity(sys, v, spec, problem=problem, dual=dual))
        except (DesignError, ValueError) as e:
            out.append(FailedSensitivity(lam=v, error=str(e), status=getattr(e, "status", "value_error")))
    return out
