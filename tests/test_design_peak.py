"""Energy-to-peak channels (forms (b) and (c)) and the peak input bound from a set of
initial states (synthesis/peak.py, docs/METHOD.md section 12), against independent numbers:
Gramians by a Kronecker solve in NumPy, worst-case inputs simulated by quadrature, and the
closed loop simulated from sampled initial states."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.core.lyapunov import ParameterDependent
from tsfm_jax.core.specification import Specification
from tsfm_jax.fuzzy import Channel, TSModel
from tsfm_jax.plants import InvertedPendulum, MassSpring
from tsfm_jax.synthesis import Clarabel, DesignProblem, design
from tsfm_jax.synthesis.certify import input_bound_check, membership_grid, peak_channel_check
from tsfm_jax.synthesis.peak import peak_gain, peak_rows

CLA = Clarabel()


def _gramian_kron(A, B):
    """W with A W + W A' + B B' = 0 by the Kronecker form (independent of SciPy's solver)."""
    n = A.shape[0]
    L = np.kron(np.eye(n), A) + np.kron(A, np.eye(n))
    W = np.linalg.solve(L, -(B @ B.T).reshape(-1, order="F")).reshape(n, n, order="F")
    return 0.5 * (W + W.T)


def _stable(rng, n):
    A = rng.normal(size=(n, n))
    return A - (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.3, 2.0)) * np.eye(n)


def _multi_rule(seed, r=2, n=3, m=1, p=2):
    """r random rules sharing B1 (so a common stabilizing design exists), two constrained
    outputs z = [c1 x; d u] in channel "pk" and a regulated output in channel "h2"."""
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n))
    A = np.stack([A0 + 0.3 * rng.normal(size=(n, n)) for _ in range(r)])
    B1 = np.stack([rng.normal(size=(n, m))] * r)
    B2 = np.stack([rng.normal(size=(n, p))] * r)
    C = np.stack([np.vstack([rng.normal(size=(1, n)), np.zeros((m, n)), rng.normal(size=(1, n))])] * r)
    D = np.stack([np.vstack([np.zeros((1, m)), 0.5 * np.eye(m), np.zeros((1, m))])] * r)
    chans = {"pk": ((0, 1), tuple(range(p))), "h2": ((2, 1), tuple(range(p)))}
    return {"A": A, "B1": B1, "B2": B2, "C": C, "D": D, "channels": chans}


# ---- the Gramian gain itself -----------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_peak_rows_match_kronecker_gramian_and_worst_input(seed):
    rng = np.random.default_rng(seed)
    n, p, q = 4, 2, 3
    A, B, C = _stable(rng, n), rng.normal(size=(n, p)), rng.normal(size=(q, n))
    W = _gramian_kron(A, B)
    want = np.sqrt(np.diag(C @ W @ C.T))
    np.testing.assert_allclose(peak_rows(A, B, C), want, rtol=1e-9)
    assert peak_gain(A, B, C) == pytest.approx(want.max(), rel=1e-9)
    # the worst input for row k at time T: w(t) = B' e^{A'(T - t)} c_k' / norm (unit energy),
    # giving z_k(T) -> the gain as T grows (quadrature of the convolution, NumPy only)
    k = int(np.argmax(want))
    T, N = 30.0 / min(1.0, float(-np.max(np.linalg.eigvals(A).real))), 4000
    # kern(t) = c_k e^{A (T - t)} B on the grid t_i = i T / N (powers of one expm, backwards)
    E, row, kern = scipy.linalg.expm(A * (T / N)), C[k].copy(), []
    for _ in range(N + 1):
        kern.append(row @ B)
        row = row @ E
    kern = np.array(kern[::-1])  # z_k(T) = int kern(t) w(t) dt
    wts = np.full(N + 1, T / N)
    wts[[0, -1]] *= 0.5
    w = kern / np.sqrt(np.sum(wts * np.sum(kern**2, axis=1)))
    z = float(np.sum(wts * np.sum(kern * w, axis=1)))
    assert z == pytest.approx(want[k], rel=1e-4)


def test_peak_gain_of_unstable_loop_is_inf():
    assert peak_gain(np.array([[0.1]]), np.ones((1, 1)), np.ones((1, 1))) == np.inf


# ---- form (b): common X ----------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_form_b_single_rule_is_tight_and_componentwise(seed):
    s = _multi_rule(seed, r=1)
    pdc = dict(form="common", structured=False, eps=1e-8, lmi_surfaces=False, blend_samples=0)
    d = design(s, -1.0, Specification(objective=(), bounds={"pk": 5.0}, peak=("pk",), **pdc), solver=CLA)
    # feasibility only (no objective): the bound is met; now minimize the peak gain alone
    assert d.verified, d.reasons and d.spec.objective == ()
    d = design(s, -1.0, Specification(objective="pk", peak=("pk",), **pdc), solver=CLA)
    assert d.verified, d.reasons
    ch = d.certificate.channels["pk"]
    assert ch.norm == "peak"
    Acl = s["A"][0] + s["B1"][0] @ d.K[0]
    Ccl = s["C"][0][[0, 1]] + s["D"][0][[0, 1]] @ d.K[0]
    W = _gramian_kron(Acl, s["B2"][0])
    rows = np.sqrt(np.diag(Ccl @ W @ Ccl.T))
    # certified bound >= true gain, and tight for one rule (X -> the Gramian at the optimum)
    assert rows.max() <= ch.gamma * (1 + 1e-6)
    assert ch.gamma <= rows.max() * (1 + 1e-3)
    assert ch.worst_pair == pytest.approx(rows.max(), rel=1e-8)
    # component-wise (largest row), not the Euclidean sqrt(trace): they differ here
    assert np.sqrt(np.sum(rows**2)) > ch.gamma * 1.01


@pytest.mark.parametrize("form", ["common", "dilated"])
def test_multi_rule_peak_and_h2_certified_against_gramians(form):
    s = _multi_rule(4, r=2)
    d = design(s, -1.0, Specification(objective="h2", bounds={"pk": 3.0}, peak=("pk",), form=form, structured=False,
                                      lmi_surfaces=False, peak_beta=1.0), solver=CLA)
    assert d.verified, d.reasons
    ch = d.certificate.channels["pk"]
    assert d.certificate.channels["h2"].norm == "h2sq"
    # every pair loop (i, j) and the blended grid: Gramian gain (Kronecker) <= certified gamma
    r = 2
    for i in range(r):
        for j in range(r):
            Acl = s["A"][i] + s["B1"][i] @ d.K[j]
            Ccl = s["C"][i][[0, 1]] + s["D"][i][[0, 1]] @ d.K[j]
            g = np.sqrt(np.max(np.diag(Ccl @ _gramian_kron(Acl, s["B2"][i]) @ Ccl.T)))
            assert g == pytest.approx(ch.pair[i, j], rel=1e-7)
            assert g <= ch.gamma * (1 + 1e-6)
    assert ch.worst_blend <= ch.gamma * (1 + 1e-6)
    assert ch.gamma <= 3.0 * (1 + 1e-6)


@pytest.mark.slow
def test_form_c_is_certified_on_the_pendulum_and_its_constants_matter():
    p = InvertedPendulum()
    prob = DesignProblem(p, Specification(objective="effort", form="dilated", structured=True, peak=("effort",)))
    g = {b: prob.solve(-4.0, solver=CLA, beta=b).gamma["effort"] for b in (0.5, 0.2)}
    assert g[0.2] < g[0.5]  # beta = 1/(1 + |lam|) = 0.2 is the default and the better one here
    # the tangent re-solves never do worse than the point they start from
    it = prob.solve(-4.0, solver=CLA, beta=0.2, tangent_steps=3)
    assert it.gamma["effort"] <= g[0.2] * (1 + 1e-6) and it.tangent_solves >= 2
    d = design(p, -4.0, Specification(objective="effort", peak=("effort",)), solver=CLA)
    assert d.verified, d.reasons
    ch = d.certificate.channels["effort"]
    assert d.spec.extra["peak_dilation"] == pytest.approx(2.0)  # |lam| / 2, the first tried
    assert ch.gamma < it.gamma["effort"]  # the dilation s = 2 beats eq. (33)'s s = 1 here
    assert ch.worst_pair <= ch.gamma and ch.worst_blend <= ch.gamma
    # the default design's K, analysed with a common X (form (b), fixed K): the certified
    # form (c) gamma is within 50 % of that common-Lyapunov bound here
    sys = p.ts_model().to_system()
    ana = design(sys, -4.0, Specification(objective="effort", peak=("effort",), form="common", structured=False,
                                          lmi_surfaces=False), solver=CLA)
    assert ana.gamma["effort"] <= ch.gamma <= 1.5 * _fixed_k_peak(sys, d.K, "effort")


def _fixed_k_peak(sys, K, c):
    """min over a common X of the energy-to-peak bound of fixed gains K (form (b) analysis,
    cvxpy directly, row by row)."""
    import cvxpy as cp

    B2, C, D = sys.channel(c)
    n = sys.n
    X, g = cp.Variable((n, n), symmetric=True), cp.Variable()
    cons = []
    for i in range(sys.r):
        for j in range(sys.r):
            A, Cc = sys.A[i] + sys.B1[i] @ K[j], C[i] + D[i] @ K[j]
            cons.append(cp.bmat([[A @ X + X @ A.T, B2[i]], [B2[i].T, -np.eye(B2.shape[2])]]) << 0)
            for k in range(Cc.shape[0]):
                ck = Cc[k:k + 1] @ X
                cons.append(cp.bmat([[X, ck.T], [ck, cp.reshape(g, (1, 1), order="F")]]) >> 0)
    cp.Problem(cp.Minimize(g), cons).solve(solver="CLARABEL")
    return float(np.sqrt(g.value))


def test_example1_effort_as_peak_channel():
    """Also the polish of eq. (49): the solver meets B1_perp (A_j - lam I) V_j = 0 only to its
    tolerance (Lemma 3 residual 1.1e-6 here before V_j was projected onto range(M_j))."""
    ms = MassSpring()
    d = design(ms, -10.0, Specification(objective="effort", peak=("effort",)), solver=CLA)
    assert d.verified, d.reasons
    sys0 = ms.ts_model().to_system()
    for j in range(sys0.r):
        s = np.linalg.svd(sys0.A[j] + sys0.B1[j] @ d.K[j] + 10.0 * np.eye(sys0.n), compute_uv=False)
        assert s[-1] <= 1e-12 * max(s[0], 1.0)
    ch = d.certificate.channels["effort"]
    assert ch.norm == "peak" and ch.gamma <= 1.0
    sys = ms.ts_model().to_system()
    B2c, Cc, Dc = sys.channel("effort")
    true = max(np.sqrt(np.max(np.diag((Cc[i] + Dc[i] @ d.K[j]) @ _gramian_kron(sys.A[i] + sys.B1[i] @ d.K[j], B2c[i])
                                      @ (Cc[i] + Dc[i] @ d.K[j]).T)))
               for i in range(sys.r) for j in range(sys.r))
    assert true == pytest.approx(ch.worst_pair, rel=1e-7)
    assert true <= ch.gamma


def test_peak_check_fails_and_names_the_channel():
    s = _multi_rule(4, r=2)
    d = design(s, -1.0, Specification(objective="pk", peak=("pk",), form="common", structured=False,
                                      lmi_surfaces=False), solver=CLA)
    from tsfm_jax.synthesis import as_system

    sys = as_system(s)
    grid = membership_grid(2, 4)
    X = d.X["pk"]
    ok = peak_channel_check(sys, d.K, "pk", X, d.gamma["pk"], grid)
    assert not ok.reasons
    # an X too small for the Lyapunov inequality, a claimed gamma below the true gain
    bad = peak_channel_check(sys, d.K, "pk", 0.1 * X, 0.5 * ok.worst_pair, grid, bound=0.5 * ok.worst_pair)
    text = " ".join(bad.reasons)
    assert "channel pk" in text and "Lyapunov" in text
    assert "pair loop" in text and "energy-to-peak gain" in text


# ---- the input bound -------------------------------------------------------------------------
def _simulate_pdc(p, K, x0, T=4.0, dt=2e-3):
    """The T-S closed loop x' = A(h) x + B1(h) K(h) x (w = 0, no matched term), memberships
    from the state; RK4 in JAX over all initial states. Returns max_t |u(t)| per case."""
    import jax
    import jax.numpy as jnp

    model = p.ts_model()
    A, B1, Kj = jnp.asarray(model.A), jnp.asarray(model.B1), jnp.asarray(K)

    def u_of(x):
        h = p.memberships(x)
        return jnp.einsum("r,rmn,n->m", h, Kj, x), h

    def f(x):
        u, h = u_of(x)
        return jnp.einsum("r,rnk,k->n", h, A, x) + jnp.einsum("r,rnm,m->n", h, B1, u)

    def step(x, _):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        xn = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return xn, jnp.abs(u_of(xn)[0])

    def run(x):
        _, us = jax.lax.scan(step, x, None, length=int(T / dt))
        return jnp.maximum(jnp.max(us, axis=0), jnp.abs(u_of(x)[0]))

    return np.asarray(jax.jit(jax.vmap(run))(jnp.asarray(x0)))


def test_pendulum_input_bound_holds_in_simulation():
    p = InvertedPendulum()
    iset = InitialSet.box([-0.3, -0.5], [0.3, 0.5])
    d = design(p, -4.0, Specification(objective=("angle",), bounds={"effort": 1.0}, input_bound=(120.0,),
                                      initial_set=iset), solver=CLA)
    assert d.verified, d.reasons
    ib = d.certificate.input_bound
    mu = ib.mu[0]
    assert mu <= 120.0 * (1 + 1e-6)
    # independent: K_j X K_j' and the vertices by hand
    X = ib.X
    assert mu == pytest.approx(max(float(np.sqrt(d.K[j] @ X @ d.K[j].T)[0, 0]) for j in range(4)), rel=1e-12)
    for v in iset.vertices:
        assert v @ np.linalg.solve(X, v) <= 1 + 1e-6
    x0 = iset.sample(np.random.default_rng(0), 256)
    peak = _simulate_pdc(p, d.K, x0)
    assert np.all(peak <= mu * (1 + 1e-6))
    assert peak.max() > 0.3 * mu  # the bound is not vacuous


def test_input_bound_check_names_the_vertex_and_input():
    p = InvertedPendulum()
    sys = p.ts_model().to_system()
    iset = InitialSet.box([-0.3, -0.5], [0.3, 0.5])
    d = design(p, -4.0, Specification(objective="angle", bounds={"effort": 1.0}, input_bound=200.0, initial_set=iset),
               solver=CLA)
    ib = d.certificate.input_bound
    assert not ib.reasons
    bad = input_bound_check(sys, d.K, 0.5 * ib.X, (0.5 * ib.mu[0],), iset)
    text = " ".join(bad.reasons)
    assert "vertex" in text and "x0' X^-1 x0" in text
    assert "input 0" in text and "u_max" in text
    # an ellipsoid set
    E = InitialSet.ellipsoid(np.diag([0.3**2, 0.5**2]))
    e_ok = input_bound_check(sys, d.K, 10 * ib.X, (1e9,), E)
    assert not e_ok.reasons
    assert input_bound_check(sys, d.K, 1e-3 * ib.X, (1e9,), E).reasons[0].startswith("input bound: the initial ellipsoid")


def test_infeasible_input_bound_reports_smallest_achievable():
    from tsfm_jax.synthesis import DesignError

    p = InvertedPendulum()
    iset = InitialSet.box([-0.3, -0.5], [0.3, 0.5])
    with pytest.raises(DesignError, match=r"smallest achievable .* \|u\|=\("):
        design(p, -4.0, Specification(objective="angle", bounds={"effort": 1.0}, input_bound=20.0, initial_set=iset,
                                      peak_dilation=2.0, peak_steps=1), solver=CLA)


# ---- specification, model file, bad input -----------------------------------------------------
def test_specification_and_design_file_round_trip(tmp_path):
    iset = InitialSet.box([-0.3, -0.5], [0.3, 0.5])
    spec = Specification(objective=("angle",), bounds={"effort": 1.0}, peak=("effort",), input_bound=(200.0,),
                         initial_set=iset)
    back = Specification.from_dict(spec.to_dict())
    assert back.peak == ("effort",) and back.input_bound == (200.0,)
    np.testing.assert_array_equal(back.initial_set.vertices, iset.vertices)
    # every field round-trips, the new ones and the None ("the model decides") of the defaults too
    full = Specification(objective=None, bounds={"effort": 1.0}, peak=None, peak_beta=0.25, peak_dilation=(2.0, 1.0),
                         peak_steps=1, blend_samples=5, lmi_surfaces=False, eps=1e-6, scaling=((1.0, 2.0), (4.0,)))
    assert Specification.from_dict(full.to_dict()) == full
    assert Specification.from_dict(Specification().to_dict()) == Specification()
    d = design(InvertedPendulum(), -4.0, spec, solver=CLA)
    d.to_json(tmp_path / "d.json")
    from tsfm_jax.synthesis import Design

    e = Design.from_json(tmp_path / "d.json")
    assert e.verified and e.certificate.channels["effort"].norm == "peak"
    assert e.certificate.input_bound.mu == d.certificate.input_bound.mu
    assert e.gamma == d.gamma and e.spec.to_dict() == d.spec.to_dict()
    assert e.spec.peak_steps == 3 and e.spec.peak_beta is None and e.spec.lmi_surfaces is True


def test_model_file_peak_marks_are_the_default(tmp_path):
    m = InvertedPendulum().ts_model()
    chans = (m.channels[0], Channel("effort", (1,), (0,), "u / u_max", peak=True))
    marked = TSModel(m.A, m.B1, m.B2, m.C, m.D, channels=chans)
    path = tmp_path / "m.json"
    marked.to_json(path)
    back = TSModel.from_json(path)
    assert [c.peak for c in back.channels] == [False, True]
    spec = Specification(objective="angle", bounds={"effort": 1.0}, lmi_surfaces=False)
    d = design(back, -4.0, spec, solver=CLA)
    assert d.spec.peak == ("effort",) and d.certificate.channels["effort"].norm == "peak"
    d2 = design(back, -4.0, dataclasses.replace(spec, peak=()), solver=CLA)
    assert d2.certificate.channels["effort"].norm == "h2sq"
    doc = marked.to_dict()
    doc["channels"][1]["peak"] = "yes"
    with pytest.raises(ValueError, match="peak must be true or false"):
        TSModel.from_dict(doc)


@pytest.mark.parametrize("kw, match", [
    ({"peak": ("nope",), "objective": None}, "peak: no channel named 'nope'"),  # objective: the model's
    ({"peak": ("angle",), "objective": (), "bounds": {"effort": 1.0}}, "neither an objective nor a bounded"),
    ({"bounds": {"effort": float("nan")}, "peak": ("effort",)}, "bounds: bound for 'effort' must be finite"),
    ({"bounds": {"effort": -1.0}, "peak": ("effort",)}, "bounds: bound for 'effort' must be finite"),
    ({"input_bound": 100.0}, "initial_set: required with input_bound"),
    ({"input_bound": 0.0, "initial_set": InitialSet.box([-1, -1], [1, 1])}, "input_bound: every u_max"),
    ({"initial_set": InitialSet.box([-1, -1], [1, 1])}, "initial_set: given without input_bound"),
    ({"input_bound": 1.0, "initial_set": InitialSet.box([-1], [1])}, "the model has n=2"),
    ({"peak": ("effort",), "lyapunov": ParameterDependent()}, "lyapunov: ParameterDependent.. covers H2"),
])
def test_bad_peak_input_is_refused_before_any_solve(kw, match, monkeypatch):
    monkeypatch.setattr(DesignProblem, "_build", lambda self, *a: pytest.fail("built an SDP"))
    kw = {"objective": ("angle",), "bounds": {"effort": 1.0}, **kw}
    with pytest.raises(ValueError, match=match):
        design(InvertedPendulum(), -4.0, Specification(**kw))


@pytest.mark.parametrize("make, match", [
    (lambda: InitialSet.box([0.1, -1], [0.3, 1]), "does not contain the equilibrium"),
    (lambda: InitialSet.points([[1.0, 0.0], [2.0, 1.0], [1.0, 2.0]]), "does not contain the equilibrium"),
    (lambda: InitialSet.box([-1, np.nan], [1, 1]), "NaN or Inf"),
    (lambda: InitialSet.ellipsoid([[1.0, 0.0], [0.0, -1.0]]), "positive definite"),
    (lambda: InitialSet.from_dict({"box": {"lo": [1.0], "hi": [2.0]}}), "^initial_set: the box does not contain"),
    (lambda: InitialSet.from_dict({"cube": 1}), "expected one of the keys"),
])
def test_bad_initial_sets(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_initial_set_contains_origin_on_the_boundary_and_samples_inside():
    tri = InitialSet.points([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # 0 a vertex: contained
    pts = tri.sample(np.random.default_rng(1), 50)
    assert pts.shape == (50, 2) and np.all(pts >= -1e-12) and np.all(pts.sum(1) <= 1 + 1e-12)
    E = np.array([[2.0, 0.5], [0.5, 1.0]])
    e = InitialSet.ellipsoid(E).sample(np.random.default_rng(2), 200)
    vals = np.einsum("kn,nk->k", e, np.linalg.solve(E, e.T))
    assert np.all(vals <= 1 + 1e-12) and vals.max() > 0.98


@pytest.mark.parametrize("argv, match", [
    (["--peak", "effort=nan"], "--peak: the bound of 'effort' must be finite and > 0, got nan"),
    (["--peak", "effort=0"], "--peak: the bound of 'effort' must be finite and > 0"),
    (["--peak", "stroke=1"], "--peak: no channel named 'stroke'"),
    (["--peak", "effort=1", "--bound", "effort=1"], "also given to --bound"),
    (["--input-bound", "200"], "--input-bound: needs an initial set"),
    (["--input-bound", "200", "--initial-box=0.1:0.3,-1:1"], "--initial-box: the box does not contain the equilibrium"),
    (["--input-bound", "200,1", "--initial-box=-0.1:0.3,-1:1"], "--input-bound: expected 1 values"),
    (["--initial-box=-0.1:0.3,-1:1", "--no-region"], "only used with --input-bound"),
])
def test_cli_bad_peak_input_one_line(argv, match, capsys, tmp_path):
    from tsfm_jax.cli import main

    assert main(["design", "inverted-pendulum", *argv, "--out", str(tmp_path / "d.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not (tmp_path / "d.json").exists()


def test_certify_gains_keeps_peak_channels_peak():
    from tsfm_jax.synthesis import certify_gains

    p = InvertedPendulum()
    sys = p.ts_model().to_system()
    d = design(sys, -4.0, Specification(objective="angle", bounds={"effort": 1.0}, peak=("effort",), form="common",
                                        structured=False, lmi_surfaces=False), solver=CLA)
    cert = certify_gains(sys, d.K, ("angle", "effort"), bounds={"effort": 1.0}, peak=("effort",), solver=CLA)
    assert cert.verified, cert.reasons
    ch = cert.channels["effort"]
    assert ch.norm == "peak" and cert.channels["angle"].norm == "h2sq"
    assert ch.gamma == pytest.approx(_fixed_k_peak(sys, d.K, "effort"), rel=5e-3)  # the eps margin of the decay
    assert ch.worst_pair <= ch.gamma <= d.gamma["effort"] * (1 + 1e-4)
    with pytest.raises(ValueError, match="peak: channel"):
        certify_gains(sys, d.K, ("angle",), peak=("effort",), solver=CLA)
