"""A plant's mistakes stop when it is built (issue 19, "Why" items 2-7): each one ValueError
line naming the plant, the premise or field, and the point. The plants are variants of one
torque pendulum, theta'' = (g/l) sin(theta) - c theta'/(m l^2) + u/(m l^2) + amp w(t), with
the mistakes users make; the right numbers (sin(0.8)/0.8, 1/m) are written out by hand."""

import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.fuzzy import Channel, Premise, SectorSpec
from tsfm_jax.plants import AbstractPlant, InvertedPendulum, param
from tsfm_jax.synthesis import as_system


class Pend(AbstractPlant):
    m: float = param(1.0, box=(0.8, 1.2), unit="kg")
    l: float = 1.0
    c: float = 0.2
    g: float = 9.8
    amp: float = 0.5
    region: tuple = eqx.field(static=True, default=(-0.8, 0.8))

    def vector_field(self, t, x, u):
        ml2 = self.m * self.l**2
        acc = self.g / self.l * jnp.sin(x[0]) - self.c * x[1] / ml2 + u[0] / ml2
        return jnp.stack([x[1], acc + self.disturbance(t, x)[0]])

    def disturbance(self, t, x):
        return jnp.where((t >= 0.5) & (t <= 1.0), self.amp, 0.0)[None]

    def actuator_term(self, x):
        return jnp.zeros(1)

    def outputs(self, x, u):
        return jnp.stack([x[0], u[0] / 30.0])

    def initial_state(self):
        return jnp.array([0.4, 0.0])

    def sinc(self, x, th):
        return jnp.sinc(x[0] / jnp.pi)

    def inv_m(self, x, th):
        return 1.0 / th["m"]

    def sector(self):
        l2 = self.l**2

        def matrices(z):
            zero = jnp.zeros(())
            return {"A": jnp.array([[zero, zero + 1.0], [self.g / self.l * z[0], -self.c * z[1] / l2]]),
                    "B1": jnp.stack([zero, z[1] / l2])[:, None], "B2": jnp.array([[0.0], [1.0]]),
                    "C": jnp.array([[1.0, 0.0], [0.0, 0.0]]), "D": jnp.array([[0.0], [1.0 / 30.0]])}

        return SectorSpec(premises=(Premise("sinc", self.sinc), Premise("1/m", self.inv_m)), matrices=matrices, n=2,
                          region={0: self.region}, channels=(Channel("angle", (0,), (0,)),),
                          free_box=(-3.0, 3.0), input_box=(-30.0, 30.0))


def test_the_correct_plant_builds_with_the_hand_bounds():
    b1, b2 = Pend().premise_bounds.bounds
    assert b1.lo == pytest.approx(math.sin(0.8) / 0.8, abs=1e-8) and b1.hi == pytest.approx(1.0, abs=1e-8)
    assert b2.lo == pytest.approx(1 / 1.2, abs=1e-8) and b2.hi == pytest.approx(1 / 0.8, abs=1e-8)


class NaiveSinc(Pend):
    def sinc(self, x, th):
        return jnp.sin(x[0]) / x[0]


def test_item2_a_premise_that_is_nan_at_the_equilibrium_is_refused_naming_the_point():
    """sin(q)/q as it reads is 0/0 at q = 0: NaN memberships there and in_region(0) False."""
    assert np.isnan(float(NaiveSinc.sinc(None, jnp.zeros(2), {})))  # the mistake itself
    with pytest.raises(ValueError) as e:
        NaiveSinc()
    msg = str(e.value)
    assert msg.startswith("NaiveSinc: premises[0] ('sinc'): not finite (value nan) at x=[0.0, 0.0] (the operating "
                          "point)") and "jnp.sinc" in msg and "\n" not in msg


class OffEquilibrium(Pend):
    region: tuple = eqx.field(static=True, default=(0.1, math.pi / 2))


class Elsewhere(OffEquilibrium):
    def operating_point(self):
        return jnp.array([0.5, 0.0])


def test_item3_a_region_without_the_equilibrium_is_refused_unless_another_operating_point_is_declared():
    with pytest.raises(ValueError, match=r"^OffEquilibrium: region\[0\]: \(0.1, 1.5707963267948966\) does not "
                                         r"contain the equilibrium x = 0 \(x\[0\] = 0.0\)"):
        OffEquilibrium()
    b1, _ = Elsewhere().premise_bounds.bounds  # the hook: the plant runs around theta = 0.5
    assert b1.lo == pytest.approx(math.sin(math.pi / 2) / (math.pi / 2), abs=1e-8)
    assert b1.hi == pytest.approx(math.sin(0.1) / 0.1, abs=1e-8)

    class Outside(OffEquilibrium):
        def operating_point(self):
            return jnp.array([2.0, 0.0])

    with pytest.raises(ValueError, match=r"region\[0\].*does not contain the operating point \(x\[0\] = 2.0\)"):
        Outside()


def test_item4_non_finite_fields_and_nominals_are_named():
    # a field the T-S model does not use (the disturbance amplitude): simulate said "0 ok" before
    with pytest.raises(ValueError, match=r"^Pend: field 'amp' = nan is not finite"):
        Pend(amp=float("nan"))
    # a field it uses: was "the T-S vector field differs ... by relative nan"
    with pytest.raises(ValueError, match=r"^Pend: field 'c' = inf is not finite"):
        Pend(c=float("inf"))
    with pytest.raises(ValueError, match=r"^Pend: field 'm' = 1.5 is outside its box \[0.8, 1.2\]"):
        Pend(m=1.5)
    with pytest.raises(ValueError, match=r"m=nan is not finite"):
        Pend().with_parameters(amp=1.0, m=float("nan"))

    with pytest.raises(ValueError, match=r"^NanNominal: field 'm': param\(\.\.\.\): nominal nan is not finite$"):
        class NanNominal(Pend):  # refused when the class is created
            m: float = param(float("nan"), box=(0.8, 1.2))

    class NanField(Pend):
        def vector_field(self, t, x, u):
            return super().vector_field(t, x, u) * jnp.sqrt(self.c - 1.0)  # sqrt(-0.8): NaN

    with pytest.raises(ValueError, match=r"^NanField: vector_field: the plant's vector_field\(t, x, u\) is not "
                                         r"finite at t="):
        NanField()


class SelfMass(Pend):
    """1/m read from self.m (the nominal) instead of theta: the same value on the whole box."""

    def inv_m(self, x, th):
        return 1.0 / self.m


class FixedLength(Pend):
    def inv_m(self, x, th):
        return 1.0 / self.l


def test_item5_a_constant_premise_is_refused_naming_the_parameter_to_vary():
    with pytest.raises(ValueError) as e:
        SelfMass()
    msg = str(e.value)
    assert msg.startswith("SelfMass: premises[1] ('1/m'): constant on the region x parameter box (range [1, 1]")
    assert "it reads self.m, an uncertain parameter: read theta['m'] instead" in msg
    with pytest.raises(ValueError, match=r"premises\[1\] \('1/m'\): constant.*reads the fixed field\(s\) 'l': to let "
                                         r"it vary, declare it uncertain"):
        FixedLength()


def test_item6_shape_errors_name_the_expected_sizes():
    """B1 (4, 1, 4) where (r, n, m) = (4, 4, 1): was 'expected (4, 4, 4)'."""
    r, n, m, p, q = 4, 4, 1, 1, 2
    mats = {"A": np.zeros((r, n, n)), "B1": np.ones((r, m, n)), "B2": np.ones((r, n, p)),
            "C": np.ones((r, q, n)), "D": np.ones((r, q, m))}
    with pytest.raises(ValueError, match=r"^model: B1 has shape \(4, 1, 4\), expected \(r, n, m\) = \(4, 4, 1\) "
                                         r"\(r=4, n=4 from A, m=1 from D, p=1 from B2, q=2 from C\)$"):
        as_system(mats)
    # q is read from C (consistent with A), so a D of other height is the one named
    with pytest.raises(ValueError, match=r"D has shape \(4, 2, 1\), expected \(r, q, m\) = \(4, 3, 1\) \(.*q=3 from C\)"):
        as_system({**mats, "B1": np.ones((r, n, m)), "C": np.ones((r, 3, n))})


def test_item6_param_prefix_only_for_errors_of_param(tmp_path, capsys):
    from tsfm_jax.cli import main

    f = tmp_path / "wrong_box.py"
    src = (Path(__file__).parent / "data" / "guide_plant.py").read_text()
    f.write_text(src.replace("param(1.0, box=(0.8, 1.2)", "param(1.0, box=(1.2, 0.8)"))
    assert main(["design", f"{f}:TorquePendulum", "--out", str(tmp_path / "d.json")]) == 2
    err = capsys.readouterr().err
    assert "--param" not in err and ("TorquePendulum: field 'm': param(...): empty or inverted box, need lo < hi, "
                                     "got (1.2, 0.8)") in err
    assert err.count("\n") == 1
    assert main(["design", "inverted-pendulum", "--param", "gust=nan", "--out", str(tmp_path / "d.json")]) == 2
    assert "--param: gust=nan is not finite" in capsys.readouterr().err


def test_item7_building_a_plant_compiles_a_few_functions_once_and_reuses_them():
    """Was 133 XLA compilations per pendulum build (op-by-op vmap, one jit per premise,
    eager gradients); now one compiled survey of all premises, one validation, one vertex
    model (6 in all with the premise-bounds cache off, as here; 13 while the vertex model's
    compiled call ran op by op under ensure_compile_time_eval, fuzzy/sector.py). An
    identical plant built again compiles nothing."""
    count = []

    def listen(event, duration, **kw):
        if event == "/jax/core/compile/backend_compile_duration":
            count.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        InvertedPendulum(l=0.55)  # a value no other test builds: nothing memoized
        first = len(count)
        InvertedPendulum(l=0.55)
        again = len(count) - first
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert 1 <= first <= 9 and again == 0, (first, again)
