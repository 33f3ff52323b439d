"""The certificate's clauses by their NUMBERS, each against an independent computation:

- eq. (34)'s [[X, B2_i], [B2_i', Z]] margin against the Schur complement Z - B2_i' X^-1 B2_i
  (NumPy): Phi = L diag(X, S) L' with L = [[I, 0], [B2' X^-1, I]], so by Ostrowski's theorem
  the margin (the smallest eigenvalue of a diagonal congruence D Phi D) is
  theta * min(lambda_min X, lambda_min S) with theta between the extreme squared singular
  values of D L: its sign is exactly that of the Schur test, and its size is bracketed;
- the pair-loop clause on a hand-built case whose cross pair (0, 1) is above gamma while
  both vertex loops (and the (1, 0) pair and every blend) are below: squared H2 norms of
  x'' + a1 x' + a0 x = w, y = x are 1 / (2 a0 a1) by hand;
- declared premise bounds that miss on one side only are refused;
- the interior-point method's final projection onto the equalities (the eigenstructure
  constraints, eq. (49)): residual at rounding level, computed here in NumPy;
- hypothesis: on random stable T-S models a verified gamma is never below the true worst
  squared H2 norm (tests/_reference.py, SciPy Lyapunov), and a gamma below the true worst
  pair is never verified.
"""

import _reference as ref
import cvxpy as cp
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse as sparse
from hypothesis import given, settings, strategies as st

from tsfm_jax.fuzzy import Premise, SectorSpec, sector_model
from tsfm_jax.synthesis import (
    IPM as IPMSolver,
    Clarabel,
    DesignError,
    SolverOutcome,
    Specification,
    as_system,
    certificate,
    certify_gains,
    design,
)
from tsfm_jax.synthesis._ipm import CvxpyIPM as IPM, solve_lmi
from tsfm_jax.synthesis.certify import analysis_margins

OK = SolverOutcome(solver="clarabel", status="optimal")


# ---- eq. (34): the [[X, B2_i], [B2_i', Z]] margin against a Schur complement ------------------
def _schur_bracket(X, B, Z):
    """(lo, hi) bracketing the congruence margin of [[X, B], [B', Z]] (module docstring),
    and mu = min(lambda_min X, lambda_min S) whose sign the margin must have."""
    n, p = B.shape
    S = Z - B.T @ np.linalg.solve(X, B)
    mu = min(np.linalg.eigvalsh(X)[0], np.linalg.eigvalsh(0.5 * (S + S.T))[0])
    L = np.block([[np.eye(n), np.zeros((n, p))], [B.T @ np.linalg.inv(X), np.eye(p)]])
    sv = np.linalg.svd(L, compute_uv=False)
    dg = np.concatenate([np.diag(X), np.diag(Z)])
    # any power-of-two scaling d_k with d_k^2 within a factor 2 of 1 / Phi_kk
    d2_lo, d2_hi = np.min(1 / (2 * np.abs(dg))), np.max(2 / np.abs(dg))
    t_lo, t_hi = d2_lo * sv[-1] ** 2, d2_hi * sv[0] ** 2
    return (t_lo * mu, t_hi * mu) if mu >= 0 else (t_hi * mu, t_lo * mu), mu


def _gram_case(seed, t, worst_rule):
    """X > 0 and B2_i with B2_i' X^-1 B2_i = R_i' R_i: singular values of R in [1.5, 2.5] for
    the worst rule, <= 0.5 for the others; Z = B2_k' X^-1 B2_k + t I (k the worst rule), so
    the Schur complement of rule k is t I and the others' are >= 1.95 I."""
    rng = np.random.default_rng(seed)
    r, n, p = 3, 3, 2
    Q = rng.normal(size=(n, n))
    X = Q @ Q.T + 0.5 * np.eye(n)
    w, V = np.linalg.eigh(X)
    Xh = V @ np.diag(np.sqrt(w)) @ V.T

    def R(lo, hi):
        U1, _, W1 = np.linalg.svd(rng.normal(size=(p, p)))
        return U1 @ np.diag(rng.uniform(lo, hi, size=p)) @ W1

    def frame():
        return np.linalg.qr(rng.normal(size=(n, p)))[0]

    B2 = np.stack([Xh @ frame() @ (R(1.5, 2.5) if i == worst_rule else R(0.1, 0.5)) for i in range(r)])
    Bk = B2[worst_rule]
    Z = Bk.T @ np.linalg.solve(X, Bk)
    Z = 0.5 * (Z + Z.T) + t * np.eye(p)
    model = {"A": np.tile(-np.eye(n), (r, 1, 1)), "B1": np.ones((r, n, 1)), "B2": B2,
             "C": np.ones((r, 1, n)), "D": np.zeros((r, 1, 1))}
    return model, X, Z


@pytest.mark.parametrize("t", [0.3, 1e-3, 1e-8, -1e-8, -1e-3, -0.3])
@pytest.mark.parametrize("worst_rule", [0, 2])
def test_eq34_margin_against_the_schur_complement(t, worst_rule):
    model, X, Z = _gram_case(7 + worst_rule, t, worst_rule)
    sys = as_system(model)
    K = np.zeros((sys.r, sys.m, sys.n))
    margins = analysis_margins(sys, K, {"z": X}, {"z": Z}, {"z": 1.0})
    gram = margins["z"][1]
    brackets, mus = zip(*(_schur_bracket(X, sys.B2[i], Z) for i in range(sys.r)), strict=True)
    # the Schur test by hand: exactly the worst rule's complement has the sign of t
    assert np.sign(mus[worst_rule]) == np.sign(t)
    assert all(mu > 0 for i, mu in enumerate(mus) if i != worst_rule)
    lo = min(b[0] for b in brackets)
    hi = min(b[1] for b in brackets)
    assert np.sign(gram) == np.sign(min(mus))
    assert lo - 1e-12 * abs(lo) <= gram <= hi + 1e-12 * abs(hi), (lo, gram, hi)
    # the certificate carries this number and refuses exactly when the Schur test fails
    c = certificate(sys, K, {"z": 1e6}, {"z": (1.0, gram, float(np.trace(Z)))}, OK, X={"z": X}, Z={"z": Z})
    assert c.channels["z"].gram_margin == gram
    named = [r for r in c.reasons if "eq. (34)" in r]
    assert bool(named) == (t < 0), c.reasons


# ---- the pair-loop clause: a cross pair above gamma, every vertex loop below ------------------
#: two rules of x'' + a1 x' + a0 x = u + w, y = x (controllable canonical form)
PAIR_MODEL = {
    "A": np.array([[[0.0, 1.0], [-1.0, -1.0]], [[0.0, 1.0], [-3.0, -4.0]]]),
    "B1": np.array([[[0.0], [1.0]], [[0.0], [-1.0]]]),
    "B2": np.array([[[0.0], [1.0]], [[0.0], [1.0]]]),
    "C": np.array([[[1.0, 0.0]], [[1.0, 0.0]]]),
    "D": np.zeros((2, 1, 1)),
}
PAIR_K = np.array([[[-1.0, -2.0]], [[0.5, 0.95]]])
#: (a0, a1) of each pair loop A_i + B1_i K_j, by hand, and its squared H2 norm 1 / (2 a0 a1)
PAIR_COEFFS = {(0, 0): (2.0, 3.0), (0, 1): (0.5, 0.05), (1, 0): (2.0, 2.0), (1, 1): (3.5, 4.95)}


def test_pair_clause_refuses_a_cross_pair_above_gamma():
    sys = as_system(PAIR_MODEL)
    hand = np.zeros((2, 2))
    for (i, j), (a0, a1) in PAIR_COEFFS.items():
        Acl = sys.A[i] + sys.B1[i] @ PAIR_K[j]
        np.testing.assert_allclose(Acl, [[0, 1], [-a0, -a1]], atol=1e-15)  # the hand coefficients
        hand[i, j] = 1 / (2 * a0 * a1)
    gamma = 1.0
    assert hand[0, 0] < gamma and hand[1, 1] < gamma and hand[1, 0] < gamma < hand[0, 1]  # 20 > 1
    # every blend is below gamma too (SciPy on a fine grid of memberships, tests/_reference.py)
    def blend_h2(h):
        def bl(M):
            return np.einsum("r,rab->ab", h, M)

        return ref.h2sq(bl(sys.A) + bl(sys.B1) @ bl(PAIR_K), bl(sys.B2), bl(sys.C))

    worst_blend = max(blend_h2(np.array([w, 1 - w])) for w in np.linspace(0, 1, 201))
    assert worst_blend < gamma
    c = certificate(sys, PAIR_K, {"z": gamma}, {"z": (1.0, 1.0, 1.0)}, OK)
    cc = c.channels["z"]
    np.testing.assert_allclose(cc.pair, hand, rtol=1e-10)
    assert cc.worst_pair == pytest.approx(20.0, rel=1e-10) and cc.worst_blend < gamma
    assert not c.verified
    assert c.reasons == [f"channel z: pair loop (0, 1) has squared H2 norm {20.0:.6g} above gamma {1.0:.6g}"]
    # with gamma above the cross pair the same gains verify: the clause was the only failure
    assert certificate(sys, PAIR_K, {"z": 20.001}, {"z": (1.0, 1.0, 1.0)}, OK).verified


# ---- declared premise bounds that miss on one side only ---------------------------------------
def _bounded_spec(bounds, fn=lambda x, th: jnp.sin(x[0]), grid=None):
    return SectorSpec(premises=(Premise("s", fn, bounds=bounds),),
                      matrices=lambda z: {"A": jnp.array([[z[0]]]), "B1": jnp.ones((1, 1)), "B2": jnp.ones((1, 1)),
                                          "C": jnp.ones((1, 1)), "D": jnp.zeros((1, 1))},
                      n=1, region={0: (-1.0, 1.0)}, grid=grid)


S1 = float(np.sin(1.0))  # sin on [-1, 1] reaches [-sin 1, sin 1] at the region's ends


@pytest.mark.parametrize("bounds, side", [((-0.9 * S1, S1), "lower"), ((-S1, 0.9 * S1), "upper"),
                                          ((-S1 * (1 - 1e-6), 2.0), "lower"), ((-2.0, S1 * (1 - 1e-6)), "upper")])
def test_declared_bounds_missing_one_side_are_refused(bounds, side):
    with pytest.raises(ValueError, match=r"premises\[0\] \('s'\)\.bounds") as e:
        sector_model(_bounded_spec(bounds))
    assert "\n" not in str(e.value)


def test_declared_bounds_that_contain_the_range_are_kept():
    for bounds in ((-S1, S1), (-2.0, 1.5)):
        b = sector_model(_bounded_spec(bounds)).bounds[0]
        assert (b.lo, b.hi, b.source) == (bounds[0], bounds[1], "given")


@pytest.mark.xfail(strict=True, reason="declared bounds are checked against the grid values only (not the "
                   "locally refined extrema computed bounds get): fuzzy/sector.py's given-bounds branch")
def test_declared_bounds_missing_an_interior_extremum_are_refused():
    """z = -(x - 0.3137)^2 peaks at 0 between the points of a 5-point grid; declaring its
    upper bound as -1e-3 misses the peak and must be refused like a miss at a grid point."""
    fn = lambda x, th: -(x[0] - 0.3137) ** 2  # noqa: E731
    with pytest.raises(ValueError, match="bounds"):
        sector_model(_bounded_spec((-2.0, -1e-3), fn=fn, grid=5))


# ---- the interior-point method's final projection onto the equalities ------------------------
def _badly_scaled_sdp(seed):
    """min <C, X> + c'v s.t. X >> 0, an LMI in v, and 5 dense equalities whose rows and
    columns span six orders of magnitude (equilibration matters; the projection must use the
    unscaled data)."""
    rng = np.random.default_rng(seed)
    n = 4
    X = cp.Variable((n, n), symmetric=True)
    v = cp.Variable(3)
    F = [0.5 * (f + f.T) for f in rng.standard_normal((3, 5, 5))]
    lmi = 3 * np.eye(5) + sum(v[i] * F[i] for i in range(3))
    xv = cp.hstack([cp.vec(X, order="F"), v])
    Ae = rng.standard_normal((5, n * n + 3)) * 10.0 ** rng.uniform(-3, 3, size=(5, 1)) \
        * 10.0 ** rng.uniform(-1, 1, size=(1, n * n + 3))
    x0 = np.concatenate([0.5 * np.eye(n).reshape(-1), np.zeros(3)])  # strictly feasible
    be = Ae @ x0
    C = rng.standard_normal((n, n))
    cons = [X >> 0, lmi >> 0, Ae @ xv == be, v >= -1, v <= 1]
    return cp.Problem(cp.Minimize(cp.trace((C @ C.T + np.eye(n)) @ X) + rng.standard_normal(3) @ v), cons), Ae, be, xv


@pytest.fixture
def solver_stops_off_the_equalities(monkeypatch):
    """The IPM's iterations return a point 1e-6 (relative) off its equalities, as a solve
    stopped early or a regularized KKT system leaves it (on these small problems the
    iterations themselves keep the equalities to ~1e-16, which would hide the projection)."""
    from tsfm_jax.synthesis import _ipm

    real = _ipm._core
    rng = np.random.default_rng(11)

    def off(*a, **k):
        out = real(*a, **k)
        x = out["x"]
        out["x"] = x + 1e-6 * np.max(np.abs(x)) * rng.standard_normal(x.shape)
        return out

    monkeypatch.setattr(_ipm, "_core", off)


@pytest.mark.parametrize("seed", [0, 1])
def test_ipm_projection_puts_the_point_on_the_equalities(seed, solver_stops_off_the_equalities):
    p, Ae, be, xv = _badly_scaled_sdp(seed)
    p.solve(solver=IPM())
    assert p.status == cp.OPTIMAL
    x = xv.value
    rel = np.abs(Ae @ x - be) / (np.abs(Ae) @ np.abs(x) + np.abs(be))  # per row, NumPy
    assert rel.max() <= 1e-12, rel
    # the correction is least-norm: the point stays near the optimum (to the fixture's 1e-6
    # relative perturbation)
    got = p.value
    p.solve(solver=cp.CLARABEL)
    assert got == pytest.approx(p.value, rel=1e-4)


def test_raw_ipm_reports_its_equality_residual_honestly(solver_stops_off_the_equalities):
    rng = np.random.default_rng(3)
    N = 6
    Ae = rng.standard_normal((3, N)) * np.array([[1e-3], [1.0], [1e3]])
    x0 = rng.uniform(0.5, 1.5, size=N)
    be = Ae @ x0
    # min 1'x s.t. Ae x = be, x >= 0 (an LP through the raw interface; x0 > 0 is feasible)
    out = solve_lmi(np.ones(N), sparse.csr_matrix(Ae), be, sparse.csr_matrix(-np.eye(N)), np.zeros(N), N, [])
    assert out["status"] == "optimal"
    res = np.abs(Ae @ out["x"] - be)
    assert np.max(res / (np.abs(Ae) @ np.abs(out["x"]) + np.abs(be))) <= 1e-12
    assert out["eq_residual"]["after"] == pytest.approx(float(res.max()), rel=1e-6, abs=1e-300)
    assert out["eq_residual"]["before"] > 1e3 * max(out["eq_residual"]["after"], 1e-16)  # it was off


def _small_ts(seed):
    rng = np.random.default_rng(seed)
    r, n, m = 2, 3, 1
    A0 = rng.normal(size=(n, n)) - 1.5 * np.eye(n)
    return {"A": np.stack([A0 + 0.3 * rng.normal(size=(n, n)) for _ in range(r)]),
            "B1": np.stack([rng.normal(size=(n, m)) + 0.5 for _ in range(r)]),
            "B2": rng.normal(size=(r, n, 1)),
            "C": np.stack([np.vstack([rng.normal(size=(1, n)), np.zeros((m, n))]) for _ in range(r)]),
            "D": np.stack([np.vstack([0.2 * rng.normal(size=(1, m)), np.eye(m)]) for _ in range(r)])}


def test_ipm_design_holds_the_eigenstructure_equalities_to_rounding():
    """eq. (49): (A_j - lam I) V_j lies in range(B1_j) for the first m columns V_j of G_j;
    after the IPM's projection the residual (I - B1 B1^+) (A_j - lam I) V_j is at rounding
    level, and so is Lemma 3's m-th singular value (NumPy SVD)."""
    model, lam = _small_ts(0), -1.0
    d = design(model, lam, Specification(lmi_surfaces=False, blend_samples=8), solver=IPMSolver())
    assert d.solver_name == "ipm"
    n, m = model["A"].shape[1], model["B1"].shape[2]
    for j in range(model["A"].shape[0]):
        A, B1 = model["A"][j], model["B1"][j]
        V = d.G[j][:, :m]
        P = np.eye(n) - B1 @ np.linalg.pinv(B1)
        E = (A - lam * np.eye(n)) @ V
        assert np.linalg.norm(P @ E) <= 1e-10 * np.linalg.norm(A - lam * np.eye(n)) * np.linalg.norm(V)
        s = np.linalg.svd(A + B1 @ d.K[j] - lam * np.eye(n), compute_uv=False)
        assert s[n - m] <= 1e-9 * max(s[0], 1.0)


# ---- hypothesis: a verified gamma is never below the true worst squared H2 norm ---------------
@st.composite
def stable_ts(draw):
    r = draw(st.integers(1, 3))
    n = draw(st.integers(2, 3))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n))
    A0 = A0 - (np.max(np.linalg.eigvals(A0).real) + draw(st.floats(0.3, 2.0))) * np.eye(n)
    A = np.stack([A0 + draw(st.floats(0.0, 0.3)) * rng.normal(size=(n, n)) for _ in range(r)])
    model = {"A": A, "B1": rng.normal(size=(r, n, 1)), "B2": rng.normal(size=(r, n, 1)),
             "C": rng.normal(size=(r, 1, n)), "D": 0.3 * rng.normal(size=(r, 1, 1))}
    K = draw(st.floats(0.0, 0.3)) * rng.normal(size=(r, 1, n))  # small gains: every pair loop stays stable
    ab = max(np.max(np.linalg.eigvals(A[i] + model["B1"][i] @ K[j]).real) for i in range(r) for j in range(r))
    if ab > -0.05:  # keep the property to stable pair loops
        K = np.zeros_like(K)
        A = A - (max(np.max(np.linalg.eigvals(a).real) for a in A) + 0.3) * np.eye(n)
        model["A"] = A
    return model, K


@settings(max_examples=12, deadline=None)
@given(case=stable_ts(), frac=st.floats(0.5, 0.999))
def test_certificate_never_verifies_a_gamma_below_the_true_worst_norm(case, frac):
    model, K = case
    sys = as_system(model)
    true_worst = ref.true_worst_h2(model, K, "z")
    true_pairs = max(ref.h2sq(sys.A[i] + sys.B1[i] @ K[j], sys.B2[i], sys.C[i] + sys.D[i] @ K[j])
                     for i in range(sys.r) for j in range(sys.r))
    try:
        c = certify_gains(model, K, solver=Clarabel(), n_random=8)
    except DesignError:  # stable pair loops without a common X: no certificate, so nothing is claimed
        c = None
    if c is not None and c.verified:
        assert c.gamma["z"] >= true_worst * (1 - 1e-6), (c.gamma, true_worst)
    # a gamma below the true worst pair is refused, whatever the LMI margins claim
    low = certificate(sys, K, {"z": frac * true_pairs}, {"z": (1.0, 1.0, 1.0)}, OK, n_random=8)
    assert not low.verified
    assert any("pair loop" in r for r in low.reasons), low.reasons
