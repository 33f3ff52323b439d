"""The region-of-validity certificate (synthesis/region.py) against independent numbers: face
margins from a NumPy eigen-decomposition of X, the reachable set of a 1-rule linear model
from its controllability Gramian, a dropped face caught, the simulated cross-check on the
pendulum at a small size, and the bad inputs (ValueError before any solve)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.core.region import Disturbance, Faces, RegionRequest
from tsfm_jax.plants.half_car import HalfCar
from tsfm_jax.plants.inverted_pendulum import InvertedPendulum
from tsfm_jax.synthesis import design
from tsfm_jax.synthesis.region import certify_region, region_check, region_faces, scaled_set

BOX = InitialSet.box([-0.1, -0.1], [0.1, 0.1])


@pytest.fixture(scope="module")
def pendulum():
    p = InvertedPendulum()
    return p, design(p, p.default_lam())


@pytest.fixture(scope="module")
def pend_cert(pendulum):
    p, d = pendulum
    return certify_region(p, d.K, RegionRequest(BOX, Disturbance(1.0, "peak")))


def test_faces_of_the_pendulum_region():
    f = region_faces(InvertedPendulum(theta_max=0.4))
    np.testing.assert_array_equal(f.a, [[1.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_array_equal(f.b, [0.4, 0.4])
    assert f.names == ("theta <= 0.4", "theta >= -0.4")


def test_face_margins_against_numpy_eigen(pend_cert):
    """max over {x' X^-1 x <= 1} of a' x, from the eigen-decomposition X = U diag(l) U':
    x = U sqrt(l) y, |y| <= 1, so the maximum is |sqrt(l) U' a|; and a boundary point
    attains it."""
    c = pend_cert
    lam, U = np.linalg.eigh(c.X)
    for a, b, r in zip(c.faces.a, c.faces.b, c.face_ratios, strict=True):
        y = np.sqrt(lam) * (U.T @ a)
        assert r == pytest.approx(np.linalg.norm(y) / b, rel=1e-10)
        x = U @ (np.sqrt(lam) * y / np.linalg.norm(y))  # the maximizer, on the boundary
        assert x @ np.linalg.solve(c.X, x) == pytest.approx(1.0, rel=1e-10)
        assert a @ x == pytest.approx(np.linalg.norm(y), rel=1e-10)
    assert c.verified, c.reasons
    # the vertices' values re-derived by an explicit inverse
    Xi = np.linalg.inv(c.X)
    np.testing.assert_allclose(c.set_values, [v @ Xi @ v for v in BOX.vertices], rtol=1e-9)


def test_reachable_set_of_a_linear_model_is_its_gramian():
    """x' = A x + B w from x(0) = 0, ||w||_2 <= W: the reachable set is {x' Wc^-1 x <= W^2}
    (Wc the controllability Gramian), so the largest W keeping a' x <= b is
    b / sqrt(a' Wc a); the bisection of the certified size must find it."""
    A = np.array([[0.0, 1.0], [-2.0, -1.5]])
    B = np.array([[0.0], [1.0]])
    model = {"A": A, "B1": np.array([[0.0], [1.0]]), "B2": B, "C": np.eye(2), "D": np.zeros((2, 1))}
    a = np.array([[1.0, 0.0], [-1.0, 0.0], [0.3, 1.0]])
    Wc = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    reach = np.sqrt(np.einsum("ln,nm,lm->l", a, Wc, a))
    tiny = InitialSet.box([0.0, 0.0], [0.0, 0.0])  # x(0) = 0
    for l in range(3):  # each face in turn the binding one (a dropped face changes the answer)
        b = np.where(np.arange(3) == l, 1.0, 2.0) * reach
        faces = Faces(a, b, ("a", "b", "c"))
        cert = certify_region(model, np.zeros((1, 1, 2)), RegionRequest(tiny, Disturbance(0.1)), faces=faces)
        assert cert.verified, cert.reasons
        assert cert.largest_disturbance == pytest.approx(1.0, rel=2e-3)
    expect = 1.0
    # just above the Gramian's figure no certificate exists
    over = certify_region(model, np.zeros((1, 1, 2)), RegionRequest(tiny, Disturbance(1.02 * expect)),
                          faces=faces, bisect=False)
    assert not over.verified


def test_every_face_is_checked(pendulum, pend_cert):
    """A mutation dropping any face fails here: with face l alone moved inside the
    ellipsoid's reach, the check refuses and names exactly that face."""
    p, d = pendulum
    c = pend_cert
    sys = p.ts_model().to_system()
    for l in range(len(c.faces.b)):
        b = c.faces.b.copy()
        b[l] = 0.9 * c.face_ratios[l] * c.faces.b[l]
        moved = Faces(c.faces.a, b, c.faces.names)
        bad = region_check(sys, d.K, c.X, c.mu, c.alpha, moved, c.initial_set, c.disturbance)
        assert [r for r in bad.reasons if "face" in r] == [
            f"region: the invariant ellipsoid crosses the face {c.faces.names[l]!r} (reaches "
            f"{c.face_ratios[l] * c.faces.b[l] / b[l]:.6g} of it)"]


def test_check_names_the_failing_vertex(pendulum, pend_cert):
    p, d = pendulum
    c = pend_cert
    big = scaled_set(BOX, 3 * c.largest_scale)
    bad = region_check(p.ts_model().to_system(), d.K, c.X, c.mu, c.alpha, c.faces, big, c.disturbance)
    assert any("initial-set vertex 0" in r for r in bad.reasons)


def test_simulated_crosscheck_pendulum(pendulum, pend_cert):
    """Cases from the certified set (largest certified box) with the gust at the
    certified peak never leave the region; from 2x that box some do."""
    from tsfm_jax.sim.region import crosscheck, inside_certified
    from tsfm_jax.sim.sweep import sample_load_cases

    p, d = pendulum
    c = pend_cert
    assert c.largest_scale > 1.0
    plants = sample_load_cases(p, 24, seed=3)  # gust = 1.0 = the certified peak
    inside = crosscheck(plants, d, c, scaled_set(BOX, c.largest_scale), 24, t1=4.0, n_save=201)
    assert inside.left == 0 and inside.worst_ratio <= 1.0
    outside = crosscheck(plants, d, c, scaled_set(BOX, 2 * c.largest_scale), 24, t1=4.0, n_save=201)
    assert outside.left > 0
    assert inside_certified(c, BOX.vertices).all()
    assert not inside_certified(c, 3 * c.largest_scale * BOX.vertices).any()


def test_record_round_trip(pend_cert):
    from tsfm_jax.synthesis.region import RegionCertificate

    back = RegionCertificate.from_dict(pend_cert.to_dict())
    assert back.verified and back.face_ratios == pend_cert.face_ratios
    assert back.largest_scale == pend_cert.largest_scale and back.disturbance == pend_cert.disturbance


def test_bad_input_before_any_solve(pendulum, monkeypatch):
    p, d = pendulum
    import cvxpy as cp

    monkeypatch.setattr(cp.Problem, "solve", lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved")))
    with pytest.raises(ValueError, match=r"^region.initial_set: not inside the region: vertex 0 .*theta >= -0.5"):
        certify_region(p, d.K, RegionRequest(InitialSet.box([-0.6, -0.1], [0.6, 0.1])))
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="^disturbance: the disturbance size must be positive and finite"):
            Disturbance(bad)
    with pytest.raises(ValueError, match="^--disturbance: "):
        Disturbance.parse("peak=-2", "--disturbance")
    with pytest.raises(ValueError, match="^region: the premises of HalfCar are all constant parameters"):
        region_faces(HalfCar())
    assert dataclasses.replace(Disturbance(1.0), size=2.0).size == 2.0


@pytest.mark.parametrize("form", ["dilated", "common"])
def test_design_constraint_certified_and_recorded(form):
    """spec.region makes the design keep the ellipsoid inside the faces; the certificate's
    region clause is re-derived on the returned X_region and K (NumPy), survives the design
    file, and the fixed-gain analysis of the same gains certifies at least as much."""
    from tsfm_jax.synthesis import Design, Specification

    p = InvertedPendulum()
    req = RegionRequest(InitialSet.box([-0.3, -0.3], [0.3, 0.3]), Disturbance(1.0, "peak"))
    kw = {} if form == "dilated" else {"form": "common", "structured": False}
    spec = Specification(objective=("angle",), bounds={"effort": 1.0}, region=req, **kw)
    d = design(p, p.default_lam(), spec)
    assert d.verified, d.reasons
    rc = d.certificate.region
    assert rc is not None and rc.verified and max(rc.face_ratios) <= 1.0
    assert d.spec.region.faces.names == ("theta <= 0.5", "theta >= -0.5")
    back = Design.from_dict(d.to_dict())
    assert back.certificate.region.face_ratios == rc.face_ratios and back.verified
    assert back.spec.region.disturbance == req.disturbance
    # the recorded X_region re-checked from scratch: the same numbers
    again = region_check(p.ts_model().to_system(), d.K, rc.X, rc.mu, rc.alpha, rc.faces, rc.initial_set,
                         rc.disturbance)
    np.testing.assert_allclose(again.face_ratios, rc.face_ratios, rtol=1e-12)
    fixed = certify_region(p, d.K, req, bisect=False)
    assert fixed.verified and max(fixed.face_ratios) <= max(rc.face_ratios) * (1 + 1e-6)


def test_design_region_bad_input_before_any_solve(monkeypatch):
    import cvxpy as cp

    from tsfm_jax.synthesis import Specification

    monkeypatch.setattr(cp.Problem, "solve", lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved")))
    p = InvertedPendulum()
    bad = Specification(objective=("angle",), bounds={"effort": 1.0},
                        region=RegionRequest(InitialSet.box([-0.7, -0.1], [0.7, 0.1])))
    with pytest.raises(ValueError, match="^region.initial_set: not inside the region"):
        design(p, p.default_lam(), bad)
    with pytest.raises(ValueError, match="^region.initial_set: none given and the plant declares no initial_set"):
        design(p, p.default_lam(), Specification(objective=("angle",), bounds={"effort": 1.0},
                                                 region=RegionRequest()))
    with pytest.raises(ValueError, match="^region: the premises of HalfCar are all constant parameters"):
        design(HalfCar(), -2.0, dataclasses.replace(HalfCar().design_spec(), region=RegionRequest()))


def test_ellipsoid_initial_set_energy_bound(pendulum):
    """An ellipsoid initial set {x' E^-1 x <= 1} under ||w||_2 <= W: the check's one value
    (largest generalized eigenvalue of (E, X), plus mu W^2) against points of E's boundary."""
    p, d = pendulum
    E = np.array([[0.02, 0.005], [0.005, 0.03]])
    c = certify_region(p, d.K, RegionRequest(InitialSet.ellipsoid(E), Disturbance(0.3)), bisect=False)
    assert c.verified, c.reasons and c.set_kind == "ellipsoid"
    L = np.linalg.cholesky(E)
    th = np.linspace(0.0, 2 * np.pi, 2001)
    pts = (L @ np.stack([np.cos(th), np.sin(th)])).T
    vals = np.einsum("kn,nk->k", pts, np.linalg.solve(c.X, pts.T)) + c.mu * 0.3**2
    assert np.max(vals) == pytest.approx(c.set_values[0], rel=1e-5)
    assert np.max(vals) <= 1.0


def test_refined_gains_keep_the_region_clause():
    """refinement.recertify: the refined design's certificate re-derives the start design's
    region for the refined gains (a clause: it names the face when it fails)."""
    from tsfm_jax.refinement.recertify import refined_design
    from tsfm_jax.synthesis import Specification

    p = InvertedPendulum()
    req = RegionRequest(InitialSet.box([-0.1, -0.1], [0.1, 0.1]), Disturbance(1.0, "peak"))
    d = design(p, p.default_lam(), Specification(objective=("angle",), bounds={"effort": 1.0}, region=req))
    K = 1.02 * d.K
    r = refined_design(p, d, K, d.G, d.Y, d.H, d.L, d.F)
    rc = r.certificate.region
    assert rc is not None and rc.verified
    direct = certify_region(p, K, d.spec.region, bisect=False)
    np.testing.assert_allclose(rc.face_ratios, direct.face_ratios, rtol=1e-9)
    # gains that leave the region from this box: the clause fails, naming a face
    bad = refined_design(p, d, 0.02 * d.K, d.G, d.Y, d.H, d.L, d.F)
    assert any(x.startswith("region:") for x in bad.reasons)
