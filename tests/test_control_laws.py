"""Control laws: switches, blending, the sliding identities (section 6), tracking eqs. (71)-(73)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.control import (
    PDC,
    make_law,
    memberships_depend_on_state,
    surface_residual,
    unit_switch,
)
from tsfm_jax.plants import HalfCar, MassSpring


def test_unit_switch_values_and_grad_at_zero():
    s = jnp.array([3.0, 4.0])
    np.testing.assert_allclose(unit_switch(s, "exact", 0.1), [0.6, 0.8])
    np.testing.assert_allclose(unit_switch(s, "boundary", 1.0), [0.5, 4 / 6])
    z = jnp.zeros(2)
    assert np.all(unit_switch(z, "exact", 0.1) == 0)
    for sw in ("exact", "boundary"):
        g = jax.jacfwd(lambda v, sw=sw: unit_switch(v, sw, 0.1))(z)
        assert np.all(np.isfinite(g))
    with pytest.raises(ValueError, match="switch"):
        unit_switch(s, "sign", 0.1)


def test_placement_design_identities(ms_placement, hc_placement):
    for plant, d in ((MassSpring(), ms_placement), (HalfCar(), hc_placement)):
        m = plant.ts_model()
        assert np.max(np.asarray(surface_residual(m.A, m.B1, d["K"], d["S"], d["lam"]))) < 1e-6
        np.testing.assert_allclose(d["S"] @ np.asarray(m.B1), np.broadcast_to(np.eye(m.B1.shape[-1]),
                                   d["S"].shape[:1] + (m.B1.shape[-1],) * 2), atol=1e-9)
        for j in range(m.A.shape[0]):
            assert np.max(np.linalg.eigvals(m.A[j] + m.B1[j] @ d["K"][j]).real) < 0


def test_frozen_memberships_detected():
    assert memberships_depend_on_state(MassSpring(), 4)
    assert not memberships_depend_on_state(HalfCar(), 8)


def test_pdc_is_blended_gain(ms_placement):
    p = MassSpring()
    law = make_law("pdc", ms_placement)
    assert isinstance(law, PDC)
    x = jnp.array([0.3, -0.1, 0.2, 0.05])
    b = law.bind(p)
    h = p.memberships(x)
    np.testing.assert_allclose(b(0.0, x, b.init_aux(0.0, x)).u, np.einsum("r,rmn,n->m", h, ms_placement["K"], x))


@pytest.mark.parametrize("plant_cls", [MassSpring, HalfCar])
def test_smc_forms_agree_on_exact_surfaces(plant_cls, ms_placement, hc_placement):
    """With S_i (A_i + B1_i K_i - lam I) = 0 and S_i B1_i = I, (S_i B1_i)^-1 S_i (lam I - A_i) = K_i:
    the per-rule law eq. (13) and the blended law share the equivalent control (rho = 0)."""
    p = plant_cls()
    d = ms_placement if plant_cls is MassSpring else hc_placement
    x = jnp.linspace(0.01, 0.08, p.ts_model().A.shape[-1])
    us = {}
    for form in ("blended", "rule"):
        law = make_law("smc", d, form=form, margin=0.0, eta=0.0)
        b = law.bind(p)
        out = b(0.0, x, b.init_aux(0.0, x))
        # rho = 0 when g(x) = 0: the equivalent control only
        p0 = plant_cls(fault_gain=0.0)
        b0 = law.bind(p0)
        us[form] = b0(0.0, x, b0.init_aux(0.0, x)).u
        assert np.all(np.isfinite(out.u))
    np.testing.assert_allclose(us["blended"], us["rule"], rtol=1e-6, atol=1e-8 * np.max(np.abs(us["rule"])))


def test_rule_form_is_eq24_by_hand(ms_placement):
    """form "rule" is eq. (24): u = sum_i h_i (S_i B1_i)^-1 [S_i (lam I - A_i) x - rho sigma_i /
    (||sigma_i|| + eps)], checked by hand in NumPy with surfaces made inexact on purpose (so it
    differs from the blended switch)."""
    p = MassSpring()
    m = p.ts_model()
    A, B1 = np.asarray(m.A), np.asarray(m.B1)
    S = np.asarray(ms_placement["S"]) + 0.05 * np.array([[[0.3, 0.0, -0.2, 0.1]]])
    d = {**ms_placement, "S": S}
    lam, eps, margin = ms_placement["lam"], 1e-2, 0.1
    x = np.array([0.3, -0.1, 0.2, 0.05])
    h = np.asarray(p.memberships(jnp.asarray(x)))
    g = np.asarray(p.actuator_term(jnp.asarray(x)))
    SB1 = S @ B1
    rho = (1 + margin) * max(np.linalg.norm(SB1[i] @ g) for i in range(4))
    u = np.zeros(1)
    for i in range(4):
        sig = S[i] @ x
        u += h[i] * np.linalg.solve(SB1[i], S[i] @ (lam * np.eye(4) - A[i]) @ x - rho * sig / (np.linalg.norm(sig) + eps))
    outs = {}
    for form in ("rule", "blended"):
        b = make_law("smc", d, form=form, eps=eps, margin=margin).bind(p)
        outs[form] = np.asarray(b(0.0, jnp.asarray(x), b.init_aux(0.0, jnp.asarray(x))).u)
    np.testing.assert_allclose(outs["rule"], u, rtol=1e-10)
    assert abs(outs["blended"][0] - u[0]) > 1e-5 * abs(u[0])  # the two laws differ here


def test_smc_switch_term_sign(ms_placement):
    """u - K x = -rho unit(sigma): opposes sigma (Lemma 1)."""
    p = MassSpring()
    law = make_law("smc", ms_placement, switch="exact", eta=0.5)
    b = law.bind(p)
    x = jnp.array([0.3, -0.1, 0.2, 0.05])
    out = b(0.0, x, b.init_aux(0.0, x))
    h = p.memberships(x)
    ueq = np.einsum("r,rmn,n->m", h, ms_placement["K"], x)
    assert np.all((out.u - ueq) * out.sigma < 0)
    rho = 1.1 * float(p.rho_bound(x, jnp.asarray(ms_placement["S"]))) + 0.5
    np.testing.assert_allclose(np.abs(out.u - ueq), rho, rtol=1e-12)


def test_tracking_desired_state_equations(ms_placement):
    """x_d satisfies eqs. (71)-(72): X1_d = r, X1_d' = X2_d (row 1 of (71)), X3_d' = X4_d."""
    p = MassSpring()
    law = make_law("tracking", ms_placement)
    b = law.bind(p)
    x = jnp.array([0.1, 0.0, 0.05, 0.0])
    aux = b.init_aux(0.0, x)
    t = 1.3
    xd, dbot = law.generator.desired(t, aux)
    r, dr, ddr = law.generator.reference(t)
    assert float(xd[0]) == pytest.approx(float(r)) and float(xd[1]) == pytest.approx(float(dr))
    daux = b.aux_rhs(t, x, aux)
    assert float(daux[0]) == pytest.approx(float(xd[3]))
    # eq. (73) with B(x) = 1: u - tau = -(A(x)_X2 x_d - r'')
    A = np.einsum("r,rij->ij", p.memberships(x), p.ts_model().A)
    out = b(t, x, aux)
    e = x - xd
    tau_lin = np.einsum("r,rmn,n->m", p.memberships(x), ms_placement["K"], e)
    rho = 1.1 * float(p.rho_bound(x, jnp.asarray(ms_placement["S"])))
    assert abs(float(out.u[0] - tau_lin[0] + (A[1] @ xd - ddr))) <= rho + 1e-12


def test_make_law_validation(ms_placement, hc_placement):
    with pytest.raises(ValueError, match="kind"):
        make_law("lqr", ms_placement)
    with pytest.raises(ValueError, match="eps"):
        make_law("smc", ms_placement, eps=0.0)
    with pytest.raises(ValueError, match="S"):
        make_law("smc", {"K": ms_placement["K"], "lam": -10.0})
    with pytest.raises(ValueError, match="lam"):
        make_law("pdc", {"K": ms_placement["K"]})
    stack = make_law("smc", [ms_placement, ms_placement])
    assert stack.K.shape == (2, 4, 1, 4) and stack.lam.shape == (2,)
    with pytest.raises(ValueError, match="ChainGenerator"):
        make_law("tracking", hc_placement).check(HalfCar())
