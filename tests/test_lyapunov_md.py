"""`MembershipDependent()` in the H2 analysis of fixed gains (synthesis/fuzzy_lyapunov.py,
synthesis/rates.py) against independent references:

- the rate set's vertices against scipy.optimize.linprog (every d of D is a convex
  combination of them);
- on a 1-rule model every class, whatever the rate bound, gives the squared H2 norm from
  scipy.linalg.solve_continuous_lyapunov;
- on a grid of 2-rule models: the package's gamma is never below, and within 2e-3 of, a
  brute-force SDP written here (the blended LMI at 41 memberships and both rate vertices,
  P(h) and dh/dt by hand); phi = 0 is never worse than Common() and reaches the blended
  grid's true worst, gamma grows with phi towards Common(); the returned P_k pass a dense
  check of the blended LMI at 201 memberships; a weight mutation of the derivative term
  fails the comparison (the rate set is symmetric, d in D iff -d in D, so the sign of the
  term leaves the program unchanged);
- the dual gradient against central finite differences;
- the pendulum's sampled rates against finite differences of the memberships along the
  closed loop on the invariant ellipsoid; its certified bound int |z|^2 dt <= g x0' P(h(x0)) x0
  against free responses integrated by scipy (h = h(x(t)) varying; measured up to 0.75 of it);
- bad input: one ValueError line naming the argument, before any solve.
"""

import dataclasses

import cvxpy as cp
import jax
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize
from _guards import no_solve, one_line_error_before_any_solve

from tsfm_jax.cli import main
from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.core.lyapunov import MembershipDependent, lyapunov_from_dict
from tsfm_jax.core.region import Disturbance, RegionRequest
from tsfm_jax.core.relaxation import Tanaka
from tsfm_jax.plants import HalfCar, InvertedPendulum
from tsfm_jax.synthesis import Specification, certify_gains, design, fuzzy_lyapunov as fl
from tsfm_jax.synthesis.gradient import GammaAnalysis
from tsfm_jax.synthesis.rates import membership_rates, rate_vertices
from tsfm_jax.synthesis.region import certify_region
from tsfm_jax.synthesis.solver import Clarabel

#: tight tolerances: the comparisons below are at 1e-6 .. 2e-3
SOLVER = Clarabel(tol_gap_abs=1e-12, tol_gap_rel=1e-10, max_iter=500)
TANAKA = Tanaka()


def _two_rule(a: float, c: float):
    """x1' = x2, x2' = a_i x1 - 0.3 x2 + u + w, z = [x1; 0.1 u], rules a = (1, a), fixed
    gains whose cross pair is weak by c (tests/test_design_relaxation.py's family)."""
    A = np.array([[[0.0, 1.0], [1.0, -0.3]], [[0.0, 1.0], [a, -0.3]]])
    B1 = np.tile(np.array([[0.0], [1.0]]), (2, 1, 1))
    C = np.tile(np.array([[1.0, 0.0], [0.0, 0.0]]), (2, 1, 1))
    D = np.tile(np.array([[0.0], [0.1]]), (2, 1, 1))
    K = np.array([[[-3.0, -2.0]], [[-3.0 - a + c, -2.5]]])
    return {"A": A, "B1": B1, "B2": B1.copy(), "C": C, "D": D}, K


def _blend(model, K, h):
    bl = lambda M: np.einsum("r,rab->ab", h, np.asarray(M))  # noqa: E731
    Kh = bl(K)
    return bl(model["A"]) + bl(model["B1"]) @ Kh, bl(model["C"]) + bl(model["D"]) @ Kh


def _grid_sdp(model, K, phi: float, n_h: int = 41, eps: float = 1e-9) -> float:
    """min g with P_1, P_2, Z: at each h = (t, 1 - t) on a grid and d = +-phi (1, -1),
    [[P(h) Acl(h) + Acl(h)' P(h) + d_1 P_1 + d_2 P_2, Ccl(h)'], [Ccl(h), -g I]] <= -eps I,
    Z >= B2' P_k B2 (Schur), trace Z <= 1; written without the package's LMI code. Fewer
    constraints than the package's (a grid of h, not all of them): a lower bound."""
    B2 = np.asarray(model["B2"])[0]
    P = [cp.Variable((2, 2), symmetric=True) for _ in range(2)]
    Z, g = cp.Variable((1, 1), symmetric=True), cp.Variable()
    cons = [cp.trace(Z) <= 1] + [cp.bmat([[Z, B2.T @ P[k]], [P[k] @ B2, P[k]]]) >> eps * np.eye(3) for k in range(2)]
    for t in np.linspace(0.0, 1.0, n_h):
        h = np.array([t, 1.0 - t])
        Acl, Ccl = _blend(model, K, h)
        Ph = h[0] * P[0] + h[1] * P[1]
        for s in (1.0, -1.0):
            M11 = Ph @ Acl + Acl.T @ Ph + s * phi * (P[0] - P[1])
            cons.append(-cp.bmat([[M11, Ccl.T], [Ccl, -g * np.eye(2)]]) >> eps * np.eye(4))
    prob = cp.Problem(cp.Minimize(g), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-10, max_iter=500)
    assert prob.status == "optimal"
    return float(g.value)


def _md(model, K, phi, rel=TANAKA):
    return certify_gains(model, K, ("z",), relaxation=rel, lyapunov=MembershipDependent(rate_bounds=(phi, phi)),
                         solver=SOLVER)


def _dense_check(model, K, P, g, phi, n_h: int = 201) -> float:
    """The largest eigenvalue of the blended LMI over h on a fine grid and d = +-phi (1, -1),
    relative to the block's size (< 0: the point passes)."""
    worst = -np.inf
    for t in np.linspace(0.0, 1.0, n_h):
        h = np.array([t, 1.0 - t])
        Acl, Ccl = _blend(model, K, h)
        Ph = np.einsum("k,kab->ab", h, P)
        for s in (1.0, -1.0):
            M11 = Ph @ Acl + Acl.T @ Ph + s * phi * (P[0] - P[1])
            M = np.block([[M11, Ccl.T], [Ccl, -g * np.eye(2)]])
            worst = max(worst, float(np.linalg.eigvalsh(M)[-1]) / float(np.abs(M).max()))
    return worst


# --- the rate set -----------------------------------------------------------------------------
@pytest.mark.parametrize("phi", [(0.3, 0.7), (1.0, 1.0, 1.0), (0.2, 0.5, 1.5), (0.4, 0.1, 0.3, 0.9), (0.0, 0.0, 0.5)])
def test_rate_vertices_span_the_rate_set(phi):
    phi = np.asarray(phi)
    V = rate_vertices(phi)
    assert np.allclose(V.sum(axis=1), 0.0, atol=1e-12) and np.all(np.abs(V) <= phi + 1e-12)
    rng = np.random.default_rng(0)
    for _ in range(40):  # points of D by rejection, each a convex combination of V (linprog)
        d = rng.uniform(-phi, phi)
        d[-1] = -d[:-1].sum()
        if abs(d[-1]) > phi[-1]:
            continue
        res = scipy.optimize.linprog(np.zeros(len(V)), A_eq=np.vstack([V.T, np.ones(len(V))]),
                                     b_eq=np.append(d, 1.0), bounds=(0, None))
        assert res.status == 0, d
    if len(phi) == 2:
        m = phi.min()
        assert sorted(map(tuple, V)) == [(-m, m), (m, -m)]


# --- 1 rule: the Gramian optimum, for every class: test_design_relaxation.py ----------------------


# --- 2 rules: against the brute-force SDP ----------------------------------------------------
GRID = [(2.0, 0.5), (2.0, 2.0), (4.0, 2.0)]


@pytest.mark.parametrize("a, c", GRID)
def test_md_against_the_grid_sdp_and_common(a, c):
    model, K = _two_rule(a, c)
    common = certify_gains(model, K, ("z",), relaxation=Tanaka(), solver=SOLVER)
    gam = {}
    for phi in (0.0, 0.5, 1.0, 1e3):
        cert = _md(model, K, phi)
        assert cert.verified, cert.reasons
        ch = cert.channels["z"]
        gam[phi] = ch.solver_gamma
        ref = _grid_sdp(model, K, phi)
        assert ref * (1 - 1e-6) <= gam[phi] <= ref * (1 + 2e-3), (phi, gam[phi], ref)
        assert _dense_check(model, K, ch.X, ch.solver_gamma, phi) < 0, phi
        assert ch.worst_blend <= ch.gamma
    g0 = common.channels["z"].solver_gamma
    assert gam[0.0] <= g0 * (1 + 1e-6)  # phi = 0: P_k = P is feasible
    assert gam[0.0] == pytest.approx(common.channels["z"].worst_blend, rel=2e-3)  # and exact on 2 rules here
    assert gam[0.0] <= gam[0.5] <= gam[1.0] <= gam[1e3] * (1 + 1e-6)  # D grows with phi
    assert gam[1e3] == pytest.approx(g0, rel=2e-3)  # phi -> inf forces P_1 = P_2
    assert gam[1.0] > gam[0.0] * 1.005  # the derivative term binds on this grid


def test_a_weight_mutation_of_the_derivative_term_fails(monkeypatch):
    """R(d) replaced by R(w d): w = 0.5 makes the point fail the dense check, w = 2 moves
    gamma off the grid SDP by far more than the comparison's 2e-3."""
    model, K = _two_rule(2.0, 2.0)
    ref = _grid_sdp(model, K, 1.0)
    expr = fl.rate_expr
    for w in (0.5, 2.0):
        monkeypatch.setattr(fl, "rate_expr", lambda P, d, q, w=w: expr(P, w * np.asarray(d), q))
        ch = _md(model, K, 1.0).channels["z"]
        far = not ref * (1 - 1e-6) <= ch.solver_gamma <= ref * (1 + 2e-3)
        assert far or _dense_check(model, K, ch.X, ch.solver_gamma, 1.0) >= 0, w
    monkeypatch.setattr(fl, "rate_expr", lambda P, d, q: expr(P, -np.asarray(d), q))
    assert _md(model, K, 1.0).channels["z"].solver_gamma == pytest.approx(ref, rel=2e-3)  # D = -D


def test_dual_gradient_against_finite_differences():
    model, K = _two_rule(2.0, 2.0)
    ga = GammaAnalysis(model, relaxation=Tanaka(), lyapunov=MembershipDependent(rate_bounds=(1.0, 0.7)))
    out = ga.solve(K)["z"]
    assert out.kkt_ok, out.kkt
    ref = certify_gains(model, K, ("z",), relaxation=Tanaka(), solver=SOLVER,
                        lyapunov=MembershipDependent(rate_bounds=(1.0, 0.7))).channels["z"].solver_gamma
    assert out.gamma == pytest.approx(ref, rel=1e-5)
    rng = np.random.default_rng(0)
    for _ in range(2):
        Dk = rng.standard_normal(K.shape)
        Dk *= np.linalg.norm(K) / np.linalg.norm(Dk)
        h = 1e-4
        fd = (ga.solve(K + h * Dk)["z"].gamma - ga.solve(K - h * Dk)["z"].gamma) / (2 * h)
        assert np.sum(out.grad * Dk) == pytest.approx(fd, rel=2e-4, abs=1e-7)


# --- the pendulum: rates derived on the region ------------------------------------------------------
REQUEST = RegionRequest(InitialSet.box([-0.1, -0.1], [0.1, 0.1]), Disturbance(1.0, "peak"))


@pytest.fixture(scope="module")
def pendulum():
    p = InvertedPendulum()
    d = design(p, p.default_lam())
    reg = certify_region(p, d.K, REQUEST, bisect=False)
    assert reg.verified, reg.reasons
    return p, d.K, reg


def test_sampled_rates_bound_finite_differences_on_the_ellipsoid(pendulum):
    p, K, reg = pendulum
    ly = membership_rates(p, K, reg.X)
    phi = np.asarray(ly.rate_bounds)
    assert ly.rate_source.startswith("sampled") and np.all(phi > 0)
    sm, ts = p.sector_model(), p.ts_model()
    mem = jax.jit(sm.memberships)
    A, B1 = np.asarray(ts.A), np.asarray(ts.B1)
    L = np.linalg.cholesky(reg.X)
    rng = np.random.default_rng(7)
    boxes = sm.spec.parameters
    worst = np.zeros_like(phi)
    for _ in range(150):
        y = rng.standard_normal(2)
        y /= np.linalg.norm(y) / rng.uniform(0.5, 1.0)
        x = L @ y
        th = {k: rng.uniform(*boxes[k]) for k in boxes}
        hx = np.asarray(mem(x, th))
        f = np.einsum("i,iab->ab", hx, A) @ x + np.einsum("i,iab->ab", hx, B1) @ np.einsum("j,jab->ab", hx, K) @ x
        dt = 1e-6
        dh = (np.asarray(mem(x + dt * f, th)) - np.asarray(mem(x - dt * f, th))) / (2 * dt)
        worst = np.maximum(worst, np.abs(dh))
    assert np.all(worst <= phi) and np.all(worst >= 0.3 * phi), (worst, phi)


def test_pendulum_md_certificate(pendulum):
    p, K, reg = pendulum
    common = certify_gains(p, K, ("angle",), relaxation=Tanaka())
    md = certify_gains(p, K, ("angle",), relaxation=Tanaka(), lyapunov=MembershipDependent(), region=REQUEST)
    assert md.verified, md.reasons
    ch = md.channels["angle"]
    assert ch.worst_blend <= ch.gamma < common.gamma["angle"]
    assert md.region is not None and md.region.verified
    assert isinstance(md.lyapunov, MembershipDependent) and len(md.lyapunov.rate_bounds) == 4
    assert "sampled" in md.holds_for and "stays in that set" in md.holds_for
    assert lyapunov_from_dict(md.lyapunov.to_dict()) == md.lyapunov
    assert ch.X.shape == (4, 2, 2)
    # the bound along free responses of the loop with h = h(x(t)) (scipy.integrate, no LMI
    # code): int |z|^2 dt <= g x0' P(h(x0)) x0 from x0 on the invariant ellipsoid's boundary
    P, g = ch.X, ch.solver_gamma
    ts, sm = p.ts_model(), p.sector_model()
    mem = jax.jit(lambda x: sm.memberships(x, p.theta()))
    A, B1, C = np.asarray(ts.A), np.asarray(ts.B1), np.asarray(ts.channel("angle")[1])
    L = np.linalg.cholesky(md.region.X)

    def field(t, v):
        x = v[:2]
        h = np.asarray(mem(x))
        u = np.einsum("j,jab->ab", h, K) @ x
        z = np.einsum("i,iab->ab", h, C) @ x
        return np.append(np.einsum("i,iab->ab", h, A) @ x + np.einsum("i,iab->ab", h, B1) @ u, z @ z)

    ratios = []
    for a in np.linspace(0.0, np.pi, 7):
        x0 = 0.99 * L @ np.array([np.cos(a), np.sin(a)])
        sol = scipy.integrate.solve_ivp(field, (0.0, 30.0), np.append(x0, 0.0), rtol=1e-9, atol=1e-12)
        bound = g * x0 @ np.einsum("k,kab->ab", np.asarray(mem(x0)), P) @ x0
        ratios.append(sol.y[2, -1] / bound)
    assert max(ratios) <= 1.0, ratios


def test_a_failing_region_fails_the_md_certificate(pendulum):
    """The region certificate is a clause: one whose ellipsoid crosses a face (here its
    ratios replaced) makes the membership-dependent certificate unverified, saying why."""
    p, K, reg = pendulum
    bad = dataclasses.replace(reg, face_ratios=(1.5, 1.5))
    cert = certify_gains(p, K, ("angle",), relaxation=Tanaka(), lyapunov=MembershipDependent(), region=bad)
    assert not cert.verified
    assert any("region: the invariant ellipsoid crosses the face" in r for r in cert.reasons), cert.reasons
    assert all(r.startswith("region:") for r in cert.reasons)


# --- bad input --------------------------------------------------------------------------------
K4 = np.zeros((4, 1, 2))


@pytest.mark.parametrize("make, match", [
    (lambda: certify_gains(InvertedPendulum(), K4, lyapunov=MembershipDependent()),
     "lyapunov: MembershipDependent.. derives the membership rates on the region of validity"),
    (lambda: certify_gains(HalfCar(), np.zeros((8, 1, 4)), lyapunov=MembershipDependent(), region=REQUEST),
     "lyapunov: MembershipDependent.. needs premises that read the state"),
    (lambda: certify_gains(_two_rule(2.0, 2.0)[0], _two_rule(2.0, 2.0)[1], lyapunov=MembershipDependent(),
                           region=REQUEST), "lyapunov: MembershipDependent.. derives the membership rates from a "
                                            "plant's sector model"),
    (lambda: certify_gains(InvertedPendulum(), K4, lyapunov=MembershipDependent(rate_bounds=(1.0, 1.0))),
     "lyapunov: rate_bounds has 2 entries, the model has 4"),
    (lambda: certify_gains(InvertedPendulum(), K4, lyapunov=MembershipDependent(rate_bounds=(1.0,) * 4),
                           peak=("angle",)), "lyapunov: MembershipDependent.. covers H2 channels only"),
    (lambda: certify_gains(InvertedPendulum(), K4, region=REQUEST), "region: used to derive the membership rates"),
    (lambda: certify_gains(InvertedPendulum(), K4, lyapunov=MembershipDependent(),
                           region=RegionRequest(InitialSet.box([-1.0, -0.1], [1.0, 0.1]))),
     "region.initial_set: not inside the region"),
    (lambda: GammaAnalysis(InvertedPendulum(), lyapunov=MembershipDependent()),
     r"lyapunov: GammaAnalysis needs MembershipDependent\(rate_bounds=...\)"),
    (lambda: MembershipDependent(rate_source="sampled"), "rate_source: given without rate_bounds"),
    (lambda: certify_gains(_two_rule(2.0, 2.0)[0], np.zeros((2, 1, 2)),
                           lyapunov=MembershipDependent(rate_bounds=(1.0,) * 9)),
     "lyapunov: rate_bounds has 9 entries"),
])
def test_bad_input_is_one_line_before_any_solve(make, match, monkeypatch):
    one_line_error_before_any_solve(make, match, monkeypatch)


def test_specification_takes_membership_for_the_analysis_record_only():
    ly = MembershipDependent(rate_bounds=(0.1, 0.2), rate_source="sampled: test")
    s = Specification(form="analysis", structured=False, lyapunov=ly)
    assert Specification.from_dict(s.to_dict()).lyapunov == ly
    with pytest.raises(ValueError, match="lyapunov: .* is not supported by the design LMIs"):
        Specification(lyapunov=ly)


def test_cli_design_refuses_membership_with_exit_2(tmp_path, capsys, monkeypatch):
    no_solve(monkeypatch)
    assert main(["design", "inverted-pendulum", "--quiet", "--out", str(tmp_path / "d.json"),
                 "--lyapunov", "membership"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--lyapunov: membership (MembershipDependent()) is supported by the H2 " \
        "analysis of fixed gains only" in err, err
