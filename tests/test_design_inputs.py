"""Bad input: a ValueError naming the argument, raised before any solver runs."""

import cvxpy as cp
import numpy as np
import pytest

from tsfm_jax.core.lyapunov import ParameterDependent
from tsfm_jax.core.relaxation import Tanaka
from tsfm_jax.plants import InvertedPendulum, MassSpring
from tsfm_jax.synthesis import (
    DesignProblem,
    Specification,
    certify_gains,
    design,
    design_sweep,
    pdc_h2,
    sliding_lmi,
)


@pytest.fixture(autouse=True)
def no_solver(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("a solver ran before the input was checked")

    monkeypatch.setattr(cp.Problem, "solve", boom)


def _sys(**over):
    s = {"A": np.stack([np.diag([-1.0, -2.0])] * 2), "B1": np.stack([np.array([[1.0], [1.0]])] * 2),
         "B2": np.ones((2, 2, 1)), "C": np.stack([np.eye(2)] * 2), "D": np.zeros((2, 2, 1))}
    s.update(over)
    return s


@pytest.mark.parametrize("over, match", [
    ({"B1": np.ones((3, 2, 1))}, r"model: B1 has shape"),
    ({"C": np.ones((2, 2, 3))}, r"model: C has shape"),
    ({"A": np.full((2, 2, 2), np.nan)}, r"model: A contains NaN"),
    ({"B2": np.full((2, 2, 1), np.inf)}, r"model: B2 contains NaN or Inf"),
    ({"B1": np.ones((2, 2, 3)), "D": np.zeros((2, 2, 3))}, r"model: B1 has m=3 inputs > n=2"),
    ({"B1": np.stack([np.ones((2, 2))] * 2), "D": np.zeros((2, 2, 2))}, r"model: B1\[0\] does not have full"),
])
def test_bad_model(over, match):
    with pytest.raises(ValueError, match=match):
        design(_sys(**over), -1.0)


@pytest.mark.parametrize("lam, match", [(0.0, "lam: the sliding pole must be negative"),
                                        (2.0, "lam: the sliding pole must be negative"),
                                        (float("nan"), "lam: must be finite"),
                                        ("x", "lam: expected a real number")])
def test_bad_lam(lam, match):
    with pytest.raises(ValueError, match=match):
        design(_sys(), lam)


def test_uncontrollable_lam():
    s = _sys(A=np.stack([np.diag([-1.0, -2.0]), np.diag([-1.0, -3.0])]),
             B1=np.stack([np.array([[1.0], [1.0]]), np.array([[1.0], [0.0]])]))
    with pytest.raises(ValueError, match=r"lam=-3.0 is an uncontrollable mode of \(A\[1\], B1\[1\]\)"):
        design(s, -3.0)


def test_channels():
    ms = MassSpring()
    with pytest.raises(ValueError, match="objective: no channel named 'w'"):
        design(ms, -10.0, Specification(objective="w"))
    with pytest.raises(ValueError, match="bounds: no channel named 'q'"):
        design(ms, -10.0, Specification(objective="z1", bounds={"q": 1.0}))
    with pytest.raises(ValueError, match="objective: the model has several channels"):
        design(ms.ts_model(), -10.0)  # a TSModel has no design_spec(): the only channel, of several
    with pytest.raises(ValueError, match="peak: no channel named 'nope'"):  # objective "angle", from the model
        design(InvertedPendulum(), -4.0, Specification(bounds={"effort": 1.0}, peak=("nope",)))
    with pytest.raises(ValueError, match="input_bound: expected 1 values"):
        design(ms, -10.0, Specification(objective="z", input_bound=(1.0, 2.0)))


def test_solver_objects_only():
    """The Python API takes solver objects; a name is a ValueError saying which object to pass."""
    for name, obj in (("clarabel", "Clarabel"), ("auto", "Auto"), ("IPM", "IPM"), ("mosek", "Clarabel")):
        with pytest.raises(ValueError, match=rf"^solver: pass an object such as {obj}\(\), got '{name}'$"):
            design(_sys(), -1.0, solver=name)
    with pytest.raises(ValueError, match="solver: expected a solver object .* got int"):
        design(_sys(), -1.0, solver=3)
    with pytest.raises(ValueError, match="solver: pass an object"):
        design_sweep(_sys(), [-1.0], solver="scs")
    with pytest.raises(ValueError, match="solver: pass an object"):
        certify_gains(_sys(), np.zeros((2, 1, 2)), solver="ipm")
    with pytest.raises(ValueError, match="solver: pass an object"):
        sliding_lmi(_sys()["A"], _sys()["B1"], np.zeros((2, 1, 2)), -1.0, solver="clarabel")


def test_problem_mismatch():
    prob = DesignProblem(MassSpring().ts_model(), Specification(objective=("z",)))
    assert prob.spec.objective == ("z",) and prob.spec.peak == () and prob.eps == 1e-5
    with pytest.raises(ValueError, match="problem: was built for objective"):
        design_sweep(MassSpring(), [-10.0], Specification(objective="z1"), problem=prob)
    with pytest.raises(ValueError, match="problem: was built for form='dilated', structured=True"):
        design_sweep(MassSpring(), [-10.0], Specification(objective="z", structured=False), problem=prob)
    with pytest.raises(ValueError, match="problem: was built for a different model"):
        design_sweep(_sys(), [-1.0], problem=prob)
    with pytest.raises(ValueError, match="problem: expected a DesignProblem, got object"):
        design_sweep(_sys(), [-1.0], problem=object())


def test_one_system_type():
    """TSModel.to_system(), a plant and a plain mapping give the same validated System;
    duck-typed look-alikes are refused (isinstance, not hasattr)."""
    from tsfm_jax.synthesis import System, as_system

    plant = MassSpring()
    model = plant.ts_model()
    a, b = model.to_system(), as_system(plant)
    mats = {k: np.asarray(getattr(model, k)) for k in ("A", "B1", "B2", "C", "D")}
    c = as_system({**mats, "channels": {ch.name: (ch.z_rows, ch.w_cols) for ch in model.all_channels()}})
    for s in (a, b, c):
        assert isinstance(s, System) and s.channels == a.channels
        for k, v in mats.items():
            np.testing.assert_array_equal(getattr(s, k), v)
    assert a.channels["effort"] == ((2,), (0,))

    class LooksLikeAPlant:
        def ts_model(self):
            return model

    with pytest.raises(ValueError, match="model: expected a TSModel, a plant or a mapping"):
        as_system(LooksLikeAPlant())


@pytest.mark.parametrize("field, value, match", [
    ("objective", ("z", "z"), "objective: duplicate names"),
    ("objective", (3,), "objective: channel names are non-empty strings"),
    ("bounds", [("effort", 1.0)], "bounds: expected a mapping"),
    ("bounds", {"effort": -1.0}, r"bounds: bound for 'effort' must be finite and > 0"),
    ("bounds", {"effort": "x"}, r"bounds: bound for 'effort' is not a number"),
    ("bounds", {"z": 1.0}, "bounds: \\['z'\\] are both objective and bounded"),
    ("form", "other", "form: expected one of"),
    ("structured", "yes", "structured: expected True or False"),
    ("relaxation", Tanaka(), r"relaxation: Tanaka\(\) needs form 'common'"),
    ("relaxation", "tanaka", "relaxation: expected a relaxation object"),
    ("lyapunov", "common", "lyapunov: expected a Lyapunov class object"),
    ("scaling", "auto", r"scaling: expected \(t, tu\)"),
    ("scaling", ((1.0, -1.0), (1.0,)), "scaling: every diagonal entry"),
    ("eps", -1e-5, "eps: must be finite and >= 0"),
    ("eps", float("nan"), "eps: must be finite"),
    ("peak", ("q",), r"peak: channel\(s\) \['q'\] are neither an objective nor a bounded channel"),
    ("peak", ("z", "z"), "peak: duplicate names"),
    ("input_bound", -1.0, "input_bound: every u_max must be finite and > 0"),
    ("input_bound", "x", "input_bound: expected a number"),
    ("initial_set", {"kind": "cube"}, "initial_set: expected one of the keys"),
    ("peak_beta", 0.0, "peak_beta: must be finite and > 0"),
    ("peak_dilation", (), "peak_dilation: every time scale must be finite and > 0"),
    ("peak_dilation", (1.0, -2.0), "peak_dilation: every time scale"),
    ("peak_steps", -1, "peak_steps: expected an integer >= 0"),
    ("peak_steps", 1.5, "peak_steps: expected an integer >= 0"),
    ("blend_samples", True, "blend_samples: expected an integer >= 0"),
    ("lmi_surfaces", 1, "lmi_surfaces: expected True or False"),
    ("text", 3, "text: expected a string"),
    ("extra", [1], "extra: expected a mapping"),
])
def test_specification_fields(field, value, match):
    """Every field is checked when the Specification is made, naming it."""
    with pytest.raises(ValueError, match=match):
        Specification(**{"objective": ("z",), field: value})


def test_specification_pairs():
    with pytest.raises(ValueError, match="structured: the eigenstructure"):
        Specification(form="common")
    with pytest.raises(ValueError, match="lyapunov: ParameterDependent.. covers H2 channels only"):
        Specification(lyapunov=ParameterDependent(), input_bound=1.0)
    with pytest.raises(ValueError, match="lyapunov: ParameterDependent.. X_k per rule needs form 'dilated'"):
        Specification(form="common", structured=False, lyapunov=ParameterDependent())
    s = Specification(form="common", structured=False, relaxation=Tanaka(), objective="z", bounds={"effort": 2},
                      peak_dilation=3, scaling=([1, 2], [4]))
    assert s.objective == ("z",) and s.bounds == {"effort": 2.0} and s.peak_dilation == (3.0,)
    assert s.scaling == ((1.0, 2.0), (4.0,)) and s.peak is None and s.channels == ("z", "effort")
    # a peak channel the model may make the objective (objective left to the model) is not refused here
    assert Specification(bounds={"effort": 1.0}, peak=("angle",)).peak == ("angle",)


def test_specification_arguments():
    """design(model, lam, spec): an analysis spec, a dict or another object for spec is a
    ValueError naming it; the spec's form and structure reach the problem (checked before
    any solve: bad lam)."""
    plant = MassSpring()
    with pytest.raises(ValueError, match="spec: form 'analysis' is not a design form"):
        design(plant, -10.0, Specification(objective=("z",), form="analysis"))
    with pytest.raises(ValueError, match="spec: expected a Specification, got dict"):
        design(plant, -10.0, {"objective": ("z",), "bounds": {}})
    with pytest.raises(ValueError, match="spec: expected a Specification, got int"):
        design(plant, -10.0, 3)
    with pytest.raises(ValueError, match="spec: expected a Specification, got tuple"):
        pdc_h2(plant, -10.0, ("z",))
    with pytest.raises(ValueError, match="lam"):
        design(plant, 1.0, Specification(objective=("z",), form="common", structured=False))
    with pytest.raises(TypeError):
        design(plant, -10.0, Specification(objective=("z",)), structured=False)  # options live in the spec
