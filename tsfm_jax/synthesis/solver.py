"""The one place the design layer talks to an SDP solver: solver objects, the status
discipline every design, analysis and sliding-surface SDP goes through, and `Auto`, the one
try-and-fall-back.

A solver is an object, passed as `solver=` to `design`, `DesignProblem.solve`,
`certify_gains`, `sliding_lmi`, the H-infinity baseline and refinement (as optimistix
passes a solver to `minimise`, and cvxpy accepts a Solver instance):

- `Clarabel(...)`, `SCS(...)`, `IPM(...)`: one backend each, its options as fields;
- `Auto(threshold=..., fallback=...)` (the default everywhere): `small` (Clarabel) for SDPs
  of PSD cone dimension below `threshold`, `large` (IPM) from it; with `fallback`, a solve
  that returns no point, or (for `design` and `certify_gains`) whose point is not verified
  by the a-posteriori certificate, is re-solved with the other one.

Your own solver: subclass `AbstractCvxpySolver` (a `name` and a `cvxpy_solver`; options as
fields) or `AbstractSDPSolver` (a `name` and `solve`), nothing to register. Its `name` is
what the certificate records (`SolverOutcome.solver`).

Status discipline (cvxpy's own, `cvxpy.settings.SOLUTION_PRESENT`): a solve whose status is
in SOLUTION_PRESENT ("optimal", "optimal_inaccurate", "user_limit") and whose variables
hold values returns a `SolverOutcome`; anything else (infeasible, unbounded, a solver
exception, no values) raises `DesignError` naming what was solved. Whether a returned point
is usable is then decided by the a-posteriori certificate (certify.py), never by the status
alone: "optimal_inaccurate" points are kept and checked, "optimal" points are checked too.
"""

from __future__ import annotations

import abc
import dataclasses
import time
import types
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, TypeVar

import cvxpy as cp

from .. import registry
from . import _ipm
from ._errors import DesignError

T = TypeVar("T")

#: statuses that carry a point (cvxpy.settings.SOLUTION_PRESENT)
SOLUTION_PRESENT: tuple[str, ...] = tuple(cp.settings.SOLUTION_PRESENT)

#: `Auto`'s default threshold: `large` (IPM) when the SDP's PSD cone dimension (sum over its
#: PSD blocks of k(k+1)/2, what a conic solver's KKT system carries per block;
#: `conic_dimension`) is at least this, `small` (Clarabel) below. Measured
#: (experiments/benchmarks/design.py, model to certified design, same run, 2 shared cores):
#: below, the two take the same time or Clarabel is faster -- Example 1 (dimension 1630):
#: 0.39 s Clarabel, 0.25-0.36 s ipm; the pendulum (492): 0.31 / 0.19 s; its analysis SDPs
#: (<= 396): ~0.5 s both; the sliding-surface SDPs (<= 91 per rule): Clarabel 0.15 s, ipm
#: 0.26-0.40 s for 8 rules -- and on Example 1's cheap-control objective Clarabel's point is
#: the one that passes Lemma 3 (tests, README). Above, ipm is 2-6x faster: Example 2's
#: analysis SDPs (3960, 7160) 1.5-2.1 s against 3.8-4.9 s; the 4-rule half-car-size model
#: (6894) 0.64 s against 4.4 s; Example 2 (27246) 2.7 s against 15 s. 2500 is about the
#: geometric mean of the two nearest measured sizes.
AUTO_IPM_MIN_CONIC_DIM = 2500


def conic_dimension(problem: cp.Problem) -> int:
    """Sum over the PSD constraints of `problem` of k(k+1)/2 (k x k blocks)."""
    return int(sum(c.args[0].shape[0] * (c.args[0].shape[0] + 1) // 2 for c in problem.constraints
                   if isinstance(c, cp.constraints.PSD)))


@dataclasses.dataclass(frozen=True)
class SolverOutcome:
    """What the solver said about a point: its name, cvxpy status, iterations and times.

    `solution_present`: the status is in cvxpy.settings.SOLUTION_PRESENT (a point was
    returned); `optimal`: the status is exactly "optimal" (the solver's own accuracy claim,
    recorded, not part of the certificate). `note`: e.g. a back-off re-solve, or what
    `Auto` did. `requested`: the name of the strategy asked for ("auto" for `Auto`; "" when
    it was `solver` itself); `attempts`: with `Auto`, one record per solve tried, in order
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
        """`Auto` tried another solver before (or besides) the one recorded."""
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


#: what a caller hands to `AbstractSDPSolver.run`: one attempt with one solver ->
#: (result, its SolverOutcome, the certificate's failed clauses, or None when the caller
#: has no a-posteriori check)
Attempt = Callable[["AbstractSDPSolver"], tuple[T, SolverOutcome, Sequence[str] | None]]


class AbstractSDPSolver(abc.ABC):
    """An SDP solver for the design layer's cvxpy problems.

    Subclasses give `name` (what `SolverOutcome.solver` records) and `solve`. `run` is the
    strategy hook: a backend makes one attempt; `Auto` chooses by size and falls back.
    Instances are immutable (frozen dataclasses), so one may be a default argument."""

    @property
    @abc.abstractmethod
    def name(self) -> str:
        """The solver's name, as recorded in the certificate."""

    @abc.abstractmethod
    def solve(self, problem: cp.Problem, what: str, variables: Iterable = ()) -> SolverOutcome:
        """Solve `problem` in place (the point is left in its variables) and return the
        `SolverOutcome`; raise `DesignError` when no point is present (`check_point`).
        what: a human-readable statement of what is solved (goes into the DesignError).
        variables: cvxpy Variables that must hold values for the point to count."""

    def run(self, attempt: Attempt[T], size: int, *, say: Callable[[str], None] | None = None
            ) -> tuple[T, SolverOutcome]:
        """`attempt(solver)` for the solver(s) this one stands for, on an SDP of PSD cone
        dimension `size` -> (result, outcome to record). A backend: one attempt with
        itself, its outcome unchanged. say: told when a strategy re-solves."""
        result, outcome, _ = attempt(self)
        return result, outcome

    def with_options(self, **options: Any) -> AbstractSDPSolver:
        """A copy with `options` set (fields by name, the rest passed to the backend).
        TypeError unless the subclass supports it."""
        if not options:
            return self
        raise TypeError(f"{type(self).__name__} takes no options {sorted(options)}; set them on the solver object")


def check_point(problem: cp.Problem, status: str, name: str, what: str, variables: Iterable,
                wall: float) -> SolverOutcome:
    """The status discipline (module docstring) on a solved `problem`: its `SolverOutcome`
    (solver `name`), or DesignError (status attribute: the cvxpy status or "solver_error:
    ..."; message "infeasible", "unbounded" or "no solution": `what` ...)."""
    present = status in SOLUTION_PRESENT and all(v.value is not None for v in variables)
    if not present:
        kind = "infeasible" if "infeasible" in status else "unbounded" if "unbounded" in status else \
            "no solution"
        raise DesignError(f"{kind}: {what} (cvxpy status {status!r}, solver {name})", status=status, spec=what)
    stats = problem.solver_stats
    tsolve = float(stats.solve_time) if stats is not None and stats.solve_time else wall
    iters = int(stats.num_iters) if stats is not None and stats.num_iters else None
    return SolverOutcome(solver=name, status=status, iterations=iters, solve_seconds=tsolve, wall_seconds=wall)


def _frozen(options) -> Mapping[str, Any]:
    if not isinstance(options, Mapping):
        raise ValueError(f"options: expected a mapping of solver options, got {type(options).__name__}")
    return types.MappingProxyType(dict(options))


@dataclasses.dataclass(frozen=True, kw_only=True)
class AbstractCvxpySolver(AbstractSDPSolver):
    """A backend cvxpy calls: `problem.solve(solver=cvxpy_solver, verbose=verbose,
    **solver_options())`, then the status discipline. Subclasses give `name` and
    `cvxpy_solver` (a cvxpy solver constant or a cvxpy Solver instance) and their options
    as fields; `options` holds any other keyword of that cvxpy solver."""

    verbose: bool = False
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "options", _frozen(self.options))

    @property
    @abc.abstractmethod
    def cvxpy_solver(self):
        """The solver argument of `cvxpy.Problem.solve`."""

    def solver_options(self) -> dict:
        """The keywords of `cvxpy.Problem.solve` besides solver and verbose: the option
        fields (every field but verbose and options), then `options`."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("verbose", "options")}
        out.update(self.options)
        return out

    def solve(self, problem: cp.Problem, what: str, variables: Iterable = ()) -> SolverOutcome:
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # cvxpy warns on "optimal_inaccurate"; the status is recorded in the outcome and the
                # point is judged by the certificate, so the warning adds nothing
                warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                problem.solve(solver=self.cvxpy_solver, verbose=bool(self.verbose), **self.solver_options())
            status = str(problem.status)
        except cp.error.SolverError as e:
            status = f"solver_error: {e}"
        return check_point(problem, status, self.name, what, variables, time.perf_counter() - t0)

    def with_options(self, **options: Any) -> AbstractCvxpySolver:
        fields = {f.name for f in dataclasses.fields(self)} - {"options"}
        named = {k: v for k, v in options.items() if k in fields}
        rest = {k: v for k, v in options.items() if k not in fields}
        return dataclasses.replace(self, **named, options={**self.options, **rest})


@dataclasses.dataclass(frozen=True, kw_only=True)
class Clarabel(AbstractCvxpySolver):
    """Clarabel (the general-purpose interior-point conic solver), through cvxpy. The
    defaults are Clarabel's own; `options`: any other Clarabel setting."""

    max_iter: int = 200
    tol_gap_abs: float = 1e-8
    tol_gap_rel: float = 1e-8
    tol_feas: float = 1e-8

    name = "clarabel"
    cvxpy_solver = cp.CLARABEL


@dataclasses.dataclass(frozen=True, kw_only=True)
class SCS(AbstractCvxpySolver):
    """SCS (first-order, splitting), through cvxpy. Defaults measured in
    experiments/benchmarks/design.py (SCS's own 1e-4 leaves LMI blocks outside their
    margins); `options`: any other SCS setting."""

    eps_abs: float = 1e-7
    eps_rel: float = 1e-7
    max_iters: int = 100_000

    name = "scs"
    cvxpy_solver = cp.SCS


@dataclasses.dataclass(frozen=True, kw_only=True)
class IPM(AbstractCvxpySolver):
    """The package's Schur-complement interior-point method for many small LMI blocks
    (_ipm.py, `solve_lmi`): relative residuals and gap <= tol ("optimal"), <= sqrt(tol)
    after max_iter or a stalled step ("optimal_inaccurate"); threads: OpenBLAS threads
    during the solve (None: unchanged); reg: KKT regularization; equilibrate: Ruiz
    scaling of the data first."""

    tol: float = 1e-7
    max_iter: int = 100
    threads: int | None = 1
    reg: float = 0.0
    equilibrate: bool = True

    name = "ipm"

    @property
    def cvxpy_solver(self):
        return _ipm.SOLVER  # one instance: cvxpy keys its compiled-problem cache on it


def _attempt_record(name: str, outcome: SolverOutcome, reasons: Sequence[str] | None) -> dict:
    a = {"solver": name, "status": outcome.status}
    if reasons is not None:
        a.update(verified=not reasons, reasons=list(reasons))
    return a


@dataclasses.dataclass(frozen=True, kw_only=True)
class Auto(AbstractSDPSolver):
    """Choose by size, fall back on failure: the default `solver=` everywhere.

    `small` solves SDPs whose PSD cone dimension (`conic_dimension`) is below `threshold`,
    `large` the others (AUTO_IPM_MIN_CONIC_DIM: measured). With `fallback`, when the first
    solve raises DesignError, or (callers with an a-posteriori check: `design`,
    `certify_gains`) its point is not verified, the other solver re-solves; the verified
    result is returned, else the one with fewer failed clauses (the first on a tie); when
    neither returns a point, DesignError names both. The recorded outcome is the producing
    solver's, with `requested="auto"`, every attempt, and a `note` saying what happened."""

    threshold: int = AUTO_IPM_MIN_CONIC_DIM
    fallback: bool = True
    small: AbstractSDPSolver = dataclasses.field(default_factory=Clarabel)
    large: AbstractSDPSolver = dataclasses.field(default_factory=IPM)

    name = "auto"

    def __post_init__(self):
        if isinstance(self.threshold, bool) or not isinstance(self.threshold, int) or self.threshold < 0:
            raise ValueError(f"threshold: expected a non-negative integer PSD cone dimension, got {self.threshold!r}")
        for f in ("small", "large"):
            if not isinstance(getattr(self, f), AbstractSDPSolver):
                raise ValueError(f"{f}: expected an AbstractSDPSolver, got {type(getattr(self, f)).__name__}")

    def choose(self, size: int) -> AbstractSDPSolver:
        """The solver tried first on an SDP of PSD cone dimension `size`."""
        return self.large if int(size) >= self.threshold else self.small

    def other(self, solver: AbstractSDPSolver) -> AbstractSDPSolver:
        return self.small if solver is self.large else self.large

    def solve(self, problem: cp.Problem, what: str, variables: Iterable = ()) -> SolverOutcome:
        variables = list(variables)
        return self.run(lambda s: (o := s.solve(problem, what, variables), o, None), conic_dimension(problem))[1]

    def run(self, attempt: Attempt[T], size: int, *, say: Callable[[str], None] | None = None
            ) -> tuple[T, SolverOutcome]:
        first = self.choose(size)
        why = (f"{self.name}: {first.name} (PSD cone dimension {int(size)}; {self.large.name} from "
               f"{self.threshold})")
        say = say or (lambda _: None)

        def done(res, out, attempts, note):
            full = "; ".join(v for v in (note, out.note) if v)
            return res, dataclasses.replace(out, requested=self.name, attempts=tuple(attempts), note=full)

        second = self.other(first) if self.fallback else None
        try:
            r1, o1, c1 = attempt(first)
        except DesignError as e1:
            if second is None:
                raise
            say(f"{first.name} returned no point ({e1.status}); re-solving with {second.name}")
            a1 = {"solver": first.name, "status": e1.status, "error": str(e1)}
            try:
                r2, o2, c2 = attempt(second)
            except DesignError as e2:
                raise DesignError(f"{e2} (auto: {first.name} first: {e1})", status=e2.status, spec=e2.spec) from None
            return done(r2, o2, (a1, _attempt_record(second.name, o2, c2)),
                        f"{why} returned no point ({e1.status}); fell back to {second.name}"
                        + (", whose point is not verified either" if c2 else ""))
        a1 = _attempt_record(first.name, o1, c1)
        if not c1 or second is None:
            return done(r1, o1, (a1,), why + (" not verified" if c1 else ""))
        say(f"{first.name}'s point is not verified; re-solving with {second.name}")
        try:
            r2, o2, c2 = attempt(second)
        except DesignError as e2:
            return done(r1, o1, (a1, {"solver": second.name, "status": e2.status, "error": str(e2)}),
                        f"{why} not verified; {second.name} returned no point ({e2.status}); returned "
                        f"{first.name}'s point, unverified")
        att = (a1, _attempt_record(second.name, o2, c2))
        if not c2:
            return done(r2, o2, att, f"{why} not verified ({'; '.join(c1)}); fell back to {second.name}: verified")
        best = (r2, o2, second) if len(c2) < len(c1) else (r1, o1, first)
        return done(best[0], best[1], att,
                    f"{why} not verified; {second.name} not verified either; returned {best[2].name}'s point "
                    f"(fewer failed clauses: {min(len(c1), len(c2))} vs {max(len(c1), len(c2))}), unverified")

    def with_options(self, **options: Any) -> Auto:
        return dataclasses.replace(self, small=self.small.with_options(**options),
                                   large=self.large.with_options(**options))


def from_name(name: str, arg: str = "solver") -> AbstractSDPSolver:
    """The solver object a registered name means (`tsfm_jax.registry`, kind "solver":
    "auto" -> Auto(), "clarabel" -> Clarabel(), ..., and any solver registered there), built
    with its defaults; ValueError naming `arg` when unknown or not an AbstractSDPSolver.
    For the command line: the Python API takes objects."""
    s = str(name).lower()
    cls = registry.load("solver", s, arg)
    if not (isinstance(cls, type) and issubclass(cls, AbstractSDPSolver)):
        raise ValueError(f"{arg}: {s!r} is registered as {registry.entry('solver', s).target!r}, which is not "
                         f"an AbstractSDPSolver subclass")
    return cls()


def as_solver(solver, arg: str = "solver") -> AbstractSDPSolver:
    """`solver` as an AbstractSDPSolver: an object is returned as is; anything else (a
    name such as "clarabel" included) is a ValueError naming `arg`, before any solver runs."""
    if isinstance(solver, AbstractSDPSolver):
        return solver
    if isinstance(solver, str):
        same = [c.__name__ for c in (Auto, Clarabel, SCS, IPM) if c.name == solver.lower()]
        raise ValueError(f"{arg}: pass an object such as {(same or ['Clarabel'])[0]}(), got {solver!r}")
    raise ValueError(f"{arg}: expected a solver object (Auto(), Clarabel(), SCS(), IPM(), or a subclass of "
                     f"AbstractSDPSolver), got {type(solver).__name__}")
