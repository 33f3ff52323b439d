"""The optimizer loop: decrease on a small problem, exact resume, determinism, guarded steps."""

import dataclasses

import equinox as eqx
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


class _QuadCost(eqx.Module):
    """A cost of (K, S) on one case with no simulation: sum (w K)^2 + c sum S^2 + c^2 sum K."""

    def __call__(self, K, S, case, lam):
        return jnp.sum((case["w"] * K) ** 2) + case["c"] * jnp.sum(S ** 2) + case["c"] ** 2 * jnp.sum(K)


@pytest.mark.parametrize("batch_size", [None, 2])
def test_split_gradient_equals_the_direct_one(problem, batch_size):
    """loop.value_and_grad differentiates a loss with a simulated term in three calls (the
    term on its own, then the loss around its linearization); value, aux and gradient equal
    jax.value_and_grad of the whole loss (the same chain rule, summed in another order)."""
    from tsfm_jax.refinement import loop

    p, _ = problem
    model = small_model()
    rng = np.random.default_rng(3)
    theta = jax.tree_util.tree_map(lambda x: x * (1 + 0.1 * rng.normal(size=np.shape(x))), p.init())
    K = p.gains(theta)
    cases = {"w": jnp.asarray(rng.normal(size=(3,) + K.shape)), "c": jnp.asarray(rng.normal(size=(3,)))}
    loss = make_objective(p, model, Objective(h2_weight=1.0, batch_size=batch_size), h2_channels=("z",),
                          case_cost=_QuadCost(), cases=cases)
    key = jax.random.PRNGKey(7)
    (v, aux), g = loop.value_and_grad(loss, theta, key)
    (v0, aux0), g0 = jax.value_and_grad(loss, has_aux=True)(theta, key)
    assert float(v) == pytest.approx(float(v0), rel=1e-13)
    assert float(aux["sim"]) == pytest.approx(float(aux0["sim"]), rel=1e-13) and float(aux["sim"]) != 0.0
    for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(g0), strict=True):
        assert float(np.max(np.abs(np.asarray(b)))) > 0
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-13)
