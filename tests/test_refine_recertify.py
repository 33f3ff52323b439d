"""Re-certification of MOVED gains: gains re-built from changed free entries (H_j, L_j, F_j;
eqs. (49)-(50)) keep Lemma 3, get new exact surfaces and a new certificate, checked here
independently (tests/_reference.py: SciPy Lyapunov H2 norms, the analysis LMI re-derived on
the returned X, NumPy singular values), and a moved design that breaks a bounded channel is
not verified."""

import _reference as ref
import numpy as np
import pytest

from tsfm_jax.plants import MassSpring
from tsfm_jax.refinement import refined_design
from tsfm_jax.synthesis import Design, design


@pytest.fixture(scope="module")
def base():
    plant = MassSpring()
    return plant.ts_model(), design(plant, -10.0, plant.design_spec())


def moved(d, dH=0.0, dL=0.0, dF=0.0, F_factor=1.0, seed=0):
    """(K, G, Y, H, L, F) from relatively perturbed free entries: G = [M H, L], Y = [N H, F]."""
    rng = np.random.default_rng(seed)
    H = d.H * (1 + dH * rng.standard_normal(d.H.shape))
    L = d.L * (1 + dL * rng.standard_normal(d.L.shape))
    F = F_factor * d.F * (1 + dF * rng.standard_normal(d.F.shape))
    G = np.concatenate([d.M @ H, L], axis=2)
    Y = np.concatenate([d.N @ H, F], axis=2)
    K = np.einsum("rmn,rnk->rmk", Y, np.linalg.inv(G))
    return K, G, Y, H, L, F


def test_moved_gains_are_recertified(base, tmp_path):
    model, d = base
    K, G, Y, H, L, F = moved(d, 0.1, 0.1, 0.1)
    assert np.max(np.abs(K - d.K)) > 1e-2 * np.max(np.abs(d.K))  # really moved
    assert ref.lemma3_holds(model, K, d.lam)  # the structure keeps lambda for any free entries
    r = refined_design(model, d, K, G, Y, H, L, F)
    np.testing.assert_array_equal(r.K, K)
    assert r.verified and set(r.X) == set(r.gamma) == {"z", "effort"}
    assert r.gamma != d.gamma  # a new certificate, not the old numbers
    assert ref.surfaces_ok(model, r.K, r.S, d.lam)
    for c, g in r.gamma.items():
        assert ref.true_worst_h2(model, r.K, c) <= g * (1 + 1e-6), c
        assert ref.analysis_lmi_certifies(model, r.K, r.X[c], g, c), c
    assert r.gamma["effort"] <= 1.0
    B1 = ref.arrays(model)["B1"]
    np.testing.assert_allclose(np.einsum("rmn,rnk->rmk", r.S_lmi, B1), np.ones((4, 1, 1)), atol=1e-6)
    r.to_json(tmp_path / "r.json")
    back = Design.from_json(tmp_path / "r.json")
    np.testing.assert_array_equal(back.K, r.K)
    np.testing.assert_allclose(back.X["z"], r.X["z"])
    assert back.verified and back.gamma == r.gamma


def test_moved_gains_that_break_a_bound_are_not_verified(base):
    """F tripled: more effort. The true squared H2 norm of the effort channel exceeds its
    bound 1 (SciPy), so whatever the analysis LMI returns, the design must not verify."""
    model, d = base
    K, G, Y, H, L, F = moved(d, F_factor=3.0)
    assert ref.lemma3_holds(model, K, d.lam)
    assert ref.true_worst_h2(model, K, "effort") > 1.0
    r = refined_design(model, d, K, G, Y, H, L, F)
    assert not r.verified
    assert r.gamma["effort"] >= ref.true_worst_h2(model, K, "effort") * (1 - 1e-6)


def test_refined_gains_without_an_analysis_point_come_back_unverified(monkeypatch):
    """When the analysis LMI of the refined gains has no point (infeasible), refinement
    returns the gains with an unverified certificate that says so, instead of failing."""
    from tsfm_jax.plants import MassSpring
    from tsfm_jax.refinement import recertify as rc
    from tsfm_jax.synthesis import DesignError, design

    plant = MassSpring()
    d = design(plant, -10.0, plant.design_spec())
    assert d.verified

    def no_point(*a, **k):
        raise DesignError("infeasible: analysis of fixed gains, channel z (test)")

    monkeypatch.setattr(rc, "certify_fixed", no_point)
    new = rc.refined_design(plant.ts_model(), d, d.K, d.G, d.Y, d.H, d.L, d.F)
    assert not new.verified
    assert any("found no point" in r and "infeasible" in r for r in new.reasons)
    assert not any(r.startswith("stability") for r in new.reasons)  # the loops themselves are stable
    np.testing.assert_array_equal(new.K, d.K)
