"""Compile once per structure (issue 27): in one process, a second `refine` (uncapped and
certified) or `simulate` with another design of the same shapes builds no new XLA
executable (a count of jax's backend compiles, not a time), and its numbers are the second
design's own (checked against an independent simulation of that design)."""

import jax
import numpy as np
import pytest

from tsfm_jax.control import make_law
from tsfm_jax.core.costs import resolve_cost
from tsfm_jax.plants import InvertedPendulum
from tsfm_jax.refinement import Certified, Optimizer, Sampling, TrainLam, Uncapped, default_simulation, refine
from tsfm_jax.refinement.cases import sample_cases
from tsfm_jax.sim import make_config, simulate
from tsfm_jax.synthesis import design


@pytest.fixture(scope="module")
def pendulum_designs():
    plant = InvertedPendulum()
    spec = plant.design_spec()
    return plant, design(plant, -4.0, spec), design(plant, -4.5, spec)


def _direct_metrics(plant, d, cases):
    """The training cases' cost metrics of d's law by `simulate` (not refine's compiled code)."""
    res = simulate(cases.plant, make_law(plant.default_law(), d), default_simulation(plant), x0=cases.x0)
    cost = resolve_cost(None, plant, plant.default_law())
    mt = jax.vmap(cost.metrics)(res, cases.plant)
    return {k: float(np.mean(mt[k])) for k in cost.names}


@pytest.mark.parametrize("certification", [Uncapped(), Certified()], ids=["uncapped", "certified"])
def test_a_second_refine_of_the_same_shapes_compiles_nothing(pendulum_designs, compile_counter, certification):
    plant, d1, d2 = pendulum_designs
    kw = dict(optimizer=Optimizer.adam(steps=2), cases=Sampling(train=2, heldout=2), certification=certification,
              progress=False)
    r1 = refine(plant, d1, **kw)
    with compile_counter as c:
        r2 = refine(plant, d2, **kw)
    assert c.n == 0, f"the second refine compiled {c.n} executable(s): {c.names}"
    # the second run trained d2 (not the first run's constants): its "before" figures are d2's
    train = sample_cases(plant, 2, 0)
    direct = _direct_metrics(plant, d2, train)
    assert r2.initial is d2
    for k, v in direct.items():
        assert r2.train.before.metrics[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
        assert abs(r1.train.before.metrics[k] - v) > 1e-6 * max(abs(v), 1e-12), k
    assert np.all(np.isfinite(np.asarray(r2.history)[np.asarray(r2.accepted, bool)]))


def test_a_second_simulate_of_another_design_compiles_nothing(pendulum_designs, compile_counter):
    plant, d1, d2 = pendulum_designs
    cfg = make_config(2.0, n_save=41)
    x1 = simulate(plant, make_law(plant.default_law(), d1), cfg).x
    with compile_counter as c:
        x2 = simulate(plant, make_law(plant.default_law(), d2), cfg).x
        x2.block_until_ready()
    assert c.n == 0, f"the second simulate compiled {c.n} executable(s): {c.names}"
    assert np.all(np.isfinite(np.asarray(x2))) and not np.allclose(np.asarray(x1), np.asarray(x2))


def test_a_certified_refine_reuses_the_uncapped_ones_rollout_gradient(pendulum_designs, compile_counter,
                                                                       monkeypatch):
    """The rollouts' reverse pass (loop.value_and_grad's middle call) depends on the
    simulated term alone, so a certified refine of the same design, cases and law calls it
    without compiling it again after an uncapped one, and so does a refine that trains
    lambda (3 training cases: shapes no other test here uses)."""
    from tsfm_jax.refinement import loop

    calls = []
    term_vg = loop._term_value_and_grad
    monkeypatch.setattr(loop, "_term_value_and_grad", lambda *a: calls.append(1) or term_vg(*a))
    plant, d1, _ = pendulum_designs
    kw = dict(optimizer=Optimizer.adam(steps=2), cases=Sampling(train=3, heldout=2), progress=False)
    with compile_counter as first:
        r1 = refine(plant, d1, certification=Uncapped(), **kw)
    assert "jit(_term_value_and_grad)" in first.names and calls, first.names
    calls.clear()
    with compile_counter as second:
        r2 = refine(plant, d1, certification=Certified(), **kw)
    assert calls, "the certified refine did not differentiate its simulated term on its own"
    assert "jit(_term_value_and_grad)" not in second.names, second.names
    # lambda trained: the term gets lambda as an array either way (the design's where fixed)
    calls.clear()
    with compile_counter as third:
        r3 = refine(plant, d1, certification=Uncapped(), lam=TrainLam(), **kw)
    assert calls and "jit(_term_value_and_grad)" not in third.names, third.names
    assert r3.design.lam != d1.lam
    # both trained from the same start on the same cases
    assert r2.train.before.metrics == r1.train.before.metrics
    assert np.isfinite(r2.history[0]) and r2.history[0] == pytest.approx(r1.history[0], rel=1e-12)
