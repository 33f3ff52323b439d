"""The one place the design layer talks to an SDP solver: solver names and default options,
and the status discipline every design, analysis and sliding-surface SDP goes through.

Status discipline (cvxpy's own, `cvxpy.settings.SOLUTION_PRESENT`): a solve whose status
is in SOLUTION_PRESENT ("optimal", "optimal_inaccurate", "user_limit") and whose variables
hold values returns a `SolverOutcome`; anything else (infeasible, unbounded, a solver
exception, no values) raises `DesignError` naming what was solved. Whether a returned point
is usable is then decided by the a-posteriori certificate (certify.py), never by the
status alone: "optimal_inaccurate" points are kept and checked, "optimal" points are checked
too.

solver="auto" (the default everywhere): `auto_choice` picks "ipm" for SDPs whose PSD cone
dimension is at least AUTO_IPM_MIN_CONIC_DIM and "clarabel" below; a solve that returns no
point is re-solved with the other one (`run`), and `design` / `certify_gains` also re-solve
with the other one when the first point does not verify. The returned `SolverOutcome`
records the request ("auto"), the solver that produced the point and every attempt.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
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


#: the default `solver=`: choose by size, fall back to the other solver (module docstring)
AUTO = "auto"

#: auto picks "ipm" when the SDP's PSD cone dimension (sum over its PSD blocks of
#: k(k+1)/2, what a conic solver's KKT system carries per block; `conic_dimension`) is at
#: least this, "clarabel" below. Measured (experiments/benchmarks/design.py, model to
#: certified design, same run, 2 shared cores): below, the two take the same time or
#: Clarabel is faster -- Example 1 (dimension 1630): 0.39 s Clarabel, 0.25-0.36 s ipm; the
#: pendulum (492): 0.31 / 0.19 s; its analysis SDPs (<= 396): ~0.5 s both; the sliding-surface
#: SDPs (<= 91 per rule): Clarabel 0.15 s, ipm 0.26-0.40 s for 8 rules -- and on Example 1's
#: cheap-control objective Clarabel's point is the one that passes Lemma 3 (tests, README).
#: Above, ipm is 2-6x faster: Example 2's analysis SDPs (3960, 7160) 1.5-2.1 s against
#: 3.8-4.9 s; the 4-rule half-car-size model (6894) 0.64 s against 4.4 s; Example 2 (27246)
#: 2.7 s against 15 s. 2500 is about the geometric mean of the two nearest measured sizes.
AUTO_IPM_MIN_CONIC_DIM = 2500


def solver_choices() -> tuple[str, ...]:
    """Every valid `solver=` value: "auto" and the registered solvers."""
    return (AUTO, *SOLVERS)


def solver_name(solver: str, arg: str = "solver") -> str:
    """The normalized solver name ("auto" or a registered solver); ValueError naming `arg`
    when unknown."""
    s = str(solver).lower()
    if s != AUTO and s not in SOLVERS:
        raise ValueError(f"{arg}: expected one of {solver_choices()}, got {solver!r}")
    return s


def conic_dimension(problem: cp.Problem) -> int:
    """Sum over the PSD constraints of `problem` of k(k+1)/2 (k x k blocks)."""
    return int(sum(c.args[0].shape[0] * (c.args[0].shape[0] + 1) // 2 for c in problem.constraints
                   if isinstance(c, cp.constraints.PSD)))


def auto_choice(conic_dim: int) -> str:
    """The solver "auto" starts with for an SDP of PSD cone dimension `conic_dim`."""
    return "ipm" if int(conic_dim) >= AUTO_IPM_MIN_CONIC_DIM else "clarabel"


def auto_reason(solver: str, conic_dim: int) -> str:
    return f"auto: {solver} (PSD cone dimension {int(conic_dim)}; ipm from {AUTO_IPM_MIN_CONIC_DIM})"


def fallback_solver(solver: str) -> str:
    """The solver "auto" re-solves with when `solver`'s point is unusable."""
    return "clarabel" if solver_name(solver) != "clarabel" else "ipm"


def resolve(solver: str, problem: cp.Problem) -> str:
    """`solver`, or (for "auto") `auto_choice` on the size of `problem`."""
    s = solver_name(solver)
    return auto_choice(conic_dimension(problem)) if s == AUTO else s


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
    recorded, not part of the certificate). `note`: e.g. a back-off re-solve, or what
    solver="auto" did. `requested`: the `solver=` asked for ("auto", or "" when it was
    `solver` itself); `attempts`: with "auto", one record per solve tried, in order
    ({solver, status, verified, reasons} or {solver, status, error}); the last or the
    chosen one produced this point. Files written before these fields read them as empty."""

    solver: str
    status: str
    iterations: int | None = None
    solve_seconds: float = 0.0
    wall_seconds: float = 0.0
    note: str = ""
    requested: str = ""
    attempts: tuple[dict, ...] = ()

    @property
    def fell_back(self) -> bool:
        """solver="auto" tried another solver before (or besides) the one recorded."""
        return len(self.attempts) > 1

    @property
    def solution_present(self) -> bool:
        return self.status in SOLUTION_PRESENT

    @property
    def optimal(self) -> bool:
        return self.status == "optimal"

    def to_dict(self) -> dict:
        return {"solver": self.solver, "status": self.status, "iterations": self.iterations,
                "solve_seconds": self.solve_seconds, "wall_seconds": self.wall_seconds,
                "note": self.note, "requested": self.requested, "attempts": [dict(a) for a in self.attempts]}

    @classmethod
    def from_dict(cls, d: dict) -> SolverOutcome:
        return cls(solver=str(d.get("solver", "")), status=str(d.get("status", "")),
                   iterations=d.get("iterations"), solve_seconds=float(d.get("solve_seconds") or 0.0),
                   wall_seconds=float(d.get("wall_seconds") or 0.0), note=str(d.get("note", "")),
                   requested=str(d.get("requested") or ""),
                   attempts=tuple(dict(a) for a in d.get("attempts") or ()))


def annotate(outcome: SolverOutcome, attempts, note: str) -> SolverOutcome:
    """`outcome` marked as produced by solver="auto" after `attempts`, with `note` added."""
    full = "; ".join(v for v in (note, outcome.note) if v)
    return dataclasses.replace(outcome, requested=AUTO, attempts=tuple(attempts), note=full)


def run(problem: cp.Problem, solver: str, what: str, variables: Iterable = (),
        solver_opts: dict | None = None) -> SolverOutcome:
    """Solve `problem` with `solver` (+ options) and apply the status discipline.

    what: a human-readable statement of what is solved (goes into the DesignError).
    variables: cvxpy Variables that must hold values for the point to count as present.
    Raises DesignError (status attribute: the cvxpy status, or "solver_error: ...") when no
    point is present; its message starts with "infeasible", "unbounded" or "no solution".
    solver "auto": `resolve` on the size of `problem`; a solve with no point is re-solved
    with `fallback_solver` (DesignError only when neither returns one, naming both).
    """
    solver = solver_name(solver)
    if solver == AUTO:
        first = resolve(AUTO, problem)
        why = auto_reason(first, conic_dimension(problem))
        try:
            out = run(problem, first, what, variables, solver_opts)
            return annotate(out, ({"solver": first, "status": out.status},), why)
        except DesignError as e1:
            second = fallback_solver(first)
            a1 = {"solver": first, "status": e1.status, "error": str(e1)}
            try:
                out = run(problem, second, what, variables, solver_opts)
            except DesignError as e2:
                raise DesignError(f"{e2} (auto: {first} first: {e1})", status=e2.status, spec=what) from None
            return annotate(out, (a1, {"solver": second, "status": out.status}),
                            f"{why} returned no point ({e1.status}); fell back to {second}")
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            # cvxpy warns on "optimal_inaccurate"; the status is recorded in the outcome and the
            # point is judged by the certificate, so the warning adds nothing
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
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
