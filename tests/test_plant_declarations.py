"""The plant contract as declarations (issue 28 items 3 and 4): a parameter is one
`param(...)` line from which the field default, `parameters()`, the sampler's boxes, the
checks and the sector's parameters / nominal entries derive; AbstractPlant's abstract
methods, hooks and final machinery; the built-in plants are final; the premise bounds are
set while the plant is built (no `object.__setattr__`); `simulation_field` is a declared
hook the closed loop calls."""

import ast
import dataclasses
import warnings
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.control import PDC
from tsfm_jax.fuzzy import Channel, Premise, SectorSpec, TSModel
from tsfm_jax.plants import AbstractPlant, HalfCar, InvertedPendulum, MassSpring, Parameter, param
from tsfm_jax.plants._base import FINAL_METHODS, PARAM_KEY
from tsfm_jax.sim import make_config, simulate


class Bob(AbstractPlant):
    """theta'' = -(k / m) theta + u / m + w: premise 1/m (a parameter only), 2 rules."""

    m: float = param(1.0, box=(0.8, 1.25), unit="kg", doc="bob mass")
    k: float = param(4.0, unit="N m/rad", doc="spring")
    c: float = 0.0
    limit: float = eqx.field(static=True, default=1.0)

    def vector_field(self, t, x, u):
        return jnp.stack([x[1], (-self.k * x[0] + u[0]) / self.m + self.disturbance(t, x)[0]])

    def disturbance(self, t, x):
        return jnp.zeros(1)

    def actuator_term(self, x):
        return jnp.zeros(1)

    def outputs(self, x, u):
        return jnp.stack([x[0], u[0]])

    def initial_state(self):
        return jnp.array([0.1, 0.0])

    def sector(self):
        zero = jnp.zeros(())
        return SectorSpec(
            premises=(Premise("1/m", lambda x, th: 1.0 / th["m"]),),
            matrices=lambda z: {"A": jnp.array([[zero, zero + 1.0], [-self.k * z[0], zero]]),
                                "B1": jnp.stack([zero, z[0]])[:, None], "B2": jnp.array([[0.0], [1.0]]),
                                "C": jnp.array([[1.0, 0.0], [0.0, 0.0]]), "D": jnp.array([[0.0], [1.0]])},
            n=2, region={0: (-1.0, 1.0)}, channels=(Channel("angle", (0,), (0,)),))


def test_one_declaration_gives_the_default_the_parameter_the_checks_and_the_sector_entries():
    p = Bob()
    assert (float(p.m), float(p.k)) == (1.0, 4.0)  # the field defaults
    assert p.parameters() == (Parameter("m", 1.0, (0.8, 1.25), "kg", "bob mass"),)  # boxed fields only
    k = next(f for f in dataclasses.fields(Bob) if f.name == "k")
    assert k.metadata[PARAM_KEY].unit == "N m/rad" and k.metadata[PARAM_KEY].box is None
    assert p.sector().parameters == {} and p.sector().nominal is None  # not repeated in sector()
    spec = p._complete(p.sector())
    assert spec.parameters == {"m": (0.8, 1.25)} and spec.nominal == {"m": 1.0}
    (b,) = p.premise_bounds.bounds  # 1/m over the declared box
    assert b.lo == pytest.approx(0.8, abs=1e-8) and b.hi == pytest.approx(1.25, abs=1e-8)
    cases = p.sample(6, seed=4)  # the box of the declaration, the package's RNG convention
    want = 0.8 + np.random.default_rng(4).uniform(size=(6, 1))[:, 0] * (1.25 - 0.8)
    np.testing.assert_array_equal(np.asarray(cases.plant.m), want)
    assert np.all(np.asarray(cases.plant.k) == 4.0)
    with pytest.raises(ValueError, match=r"^Bob: field 'm' = 1.5 is outside its box \[0.8, 1.25\]"):
        Bob(m=1.5)
    with pytest.raises(ValueError, match=r"m=0.5 is outside its box \[0.8, 1.25\]"):
        p.with_parameters(m=0.5)
    assert float(p.with_parameters(k=9.0).k) == 9.0  # a fixed param: no box to check


def test_the_built_in_plants_declare_their_parameters_once():
    assert InvertedPendulum().parameters() == (Parameter("m", 2.0, (1.5, 2.5), "kg", "pendulum mass"),
                                               Parameter("M", 8.0, (6.0, 10.0), "kg", "cart mass"))
    assert [(q.name, q.nominal, q.box, q.unit) for q in HalfCar().parameters()] == [
        ("ms", 690.0, (621.0, 759.0), "kg"), ("muf", 40.0, (39.6, 40.4), "kg"), ("mur", 45.0, (44.55, 45.45), "kg")]
    assert MassSpring().parameters() == ()
    for cls in (InvertedPendulum, HalfCar, MassSpring):
        names = {f.name for f in dataclasses.fields(cls)}
        assert not any(n.endswith("_box") for n in names) and "nominal" not in names  # no second declaration
        plant = cls()
        assert plant.sector().parameters == {} and plant.sector().nominal is None
        spec = plant._complete(plant.sector())
        assert spec.parameters == {q.name: q.box for q in plant.parameters()}
        assert (spec.nominal or {}) == {q.name: q.nominal for q in plant.parameters()}


def test_plants_written_the_old_way_get_an_error_naming_what_to_change():
    with pytest.raises(TypeError, match=r"^Old: parameters\(\) is derived from the field declarations: declare "
                                        r"each uncertain parameter once, on its field, e\.g\. `m: float = "
                                        r"param\(2\.0, box=\(1\.5, 2\.5\).*delete Old\.parameters\(\)$"):
        class Old(Bob):
            def parameters(self):
                return (Parameter("m", 1.0, (0.8, 1.25)),)

    class Repeats(Bob):
        def sector(self):
            return dataclasses.replace(super().sector(), parameters={"m": (0.8, 1.25)})

    with pytest.raises(ValueError, match=r"^Repeats: sector: SectorSpec\(parameters=\.\.\.\) repeats the uncertain "
                                         r"parameters, which are declared once, on their fields"):
        Repeats()

    class RepeatsNominal(Bob):
        def sector(self):
            return dataclasses.replace(super().sector(), nominal={"m": 1.0})

    with pytest.raises(ValueError, match=r"^RepeatsNominal: sector: SectorSpec\(nominal=\.\.\.\) repeats"):
        RepeatsNominal()


@pytest.mark.parametrize("declaration,match", [
    ("param(1.0, box=(1.25, 0.8))", r"^Bad: field 'm': param\(\.\.\.\): empty or inverted box, need lo < hi, "
                                    r"got \(1.25, 0.8\)$"),
    ("param(2.0, box=(0.8, 1.25))", r"^Bad: field 'm': param\(\.\.\.\): nominal 2.0 outside its box \(0.8, 1.25\)$"),
    ("param(1.0, box=(0.8, float('inf')))", r"^Bad: field 'm': param\(\.\.\.\): box \(0.8, inf\) is not finite$"),
    ("param(1.0, box=0.8)", r"^Bad: field 'm': param\(box=\.\.\.\) must be \(lo, hi\), two numbers, got 0.8$"),
    ("param('one', box=(0.8, 1.25))", r"^Bad: field 'm': param\(\.\.\.\) default \(the nominal value\) must be a "
                                      r"number, got 'one'$"),
])
def test_a_bad_declaration_is_refused_when_the_class_is_created(declaration, match):
    with pytest.raises(ValueError, match=match):
        exec(f"class Bad(Bob):\n    m: float = {declaration}\n", {"Bob": Bob, "param": param})  # noqa: S102


def test_final_methods_and_final_plants_are_refused_when_the_class_is_created():
    assert set(FINAL_METHODS) == {"parameters", "theta", "with_parameters", "sample", "sector_model", "check_model"}
    for meth in FINAL_METHODS[1:]:
        with pytest.raises(TypeError, match=rf"^Mine: {meth}\(\) is final \(the machinery of AbstractPlant\)"):
            type("Mine", (Bob,), {meth: lambda self, *a, **k: None})
    for cls in (InvertedPendulum, HalfCar, MassSpring):
        assert cls.__dict__.get("__final__") is True
        with pytest.raises(TypeError, match=rf"^Mine: {cls.__name__} is a final plant class and cannot be "
                                            r"subclassed; derive Mine from AbstractPlant"):
            type("Mine", (cls,), {})
    # a plant of one's own stays open: the guide derives LimitedPendulum from MyPendulum
    assert type("Wider", (Bob,), {"initial_set": lambda self: None})().parameters() == Bob().parameters()


def test_a_plant_without_a_TS_model_is_refused_when_it_is_built():
    class NoModel(AbstractPlant):
        def vector_field(self, t, x, u):
            return -x

        def disturbance(self, t, x):
            return jnp.zeros(1)

        def actuator_term(self, x):
            return jnp.zeros(1)

        def outputs(self, x, u):
            return x

        def initial_state(self):
            return jnp.zeros(2)

        def ts_model(self):  # one of the three only
            raise AssertionError

    with pytest.raises(TypeError, match=r"^NoModel: no T-S model: define sector\(\) \(the model is built for you\) "
                                        r"or all three of ts_model\(\), memberships\(\) and in_region\(\) \(missing: "
                                        r"memberships, in_region\)$"):
        NoModel()


def test_the_premise_bounds_are_set_while_the_plant_is_built():
    class Extended(Bob):
        def __post_init__(self):
            super().__post_init__()

    class Forgot(Bob):
        def __post_init__(self):
            pass

    assert Extended().premise_bounds == Bob().premise_bounds
    with pytest.raises(TypeError, match=r"^Forgot: AbstractPlant.__post_init__ did not run .*a __post_init__ of Forgot "
                                        r"must call super\(\).__post_init__\(\)"):
        Forgot()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # equinox: "has both an `__init__` method and a `__post_init__`"

        class OwnInit(Bob):
            def __init__(self, m=1.0):
                self.m, self.k, self.c, self.limit = m, 4.0, 0.0, 1.0
                self.__post_init__()

    assert float(OwnInit(1.2).m) == 1.2 and OwnInit(1.2).premise_bounds == Bob().premise_bounds
    # the record is static: it travels through jit in the tree structure, never as a leaf
    p = InvertedPendulum()
    assert len(jax.tree_util.tree_leaves(p)) == 5  # m, M, l, g, gust
    assert jax.jit(lambda q: q)(p).premise_bounds == p.premise_bounds
    # no object.__setattr__ on a frozen module anywhere in plants/
    calls = [f"{f.name}:{n.lineno}" for f in (Path(__file__).parents[1] / "tsfm_jax" / "plants").glob("*.py")
             for n in ast.walk(ast.parse(f.read_text())) if isinstance(n, ast.Attribute) and n.attr == "__setattr__"]
    assert calls == []


def test_check_settings_runs_before_the_model_is_built():
    """u_max = 0 would make D = 1/u_max infinite: the setting is named, not the matrix."""
    with pytest.raises(ValueError, match=r"^InvertedPendulum: u_max must be > 0, got 0.0$"):
        InvertedPendulum(u_max=0.0)
    with pytest.raises(ValueError, match=r"^MassSpring: X1_bound, X3_bound and u_max must be > 0"):
        MassSpring(X1_bound=0.0)
    with pytest.raises(ValueError, match=r"^HalfCar: force_limit must be > 0 \(N\) or None, got -1.0$"):
        HalfCar(force_limit=-1.0)
    assert HalfCar().actuator_limits() is None
    lo, hi = HalfCar(force_limit=1500.0).actuator_limits()
    np.testing.assert_array_equal(lo, [-1500.0, -1500.0])
    np.testing.assert_array_equal(hi, [1500.0, 1500.0])


class Frozen(eqx.Module):
    """A field that differs from the plant's vector field: x' = 0."""

    def __call__(self, t, x, u):
        return jnp.zeros_like(x)


class Lin(AbstractPlant):
    """x' = -x + u, one rule; simulation_field optionally replaced by Frozen."""

    frozen: bool = eqx.field(static=True, default=False)

    def vector_field(self, t, x, u):
        return -x + u

    def disturbance(self, t, x):
        return jnp.zeros(1)

    def actuator_term(self, x):
        return jnp.zeros(2)

    def outputs(self, x, u):
        return x

    def initial_state(self):
        return jnp.array([1.0, -0.5])

    def ts_model(self):
        return TSModel(A=-jnp.eye(2)[None], B1=jnp.eye(2)[None], B2=jnp.zeros((1, 2, 1)),
                       C=jnp.eye(2)[None], D=jnp.zeros((1, 2, 2)))

    def memberships(self, x=None):
        return jnp.ones(1)

    def in_region(self, x=None):
        return jnp.asarray(True)

    def simulation_field(self):
        return Frozen() if self.frozen else super().simulation_field()


def test_the_closed_loop_integrates_the_declared_simulation_field():
    law = PDC(K=jnp.zeros((1, 2, 2)), lam=jnp.asarray(-1.0))
    cfg = make_config(1.0, n_save=3)
    plain = simulate(Lin(), law, cfg)
    np.testing.assert_allclose(np.asarray(plain.x[-1]), np.array([1.0, -0.5]) * np.exp(-1.0), rtol=1e-5)
    frozen = simulate(Lin(frozen=True), law, cfg)  # the hook, not vector_field, is integrated
    np.testing.assert_array_equal(np.asarray(frozen.x), np.broadcast_to([1.0, -0.5], (3, 2)))
    # the default is vector_field itself; the half-car's own field is its dynamics, with the
    # true-mass matrices built once: x' = A x + B1 (u + g(x)) + B2 w
    t, x, u = 0.7, jnp.linspace(-0.01, 0.02, 8), jnp.array([30.0, -20.0])
    np.testing.assert_array_equal(np.asarray(Lin().simulation_field()(t, x[:2], u)),
                                  np.asarray(Lin().vector_field(t, x[:2], u)))
    hc = HalfCar(ms=700.0)
    A, B1, B2, _, _ = (np.asarray(M) for M in hc._true())
    want = A @ x + B1 @ (u + np.asarray(hc.actuator_term(x))) + B2 @ np.asarray(hc.disturbance(t, x))
    np.testing.assert_allclose(np.asarray(hc.simulation_field()(t, x, u)), want, rtol=1e-12, atol=1e-12)
