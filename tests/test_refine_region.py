"""Certified refinement carries the region of validity (refinement/region_barrier.py): the
start's region point is strictly inside the region barrier's set; every accepted iterate of
a run whose objective pushes the invariant ellipsoid out (it shrinks the gains) keeps a
region certificate, checked in NumPy on the carried X (synthesis.region.region_check) and
by the independent fixed-gain analysis SDP at that iterate's gains; the same run without
the region barrier (what the steps did before it) leaves the region, and the same
independent check says so. No simulation: an objective on the gains alone."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.core.region import Disturbance, RegionRequest
from tsfm_jax.plants.inverted_pendulum import InvertedPendulum
from tsfm_jax.refinement import (
    Certified,
    CertifiedSteps,
    Optimizer,
    Parametrization,
    adam_loop,
    certify_fixed,
)
from tsfm_jax.refinement.capped import (
    certified_objective,
    certified_parametrization,
    check_carried_region,
    resolve_caps,
)
from tsfm_jax.synthesis import Specification, as_system, compute_scaling, design
from tsfm_jax.synthesis.region import certify_region


@pytest.fixture(scope="module")
def start():
    p = InvertedPendulum()
    req = RegionRequest(InitialSet.box([-0.3, -0.3], [0.3, 0.3]), Disturbance(1.0, "peak"))
    d = design(p, p.default_lam(), Specification(objective=("angle",), bounds={"effort": 1.0}, region=req))
    assert d.verified and d.certificate.region.verified
    model = p.ts_model()
    par = Parametrization.from_design(d, *[np.asarray(v) for v in d.spec.scaling])
    K0 = np.asarray(par.gains(par.init()))
    cert = certify_fixed(model, K0, d)
    dist = dataclasses.replace(req.disturbance, alpha=d.certificate.region.alpha)
    rq = dataclasses.replace(d.spec.region, disturbance=dist)
    rc = certify_region(model, K0, rq, bisect=False)
    assert rc.verified
    # loose H2 caps: the region is what binds
    caps = resolve_caps({c: 100 * g for c, g in cert.gamma.items()}, cert, d.spec)
    return model, d, par, K0, cert, rq, rc, caps


def cparam_of(start, region=True):
    model, d, par, K0, cert, rq, rc, caps = start
    return certified_parametrization(par, model, cert, caps, compute_scaling(as_system(model), "auto"),
                                     region=rc if region else None)


@pytest.mark.slow
def test_start_region_is_strictly_inside(start):
    """The fixed-gain analysis point of the start gains is strictly inside the region
    barrier's set; Newton centring keeps it inside and its NumPy check verified."""
    model, d, par, K0, cert, rq, rc, caps = start
    cp_ = cparam_of(start)
    th = cp_.init()
    assert bool(cp_.feasible(th)) and np.isfinite(float(cp_.barrier(th)))
    assert float(cp_.region_ratio(th)) == pytest.approx(max(rc.face_ratios), rel=1e-9)
    thc = cp_.center(th)
    assert bool(cp_.feasible(thc)) and float(cp_.barrier(thc)) < float(cp_.barrier(th))
    chk = check_carried_region(model, K0, cp_, thc, rc)
    assert chk.verified and chk.decay_margin > 0 and max(chk.face_ratios) < 1 and max(chk.set_values) < 1


def _run(cp_, K0, steps):
    def base(theta, key):  # smaller gains: a slower loop, a larger invariant ellipsoid
        K = cp_.gains(theta)
        return jnp.sum(K ** 2) / np.sum(K0 ** 2), {"feasible": jnp.asarray(True)}

    seen = []
    res = adam_loop(certified_objective(cp_, base, mu=1e-4), cp_.init(),
                    Optimizer.adam(steps=steps, lr=0.1, schedule="constant"), progress=False,
                    control=CertifiedSteps(cp_), callback=lambda k, th, v, aux: seen.append(th))
    return res, seen


@pytest.mark.slow
def test_every_accepted_iterate_keeps_the_region(start):
    """With the region barrier every accepted iterate's carried (X_region, mu) passes the
    NumPy check at that iterate's gains, and the independent analysis SDP certifies a
    region there too, while the objective drives the ellipsoid to the faces. Without it
    (the mutation: the region left out of the step check) the same run leaves the region
    within a few steps, and the same check catches it."""
    model, d, par, K0, cert, rq, rc, caps = start
    cp_ = cparam_of(start)
    res, seen = _run(cp_, K0, 8)
    assert res.accepted.sum() >= 6 and len(seen) >= 6
    worst = 0.0
    for th in seen:
        K = np.asarray(cp_.gains(th))
        car = check_carried_region(model, K, cp_, th, rc)
        assert car.verified, car.reasons
        assert certify_region(model, K, rq, bisect=False).verified
        worst = max(worst, max(car.face_ratios))
    shrink = float(np.sum(np.asarray(cp_.gains(seen[-1])) ** 2) / np.sum(K0 ** 2))
    assert shrink < 0.5 and worst > 0.99  # the objective did push against the faces
    ratio = np.asarray(res.recorded)[:, -1]
    assert np.all(ratio[res.accepted] < 1)
    # the mutation: the same run with the region out of the step check
    bare = cparam_of(start, region=False)
    _, seen_bare = _run(bare, K0, 8)
    lost = [not certify_region(model, np.asarray(bare.gains(th)), rq, bisect=False).verified for th in seen_bare]
    assert any(lost)


def test_region_flag_is_checked():
    with pytest.raises(ValueError, match="^region: must be True or False"):
        Certified(region="yes")
    assert Certified().to_dict()["region"] is True


@pytest.mark.slow
def test_refine_reports_the_region_carried_or_dropped(start):
    """refine on the pendulum with a region request: the run says the region was carried,
    its NumPy check on the returned gains verifies and the returned design holds a verified
    region (also when it holds the carried H2 certificate); with Certified(region=False) the
    run says the region was dropped, in its record, its notes and the CLI summary."""
    from tsfm_jax.cli.refine import summary
    from tsfm_jax.refinement import Objective, Sampling, refine
    from tsfm_jax.refinement.result import CertifiedRun

    model, d, *_ = start
    p = InvertedPendulum()
    kw = {"optimizer": Optimizer.adam(steps=3), "cases": Sampling(train=2, heldout=2),
          "objective": Objective(train_steps=400), "progress": False}
    r = refine(p, d, **kw)
    reg = r.certified.region
    assert reg["carried"] and reg["final_verified"] and max(reg["final_face_ratios"]) < 1
    fr = np.asarray(reg["face_ratio"])
    assert np.all(fr[r.accepted] < 1)
    assert r.design.certificate.region is not None and r.design.certificate.region.verified and r.design.verified
    assert "region of validity: carried at every accepted step" in summary(r)
    assert CertifiedRun.from_dict(r.certified.to_dict()).region == reg
    off = refine(p, d, certification=Certified(region=False), **kw)
    assert not off.certified.region["carried"] and off.certified.region["note"].startswith("dropped")
    assert any("region of validity dropped" in n for n in off.notes)
    assert "region of validity: dropped" in summary(off)
