"""The deprecated spellings of `make_law` (string switch / form, eps=, margin=, eta=): each
warns through the alias table, naming the new spelling and the removal release, and gives
the same law (leaf by leaf, and the same input at a state) as the new spelling."""

import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax._aliases import ALIASES, REMOVAL
from tsfm_jax.control import Blended, BoundaryLayer, ExactSwitch, LemmaOneGain, PerRule, make_law
from tsfm_jax.plants import MassSpring


def _check(d, old_kw: dict, new_kw: dict, alias: str, kind: str = "smc"):
    row = ALIASES[("make_law", alias)]
    with pytest.warns(DeprecationWarning) as rec:
        old = make_law(kind, d, **old_kw)
    msgs = [str(w.message) for w in rec if issubclass(w.category, DeprecationWarning)]
    assert any(row.new in m and REMOVAL in m and alias in m for m in msgs), msgs
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new spelling does not warn
        new = make_law(kind, d, **new_kw)
    assert type(old) is type(new) and eqx.tree_equal(old, new)
    p, x = MassSpring(), jnp.array([0.3, -0.1, 0.2, 0.05])
    bo, bn = old.bind(p), new.bind(p)
    np.testing.assert_array_equal(bo(0.0, x, bo.init_aux(0.0, x)).u, bn(0.0, x, bn.init_aux(0.0, x)).u)


def test_switch_boundary_string(ms_placement):
    _check(ms_placement, {"switch": "boundary"}, {"switch": BoundaryLayer()}, "switch='boundary'")


def test_switch_exact_string(ms_placement):
    _check(ms_placement, {"switch": "exact"}, {"switch": ExactSwitch()}, "switch='exact'")


def test_form_rule_string(ms_placement):
    _check(ms_placement, {"form": "rule"}, {"form": PerRule()}, "form='rule'")


def test_form_blended_string(ms_placement):
    _check(ms_placement, {"form": "blended"}, {"form": Blended()}, "form='blended'")


def test_eps_keyword(ms_placement):
    _check(ms_placement, {"eps": 0.05}, {"switch": BoundaryLayer(0.05)}, "eps")
    _check(ms_placement, {"eps": 0.05}, {"switch": BoundaryLayer(0.05)}, "eps", kind="tracking")


def test_margin_keyword(ms_placement):
    _check(ms_placement, {"margin": 0.3}, {"gain": LemmaOneGain(margin=0.3)}, "margin")


def test_eta_keyword(ms_placement):
    _check(ms_placement, {"eta": 0.2}, {"gain": LemmaOneGain(floor=0.2)}, "eta")
    _check(ms_placement, {"margin": 0.3, "eta": 0.2}, {"gain": LemmaOneGain(margin=0.3, floor=0.2)}, "eta")


def test_every_law_alias_has_a_test():
    tested = {"switch='boundary'", "switch='exact'", "form='rule'", "form='blended'", "eps", "margin", "eta"}
    assert {old for (where, old) in ALIASES if where == "make_law"} == tested


def test_old_and_new_spelling_together_is_an_error(ms_placement):
    with pytest.warns(DeprecationWarning), pytest.raises(TypeError, match="eps"):
        make_law("smc", ms_placement, eps=0.05, switch=ExactSwitch())
    with pytest.warns(DeprecationWarning), pytest.raises(TypeError, match="gain"):
        make_law("smc", ms_placement, margin=0.2, gain=LemmaOneGain())
    with pytest.raises(ValueError, match="switch"):  # an unknown string is an error, not an alias
        make_law("smc", ms_placement, switch="sign")
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="eps"):  # the value is checked as before
        make_law("smc", ms_placement, eps=0.0)


@pytest.mark.parametrize("where, old", [("tsfm_jax.control", "gains_from_free"), ("tsfm_jax.control", "surface_residual"),
                                        ("tsfm_jax.refine", "lam_residuals"), ("tsfm_jax.refine", "pair_h2sq")])
def test_jax_twins_old_names_warn_and_are_the_jax_functions(where, old):
    """One name, one meaning: the JAX twins are *_jax; their old names warn and give them."""
    import importlib

    mod = importlib.import_module(where)
    new = {"pair_h2sq": "pair_h2_squared_jax"}.get(old, f"{old}_jax")
    with pytest.warns(DeprecationWarning, match=f"{old!r} is deprecated, use {new!r}"):
        got = getattr(mod, old)
    assert got is getattr(mod, new)
    assert not hasattr(mod, "no_such_name")  # other names still raise AttributeError
