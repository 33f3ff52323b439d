"""The flat public face: `tsfm_jax.__all__` is exactly the list of docs/api.md, every name
resolves to the object of its layer, and `import tsfm_jax` stays light."""

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import tsfm_jax as tj

API = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def documented() -> list[str]:
    return re.findall(r"^- `tj\.(\w+)`", API.read_text(), flags=re.M)


def test_all_is_exactly_the_documented_list():
    names = documented()
    assert len(names) == len(set(names)) and len(tj.__all__) == len(set(tj.__all__))
    assert set(tj.__all__) == set(names), (set(tj.__all__) ^ set(names))
    assert {"design", "simulate", "sweep", "refine", "Design", "Specification", "SimConfig",
            "AbstractPlant", "Parameter", "Premise", "SectorSpec", "Channel"} <= set(names)


# where each name is defined (an independent statement of the layers, not read from tsfm_jax)
HOMES = {
    "design": "tsfm_jax.synthesis.algorithm", "Design": "tsfm_jax.synthesis._result",
    "Specification": "tsfm_jax.synthesis._specification", "simulate": "tsfm_jax.sim.closed_loop",
    "sweep": "tsfm_jax.sim.sweep", "SimConfig": "tsfm_jax.sim.config", "make_config": "tsfm_jax.sim.config",
    "metrics": "tsfm_jax.sim.metrics", "sample_load_cases": "tsfm_jax.sim.sweep",
    "refine": "tsfm_jax.refinement.api", "tune": "tsfm_jax.refinement.tuning",
    "SimResult": "tsfm_jax.core.result", "Status": "tsfm_jax.core.result",
    "ChainGenerator": "tsfm_jax.core.reference", "Sinusoid": "tsfm_jax.core.reference",
    "InitialSet": "tsfm_jax.core.initial_set",
    "AbstractPlant": "tsfm_jax.plants._base", "Parameter": "tsfm_jax.plants._base",
    "Premise": "tsfm_jax.fuzzy.sector", "SectorSpec": "tsfm_jax.fuzzy.sector", "Channel": "tsfm_jax.fuzzy._model",
    "TSModel": "tsfm_jax.fuzzy._model", "HalfCar": "tsfm_jax.plants.half_car",
    "MassSpring": "tsfm_jax.plants.mass_spring", "InvertedPendulum": "tsfm_jax.plants.inverted_pendulum",
}


@pytest.mark.parametrize("name", sorted(tj.__all__))
def test_every_name_resolves_to_its_layer(name):
    obj = getattr(tj, name)
    assert name in dir(tj)
    if name in HOMES:
        assert obj is getattr(importlib.import_module(HOMES[name]), name)
    else:  # a name added later (solver and law classes): defined inside the package
        assert getattr(obj, "__module__", "").startswith("tsfm_jax."), obj


def test_no_public_name_is_also_a_package_or_module():
    """One meaning per name: `tj.design` is the function of the package tsfm_jax.synthesis,
    `tj.refine` that of tsfm_jax.refinement; no name of `__all__` is also a module of
    tsfm_jax, so importing any layer leaves every top-level name what it was."""
    import pkgutil

    import tsfm_jax.refinement.recertify  # noqa: F401
    import tsfm_jax.synthesis.certify  # noqa: F401
    from tsfm_jax.refinement import refine
    from tsfm_jax.synthesis import Design, design

    modules = {m.name for m in pkgutil.iter_modules([str(Path(tj.__file__).parent)])}
    assert {"synthesis", "refinement", "sim", "control"} <= modules
    clashes = sorted(set(tj.__all__) & modules)
    assert clashes == []
    assert tj.design is design and tj.refine is refine and tj.Design is Design
    assert not hasattr(tj, "_FlatFace") and type(tj) is type(sys)
    with pytest.raises(AttributeError, match="no_such_name"):
        tj.no_such_name  # noqa: B018


def test_import_is_light_and_configures_float64():
    code = ("import sys, tsfm_jax, jax; heavy = [m for m in ('cvxpy', 'diffrax', 'optax', 'scipy.optimize') "
            "if m in sys.modules]; print(heavy, jax.config.jax_enable_x64)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    assert out == "[] True", out
