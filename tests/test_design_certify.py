"""Certificate honesty: a verified gamma bounds the true squared H2 norm of every frozen
pair and blend (checked here with python-control, independently of certify.py), and a
wrong gamma is never verified."""

import _reference as ref
import control
import numpy as np
import pytest

from tsfm_jax.design import (
    DesignError,
    as_system,
    certify_design,
    certify_gains,
    closed_loop_statespace,
    design,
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
    """python-control (scipy Lyapunov) over every frozen pair and a blended grid."""
    sys = as_system(s)
    pairs = closed_loop_statespace(s, K, channel)
    worst = max(_h2sq_control(pairs[i][j]) for i in range(sys.r) for j in range(sys.r))
    B2c, Cc, Dc = sys.channel(channel)
    for h in ref.blend_grid(sys.r, 8, seed=1):
        bl = lambda M, h=h: np.einsum("r,rab->ab", h, M)  # noqa: E731
        Kh = bl(K)
        ss = control.ss(bl(sys.A) + bl(sys.B1) @ Kh, bl(B2c), bl(Cc) + bl(Dc) @ Kh, 0)
        worst = max(worst, _h2sq_control(ss))
    return worst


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
    d = design(s, lam, with_sliding_lmi=False, n_random=8)
    assert d.verified, (d.status, d.gamma)
    worst = _true_worst(s, d.K)
    assert worst <= d.gamma["z"] * (1 + 1e-6)
    assert worst >= 1e-3 * d.gamma["z"]  # not a vacuous bound
    assert ref.lemma3_holds(s, d.K, lam) and ref.surfaces_ok(s, d.K, d.S, lam)


def _z_for(s, X):
    """A Z with [[X, B2_i], [B2_i', Z]] > 0 for every rule (p = 1: the largest B2_i' X^-1 B2_i,
    inflated by 1e-6)."""
    B2 = np.asarray(s["B2"])
    Z = max((B2[i].T @ np.linalg.solve(X, B2[i]) for i in range(B2.shape[0])), key=np.trace)
    return Z * (1 + 1e-6) + 1e-9 * np.eye(Z.shape[0])


@pytest.mark.parametrize("seed,lam,shape", CASES[:4])
def test_certificate_clauses_refuse_broken_points(seed, lam, shape):
    """The certificate of a design point, rebuilt from the design's numbers, holds; each of
    its independent clauses then refuses the point on its own when broken: an LMI block made
    infeasible (gamma between the true worst and the design's, which keeps the H2 clause
    true), lambda moved (Lemma 3), the gains moved off the structure (Lemma 3)."""
    s = _case(seed, shape)
    d = design(s, lam, with_sliding_lmi=False, n_random=8)
    sys = as_system(s)
    X, Z = d.X, {"z": _z_for(s, d.X["z"])}
    assert np.trace(Z["z"]) <= 1 + 1e-6  # eqs. (34)-(35) hold for the design's X
    ok, _ = certify_design(sys, "dilated", d.K, d.G, d.Y, X, Z, d.gamma, lam, n_random=8)
    assert ok
    worst = _true_worst(s, d.K)
    g_mid = {"z": worst + 0.5 * (d.gamma["z"] - worst)}  # still >= every true H2 norm
    assert not certify_design(sys, "dilated", d.K, d.G, d.Y, X, Z, g_mid, lam, n_random=8)[0]
    assert not certify_design(sys, "dilated", d.K, d.G, d.Y, X, Z, d.gamma, lam * (1 + 1e-4), n_random=8)[0]
    K_off = d.K * (1 + 1e-5 * np.random.default_rng(0).standard_normal(d.K.shape))
    assert not certify_design(sys, "dilated", K_off, d.G, d.Y, X, Z, d.gamma, lam, n_random=8)[0]
    # the fixed-gain certificate agrees: structured gains verify at lam, not at another lam
    g, verified, _ = certify_gains(s, d.K, lam=lam)
    assert verified and _true_worst(s, d.K) <= g["z"] * (1 + 1e-6)
    assert not certify_gains(s, d.K, lam=lam - 0.5)[1]


def test_pair_h2_matches_impulse_response():
    d = design(MassSpring(), -10.0, "z", with_sliding_lmi=False)
    ss = closed_loop_statespace(MassSpring(), d.K, "z", 1, 2)
    assert _h2sq_impulse(ss) == pytest.approx(_h2sq_control(ss), rel=1e-3)
    assert _true_worst(MassSpring().ts_model(), d.K) <= d.gamma["z"]


def test_certify_gains_on_design_gains():
    # a random system with D'D > 0 (Example 1 has D = 0: its design gains are ~1e6, see
    # test_design_examples, and an analysis LMI on them is ill-conditioned)
    model = _random_ts(4)
    d = design(model, -1.0, with_sliding_lmi=False)
    gamma, verified, checks = certify_gains(model, d.K, lam=-1.0)
    assert verified, checks
    worst = _true_worst(model, d.K)
    # both are valid bounds on the same true norm; neither form dominates the other
    assert worst <= gamma["z"] * (1 + 1e-6)
    assert 0.2 * d.gamma["z"] <= gamma["z"] <= 5 * d.gamma["z"]


def test_certify_gains_rejects_destabilizing_gains():
    model = MassSpring().ts_model()
    K = np.tile(np.array([[[5.0, 5.0, 0.0, 0.0]]]), (4, 1, 1))  # positive feedback: unstable
    with pytest.raises(DesignError, match="infeasible|no solution"):
        certify_gains(model, K, "z")


def test_gains_that_are_not_lam_structured_fail_lemma3():
    model = _random_ts(4)
    d = design(model, -1.0, with_sliding_lmi=False)
    assert certify_gains(model, d.K, lam=-1.0)[1]
    assert not certify_gains(model, d.K, lam=-4.0)[1]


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
