"""Sensitivities of the design SDP from its duals: d gamma*/d lambda and d gamma*/d b_theta
for each bounded channel theta, where gamma* = sum over the objective channels of gamma_psi
is the optimal value of the multi-channel design SDP (eqs. (44)-(47), (51); h2.DesignProblem).

Both come from the envelope theorem (_duals.py): with the primal-dual optimum held fixed,
d gamma*/d theta = dL/d theta, only the explicit dependence of the constraints on theta.

Bounds. The bound enters one constraint, gamma_theta <= b_theta, with dual mu_theta >= 0
(L += mu_theta (gamma_theta - b_theta)), so d gamma*/d b_theta = -mu_theta <= 0: loosening
a bound never costs, and an inactive bound (mu = 0) has slope zero.

Lambda. lambda enters through the eigenstructure maps (eqs. (48)-(50)). The design SDP
writes the first m columns of G_j as V_j (= M_j H_j) with the linear constraint
B1_j^perp (A_j - lambda I) V_j = 0 (dual nu_j) and Y_j = [-B1_j^+ (A_j - lambda I) V_j, F_j]
(h2.py), which is how lambda reaches eq. (33): dY_j/d lambda = [B1_j^+ V_j, 0]. With the
duals Lambda^{psi ij} >= 0 of the dilated blocks -Phi_ij^psi - eps I >= 0 (blocks (2,1)
and (3,1) of the 3 x 3 partition: T21 = A_i G_j + B1_i Y_j + X + G_j, T31 = C_i G_j + D_i Y_j),

    d gamma*/d lambda = sum_{psi, i, j} 2 <Lambda21^{psi ij}, B1_i [B1_j^+ V_j, 0]>
                                     + 2 <Lambda31^{psi ij}, D_i [B1_j^+ V_j, 0]>
                        - sum_j <nu_j, B1_j^perp V_j>.

The parametrization by V_j (rather than H_j with M_j(lambda) from eq. (48)) changes nothing:
the optimal value is the same function of lambda whatever the coordinates of the feasible
set. The code does not re-derive these terms block by block: every constraint of the DPP
problem is affine in the lambda and bound Parameters for fixed variables, so
`_duals.parameter_derivative` reads dexpr/dtheta of each constraint at the optimum and sums
sign <y, dexpr/dtheta> -- the formula above, term by term, whatever the constraint layout.

A posteriori: the complementary slackness sum_k |<y_k, slack_k>| (relative to gamma*), the
smallest normalized eigenvalue of the PSD duals, and the solver status are recorded in
`DesignSensitivity.kkt`. The slopes are derivatives where gamma* is differentiable (unique
duals, a stable active set); at a kink they are one element of the set of one-sided slopes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ._duals import DualSolve, dual_psd_margin, kkt_gap, parameter_derivative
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
    problem.lam.value = lam
    for c, b in bounds.items():
        problem.bound_params[c].value = b
    prob = problem.problem
    info = dual.solve(prob, f"design SDP at lam={lam:g}" + "".join(f", {c} <= {b:g}" for c, b in bounds.items()))
    gamma = {c: float(g.value) for c, g in problem.gamma.items()}
    value = float(sum(gamma[c] for c in channels))
    d_lam = parameter_derivative(prob, problem.lam) if problem.structured else 0.0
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
