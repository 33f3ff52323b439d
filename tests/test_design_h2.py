"""The H2 SDP (Lemma 2 (b), (c); eqs. (33)-(35), (44)-(47)) against independent optima,
DPP re-use, and the solver-outcome messages."""

import numpy as np
import pytest
import scipy.linalg

from tsfm_jax.core.relaxation import Tanaka
from tsfm_jax.plants import MassSpring
from tsfm_jax.synthesis import (
    DesignError,
    DesignProblem,
    FailedDesign,
    Specification,
    design,
    design_sweep,
    pdc_h2,
)

NO_LMI = Specification(lmi_surfaces=False)  # the model's only channel; no eq. (58) surfaces


def _single_rule(seed=0, n=3, m=1, p=2):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B1 = rng.normal(size=(n, m))
    B2 = rng.normal(size=(n, p))
    Cx = rng.normal(size=(2, n))
    Du = np.diag(rng.uniform(0.5, 2.0, size=m))
    # z = [Cx x; Du u]: D'C = 0, D'D = Du'Du > 0
    C = np.vstack([Cx, np.zeros((m, n))])
    D = np.vstack([np.zeros((2, m)), Du])
    return {"A": A, "B1": B1, "B2": B2, "C": C, "D": D}


def _riccati_optimum(s):
    """Optimal squared H2 norm of state feedback: trace(B2' P B2), P from the CARE."""
    Q = s["C"].T @ s["C"]
    R = s["D"].T @ s["D"]
    P = scipy.linalg.solve_continuous_are(s["A"], s["B1"], Q, R)
    return float(np.trace(s["B2"].T @ P @ s["B2"])), -np.linalg.solve(R, s["B1"].T @ P)


@pytest.mark.parametrize("form", ["common", "dilated"])
@pytest.mark.parametrize("seed", [0, 1])
def test_single_rule_unstructured_equals_riccati(form, seed):
    s = _single_rule(seed)
    opt, K_opt = _riccati_optimum(s)
    spec = Specification(form=form, structured=False, lmi_surfaces=False, eps=1e-8)  # margin << 1e-4 tolerance
    d = pdc_h2(s, -1.0, spec) if form == "common" else design(s, -1.0, spec)
    assert d.verified, d.reasons
    assert d.gamma["z"] == pytest.approx(opt, rel=1e-4)
    true = d.certificate.channels["z"].worst_pair
    assert opt * (1 - 1e-6) <= true <= d.gamma["z"] * (1 + 1e-6)
    np.testing.assert_allclose(d.K[0], K_opt, rtol=1e-2, atol=1e-3 * np.abs(K_opt).max())


def test_structured_single_rule_no_better_than_riccati():
    s = _single_rule(3)
    opt, _ = _riccati_optimum(s)
    d = design(s, -2.0, NO_LMI)
    assert d.verified
    assert d.gamma["z"] >= opt * (1 - 1e-6)
    assert d.certificate.lemma3_ok


def test_dpp_sweep_does_not_recompile():
    model = MassSpring().ts_model()
    spec = Specification(objective=("z",), lmi_surfaces=False)
    prob = DesignProblem(model, spec)
    ds = design_sweep(model, [-10.0, -5.0, -2.0], spec, problem=prob)
    assert prob.compiles == 1
    assert [d.seconds["recompiled"] for d in ds] == [True, False, False]
    assert all(d.verified for d in ds)
    assert ds[1].seconds["compile"] < ds[0].seconds["compile"]
    # the same problem object in a second sweep (its spec by default) re-solves without recompiling
    (d,) = design_sweep(model, [-7.0], problem=prob)
    assert prob.compiles == 1 and d.verified and d.lam == -7.0 and d.spec.lmi_surfaces is False


def test_sweep_keeps_the_others_when_one_lam_fails():
    # lam = -3 is an uncontrollable mode of rule 0
    A = np.stack([np.diag([-2.0, -3.0]), np.diag([-2.0, -3.5])])
    B1 = np.stack([np.array([[1.0], [0.0]]), np.array([[1.0], [0.2]])])
    s = {"A": A, "B1": B1, "B2": np.ones((2, 2, 1)), "C": np.stack([np.eye(2)] * 2),
         "D": np.zeros((2, 2, 1))}
    out = design_sweep(s, [-1.0, -3.0, -2.5], NO_LMI)
    assert isinstance(out[1], FailedDesign) and "uncontrollable" in out[1].error
    assert not isinstance(out[0], FailedDesign) and not isinstance(out[2], FailedDesign)
    assert out[0].lam == -1.0 and out[2].lam == -2.5


def test_infeasible_bound_says_infeasible_and_which_spec():
    # a bound at half the Riccati optimum is provably infeasible (well-posed: D'D > 0)
    s = _single_rule(0)
    opt, _ = _riccati_optimum(s)
    rows = tuple(range(s["C"].shape[0]))
    s["channels"] = {"a": (rows, (0, 1)), "b": (rows, (0, 1))}
    bound = 0.5 * opt
    with pytest.raises(DesignError, match=r"^infeasible") as e:
        design(s, -1.0, Specification(objective="a", bounds={"b": bound}, structured=False, lmi_surfaces=False))
    assert f"channel b bounded by {bound:g}" in str(e.value)
    assert "unstructured PDC" in e.value.spec and "is 2 > 1" in str(e.value)


def test_bound_is_respected_and_relaxed_common_form():
    d = design(MassSpring(), -10.0, Specification(objective="z1", bounds={"z2": 0.5}, lmi_surfaces=False))
    assert d.verified and d.gamma["z2"] <= 0.5 * (1 + 1e-6)
    # Example 1 has D = 0 (cheap control): its unstructured H2 problem has no minimizer,
    # so the relaxation is compared on a two-rule system with D'D > 0
    a, b = _single_rule(4), _single_rule(5)
    s = {k: np.stack([a[k], a[k] + 0.3 * (b[k] - a[k])]) for k in a}
    d2 = pdc_h2(s, -1.0, Specification(form="common", structured=False, relaxation=Tanaka(), lmi_surfaces=False))
    d3 = pdc_h2(s, -1.0, NO_LMI)
    assert d2.verified and d3.verified
    assert d2.gamma["z"] <= d3.gamma["z"] * (1 + 1e-5)  # the relaxation is less conservative


def test_the_basis_and_equality_forms_give_the_same_design(monkeypatch):
    """h2.py writes the eigenstructure of eq. (49) in two ways with one feasible set: the
    basis form (G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j]) in SDPs of at least
    AUTO_IPM_MIN_CONIC_DIM, the equality form (V_j free, B1_perp (A_j - lam I) V_j = 0) below.
    On Example 1 (forced into each form, the IPM at tol 1e-9): the same gammas to the solver's
    tolerance, both verified, Lemma 3 to rounding, and the forms are what they claim."""
    from tsfm_jax.synthesis import IPM, solver as solver_mod

    ms = MassSpring()
    spec = Specification(objective=("z",), bounds={"effort": 1.0}, lmi_surfaces=False, blend_samples=4)
    out = {}
    for form, threshold in (("equality", 10**9), ("basis", 0)):
        monkeypatch.setattr(solver_mod, "AUTO_IPM_MIN_CONIC_DIM", threshold)
        prob = DesignProblem(ms, spec)
        assert bool(prob.M) == (form == "basis") and (prob.lam_parameter is None) == (form == "basis")
        n_eq = sum(1 for c in prob.problem.constraints if type(c).__name__ in ("Zero", "Equality"))
        assert (n_eq == 0) == (form == "basis")
        out[form] = design_sweep(ms, [-10.0], spec, solver=IPM(tol=1e-9), problem=prob, progress=False)[0]
    for d in out.values():
        assert d.verified, d.reasons
        sys0 = ms.ts_model().to_system()
        for j in range(sys0.r):
            s = np.linalg.svd(sys0.A[j] + sys0.B1[j] @ d.K[j] + 10.0 * np.eye(sys0.n), compute_uv=False)
            assert s[-1] <= 1e-10 * max(s[0], 1.0)
    for c in ("z", "effort"):
        assert out["basis"].gamma[c] == pytest.approx(out["equality"].gamma[c], rel=1e-6)
