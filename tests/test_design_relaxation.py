"""The relaxations and Lyapunov classes in the LMI families, against independent references:

- Tanaka's conditions written out by hand (Phi_ii < 0, Phi_ij + Phi_ji < 0 in cvxpy, not
  through core/relaxation.py) give the analysis gamma of `Polya(0)` and `Tanaka()` on a
  grid of 2-rule models, and Polya(d + 1) is never more conservative than Polya(d), nor
  any relaxation than `EveryPair()`;
- on a 1-rule model every class gives the Lyapunov optimum (the squared H2 norm from
  scipy.linalg.solve_continuous_lyapunov);
- the `ParameterDependent()` analysis gamma of Example 2 lies between the blended grid's
  true worst and the common-X gamma of the same relaxation;
- the dual gradient of every class against central finite differences;
- bad input is one ValueError line naming the argument, before any solve.
"""

import dataclasses
import re

import _reference
import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg
from _guards import no_solve, one_line_error_before_any_solve

from tsfm_jax.cli import main
from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.core.lyapunov import Common, MembershipDependent, ParameterDependent
from tsfm_jax.core.relaxation import EveryPair, Polya, Tanaka, Tuan
from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring
from tsfm_jax.synthesis import Design, DesignError, Specification, certify_gains, design
from tsfm_jax.synthesis.gradient import GammaAnalysis

RELAX = [EveryPair(), Tanaka(), Tuan(), Polya(degree=1), Polya(degree=2)]


def _two_rule(a: float, c: float):
    """x1' = x2, x2' = a_i x1 - 0.3 x2 + u + w, z = [x1; 0.1 u], rules a = (1, a); gains
    whose cross pair (0, 1) is weak by c (fixed, not designed)."""
    A = np.array([[[0.0, 1.0], [1.0, -0.3]], [[0.0, 1.0], [a, -0.3]]])
    B1 = np.tile(np.array([[0.0], [1.0]]), (2, 1, 1))
    C = np.tile(np.array([[1.0, 0.0], [0.0, 0.0]]), (2, 1, 1))
    D = np.tile(np.array([[0.0], [0.1]]), (2, 1, 1))
    K = np.array([[[-3.0, -2.0]], [[-3.0 - a + c, -2.5]]])
    return {"A": A, "B1": B1, "B2": B1.copy(), "C": C, "D": D, "constant_premises": True}, K


def _tanaka_by_hand(model, K, eps=1e-9) -> float:
    """min g s.t. [[Acl X + X Acl', X Ccl'], [Ccl X, -g I]] summed as Tanaka's conditions,
    eq. (34) per rule, trace Z <= 1: written here without the package's LMI code (inf when
    infeasible)."""
    A, B1, B2, C, D = (np.asarray(model[k]) for k in ("A", "B1", "B2", "C", "D"))
    n, q = A.shape[1], C.shape[1]
    X, Z, g = cp.Variable((n, n), symmetric=True), cp.Variable((1, 1), symmetric=True), cp.Variable()

    def phi(i, j):
        Acl, Ccl = A[i] + B1[i] @ K[j], C[i] + D[i] @ K[j]
        return cp.bmat([[Acl @ X + X @ Acl.T, X @ Ccl.T], [Ccl @ X, -g * np.eye(q)]])

    cons = [cp.trace(Z) <= 1] + [cp.bmat([[X, B2[i]], [B2[i].T, Z]]) >> eps * np.eye(n + 1) for i in range(2)]
    cons += [-phi(0, 0) >> eps * np.eye(n + q), -phi(1, 1) >> eps * np.eye(n + q),
             -(phi(0, 1) + phi(1, 0)) >> 2 * eps * np.eye(n + q)]
    prob = cp.Problem(cp.Minimize(g), cons)
    prob.solve(solver="CLARABEL")
    return float(g.value) if prob.status == "optimal" else float("inf")


def _gamma(model, K, rel) -> float:
    """The analysis gamma of `rel` (inf: no certificate of this class)."""
    try:
        return GammaAnalysis(model, relaxation=rel, eps=1e-9).solve(K)["z"].gamma
    except DesignError:
        return float("inf")


GRID = [(a, c) for a in (2.0, 4.0) for c in (0.5, 2.0, 4.0)]


@pytest.mark.parametrize("a, c", GRID)
def test_polya0_is_tanaka_and_the_degree_never_hurts(a, c):
    """Feasibility and gamma: Polya(0) = Tanaka() = the hand-written conditions; along
    EveryPair -> Tanaka -> Polya(1) -> Polya(2) gamma never grows (inf: infeasible)."""
    model, K = _two_rule(a, c)
    ref = _tanaka_by_hand(model, K)
    gam = {str(r): _gamma(model, K, r) for r in RELAX + [Polya(0)]}
    for k in ("Tanaka()", "Polya(degree=0)"):
        assert (np.isinf(gam[k]) and np.isinf(ref)) or gam[k] == pytest.approx(ref, rel=1e-5), (k, gam[k], ref)
    chain = [gam["EveryPair()"], gam["Tanaka()"], gam["Polya(degree=1)"], gam["Polya(degree=2)"]]
    assert all(b <= a_ * (1 + 1e-6) for a_, b in zip(chain, chain[1:], strict=False)), chain
    assert gam["Tuan()"] <= gam["EveryPair()"] * (1 + 1e-6)
    if a == 4.0 and c < 4.0:  # the cross pair (1, 0) alone has no X: only a relaxation certifies
        assert np.isinf(gam["EveryPair()"]) and np.isfinite(gam["Tanaka()"])


def test_every_class_gives_the_lyapunov_optimum_on_one_rule():
    """r = 1: every relaxation and every Lyapunov class (membership-dependent with zero and
    with large rate bounds too) certify the squared H2 norm itself."""
    A = np.array([[0.0, 1.0], [-2.0, -0.7]])
    B2 = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0], [0.3, 0.2]])
    model = {"A": A, "B1": B2.copy(), "B2": B2, "C": C, "D": np.zeros((2, 1)), "constant_premises": True}
    W = scipy.linalg.solve_continuous_lyapunov(A, -B2 @ B2.T)
    h2sq = float(np.trace(C @ W @ C.T))
    for rel in RELAX:
        for ly in (Common(), ParameterDependent(), MembershipDependent(rate_bounds=(0.0,)),
                   MembershipDependent(rate_bounds=(5.0,))):
            cert = certify_gains(model, np.zeros((1, 1, 2)), relaxation=rel, lyapunov=ly)
            assert cert.verified, (rel, ly, cert.reasons)
            assert h2sq <= cert.gamma["z"] <= h2sq * (1 + 1e-3), (rel, ly, cert.gamma, h2sq)
            assert cert.relaxation == rel and cert.lyapunov == ly


@pytest.mark.slow
def test_parameter_dependent_analysis_of_example2_is_between_truth_and_common_x():
    plant = HalfCar()
    d = design(plant, -30.0)
    for rel in (Tanaka(),):
        common = certify_gains(plant, d.K, relaxation=rel)
        pd = certify_gains(plant, d.K, relaxation=rel, lyapunov=ParameterDependent())
        assert pd.verified and common.verified, pd.reasons + common.reasons
        assert "constant memberships" in pd.holds_for and "time-varying" in common.holds_for
        for c in ("ride", "constraint"):
            blend = pd.channels[c].worst_blend
            assert blend <= pd.gamma[c] <= common.gamma[c] * (1 + 1e-6)
            assert pd.gamma[c] < 0.99 * common.gamma[c]  # the parameter-dependent X buys something


def _small():
    K = np.array([[[-6.0, -3.0]], [[-7.5, -2.6]]])
    return {**_reference.two_rule_model(), "constant_premises": True}, K


@pytest.mark.parametrize("rel", [EveryPair(), Tanaka(), Tuan(), Polya(degree=1)], ids=str)
@pytest.mark.parametrize("ly", [Common(), ParameterDependent()], ids=str)
def test_dual_gradient_of_every_class_against_finite_differences(rel, ly):
    model, K = _small()
    ga = GammaAnalysis(model, relaxation=rel, lyapunov=ly)
    out = ga.solve(K)["z"]
    assert out.kkt["stationarity_gamma"] < 1e-7 and out.kkt["stationarity_X"] < 1e-6, out.kkt
    assert out.kkt["lmi_margin"] > 0
    rng = np.random.default_rng(0)
    for _ in range(2):
        Dk = rng.standard_normal(K.shape)
        Dk *= np.linalg.norm(K) / np.linalg.norm(Dk)
        h = 1e-4
        fd = (ga.solve(K + h * Dk)["z"].gamma - ga.solve(K - h * Dk)["z"].gamma) / (2 * h)
        assert np.sum(out.grad * Dk) == pytest.approx(fd, rel=2e-4, abs=1e-7)


def test_common_form_design_takes_the_relaxation():
    """Form (b) with Tanaka / Polya(1): the design gamma is no larger than every pair's,
    the certificate recomputes the relaxation's conditions and checks blends (no pair claim)."""
    ms = MassSpring()
    base = Specification(objective=("z",), bounds={"effort": 1.0}, form="common", structured=False,
                         lmi_surfaces=False, blend_samples=4)
    g = {}
    for rel in (EveryPair(), Tanaka(), Polya(degree=1)):
        d = design(ms, -10.0, dataclasses.replace(base, relaxation=rel))
        assert d.verified, (rel, d.reasons)
        assert d.certificate.relaxation == rel and d.spec.relaxation == rel
        assert d.certificate.stability_over == ("pairs" if rel == EveryPair() else "grid")
        g[str(rel)] = d.certificate.channels["z"].gamma
    assert g["Polya(degree=1)"] <= g["Tanaka()"] * (1 + 1e-4) <= g["EveryPair()"] * (1 + 2e-4)


def test_peak_analysis_and_input_bound_take_the_relaxation():
    p = InvertedPendulum()
    d = design(p, -4.0)
    n = d.K.shape[2]
    iset = InitialSet.box(-0.1 * np.ones(n), 0.1 * np.ones(n))
    ev = certify_gains(p, d.K, ("angle", "effort"), peak=("effort",), input_bound=(50.0,), initial_set=iset)
    ta = certify_gains(p, d.K, ("angle", "effort"), peak=("effort",), input_bound=(50.0,), initial_set=iset,
                       relaxation=Tanaka())
    assert ta.channels["effort"].lmi_margin > 0 and ta.input_bound.decay_margin > 0
    assert ta.gamma["effort"] <= ev.gamma["effort"] * (1 + 1e-4)
    assert max(ta.input_bound.mu) <= max(ev.input_bound.mu) * (1 + 1e-4)


def test_parameter_dependent_design_on_constant_premises():
    """Form (c) with X_k per rule and the relaxation over (plant, Lyapunov index): verified
    on a 2-rule model with constant premises, and no worse than the common X."""
    model, _ = _small()
    base = Specification(objective=("z",), structured=False, lmi_surfaces=False, blend_samples=4)
    dc = design(model, -2.0, base)
    dp = design(model, -2.0, dataclasses.replace(base, relaxation=Tanaka(), lyapunov=ParameterDependent()))
    assert dp.verified, dp.reasons
    assert dp.certificate.lyapunov == ParameterDependent() and dp.certificate.channels["z"].X.shape == (2, 2, 2)
    assert dp.certificate.channels["z"].gamma <= dc.certificate.channels["z"].gamma * (1 + 1e-4)


def test_specification_records_the_classes():
    s = Specification(relaxation=Polya(degree=2), lyapunov=ParameterDependent())
    back = Specification.from_dict(s.to_dict())
    assert back.relaxation == Polya(degree=2) and back.lyapunov == ParameterDependent()
    old = {k: v for k, v in Specification(form="common", structured=False).to_dict().items()
           if k not in ("relaxation", "lyapunov")}
    assert Specification.from_dict({**old, "relaxed": True}).relaxation == Tanaka()
    assert Specification.from_dict(old).relaxation == EveryPair()


@pytest.mark.parametrize("make, match", [
    (lambda: Polya(degree=-1), "degree: expected an integer >= 0"),
    (lambda: Specification(relaxation=Tuan()), r"relaxation: Tuan\(\) needs form 'common'"),
    (lambda: Specification(lyapunov=MembershipDependent()), "lyapunov: MembershipDependent"),
    (lambda: design(InvertedPendulum(), -4.0, Specification(objective=("angle",), bounds={"effort": 1.0},
                                                            lyapunov=ParameterDependent(), peak=())),
     "lyapunov: ParameterDependent.. needs premises that are constant parameters"),
    (lambda: certify_gains(InvertedPendulum(), np.zeros((4, 1, 4)), lyapunov=ParameterDependent()),
     "lyapunov: ParameterDependent.. needs premises that are constant parameters"),
    (lambda: GammaAnalysis(MassSpring(), lyapunov=ParameterDependent()), "lyapunov: ParameterDependent"),
    (lambda: certify_gains(MassSpring(), np.zeros((4, 1, 4)), relaxation="tanaka"),
     "relaxation: expected a relaxation object"),
])
def test_bad_input_is_one_line_before_any_solve(make, match, monkeypatch):
    one_line_error_before_any_solve(make, match, monkeypatch)


def test_the_flag_comes_from_the_sector_declaration():
    assert HalfCar().ts_model().constant_premises is True
    assert InvertedPendulum().ts_model().constant_premises is False
    assert MassSpring().ts_model().constant_premises is False
    m = HalfCar().ts_model()
    assert type(m).from_dict(m.to_dict()).constant_premises is True


@pytest.mark.parametrize("argv, match", [
    (["--relaxation", "polya:-1"], "--relaxation: degree: expected an integer >= 0"),
    (["--relaxation", "sos"], "--relaxation: expected one of every-pair"),
    (["--lyapunov", "parameter"], "lyapunov: ParameterDependent.. needs premises that are constant parameters"),
    (["--relaxation", "tanaka"], r"relaxation: Tanaka\(\) needs form 'common'"),
])
def test_cli_classes_exit_2_before_any_solve(argv, match, tmp_path, capsys, monkeypatch):
    no_solve(monkeypatch)
    assert main(["design", "inverted-pendulum", "--quiet", "--out", str(tmp_path / "d.json"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err


def test_cli_prints_the_class(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert main(["design", "mass-spring", "--quiet", "--unstructured", "--relaxation", "tanaka", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "certificate: Tanaka(), Common(); holds for any memberships" in text
    d = Design.from_json(out)
    assert d.spec.relaxation == Tanaka() and d.certificate.relaxation == Tanaka() and d.spec.form == "common"
