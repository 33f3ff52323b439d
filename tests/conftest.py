import os

os.environ.setdefault("MPLBACKEND", "Agg")
# the premise-bounds disk cache (plants/_bounds.py) off: every test computes what it checks
# (tests/test_premise_bounds.py turns it on in a temporary folder)
os.environ.setdefault("TSFM_JAX_NO_CACHE", "1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

import tsfm_jax  # noqa: E402,F401
from tsfm_jax.control import placement_design  # noqa: E402
from tsfm_jax.plants import HalfCar, MassSpring  # noqa: E402


@pytest.fixture(scope="session")
def ms_placement():
    """Example 1 gains with lam = -10 assigned by pole placement (no cvxpy; exact surfaces)."""
    return placement_design(MassSpring().ts_model(), -10.0)


@pytest.fixture(scope="session")
def hc_placement():
    """Example 2 gains with lam = -10 assigned by pole placement (no cvxpy; exact surfaces)."""
    return placement_design(HalfCar().ts_model(), -10.0)


def pytest_collection_modifyitems(config, items):
    """Slow tests (`-m slow`) get a longer hang timeout than the fast set's (pyproject.toml:
    timeout = 900 s) unless they set their own with @pytest.mark.timeout."""
    for item in items:
        if item.get_closest_marker("slow") is not None and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(3600))
