"""Auto() (synthesis/solver.py, synthesis/algorithm.py): the size rule, the fallback to the
other solver when a point does not verify or no point is returned, what is recorded, and
every offered solver route on Example 1 and Example 2.

References: the a-posteriori certificate (true H2 norms, LMI margins, Lemma 3) of each
returned point; Example 1 at lam = -5 with the cheap-control objective "z" alone, where
ipm's point fails the Lemma 3 multiplicity clause and Clarabel's passes (measured)."""

from __future__ import annotations

import dataclasses

import pytest

from tsfm_jax.cli import build_parser
from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring
from tsfm_jax.synthesis import (
    AUTO_IPM_MIN_CONIC_DIM,
    IPM,
    SCS,
    Auto,
    Clarabel,
    DesignError,
    DesignProblem,
    SolverOutcome,
    Specification,
    algorithm as _algorithm,
    design,
    design_sweep,
)
from tsfm_jax.synthesis._result import Design
from tsfm_jax.synthesis.certify import certify_gains

EX1 = Specification(objective="z", bounds={"effort": 1.0})  # MassSpring().design_spec()
#: without the eq. (58) surfaces, 8 random blends in the certificate
QUICK = dict(lmi_surfaces=False, blend_samples=8)
EX1Q = dataclasses.replace(EX1, **QUICK)
EX2Q = Specification(objective=("ride", "constraint"), **QUICK)


# (plant classes, built in the test: not by every pytest-xdist worker at collection)
@pytest.mark.parametrize("cls,spec,expected", [
    (MassSpring, EX1, "clarabel"),
    (InvertedPendulum, Specification(objective="angle", bounds={"effort": 1.0}), "clarabel"),
    (HalfCar, Specification(objective=("ride", "constraint")), "ipm"),
], ids=["example1", "pendulum", "example2"])
def test_auto_choice_by_problem_size(cls, spec, expected):
    prob = DesignProblem(cls().ts_model(), spec)
    assert Auto().choose(prob.conic_dimension).name == expected
    assert (prob.conic_dimension >= AUTO_IPM_MIN_CONIC_DIM) == (expected == "ipm")
    auto = Auto()
    assert auto.threshold == AUTO_IPM_MIN_CONIC_DIM
    assert auto.choose(AUTO_IPM_MIN_CONIC_DIM - 1) is auto.small and auto.choose(AUTO_IPM_MIN_CONIC_DIM) is auto.large
    assert isinstance(auto.small, Clarabel) and isinstance(auto.large, IPM)


def test_auto_is_the_default_and_records_clarabel_on_example1():
    d = design(MassSpring(), -10.0, EX1Q)
    out = d.certificate.solver
    assert d.verified, d.reasons
    assert d.solver_name == "clarabel" and out.requested == "auto" and not out.fell_back
    assert [a["solver"] for a in out.attempts] == ["clarabel"] and out.note.startswith("auto: clarabel")


def test_auto_records_ipm_on_example2():
    d = design(HalfCar(), -30.0, EX2Q)
    out = d.certificate.solver
    assert d.verified, d.reasons
    assert d.solver_name == "ipm" and out.requested == "auto" and not out.fell_back
    # its fixed-gain analysis SDPs (64 pair blocks per channel) are above the size rule too
    c = certify_gains(HalfCar(), d.K, ["ride", "constraint"], lam=-30.0, n_random=8)
    assert c.verified, c.reasons
    assert c.solver.solver == "ipm" and c.solver.requested == "auto"


def test_unverified_first_point_falls_back_and_is_recorded(tmp_path):
    # Example 1, objective z alone (cheap control: the gains grow without bound along the
    # minimizing sequence), lam = -5: ipm's point fails Lemma 3's multiplicity clause
    ms = MassSpring().ts_model()
    # threshold 0: the first attempt goes to ipm
    d = design(ms, -5.0, Specification(objective="z", **QUICK), solver=Auto(threshold=0))
    out = d.certificate.solver
    assert d.verified, d.reasons
    assert d.solver_name == "clarabel" and out.requested == "auto" and out.fell_back
    first, second = out.attempts
    assert first["solver"] == "ipm" and first["verified"] is False
    assert any(r.startswith("Lemma 3") for r in first["reasons"])
    assert second == {"solver": "clarabel", "status": d.status, "verified": True, "reasons": []}
    assert "fell back to clarabel" in out.note
    # recorded in design.json (format 2) and read back
    p = tmp_path / "d.json"
    d.to_json(p)
    e = Design.from_json(p)
    assert e.certificate.solver == out and e.verified


def test_no_point_from_the_first_solver_falls_back(monkeypatch):
    real = DesignProblem.solve

    def failing(self, lam=None, *, solver=Auto(), **kw):
        if solver.name == "clarabel":
            raise DesignError("no solution: forced (test)", status="solver_error: forced")
        return real(self, lam, solver=solver, **kw)

    monkeypatch.setattr(DesignProblem, "solve", failing)
    d = design(MassSpring(), -10.0, EX1Q)
    out = d.certificate.solver
    assert d.verified and d.solver_name == "ipm" and out.fell_back
    assert out.attempts[0] == {"solver": "clarabel", "status": "solver_error: forced",
                               "error": "no solution: forced (test)"}
    assert out.attempts[1]["solver"] == "ipm" and out.attempts[1]["verified"]


def test_neither_verifies_returns_the_first_unverified_with_both_reasons(monkeypatch):
    real = _algorithm.certify_design

    def spoiled(*a, **kw):
        return dataclasses.replace(real(*a, **kw), note="spoiled by the test")

    monkeypatch.setattr(_algorithm, "certify_design", spoiled)
    d = design(MassSpring(), -10.0, EX1Q)
    out = d.certificate.solver
    assert not d.verified and d.solver_name == "clarabel"  # tie in failed clauses: the first attempt
    assert [a["solver"] for a in out.attempts] == ["clarabel", "ipm"]
    assert all(a["verified"] is False and a["reasons"] for a in out.attempts)
    assert "not verified either" in out.note


def test_neither_returns_a_point_raises_naming_both(monkeypatch):
    def failing(self, lam=None, *, solver=Auto(), **kw):
        raise DesignError(f"no solution: forced {solver.name}", status="solver_error")

    monkeypatch.setattr(DesignProblem, "solve", failing)
    with pytest.raises(DesignError, match="forced ipm.*auto: clarabel first: no solution: forced clarabel"):
        design(MassSpring(), -10.0, dataclasses.replace(EX1, lmi_surfaces=False))


def test_sweep_with_fallbacks_compiles_once_per_solver():
    ms = MassSpring().ts_model()
    spec = Specification(objective="z", **QUICK)
    prob = DesignProblem(ms, spec)
    # ipm first (threshold 0): it verifies at -10, not at -5 and -2 (Lemma 3): fallbacks
    ds = design_sweep(ms, [-10.0, -5.0, -2.0, -10.0], spec, problem=prob, solver=Auto(threshold=0))
    assert all(d.verified for d in ds), [d.reasons for d in ds]
    assert [d.solver_name for d in ds] == ["ipm", "clarabel", "clarabel", "ipm"]
    assert [d.certificate.solver.fell_back for d in ds] == [False, True, True, False]
    # one compiled program per solver, reused across the sweep (not one per switch)
    assert prob.compiles == 2


def test_certify_gains_auto_records_its_solver():
    ms = MassSpring()
    d = design(ms, -10.0, EX1Q, solver=Clarabel())
    c = certify_gains(ms, d.K, "z", lam=-10.0, bounds={"effort": 1.0}, n_random=8)
    assert c.verified, c.reasons
    assert c.solver.solver == "clarabel" and c.solver.requested == "auto" and not c.solver.fell_back


def test_old_outcomes_read_without_the_new_fields():
    old = {"solver": "clarabel", "status": "optimal", "iterations": 12, "solve_seconds": 0.1,
           "wall_seconds": 0.2, "note": ""}
    o = SolverOutcome.from_dict(old)
    assert o.requested == "" and o.attempts == () and not o.fell_back
    assert SolverOutcome.from_dict(o.to_dict()) == o


def test_cli_design_solver_defaults_to_auto():
    args = build_parser().parse_args(["design", "mass_spring"])
    assert args.solver == "auto"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["design", "mass_spring", "--solver", "nope"])


SCS_EX1 = ("SCS (eps 1e-7, measured 149 s on a loaded machine) returns optimal_inaccurate points whose "
           "LMI blocks miss definiteness by ~1e-5 and whose effort gamma is 1.00007 > its bound 1")


@pytest.mark.parametrize("solver", [Auto(), Clarabel(), IPM(), pytest.param(
    SCS(), marks=[pytest.mark.slow, pytest.mark.xfail(reason=SCS_EX1, strict=False)])], ids=lambda s: s.name)
def test_every_route_certifies_example1(solver):
    d = design(MassSpring(), -10.0, dataclasses.replace(EX1, blend_samples=8), solver=solver)
    assert d.verified, d.reasons
    assert d.certificate.solver.requested == ("auto" if isinstance(solver, Auto) else "")


@pytest.mark.slow
@pytest.mark.parametrize("solver", [Clarabel()], ids=lambda s: s.name)
def test_every_route_certifies_example2(solver):
    # auto: test_auto_records_ipm_on_example2; ipm: test_design_ipm.py; scs does not verify
    # Example 2 (README)
    d = design(HalfCar(), -30.0, EX2Q, solver=solver)
    assert d.verified, d.reasons
    assert d.solver_name == solver.name
