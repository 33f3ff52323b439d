"""Reading an SDP's duals: the solvers and tolerances the sensitivities are solved with,
cvxpy's sign conventions, and the envelope derivative of an optimal value with respect to a
scalar cvxpy Parameter.

cvxpy's Lagrangian (checked on one-line problems, tests/test_sensitivity.py): for a
problem min f(x) with constraints of these kinds, each constraint object's `dual_value`
y enters as
- Inequality `lhs <= rhs`, NonPos `e <= 0`: expr = lhs - rhs, y >= 0, L += <y, expr>;
- Equality `lhs == rhs`, Zero `e == 0`: expr = lhs - rhs, L += <y, expr>;
- NonNeg `e >= 0`: L -= <y, expr>;
- PSD `A >> B`: expr = A - B (constrained through its symmetric part), y = Y >= 0
  symmetric, L -= <Y, expr> (= <Y, sym(expr)>).

Envelope theorem: when the primal and dual optima are unique and vary smoothly, the
optimal value p*(theta) of min f(x) s.t. the constraints (theta) has
dp*/dtheta = dL/dtheta at the fixed optimal primal-dual point: only the explicit
dependence of the constraint expressions on theta counts, the optimal point's own
movement does not (it is a stationary point of L). A DPP problem's expressions are affine
in each Parameter for fixed variable values, so dexpr/dtheta is read exactly (up to
rounding) by a central difference of the expression's value with the variables held at
the optimum.
"""

from __future__ import annotations

import time
import warnings

import cvxpy as cp
import numpy as np

from ._errors import DesignError
from .solver import IPM, SCS, AbstractCvxpySolver, Clarabel

#: Reading a gradient from duals needs a tighter KKT point than a certificate does, so the
#: sensitivities solve with these solver objects unless given others. IPM (the default):
#: the package's Schur-complement interior-point method (_ipm.py) at a relative tolerance
#: of 1e-10. Measured on the pendulum's analysis SDPs (gains perturbed from the design):
#: Clarabel, even at gap and feasibility tolerances of 1e-10, stops "AlmostSolved" with
#: its dual residual stalled near 2e-7, complementarity 4e-7 to 3e-6 relative, and a dual
#: gradient off the central finite differences by up to 8e-3 (relative); IPM reaches
#: complementarity 2e-8 and agrees with them to 2e-4 or better. The gradient is as
#: accurate as the KKT point.
DUAL_IPM = IPM(tol=1e-10, max_iter=200)
DUAL_CLARABEL = Clarabel(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, max_iter=400,
                         options={"tol_ktratio": 1e-8})
DUAL_SCS = SCS(eps_abs=1e-9, eps_rel=1e-9, max_iters=200_000)
def dual_solver(solver=None, arg: str = "solver") -> AbstractCvxpySolver:
    """The solver object the sensitivities solve with: `DUAL_IPM` for None; a backend
    solver object of synthesis/solver.py as given (its own tolerances: use tight ones, e.g.
    `DUAL_CLARABEL`, `DUAL_SCS`). ValueError naming `arg` for anything else, e.g. `Auto()`
    (the duals come from one solve by one backend) or a name such as "ipm"."""
    if solver is None:
        return DUAL_IPM
    if isinstance(solver, AbstractCvxpySolver):
        return solver
    got = repr(solver) if isinstance(solver, str) else type(solver).__name__
    raise ValueError(f"{arg}: the sensitivities read duals from one backend solver object (IPM(), Clarabel(), "
                     f"SCS() or a subclass of AbstractCvxpySolver, e.g. DUAL_CLARABEL), got {got}")


class DualSolve:
    """Solves cvxpy problems with one backend solver object (`dual_solver`) and the status
    discipline of the design layer, tightened for duals: a point and every dual present,
    else DesignError. IPM's cvxpy solver is one instance, so cvxpy's compiled (DPP) program
    is re-used across solves."""

    def __init__(self, solver=None):
        self.solver = dual_solver(solver)
        self.name = self.solver.name

    def solve(self, problem: cp.Problem, what: str) -> dict:
        """Solve; {status, iterations, solve_seconds, wall_seconds}. Raises DesignError
        (message "no point: <what> ...") when no primal-dual point is present."""
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                problem.solve(solver=self.solver.cvxpy_solver, verbose=bool(self.solver.verbose),
                              **self.solver.solver_options())
            status = str(problem.status)
        except cp.error.SolverError as e:
            status = f"solver_error: {e}"
        wall = time.perf_counter() - t0
        present = status in cp.settings.SOLUTION_PRESENT and all(v.value is not None for v in problem.variables()) \
            and all(c.dual_value is not None for c in problem.constraints)
        if not present:
            raise DesignError(f"no point: {what} (cvxpy status {status!r}, solver {self.name})", status=status,
                              spec=what)
        st = problem.solver_stats
        return {"status": status, "iterations": int(st.num_iters) if st is not None and st.num_iters else None,
                "solve_seconds": float(st.solve_time) if st is not None and st.solve_time else wall,
                "wall_seconds": wall}


def _sign(con) -> float:
    """+1 if the constraint's dual enters the Lagrangian as +<y, expr>, -1 if as -<y, expr>."""
    if isinstance(con, (cp.constraints.Inequality, cp.constraints.NonPos, cp.constraints.Equality,
                        cp.constraints.Zero)):
        return 1.0
    if isinstance(con, (cp.constraints.NonNeg, cp.constraints.PSD)):
        return -1.0
    raise ValueError(f"constraint: no sign convention for {type(con).__name__}")


def _expr(con):
    """The constraint's expression `expr` of the module docstring."""
    if isinstance(con, (cp.constraints.Inequality, cp.constraints.Equality)):
        return con.expr
    return con.args[0]


def expr_value(con) -> np.ndarray:
    """The value of `con`'s expression at the current variable and parameter values."""
    return np.asarray(_expr(con).value, dtype=float)


def lagrangian_term(con) -> float:
    """sign <y, expr> of one constraint at the current point (its complementarity term)."""
    return _sign(con) * float(np.sum(np.asarray(con.dual_value, float) * expr_value(con)))


def parameter_derivative(problem: cp.Problem, param: cp.Parameter, step: float | None = None) -> float:
    """dp*/dparam of a solved DPP `problem` by the envelope theorem (module docstring):
    sum over the constraints that contain `param` of sign <y, dexpr/dparam>, with
    dexpr/dparam the central difference of the expression's value at the optimum
    (exact for the parameter-affine expressions of DPP; `step` default 1e-3 max(|p|, 1)).
    The objective must not contain `param`. `param` is restored afterwards."""
    if not isinstance(param, cp.Parameter) or param.size != 1:
        raise ValueError("param: expected a scalar cvxpy Parameter")
    p0 = float(np.asarray(param.value))

    def move(t):
        param.value = t

    return path_derivative(problem, [param], move, p0, step)


def path_derivative(problem: cp.Problem, params, move, t0: float, step: float | None = None) -> float:
    """dp*/dt of a solved DPP `problem` whose Parameters `params` move along a smooth path
    t -> move(t) (a callable that writes their values; move(t0) gives the values solved
    with): by the envelope theorem, sum over the constraints that contain one of them of
    sign <y, d expr(path(t))/dt>, the derivative a central difference of the expressions'
    values at the optimum (`step` default 1e-3 max(|t0|, 1); its error is O(step^2) times
    the path's curvature, zero on a straight path). The objective must not contain them.
    move(t0) is called again afterwards."""
    params = list(params)
    if any(p is q for q in problem.objective.parameters() for p in params):
        raise ValueError("param: appears in the objective; only constraint parameters are supported")
    h = float(step) if step is not None else 1e-3 * max(abs(t0), 1.0)
    cons = [c for c in problem.constraints if any(p is q for q in c.parameters() for p in params)]
    ups, dns = [], []
    try:
        move(t0 + h)
        ups = [expr_value(con) for con in cons]
        move(t0 - h)
        dns = [expr_value(con) for con in cons]
    finally:
        move(t0)
    return sum(_sign(con) * float(np.sum(np.asarray(con.dual_value, float) * (up - dn))) / (2 * h)
               for con, up, dn in zip(cons, ups, dns, strict=True))


def kkt_gap(problem: cp.Problem) -> float:
    """sum over every constraint of |<y, expr>| at the returned point: the complementary
    slackness residual (zero at an exact primal-dual optimum; its signed sum is the
    duality gap). Constraints without a dual value are an error."""
    total = 0.0
    for con in problem.constraints:
        if con.dual_value is None:
            raise ValueError("problem: a constraint has no dual value (not solved?)")
        total += abs(lagrangian_term(con))
    return total


def dual_psd_margin(problem: cp.Problem) -> float:
    """min over the PSD constraints of lambda_min(Y) / max(lambda_max(Y), tiny): dual
    feasibility (>= 0 up to the solver's tolerance)."""
    out = np.inf
    for con in problem.constraints:
        if isinstance(con, cp.constraints.PSD):
            Y = np.asarray(con.dual_value, float)
            ev = np.linalg.eigvalsh(0.5 * (Y + Y.T))
            out = min(out, float(ev[0] / max(abs(ev[-1]), 1e-300)))
    return float(out)
