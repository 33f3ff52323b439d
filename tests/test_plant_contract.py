"""The plant contract: plant knowledge lives in plants/, one sampler, named metrics, defaults."""

import ast
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.core import (
    CallableCost,
    HalfCarCost,
    SimResult,
    Status,
    TrackingCost,
    case_metrics,
    resolve_cost,
)
from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring, Parameter
from tsfm_jax.refinement import sample_cases, train_and_heldout
from tsfm_jax.sim import sample_load_cases

ROOT = Path(__file__).resolve().parents[1] / "tsfm_jax"
CONCRETE = {"HalfCar", "MassSpring", "InvertedPendulum"}


def test_no_isinstance_of_concrete_plants_outside_plants_and_reproduce():
    """Everything plant-specific is a plant method: no isinstance(x, HalfCar / MassSpring /
    InvertedPendulum) in the package outside plants/ and the paper-specific reproduce/."""
    hits = []
    for f in ROOT.rglob("*.py"):
        rel = f.relative_to(ROOT).parts
        if rel[0] in ("plants", "reproduce"):
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "isinstance" and len(node.args) == 2:
                names = {n.id for n in ast.walk(node.args[1]) if isinstance(n, ast.Name)}
                names |= {n.attr for n in ast.walk(node.args[1]) if isinstance(n, ast.Attribute)}
                if names & CONCRETE:
                    hits.append(f"{f.relative_to(ROOT)}:{node.lineno}")
    assert hits == []


def test_the_grep_test_catches_an_isinstance(tmp_path):
    src = "def f(p):\n    return isinstance(p, (int, HalfCar))\n"
    call = next(n for n in ast.walk(ast.parse(src)) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "isinstance")
    assert {n.id for n in ast.walk(call.args[1]) if isinstance(n, ast.Name)} & CONCRETE == {"HalfCar"}


def test_one_sampler_rng_convention():
    """default_rng(seed): parameters first (uniform (n, d), columns in parameters() order),
    then the plant's initial-state draw."""
    p = HalfCar()
    c = p.sample(5, seed=11)
    u = np.random.default_rng(11).uniform(size=(5, 3))
    for i, (name, (lo, hi)) in enumerate((("ms", (621, 759)), ("muf", (39.6, 40.4)), ("mur", (44.55, 45.45)))):
        np.testing.assert_allclose(np.asarray(getattr(c.plant, name)), lo + u[:, i] * (hi - lo), rtol=1e-15)
    np.testing.assert_array_equal(np.asarray(c.x0), np.zeros((5, 8)))
    # sim and refine use the same sampler
    np.testing.assert_array_equal(np.asarray(sample_load_cases(p, 5, seed=11).ms), np.asarray(c.plant.ms))
    np.testing.assert_array_equal(np.asarray(sample_cases(p, 5, 11).plant.ms), np.asarray(c.plant.ms))
    # mass-spring: no parameters, x0 scaled by U(0.5, 1.5) from the same generator
    m = MassSpring().sample(4, seed=2)
    want = np.array([0.2, 0.0, 0.1, 0.0]) * np.random.default_rng(2).uniform(0.5, 1.5, size=(4, 4))
    np.testing.assert_allclose(np.asarray(m.x0), want, rtol=1e-15)


def test_heldout_cases_use_another_seed():
    tr, he, hs = train_and_heldout(InvertedPendulum(), 4, 0, 4, None)
    assert hs != 0
    assert not np.allclose(np.asarray(tr.plant.m), np.asarray(he.plant.m))
    np.testing.assert_array_equal(np.asarray(he.plant.m), np.asarray(InvertedPendulum().sample(4, hs).plant.m))
    with pytest.raises(ValueError, match="heldout_seed"):
        train_and_heldout(InvertedPendulum(), 4, 3, 4, 3)


def test_grid_mode_and_errors():
    g = HalfCar().sample(8, mode="grid")
    assert sorted(set(np.asarray(g.plant.ms).tolist())) == [621.0, 759.0]
    with pytest.raises(ValueError, match="n: mode 'grid'"):
        HalfCar().sample(10, mode="grid")
    with pytest.raises(ValueError, match="mode"):
        MassSpring().sample(4, mode="grid")
    with pytest.raises(ValueError, match="n: must be >= 1"):
        HalfCar().sample(0)


def test_with_parameters_checks_names_and_boxes():
    p = InvertedPendulum().with_parameters(m=2.4, l=0.6)
    assert float(p.m) == 2.4 and float(p.l) == 0.6
    with pytest.raises(ValueError, match="no parameter 'mass'"):
        InvertedPendulum().with_parameters(mass=2.0)
    with pytest.raises(ValueError, match=r"m=3.0 is outside its box \[1.5, 2.5\]"):
        InvertedPendulum().with_parameters(m=3.0)
    with pytest.raises(ValueError, match="empty or inverted box"):
        Parameter("a", 1.0, (2.0, 1.0))


def _fake_result(plant, T=11):
    t = jnp.linspace(0.0, 1.0, T)
    n, m = plant.ts_model().n, plant.ts_model().m
    x = jnp.outer(jnp.sin(3 * t), jnp.arange(1.0, n + 1))
    u = jnp.outer(jnp.cos(t), jnp.ones(m)) * 3.0
    z = jax.vmap(plant.outputs)(x, u)
    return SimResult(t=t, x=x, u=u, sigma=jnp.zeros((T, m)), z=z, x_d=jnp.zeros((T, n)),
                     h=jnp.zeros((T, plant.ts_model().r)), in_region=jnp.ones(T, bool),
                     status=Status.ok, left_region=jnp.asarray(False), n_steps=jnp.asarray(5))


def test_named_metrics_come_from_the_plant():
    p = InvertedPendulum()
    res = _fake_result(p)
    mt = case_metrics(res, p)
    assert float(mt["max_abs_theta"]) == pytest.approx(float(np.max(np.abs(np.sin(3 * np.linspace(0, 1, 11))))))
    assert float(mt["max_force"]) == pytest.approx(3.0)
    hc = HalfCar()
    mh = case_metrics(_fake_result(hc), hc)
    assert float(mh["max_force_ratio"]) == pytest.approx(3.0 / 2000.0)
    assert "ise_X1" in case_metrics(_fake_result(MassSpring()), MassSpring())


def test_defaults_live_in_the_plant():
    assert (MassSpring().default_lam(), HalfCar().default_lam(), InvertedPendulum().default_lam()) == (-10, -30, -4)
    assert (MassSpring().default_law(), HalfCar().default_law()) == ("tracking", "smc")
    assert HalfCar().default_horizon() == 3.0 and MassSpring().default_horizon() == 10.0
    assert isinstance(resolve_cost(None, HalfCar(), "smc"), HalfCarCost)
    assert isinstance(resolve_cost(None, InvertedPendulum(), "smc"), TrackingCost)
    assert HalfCar().tracking_generator() is None
    assert InvertedPendulum().tracking_generator().y_index == 0


def test_callable_cost_wraps_a_user_function():
    p = InvertedPendulum()
    res = _fake_result(p)
    cost = resolve_cost(lambda r, pl: jnp.sum(r.x[:, 0] ** 2) * pl.m, p, "smc")
    assert isinstance(cost, CallableCost)
    mt = cost.metrics(res, p)
    want = float(np.sum(np.sin(3 * np.linspace(0, 1, 11)) ** 2) * 2.0)
    assert float(mt["cost"]) == pytest.approx(want)
    batch = jax.tree_util.tree_map(lambda a: jnp.stack([a, 2 * a]), mt)
    c2 = cost.normalized(batch)
    assert c2.ref == pytest.approx(1.5 * want)
    assert float(c2.from_metrics(mt)) == pytest.approx(1 / 1.5)
    with pytest.raises(ValueError, match="cost"):
        resolve_cost(3.0, p, "smc")


def test_a_plant_whose_matrices_are_not_affine_is_refused_before_any_solver(tmp_path, capsys):
    """The first use of the T-S model checks it: a quadratic entry is named with its error."""
    src = (Path(__file__).parent / "data" / "guide_plant.py").read_text()
    bad = src.replace('self.g / self.l * z[0]', 'self.g / self.l * z[0] ** 2')
    assert bad != src
    f = tmp_path / "bad_plant.py"
    f.write_text(bad)
    from tsfm_jax.cli import main

    assert main(["design", f"{f}:TorquePendulum", "--out", str(tmp_path / "d.json")]) == 2
    err = capsys.readouterr().err
    assert "matrices: entry A[1,0] is not (multi-)affine" in err and err.count("\n") == 1
    # a vector field that disagrees with the declared matrices is named too
    f2 = tmp_path / "bad_field.py"
    f2.write_text(src.replace("- self.c * om / ml2", "- 2 * self.c * om / ml2"))
    assert main(["design", f"{f2}:TorquePendulum", "--out", str(tmp_path / "d.json")]) == 2
    assert "vector_field: the T-S vector field differs" in capsys.readouterr().err


def test_sector_parameter_boxes_come_from_the_declarations_and_are_not_repeated():
    """The completed SectorSpec has the boxes and nominal values of the param(...) fields; a
    sector() that repeats them is refused, naming what to leave out."""
    import dataclasses

    p = InvertedPendulum()
    spec = p.sector()
    assert spec.parameters == {} and spec.nominal is None
    done = p._complete(spec)
    assert done.parameters == {"m": (1.5, 2.5), "M": (6.0, 10.0)} and done.nominal == {"m": 2.0, "M": 8.0}
    for given in ({"parameters": {"m": (1.5, 2.5), "M": (6.0, 10.0)}}, {"nominal": {"m": 2.0, "M": 8.0}}):
        with pytest.raises(ValueError, match=r"^sector: SectorSpec\((parameters|nominal)=\.\.\.\) repeats the "
                                             r"uncertain parameters.*leave SectorSpec.parameters and .nominal out"):
            p._complete(dataclasses.replace(spec, **given))
