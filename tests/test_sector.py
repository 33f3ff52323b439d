"""fuzzy.sector_model: bounds, vertex rules, product memberships, exactness figures, bad input."""

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.fuzzy import Premise, SectorSpec, default_rules, sector_model
from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring

REF = np.load(__import__("pathlib").Path(__file__).parent / "data" / "handwritten_models.npz")


def _mats(z):
    """A multi-affine test system: A[1,0] = z0 z1 (bilinear), A[1,1] = z0 + 2."""
    return {"A": jnp.array([[0.0, 1.0], [z[0] * z[1], z[0] + 2.0]]), "B1": jnp.array([[0.0], [1.0 + z[1]]]),
            "B2": jnp.array([[0.0], [1.0]]), "C": jnp.array([[1.0, 0.0]]), "D": jnp.array([[0.0]])}


def _spec(**kw):
    base = dict(premises=(Premise("sin", lambda x, th: jnp.sin(x[0])),
                          Premise("k cos", lambda x, th: th["k"] * jnp.cos(x[0]))),
                matrices=_mats, n=2, region={0: (-1.0, 1.0)}, parameters={"k": (0.5, 2.0)})
    base.update(kw)
    return SectorSpec(**base)


def test_computed_bounds_contain_the_true_range_with_a_small_margin():
    sm = sector_model(_spec())
    b0, b1 = sm.bounds
    # sin on [-1, 1]: [-sin 1, sin 1]; k cos(x): [0.5 cos 1, 2]
    assert b0.lo <= -np.sin(1.0) and b0.hi >= np.sin(1.0)
    assert b0.lo > -np.sin(1.0) - 1e-8 and b0.hi < np.sin(1.0) + 1e-8
    assert b1.lo <= 0.5 * np.cos(1.0) < b1.lo + 1e-8 and 2.0 <= b1.hi < 2.0 + 1e-8
    assert b0.source == "computed" and b0.margin > 0


def test_interior_extremum_found_by_the_local_optimiser():
    """z = -(x - 0.3137)^2 has its max between grid points of a coarse grid."""
    spec = SectorSpec(premises=(Premise("q", lambda x, th: -(x[0] - 0.3137) ** 2),),
                      matrices=lambda z: {"A": jnp.array([[z[0]]]), "B1": jnp.ones((1, 1)), "B2": jnp.ones((1, 1)),
                                          "C": jnp.ones((1, 1)), "D": jnp.zeros((1, 1))},
                      n=1, region={0: (-1.0, 1.0)}, grid=5)
    b = sector_model(spec).bounds[0]
    assert b.grid_hi < -1e-3  # the 5-point grid misses the maximum 0 ...
    assert 0.0 <= b.hi < 1e-8  # ... the optimiser finds it


def test_default_rule_order_and_vertex_matrices():
    sm = sector_model(_spec())
    assert sm.rules.tolist() == [list(v) for v in itertools.product((0, 1), repeat=2)]
    lo = [b.lo for b in sm.bounds]
    hi = [b.hi for b in sm.bounds]
    for i, v in enumerate(sm.rules):
        z = [hi[k] if v[k] else lo[k] for k in range(2)]
        np.testing.assert_allclose(sm.ts.A[i], [[0, 1], [z[0] * z[1], z[0] + 2]], rtol=1e-15)


def test_memberships_are_product_inference_and_blend_exactly():
    sm = sector_model(_spec())
    x, th = jnp.array([0.4, -2.0]), {"k": jnp.asarray(1.3)}
    z = np.array([np.sin(0.4), 1.3 * np.cos(0.4)])
    lo = np.array([b.lo for b in sm.bounds])
    hi = np.array([b.hi for b in sm.bounds])
    w_hi = (z - lo) / (hi - lo)
    want = [np.prod([w_hi[k] if v[k] else 1 - w_hi[k] for k in range(2)]) for v in sm.rules]
    h = np.asarray(sm.memberships(x, th))
    np.testing.assert_allclose(h, want, rtol=1e-13)
    A = np.asarray(sm.blended(x, th)[0])
    np.testing.assert_allclose(A, [[0, 1], [z[0] * z[1], z[0] + 2]], rtol=1e-13)


def test_validate_reports_figures_below_tolerance():
    sm = sector_model(_spec())
    rep = sm.validate(n_points=10_000)
    assert rep["n_points"] == 10_000 and rep["matrices_max_rel_error"] < 1e-12


def test_in_region_follows_box_and_premise_bounds():
    sm = sector_model(_spec())
    assert bool(sm.in_region(jnp.array([0.9, 5.0]), {"k": 1.0}))
    assert not bool(sm.in_region(jnp.array([1.1, 0.0]), {"k": 1.0}))
    assert not bool(sm.in_region(jnp.array([0.0, 0.0]), {"k": 3.0}))  # k cos(0) = 3 > its bound 2


# --- bad input: one clear ValueError naming the argument -------------------------------------
@pytest.mark.parametrize("kw,match", [
    (dict(region={0: (1.0, -1.0)}), r"region\[0\]: empty or inverted box"),
    (dict(region={0: (1.0, 1.0)}), r"region\[0\]: empty or inverted box"),
    (dict(parameters={"k": (2.0, 0.5)}), r"parameters\['k'\]: empty or inverted box"),
    (dict(premises=(Premise("vec", lambda x, th: x),)), r"premises\[0\] \('vec'\): must return a scalar"),
    (dict(premises=(Premise("inv", lambda x, th: 1.0 / x[0]),), region={0: (-1.0, 1.0)}),
     r"premises\[0\] \('inv'\): (not finite|unbounded)"),
    (dict(premises=(Premise("nan", lambda x, th: jnp.sqrt(x[0])),)), r"premises\[0\] \('nan'\): not finite"),
    (dict(premises=(Premise("x1", lambda x, th: x[1]),)), r"premises\[0\] \('x1'\): depends on state"),
    (dict(premises=(Premise("s", lambda x, th: jnp.sin(x[0]), (0.0, 0.5)),)),
     r"premises\[0\] \('s'\)\.bounds: .* do not contain"),
    (dict(premises=(Premise("s", lambda x, th: jnp.sin(x[0]), (1.0, 0.0)),)),
     r"premises\[0\] \('s'\)\.bounds: empty or inverted box"),
    (dict(rules=[[0, 0], [0, 0], [1, 0], [1, 1]]), "rules: every vertex"),
])
def test_bad_declarations_raise_naming_the_argument(kw, match):
    if "premises" in kw and len(kw["premises"]) == 1:
        kw.setdefault("matrices", lambda z: {"A": jnp.array([[0.0, 1.0], [z[0], 0.0]]),
                                             "B1": jnp.array([[0.0], [1.0]]), "B2": jnp.array([[0.0], [1.0]]),
                                             "C": jnp.array([[1.0, 0.0]]), "D": jnp.array([[0.0]])})
    with pytest.raises(ValueError, match=match):
        sector_model(_spec(**kw))


def test_non_affine_matrix_is_named_with_its_error():
    def mats(z):
        M = _mats(z)
        M["A"] = M["A"].at[1, 0].set(z[0] ** 2)  # quadratic in z0: not multi-affine
        return M

    sm = sector_model(_spec(matrices=mats))
    with pytest.raises(ValueError, match=r"matrices: entry A\[1,0\] is not \(multi-\)affine .* relative [0-9.e+-]+"):
        sm.validate(n_points=2000)


def test_default_rules_shape():
    assert default_rules(3).shape == (8, 3) and default_rules(3)[5].tolist() == [1, 0, 1]


# --- the three plants: exactness figures at 1e4 points -------------------------------------
# (classes, not instances: a plant is built, and its model validated, by the worker that runs
# the test, not by every pytest-xdist worker at collection)
@pytest.mark.parametrize("cls", [MassSpring, HalfCar, InvertedPendulum], ids=lambda c: c.__name__)
def test_plant_sector_models_are_exact(cls):
    rep = cls().check_model(n_points=10_000, seed=3)
    assert rep["n_points"] == 10_000
    assert rep["matrices_max_rel_error"] < 1e-12
    assert rep["vector_field_max_rel_error"] < 1e-10


def test_pendulum_vector_field_against_independent_numpy():
    """Tanaka & Wang's equation written from scratch (no T-S model involved)."""
    p = InvertedPendulum(m=2.2, M=7.0)
    th, om, u, t = 0.31, -0.7, 12.0, 1.2
    a = 1 / (2.2 + 7.0)
    w = 1.0 * np.sin(np.pi * (t - 1.0) / 0.5) ** 2
    acc = (9.8 * np.sin(th) - a * 2.2 * 0.5 * om**2 * np.sin(2 * th) / 2 - a * np.cos(th) * u) / (
        4 * 0.5 / 3 - a * 2.2 * 0.5 * np.cos(th) ** 2) + w
    np.testing.assert_allclose(p.vector_field(t, jnp.array([th, om]), jnp.array([u])), [om, acc], rtol=1e-13)


def test_pendulum_premise_bounds_against_analytic_extremes():
    """z2 = cos/((m+M) den) is largest at theta = 0 with the lightest masses, z1 at theta = 0
    with the largest m/(m+M); both smallest at |theta| = theta_max."""
    p = InvertedPendulum()
    b1, b2 = p.sector_model().bounds

    def den(th, m, M):
        return 4 * 0.5 / 3 - m * 0.5 * np.cos(th) ** 2 / (m + M)

    corners = [(m, M) for m in (1.5, 2.5) for M in (6.0, 10.0)]
    z1 = [9.8 * np.sinc(th / np.pi) / den(th, m, M) for th in (0.0, 0.5) for m, M in corners]
    z2 = [np.cos(th) / (m + M) / den(th, m, M) for th in (0.0, 0.5) for m, M in corners]
    assert b1.lo <= min(z1) and b1.hi >= max(z1) and b1.hi - b1.lo < max(z1) - min(z1) + 1e-6
    assert b2.lo <= min(z2) and b2.hi >= max(z2) and b2.hi - b2.lo < max(z2) - min(z2) + 1e-6


# --- the rebuilt examples equal the hand-written models ----------------------------------------
@pytest.mark.parametrize("name,make", [
    ("ms", MassSpring), ("hc", HalfCar),
    ("ms2", lambda: MassSpring(k=1.3, ka=0.7, c=0.2, X1_bound=0.8, X3_bound=1.2)),
    ("hc2", lambda: HalfCar(ksf=17000.0, l1=1.2)),
], ids=lambda v: v if isinstance(v, str) else "")
def test_rebuilt_models_equal_the_hand_written_ones(name, make):
    """tests/data/handwritten_models.npz: the rule matrices of the hand-stacked models this
    package had before the sector constructor (rule order included: the paper's for Ex. 2),
    to the last bit (the vertex matrices come from one compiled call, whose fused arithmetic
    may round a product differently: 1.8e-16 relative, measured)."""
    m = make().ts_model().numpy()
    for k in ("A", "B1", "B2", "C", "D"):
        np.testing.assert_allclose(m[k], REF[f"{name}_{k}"], rtol=1e-15, atol=0, err_msg=f"{name} {k}")


def test_rebuilt_memberships_equal_the_hand_written_ones():
    ms = MassSpring()
    for x, h in zip(REF["ms_x"], REF["ms_h"], strict=True):
        np.testing.assert_allclose(ms.memberships(jnp.asarray(x)), h, rtol=0, atol=1e-15)
    for (a, b, c), h in zip(REF["hc_masses"], REF["hc_h"], strict=True):
        np.testing.assert_allclose(HalfCar(ms=a, muf=b, mur=c).memberships(), h, rtol=0, atol=1e-15)


def test_a_model_first_built_inside_a_trace_leaks_no_tracer():
    """The vertex matrices' memo is filled with arrays even when a plant's T-S model is first
    built inside the caller's jit (e.g. a law bound inside a jitted cost): a later eager use of
    the same model gets numbers, not that trace's tracer."""
    import jax
    import jax.numpy as jnp

    from tsfm_jax.fuzzy import sector as sector_mod
    from tsfm_jax.plants import MassSpring

    plant = MassSpring(w_amplitude=0.0)
    sector_mod._VERTEX_MEMO.clear()

    @jax.jit
    def f(k):
        return jnp.sum(plant.ts_model().A) * k

    traced = float(f(1.0))
    A = np.asarray(plant.ts_model().A, float)  # raised UnexpectedTracerError / TracerArrayConversionError
    assert np.isclose(A.sum(), traced)
    assert not any(isinstance(v, jax.core.Tracer)
                   for m in sector_mod._VERTEX_MEMO.values() for v in jax.tree_util.tree_leaves(m))
