"""Certificate honesty: a verified gamma bounds the true squared H2 norm of every frozen
pair and blend (checked here with python-control, independently of certify.py), and a
wrong gamma is never verified."""

import _reference as ref
import control
import numpy as np
import pytest

from tsfm_jax.core.relaxation import Tanaka
from tsfm_jax.plants import MassSpring
from tsfm_jax.synthesis import (
    Clarabel,
    DesignError,
    SolverOutcome,
    Specification,
    as_system,
    certify_design,
    certify_gains,
    closed_loop_statespace,
    design,
    membership_grid,
)

#: no eq. (58) surfaces, 8 random blends in the certificate
QUICK_KW = dict(lmi_surfaces=False, blend_samples=8)
QUICK = Specification(**QUICK_KW)  # the model's only channel


def _h2sq_control(ss) -> float:
    """trace(C Wc C') with Wc from control.lyap (scipy), plus an impulse-response cross-check."""
    W = control.lyap(ss.A, ss.B @ ss.B.T, method="scipy")
    return float(np.trace(ss.C @ W @ ss.C.T))


def _h2sq_impulse(ss, T=60.0, k=20001) -> float:
    t = np.linspace(0, T, k)
    y = control.impulse_response(ss, T=t).outputs  # (q, p, k) for MIMO
    y = np.asarray(y).reshape(-1, k)
    return float(np.trapezoid(np.sum(y**2, axis=0), t))


def _random_ts(seed, r=2, n=3, m=1, p=1):
    """r rules that differ in every matrix (A, B1, B2, C, D), D'D > 0."""
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n)) - 1.5 * np.eye(n)
    B0 = rng.normal(size=(n, m))
    C0, B20 = rng.normal(size=(1, n)), rng.normal(size=(n, p))
    return {
        "A": np.stack([A0 + 0.3 * rng.normal(size=(n, n)) for _ in range(r)]),
        "B1": np.stack([B0 + 0.1 * rng.normal(size=(n, m)) for _ in range(r)]),
        "B2": np.stack([B20 + 0.3 * rng.normal(size=(n, p)) for _ in range(r)]),
        "C": np.stack([np.vstack([C0 + 0.3 * rng.normal(size=(1, n)), np.zeros((m, n))]) for _ in range(r)]),
        "D": np.stack([np.vstack([0.2 * rng.normal(size=(1, m)), (1 + 0.3 * rng.uniform()) * np.eye(m)])
                       for _ in range(r)]),
    }


def _true_worst(s, K, channel="z"):
    sys = as_system(s)
    pairs = closed_loop_statespace(s, K, channel)
    worst = max(_h2sq_control(pairs[i][j]) for i in range(sys.r) for j in range(sys.r))
    B2c, Cc, Dc = sys.channel(channel)
    for h in membership_grid(sys.r, 8, seed=1):
        bl = lambda M, h=h: np.einsum("r,rab->ab", h, M)  # noqa: E731
        Kh = bl(K)
        ss = control.ss(bl(sys.A) + bl(sys.B1) @ Kh, bl(B2c), bl(Cc) + bl(Dc) @ Kh, 0)
        worst = max(worst, _h2sq_control(ss))
    return worst


def _block33(sys, i, K, G, X, g, channel):
    """eq. (33) for pair (i, j) built by hand with Y_j := K_j G_j (the gains the law uses)."""
    B2c, Cc, Dc = sys.channel(channel)
    n, q = sys.n, Cc.shape[1]
    T21 = sys.A[i] @ G + sys.B1[i] @ K @ G + X + G
    T31 = Cc[i] @ G + Dc[i] @ K @ G
    return np.block([[-(G + G.T), T21.T, T31.T], [T21, -2 * X, np.zeros((n, q))],
                     [T31, np.zeros((q, n)), -g * np.eye(q)]])


#: (seed, lam, shape) of held-out random models whose structured design exists (found once;
#: each must verify: a case that stops verifying is a regression, not a skip)
CASES = [(0, -1.0, "2x3x1"), (0, -3.0, "2x3x1"), (1, -0.5, "2x3x1"), (1, -1.0, "2x3x1"), (3, -3.0, "2x3x1"),
         (5, -1.0, "2x3x1"), (7, -0.5, "2x3x1"), (8, -1.0, "2x3x1"), (10, -3.0, "2x3x1"), (11, -1.0, "2x3x1"),
         (0, -1.0, "3x4x2"), (2, -3.0, "3x4x2"), (6, -3.0, "3x4x2"), (7, -3.0, "3x4x2")]


def _case(seed, shape):
    r, n, m = (int(v) for v in shape.split("x"))
    return _random_ts(seed, r=r, n=n, m=m, p=m)


@pytest.mark.parametrize("seed,lam,shape", CASES)
def test_verified_gamma_bounds_true_h2(seed, lam, shape):
    """Every returned design verifies, and its gamma bounds the true squared H2 norm of every
    frozen pair and blend (python-control); Lemma 3 and the exact surfaces hold (NumPy)."""
    s = _case(seed, shape)
    d = design(s, lam, QUICK)
    assert d.verified, (d.status, d.gamma)
    worst = _true_worst(s, d.K)
    assert worst <= d.gamma["z"] * (1 + 1e-6)
    assert worst >= 1e-3 * d.gamma["z"]  # not a vacuous bound
    assert ref.lemma3_holds(s, d.K, lam) and ref.surfaces_ok(s, d.K, d.S, lam)


@pytest.mark.parametrize("seed,lam,shape", CASES[:4])
def test_a_gamma_below_the_true_norm_is_never_verified(seed, lam, shape):
    s = _case(seed, shape)
    d = design(s, lam, QUICK)
    worst = _true_worst(s, d.K)
    c = d.certificate
    low = {k: (0.999 * worst if k == "z" else ch.solver_gamma) for k, ch in c.channels.items()}
    assert not certify_design(as_system(s), "dilated", d.K, d.G, c.X, c.Z, low, lam, c.solver, n_random=8).verified
    # the fixed-gain certificate agrees: structured gains verify at lam, not at another lam
    cg = certify_gains(s, d.K, lam=lam)
    assert cg.verified and worst <= cg.gamma["z"] * (1 + 1e-6)
    assert not certify_gains(s, d.K, lam=lam - 0.5).verified


def test_pair_h2_matches_impulse_response():
    d = design(MassSpring(), -10.0, Specification(objective="z", lmi_surfaces=False))
    ss = closed_loop_statespace(MassSpring(), d.K, "z", 1, 2)
    assert _h2sq_impulse(ss) == pytest.approx(_h2sq_control(ss), rel=1e-3)
    assert d.certificate.channels["z"].pair[1][2] == pytest.approx(_h2sq_control(ss), rel=1e-8)
    assert _true_worst(MassSpring().ts_model(), d.K) <= d.gamma["z"]


# ---- one test per certificate clause, each broken on purpose -------------------------------
@pytest.fixture(scope="module")
def bounded():
    """Example 1 with the effort channel bounded: a verified structured design."""
    model = MassSpring().ts_model()
    d = design(model, -10.0, Specification(objective="z", bounds={"effort": 1.0}, blend_samples=8))
    assert d.verified, d.reasons
    return model, as_system(model), d


def _recertify(sys, d, *, K=None, G=None, gamma=None, bounds=None, outcome=None):
    c = d.certificate
    return certify_design(sys, "dilated", d.K if K is None else K, d.G if G is None else G, c.X, c.Z,
                          {k: ch.solver_gamma for k, ch in c.channels.items()} if gamma is None else gamma,
                          d.lam, c.solver if outcome is None else outcome,
                          bounds=d.spec.bounds if bounds is None else bounds, n_random=8)


def test_unbroken_certificate_verifies_and_checks_the_law_gains(bounded):
    model, sys, d = bounded
    c = _recertify(sys, d)
    assert c.verified and c.reasons == []
    # eq. (33) by hand with Y_j := K_j G_j: negative definite for every ordered pair
    for ch in ("z", "effort"):
        g = d.certificate.channels[ch].solver_gamma
        for i in range(sys.r):
            for j in range(sys.r):
                blk = _block33(sys, i, d.K[j], d.G[j], d.X[ch], g, ch)
                D = np.diag(1 / np.sqrt(np.abs(np.diag(blk))))
                assert np.linalg.eigvalsh(D @ blk @ D).max() < 0
    # the reported gamma is what the LMIs prove: gamma * max(trace Z, 1)
    for ch in ("z", "effort"):
        cc = d.certificate.channels[ch]
        assert d.gamma[ch] == pytest.approx(cc.solver_gamma * max(np.trace(cc.Z), 1.0), rel=1e-12)


def test_clause_indefinite_lmi_block(bounded):
    model, sys, d = bounded
    G = d.G.copy()
    G[2] = -G[2]  # -(G_2 + G_2') becomes positive definite: eq. (33) cannot be < 0
    blk = _block33(sys, 0, d.K[2], G[2], d.X["z"], d.gamma["z"], "z")
    assert np.linalg.eigvalsh(blk).max() > 0  # hand check: the block is indefinite
    c = _recertify(sys, d, G=G)
    assert not c.verified
    assert any("LMI block is not definite" in r for r in c.reasons), c.reasons


def test_clause_pair_h2_above_gamma(bounded):
    model, sys, d = bounded
    pairs = closed_loop_statespace(model, d.K, "z")
    true = np.array([[_h2sq_control(pairs[i][j]) for j in range(sys.r)] for i in range(sys.r)])
    i, j = np.unravel_index(np.argmax(true), true.shape)
    gamma = {"z": 0.999 * true.max(), "effort": d.certificate.channels["effort"].solver_gamma}
    c = _recertify(sys, d, gamma=gamma)
    assert not c.verified
    assert any(f"channel z: pair loop ({i}, {j})" in r for r in c.reasons), c.reasons


def test_clause_lam_multiplicity_reduced(bounded):
    model, sys, d = bounded
    K = d.K.copy()
    K[1] = K[1] * (1 + 1e-3)  # rule 1's own loop loses its eigenvalue at lam
    ev = np.linalg.eigvals(sys.A[1] + sys.B1[1] @ K[1])
    assert np.min(np.abs(ev - d.lam)) > 1e-6  # hand check: lam is no longer an eigenvalue
    c = _recertify(sys, d, K=K)
    assert not c.verified
    assert any(r.startswith("Lemma 3: rule 1:") for r in c.reasons), c.reasons
    assert not any(r.startswith("Lemma 3: rule 0:") for r in c.reasons)


def test_clause_bound_exceeded(bounded):
    model, sys, d = bounded
    c = _recertify(sys, d, bounds={"effort": 0.5 * d.gamma["effort"]})
    assert not c.verified
    assert any(r.startswith("channel effort: gamma") and "above its bound" in r for r in c.reasons), c.reasons
    assert not c.channels["effort"].within_bound and c.channels["z"].within_bound


def test_clause_solver_status_without_solution(bounded):
    model, sys, d = bounded
    c = _recertify(sys, d, outcome=SolverOutcome(solver="clarabel", status="infeasible"))
    assert not c.verified
    assert c.reasons == ["solver: status 'infeasible' carries no solution"]
    # and the solver module raises instead of returning a point without a solution
    import cvxpy as cp

    x = cp.Variable()
    with pytest.raises(DesignError, match="^infeasible: toy") as e:
        Clarabel().solve(cp.Problem(cp.Minimize(x), [x >= 1, x <= 0]), "toy", [x])
    assert e.value.status in cp.settings.INF_OR_UNB


def test_verified_is_derived_not_stored(bounded):
    _, _, d = bounded
    with pytest.raises(AttributeError):
        d.verified = False
    with pytest.raises(AttributeError):
        d.certificate.verified = False


# ---- fixed gains (the analysis LMI: refinement's re-certification) ---------------------------
def test_certify_gains_on_design_gains():
    # a random system with D'D > 0 (Example 1 has D = 0: its design gains are ~1e6, see
    # test_design_examples, and an analysis LMI on them is ill-conditioned)
    model = _random_ts(4)
    d = design(model, -1.0, Specification(lmi_surfaces=False))
    c = certify_gains(model, d.K, lam=-1.0)
    assert c.verified, c.reasons
    worst = _true_worst(model, d.K)
    # both are valid bounds on the same true norm; neither form dominates the other
    assert worst <= c.gamma["z"] * (1 + 1e-6)
    assert 0.2 * d.gamma["z"] <= c.gamma["z"] <= 5 * d.gamma["z"]
    assert c.lemma3_ok


def test_certify_gains_rejects_destabilizing_gains():
    model = MassSpring().ts_model()
    K = np.tile(np.array([[[5.0, 5.0, 0.0, 0.0]]]), (4, 1, 1))  # positive feedback: unstable
    with pytest.raises(DesignError, match="infeasible|no solution"):
        certify_gains(model, K, "z")


def test_gains_that_are_not_lam_structured_fail_lemma3():
    model = _random_ts(4)
    d = design(model, -1.0, Specification(lmi_surfaces=False))
    c = certify_gains(model, d.K, lam=-4.0)
    assert not c.verified and not c.lemma3_ok
    assert all(r.startswith("Lemma 3: rule") for r in c.reasons)


def test_certify_gains_bound_clause():
    model = MassSpring().ts_model()
    K = design(model, -10.0, Specification(objective="z", bounds={"effort": 1.0})).K
    c = certify_gains(model, K, ("z",), bounds={"effort": 1e-3})
    assert not c.verified and any("channel effort" in r and "above its bound" in r for r in c.reasons)


def test_certify_gains_backs_off_when_the_minimizer_misses_its_margins(monkeypatch):
    """A fixed-gain minimizer that fails its own LMI margins is re-solved at
    gamma (1 + BACKOFF) as a feasibility problem, and that larger gamma is what is certified."""
    from tsfm_jax.synthesis import certify as cert

    model = MassSpring().ts_model()
    K = design(model, -10.0, Specification(objective="z", bounds={"effort": 1.0})).K
    c0 = cert.certify_gains(model, K, ("z",))
    assert c0.verified
    real = cert.analysis_margins
    calls = {"n": 0}

    def first_fails(*a, **kw):
        out = real(*a, **kw)
        calls["n"] += 1
        if calls["n"] == 1:  # the per-channel check right after the minimization
            out = {c: (-1.0, *v[1:]) for c, v in out.items()}
        return out

    monkeypatch.setattr(cert, "analysis_margins", first_fails)
    c1 = cert.certify_gains(model, K, ("z",))
    assert "backoff" in c1.solver.note
    g0, g1 = c0.channels["z"].solver_gamma, c1.channels["z"].solver_gamma
    assert g1 == pytest.approx(g0 * (1 + cert.BACKOFF), rel=1e-9)
    assert c1.verified and c1.channels["z"].lmi_margin > 0


def test_relaxed_form_certifies_blends_not_pairs():
    """Phi_ii, Phi_ij + Phi_ji (form (b) relaxed) certify blended loops only: the certificate
    checks the grid's blends (python-control here) and its stability clause is on the grid."""
    from tsfm_jax.synthesis import pdc_h2

    s = _random_ts(3)
    d = pdc_h2(s, -1.0, Specification(form="common", structured=False, relaxation=Tanaka(), **QUICK_KW))
    c = d.certificate.channels["z"]
    assert d.certificate.stability_over == "grid" and c.worst_pair is None and c.pair is None
    assert d.verified, d.reasons
    sys = as_system(s)
    B2c, Cc, Dc = sys.channel("z")
    for h in membership_grid(sys.r, 8, seed=0):
        bl = lambda M, h=h: np.einsum("r,rab->ab", h, M)  # noqa: E731
        Kh = bl(d.K)
        ss = control.ss(bl(sys.A) + bl(sys.B1) @ Kh, bl(B2c), bl(Cc) + bl(Dc) @ Kh, 0)
        assert _h2sq_control(ss) <= d.gamma["z"] * (1 + 1e-6)
