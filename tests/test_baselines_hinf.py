"""Ref. [30] reconstruction: the H-infinity norm routine and the PDC H-infinity LMI."""

import numpy as np
import pytest

from tsfm_jax import TSModel
from tsfm_jax.baselines import hinf_norm, hinf_pdc
from tsfm_jax.plants import MassSpring
from tsfm_jax.synthesis import DesignError


def _grid_norm(A, B, C, w):
    n = A.shape[0]
    return max(np.linalg.svd(C @ np.linalg.solve(1j * wk * np.eye(n) - A, B), compute_uv=False)[0]
               for wk in w)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hinf_norm_matches_dense_frequency_sweep(seed):
    rng = np.random.default_rng(seed)
    n = 5
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n)
    B, C = rng.normal(size=(n, 2)), rng.normal(size=(3, n))
    g = hinf_norm(A, B, C)
    # the sweep is a lower bound that approaches the norm from below on a fine grid
    lo = _grid_norm(A, B, C, np.concatenate([[0.0], np.logspace(-3, 3, 20000)]))
    assert lo <= g * (1 + 1e-8)
    assert g <= lo * (1 + 1e-4)


def test_hinf_norm_of_first_order_lag():
    # 1/(s + a): H-inf norm 1/a at w = 0
    assert hinf_norm(np.array([[-4.0]]), np.array([[1.0]]), np.array([[1.0]])) == pytest.approx(0.25, rel=1e-8)


def test_hinf_pdc_mass_spring_is_verified():
    model = MassSpring().ts_model()
    d = hinf_pdc(model, "z")
    assert d.verified, d.worst
    assert d.K.shape == (model.r, model.m, model.n)
    # certified bound is an upper bound of every checked blended loop, and not vacuous
    assert d.worst["z"] <= d.g["z"] * (1 + 1e-6)
    assert d.worst["z"] > 0.3 * d.g["z"]


def test_hinf_pdc_unstabilizable_model_says_infeasible():
    # the unstable mode x1' = x1 is not reached by u: no stabilizing gain exists
    A = np.array([[[1.0, 0.0], [0.0, -1.0]]])
    model = TSModel(A=A, B1=np.array([[[0.0], [1.0]]]), B2=np.ones((1, 2, 1)),
                    C=np.eye(2)[None], D=np.zeros((1, 2, 1)))
    with pytest.raises(DesignError, match="infeasible"):
        hinf_pdc(model, "z")


def test_hinf_pdc_tighter_bound_costs_objective():
    model = MassSpring().ts_model()
    loose = hinf_pdc(model, "z1", bounds={"z2": 1.0})
    tight = hinf_pdc(model, "z1", bounds={"z2": 0.1})
    assert loose.verified and tight.verified
    assert tight.g["z1"] >= loose.g["z1"] * (1 - 1e-6)
    assert tight.worst["z2"] <= 0.1 * (1 + 1e-6)


def test_hinf_certificate_checks_its_lmi_margins():
    """The ref. [30] reconstruction goes through the design layer's certify path: its relaxed
    bounded-real blocks are re-checked on the unscaled point with Y_j := K_j X (by hand here),
    and a point that breaks them is not verified, with the reason named."""
    import dataclasses

    from tsfm_jax.baselines.hinf import brl_margin
    from tsfm_jax.synthesis import as_system, certificate

    model = MassSpring().ts_model()
    d = hinf_pdc(model, "z")
    sys = as_system(model)
    g = d.g["z"]
    B2, C, D = sys.channel("z")

    def block(i, j):
        AX = (sys.A[i] + sys.B1[i] @ d.K[j]) @ d.X
        CX = (C[i] + D[i] @ d.K[j]) @ d.X
        return np.block([[AX + AX.T, B2[i], CX.T], [B2[i].T, -g * np.eye(1), np.zeros((1, 2))],
                         [CX, np.zeros((2, 1)), -g * np.eye(2)]])

    for i in range(sys.r):
        for j in range(i, sys.r):
            M = block(i, i) if i == j else block(i, j) + block(j, i)
            Dg = np.diag(1 / np.sqrt(np.abs(np.diag(M))))
            assert np.linalg.eigvalsh(Dg @ M @ Dg).max() < 0
    assert d.certificate.channels["z"].lmi_margin > 0 and d.certificate.stability_over == "grid"
    # the same path with the level halved: the blocks are indefinite, and it says so
    assert brl_margin(sys, d.K, d.X, "z", 0.5 * g) < 0
    half = certificate(sys, d.K, {"z": 0.5 * g}, {"z": (brl_margin(sys, d.K, d.X, "z", 0.5 * g), None, None)},
                       d.certificate.solver, pairs=False, norm="hinf", norm_fn=hinf_norm, n_random=8)
    assert not half.verified
    assert any("LMI block is not definite" in r for r in half.reasons)
    assert any("H-infinity norm" in r and "above gamma" in r for r in half.reasons)
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.certificate.abscissa = 0.0
