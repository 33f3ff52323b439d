"""The optimizer loop: decrease on a small problem, exact resume, determinism, guarded steps."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_refine_params import LAM, small_model

from tsfm_jax.refinement import (
    Checkpoint,
    Objective,
    Optimizer,
    Parametrization,
    adam_loop,
    aggregate,
    make_objective,
)
from tsfm_jax.synthesis import Specification, design


@pytest.fixture(scope="module")
def problem():
    model = small_model()
    d = design(model, LAM, Specification(objective=("z",), lmi_surfaces=False))
    p = Parametrization.from_design(d, *[np.asarray(v) for v in d.spec.scaling])
    return p, make_objective(p, model, Objective(h2_weight=1.0), h2_channels=("z",))


def leaves(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def test_objective_decreases(problem):
    p, loss = problem
    res = adam_loop(loss, p.init(), Optimizer.adam(steps=40, lr=0.03), progress=False)
    assert res.history[0] == pytest.approx(1.0)  # normalized by its value at the LMI design
    assert res.best_value < 0.985 * res.history[0]
    assert float(loss(res.best_theta, None)[0]) == pytest.approx(res.best_value, rel=1e-12)


def test_resume_equals_uninterrupted(problem, tmp_path):
    p, loss = problem
    opt, kw = Optimizer.adam(steps=12, lr=0.03), dict(seed=3, progress=False)
    full = adam_loop(loss, p.init(), opt, **kw)
    ck = Checkpoint(tmp_path / "ck.npz", every=4)
    part = adam_loop(loss, p.init(), dataclasses.replace(opt, checkpoint=ck, stop_after=6), **kw)
    assert part.steps_run == 6 and np.isnan(part.history[6:]).all()
    rest = adam_loop(loss, p.init(), dataclasses.replace(opt, checkpoint=ck), **kw)
    assert rest.resumed_from == 6 and rest.steps_run == 6
    np.testing.assert_array_equal(rest.history, full.history)
    for a, b in zip(leaves(rest.best_theta), leaves(full.best_theta), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="another run"):
        adam_loop(loss, p.init(), Optimizer.adam(steps=12, lr=0.01, checkpoint=ck), **kw)
    with pytest.raises(ValueError, match="optimizer: expected an Optimizer"):
        adam_loop(loss, p.init(), "adam")


def test_deterministic_minibatch_keys():
    # a loss that depends on the per-step key: identical runs for a seed, different for another
    def loss(theta, key):
        w = jax.random.normal(key, (3,))
        return jnp.sum((theta - w) ** 2), {"feasible": jnp.asarray(True)}

    a = adam_loop(loss, jnp.zeros(3), Optimizer.adam(steps=8, lr=0.1), seed=1, progress=False)
    b = adam_loop(loss, jnp.zeros(3), Optimizer.adam(steps=8, lr=0.1), seed=1, progress=False)
    c = adam_loop(loss, jnp.zeros(3), Optimizer.adam(steps=8, lr=0.1), seed=2, progress=False)
    np.testing.assert_array_equal(a.history, b.history)
    assert not np.array_equal(a.history, c.history)


def test_infeasible_steps_are_rejected():
    # feasible only for x < 1: the loop must never accept a point with x >= 1
    def loss(x, key):
        return -x[0], {"feasible": x[0] < 1.0}

    seen = []
    res = adam_loop(loss, jnp.zeros(1), Optimizer.adam(steps=60, lr=0.3, schedule="constant"), progress=False,
                    callback=lambda k, th, v, aux: seen.append(float(th[0])))
    assert max(seen) < 1.0 and not res.accepted.all()
    assert np.isnan(res.history[~res.accepted]).all()
    assert res.best_value == pytest.approx(-max(seen))


def test_aggregates():
    c = jnp.arange(10.0)
    assert float(aggregate(c, "mean")) == 4.5
    assert float(aggregate(c, "max")) == 9.0
    assert float(aggregate(c, "cvar", 0.2)) == 8.5
    with pytest.raises(ValueError):
        aggregate(c, "median")
