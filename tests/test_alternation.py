"""The alternating gain and Lyapunov steps (synthesis/alternation.py, `Specification.alternations`)
against independent references:

- the certified objective never increases over the rounds, and the result's is no larger
  than the plain design's;
- Lemma 3 holds to rounding on the result: K_j M_j = N_j with [M_j; N_j] from
  scipy.linalg.null_space, and lam an eigenvalue of each rule's loop (numpy.linalg.eigvals);
- the certified gamma bounds the squared H2 norm of the loops it covers, recomputed here
  by scipy.linalg.solve_continuous_lyapunov (pairs for `EveryPair()`, frozen blends for
  `Tanaka()` with `ParameterDependent()`);
- on a 1-rule model the result lies between the optimum of the H2 problem with the
  eigenstructure constraint (Nelder-Mead over the free Xi of an independent null-space
  parametrization) and 1% above it;
- the K-step alone keeps the previous gains feasible (its objective is no larger than the
  X-step's) and keeps K_j M_j = N_j;
- dropping the equality K_j M_j = N_j (a mutation of `lemma3_affine`) is caught: the rounds'
  gains fail the Lemma 3 clause;
- bad input is one ValueError line naming `alternations`, before any solve.
"""

import dataclasses

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from tsfm_jax.cli import main
from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.core.lyapunov import Common, ParameterDependent
from tsfm_jax.core.relaxation import EveryPair, Tanaka
from tsfm_jax.fuzzy import TSModel
from tsfm_jax.plants import InvertedPendulum
from tsfm_jax.synthesis import (
    ANALYSIS_LMI,
    DESIGN_LMI,
    Auto,
    Design,
    DesignProblem,
    Specification,
    alternation as alt,
    as_system,
    design,
    design_sweep,
    null_basis,
)
from tsfm_jax.synthesis.scaling import compute_scaling

LAM = -2.0


def _model(rules: int = 2) -> TSModel:
    """x''' = a_i x + b_i x' + c_i x'' + u + w-ish, z = x1, effort = 0.1 u (two channels), constant premises."""
    a, b, c = (1.0, 2.0), (-0.5, -0.2), (-0.3, -0.6)
    A = np.stack([[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [a[i], b[i], c[i]]] for i in range(rules)])
    B1 = np.tile(np.array([[0.0], [0.0], [1.0]]), (rules, 1, 1))
    B2 = np.tile(np.array([[0.0], [1.0], [0.5]]), (rules, 1, 1))
    C = np.tile(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), (rules, 1, 1))
    D = np.tile(np.array([[0.0], [0.1]]), (rules, 1, 1))
    return TSModel.from_dict({"A": A.tolist(), "B1": B1.tolist(), "B2": B2.tolist(), "C": C.tolist(),
                              "D": D.tolist(), "constant_premises": True,
                              "channels": [{"name": "z", "z_rows": [0], "w_cols": [0]},
                                           {"name": "effort", "z_rows": [1], "w_cols": [0]}]})


def _arrays(model):
    return tuple(np.asarray(getattr(model, k), float) for k in ("A", "B1", "B2", "C", "D"))


def _h2sq(Acl, B2, Ccl) -> float:
    """Squared H2 norm by scipy's Lyapunov solve (no balancing, no package code)."""
    assert np.max(np.linalg.eigvals(Acl).real) < 0
    W = scipy.linalg.solve_continuous_lyapunov(Acl, -B2 @ B2.T)
    return float(np.trace(Ccl @ W @ Ccl.T))


def _null(Aj, B1j, lam):
    """[M; N] of null([A - lam I, B1]) by scipy (independent of eigenstructure.null_basis)."""
    n = Aj.shape[0]
    V = scipy.linalg.null_space(np.hstack([Aj - lam * np.eye(n), B1j]))
    return V[:n], V[n:]


SPECS = {
    "common": Specification(objective=("z",), bounds={"effort": 0.5}, lmi_surfaces=False, blend_samples=4),
    "pd": Specification(objective=("z",), bounds={"effort": 0.5}, relaxation=Tanaka(), lyapunov=ParameterDependent(),
                        lmi_surfaces=False, blend_samples=4),
}


@pytest.fixture(scope="module", params=sorted(SPECS))
def pair(request):
    model = _model()
    spec = SPECS[request.param]
    return model, design(model, LAM, spec), design(model, LAM, dataclasses.replace(spec, alternations=4))


def test_monotone_and_no_worse_than_the_plain_design(pair):
    _, d0, d = pair
    assert d0.verified and d.verified, d.reasons
    rec = d.spec.extra["alternation"]
    taken = [r for r in rec["rounds"] if r["taken"]]
    assert len(taken) >= 2 and rec["rounds"][1]["taken"] and rec["rounds"][1]["verified"]
    values = [r["objective"] for r in taken]
    assert all(b <= a for a, b in zip(values, values[1:], strict=False)), values
    assert d.gamma["z"] == values[-1] <= d0.gamma["z"]
    assert d.gamma["effort"] <= 0.5 * (1 + 1e-6)
    assert rec["gamma_source"] == ANALYSIS_LMI and rec["start_gamma_source"] == DESIGN_LMI
    assert rec["start_gamma"] == d0.gamma and ANALYSIS_LMI in d.spec.text
    assert d.certificate.lyapunov == d.spec.lyapunov and d.certificate.relaxation == d.spec.relaxation


def test_lemma3_holds_to_rounding(pair):
    model, _, d = pair
    A, B1, *_ = _arrays(model)
    for j in range(A.shape[0]):
        M, N = _null(A[j], B1[j], LAM)
        assert np.abs(d.K[j] @ M - N).max() <= 1e-11 * max(1.0, np.abs(d.K[j]).max())
        ev = np.linalg.eigvals(A[j] + B1[j] @ d.K[j])
        assert np.min(np.abs(ev - LAM)) < 1e-9
    assert d.certificate.lemma3_ok and max(r.residual for r in d.certificate.lemma3) < 1e-12
    # the returned slack completion reproduces K (K = Y G^-1) and the surfaces annihilate the loop
    assert np.abs(d.K - np.linalg.solve(np.swapaxes(d.G, 1, 2), np.swapaxes(d.Y, 1, 2)).swapaxes(1, 2)).max() < 1e-10
    assert max(d.certificate.surfaces.exact_residual_rel) < 1e-9


def test_the_design_gains_lie_on_the_affine_set(pair):
    """The plain design's K (K = Y G^-1, eq. (51)) is N_j M_j^+ + Xi_j Q_j with Xi_j = K_j Q_j'."""
    model, d0, _ = pair
    A, B1, *_ = _arrays(model)
    K0, Q = alt.lemma3_affine(*null_basis(A, B1, LAM))
    for j in range(A.shape[0]):
        assert np.abs(Q[j] @ Q[j].T - np.eye(Q.shape[1])).max() < 1e-12
        M, _ = _null(A[j], B1[j], LAM)
        assert np.abs(Q[j] @ M).max() < 1e-12
        Xi = d0.K[j] @ Q[j].T
        assert np.abs(K0[j] + Xi @ Q[j] - d0.K[j]).max() <= 1e-9 * np.abs(d0.K[j]).max()


def test_certificate_bounds_the_true_norms(pair):
    model, _, d = pair
    A, B1, B2, C, D = _arrays(model)
    r = A.shape[0]
    rows = {"z": [0], "effort": [1]}
    if d.spec.relaxation == EveryPair():  # every pair loop (i, j)
        loops = [(np.eye(r)[i], np.eye(r)[j]) for i in range(r) for j in range(r)]
    else:  # blends only (constant h): vertices and a few interior points
        hs = [np.eye(r)[i] for i in range(r)] + [np.array([w, 1 - w]) for w in (0.25, 0.5, 0.8)]
        loops = [(h, h) for h in hs]
    for c, g in d.gamma.items():
        for hp, hk in loops:
            bl = lambda Mt, h: np.einsum("r,rab->ab", h, Mt)  # noqa: E731
            Kh = bl(d.K, hk)
            Acl = bl(A, hp) + bl(B1, hp) @ Kh
            Ccl = (bl(C, hp) + bl(D, hp) @ Kh)[rows[c]]
            assert _h2sq(Acl, bl(B2, hp)[:, [0]], Ccl) <= g * (1 + 1e-6)


def test_one_rule_matches_the_constrained_h2_optimum():
    """One rule, one channel z = [x1; 0.1 u] (the mapping's only channel)."""
    A, B1, B2, C, D = (x[:1] for x in _arrays(_model(1)))
    model = {"A": A, "B1": B1, "B2": B2, "C": C, "D": D}
    A, B1, B2, C, D = A[0], B1[0], B2[0], C[0], D[0]
    M, N = _null(A, B1, LAM)
    K0 = N @ np.linalg.pinv(M)
    Q = scipy.linalg.null_space(M.T).T

    def f(xi):
        K = K0 + xi.reshape(1, -1) @ Q
        Acl = A + B1 @ K
        if np.max(np.linalg.eigvals(Acl).real) >= 0:
            return 1e6
        return _h2sq(Acl, B2, C + D @ K)

    starts = np.random.default_rng(0).normal(size=(3, 2)) * 3
    best = min(scipy.optimize.minimize(f, x0, method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-12,
                                                                             "maxiter": 5000}).fun for x0 in starts)
    spec = Specification(objective=("z",), lmi_surfaces=False)
    d0 = design(model, LAM, spec)
    d = design(model, LAM, dataclasses.replace(spec, alternations=3))
    assert d.verified, d.reasons
    assert best * (1 - 1e-6) <= d.gamma["z"] <= min(d0.gamma["z"], 1.01 * best)
    assert d.gamma["z"] < d0.gamma["z"] * 0.99  # the plain design's certificate is 6% above there


def test_k_step_keeps_the_previous_gains_feasible():
    model = _model()
    spec = SPECS["pd"]
    d0 = design(model, LAM, spec)
    sys = as_system(model)
    cert = alt.x_step(sys, d0.K, d0.spec, LAM, Auto())
    sc = compute_scaling(sys, d0.spec.scaling)
    ss = sc.apply(sys)
    K0, Q = alt.lemma3_affine(*null_basis(ss.A, ss.B1, LAM))
    X = {c: cert.X[c] / sc.t[:, None] / sc.t[None, :] for c in ("z", "effort")}
    Ks, g, _ = alt.k_step(ss, K0, Q, X, ("z",), {"effort": 0.5}, Tanaka(), ParameterDependent(),
                          d0.spec.eps, Auto())
    assert g["z"] <= cert.channels["z"].solver_gamma * (1 + 1e-6) and g["effort"] <= 0.5 * (1 + 1e-7)
    K = Ks * sc.tu[None, :, None] / sc.t[None, None, :]
    A, B1, *_ = _arrays(model)
    for j in range(2):
        M, N = _null(A[j], B1[j], LAM)
        assert np.abs(K[j] @ M - N).max() < 1e-10


def test_design_sweep_alternates_at_each_lam():
    model = _model()
    spec = dataclasses.replace(SPECS["common"], alternations=1)
    out = design_sweep(model, [-2.0, -1.5], spec)
    for lam, d in zip((-2.0, -1.5), out, strict=True):
        assert d.verified and d.lam == lam, d.reasons
        assert d.gamma["z"] <= d.spec.extra["alternation"]["start_gamma"]["z"]
        assert max(r.residual for r in d.certificate.lemma3) < 1e-12


def test_dropping_the_lemma3_equality_is_caught(monkeypatch):
    """Mutation: K-step gains free (K0 = 0, Q = I): the rounds' gains leave Lemma 3 and the X-step's
    certificate names it, so no such round is taken."""
    model = _model()
    n = 3
    monkeypatch.setattr(alt, "lemma3_affine", lambda M, N: (np.zeros((2, 1, n)), np.tile(np.eye(n), (2, 1, 1))))
    d = design(model, LAM, dataclasses.replace(SPECS["common"], alternations=2))
    r1 = d.spec.extra["alternation"]["rounds"][1]
    assert not r1["verified"] and not r1["taken"]
    A, B1, *_ = _arrays(model)
    M, N = _null(A[0], B1[0], LAM)
    assert np.abs(d.K[0] @ M - N).max() < 1e-10  # the design's gains kept


def _no_solve(monkeypatch):
    monkeypatch.setattr(cp.Problem, "solve", lambda *a, **k: pytest.fail("solved an SDP"))
    monkeypatch.setattr(DesignProblem, "_build", lambda self, *a: pytest.fail("built an SDP"))


@pytest.mark.parametrize("make, match", [
    (lambda: Specification(alternations=-1), "alternations: expected an integer >= 0"),
    (lambda: design(_model(), LAM, Specification(objective=("z",), structured=False, alternations=2)),
     r"alternations: .* structured=False"),
    (lambda: design(_model(), LAM, Specification(objective=(), bounds={"z": 1.0}, alternations=2)),
     "alternations: .* no objective channel"),
    (lambda: design(_model(), LAM, Specification(objective=("z",), bounds={"effort": 1.0}, peak=("effort",),
                                                 alternations=2)), "alternations: .* peak channels"),
    (lambda: design(_model(), LAM, Specification(objective=("z",), input_bound=1.0, alternations=2,
                                                 initial_set=InitialSet.box(-np.ones(3), np.ones(3)))),
     "alternations: .* an input bound"),
    (lambda: design(InvertedPendulum(), -4.0, dataclasses.replace(InvertedPendulum().design_spec(), alternations=1,
                                                                  peak=(), region=_region())),
     "alternations: .* a region of validity"),
])
def test_bad_input_is_one_line_before_any_solve(make, match, monkeypatch):
    _no_solve(monkeypatch)
    with pytest.raises(ValueError, match=match) as e:
        make()
    assert "\n" not in str(e.value)


def _region():
    from tsfm_jax.core.region import Disturbance, RegionRequest

    return RegionRequest(InitialSet.box([-0.1, -0.1], [0.1, 0.1]), Disturbance(1.0, "peak"))


def test_specification_and_cli_carry_the_field(tmp_path, capsys):
    s = Specification(alternations=3, lyapunov=ParameterDependent(), relaxation=Tanaka())
    assert Specification.from_dict(s.to_dict()).alternations == 3
    assert Specification.from_dict({k: v for k, v in s.to_dict().items() if k != "alternations"}).alternations == 0
    path = tmp_path / "m.json"
    _model().to_json(path)
    out = tmp_path / "d.json"
    assert main(["design", str(path), "--lam", "-2", "--channel", "z", "--bound", "effort=0.5",
                 "--alternations", "2", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert ANALYSIS_LMI in text and "alternation" in text
    back = Design.from_json(out)
    assert back.spec.alternations == 2 and back.verified
    assert back.spec.extra["alternation"]["gamma_source"] == ANALYSIS_LMI
    assert main(["design", str(path), "--lam", "-2", "--alternations", "-1", "--quiet", "--out", str(out)]) == 2
    assert "alternations" in capsys.readouterr().err
    assert Common() == Specification().lyapunov  # the default stays the common X
