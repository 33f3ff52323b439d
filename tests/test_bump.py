"""The bump bound (synthesis/bump.py) against independent numbers: a dense ODE solve
(scipy DOP853, piecewise between the road's events) of the frozen loop along the road, for a
1-rule linear model (bound >= simulated peak and within 0.5%) and a 2-rule model with a
constant uncertain parameter (bound >= every row's simulated peak at several parameters in the
box); mutations (a phase dropped, a row's bound taken from another row, a cell missing) caught;
the road's closed form; bad inputs rejected before any solve."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate

from tsfm_jax.synthesis import System, bump as B

#: two overlapping one-second bumps (the second starts before the first ends)
ROAD = B.SineBumps(amplitude=1.0, omega=2 * np.pi, delays=(0.0, 0.6))
P_LO, P_HI = 1 / 1.2, 1 / 0.8  # premise 1/m
RULES = np.array([[1], [0]])   # rule 0 at the upper premise value


def _mats(p):
    A = np.array([[0.0, 1.0], [-4.0 * p, -0.4 * p]])
    B1 = np.array([[0.0], [p]])
    B2 = np.array([[1.0, 0.5], [0.0, 0.3]])
    C = np.array([[1.0, 0.0], [0.0, 0.0]])
    D = np.array([[0.0], [0.25]])
    return A, B1, B2, C, D


def _model(ps):
    mats = [_mats(p) for p in ps]
    return System.from_arrays({k: np.stack([m[i] for m in mats]) for i, k in enumerate("A B1 B2 C D".split())})


K2 = np.array([[[-3.0, -2.0]], [[-2.0, -1.5]]])
G = np.array([[0.3, 0.0]])


def dense_peak(Acl, B2, rows, road, t1=8.0):
    """max_t |rows x(t)| of x' = Acl x + B2 w(t), x(0) = 0, by DOP853 between the road's events."""
    ev = sorted({0.0, t1, *road.delays, *(d + road.duration for d in road.delays)})
    x, best = np.zeros(Acl.shape[0]), np.zeros(len(rows))
    for a, b in zip(ev[:-1], ev[1:], strict=True):
        sol = scipy.integrate.solve_ivp(lambda t, x: Acl @ x + B2 @ road(t), (a, b), x, method="DOP853",
                                        rtol=1e-11, atol=1e-13, t_eval=np.linspace(a, b, 4001))
        best = np.maximum(best, np.max(np.abs(rows @ sol.y), axis=1))
        x = sol.y[:, -1]
    return best


def frozen(theta, K=K2, Gm=G):
    h = B.memberships(RULES, [theta])
    p = P_LO + theta * (P_HI - P_LO)
    A, B1, B2, C, D = _mats(p)
    Kh = np.tensordot(h, K, 1)
    return A + B1 @ (Kh + Gm), B2, C + D @ Kh


def test_road_matches_the_half_car_bump():
    from tsfm_jax.plants import HalfCar
    from tsfm_jax.plants.road import bump_velocity

    hc = HalfCar()
    v, L, H = float(hc.speed), float(hc.bump_length), float(hc.bump_height)
    road = B.SineBumps(H * np.pi * v / L, 2 * np.pi * v / L, (0.0, (float(hc.l1) + float(hc.l2)) / v))
    t = np.linspace(-0.1, 1.2, 2001)
    ref = np.stack([np.asarray(bump_velocity(t)), np.asarray(bump_velocity(t - road.delays[1]))], axis=1)
    np.testing.assert_allclose(road(t), ref, atol=1e-12)


def test_one_rule_bound_against_dense_simulation():
    sys = _model([1.0])
    K = np.array([[[-3.0, -2.0]]])
    c = B.bump_bound(sys, K, np.zeros((1, 0), int), ROAD, (0, 1), G=G, t_end=4.0, dt=1e-3)
    assert c.verified, c.reasons
    Acl = sys.A[0] + sys.B1[0] @ (K[0] + G)
    sim = dense_peak(Acl, sys.B2[0], sys.C[0] + sys.D[0] @ K[0], ROAD)
    assert np.all(c.bound >= sim), (c.bound, sim)
    assert np.all(c.bound <= sim * 1.005), (c.bound, sim)


def test_two_rule_bound_covers_the_box():
    sys = _model([P_HI, P_LO])
    c = B.bump_bound(sys, K2, RULES, ROAD, (0, 1), G=G, cells=B.grid_cells((2,)), t_end=4.0, dt=1e-3)
    assert c.verified, c.reasons
    sims = np.array([dense_peak(*frozen(th), ROAD) for th in (0.0, 0.2, 0.5, 0.8, 1.0)])
    worst = sims.max(axis=0)
    assert np.all(c.bound >= worst), (c.bound, worst)
    assert np.all(c.bound <= worst * 1.1), (c.bound, worst)
    for cb, th in zip(c.cells, (0.25, 0.75), strict=True):  # the centre's own rows: exact to sampling
        np.testing.assert_allclose(cb.center_peak, dense_peak(*frozen(th), ROAD), rtol=2e-3)


def test_mutations_are_caught(monkeypatch):
    sys = _model([1.0])
    K = np.array([[[-3.0, -2.0]]])
    Acl = sys.A[0] + sys.B1[0] @ (K[0] + G)
    sim = dense_peak(Acl, sys.B2[0], sys.C[0] + sys.D[0] @ K[0], ROAD)
    one = np.zeros((1, 0), int)
    # a row's bound read from the other row
    c = B.bump_bound(sys, K, one, ROAD, (1, 0), G=G, t_end=4.0, dt=1e-3)
    assert not np.all(c.bound >= sim)
    # the front bump dropped from its phases: the bound misses its response
    phases = B.SineBumps.phases
    monkeypatch.setattr(B.SineBumps, "phases", lambda self, t: [(a, b, tuple(k for k in act if k != 0))
                                                                for a, b, act in phases(self, t)])
    c = B.bump_bound(sys, K, one, ROAD, (0, 1), G=G, t_end=4.0, dt=1e-3)
    assert not np.all(c.bound >= sim)


def test_tiling_gap_names_the_hole_or_overlap():
    cells = B.grid_cells((2, 2))
    assert B.tiling_gap([(lo, hi) for lo, hi in cells]) is None
    assert "not covered" in B.tiling_gap(cells[:3])
    assert "overlap" in B.tiling_gap(cells[:3] + [(np.array([0.4, 0.5]), np.array([0.9, 1.0]))])


def test_bad_inputs_are_rejected_before_any_solve():
    sys = _model([P_HI, P_LO])
    with pytest.raises(ValueError, match="rules"):
        B.bump_bound(sys, K2, np.array([[1], [2]]), ROAD, (0,))
    with pytest.raises(ValueError, match="distinct corners"):
        B.bump_bound(sys, K2, np.array([[1], [1]]), ROAD, (0,))
    with pytest.raises(ValueError, match="dt"):
        B.bump_bound(sys, K2, RULES, ROAD, (0,), dt=0.0)
    with pytest.raises(ValueError, match="rows"):
        B.bump_bound(sys, K2, RULES, ROAD, (5,))
    with pytest.raises(ValueError, match="road"):
        B.bump_bound(sys, K2, RULES, B.SineBumps(1.0, 1.0, (0.0,)), (0,))
    with pytest.raises(ValueError, match="cells"):
        B.bump_bound(sys, K2, RULES, ROAD, (0,), cells=[(np.array([0.5]), np.array([0.2]))])
    with pytest.raises(ValueError, match="t_end"):
        B.bump_bound(sys, K2, RULES, ROAD, (0,), t_end=1.0)
    with pytest.raises(ValueError, match="G"):
        B.bump_bound(sys, K2, RULES, ROAD, (0,), G=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="omega"):
        B.SineBumps(1.0, 0.0, (0.0,))


def test_error_gains_match_certify_gains_peak_analysis_and_its_lmis():
    """The reduced SDP (X and gamma^2, rows linear) against certify_gains' energy-to-peak
    analysis with its Q_ij row blocks: the same optimum; and the returned X satisfies every
    pair's decay block (NumPy eigenvalues) with gamma from X."""
    from tsfm_jax.synthesis import certify_gains
    from tsfm_jax.synthesis.solver import Auto

    sys = _model([P_HI, P_LO])
    es = B._error_system(sys, G, [0, 1], B.varying_rows(sys))
    X, _ = B.error_gains(es, K2, Auto())
    ref = certify_gains(es, K2, channels=("err",), peak=("err",))
    g_ref = ref.channels["err"].gamma
    pairs = [(es.A[i] + es.B1[i] @ K2[j], es.C[i] + es.D[i] @ K2[j]) for i in range(2) for j in range(2)]
    E = es.B2[0]
    for Aij, _ in pairs:
        assert np.max(np.linalg.eigvalsh(Aij @ X + X @ Aij.T + E @ E.T)) < 0
    g = np.sqrt(max(np.max(np.diag(C @ X @ C.T)) for _, C in pairs))
    assert g == pytest.approx(g_ref, rel=1e-3)
