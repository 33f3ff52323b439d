"""Control laws: the parts (switch, gain, mixing), blending, the sliding identities (section 6),
tracking eqs. (71)-(73), the tracking generator from the plant."""

import _reference as ref
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.control import (
    PDC,
    AbstractSwitch,
    Blended,
    BoundaryLayer,
    ExactSwitch,
    LemmaOneGain,
    PerRule,
    SlidingMode,
    Tracking,
    make_law,
    memberships_depend_on_state,
    surface_residual_jax,
)
from tsfm_jax.core import example1_generator
from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring


def test_switch_values_and_grad_at_zero():
    s = jnp.array([3.0, 4.0])
    np.testing.assert_allclose(ExactSwitch()(s), [0.6, 0.8])
    np.testing.assert_allclose(BoundaryLayer(1.0)(s), [0.5, 4 / 6])
    np.testing.assert_allclose(BoundaryLayer(0.5)(jnp.array([[3.0, 4.0], [0.0, 0.0]])), [[3 / 5.5, 4 / 5.5], [0, 0]])
    z = jnp.zeros(2)
    assert np.all(ExactSwitch()(z) == 0)
    for sw in (ExactSwitch(), BoundaryLayer(0.1)):
        g = jax.jacfwd(sw)(z)
        assert np.all(np.isfinite(g))
    # inside the boundary layer the switch is sigma / width: its Jacobian at 0 is I / width
    np.testing.assert_allclose(jax.jacfwd(BoundaryLayer(0.1))(z), np.eye(2) / 0.1)


@pytest.mark.parametrize("bad", [0.0, -1e-3, np.inf, np.nan])
def test_part_knobs_are_checked(bad):
    with pytest.raises(ValueError, match="width"):
        BoundaryLayer(bad)
    if not bad == 0.0:
        with pytest.raises(ValueError, match="margin"):
            LemmaOneGain(margin=bad)
        with pytest.raises(ValueError, match="floor"):
            LemmaOneGain(floor=bad)
    LemmaOneGain(margin=0.0, floor=0.0)  # zero is allowed for both


def test_parts_are_required_and_typed(ms_placement):
    """switch and gain are AbstractVars of a sliding law: a subclass that leaves one out cannot
    be built; a string where a part goes is a ValueError naming the field."""
    from tsfm_jax.control import AbstractSlidingLaw

    class NoGain(AbstractSlidingLaw):
        K: jax.Array
        S: jax.Array
        lam: jax.Array
        switch: AbstractSwitch
        ctrl_plant: None = None

        @classmethod
        def from_design(cls, design, *, ctrl_plant=None):
            raise NotImplementedError

        def tables(self, ctrl, h0):
            raise NotImplementedError

        def evaluate(self, bound, t, x, aux):
            raise NotImplementedError

    K, S = jnp.asarray(ms_placement["K"]), jnp.asarray(ms_placement["S"])
    with pytest.raises(TypeError, match="gain"):
        NoGain(K=K, S=S, lam=jnp.asarray(-10.0), switch=ExactSwitch())
    for field in ("switch", "gain", "mixing"):
        with pytest.raises(ValueError, match=field):
            SlidingMode(K=K, S=S, lam=jnp.asarray(-10.0), **{field: "exact"})


def test_law_tables_are_typed_records(ms_placement, hc_placement):
    """`bind` keeps the law's tables as its record: the blended gains are there exactly when
    the memberships are frozen (the half-car), None when they depend on x (mass-spring); a
    law whose `tables` returns anything but an equinox.Module is refused at bind."""
    from tsfm_jax.control import PDCTables, PerRuleTables, SlidingModeTables, TrackingTables

    ms, hc = MassSpring(), HalfCar()
    b = make_law("pdc", ms_placement).bind(ms)
    assert isinstance(b.tab, PDCTables) and b.tab.Kb is None
    b = make_law("pdc", hc_placement).bind(hc)
    np.testing.assert_allclose(b.tab.Kb, np.einsum("r,rmn->mn", hc.memberships(jnp.zeros(8)), hc_placement["K"]))
    b = make_law("smc", hc_placement).bind(hc)
    assert isinstance(b.tab, SlidingModeTables) and isinstance(b.tab.mixing, PerRuleTables)
    assert b.tab.mixing.Eb is not None and b.tab.SB1.shape == (8, 2, 2)
    assert make_law("smc", ms_placement).bind(ms).tab.mixing.Eb is None
    b = make_law("smc", hc_placement, mixing=Blended()).bind(hc)
    np.testing.assert_allclose(b.tab.mixing.Sb, np.einsum("r,rmn->mn", hc.memberships(jnp.zeros(8)),
                                                          hc_placement["S"]))
    tr = make_law("tracking", ms_placement).bind(ms).tab
    assert isinstance(tr, TrackingTables)
    np.testing.assert_allclose(tr.W @ tr.SB1, np.broadcast_to(np.eye(1), tr.SB1.shape), atol=1e-12)

    class DictTables(PDC):
        def tables(self, ctrl, h0):
            return {"Kb": None}

    with pytest.raises(TypeError, match="DictTables.tables: must return a record"):
        DictTables(K=jnp.asarray(ms_placement["K"]), lam=jnp.asarray(-10.0)).bind(ms)


def test_placement_design_identities(ms_placement, hc_placement):
    for plant, d in ((MassSpring(), ms_placement), (HalfCar(), hc_placement)):
        m = plant.ts_model()
        assert np.max(np.asarray(surface_residual_jax(m.A, m.B1, d["K"], d["S"], d["lam"]))) < 1e-6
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


def _np_unit(s, switch, width):
    n = np.linalg.norm(s, axis=-1, keepdims=True)
    if switch == "exact":
        return np.where(n > 0, s / np.where(n > 0, n, 1.0), 0.0)
    return s / (n + width)


def _np_smc(mixing, K, S, lam, A, B1, h, g, x, switch, width, margin, eta):
    """eqs. (12)-(13) per rule, blended by eq. (22) ("rule"), or eqs. (22)-(25) ("blended"),
    with rho = (1 + margin) max_i ||S_i B1_i g(x)|| + eta (Lemma 1), written out in NumPy."""
    n = x.shape[0]
    SB1 = S @ B1
    rho = (1 + margin) * np.max(np.linalg.norm(SB1 @ g, axis=-1)) + eta
    if mixing == "blended":
        sig = np.einsum("r,rmn,n->m", h, S, x)
        return np.einsum("r,rmn,n->m", h, K, x) - rho * _np_unit(sig, switch, width), sig
    u = np.zeros(S.shape[1])
    for i in range(len(h)):
        W = np.linalg.inv(SB1[i])
        s_i = S[i] @ x
        u += h[i] * W @ (S[i] @ (lam * np.eye(n) - A[i]) @ x - rho * _np_unit(s_i, switch, width))
    return u, np.einsum("r,rmn,n->m", h, S, x)


@pytest.mark.parametrize("switch", ["boundary", "exact"])
@pytest.mark.parametrize("mixing", ["rule", "blended"])
@pytest.mark.parametrize("plant_cls", [MassSpring, HalfCar])
def test_smc_law_with_rho_matches_numpy(plant_cls, mixing, switch, ms_placement, hc_placement):
    """A law built from its parts (switch, LemmaOneGain(margin, floor), mixing), both mixings with
    rho > 0 (margin, floor > 0, g(x) != 0), against an independent NumPy law of the paper, on surfaces that are NOT exact (S perturbed, so S_i B1_i != I and the two mixings
    differ): a wrong sign, a dropped (S_i B1_i)^-1, the rule's A_i swapped for K_i, or a
    dropped margin all change u."""
    p = plant_cls()
    d = ms_placement if plant_cls is MassSpring else hc_placement
    a = ref.arrays(p)
    rng = np.random.default_rng(5)
    S = np.asarray(d["S"]) * (1 + 0.3 * rng.standard_normal(np.shape(d["S"])))
    K = np.asarray(d["K"])
    width, margin, eta = 0.05, 0.2, 0.3
    parts = {"switch": BoundaryLayer(width) if switch == "boundary" else ExactSwitch(),
             "gain": LemmaOneGain(margin=margin, floor=eta)}
    law = SlidingMode(K=jnp.asarray(K), S=jnp.asarray(S), lam=jnp.asarray(d["lam"]),
                      mixing=PerRule() if mixing == "rule" else Blended(), **parts)
    n = a["A"].shape[-1]
    X = 0.05 * rng.standard_normal((4, n))
    X[:, 0] = [0.3, -0.2, 0.1, 0.45]  # g(x) != 0 (g depends on the first state in both examples)
    u, sigma, _ = ref.law_at(p, law, X)
    for k, x in enumerate(X):
        if plant_cls is MassSpring:
            h, g = ref.mass_spring_h(x), np.array([0.1 * x[0]])
        else:
            h, g = ref.half_car_h(), np.array([0.5 * x[0], 0.5 * x[0]])
        u_ref, sig_ref = _np_smc(mixing, K, S, d["lam"], a["A"], a["B1"], h, g, x, switch, width, margin, eta)
        np.testing.assert_allclose(u[k], u_ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(u_ref)))
        np.testing.assert_allclose(sigma[k], sig_ref, rtol=1e-10, atol=1e-14)
    # the two mixings really differ here (so the comparison above is not of one number twice)
    other = eqx.tree_at(lambda lw: lw.mixing, law, Blended() if mixing == "rule" else PerRule())
    assert np.max(np.abs(ref.law_at(p, other, X)[0] - u)) > 1e-3 * np.max(np.abs(u))


def test_rule_mixing_is_eq24_by_hand(ms_placement):
    """The default mixing PerRule() is eq. (24): u = sum_i h_i (S_i B1_i)^-1 [S_i (lam I - A_i) x - rho sigma_i /
    (||sigma_i|| + width)], checked by hand in NumPy with surfaces made inexact on purpose (so it
    differs from the blended switch)."""
    p = MassSpring()
    m = p.ts_model()
    A, B1 = np.asarray(m.A), np.asarray(m.B1)
    S = np.asarray(ms_placement["S"]) + 0.05 * np.array([[[0.3, 0.0, -0.2, 0.1]]])
    d = {**ms_placement, "S": S}
    lam, width, margin = ms_placement["lam"], 1e-2, 0.1
    x = np.array([0.3, -0.1, 0.2, 0.05])
    h = np.asarray(p.memberships(jnp.asarray(x)))
    g = np.asarray(p.actuator_term(jnp.asarray(x)))
    SB1 = S @ B1
    rho = (1 + margin) * max(np.linalg.norm(SB1[i] @ g) for i in range(4))
    u = np.zeros(1)
    for i in range(4):
        sig = S[i] @ x
        u += h[i] * np.linalg.solve(SB1[i], S[i] @ (lam * np.eye(4) - A[i]) @ x - rho * sig / (np.linalg.norm(sig) + width))
    outs = {}
    for mixing, law in (("rule", SlidingMode.from_design(d)), ("blended", SlidingMode.from_design(d, mixing=Blended()))):
        b = law.bind(p)  # the default parts: BoundaryLayer(1e-2), LemmaOneGain(margin=0.1, floor=0)
        outs[mixing] = np.asarray(b(0.0, jnp.asarray(x), b.init_aux(0.0, jnp.asarray(x))).u)
    np.testing.assert_allclose(outs["rule"], u, rtol=1e-10)
    assert abs(outs["blended"][0] - u[0]) > 1e-5 * abs(u[0])  # the two laws differ here


def test_law_at_is_what_the_simulator_applies(hc_placement):
    """The cheap pointwise evaluation used above equals the simulator's saved u at t0."""
    law = make_law("smc", hc_placement, gain=LemmaOneGain(floor=0.2))
    X = np.zeros((2, 8))
    X[:, 0], X[:, 5] = [0.02, -0.03], [0.1, -0.2]
    for a, b in zip(ref.law_at(HalfCar(), law, X), ref.law_at(HalfCar(), law, X, via_simulate=True), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_smc_mixings_share_the_equivalent_control_on_exact_surfaces(ms_placement):
    """With S_i (A_i + B1_i K_i - lam I) = 0 and S_i B1_i = I, (S_i B1_i)^-1 S_i (lam I - A_i) = K_i:
    with g = 0 and eta = 0 (rho = 0) the per-rule law is the PDC law sum_j h_j K_j x."""
    p = MassSpring(fault_gain=0.0)
    X = np.array([[0.3, -0.1, 0.2, 0.05], [-0.6, 0.2, 0.7, -0.3]])
    u_rule = ref.law_at(p, SlidingMode.from_design(ms_placement, gain=LemmaOneGain(floor=0.0)), X)[0]
    for k, x in enumerate(X):
        np.testing.assert_allclose(u_rule[k], np.einsum("r,rmn,n->m", ref.mass_spring_h(x), ms_placement["K"], x),
                                   rtol=1e-7)


@pytest.mark.parametrize("mixing", [PerRule(), Blended()])
def test_smc_switch_term_sign_and_size(ms_placement, mixing):
    """u - K x = -rho unit(sigma) with rho = 1.1 * 0.1 |X1| + 0.5 (S_i B1_i = 1): opposes sigma
    (Lemma 1), with the exact size (m = 1: unit(S_i x) = sign(S_i x) = sign(sigma) per rule
    on these exact surfaces, so both mixings give it)."""
    p = MassSpring()
    law = SlidingMode.from_design(ms_placement, switch=ExactSwitch(), gain=LemmaOneGain(floor=0.5), mixing=mixing)
    X = np.array([[0.3, -0.1, 0.2, 0.05], [-0.4, 0.3, -0.1, 0.0]])
    u, sigma, _ = ref.law_at(p, law, X)
    for k, x in enumerate(X):
        ueq = np.einsum("r,rmn,n->m", ref.mass_spring_h(x), ms_placement["K"], x)
        sig = np.einsum("r,rmn,n->m", ref.mass_spring_h(x), ms_placement["S"], x)
        np.testing.assert_allclose(sigma[k], sig, rtol=1e-10)
        rho = 1.1 * 0.1 * abs(x[0]) + 0.5
        np.testing.assert_allclose(u[k] - ueq, -rho * np.sign(sig), rtol=1e-10)


def test_tracking_desired_state_equations(ms_placement):
    """x_d satisfies eqs. (71)-(72): X1_d = r, X1_d' = X2_d (row 1 of (71)), X3_d' = X4_d."""
    p = MassSpring()
    law = make_law("tracking", ms_placement)
    b = law.bind(p)
    x = jnp.array([0.1, 0.0, 0.05, 0.0])
    aux = jnp.array([0.07, -0.02])
    t = 1.3
    xd, dbot = b.law.generator.desired(t, aux)
    r, dr, ddr = 0.3 * np.sin(0.5 * t), 0.15 * np.cos(0.5 * t), -0.075 * np.sin(0.5 * t)
    np.testing.assert_allclose(np.asarray(xd), [r, dr, 0.07, -0.02], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(dbot), [ddr], rtol=1e-14)
    # eq. (71), free rows X3, X4 with A(x) blended at the PLANT state
    A = np.einsum("r,rij->ij", ref.mass_spring_h(np.asarray(x)), ref.arrays(p)["A"])
    np.testing.assert_allclose(np.asarray(b.aux_rhs(t, x, aux)), A[[2, 3]] @ np.asarray(xd), rtol=1e-12)


def test_tracking_input_exact_value(ms_placement):
    """eq. (73) with B(x) = 1, S_i B1_i = 1, tau from eqs. (74)-(75):
    u = sum_i h_i K_i e - rho sum_i h_i unit(S_i e) - (A(x)_X2 x_d - r''), rho = 1.1 * 0.1 |X1|,
    e = x - x_d, x_d = (r, r', X3(t0), X4(t0)) at the start of a run."""
    p = MassSpring()
    width = 0.05
    law = make_law("tracking", ms_placement, switch=BoundaryLayer(width))
    t = 1.3
    X = np.array([[0.3, -0.1, 0.2, 0.05], [-0.2, 0.4, -0.5, 0.1]])
    u, sigma, xd_got = ref.law_at(p, law, X, t=t)
    r, dr, ddr = 0.3 * np.sin(0.5 * t), 0.15 * np.cos(0.5 * t), -0.075 * np.sin(0.5 * t)
    K, S, A = np.asarray(ms_placement["K"]), np.asarray(ms_placement["S"]), ref.arrays(p)["A"]
    for k, x in enumerate(X):
        h = ref.mass_spring_h(x)
        xd = np.array([r, dr, x[2], x[3]])
        np.testing.assert_allclose(xd_got[k], xd, rtol=1e-12)
        e = x - xd
        s_i = S @ e  # (r, 1)
        rho = 1.1 * 0.1 * abs(x[0])
        tau = np.einsum("r,rmn,n->m", h, K, e) - rho * np.einsum("r,rm->m", h, s_i / (np.abs(s_i) + width))
        Ax = np.einsum("r,rij->ij", h, A)
        np.testing.assert_allclose(u[k], tau - (Ax[1] @ xd - ddr), rtol=1e-10)
        np.testing.assert_allclose(sigma[k], np.einsum("r,rm->m", h, s_i), rtol=1e-10, atol=1e-15)


def test_premise_mis_estimation_uses_the_controller_plant(hc_placement):
    """ctrl_plant: the controller blends its gains with the memberships of the plant it
    believes in (nominal masses), not the simulated plant's (heavy car)."""
    true = HalfCar(ms=750.0, muf=40.3, mur=44.6)
    K, S = np.asarray(hc_placement["K"]), np.asarray(hc_placement["S"])
    X = np.zeros((2, 8))
    X[:, 0], X[:, 4], X[:, 6] = [0.02, -0.01], [0.3, 0.1], [-0.2, 0.4]
    for kind in ("pdc", "smc"):
        parts = {} if kind == "pdc" else {"mixing": Blended()}
        nominal = ref.law_at(true, make_law(kind, hc_placement, ctrl_plant=HalfCar(), **parts), X)[0]
        own = ref.law_at(true, make_law(kind, hc_placement, **parts), X)[0]
        for k, x in enumerate(X):
            for u, h in ((nominal[k], ref.half_car_h()), (own[k], ref.half_car_h(750.0, 40.3, 44.6))):
                ueq = np.einsum("r,rmn,n->m", h, K, x)
                if kind == "pdc":
                    np.testing.assert_allclose(u, ueq, rtol=1e-10)
                else:
                    sig = np.einsum("r,rmn,n->m", h, S, x)
                    rho = 1.1 * np.max(np.linalg.norm(S @ ref.arrays(true)["B1"] @ (0.5 * np.array([x[0], x[0]])),
                                                      axis=-1))
                    np.testing.assert_allclose(u, ueq - rho * sig / (np.linalg.norm(sig) + 1e-2), rtol=1e-9)
        assert np.max(np.abs(nominal - own)) > 1e-3 * np.max(np.abs(own))


def test_make_law_validation(ms_placement, hc_placement):
    with pytest.raises(ValueError, match="kind"):
        make_law("lqr", ms_placement)
    with pytest.raises(ValueError, match="S"):
        make_law("smc", {"K": ms_placement["K"], "lam": -10.0})
    with pytest.raises(ValueError, match="lam"):
        make_law("pdc", {"K": ms_placement["K"]})
    with pytest.raises(ValueError, match="mixing"):  # eq. (75) is per rule: the tracking law has no mixing
        make_law("tracking", ms_placement, mixing=Blended())
    with pytest.raises(ValueError, match="switch"):
        make_law("pdc", ms_placement, switch=ExactSwitch())
    with pytest.raises(ValueError, match="generator"):
        make_law("smc", ms_placement, generator=example1_generator())
    with pytest.raises(ValueError, match="gain"):
        make_law("smc", ms_placement, gain=0.1)
    stack = make_law("smc", [ms_placement, ms_placement])
    assert stack.K.shape == (2, 4, 1, 4) and stack.lam.shape == (2,)
    with pytest.raises(ValueError, match="ChainGenerator"):  # a generator that does not fit the plant
        make_law("tracking", hc_placement, generator=example1_generator()).check(HalfCar())


def test_tracking_generator_is_the_plants(ms_placement, hc_placement):
    """No generator given: the (controller) plant's own, resolved at check / bind; a plant
    without a tracking task is a ValueError naming it (not Example 1's reference)."""
    law = Tracking.from_design(ms_placement)
    assert law.generator is None
    assert eqx.tree_equal(law.bind(MassSpring()).law.generator, example1_generator())
    pend = InvertedPendulum()
    K = np.zeros((4, 1, 2))
    S = np.broadcast_to(np.linalg.pinv(np.asarray(pend.ts_model().B1)), (4, 1, 2))
    gen = Tracking.from_design({"K": K, "S": S, "lam": -5.0}).bind(pend).law.generator
    assert eqx.tree_equal(gen, pend.tracking_generator())
    assert gen.n == 2 and float(gen.reference.amplitude) == 0.2  # the pendulum's 0.2 sin(t), not 0.3 sin(0.5 t)
    half = make_law("tracking", hc_placement)
    for call in (lambda: half.check(HalfCar()), lambda: half.bind(HalfCar())):
        with pytest.raises(ValueError, match="HalfCar") as e:
            call()
        assert "tracking_generator" in str(e.value)
