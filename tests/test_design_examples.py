"""The paper's Example 1 (eq. (82)) and Example 2 (eqs. (83)-(84)) designs verify, checked
independently: squared H2 norms from SciPy Lyapunov solves over every rule pair and a
blended grid (tests/_reference.py), Lemma 3 and the surfaces by NumPy linear algebra.

The gammas are NOT the paper's (13.4741, 2.7982, 7.71): see tsfm_jax/synthesis/algorithm.py
for the specification each uses and why they differ."""

import _reference as ref
import numpy as np
import pytest

from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.synthesis import Specification, design, design_sweep


def _check(d, model, lam):
    assert d.verified and d.lam == lam
    assert ref.lemma3_holds(model, d.K, lam) and ref.surfaces_ok(model, d.K, d.S, lam)
    for c, g in d.gamma.items():
        worst = ref.true_worst_h2(model, d.K, c)
        assert worst <= g * (1 + 1e-6), (c, worst, g)
        assert worst > 1e-2 * g, (c, worst, g)  # a bound, not a vacuous one


def test_example1_one_channel():
    model = MassSpring().ts_model()
    d = design(MassSpring(), -10.0, Specification(objective="z"))
    _check(d, model, -10.0)
    # D = 0 in Example 1 (no input weight): the H2 problem is a cheap-control one, so
    # the optimizer drives the n - m free poles far left; the gains are large
    assert np.abs(d.K).max() > 1e3


def test_example1_bounded_channel():
    model = MassSpring().ts_model()
    d = design(MassSpring(), -10.0, Specification(objective="z1", bounds={"z2": 2.5891}))
    _check(d, model, -10.0)
    assert set(d.gamma) == {"z1", "z2"} and d.gamma["z2"] <= 2.5891 * (1 + 1e-6)


def test_example1_lambda_trades_off():
    """With the effort bounded, a faster sliding pole costs H2 performance (lambda = -10
    forces effort into the loop): gamma_z(-10) > gamma_z(-2), measured 7.09 vs 1.18; each
    design places its own lambda (the sweep does not return one design twice)."""
    model = MassSpring().ts_model()
    ds = design_sweep(MassSpring(), [-10.0, -2.0], Specification(objective="z", bounds={"effort": 1.0},
                                                                  lmi_surfaces=False))
    for d, lam in zip(ds, [-10.0, -2.0], strict=True):
        _check(d, model, lam)
        assert d.gamma["effort"] <= 1.0 * (1 + 1e-6)
    assert not ref.lemma3_holds(model, ds[0].K, -2.0) and not ref.lemma3_holds(model, ds[1].K, -10.0)
    assert ds[0].gamma["z"] > 2 * ds[1].gamma["z"]
    # the true norms trade off too, not only the bounds
    assert ref.true_worst_h2(model, ds[0].K, "z") > ref.true_worst_h2(model, ds[1].K, "z")


@pytest.mark.slow
def test_example2_ride_and_constraint():
    model = HalfCar().ts_model()
    d = design(HalfCar(), -30.0, Specification(objective=("ride", "constraint"), lmi_surfaces=False, blend_samples=8))
    _check(d, model, -30.0)
