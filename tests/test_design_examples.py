"""The paper's Example 1 (eq. (82)) and Example 2 (eqs. (83)-(84)) designs verify.

The gammas are NOT the paper's (13.4741, 2.7982, 7.71): see tsfm_jax/design/algorithm.py
for the specification each uses and why they differ."""

import numpy as np
import pytest

from tsfm_jax.design import design, design_sweep
from tsfm_jax.plants import HalfCar, MassSpring


def _true_worst(d, c):
    return max(d.checks["h2"][c]["worst_pair"], d.checks["h2"][c]["worst_blend"])


def test_example1_one_channel():
    d = design(MassSpring(), -10.0, "z")
    assert d.verified and d.checks["eig"]["ok"]
    assert _true_worst(d, "z") <= d.gamma["z"]
    assert max(d.checks["sliding"]["exact_residual_rel"]) < 1e-9
    # D = 0 in Example 1 (no input weight): the H2 problem is a cheap-control one, so
    # the optimizer drives the n - m free poles far left; the gains are large
    assert np.abs(d.K).max() > 1e3


def test_example1_bounded_channel():
    d = design(MassSpring(), -10.0, "z1", {"z2": 2.5891})
    assert d.verified
    assert d.gamma["z2"] <= 2.5891 * (1 + 1e-6)
    assert _true_worst(d, "z1") <= d.gamma["z1"] and _true_worst(d, "z2") <= d.gamma["z2"]


def test_example1_lambda_trades_off():
    ds = design_sweep(MassSpring(), [-10.0, -2.0], "z", with_sliding_lmi=False)
    assert all(d.verified for d in ds)
    for d in ds:
        assert d.checks["eig"]["ok"]


@pytest.mark.slow
def test_example2_ride_and_constraint():
    d = design(HalfCar(), -30.0, ["ride", "constraint"], with_sliding_lmi=False, n_random=8)
    assert d.verified, (d.status, d.checks["lmi"])
    assert d.checks["eig"]["ok"]
    for c in ("ride", "constraint"):
        assert _true_worst(d, c) <= d.gamma[c]
