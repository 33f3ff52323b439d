"""Certified refinement carrying a certificate of another class (refinement/barrier.py with
the conditions' weights of a relaxation and a parameter-dependent X(h) = sum_k h_k X_k):
the closed-form gradient and Hessian of the barrier against JAX's automatic derivatives; the
start point (the class's own analysis SDP) strictly inside, its carried gamma equal to that
SDP's; under a cap in the default class's units, the carried class uses the room it proves
and every accepted iterate's certificate holds, checked by the NumPy margins of the class
and by the true H2 norms of the blended loops (SciPy Lyapunov solves). Small random models,
an H2-only objective: no simulation."""

from __future__ import annotations

import _reference as ref
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_refine_params import LAM, small_model

from tsfm_jax.core.lyapunov import Common, MembershipDependent, ParameterDependent
from tsfm_jax.core.relaxation import Tanaka
from tsfm_jax.fuzzy import TSModel
from tsfm_jax.refinement import (
    Certified,
    CertifiedSteps,
    Optimizer,
    Parametrization,
    adam_loop,
    certify_fixed,
    guards,
)
from tsfm_jax.refinement.capped import (
    certified_objective,
    certified_parametrization,
    check_carried,
    resolve_caps,
)
from tsfm_jax.synthesis import Specification, as_system, compute_scaling, design


def _pd_model():
    m = small_model()
    return TSModel(A=m.A, B1=m.B1, B2=m.B2, C=m.C, D=m.D, constant_premises=True)


def _setup(model, **cls):
    d = design(model, LAM, Specification(objective="z", lmi_surfaces=False))
    p = Parametrization.from_design(d, *[np.asarray(v) for v in d.spec.scaling])
    K0 = np.asarray(p.gains(p.init()))
    base = certify_fixed(model, K0, d)  # the default class: the caps' units
    start = certify_fixed(model, K0, d, **cls)
    return d, p, K0, base, start


def _cparam(model, p, base, start, d, factor=1.0, **cls):
    caps = resolve_caps({"z": factor * base.gamma["z"]}, base, d.spec)
    return certified_parametrization(p, model, start, caps, compute_scaling(as_system(model), "auto"), **cls)


@pytest.mark.slow
@pytest.mark.parametrize("cls", [{"relaxation": Tanaka()}, {"relaxation": Tanaka(), "lyapunov": ParameterDependent()}],
                         ids=["tanaka", "parameter-dependent"])
def test_closed_form_derivatives_and_start(cls):
    model = _pd_model() if "lyapunov" in cls else small_model()
    d, p, K0, base, start = _setup(model, **cls)
    assert start.gamma["z"] <= base.gamma["z"] * (1 + 1e-6)
    cp_ = _cparam(model, p, base, start, d, **cls)
    b = cp_.barriers[0]
    th = cp_.init()
    assert bool(cp_.feasible(th))
    K = jnp.asarray(K0)
    x = b._pack(th.cert[0])
    g, H = b._grad_hess(K, x)
    f = lambda y: b.barrier(K, b._unpack(y))  # noqa: E731
    np.testing.assert_allclose(np.asarray(g), np.asarray(jax.grad(f)(x)), rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(g))))
    np.testing.assert_allclose(np.asarray(b._grad(K, x)), np.asarray(g), rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(g))))
    Hr = np.asarray(jax.hessian(f)(x))
    np.testing.assert_allclose(np.asarray(H), Hr, rtol=1e-6, atol=1e-7 * np.max(np.abs(Hr)))
    # the carried gamma at the start is the class's SDP gamma; its NumPy check passes
    chk = check_carried(model, K0, cp_, th, **cls)["z"]
    assert chk["ok"] and chk["gamma"] == pytest.approx(start.channels["z"].solver_gamma, rel=1e-3)
    thc = cp_.center(th)
    assert check_carried(model, K0, cp_, thc, **cls)["z"]["ok"]


def _blended_worst(model, K, n_random=64):
    a = ref.arrays(model)
    B2, C, D = ref.channel(model, "z")
    worst = 0.0
    for h in ref.blend_grid(K.shape[0], n_random):
        bl = lambda M, h=h: np.einsum("r,rab->ab", h, M)  # noqa: E731
        Kh = bl(K)
        worst = max(worst, ref.h2sq(bl(a["A"]) + bl(a["B1"]) @ Kh, bl(B2), bl(C) + bl(D) @ Kh))
    return worst


@pytest.mark.slow
def test_tighter_class_uses_its_room():
    """The objective maximizes the blended H2 at cap = the default class's start gamma (c = 1):
    with the default class carried the run sits at its cap; carried with Tanaka the start
    proves less than the cap, so the blended H2 rises further, and every accepted iterate's
    carried gamma stays below the cap; the returned gains' Tanaka margins (NumPy) and the
    true blended H2 norms (SciPy) stay below the carried gamma."""
    model = small_model()
    cls = {"relaxation": Tanaka()}
    d, p, K0, base, start = _setup(model, **cls)
    cap = base.gamma["z"]
    A, B1 = (jnp.asarray(ref.arrays(model)[k]) for k in ("A", "B1"))
    B2, C, D = (jnp.asarray(x) for x in ref.channel(model, "z"))
    out = {}
    for name, c, st in (("default", {}, base), ("tanaka", cls, start)):
        cp_ = _cparam(model, p, base, st, d, **c)

        def loss0(theta, key, cp_=cp_):
            K = cp_.gains(theta)
            return -jnp.max(guards.pair_h2_squared_jax(A, B1, B2, C, D, K)) / cap, {"feasible": jnp.asarray(True)}

        res = adam_loop(certified_objective(cp_, loss0, mu=1e-4), cp_.init(),
                        Optimizer.adam(steps=10, lr=0.05, schedule="constant"), progress=False,
                        control=CertifiedSteps(cp_, record=("gamma",)))
        g = res.recorded[:, 0]
        assert res.accepted.sum() >= 6 and np.all(g[res.accepted] < cap)
        K1 = np.asarray(cp_.gains(res.best_theta))
        chk = check_carried(model, K1, cp_, res.best_theta, **c)["z"]
        assert chk["ok"] and chk["gamma"] <= cap
        assert _blended_worst(model, K1) <= chk["gamma"]
        out[name] = _blended_worst(model, K1)
    assert out["tanaka"] > out["default"]  # measured 6.478 against 6.427


def test_certified_class_inputs():
    with pytest.raises(ValueError, match="^lyapunov: the barrier carries Common"):
        Certified(lyapunov=MembershipDependent())
    with pytest.raises(ValueError, match="^relaxation: expected None or a relaxation"):
        Certified(relaxation="tanaka")
    c = Certified(relaxation=Tanaka(), lyapunov=Common())
    from tsfm_jax.refinement.config import certification_from_dict
    assert certification_from_dict(c.to_dict()) == c


def test_class_flags_and_premises_checked_before_any_solve(monkeypatch):
    """--relaxation / --lyapunov parse to refine's classes (UserError naming the flag, and with
    --uncapped); ParameterDependent() on a model with state premises is refused by refine
    before any SDP, naming `certification`."""
    import argparse

    from tsfm_jax.cli._common import UserError
    from tsfm_jax.cli.refine import certification_arg, class_args
    from tsfm_jax.plants.inverted_pendulum import InvertedPendulum
    from tsfm_jax.refinement import recertify, refine

    ns = argparse.Namespace(relaxation="tanaka", lyapunov="parameter", uncapped=False, mu=None)
    assert class_args(ns) == {"relaxation": Tanaka(), "lyapunov": ParameterDependent()}
    assert certification_arg(ns, None) == Certified(relaxation=Tanaka(), lyapunov=ParameterDependent())
    with pytest.raises(UserError, match="^--relaxation"):
        class_args(argparse.Namespace(relaxation="bogus", lyapunov=None))
    with pytest.raises(UserError, match="^--uncapped: --relaxation and --lyapunov"):
        certification_arg(argparse.Namespace(relaxation="tanaka", lyapunov=None, uncapped=True, mu=None), None)
    p = InvertedPendulum()
    d = design(p, p.default_lam(), p.design_spec())

    def no_solve(*a, **k):
        raise AssertionError("an SDP was solved before the check")

    monkeypatch.setattr(recertify, "certify_gains", no_solve)
    with pytest.raises(ValueError, match="^certification: lyapunov ParameterDependent\\(\\) needs premises"):
        refine(p, d, certification=Certified(lyapunov=ParameterDependent()), progress=False)
