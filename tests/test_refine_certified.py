"""Certified refinement (refinement/barrier.py, refinement/capped.py): the barrier's start point is
strictly feasible, every accepted iterate's carried certificate stays below its cap (read
from the recorded history) while the objective pushes against the cap, the carried
certificate holds under an independent re-derivation of the analysis LMI (tests/_reference.py)
and an independent SciPy Lyapunov H2 of every rule pair; caps' bad inputs; the loop's
rejection reasons. A small random model and an H2-only objective: no simulation."""

import _reference as ref
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_refine_params import LAM, small_model

from tsfm_jax.refinement import (
    REASONS,
    AbstractParametrization,
    CertifiedSteps,
    Objective,
    Optimizer,
    Parametrization,
    StepControl,
    adam_loop,
    certify_fixed,
    guards,
    make_objective,
)
from tsfm_jax.refinement.capped import (
    certified_objective,
    certified_parametrization,
    check_caps_given,
    check_carried,
    resolve_caps,
)
from tsfm_jax.synthesis import Specification, as_system, compute_scaling, design


@pytest.fixture(scope="module")
def start():
    model = small_model()
    d = design(model, LAM, Specification(objective="z", lmi_surfaces=False))
    p = Parametrization.from_design(d, *[np.asarray(v) for v in d.spec.scaling])
    cert = certify_fixed(model, np.asarray(p.gains(p.init())), d)
    assert cert.verified
    return model, d, p, cert


def cparam_of(start, caps=None):
    model, d, p, cert = start
    caps = resolve_caps(caps, cert, d.spec)
    return certified_parametrization(p, model, cert, caps, compute_scaling(as_system(model), "auto"))


def worst_pair_h2(model, K):
    B2, C, D = (jnp.asarray(x) for x in model.channel("z"))
    return jnp.max(guards.pair_h2_squared_jax(jnp.asarray(model.A), jnp.asarray(model.B1), B2, C, D, K))


def test_start_point_is_strictly_feasible(start):
    """At the start the default cap is the SDP's optimum (on the boundary of the SDP's own
    eps-margin set), yet the SDP point is strictly inside the barrier's smaller-margin set:
    finite barrier, every block positive definite, NumPy margins > 0, the carried gamma
    below the cap; and Newton centring keeps it feasible and lowers the barrier."""
    model, d, p, cert = start
    cp_ = cparam_of(start)
    th = cp_.init()
    assert bool(cp_.feasible(th)) and np.isfinite(float(cp_.barrier(th)))
    cap = cert.gamma["z"]
    K0 = np.asarray(p.gains(p.init()))
    chk = check_carried(model, K0, cp_, th)["z"]
    assert chk["ok"] and chk["lmi_margin"] > 0 and chk["gram_margin"] > 0 and chk["gamma"] <= cap
    assert chk["gamma"] == pytest.approx(cert.channels["z"].solver_gamma, rel=1e-3)
    thc = cp_.center(th)
    assert bool(cp_.feasible(thc)) and float(cp_.barrier(thc)) < float(cp_.barrier(th))
    assert check_carried(model, K0, cp_, thc)["z"]["ok"]
    # a cap above the start leaves room: the centre's carried gamma sits below it
    cp2 = cparam_of(start, {"z": 2 * cap})
    g2 = float(cp2.carried(cp2.center(cp2.init()))[0])
    assert cap * 0.5 < g2 < 2 * cap


def test_accepted_iterates_never_exceed_their_caps(start):
    """The objective MAXIMIZES the worst pair H2 (it pushes straight against the cap): the
    carried gamma of every accepted step stays below the cap, the pair H2 rises towards it,
    and the best point's certificate holds by an independent derivation."""
    model, d, p, cert = start
    cap = cert.gamma["z"] * 1.5
    cp_ = cparam_of(start, {"z": cap})

    def base(theta, key):
        K = cp_.gains(theta)
        return -worst_pair_h2(model, K) / cap, {"feasible": jnp.asarray(True)}

    loss = certified_objective(cp_, base, mu=1e-4)
    res = adam_loop(loss, cp_.init(), Optimizer.adam(steps=12, lr=0.05, schedule="constant"), progress=False,
                    control=CertifiedSteps(cp_))
    acc = res.accepted
    assert acc.sum() >= 8
    g = res.recorded[:, 0]
    assert np.all(g[acc] < cap) and np.all(np.isnan(g[~acc]))
    K1 = np.asarray(cp_.gains(res.best_theta))
    h2_0 = float(worst_pair_h2(model, jnp.asarray(d.K)))
    h2_1 = float(worst_pair_h2(model, jnp.asarray(K1)))
    assert h2_1 > h2_0 * 1.05  # the objective did move the gains
    # independent checks of the carried certificate at the returned gains
    X, Z = cp_.points(res.best_theta)
    g1 = float(cp_.carried(res.best_theta)[0]) * (1 + 1e-7)
    assert g1 < cap
    assert ref.analysis_lmi_certifies(model, K1, X["z"], g1, "z")
    assert ref.true_worst_h2(model, K1, "z") <= g1
    A, B1 = ref.arrays(model)["A"], ref.arrays(model)["B1"]
    B2, C, D = ref.channel(model, "z")
    pair = max(ref.h2sq(A[i] + B1[i] @ K1[j], B2[i], C[i] + D[i] @ K1[j]) for i in range(2) for j in range(2))
    assert pair == pytest.approx(h2_1, rel=1e-8) and pair < g1
    assert check_carried(model, K1, cp_, res.best_theta)["z"]["ok"]
    assert set(res.rejected()) <= set(REASONS[1:])


class BelowOne(StepControl):
    """The line search inside x[0] < 1 (no centring, prediction or projection: the
    StepControl defaults)."""

    line_search = True

    def feasible(self, x):
        return x[0] < 1.0


def test_line_search_keeps_candidates_inside():
    """With a line-search control, no evaluated point lies outside the feasible set, and the
    step scale grows back after the line search shrank it (the run reaches the boundary x = 1
    geometrically instead of stalling); the plain control's defaults are no-ops."""
    seen = []

    def loss(x, key):
        return -x[0], {"feasible": x[0] < 1.0, "objective": -x[0]}

    def cb(k, th, v, aux):
        seen.append(float(th[0]))

    res = adam_loop(loss, jnp.zeros(1), Optimizer.adam(steps=30, lr=0.3, schedule="constant"), progress=False,
                    callback=cb, control=BelowOne(rank="objective"))
    assert res.accepted.all() and max(seen) < 1.0 and max(seen) > 0.99
    assert res.rejected() == {}
    plain, x, u = StepControl(), jnp.arange(3.0), jnp.ones(3)
    assert not plain.line_search and bool(plain.feasible(x)) and plain.center(x) is x
    assert plain.predict(x, u) is u and plain.project(x, u) is u


def test_rejection_reasons_are_counted():
    """non-finite and guard rejections are told apart (loop.REASONS)."""
    def loss(x, key):
        v = jnp.where(x[0] > 0.5, jnp.nan, -x[0])
        return v, {"feasible": x[1] < 0.2}

    res = adam_loop(loss, jnp.zeros(2), Optimizer.adam(steps=30, lr=0.2, schedule="constant"), progress=False)
    rej = res.rejected()
    assert set(rej) <= {"non-finite", "guard"} and sum(rej.values()) == int((~res.accepted).sum()) > 0
    assert np.all(res.reasons[res.accepted] == 0)


def test_caps_bad_input(start):
    model, d, p, cert = start
    g = cert.gamma["z"]
    with pytest.raises(ValueError, match=r"caps: channel 'z': cap .* is below what the starting design certifies"):
        resolve_caps({"z": 0.5 * g}, cert, d.spec)
    with pytest.raises(ValueError, match="caps: no channel named 'w'"):
        check_caps_given({"w": 1.0}, ("z",))
    with pytest.raises(ValueError, match="caps: channel 'z': must be a positive finite number"):
        check_caps_given({"z": -1.0}, ("z",))
    with pytest.raises(ValueError, match="caps: 'spec' caps the specification's bounded channels"):
        resolve_caps("spec", cert, d.spec)
    with pytest.raises(ValueError, match="caps: expected None, 'spec'"):
        check_caps_given("all", ("z",))
    assert resolve_caps(None, cert, d.spec) == {"z": g}
    assert resolve_caps({"z": 2 * g}, cert, d.spec) == {"z": 2 * g}


def test_infeasible_start_ends_with_the_start(start):
    """A run whose start is outside the barrier's set cannot certify any step: it stops at
    once with the reason, and the best point is none."""
    model, d, p, cert = start
    cp_ = cparam_of(start)
    bad = jax.tree_util.tree_map(lambda x: x, cp_.init())
    bad = type(bad)(bad.free, tuple(type(v)(-v.Xs, v.Z) for v in bad.cert))  # X < 0: no certificate
    assert not bool(cp_.feasible(bad))

    def base(theta, key):
        return worst_pair_h2(model, cp_.gains(theta)), {"feasible": jnp.asarray(True)}

    res = adam_loop(certified_objective(cp_, base, 1e-3), bad, Optimizer.adam(steps=5), progress=False,
                    control=CertifiedSteps(cp_, record=("gamma",)))
    assert res.best_step is None and res.stopped is not None and res.rejected() == {"infeasible certificate": 1}


def test_objective_h2_term_uses_the_certified_parametrization(start):
    """make_objective works on the certified PyTree (an AbstractParametrization like the plain
    one): same value as on the plain free entries at the start; anything else is refused."""
    model, d, p, cert = start
    cp_ = cparam_of(start)
    assert isinstance(cp_, AbstractParametrization) and isinstance(p, AbstractParametrization)
    assert cp_.law_lam(cp_.init()) is None and p.law_lam(p.init()) is None
    with pytest.raises(ValueError, match="param: expected an AbstractParametrization"):
        make_objective(object(), model, Objective(h2_weight=1.0), h2_channels=("z",))
    f_plain = make_objective(p, model, Objective(h2_weight=1.0), h2_channels=("z",))
    f_cert = make_objective(cp_, model, Objective(h2_weight=1.0), h2_channels=("z",))
    assert float(f_cert(cp_.init(), None)[0]) == pytest.approx(float(f_plain(p.init(), None)[0]), rel=1e-12)
