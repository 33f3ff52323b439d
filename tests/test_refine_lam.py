"""Lambda as a trainable parameter (refinement/lam.py): M_j(lambda) = -(A_j - lambda I)^-1 B1_j N_j
equals the design's M_j at lambda0; Lemma 3 at every trained lambda (NumPy singular values);
the box stays; d K / d u against central differences; bad boxes; the NumPy re-derivation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_refine_params import LAM, small_model

from tsfm_jax.plants import InvertedPendulum
from tsfm_jax.refinement import FreeEntries, TunedEntries, TunedParametrization
from tsfm_jax.refinement.lam import check_box, default_box, open_loop_real_eigenvalues, rederive
from tsfm_jax.synthesis import Specification, design, null_basis


@pytest.fixture(scope="module")
def setup():
    model = small_model()
    d = design(model, LAM, Specification(objective="z", lmi_surfaces=False))
    return model, d, TunedParametrization.from_design(d, model, *[np.asarray(v) for v in d.spec.scaling])


def lemma3_multiplicity(A, B1, K, lam, rtol=1e-8):
    n = A.shape[-1]
    out = []
    for j in range(A.shape[0]):
        s = np.linalg.svd(A[j] + B1[j] @ K[j] - lam * np.eye(n), compute_uv=False)
        out.append(int(np.sum(s / max(s[0], 1.0) <= rtol)))
    return out


def test_start_is_the_design(setup):
    model, d, p = setup
    th = p.init()
    assert float(p.lam(th)) == pytest.approx(LAM, rel=1e-12)
    M, N = p.bases(th)
    np.testing.assert_allclose(np.asarray(M), d.M, atol=1e-10 * np.abs(d.M).max())
    np.testing.assert_allclose(np.asarray(p.gains(th)), d.K, rtol=1e-8, atol=1e-8 * np.abs(d.K).max())


def test_lemma3_at_every_trained_lambda(setup):
    model, d, p = setup
    A, B1 = np.asarray(model.A), np.asarray(model.B1)
    th0 = p.init()
    for s, u in enumerate((-3.0, -0.7, 0.4, 2.5)):
        ks = jax.random.split(jax.random.PRNGKey(s), 3)
        free = FreeEntries(*(0.2 * jax.random.normal(k, x.shape) for k, x in
                             zip(ks, (th0.free.dH, th0.free.dL, th0.free.dF), strict=True)))
        th = TunedEntries(free, jnp.asarray(u))
        lam = float(p.lam(th))
        assert p.lo < lam < p.hi and abs(lam - LAM) > 1e-3
        K = np.asarray(p.gains(th))
        assert lemma3_multiplicity(A, B1, K, lam) == [model.m] * model.r
        # the NumPy design layer re-derives the same gains at that lambda
        H, L, F = (np.asarray(x) for x in p.free(th))
        M_jax, N0 = p.bases(th)
        M, N, H2, K2, G2, Y2, err = rederive(d, model, lam, H, L, F, M_jax, N0)
        assert err < 1e-9
        np.testing.assert_allclose(K2, K, rtol=1e-7, atol=1e-8 * np.abs(K).max())
        M_ref, _ = null_basis(A, B1, lam)
        np.testing.assert_allclose(M, M_ref)


def test_gain_derivative_in_lambda_matches_central_differences(setup):
    model, d, p = setup
    th = p.init()
    w = jax.random.normal(jax.random.PRNGKey(3), d.K.shape)

    def f(u):
        return jnp.sum(w * p.gains(TunedEntries(th.free, u)))

    g = float(jax.grad(f)(th.u))
    h = 1e-5
    fd = (float(f(th.u + h)) - float(f(th.u - h))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-6)


def test_bad_boxes():
    plant = InvertedPendulum()
    A = np.asarray(plant.ts_model().A)
    eig = open_loop_real_eigenvalues(A)
    e = float(eig[eig < 0].min())  # a stable open-loop eigenvalue of some rule
    with pytest.raises(ValueError, match=r"box: .* contains the open-loop eigenvalue"):
        check_box((e - 1.0, e + 0.01), A, e - 0.5)
    with pytest.raises(ValueError, match="box: need finite lo < hi < 0"):
        check_box((-2.0, 1.0), A, -1.0)
    with pytest.raises(ValueError, match="box: need finite lo < hi < 0"):
        check_box((-1.0, -2.0), A, -1.5)
    with pytest.raises(ValueError, match="does not contain the design's lambda"):
        check_box((-3.0, -2.0), A, -1.0)
    lo, hi = default_box(A, -4.0)  # -4 lies between the rules' eigenvalues -4.34 and -3.90
    assert lo < -4.0 < hi and not np.any((eig >= lo) & (eig <= hi))
    assert check_box((lo, hi), A, -4.0) == (lo, hi)


def test_refine_refuses_a_bad_box_before_any_solve():
    """refine(lam=TrainLam(box=...)) checks the box first (ValueError naming `box`); a
    TrainLam refuses a box that is not lo < hi < 0 when it is built."""
    from tsfm_jax.refinement import TrainLam, refine
    from tsfm_jax.synthesis import Certificate, Design, Gains, Specification

    plant = InvertedPendulum()
    m = plant.ts_model()
    r, n, k = m.r, m.n, m.m
    z = np.zeros
    M, N = null_basis(np.asarray(m.A), np.asarray(m.B1), -4.0)
    H, L, F = np.tile(np.eye(k), (r, 1, 1)), np.ones((r, n, n - k)), z((r, k, n - k))
    G = np.concatenate([M @ H, L], axis=-1)  # a consistent structure (the gains need not be good)
    gains = Gains(lam=-4.0, K=z((r, k, n)), S=z((r, k, n)), G=G, Y=z((r, k, n)), M=M, N=N, H=H, L=L, F=F)
    d = Design(spec=Specification(objective=("angle",)), gains=gains, certificate=Certificate.uncertified("test"))
    with pytest.raises(ValueError, match="box: need finite lo < hi < 0"):
        TrainLam(box=(-4.0, 1.0))
    with pytest.raises(ValueError, match="lam: expected None or a TrainLam"):
        refine(plant, d, lam=(-4.2, -3.95), progress=False)
    with pytest.raises(ValueError, match="box: .* contains the open-loop eigenvalue"):
        refine(plant, d, lam=TrainLam(box=(-10.0, -1.0)), progress=False)
