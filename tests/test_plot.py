"""tsfm_jax.plot: every function draws from a small result, and the artists carry the
numbers they should (checked against independent computations: NumPy percentiles, SciPy
Lyapunov solves, eigenvalues), not only "no error"."""

import dataclasses
import types

import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest
import scipy.linalg

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PolyCollection, QuadMesh  # noqa: E402

from tsfm_jax import plot  # noqa: E402
from tsfm_jax.core import STATUS_NAMES, SimResult, status_from_code  # noqa: E402

DIVERGED = STATUS_NAMES.index("diverged")
from tsfm_jax.plants import HalfCar, MassSpring  # noqa: E402
from tsfm_jax.sim import SweepArrays  # noqa: E402
from tsfm_jax.synthesis import FailedDesign, design_sweep  # noqa: E402


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def fake_result(B=None, T=50, n=8, m=2, q=8, r=8, seed=0, sigma=True):
    """A SimResult with random, known contents (no simulation needed)."""
    rng = np.random.default_rng(seed)
    lead = () if B is None else (B,)
    t = np.linspace(0.0, 1.0, T)
    t = t if B is None else np.broadcast_to(t, (B, T)).copy()
    f = lambda *s: jnp.asarray(rng.normal(size=lead + s))  # noqa: E731
    return SimResult(t=jnp.asarray(t), x=f(T, n), u=f(T, m), sigma=f(T, m) if sigma else jnp.zeros(lead + (T, m)),
                     z=f(T, q), x_d=jnp.zeros(lead + (T, n)), h=jnp.full(lead + (T, r), 1.0 / r),
                     in_region=jnp.ones(lead + (T,), bool), status=status_from_code(jnp.zeros(lead, int)),
                     left_region=jnp.zeros(lead, bool), n_steps=jnp.zeros(lead, int))


@pytest.fixture(scope="module")
def ms_designs():
    p = MassSpring()
    return p, design_sweep(p, [-5.0, -10.0], p.design_spec())


# --- time histories ---------------------------------------------------------------------------
def test_trajectory_panels_lines_units_and_limits():
    res = fake_result()
    fig = plot.trajectory(res, HalfCar(), x=[0], z=[2, 0], u=True, sigma=True)
    axes = fig.axes
    assert len(axes) == 1 + 2 + 2 + 2  # x1, two outputs, uf ur, sigma_1 sigma_2
    labels = [a.get_ylabel() for a in axes]
    assert labels[0] == "x1 front stroke [m]" and labels[1] == "front stroke / 0.1 m"
    assert labels[2] == "heave acc. [m/s²]" and labels[3] == "uf [N]" and labels[5] == "sigma_1"
    assert axes[-1].get_xlabel() == "t [s]"
    data = axes[1].lines[0]
    np.testing.assert_array_equal(data.get_ydata(), np.asarray(res.z)[:, 2])
    np.testing.assert_array_equal(data.get_xdata(), np.asarray(res.t))
    # the stroke ratio has a +-1 limit, heave acceleration none; the stroke itself +-0.1 m, u +-2000 N
    hl = lambda ax: sorted(float(line.get_ydata()[0]) for line in ax.lines[1:])  # noqa: E731
    assert hl(axes[1]) == [-1.0, 1.0] and hl(axes[2]) == []
    assert hl(axes[0]) == [-0.1, 0.1] and hl(axes[3]) == [-2000.0, 2000.0]
    assert "limit" in [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert axes[1].get_legend() is None  # same entries as the top panel: one legend only
    assert axes[2].get_legend() is None  # nothing to name


def test_trajectory_compares_runs_and_draws_desired_state():
    a, b = fake_result(n=4, m=1, q=3, r=4, seed=1), fake_result(n=4, m=1, q=3, r=4, seed=2)
    import equinox as eqx

    a = eqx.tree_at(lambda s: s.x_d, a, a.x + 1.0)
    fig = plot.trajectory({"ours": a, "passive (u = 0)": b}, MassSpring(), x=[0], u=False, sigma=False)
    (ax,) = fig.axes
    names = [line.get_label() for line in ax.lines]
    assert names == ["ours", "passive (u = 0)", "desired"]
    np.testing.assert_array_equal(ax.lines[1].get_ydata(), np.asarray(b.x)[:, 0])
    np.testing.assert_array_equal(ax.lines[2].get_ydata(), np.asarray(a.x)[:, 0] + 1.0)
    assert ax.get_ylabel() == "X1 = x1 - x2 [m]"


def test_trajectory_rejects_a_batch_and_bad_indices():
    with pytest.raises(ValueError, match="batch"):
        plot.trajectory(fake_result(B=3))
    with pytest.raises(ValueError, match="z: index 9"):
        plot.trajectory(fake_result(), z=[9])


def test_batch_median_band_worst_and_excluded_cases():
    B = 9
    res = fake_result(B=B, seed=3)
    z = np.asarray(res.z).copy()
    z[4, :, 0] *= 10.0  # case 4 has the largest peak
    z[7, 20:, 0] = np.nan  # case 7 diverged
    import equinox as eqx

    st = np.zeros(B, int)
    st[7] = DIVERGED
    res = eqx.tree_at(lambda s: (s.z, s.status), res, (jnp.asarray(z), status_from_code(st)))
    fig = plot.batch(res, HalfCar(), signals=[("z", 0)], band=(10, 90))
    (ax,) = fig.axes
    ok = st == 0
    med, worst = ax.lines[0], ax.lines[1]
    np.testing.assert_allclose(med.get_ydata(), np.median(z[ok, :, 0], axis=0))
    np.testing.assert_array_equal(worst.get_ydata(), z[4, :, 0])
    assert "8 ok cases" in med.get_label() and "1 not ok" in med.get_label()
    assert "#4" in worst.get_label()
    (band,) = [c for c in ax.collections if isinstance(c, PolyCollection)]
    verts = band.get_paths()[0].vertices
    lo, hi = np.percentile(z[ok, :, 0], 10, axis=0), np.percentile(z[ok, :, 0], 90, axis=0)
    assert np.isclose(verts[:, 1].max(), hi.max()) and np.isclose(verts[:, 1].min(), lo.min())
    assert ax.get_ylabel() == "heave acc. [m/s²]"


def test_batch_input_checks():
    with pytest.raises(ValueError, match="batched"):
        plot.batch(fake_result())
    with pytest.raises(ValueError, match="band"):
        plot.batch(fake_result(B=2), band=(90, 10))
    with pytest.raises(ValueError, match="kind"):
        plot.batch(fake_result(B=2), signals=[("y", 0)])


# --- sweeps -----------------------------------------------------------------------------------
def test_sweep_heatmap_on_a_grid_is_the_per_cell_value():
    ms, muf = np.linspace(621, 759, 4), np.linspace(39.6, 40.4, 3)
    MS, MUF = np.meshgrid(ms, muf)
    v = (MS / 700 + MUF).ravel()
    st = np.zeros(v.size, int)
    st[5] = DIVERGED
    fig = plot.sweep_heatmap(SweepArrays(metrics={"rms_heave": v}, status=st), {"ms": MS.ravel(), "muf": MUF.ravel()},
                             metric="rms_heave", x="ms", y="muf", cbar="RMS heave [m/s²]")
    mesh = [c for c in fig.axes[0].collections if isinstance(c, QuadMesh)][0]
    arr = np.ma.filled(mesh.get_array(), np.nan).reshape(3, 4)
    want = (MS / 700 + MUF).copy()
    want.ravel()[5] = np.nan  # a failed case leaves its cell blank
    np.testing.assert_allclose(arr, want)
    assert fig.axes[0].get_xlabel() == "ms" and fig.axes[-1].get_ylabel() == "RMS heave [m/s²]"


def test_sweep_heatmap_bins_scattered_cases_with_the_max():
    rng = np.random.default_rng(0)
    px, py, v = rng.uniform(0, 1, 300), rng.uniform(0, 1, 300), rng.normal(size=300)
    s = SweepArrays(metrics={"m": v}, status=np.zeros(300, int))
    fig = plot.sweep_heatmap({"a": s, "b": s}, {"x": px, "y": py}, metric="m", x="x", y="y", bins=3)
    assert [a.get_title() for a in fig.axes[:2]] == ["a", "b"]
    arr = np.ma.filled([c for c in fig.axes[0].collections if isinstance(c, QuadMesh)][0].get_array(), np.nan)
    ix, iy = np.minimum((px * 3).astype(int), 2), np.minimum((py * 3).astype(int), 2)
    want = np.array([[v[(iy == a) & (ix == c)].max() for c in range(3)] for a in range(3)])
    np.testing.assert_allclose(arr.reshape(3, 3), want)
    with pytest.raises(ValueError, match="metric"):
        plot.sweep_heatmap(s, {"x": px, "y": py}, metric="nope", x="x", y="y")
    with pytest.raises(ValueError, match="summaries: expected a sweep result"):  # a dict is not a sweep result
        plot.sweep_heatmap({"metrics": {"m": v}}, {"x": px, "y": py}, metric="m", x="x", y="y")


def test_heatmap_shape_check_and_nominal_mark():
    fig = plot.heatmap([1, 2, 3], [1, 2], {"a": np.ones((2, 3))}, xlabel="ms [kg]", ylabel="muf [kg]",
                       cbar="c", mark=(2.0, 1.5))
    assert fig.axes[0].lines[0].get_xdata()[0] == 2.0
    with pytest.raises(ValueError, match="shape"):
        plot.heatmap([1, 2, 3], [1, 2], {"a": np.ones((3, 2))}, xlabel="", ylabel="", cbar="")


def test_lambda_tradeoff_marks_verified_unverified_and_failed(ms_designs):
    _, ds = ms_designs
    d5, d10 = ds
    unver = dataclasses.replace(d5, certificate=dataclasses.replace(d5.certificate, note="not verified on purpose"))
    assert not unver.verified and unver.gamma == d5.gamma
    failed = FailedDesign(lam=-3.0, error="infeasible", status="infeasible")
    fig = plot.lambda_tradeoff([d10, unver, failed], {"ISE": [2.0, 1.0]}, metric_label="ISE [m² s]")
    ax, ax2 = fig.axes
    assert ax.get_yscale() == "log"
    g = [line for line in ax.lines if line.get_label().startswith("gamma_z (")][0]
    np.testing.assert_array_equal(g.get_xdata(), [-10.0, -5.0])  # sorted by lambda
    np.testing.assert_allclose(g.get_ydata(), [d10.gamma["z"], d5.gamma["z"]])
    hollow = [line for line in ax.lines if line.get_label() == "gamma_z: not verified"][0]
    np.testing.assert_array_equal(hollow.get_xdata(), [-5.0])
    assert any(np.all(line.get_xdata() == -3.0) for line in ax.lines)  # the failed lambda
    np.testing.assert_array_equal(ax2.lines[0].get_ydata(), [2.0, 1.0])
    assert ax2.get_ylabel() == "ISE [m² s]"


# --- certificate and eigenvalues ------------------------------------------------------------------
def _true_h2sq(A, B, C):
    W = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.trace(C @ W @ C.T))


def test_certificate_bars_are_gamma_and_independent_true_norms(ms_designs):
    p, (_, d) = ms_designs
    model = p.ts_model()
    A, B1 = np.asarray(model.A), np.asarray(model.B1)
    fig = plot.certificate(d)
    (ax,) = fig.axes
    heights = np.array([b.get_height() for b in ax.patches]).reshape(3, -1)  # gamma, pair, blend x channel
    chans = list(d.gamma)
    np.testing.assert_allclose(heights[0], [d.gamma[c] for c in chans])
    # the bounded effort channel carries its specification bound (1) as a black tick
    (tick,) = [line for line in ax.lines if line.get_label() == "bound in the specification"]
    assert tick.get_ydata()[0] == 1.0
    for k, c in enumerate(chans):
        B2c, Cc, Dc = model.channel(c)
        worst = max(_true_h2sq(A[i] + B1[i] @ d.K[j], np.asarray(B2c[i]), np.asarray(Cc[i]) + np.asarray(Dc[i]) @ d.K[j])
                    for i in range(model.r) for j in range(model.r))
        assert heights[1, k] == pytest.approx(worst, rel=1e-6)
        assert heights[1, k] <= heights[0, k] * (1 + 1e-6)  # the certificate holds
    assert "verified" in ax.get_title() and ax.get_yscale() == "log"


def test_eigenvalues_show_lambda_in_every_rule(ms_designs):
    p, (d5, d10) = ms_designs
    model = p.ts_model()
    fig = plot.eigenvalues(d10, p)
    (ax,) = fig.axes
    rules = [line for line in ax.lines if line.get_label().startswith("rule")]
    assert len(rules) == model.r
    for j, line in enumerate(rules):
        ev = np.linalg.eigvals(np.asarray(model.A[j]) + np.asarray(model.B1[j]) @ d10.K[j])
        np.testing.assert_allclose(np.sort(line.get_xdata()), np.sort(ev.real), atol=1e-9)
        # Lemma 3: lambda is an eigenvalue (eigenvalues of a non-normal matrix are ill-conditioned,
        # so the singular value of A_cl - lambda I is the sharp test and the plotted point is close)
        acl = np.asarray(model.A[j]) + np.asarray(model.B1[j]) @ d10.K[j]
        sv = np.linalg.svd(acl + 10.0 * np.eye(model.n), compute_uv=False)
        assert sv[-1] <= 1e-7 * max(sv[0], 1.0)
        assert np.min(np.abs(line.get_xdata() - (-10.0))) < 1e-4 * 10.0
    # xlim hides the far-left eigenvalues (and says how many), never an unstable one
    unstable = types.SimpleNamespace(K=np.full_like(d10.K, 5.0), lam=-10.0)
    ev = np.concatenate([np.linalg.eigvals(np.asarray(model.A[j]) + np.asarray(model.B1[j]) @ unstable.K[j])
                         for j in range(model.r)])
    assert ev.real.max() > 0
    left = float(np.ceil(ev.real.min()) + 0.5)  # at least the leftmost one is hidden
    (ax,) = plot.eigenvalues(unstable, p, xlim=left).axes
    assert ax.get_xlim()[1] >= ev.real.max() and ax.get_xlim()[0] == left
    hidden = int(np.sum(ev.real < left))
    assert hidden >= 1 and f"({hidden} eigenvalue(s) left of {left:g} not shown)" in ax.get_xlabel()
    fig = plot.eigenvalues_vs_lambda([d5, d10], p)
    (ax,) = fig.axes
    pts = [line for line in ax.lines if line.get_marker() == "o"]
    for line, lam in zip(pts, (-5.0, -10.0), strict=True):
        assert np.all(line.get_xdata() == lam) and np.min(np.abs(line.get_ydata() - lam)) < 1e-4 * abs(lam)
        assert len(line.get_ydata()) == model.r * model.n


# --- learning curve -------------------------------------------------------------------------------
def test_learning_curve_history_rejections_and_heldout():
    hist = np.array([1.0, 0.8, np.nan, 0.6, 0.7])
    r = types.SimpleNamespace(history=hist, heldout={"before": {"cost": 1.1}, "after": {"cost": 0.5}})
    fig = plot.learning_curve(r)
    (ax,) = fig.axes
    by = {line.get_label(): line for line in ax.lines}
    np.testing.assert_array_equal(by["training objective"].get_ydata(), hist)
    np.testing.assert_array_equal(by["best so far"].get_ydata(), [1.0, 0.8, 0.8, 0.6, 0.6])
    np.testing.assert_array_equal(by["rejected step"].get_xdata(), [2])
    assert by["held-out cost before (1.1)"].get_ydata()[0] == 1.1
    assert by["held-out cost after (0.5)"].get_ydata()[0] == 0.5
    with pytest.raises(ValueError, match="empty"):
        plot.learning_curve(np.array([]))


def test_save_writes_a_png(tmp_path):
    name = plot.save(plot.time_panels([("y", {"a": ([0, 1], [0, 1])})]), tmp_path / "f.png")
    assert name == "f.png" and (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="limits"):
        plot.time_panels([("y", {})], limits=[1.0, 2.0])


# --- interactive explorer ------------------------------------------------------------------------
def test_explorer_reuses_cached_designs_and_draws_the_batch(ms_designs, monkeypatch):
    p, ds = ms_designs
    ex = plot.Explorer(p, designs=ds, cases=4, t1=1.0, n_save=21, signals=[("x", 0), ("u", 0)])
    fig = ex.update(-10.0)
    assert ex.solves == 0  # lambda = -10 came from the sweep: no solve
    assert len(fig.axes) == 2 and "lambda = -10" in fig.axes[0].get_title()
    d, res, _ = ex.simulate(-10.0)
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), np.median(np.asarray(res.x)[:, :, 0], axis=0))
    fig = ex.compare([-5.0, -10.0])
    assert [line.get_label().split(" (")[0] for line in fig.axes[0].lines] == ["lambda = -5", "lambda = -10"]
    ex.design(-7.0)
    assert ex.solves == 1 and ex.cache[-7.0].verified
    monkeypatch.setitem(__import__("sys").modules, "ipywidgets", None)
    assert ex.widget() is None  # no ipywidgets: the static fallback path


def test_explorer_widget_has_one_slider_per_parameter():
    ipywidgets = pytest.importorskip("ipywidgets")  # the [notebook] extra
    ex = plot.Explorer(HalfCar(), problem=object(), cases=2)
    ui = ex.widget(lam=-10.0)
    assert isinstance(ui, ipywidgets.VBox)
    sliders = [w for box in ui.children[:2] for w in box.children]
    assert [s.description for s in sliders] == ["lambda", "ms", "muf", "mur"]
    assert sliders[0].value == -10.0 and (sliders[1].min, sliders[1].max) == (621.0, 759.0)
    assert all(not s.continuous_update for s in sliders)
    status = ui.children[2]
    assert status.value.startswith("ValueError: problem")  # the error is shown, the UI stays usable


def test_explorer_lambda_slider_resolves_once_and_caches(ms_designs):
    pytest.importorskip("ipywidgets")
    p, ds = ms_designs
    ex = plot.Explorer(p, designs=ds, cases=3, t1=1.0, n_save=11)
    ui = ex.widget(lam=-10.0)
    lam_slider, status = ui.children[0].children[0], ui.children[2]
    assert ex.solves == 0 and "0 solve(s)" in status.value  # first draw from the cached design
    lam_slider.value = -8.0  # what a user's slider release does
    assert ex.solves == 1 and -8.0 in ex.cache and "1 solve(s)" in status.value
    lam_slider.value = -10.0
    lam_slider.value = -8.0
    assert ex.solves == 1  # both already cached


def test_explorer_load_sliders_and_bad_values():
    hc = HalfCar()
    ex = plot.Explorer(hc, problem=object(), cases=5, spread=0.1)
    assert sorted(ex.boxes) == ["ms", "muf", "mur"]
    batch, x0 = ex.batch_plant(ms=700.0)
    ms = np.asarray(batch.ms)
    assert x0 is None and ms.shape == (5,) and ms[0] == 700.0
    assert np.all(np.abs(ms - 700.0) <= 0.1 * (759 - 621) + 1e-9) and np.all((ms >= 621) & (ms <= 759))
    with pytest.raises(ValueError, match="ms: 900"):
        ex.values(ms=900.0)
    with pytest.raises(ValueError, match="no box"):
        ex.values(k=1.0)
    with pytest.raises(ValueError, match="cases"):
        plot.Explorer(hc, problem=object(), cases=0)
