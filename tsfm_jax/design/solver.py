"""The one place the design layer talks to an SDP solver: solver names and default options,
and the status discipline every design, analysis and sliding-surface SDP goes through.

Status discipline (cvxpy's own, `cvxpy.settings.SOLUTION_PRESENT`): a solve whose status
is in SOLUTION_PRESENT ("optimal", "optimal_inaccurate", "user_limit") and whose variables
hold values returns a `SolverOutcome`; anything else (infeasible, unbounded, a solver
exception, no values) raises `DesignError` naming what was solved. Whether a returned point
is usable is then decided by the a-posteriori certificate (certify.py), never by the
status alone: "optimal_inaccurate" points are kept and checked, "optimal" points are checked
too.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable

import cvxpy as cp

from . import _ipm
from ._errors import DesignError

#: solver name (as the package spells it) -> cvxpy solver constant
SOLVERS: dict[str, str] = {"clarabel": cp.CLARABEL, "scs": cp.SCS}

#: Default solver options (measured in experiments/benchmarks/design.py).
SOLVER_OPTIONS: dict[str, dict] = {
    "clarabel": {},
    "scs": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 100_000},
}

#: statuses that carry a point (cvxpy.settings.SOLUTION_PRESENT)
SOLUTION_PRESENT: tuple[str, ...] = tuple(cp.settings.SOLUTION_PRESENT)


def register_solver(name: str, cvxpy_solver: str, options: dict | None = None) -> None:
    """Make `name` a valid `solver=` value everywhere in the design layer (cvxpy solver
    constant `cvxpy_solver`, default options `options`)."""
    SOLVERS[str(name).lower()] = cvxpy_solver
    SOLVER_OPTIONS[str(name).lower()] = dict(options or {})


#: "ipm": the Schur-complement interior-point method for many small LMI blocks (_ipm.py)
register_solver("ipm", _ipm.IPM())


def solver_name(solver: str, arg: str = "solver") -> str:
    """The normalized solver name; ValueError naming `arg` when unknown."""
    s = str(solver).lower()
    if s not in SOLVERS:
        raise ValueError(f"{arg}: expected one of {tuple(SOLVERS)}, got {solver!r}")
    return s


def options(solver: str, overrides: dict | None = None) -> dict:
    """Default options of `solver` updated by `overrides`."""
    out = dict(SOLVER_OPTIONS[solver_name(solver)])
    out.update(overrides or {})
    return out


@dataclasses.dataclass(frozen=True)
class SolverOutcome:
    """What the solver said about a point: its name, cvxpy status, iterations and times.

    `solution_present`: the status is in cvxpy.settings.SOLUTION_PRESENT (a point was
    returned); `optimal`: the status is exactly "optimal" (the solver's own accuracy claim,
    recorded, not part of the certificate). `note`: e.g. a back-off re-solve."""

    solver: str
    status: str
    iterations: int | None = None
    solve_seconds: float = 0.0
    wall_seconds: float = 0.0
    note: str = ""

    @property
    def solution_present(self) -> bool:
        return self.status in SOLUTION_PRESENT

    @property
    def optimal(self) -> bool:
        return self.status == "optimal"

    def to_dict(self) -> dict:
        return {"solver": self.solver, "status": self.status, "iterations": self.iterations,
                "solve_seconds": self.solve_seconds, "wall_seconds": self.wall_seconds,
                "note": self.note}

    @classmethod
    def from_dict(cls, d: dict) -> SolverOutcome:
        return cls(solver=str(d.get("solver", "")), status=str(d.get("status", "")),
                   iterations=d.get("iterations"), solve_seconds=float(d.get("solve_seconds") or 0.0),
                   wall_seconds=float(d.get("wall_seconds") or 0.0), note=str(d.get("note", "")))


def run(problem: cp.Problem, solver: str, what: str, variables: Iterable = (),
        solver_opts: dict | None = None) -> SolverOutcome:
    """Solve `problem` with `solver` (+ options) and apply the status discipline.

    what: a human-readable statement of what is solved (goes into the DesignError).
    variables: cvxpy Variables that must hold values for the point to count as present.
    Raises DesignError (status attribute: the cvxpy status, or "solver_error: ...") when no
    point is present; its message starts with "infeasible", "unbounded" or "no solution".
    """
    solver = solver_name(solver)
    t0 = time.perf_counter()
    try:
        problem.solve(solver=SOLVERS[solver], **options(solver, solver_opts))
        status = str(problem.status)
    except cp.error.SolverError as e:
        status = f"solver_error: {e}"
    wall = time.perf_counter() - t0
    present = status in SOLUTION_PRESENT and all(v.value is not None for v in variables)
    if not present:
        kind = "infeasible" if "infeasible" in status else "unbounded" if "unbounded" in status else \
            "no solution"
        raise DesignError(f"{kind}: {what} (cvxpy status {status!r}, solver {solver})",
                          status=status, spec=what)
    stats = problem.solver_stats
    tsolve = float(stats.solve_time) if stats is not None and stats.solve_time else wall
    iters = int(stats.num_iters) if stats is not None and stats.num_iters else None
    return SolverOutcome(solver=solver, status=status, iterations=iters, solve_seconds=tsolve,
                         wall_seconds=wall)
