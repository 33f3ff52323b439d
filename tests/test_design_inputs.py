"""Bad input: a ValueError naming the argument, raised before any solver runs."""

import cvxpy as cp
import numpy as np
import pytest

from tsfm_jax.design import DesignProblem, design
from tsfm_jax.plants import MassSpring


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
    with pytest.raises(ValueError, match="channels: no channel named 'w'"):
        design(MassSpring(), -10.0, "w")
    with pytest.raises(ValueError, match="bounds: no channel named 'q'"):
        design(MassSpring(), -10.0, "z1", {"q": 1.0})
    with pytest.raises(ValueError, match="bounds: bound for 'z2' must be finite and > 0"):
        design(MassSpring(), -10.0, "z1", {"z2": -1.0})
    with pytest.raises(ValueError, match="channels: the model has several channels"):
        design(MassSpring(), -10.0)
    with pytest.raises(ValueError, match="both objective and bounded"):
        design(MassSpring(), -10.0, "z1", {"z1": 1.0})


def test_options_and_problem_mismatch():
    with pytest.raises(ValueError, match="solver: expected a solver object .* unknown name 'mosek'"):
        design(_sys(), -1.0, solver="mosek")
    with pytest.raises(ValueError, match="solver: expected a solver object .* got int"):
        design(_sys(), -1.0, solver=3)
    with pytest.raises(ValueError, match="form: expected"):
        design(_sys(), -1.0, form="other")
    with pytest.raises(ValueError, match="structured: the eigenstructure"):
        design(_sys(), -1.0, form="common")
    with pytest.raises(ValueError, match="relaxed:"):
        design(_sys(), -1.0, relaxed=True)
    prob = DesignProblem(MassSpring().ts_model(), ("z",))
    with pytest.raises(ValueError, match="problem: was built for objective"):
        design(MassSpring(), -10.0, "z1", problem=prob)
    with pytest.raises(ValueError, match="problem: was built for a different model"):
        design(_sys(), -1.0, problem=prob)


def test_one_system_type():
    """TSModel.to_system(), a plant and a plain mapping give the same validated System;
    duck-typed look-alikes are refused (isinstance, not hasattr)."""
    from tsfm_jax.design import System, as_system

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


def test_specification_arguments():
    """design(model, lam, spec): the spec gives the objective, bounds, form, structured,
    relaxed and eps; a keyword that disagrees with it, an objective / bounds beside it, an
    analysis spec or a malformed dict is a ValueError naming the argument."""
    from tsfm_jax.design import Specification

    plant, spec = MassSpring(), MassSpring().design_spec()
    for kw, match in (({"form": "common"}, "form: 'common' disagrees with the spec's form 'dilated'"),
                      ({"structured": False}, "structured: False disagrees"),
                      ({"bounds": {"effort": 2.0}}, "spec: given together with objective / bounds")):
        with pytest.raises(ValueError, match=match):
            design(plant, -10.0, spec, **kw)
    with pytest.raises(ValueError, match="spec: form 'analysis' is not a design form"):
        design(plant, -10.0, Specification(objective=("z",), form="analysis"))
    with pytest.raises(ValueError, match="got a specification both as the objective argument and as spec="):
        design(plant, -10.0, spec, spec=spec)
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match=r"spec: unknown key\(s\) \['bound'\]"):
        design(plant, -10.0, {"channels": "z", "bound": {}})
    with pytest.raises(ValueError, match="spec: expected a Specification, got int"):
        design(plant, -10.0, spec=3)
    with pytest.raises(TypeError, match="got both 'channels' \\(deprecated\\) and 'objective'"):
        design(plant, -10.0, "z", channels="z")
    # a spec's form and structure reach the problem (checked before any solve: bad lam)
    with pytest.raises(ValueError, match="lam"):
        design(plant, 1.0, Specification(objective=("z",), form="common", structured=False))
