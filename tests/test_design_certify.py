"""Certificate honesty: a verified gamma bounds the true squared H2 norm of every frozen
pair and blend (checked here with python-control, independently of certify.py), and a
wrong gamma is never verified."""

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from tsfm_jax.design import (
    DesignError,
    as_system,
    certify_design,
    certify_gains,
    closed_loop_statespace,
    design,
    membership_grid,
)
from tsfm_jax.plants import MassSpring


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
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n)) - 1.5 * np.eye(n)
    B0 = rng.normal(size=(n, m))
    return {
        "A": np.stack([A0 + 0.3 * rng.normal(size=(n, n)) for _ in range(r)]),
        "B1": np.stack([B0 + 0.1 * rng.normal(size=(n, m)) for _ in range(r)]),
        "B2": np.stack([rng.normal(size=(n, p))] * r),
        "C": np.stack([np.vstack([rng.normal(size=(1, n)), np.zeros((m, n))])] * r),
        "D": np.stack([np.vstack([np.zeros((1, m)), np.eye(m)])] * r),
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


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), lam=st.sampled_from([-0.5, -1.0, -3.0]))
def test_verified_gamma_bounds_true_h2(seed, lam):
    s = _random_ts(seed)
    try:
        d = design(s, lam, with_sliding_lmi=False, n_random=8)
    except DesignError:
        return  # no structured design at this lam: nothing is claimed
    if d.verified:
        assert _true_worst(s, d.K) <= d.gamma["z"] * (1 + 1e-6)
        # a gamma below the true worst is never verified
        sys = as_system(s)
        worst = d.checks["h2"]["z"]["worst_pair"]
        Z = {"z": np.full((1, 1), 0.5)}  # any Z: the H2 check alone must refuse
        ok, checks = certify_design(sys, "dilated", d.K, d.G, d.Y, d.X, Z, {"z": 0.9 * worst}, lam,
                                    n_random=8)
        assert not checks["h2"]["z"]["ok"]
        assert not ok


@pytest.mark.parametrize("seed", [1, 3, 4])
def test_random_designs_verify_and_bound(seed):
    s = _random_ts(seed)
    d = design(s, -1.0, with_sliding_lmi=False, n_random=8)
    assert d.verified, (d.status, d.checks["lmi"], d.checks["h2"]["z"]["worst_pair"])
    assert _true_worst(s, d.K) <= d.gamma["z"] * (1 + 1e-6)


def test_pair_h2_matches_impulse_response():
    d = design(MassSpring(), -10.0, "z", with_sliding_lmi=False)
    ss = closed_loop_statespace(MassSpring(), d.K, "z", 1, 2)
    assert _h2sq_impulse(ss) == pytest.approx(_h2sq_control(ss), rel=1e-3)
    assert d.checks["h2"]["z"]["pair_h2sq"][1][2] == pytest.approx(_h2sq_control(ss), rel=1e-8)
    assert _true_worst(MassSpring().ts_model(), d.K) <= d.gamma["z"]


def test_certify_gains_on_design_gains():
    # a random system with D'D > 0 (Example 1 has D = 0: its design gains are ~1e6, see
    # test_design_examples, and an analysis LMI on them is ill-conditioned)
    model = _random_ts(4)
    d = design(model, -1.0, with_sliding_lmi=False)
    gamma, verified, checks = certify_gains(model, d.K, lam=-1.0)
    assert verified, checks
    worst = d.checks["h2"]["z"]["worst_pair"]
    # both are valid bounds on the same true norm; neither form dominates the other
    assert worst <= gamma["z"] * (1 + 1e-6)
    assert 0.2 * d.gamma["z"] <= gamma["z"] <= 5 * d.gamma["z"]
    assert checks["eig"]["ok"]


def test_certify_gains_rejects_destabilizing_gains():
    model = MassSpring().ts_model()
    K = np.tile(np.array([[[5.0, 5.0, 0.0, 0.0]]]), (4, 1, 1))  # positive feedback: unstable
    with pytest.raises(DesignError, match="infeasible|no solution"):
        certify_gains(model, K, "z")


def test_gains_that_are_not_lam_structured_fail_lemma3():
    model = _random_ts(4)
    d = design(model, -1.0, with_sliding_lmi=False)
    _, verified, checks = certify_gains(model, d.K, lam=-4.0)
    assert not verified and not checks["eig"]["ok"]


def test_certify_gains_backs_off_when_the_minimizer_misses_its_margins(monkeypatch):
    """A fixed-gain minimizer that fails its own LMI margins is re-solved at
    gamma (1 + BACKOFF) as a feasibility problem, and that larger gamma is what is certified."""
    from tsfm_jax.design import certify as cert, design
    from tsfm_jax.plants import MassSpring

    model = MassSpring().ts_model()
    K = design(model, -10.0, channels=("z",), bounds={"effort": 1.0}).K
    g0, ok0, _ = cert.certify_gains(model, K, ("z",))
    assert ok0
    real = cert.certify_analysis
    calls = {"n": 0}

    def first_fails(*a, **kw):
        out = real(*a, **kw)
        calls["n"] += 1
        if calls["n"] == 1:  # the per-channel check right after the minimization
            out = {c: {**v, "ok": False} for c, v in out.items()}
        return out

    monkeypatch.setattr(cert, "certify_analysis", first_fails)
    g1, ok1, checks = cert.certify_gains(model, K, ("z",))
    assert "backoff" in checks["status"]["z"]
    assert g1["z"] == pytest.approx(g0["z"] * (1 + cert.BACKOFF), rel=1e-9)
    assert ok1 and checks["lmi"]["z"]["main_margin"] > 0
