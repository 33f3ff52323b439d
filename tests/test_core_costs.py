"""Costs are recognized by their base class: `resolve_cost` passes an `AbstractCost` through,
wraps a plain callable, and refuses an object that only looks like a cost; the named costs
are final subclasses of AbstractCost, and a subclass that leaves out a part cannot be built."""

import jax.numpy as jnp
import pytest

from tsfm_jax.core import AbstractCost, CallableCost, HalfCarCost, TrackingCost, resolve_cost
from tsfm_jax.plants import HalfCar


class Quadratic(AbstractCost):
    names = ("q",)

    def metrics(self, res, plant):
        return {"q": jnp.sum(res.x ** 2), "ok": res.ok}

    def from_metrics(self, mt):
        return jnp.where(mt["ok"], mt["q"], jnp.nan)

    def normalized(self, mt):
        return self


class LooksLikeACost:
    """Every attribute a cost has, but not an AbstractCost (the old duck test took it)."""

    names = ("q",)

    def metrics(self, res, plant):
        raise AssertionError("never called")

    from_metrics = normalized = metrics


def test_an_abstract_cost_is_used_as_is_and_a_look_alike_is_refused():
    cost = Quadratic()
    assert resolve_cost(cost, HalfCar(), "smc") is cost
    assert isinstance(resolve_cost(lambda r, p: 0.0, HalfCar(), "smc"), CallableCost)
    with pytest.raises(ValueError, match="cost: expected None, an AbstractCost or a callable"):
        resolve_cost(LooksLikeACost(), HalfCar(), "smc")


def test_the_named_costs_are_abstract_costs_and_the_base_needs_every_part():
    assert all(issubclass(c, AbstractCost) for c in (HalfCarCost, TrackingCost, CallableCost))
    assert isinstance(resolve_cost(None, HalfCar(), "smc"), HalfCarCost)

    class NoNames(AbstractCost):
        def metrics(self, res, plant):
            return {}

        def from_metrics(self, mt):
            return jnp.zeros(())

        def normalized(self, mt):
            return self

    with pytest.raises(TypeError, match="names"):
        NoNames()
