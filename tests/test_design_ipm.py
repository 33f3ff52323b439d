"""The Schur-complement interior-point solver (synthesis/_ipm.py, solver=IPM()).

References: Clarabel (an independent conic solver) on random SDPs; hand-derived optima;
the design layer's a-posteriori certificate (true H2 norms from Lyapunov solves, LMI
margins) on the Example 1 and Example 2 designs."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.synthesis import IPM, Clarabel, Specification, design
from tsfm_jax.synthesis._ipm import SOLVER, solve_lmi


def _random_sdp(seed):
    """min <C, X1> + <D, X2> + c'v s.t. a mix of PSD blocks (3x3, 4x4, two 5x5 LMIs in v),
    equalities and nonnegative rows; bounded and strictly feasible by construction."""
    rng = np.random.default_rng(seed)
    X1 = cp.Variable((3, 3), symmetric=True)
    X2 = cp.Variable((4, 4), symmetric=True)
    v = cp.Variable(3)
    C = rng.standard_normal((3, 3))
    C = C @ C.T + np.eye(3)
    D = rng.standard_normal((4, 4))
    D = D @ D.T + np.eye(4)
    F = [rng.standard_normal((5, 5)) for _ in range(3)]
    F = [0.5 * (f + f.T) for f in F]
    lmi = np.eye(5) * 3 + sum(v[i] * F[i] for i in range(3))
    # a second LMI in the same variables: two 5 x 5 blocks of one pattern (`_ipm._schur`)
    G2 = [rng.standard_normal((5, 5)) for _ in range(3)]
    lmi2 = np.eye(5) * 4 + sum(v[i] * 0.5 * (g + g.T) for i, g in enumerate(G2))
    cons = [X1 >> 0, X2 >> 0, lmi >> 0, lmi2 >> 0, cp.trace(X1) + cp.trace(X2) == 2.0,
            X1[0, 1] >= -0.1, v >= -1, v <= 1]
    obj = cp.trace(C @ X1) + cp.trace(D @ X2) + rng.standard_normal(3) @ v
    return cp.Problem(cp.Minimize(obj), cons)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_sdps_match_clarabel(seed):
    p = _random_sdp(seed)
    p.solve(solver=cp.CLARABEL)
    ref = p.value
    p.solve(solver=SOLVER)
    assert p.status == cp.OPTIMAL
    assert p.value == pytest.approx(ref, rel=1e-5, abs=1e-6)  # both stop at ~1e-7 relative gaps
    # the returned point is feasible (cvxpy's own residuals of each constraint)
    for c in p.constraints:
        assert np.max(np.abs(c.violation())) < 1e-7


def test_hand_derived_lyapunov_optimum():
    # min trace(P) s.t. A'P + PA <= -I with A = -a I: P = I / (2a) exactly, trace n / (2a)
    a, n = 3.0, 4
    P = cp.Variable((n, n), symmetric=True)
    A = -a * np.eye(n)
    p = cp.Problem(cp.Minimize(cp.trace(P)), [A.T @ P + P @ A << -np.eye(n)])
    p.solve(solver=SOLVER)
    assert p.status == cp.OPTIMAL
    np.testing.assert_allclose(P.value, np.eye(n) / (2 * a), atol=1e-7)


def test_infeasible_and_unbounded_are_reported():
    X = cp.Variable((2, 2), symmetric=True)
    p = cp.Problem(cp.Minimize(0), [X >> np.eye(2), cp.trace(X) <= 1])
    p.solve(solver=SOLVER)
    assert p.status == cp.INFEASIBLE
    t = cp.Variable()
    Y = cp.Variable((2, 2), symmetric=True)
    q = cp.Problem(cp.Minimize(t), [Y >> 0, Y[0, 0] == 1, cp.bmat([[Y[1, 1], 0], [0, 1]]) >> 0, t <= Y[0, 1]])
    q.solve(solver=SOLVER)
    assert q.status == cp.UNBOUNDED


def test_solve_lmi_rejects_nothing_silently_on_a_plain_lp():
    # an LP through the raw interface: min x1 + x2 s.t. x1 + 2 x2 = 2, x >= 0 -> 1 at (0, 1)
    import scipy.sparse as sp

    G = sp.csr_matrix(-np.eye(2))
    out = solve_lmi(np.array([1.0, 1.0]), sp.csr_matrix([[1.0, 2.0]]), np.array([2.0]), G, np.zeros(2), 2, [])
    assert out["status"] == "optimal"
    np.testing.assert_allclose(out["x"], [0.0, 1.0], atol=1e-7)


@pytest.mark.parametrize("channels,bounds", [("z", {}), ("z1", {"z2": 2.5891})])
def test_example1_designs_certify_with_ipm(channels, bounds):
    ms = MassSpring()
    spec = Specification(objective=channels, bounds=bounds)
    d = design(ms, -10.0, spec, solver=IPM())
    ref = design(ms, -10.0, spec, solver=Clarabel())
    assert d.verified, d.reasons
    for c, g in d.gamma.items():
        # both minimize the same SDP: the optima agree to the solvers' tolerances
        assert g == pytest.approx(ref.gamma[c], rel=2e-3)
        # and the certificate's Lyapunov H2 of every frozen loop is inside the returned gamma
        h = d.certificate.channels[c]
        assert max(h.worst_pair, h.worst_blend) <= g * (1 + 1e-6)


def test_example2_design_certifies_with_ipm():
    hc = HalfCar()
    d = design(hc, -30.0, Specification(objective=("ride", "constraint"), lmi_surfaces=False, blend_samples=8),
               solver=IPM())
    assert d.verified, d.reasons
    # Clarabel's optimum on the same problem (measured: ride 7463.745, constraint 860.322,
    # sum 8324.067); the objective is the sum, individual gammas may trade off
    assert sum(d.gamma.values()) == pytest.approx(8324.067, rel=1e-4)
    for c, g in d.gamma.items():
        h = d.certificate.channels[c]
        assert max(h.worst_pair, h.worst_blend) <= g * (1 + 1e-6)
    # Lemma 3 holds on each rule's loop (the equality constraints were kept exactly)
    assert d.certificate.lemma3_ok


def test_schur_complement_equals_the_dense_trace_formula():
    """`_schur` (one matrix product per block, the c x c parts of the blocks of one pattern
    summed, then added into N x N) against the definition H[a, b] = sum_k tr(F_ka W_k^-1
    F_kb W_k^-1), from dense F_ka rebuilt from cvxpy's own problem data, with random
    positive definite W_k; on a problem with rays, blocks of three sizes, variables missing
    from some blocks, and blocks sharing their variables (patterns of several blocks)."""
    import scipy.sparse as sp

    from tsfm_jax.synthesis import _ipm

    p = _random_sdp(3)
    data, _, _ = p.get_problem_data(SOLVER)
    dims = data["dims"]
    A = sp.csr_matrix(data["A"])
    G, h = A[dims.zero:], data["b"][dims.zero:]
    N = G.shape[1]
    groups = _ipm._groups(G, h, int(dims.nonneg), [int(v) for v in dims.psd])
    assert sorted(g.n for g in groups) == [1, 3, 4, 5]
    for g in groups:
        g._sparse()
    # the rays on v and the two LMIs in v share their patterns
    assert {g.n for g in groups if len(g.flat) < g.nb} == {1, 5}
    rng = np.random.default_rng(0)

    class W:  # what _schur reads of an NT scaling: W^-1 per block
        def __init__(self, g):
            M = rng.standard_normal((g.nb, g.n, g.n))
            self.Winv = M @ np.swapaxes(M, 1, 2) + g.n * np.eye(g.n)

    scal = [W(g) for g in groups]
    dense = []  # per group: F[k, x] = the symmetric coefficient of x_x in block k
    for g in groups:
        F = np.zeros((g.nb, N, g.n, g.n))
        np.add.at(F, (g.k, g.idx[g.k, g.a], g.i, g.j), g.v)
        dense.append(F)
    H = _ipm._schur(groups, scal, N)
    ref = np.zeros((N, N))
    for F, w in zip(dense, scal, strict=True):
        WF = np.einsum("kil,kxlj->kxij", w.Winv, F)  # W^-1 F
        ref += np.einsum("kaij,kbji->ab", WF, WF)  # tr(W^-1 F_a W^-1 F_b)
    np.testing.assert_allclose(H, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    # and with W = I (the initial point's least-squares system): H = sum_k <F_ka, F_kb>
    H0 = _ipm._schur(groups, [None] * len(groups), N)
    ref0 = sum(np.einsum("kaij,kbij->ab", F, F) for F in dense)
    np.testing.assert_allclose(H0, ref0, rtol=1e-12, atol=1e-12 * np.abs(ref0).max())


def test_kkt_solve_equals_the_dense_saddle_point_solve():
    """`_kkt` (H's Cholesky factor, the equalities through M = L^-1 Ae') against
    numpy.linalg.solve of [[H, Ae'], [Ae, 0]] [dx; dy] = [r1; r2]."""
    import scipy.sparse as sp

    from tsfm_jax.synthesis import _ipm

    rng = np.random.default_rng(4)
    N, neq = 40, 7
    B = rng.standard_normal((N, N))
    H = B @ B.T + 0.1 * np.eye(N)
    Ae = sp.random(neq, N, density=0.3, random_state=5, format="csr") + sp.eye(neq, N, format="csr")
    r1, r2 = rng.standard_normal(N), rng.standard_normal(neq)
    dx, dy = _ipm._kkt(H, Ae, 0.0)(r1, r2)
    K = np.block([[H, Ae.toarray().T], [Ae.toarray(), np.zeros((neq, neq))]])
    ref = np.linalg.solve(K, np.concatenate([r1, r2]))
    np.testing.assert_allclose(dx, ref[:N], rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(dy, ref[N:], rtol=1e-9, atol=1e-10)
    dx0, dy0 = _ipm._kkt(H, sp.csr_matrix((0, N)), 0.0)(r1, np.zeros(0))  # no equalities: H dx = r1
    np.testing.assert_allclose(dx0, np.linalg.solve(H, r1), rtol=1e-9, atol=1e-10)
    assert dy0.shape == (0,)


def _arrow_h(rng, sizes, nb):
    """A random positive definite H with the arrow structure: diagonal blocks of `sizes`
    and a border of nb, coupled only through the border, its indices shuffled; and the
    matching `_ipm._Arrow`."""
    from tsfm_jax.synthesis import _ipm

    N = sum(sizes) + nb
    perm = rng.permutation(N)
    Hp = np.zeros((N, N))
    off, comps = 0, []
    for s in sizes:
        M = rng.standard_normal((s, s))
        Hp[off:off + s, off:off + s] = M @ M.T + 0.1 * np.eye(s)
        comps.append(np.arange(off, off + s))
        off += s
    E = rng.standard_normal((off, nb))
    Hp[:off, off:], Hp[off:, :off] = E, E.T
    Dinv = np.linalg.inv(Hp[:off, :off])
    M = rng.standard_normal((nb, nb))
    Hp[off:, off:] = E.T @ Dinv @ E + M @ M.T + 0.1 * np.eye(nb)
    H = np.zeros((N, N))
    H[np.ix_(perm, perm)] = Hp  # variable perm[a] of H is variable a of Hp
    parts = [np.stack([perm[c] for c in comps if len(c) == s]) for s in sorted(set(sizes))]
    return H, _ipm._Arrow(parts, perm[off:])


def test_kkt_arrow_factor_equals_the_dense_saddle_point_solve():
    """`_kkt` through the arrow structure (per diagonal block, then the border's Schur
    complement) against numpy.linalg.solve, with equalities and without (H alone), for a
    vector and a matrix right-hand side, on blocks of three sizes (two of one size); and
    each factor's half solve L^-1 R (the equalities' Schur complement is M'M, M = L^-1 Ae')."""
    import scipy.sparse as sp

    from tsfm_jax.synthesis import _ipm

    rng = np.random.default_rng(7)
    H, arrow = _arrow_h(rng, [6, 6, 9, 4], 5)
    N, neq = H.shape[0], 4
    Ae = sp.random(neq, N, density=0.3, random_state=3, format="csr") + sp.eye(neq, N, format="csr")
    r1, r2 = rng.standard_normal(N), rng.standard_normal(neq)
    dx, dy = _ipm._kkt(H, Ae, 0.0, arrow)(r1, r2)
    K = np.block([[H, Ae.toarray().T], [Ae.toarray(), np.zeros((neq, neq))]])
    ref = np.linalg.solve(K, np.concatenate([r1, r2]))
    np.testing.assert_allclose(dx, ref[:N], rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(dy, ref[N:], rtol=1e-9, atol=1e-10)
    R = rng.standard_normal((N, 3))
    dg = np.abs(np.diag(H))
    for a in (arrow, None):  # the arrow factor and the dense one
        solve, half = _ipm._cholesky(H, dg, 0.0, a)
        np.testing.assert_allclose(solve(R), np.linalg.solve(H, R), rtol=1e-9, atol=1e-10)
        # half(R) = L^-1 R of a factor H = L L': half(R)' half(R) = R' H^-1 R
        M = half(R)
        np.testing.assert_allclose(M.T @ M, R.T @ np.linalg.solve(H, R), rtol=1e-9, atol=1e-10)
        assert half(R[:, 0]).shape == (N,)
        # the regularization r diag(dg) enters as in H + r diag(dg)
        np.testing.assert_allclose(_ipm._cholesky(H, dg, 0.3, a)[0](R), np.linalg.solve(H + 0.3 * np.diag(dg), R),
                                   rtol=1e-9, atol=1e-10)
    with pytest.raises(np.linalg.LinAlgError):  # an indefinite diagonal block is not factored
        Hbad = H.copy()
        i = arrow.parts[0][0, 0]
        Hbad[i, i] = -1.0
        _ipm._cholesky(Hbad, dg, 0.0, arrow)


def test_design_sdps_schur_complements_are_arrows_and_the_solve_is_unchanged():
    """On Example 2's design SDP (the basis form, no equalities) `_arrow` finds one diagonal
    block per gain j (the 64 variables of G_j, Y_j) and the shared border, and every entry
    of H outside that structure is exactly zero (H from random NT scalings). On Example 1's
    design SDP (the equality form: 12 equalities, N = 100, also an arrow) the IPM's solution
    with the arrow factor equals the dense factor's. Patterns written out by hand: an arrow
    is found, one dense pattern gives none."""
    import scipy.sparse as sp

    from tsfm_jax.synthesis import DesignProblem, _ipm

    hc = HalfCar()
    problem = DesignProblem(hc, hc.design_spec())
    problem.set_lam(-30.0)
    data, _, _ = problem.problem.get_problem_data(SOLVER)
    dims = data["dims"]
    A = sp.csr_matrix(data["A"])
    G, h = A[dims.zero:], data["b"][dims.zero:]
    N = G.shape[1]
    groups = _ipm._groups(G, h, int(dims.nonneg), [int(v) for v in dims.psd])
    for g in groups:
        g._sparse()
    arrow = _ipm._arrow(groups, N)
    assert arrow is not None
    big = [p for p in arrow.parts if p.shape[1] > 10]
    assert [p.shape for p in big] == [(hc.ts_model().r, 64)]
    rng = np.random.default_rng(1)

    class W:
        def __init__(self, g):
            M = rng.standard_normal((g.nb, g.n, g.n))
            self.Winv = M @ np.swapaxes(M, 1, 2) + g.n * np.eye(g.n)

    H = _ipm._schur(groups, [W(g) for g in groups], N)
    label = np.full(N, -1)
    for t, ix in enumerate(ix for p in arrow.parts for ix in p):
        label[ix] = t
    assert set(label[arrow.border]) == {-1} and (np.sort(np.concatenate(
        [arrow.border, *[p.ravel() for p in arrow.parts]])) == np.arange(N)).all()
    off = (label[:, None] != label[None, :]) & (label[:, None] >= 0) & (label[None, :] >= 0)
    assert off.any() and not H[off].any()
    # the whole solve, arrow against dense, on Example 1's SDP (equalities through M'M)
    ms = MassSpring()
    p1 = DesignProblem(ms, ms.design_spec())
    p1.set_lam(-10.0)
    d1, _, _ = p1.problem.get_problem_data(SOLVER)
    dm, A1 = d1["dims"], sp.csr_matrix(d1["A"])
    args = (d1["c"], A1[:dm.zero], d1["b"][:dm.zero], A1[dm.zero:], d1["b"][dm.zero:], int(dm.nonneg),
            [int(v) for v in dm.psd])
    g1 = _ipm._groups(*args[3:])
    for g in g1:
        g._sparse()
    assert dm.zero > 0 and _ipm._arrow(g1, A1.shape[1]) is not None
    got = solve_lmi(*args)
    try:
        _ipm.ARROW = False
        ref = solve_lmi(*args)
    finally:
        _ipm.ARROW = True
    assert got["status"] == ref["status"] == "optimal"
    assert got["value"] == pytest.approx(ref["value"], rel=1e-7)
    # the detection alone, on patterns written out: four gains of 30 variables and a border
    # of 10 (an arrow); one pattern holding every variable (dense: none)
    from types import SimpleNamespace

    border = np.arange(120, 130)
    comps = [np.arange(30 * b, 30 * b + 30) for b in range(4)]
    found = _ipm._arrow([SimpleNamespace(pvars=[np.concatenate([c, border]) for c in comps])], 130)
    assert [p.tolist() for p in found.parts] == [[c.tolist() for c in comps]]
    assert found.border.tolist() == border.tolist()
    assert _ipm._arrow([SimpleNamespace(pvars=[np.arange(130)])], 130) is None
