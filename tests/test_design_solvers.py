"""Solver objects (synthesis/solver.py): the one try-and-fall-back (`Auto.run`) on scripted
attempts, a user's own solver through `design` (recorded by name, its settings reaching the
backend), the defaults, the command line's names, and no keyword solver options anywhere
(the options are the solver object's fields).

References: scripted attempts with known outcomes (the fallback rule, by hand); cvxpy's own
Clarabel call with the same settings (iterations, status); python-control-free SciPy
Lyapunov norms through the certificate (`_reference.true_worst_h2`)."""

from __future__ import annotations

import dataclasses
import inspect
import warnings

import _reference as ref
import cvxpy as cp
import numpy as np
import pytest

from tsfm_jax.baselines.hinf import hinf_pdc
from tsfm_jax.cli import build_parser
from tsfm_jax.plants import MassSpring
from tsfm_jax.refinement import refine
from tsfm_jax.refinement.recertify import certify_fixed, refined_design
from tsfm_jax.synthesis import (
    IPM,
    SCS,
    AbstractCvxpySolver,
    AbstractSDPSolver,
    Auto,
    Clarabel,
    Design,
    DesignError,
    DesignProblem,
    GammaAnalysis,
    SolverOutcome,
    Specification,
    certified_gamma,
    certify_gains,
    check_point,
    design,
    design_sensitivity,
    design_sweep,
    pdc_h2,
    sensitivity_sweep,
    sliding_lmi,
)

EX1 = Specification(objective=("z",), bounds={"effort": 1.0})  # MassSpring().design_spec()
QUICK = dataclasses.replace(EX1, lmi_surfaces=False, blend_samples=8)


# ---------------------------------------------------------------------------------------
# the one fallback, on scripted attempts (no SDP): every branch of Auto.run
@dataclasses.dataclass(frozen=True, kw_only=True)
class _Named(AbstractSDPSolver):
    """A stand-in backend for scripted attempts (never solves anything)."""

    label: str

    @property
    def name(self) -> str:
        return self.label

    def solve(self, problem, what, variables=()):
        raise AssertionError("scripted: not called")


A, B = _Named(label="a"), _Named(label="b")


def _script(results):
    """attempt(solver) -> results[solver.name]: an exception to raise, or failed clauses."""
    calls = []

    def attempt(s):
        calls.append(s.name)
        r = results[s.name]
        if isinstance(r, Exception):
            raise r
        return f"point of {s.name}", SolverOutcome(solver=s.name, status="optimal"), r

    return attempt, calls


def _auto(**kw):
    return Auto(threshold=10, small=A, large=B, **kw)


@pytest.mark.parametrize("size, first", [(9, "a"), (10, "b"), (0, "a"), (10**6, "b")])
def test_auto_first_choice_is_the_size_rule(size, first):
    attempt, calls = _script({"a": [], "b": []})
    res, out = _auto().run(attempt, size)
    assert calls == [first] and res == f"point of {first}"
    assert out.requested == "auto" and out.solver == first and not out.fell_back
    assert out.attempts == ({"solver": first, "status": "optimal", "verified": True, "reasons": []},)
    assert out.note == f"auto: {first} (PSD cone dimension {size}; b from 10)"


def test_auto_no_point_then_the_other():
    attempt, calls = _script({"a": DesignError("no solution: x", status="solver_error"), "b": []})
    res, out = _auto().run(attempt, 1)
    assert calls == ["a", "b"] and res == "point of b" and out.fell_back
    assert out.attempts[0] == {"solver": "a", "status": "solver_error", "error": "no solution: x"}
    assert "fell back to b" in out.note and "not verified" not in out.note


def test_auto_no_point_from_either_raises_naming_both():
    attempt, _ = _script({"a": DesignError("no solution: A", status="s1"), "b": DesignError("infeasible: B", status="s2")})
    with pytest.raises(DesignError, match=r"^infeasible: B \(auto: a first: no solution: A\)") as e:
        _auto().run(attempt, 1)
    assert e.value.status == "s2"


def test_auto_unverified_then_verified_other():
    attempt, calls = _script({"a": ["clause 1"], "b": []})
    res, out = _auto().run(attempt, 1)
    assert calls == ["a", "b"] and res == "point of b"
    assert [a["verified"] for a in out.attempts] == [False, True]
    assert out.note.endswith("not verified (clause 1); fell back to b: verified")


@pytest.mark.parametrize("ra, rb, winner", [(["x"], ["y"], "a"), (["x", "y"], ["z"], "b"), (["x"], ["y", "z"], "a")])
def test_auto_neither_verifies_returns_fewer_failed_clauses_first_on_tie(ra, rb, winner):
    attempt, _ = _script({"a": ra, "b": rb})
    res, out = _auto().run(attempt, 1)
    assert res == f"point of {winner}" and out.solver == winner
    assert "not verified either" in out.note and out.note.endswith("unverified")


def test_auto_unverified_and_no_point_from_the_other_keeps_the_first():
    attempt, _ = _script({"a": ["x"], "b": DesignError("no solution", status="s")})
    res, out = _auto().run(attempt, 1)
    assert res == "point of a" and out.attempts[1] == {"solver": "b", "status": "s", "error": "no solution"}


def test_auto_without_fallback_makes_one_attempt():
    attempt, calls = _script({"a": ["x"], "b": []})
    res, out = _auto(fallback=False).run(attempt, 1)
    assert calls == ["a"] and res == "point of a" and not out.fell_back and out.requested == "auto"
    attempt, calls = _script({"a": DesignError("no solution", status="s"), "b": []})
    with pytest.raises(DesignError, match="^no solution$"):
        _auto(fallback=False).run(attempt, 1)
    assert calls == ["a"]


def test_a_backend_makes_one_attempt_and_records_no_strategy():
    attempt, calls = _script({"a": ["x"]})
    res, out = A.run(attempt, 10**6)
    assert calls == ["a"] and res == "point of a" and out.requested == "" and out.attempts == ()


@pytest.mark.parametrize("kw, match", [({"threshold": -1}, "threshold:"), ({"threshold": 2.5}, "threshold:"),
                                       ({"threshold": True}, "threshold:"), ({"small": "clarabel"}, "small:"),
                                       ({"large": None}, "large:")])
def test_auto_fields_are_checked(kw, match):
    with pytest.raises(ValueError, match=match):
        Auto(**kw)


def test_solver_options_are_fields_and_frozen():
    c = Clarabel(max_iter=7, options={"tol_ktratio": 1e-7})
    assert c.solver_options() == {"max_iter": 7, "tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8,
                                  "tol_ktratio": 1e-7}
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.max_iter = 8
    with pytest.raises(TypeError):
        c.options["max_iter"] = 8
    assert SCS().solver_options() == {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 100_000}
    assert IPM().solver_options() == {"tol": 1e-7, "max_iter": 100, "threads": 1, "reg": 0.0, "equilibrate": True}
    a = Auto().with_options(max_iter=5, verbose=True)
    assert a.small.max_iter == 5 and a.large.max_iter == 5 and a.small.verbose and a.large.verbose
    with pytest.raises(TypeError, match="takes no options"):
        A.with_options(verbose=True)
    with pytest.raises(TypeError, match="abstract"):
        AbstractSDPSolver()


# ---------------------------------------------------------------------------------------
# a user's own solver: subclass, no registry
@dataclasses.dataclass(frozen=True, kw_only=True)
class TightClarabel(AbstractCvxpySolver):
    """cvxpy's Clarabel with other settings."""

    tol_gap_abs: float = 1e-10
    tol_gap_rel: float = 1e-10
    max_iter: int = 200

    name = "tight_clarabel"
    cvxpy_solver = cp.CLARABEL


@dataclasses.dataclass(frozen=True, kw_only=True)
class Counting(AbstractSDPSolver):
    """A tiny solver of one's own: SCS's splitting method at tight tolerance would do as
    well; here Clarabel through cvxpy, called directly, the status discipline by
    `check_point`, and a count of the SDPs it solved (a mutable list held by a frozen
    object)."""

    calls: list = dataclasses.field(default_factory=list)

    name = "counting"

    def solve(self, problem, what, variables=()):
        self.calls.append(what)
        problem.solve(solver=cp.CLARABEL)
        return check_point(problem, str(problem.status), self.name, what, variables, 0.0)


def test_own_cvxpy_solver_through_design_is_recorded_and_round_trips(tmp_path):
    ms = MassSpring()
    d = design(ms, -10.0, QUICK, solver=TightClarabel())
    assert d.verified, d.reasons
    assert d.solver_name == "tight_clarabel" and d.certificate.solver.requested == ""
    # a true bound (SciPy Lyapunov, independent of certify.py), and the same optimum as Clarabel
    for c, g in d.gamma.items():
        assert ref.true_worst_h2(ms.ts_model(), d.K, c) <= g * (1 + 1e-6)
    base = design(ms, -10.0, QUICK, solver=Clarabel())
    assert d.gamma["z"] == pytest.approx(base.gamma["z"], rel=1e-5)
    d.to_json(tmp_path / "d.json")
    e = Design.from_json(tmp_path / "d.json")
    assert e.solver_name == "tight_clarabel" and e.certificate.solver == d.certificate.solver


def test_own_solver_settings_reach_the_backend():
    # max_iter=3 stops Clarabel after 3 iterations, as cvxpy's own call with the same setting
    ms = MassSpring().ts_model()
    prob = DesignProblem(ms, EX1)
    out = prob.solve(-10.0, solver=TightClarabel(max_iter=3))
    direct = cp.Problem(prob.problem.objective, prob.problem.constraints)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        direct.solve(solver=cp.CLARABEL, max_iter=3, tol_gap_abs=1e-10, tol_gap_rel=1e-10)
    assert out.iterations == direct.solver_stats.num_iters == 3
    assert out.status == out.outcome.status == str(direct.status) != "optimal"
    assert out.solver_name == out.outcome.solver == "tight_clarabel"


def test_tiny_own_solver_inside_auto_is_chosen_and_recorded():
    ms = MassSpring()
    own = Counting()
    d = design(ms, -10.0, dataclasses.replace(EX1, blend_samples=8), solver=Auto(small=own))
    out = d.certificate.solver
    assert d.verified and d.solver_name == "counting" and out.requested == "auto" and not out.fell_back
    assert out.note.startswith("auto: counting (PSD cone dimension 1630; ipm from 2500)")
    # the design SDP and the 4 rules' sliding-surface SDPs (eq. (58)) went to it
    assert len(own.calls) == 1 + 4 and sum("eq. (58)" in w for w in own.calls) == 4
    c = certify_gains(ms, d.K, "z", lam=-10.0, bounds=EX1.bounds, solver=own, n_random=8)
    assert c.verified and c.solver.solver == "counting"


def test_defaults_are_auto_everywhere():
    fns = [design, design_sweep, pdc_h2, certify_gains, sliding_lmi, DesignProblem.solve, hinf_pdc, refine,
           certify_fixed, refined_design]
    for fn in fns:
        default = inspect.signature(fn).parameters["solver"].default
        assert isinstance(default, Auto) and default == Auto(), fn.__name__


def test_cli_names_parse_into_objects():
    from tsfm_jax.synthesis.solver import from_name

    assert from_name("auto") == Auto() and from_name("clarabel") == Clarabel()
    assert from_name("scs") == SCS() and from_name("ipm") == IPM()
    with pytest.raises(ValueError, match="--solver: .*expected one of"):
        from_name("mosek", "--solver")
    assert build_parser().parse_args(["design", "mass_spring", "--solver", "ipm"]).solver == "ipm"


# ---------------------------------------------------------------------------------------
# no keyword solver options: the options are the solver object's fields
def _tiny():
    from test_design_certify import _random_ts

    return _random_ts(0)


NO_KWARGS = [design, design_sweep, pdc_h2, DesignProblem.__init__, DesignProblem.solve, certify_gains, sliding_lmi,
             design_sensitivity, sensitivity_sweep, GammaAnalysis.__init__, certified_gamma]


@pytest.mark.parametrize("fn", NO_KWARGS, ids=lambda f: f.__qualname__)
def test_no_keyword_options(fn):
    kinds = [p.kind for p in inspect.signature(fn).parameters.values()]
    assert inspect.Parameter.VAR_KEYWORD not in kinds and inspect.Parameter.VAR_POSITIONAL not in kinds


def test_solver_options_are_fields_and_take_effect():
    """A solver option given as the object's field reaches the backend; given as a keyword
    of the call it is a TypeError before any solve."""
    s = _tiny()
    spec = Specification(objective=("z",), lmi_surfaces=False, blend_samples=8)
    K = design(s, -1.0, spec, solver=Clarabel()).K
    calls = {
        "design": lambda sv: design(s, -1.0, spec, solver=sv).gamma,
        "DesignProblem.solve": lambda sv: DesignProblem(s, spec).solve(-1.0, solver=sv).gamma,
        "certify_gains": lambda sv: certify_gains(s, K, "z", n_random=8, solver=sv).gamma,
        "sliding_lmi": lambda sv: sliding_lmi(s["A"], s["B1"], K, -1.0, solver=sv)[1],
    }
    for where, call in calls.items():
        short, full = call(Clarabel(max_iter=4)), call(Clarabel())
        # 4 iterations stop short of the optimum Clarabel reaches
        assert (short != full) if isinstance(short, dict) else not np.array_equal(short, full), where
    with pytest.raises(TypeError):
        design(s, -1.0, spec, solver=Clarabel(), max_iter=4)
    with pytest.raises(TypeError):
        certify_gains(s, K, "z", solver=Clarabel(), max_iter=4)
