"""Dual gradients and sensitivities (synthesis/gradient.py, synthesis/sensitivity.py,
refinement/certified.py, plot.lambda_tradeoff's slopes), each against an independent reference:
central finite differences of the re-solved SDP value, cvxpy's own derivative through diffcp
(implicit differentiation of SCS's conic KKT system), the analysis gamma of
`certify_gains`, and cvxpy's sign conventions on problems whose optimum is known by hand.

Gains are taken away from degenerate points: a design's own gains often sit where the
analysis optimum switches between pair blocks (Example 1's design at lambda = -10: the
one-sided slopes along the gradient differ by a factor two), so the designs are perturbed
by 5% (fixed seed), or pole-placement gains are used."""

import types

import _reference
import cvxpy as cp
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax import plot
from tsfm_jax.core.relaxation import Tanaka
from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring
from tsfm_jax.refinement.certified import certified_gamma_fn
from tsfm_jax.synthesis import Auto, Clarabel, Design, Specification, certify_gains, design
from tsfm_jax.synthesis._duals import DUAL_CLARABEL, DualSolve, kkt_gap, parameter_derivative
from tsfm_jax.synthesis.gradient import GammaAnalysis, certified_gamma
from tsfm_jax.synthesis.h2 import DesignProblem
from tsfm_jax.synthesis.sensitivity import DesignSensitivity, design_sensitivity, sensitivity_sweep


def _perturbed(K, seed=5, rel=0.05):
    return np.asarray(K) * (1 + rel * np.random.default_rng(seed).normal(size=np.shape(K)))


@pytest.fixture(scope="module")
def pendulum():
    p = InvertedPendulum()
    d = design(p, -4.0, Specification(objective="angle", bounds={"effort": 1.0}, lmi_surfaces=False, blend_samples=0))
    return p.ts_model(), _perturbed(d.K)


def _small_model():
    """Two rules, n = 2, m = 1: x1' = x2, x2' = a_i x1 + b_i x2 + u + w, z = [x1; 0.1 u]."""
    K = np.array([[[-6.0, -3.0]], [[-7.5, -2.6]]])
    return _reference.two_rule_model(), K


def _directional_fd(f, K, D, h):
    return (f(K + h * D) - f(K - h * D)) / (2 * h)


# --- cvxpy's sign conventions and the envelope derivative ----------------------------------------
def test_parameter_derivative_on_problems_solved_by_hand():
    """min 3x s.t. x == p: d/dp = 3; min 3x s.t. x >= p: 3; min tr(P X) s.t. X >= p C
    (C > 0): the optimum is p tr(P C), d/dp = tr(P C) (PSD dual, sign -<Y, expr>)."""
    x, p = cp.Variable(), cp.Parameter(value=2.0)
    for con in (x == p, x >= p):
        prob = cp.Problem(cp.Minimize(3 * x), [con])
        DualSolve(DUAL_CLARABEL).solve(prob, "eq")
        assert parameter_derivative(prob, p) == pytest.approx(3.0, rel=1e-8)
        assert kkt_gap(prob) < 1e-8
    X = cp.Variable((2, 2), symmetric=True)
    P, C = np.array([[2.0, 1.0], [1.0, 3.0]]), np.array([[1.0, 0.2], [0.2, 0.5]])
    prob = cp.Problem(cp.Minimize(cp.trace(P @ X)), [X - p * C >> 0])
    DualSolve().solve(prob, "psd")
    assert prob.value == pytest.approx(2.0 * np.trace(P @ C), rel=1e-8)
    assert parameter_derivative(prob, p) == pytest.approx(np.trace(P @ C), rel=1e-7)
    with pytest.raises(ValueError, match="param"):
        parameter_derivative(cp.Problem(cp.Minimize(p * x), [x >= 1]), p)


# --- item 1: d gamma / dK -----------------------------------------------------------------------
def test_gamma_is_certify_gains_solver_gamma_and_kkt_holds(pendulum):
    model, K = pendulum
    out = certified_gamma(model, K)
    cert = certify_gains(model, K, solver=Clarabel(), n_random=0)
    for c, v in out.items():
        assert v.gamma == pytest.approx(cert.channels[c].solver_gamma, rel=1e-6)
        assert v.kkt_ok, v.kkt
        assert v.kkt["complementarity"] < 1e-7 and v.kkt["stationarity_X"] < 1e-8
        assert v.grad.shape == K.shape


def test_gamma_gradient_pendulum_directional_fd(pendulum):
    """Pendulum (its design, perturbed), both channels, along each gradient and a random
    direction (steps 1e-5 ||K||): relative 1e-3 (measured 1e-5 to 2e-4)."""
    model, K = pendulum
    ga = GammaAnalysis(model)
    out = ga.solve(K)
    R = np.random.default_rng(2).normal(size=K.shape) * np.abs(K)
    for c, v in out.items():
        for D in (v.grad, R):
            D = D / np.linalg.norm(D) * np.linalg.norm(K)
            fd = _directional_fd(lambda k, c=c: ga.solve(k)[c].gamma, K, D, 1e-5)
            assert abs(fd - np.sum(v.grad * D)) <= 1e-3 * abs(fd), (c, fd, np.sum(v.grad * D))


def test_gamma_gradient_small_model_every_entry_fd():
    """Every entry of d gamma/dK of a two-rule model against a central difference (step
    1e-5 |K_ab|): relative 1e-4 in norm (measured 2e-6)."""
    model, K = _small_model()
    ga = GammaAnalysis(model)
    g = ga.solve(K)["z"].grad
    fd = np.zeros_like(K)
    for idx in np.ndindex(K.shape):
        E = np.zeros_like(K)
        E[idx] = 1e-5 * abs(K[idx])
        fd[idx] = (ga.solve(K + E)["z"].gamma - ga.solve(K - E)["z"].gamma) / (2 * E[idx])
    assert np.linalg.norm(g - fd) / np.linalg.norm(fd) < 1e-4


def test_gamma_gradient_example1_directional_fd(ms_placement):
    """Example 1 (pole-placement gains, lambda = -10), channels z and effort: along the
    gradient and a random direction (steps 1e-4 ||K||), relative 1e-3 (measured 1e-6 to 9e-6).
    The random direction's derivative is small (-0.023 against 3.19 along the gradient): at
    steps 1e-5 ||K|| the solves' gamma noise (about 1e-9) over 2h gave relative 1.5e-3
    (numpy 2.4.6, scipy 1.17.1, clarabel 0.11.1), at 1e-4 ||K|| 9e-6."""
    model = MassSpring().ts_model()
    K = np.asarray(ms_placement["K"])
    ga = GammaAnalysis(model, ("z",))
    g = ga.solve(K)["z"].grad
    rng = np.random.default_rng(0)
    for D in (g, rng.normal(size=K.shape) * np.abs(K)):
        D = D / np.linalg.norm(D) * np.linalg.norm(K)
        fd = _directional_fd(lambda k: ga.solve(k)["z"].gamma, K, D, 1e-4)
        assert abs(fd - np.sum(g * D)) <= 1e-3 * abs(fd), (fd, np.sum(g * D))


@pytest.mark.slow
def test_gamma_gradient_example2_directional_fd(hc_placement):
    """Example 2 (pole-placement gains, lambda = -10), both channels, along each gradient
    and a random direction: relative 1e-3 (~13 s per solve of both channels; ~2 min)."""
    model = HalfCar().ts_model()
    K = np.asarray(hc_placement["K"])
    ga = GammaAnalysis(model)
    out = ga.solve(K)
    rng = np.random.default_rng(1)
    R = rng.normal(size=K.shape) * np.abs(K)
    for c, v in out.items():
        assert v.kkt_ok, (c, v.kkt)
        for D in (v.grad, R):
            D = D / np.linalg.norm(D) * np.linalg.norm(K)
            fd = _directional_fd(lambda k, c=c: ga.solve(k)[c].gamma, K, D, 1e-6)
            assert abs(fd - np.sum(v.grad * D)) <= 1e-3 * abs(fd), (c, fd, np.sum(v.grad * D))


def test_gamma_gradient_against_diffcp():
    """cvxpy's derivative (requires_grad: diffcp on SCS, an implicit differentiation of the
    conic KKT system, not the envelope formula) on a two-rule model: relative 1e-4
    (measured 2e-6; on the pendulum, 7e-4, SCS's accuracy there)."""
    pytest.importorskip("diffcp")
    model, K = _small_model()
    ga = GammaAnalysis(model)
    ours = ga.solve(K)["z"]
    d = ga._chan["z"]
    prob = d["problem"]
    prob.solve(solver=cp.SCS, requires_grad=True, eps_abs=1e-10, eps_rel=1e-10, max_iters=200_000)
    assert prob.value == pytest.approx(ours.gamma, rel=1e-5)
    for v in prob.variables():
        v.gradient = np.zeros(v.shape)
    d["g"].gradient = 1.0
    prob.backward()
    ref = np.stack([p.gradient for p in ga.K]) * ga.scaling.t[None, None, :] / ga.scaling.tu[None, :, None]
    assert np.linalg.norm(ours.grad - ref) / np.linalg.norm(ref) < 1e-4
    # and both against finite differences of the value
    D = ref / np.linalg.norm(ref) * np.linalg.norm(K)
    fd = _directional_fd(lambda k: ga.solve(k)["z"].gamma, K, D, 1e-5)
    assert np.sum(ours.grad * D) == pytest.approx(fd, rel=1e-4)


def test_gamma_gradient_relaxed_form_fd():
    """Tanaka's relaxation (Phi_ij + Phi_ji: K_i and K_j in one block): gradient vs central
    differences of every entry."""
    model, K = _small_model()
    ga = GammaAnalysis(model, relaxation=Tanaka())
    g = ga.solve(K)["z"].grad
    for idx in np.ndindex(K.shape):
        # step 1e-4: with the conditions normalized ((Phi_ij + Phi_ji)/2 <= -eps I) one
        # one-sided difference at 1e-5 is off by 2e-3 (solver noise; at 1e-4 and 1e-6 both
        # sides agree with the dual gradient to 1e-4)
        E = np.zeros_like(K)
        E[idx] = 1e-4
        fd = (ga.solve(K + E)["z"].gamma - ga.solve(K - E)["z"].gamma) / 2e-4
        assert g[idx] == pytest.approx(fd, rel=1e-4, abs=1e-6 * np.abs(g).max())


def test_jax_wrapper_grad_jit_vmap():
    """jax.grad / jit / vmap through the custom VJP equal the NumPy dual gradients (two
    channels, weighted, plus a JAX term)."""
    model, K = _small_model()
    model = {**model, "channels": {"x1": ((0,), (0,)), "u": ((1,), (0,))}}
    f = certified_gamma_fn(model)
    assert f.channels == ("x1", "u")
    ref = f.analysis.solve(K)
    w = jnp.array([1.0, 10.0])

    def loss(k):
        return jnp.sum(w * f(k)) + 0.5 * jnp.sum(k ** 2)

    v, g = jax.jit(jax.value_and_grad(loss))(jnp.asarray(K))
    want = ref["x1"].grad + 10.0 * ref["u"].grad + K
    np.testing.assert_allclose(np.asarray(g), want, rtol=1e-7, atol=1e-12 * np.abs(want).max())
    assert float(v) == pytest.approx(ref["x1"].gamma + 10 * ref["u"].gamma + 0.5 * np.sum(K ** 2))
    Ks = jnp.stack([K, 1.01 * K])
    gs = jax.vmap(jax.grad(lambda k: f(k)[0]))(Ks)
    np.testing.assert_allclose(np.asarray(gs[1]), f.analysis.solve(1.01 * K)["x1"].grad, rtol=1e-7)
    with pytest.raises(ValueError, match="K: expected shape"):
        f(jnp.zeros((1, 1, 2)))


def test_gradient_bad_input():
    model, K = _small_model()
    with pytest.raises(ValueError, match="channels"):
        GammaAnalysis(model, ("nope",))
    with pytest.raises(ValueError, match="solver"):
        GammaAnalysis(model, solver="mosek")
    with pytest.raises(ValueError, match="solver: the sensitivities read duals from one backend"):
        GammaAnalysis(model, solver=Auto())  # a strategy, not one backend: its duals are not one solve's

    with pytest.raises(ValueError, match="eps"):
        GammaAnalysis(model, eps=-1.0)
    ga = GammaAnalysis(model)
    with pytest.raises(ValueError, match="K: expected shape"):
        ga.solve(K[:1, :, :1])
    with pytest.raises(ValueError, match="K: contains NaN"):
        ga.solve(np.full_like(K, np.nan))


# --- item 4: d gamma*/d lambda, d gamma*/d bound ----------------------------------------------
def test_design_sensitivity_small_model_fd():
    """Two-rule model, x1 objective, input channel bounded by 0.5 (active), lambda = -3:
    d gamma*/d lambda and d gamma*/d b against central differences (steps 1e-4 |lambda|,
    1e-4 b): relative 1e-3 (measured 3e-7 and 9e-6)."""
    model, _ = _small_model()
    model = {**model, "channels": {"x1": ((0,), (0,)), "u": ((1,), (0,))}}
    lam, b = -3.0, 0.5
    spec = lambda b_: Specification(objective="x1", bounds={"u": b_})  # noqa: E731
    dp, dual = DesignProblem(model, spec(b)), DualSolve()

    def value(lam_, b_):
        return design_sensitivity(model, lam_, spec(b_), problem=dp, dual=dual).value

    s = design_sensitivity(model, lam, spec(b), problem=dp, dual=dual)
    assert s.kkt["complementarity"] < 1e-6 and s.kkt["dual_margin"] > -1e-8
    assert s.d_bound["u"] < -1.0 * s.value  # active: loosening the bound pays
    h = 1e-4 * abs(lam)
    assert s.d_lam == pytest.approx((value(lam + h, b) - value(lam - h, b)) / (2 * h), rel=1e-3)
    hb = 1e-4 * b
    assert s.d_bound["u"] == pytest.approx((value(lam, b + hb) - value(lam, b - hb)) / (2 * hb), rel=1e-3)


def test_design_sensitivity_pendulum_lambda_fd_and_inactive_bound():
    """Pendulum, angle objective, effort <= 1 (a bound the optimum does not need):
    d gamma*/d lambda against a central difference (measured 1e-8 relative at a step of
    1e-4 |lambda|); the bound's dual and its central difference are both zero."""
    model = InvertedPendulum().ts_model()
    lam = -4.0
    spec = lambda b_: Specification(objective="angle", bounds={"effort": b_})  # noqa: E731
    dp, dual = DesignProblem(model, spec(1.0)), DualSolve()

    def value(lam_, b_):
        return design_sensitivity(model, lam_, spec(b_), problem=dp, dual=dual).value

    s = design_sensitivity(model, lam, spec(1.0), problem=dp, dual=dual)
    h = 1e-4 * abs(lam)
    assert s.d_lam == pytest.approx((value(lam + h, 1.0) - value(lam - h, 1.0)) / (2 * h), rel=1e-3)
    assert abs(s.d_bound["effort"]) < 1e-6 * s.value
    assert abs(value(lam, 1.01) - value(lam, 0.99)) / 0.02 < 1e-5 * s.value


def test_lambda_slope_is_the_same_in_the_basis_form(monkeypatch):
    """h2.py writes lam in by a null-space basis (Parameters M_j, N_j) in SDPs of at least
    AUTO_IPM_MIN_CONIC_DIM, by one lam Parameter and an equality constraint below it. Forced
    into the basis form, the small model's d gamma*/d lambda (the envelope derivative along
    the projected basis path) equals the equality form's and a central difference of the
    optimal values, and the optimal value is the same."""
    from tsfm_jax.synthesis import solver as solver_mod

    model, _ = _small_model()
    model = {**model, "channels": {"x1": ((0,), (0,)), "u": ((1,), (0,))}}
    lam, spec = -3.0, Specification(objective="x1", bounds={"u": 0.5})
    eq = design_sensitivity(model, lam, spec)
    monkeypatch.setattr(solver_mod, "AUTO_IPM_MIN_CONIC_DIM", 0)
    dp, dual = DesignProblem(model, spec), DualSolve()
    assert dp.M and dp.lam_parameter is None  # the basis form
    assert eq.d_lam != 0.0

    def value(lam_):
        return design_sensitivity(model, lam_, spec, problem=dp, dual=dual).value

    s = design_sensitivity(model, lam, spec, problem=dp, dual=dual)
    assert s.value == pytest.approx(eq.value, rel=1e-6)
    assert s.d_lam == pytest.approx(eq.d_lam, rel=1e-4)
    h = 1e-4 * abs(lam)
    assert s.d_lam == pytest.approx((value(lam + h) - value(lam - h)) / (2 * h), rel=1e-3)


def test_unstructured_design_has_no_lambda_slope():
    """Without the eigenstructure, lambda does not enter the SDP: slope 0, and the optimum
    is never worse than the structured one."""
    model, _ = _small_model()
    s = design_sensitivity(model, -3.0, Specification(objective="z"))
    u = design_sensitivity(model, -3.0, Specification(objective="z", structured=False, form="common"))
    assert u.d_lam == 0.0 and u.value <= s.value * (1 + 1e-6) and s.d_lam != 0.0


@pytest.mark.slow
def test_design_sensitivity_example1_fd():
    """Example 1, z objective, effort <= 1 (active), lambda = -10: measured relative errors
    of the dual slopes against central differences: lambda 2e-6, bound 3e-8 (~30 s)."""
    model = MassSpring().ts_model()
    lam, b = -10.0, {"effort": 1.0}
    spec = lambda b_: Specification(objective="z", bounds=b_)  # noqa: E731
    dp = DesignProblem(model, spec(b))
    dual = DualSolve()

    def value(lam_, b_):
        return design_sensitivity(model, lam_, spec(b_), problem=dp, dual=dual).value

    s = design_sensitivity(model, lam, spec(b), problem=dp, dual=dual)
    h = 1e-4 * abs(lam)
    assert s.d_lam == pytest.approx((value(lam + h, b) - value(lam - h, b)) / (2 * h), rel=1e-4)
    fd_b = (value(lam, {"effort": 1 + 1e-4}) - value(lam, {"effort": 1 - 1e-4})) / 2e-4
    assert s.d_bound["effort"] == pytest.approx(fd_b, rel=1e-4)


def test_sensitivity_bad_input():
    model = InvertedPendulum().ts_model()
    angle = Specification(objective="angle")
    with pytest.raises(ValueError, match="objective: the model has several channels"):
        design_sensitivity(model, -4.0)  # a TSModel: two channels, none named
    with pytest.raises(ValueError, match="objective: the sensitivities are those of the objective"):
        design_sensitivity(model, -4.0, Specification(objective=(), bounds={"angle": 1.0, "effort": 1.0}))
    with pytest.raises(ValueError, match="lam"):
        design_sensitivity(model, 1.0, angle)
    with pytest.raises(ValueError, match="solver"):
        design_sensitivity(model, -4.0, angle, solver="nope")
    with pytest.raises(ValueError, match="spec: the sensitivities are those of the H2 design SDP"):
        design_sensitivity(model, -4.0, Specification(objective="angle", bounds={"effort": 1.0}, peak=("effort",)))
    dp = DesignProblem(model, Specification(objective="angle", bounds={"effort": 1.0}))
    with pytest.raises(ValueError, match="problem"):
        design_sensitivity(model, -4.0, angle, problem=dp)
    with pytest.raises(ValueError, match="lams"):
        sensitivity_sweep(model, [], angle)


# --- plot.lambda_tradeoff's slopes ----------------------------------------------------------
def _fake_design(lam, gamma, objective):
    """A `Design` (the plot tells designs from failed entries by type) holding only what
    lambda_tradeoff reads: lam, gamma, verified, K and spec.objective."""
    fake = type("FakeDesign", (Design,), {"__init__": lambda self: None, "lam": lam, "K": np.zeros((1, 1, 1)),
                                          "gamma": gamma, "verified": True,
                                          "spec": types.SimpleNamespace(objective=objective)})
    return fake()


def _sens(lam, value, slope, objective=("z",)):
    return DesignSensitivity(lam=lam, objective=objective, value=value, gamma={}, bounds={}, d_lam=slope,
                             d_bound={}, kkt={}, status="optimal", iterations=1, solve_seconds=0.0)


def test_lambda_tradeoff_draws_tangents_of_the_given_slopes():
    ds = [_fake_design(-10.0, {"z": 7.0, "effort": 1.0}, ("z",)), _fake_design(-5.0, {"z": 3.0, "effort": 1.0}, ("z",))]
    sl = [_sens(-10.0, 7.0, -0.9), _sens(-5.0, 3.0, -0.5)]
    fig = plot.lambda_tradeoff(ds, slopes=sl)
    (ax,) = fig.axes
    seg = [ln for ln in ax.lines if ln.get_label() in ("d gamma*/d lambda (design SDP duals)", "_slope")]
    assert len(seg) == 2
    for ln, s in zip(seg, sl, strict=True):
        x, y = np.asarray(ln.get_xdata()), np.asarray(ln.get_ydata())
        assert (y[1] - y[0]) / (x[1] - x[0]) == pytest.approx(s.d_lam)
        assert np.interp(s.lam, x, y) == pytest.approx(s.value)
        assert x[0] < s.lam < x[1] and x[1] - x[0] == pytest.approx(0.6 * 5.0)  # 0.3 x the spacing each side
    # a mapping {lam: slope} anchors at the designs' gamma* there; several objective channels
    # get their sum drawn
    ds2 = [_fake_design(-10.0, {"ride": 2.0, "constraint": 1.0}, ("ride", "constraint")),
           _fake_design(-5.0, {"ride": 1.0, "constraint": 0.5}, ("ride", "constraint"))]
    fig = plot.lambda_tradeoff(ds2, slopes={-5.0: 0.2})
    (ax,) = fig.axes
    (seg,) = [ln for ln in ax.lines if ln.get_label() == "d gamma*/d lambda (design SDP duals)"]
    assert np.interp(-5.0, seg.get_xdata(), seg.get_ydata()) == pytest.approx(1.5)
    assert any("objective sum" in ln.get_label() for ln in ax.lines)
    with pytest.raises(ValueError, match="slopes"):
        plot.lambda_tradeoff(ds2, slopes={-7.0: 0.2})
    # a steep slope is cut where the tangent reaches gamma*/5 (kept on the log axis)
    fig = plot.lambda_tradeoff(ds, slopes=[_sens(-5.0, 3.0, 10.0)])
    (seg,) = [ln for ln in fig.axes[0].lines if ln.get_label() == "d gamma*/d lambda (design SDP duals)"]
    assert min(seg.get_ydata()) == pytest.approx(0.6)


def test_dual_solver_takes_backend_objects_only():
    """None means the tight IPM; an object is taken as given; a name or a strategy is refused."""
    from tsfm_jax.synthesis._duals import DUAL_IPM, dual_solver

    assert dual_solver(None) is DUAL_IPM and DUAL_IPM.tol == 1e-10
    assert dual_solver(DUAL_CLARABEL) is DUAL_CLARABEL
    assert dual_solver(Clarabel(max_iter=7)).max_iter == 7  # an object is taken as given
    for bad in ("ipm", "clarabel", Auto()):
        with pytest.raises(ValueError, match="solver: the sensitivities read duals from one backend"):
            dual_solver(bad)
