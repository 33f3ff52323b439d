"""Issue 26's flexible-joint arm (tests/_flexible_arm.py, written from docs/OWN_PLANT.md): the
peak input bound beyond the pendulum. The form (c) input-bound design had no point for any
u_max with the default tangent beta = 1/(1 + |lam|) (the row block beta (G + G') - beta^2 X
>= 0 at the first solve); the design now retries beta / 10 and beta / 100. The fixed-gain
analysis (form (b), common X) of the H2 design certifies a torque bound within 2x of the
simulated peak."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from _flexible_arm import FlexibleArm  # noqa: E402

from tsfm_jax.control import PDC  # noqa: E402
from tsfm_jax.sim import make_config, simulate  # noqa: E402
from tsfm_jax.synthesis import certify_gains, design  # noqa: E402


@pytest.fixture(scope="module")
def arm():
    p = FlexibleArm()
    return p, design(p, p.default_lam())


def test_model_is_exact_and_h2_design_certified(arm):
    p, d = arm
    rep = p.check_model(n_points=2000)
    assert rep["vector_field_max_rel_error"] < 1e-10
    assert d.verified, d.reasons
    assert d.r == 4


def test_fixed_gain_input_bound_within_2x_of_simulated_peak(arm):
    p, d = arm
    c = certify_gains(p, d.K, ("angle",), lam=d.lam, input_bound=(200.0,), initial_set=p.initial_set())
    mu = c.input_bound.mu[0]
    n = 96
    x0 = p.initial_set().sample(np.random.default_rng(0), n)  # the 16 vertices first
    res = simulate(p.sample(n, seed=0).plant, PDC.from_design(d), make_config(5.0), x0=x0)
    peak = float(np.max(np.abs(np.asarray(res.u))))
    assert peak <= mu <= 2 * peak
    # the bound is at least max_j |K_j v| over the vertices (u at t = 0 with h concentrated on rule j)
    V = p.initial_set().vertices
    assert mu >= max(abs(float(K[0] @ v)) for K in d.K for v in V)


@pytest.mark.slow
def test_input_bound_design_has_a_point(arm):
    """u_max = 200 N m from the declared box: no point with beta = 1/6 before the fix."""
    p, _ = arm
    d = design(p, p.default_lam(), dataclasses.replace(p.design_spec(), input_bound=200.0))
    assert d.verified, d.reasons
    assert d.certificate.input_bound.mu[0] <= 200.0 * (1 + 1e-6)
    assert d.spec.extra["peak_beta"] < 1.0 / 6.0


def test_input_bound_below_form_c_reach_certified_by_fixed_gains(arm, monkeypatch):
    """u_max = 14 N m: form (c) has no point at any beta; the design without the bound,
    its gains fixed, certifies 13.9 N m from the box (within 2x of the simulated peak of
    test_fixed_gain_input_bound_within_2x_of_simulated_peak). The package's IPM proves
    each infeasible attempt infeasible (its normalized dual ray) in well under its 100
    iterations: with the old test (the ray's objective 1e6 times the primal one's) 8 of
    them ran into the limit as solver_error."""
    from tsfm_jax.synthesis import _ipm

    solves, orig = [], _ipm.solve_lmi
    monkeypatch.setattr(_ipm, "solve_lmi", lambda *a, **k: solves.append(orig(*a, **k)) or solves[-1])
    p, d0 = arm
    d = design(p, p.default_lam(), dataclasses.replace(p.design_spec(), input_bound=14.0))
    assert solves, "the input-bound attempts are sized for the package's IPM (Auto)"
    assert {o["status"] for o in solves} <= {"optimal", "optimal_inaccurate", "infeasible"}, \
        [(o["status"], o["iterations"]) for o in solves]
    assert max(o["iterations"] for o in solves if o["status"] == "infeasible") <= 70
    assert d.verified, d.reasons
    ib = d.certificate.input_bound
    assert ib is not None and ib.mu[0] <= 14.0 and not ib.reasons
    assert "fixed-gain analysis" in d.spec.extra["input_bound_by"]
    assert d.spec.input_bound == (14.0,)
    np.testing.assert_allclose(d.K, d0.K, rtol=1e-6, atol=1e-9)  # the H2 design's gains
