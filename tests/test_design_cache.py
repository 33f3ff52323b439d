"""`design` keeps the compiled SDP of recent (model data, specification) pairs
(synthesis/algorithm.py `_PROBLEMS`): a second design of the same pair builds and compiles
nothing and returns exactly what a fresh build returns; other data build anew."""

from __future__ import annotations

import _reference as ref
import numpy as np
import pytest

from tsfm_jax.synthesis import Specification, algorithm, clear_design_cache, design


def _model(a=1.0):
    """The two-rule model (tests/_reference.py) with channels x1 and u."""
    return {**ref.two_rule_model(a), "channels": {"x1": ((0,), (0,)), "u": ((1,), (0,))}}


def _same(d1, d2):
    np.testing.assert_array_equal(d1.K, d2.K)
    np.testing.assert_array_equal(d1.S, d2.S)
    assert d1.gamma == d2.gamma and d1.verified == d2.verified and d1.reasons == d2.reasons
    assert d1.spec == d2.spec
    assert {c: ch.bound for c, ch in d1.certificate.channels.items()} == {c: ch.bound for c, ch in d2.certificate.channels.items()}


@pytest.fixture(autouse=True)
def _fresh_cache():
    clear_design_cache()
    yield
    clear_design_cache()


def test_a_second_design_reuses_the_compiled_sdp_and_returns_the_same_numbers(monkeypatch):
    spec = Specification(objective="x1", bounds={"u": 0.5}, blend_samples=4)
    d1 = design(_model(), -3.0, spec)
    assert d1.seconds["recompiled"] is True and len(algorithm._PROBLEMS) == 1
    built = []
    monkeypatch.setattr(algorithm, "DesignProblem",
                        lambda *a, **k: built.append(1) or pytest.fail("built again"))
    d2 = design(_model(), -3.0, spec)
    assert not built and d2.seconds["recompiled"] is False
    _same(d1, d2)
    # another lam and another bound value: the same compiled problem, the numbers of a fresh build
    d3 = design(_model(), -4.0, Specification(objective="x1", bounds={"u": 0.6}, blend_samples=4))
    assert d3.seconds["recompiled"] is False and not built
    monkeypatch.undo()
    clear_design_cache()
    d4 = design(_model(), -4.0, Specification(objective="x1", bounds={"u": 0.6}, blend_samples=4))
    assert d4.seconds["recompiled"] is True
    _same(d3, d4)
    assert d3.gamma["x1"] != d1.gamma["x1"]


def test_changed_model_data_or_structure_build_anew_and_the_cache_is_bounded():
    spec = Specification(objective="x1", bounds={"u": 0.5}, blend_samples=4)
    design(_model(), -3.0, spec)
    m = _model()
    m["A"][0, 1, 0] = 1.5  # the same shapes, other numbers
    assert design(m, -3.0, spec).seconds["recompiled"] is True
    # another bounded channel set is another structure
    assert design(_model(), -3.0, Specification(objective="x1", blend_samples=4)).seconds["recompiled"] is True
    assert len(algorithm._PROBLEMS) == 3
    for k in range(algorithm.DESIGN_CACHE_SIZE + 2):
        design(_model(1.0 + 0.1 * (k + 1)), -3.0, spec)
    assert len(algorithm._PROBLEMS) == algorithm.DESIGN_CACHE_SIZE
