"""Simulated per-case costs of the refinement (docs/METHOD.md sections 8, 9).

Example 2 (half-car, SMC law of eqs. (22)-(25)):
    J = (rms_heave / ref_heave + rms_pitch / ref_pitch) / 2
        + ratio_weight * sum_k relu(ratio_k - ratio_target)^2,
ratios k = max |stroke| / stroke_max, max |tire load| / static load, max |u| / force_max
(each front and rear; ref. [30]'s constraints are ratio <= 1). ref_* normalize the RMS
accelerations (the LMI design's training mean by default), so J ~ 1 at the start when
the constraints hold.
Example 1 (mass-spring, tracking law of eqs. (60)-(75)):
    J = tracking_ise / ref_ise + energy_weight * control_energy / ref_energy.

Any plant: the plant's `default_cost(law)` (TrackingCost unless the plant says otherwise),
or a user callable cost(res: SimResult, plant) -> scalar, wrapped by `CallableCost`
(normalized by its mean over the LMI design's training cases). `resolve_cost` picks.

A cost is an `AbstractCost` (`names`, `metrics`, `from_metrics`, `normalized`); the costs
here are its final subclasses. A named cost of your own is one subclass.

A case whose rollout does not finish (diverged, max_steps) costs NaN, which the loop
rejects (refinement/loop.py). Peaks are taken over the saved grid.

No `from __future__ import annotations` here: equinox reads the `AbstractClassVar`
annotation at class creation.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from equinox import AbstractClassVar

from .metrics import case_metrics
from .result import SimResult


def half_car_metrics(res: SimResult, plant) -> dict:
    """rms_heave (m/s^2), rms_pitch (rad/s^2) and the peak constraint ratios of one half-car
    case, as `core.metrics.case_metrics` defines them (strokes / stroke_max, tire loads /
    static loads, forces / force_max; each the max over front and rear)."""
    m = case_metrics(res, plant)
    return {"rms_heave": m["rms_heave"], "rms_pitch": m["rms_pitch"],
            "stroke_ratio": m["max_stroke_ratio"], "tire_load_ratio": m["max_tire_load_ratio"],
            "force_ratio": m["max_force_ratio"], "ok": res.ok}


def tracking_metrics(res: SimResult, plant) -> dict:
    """tracking_ise = int ||x - x_d||^2 dt and control_energy = int ||u||^2 dt of one case
    (`core.metrics.case_metrics`)."""
    m = case_metrics(res, plant)
    return {"tracking_ise": m["tracking_ise"], "control_energy": m["control_energy"], "ok": res.ok}


class AbstractCost(eqx.Module):
    """A per-case refinement cost: the metrics of one case (`metrics`), the cost from them
    (`from_metrics`, NaN for a case that did not finish), and the same cost normalized on a
    batch of metrics (`normalized`, e.g. by the LMI design's training means). `names`: the
    metrics reported beside the cost (keys of `metrics`, besides "ok")."""

    names: AbstractClassVar[tuple[str, ...]]

    @abc.abstractmethod
    def metrics(self, res: SimResult, plant) -> dict:
        """{name: scalar} of one case (a `SimResult` without a case axis), with "ok"."""

    @abc.abstractmethod
    def from_metrics(self, mt: dict) -> jax.Array:
        """The cost of one case from its `metrics` (NaN where not mt["ok"])."""

    @abc.abstractmethod
    def normalized(self, mt: dict) -> "AbstractCost":
        """The same cost with its references set from batched metrics `mt`."""


class HalfCarCost(AbstractCost):
    """Example 2 cost (module docstring) from `half_car_metrics`."""

    ref_heave: float = 1.0
    ref_pitch: float = 1.0
    ratio_weight: float = 100.0
    ratio_target: float = 0.97

    names = ("rms_heave", "rms_pitch", "stroke_ratio", "tire_load_ratio", "force_ratio")

    def metrics(self, res: SimResult, plant) -> dict:
        return half_car_metrics(res, plant)

    def from_metrics(self, mt: dict) -> jax.Array:
        perf = 0.5 * (mt["rms_heave"] / self.ref_heave + mt["rms_pitch"] / self.ref_pitch)
        pen = sum(jax.nn.relu(mt[k] - self.ratio_target) ** 2
                  for k in ("stroke_ratio", "tire_load_ratio", "force_ratio"))
        return jnp.where(mt["ok"], perf + self.ratio_weight * pen, jnp.nan)

    def normalized(self, mt: dict) -> "HalfCarCost":
        """The same cost with ref_* set to the means of the given (batched) metrics."""
        return eqx.tree_at(lambda c: (c.ref_heave, c.ref_pitch), self,
                           (float(jnp.mean(mt["rms_heave"])), float(jnp.mean(mt["rms_pitch"]))))


class TrackingCost(AbstractCost):
    """Example 1 cost (module docstring) from `tracking_metrics`."""

    ref_ise: float = 1.0
    ref_energy: float = 1.0
    energy_weight: float = 0.1

    names = ("tracking_ise", "control_energy")

    def metrics(self, res: SimResult, plant) -> dict:
        return tracking_metrics(res, plant)
    def from_metrics(self, mt: dict) -> jax.Array:
        J = mt["tracking_ise"] / self.ref_ise + self.energy_weight * mt["control_energy"] / self.ref_energy
        return jnp.where(mt["ok"], J, jnp.nan)

    def normalized(self, mt: dict) -> "TrackingCost":
        return eqx.tree_at(lambda c: (c.ref_ise, c.ref_energy), self,
                           (float(jnp.mean(mt["tracking_ise"])), float(jnp.mean(mt["control_energy"]))))


class CallableCost(AbstractCost):
    """A user cost fn(res: SimResult of one case, plant) -> scalar (pure JAX, differentiable
    in the trajectory), divided by `ref` (its training mean for the LMI design)."""

    fn: object
    ref: float = 1.0

    names = ("cost",)

    def metrics(self, res: SimResult, plant) -> dict:
        return {"cost": jnp.asarray(self.fn(res, plant), dtype=float).reshape(()), "ok": res.ok}

    def from_metrics(self, mt: dict) -> jax.Array:
        return jnp.where(mt["ok"], mt["cost"] / self.ref, jnp.nan)

    def normalized(self, mt: dict) -> "CallableCost":
        ref = float(jnp.mean(jnp.abs(mt["cost"])))
        return eqx.tree_at(lambda c: c.ref, self, ref if ref > 0 and jnp.isfinite(ref) else 1.0)


def resolve_cost(cost, plant, law: str) -> AbstractCost:
    """The refinement cost: None -> plant.default_cost(law); an `AbstractCost` as is; any
    other callable -> CallableCost(cost)."""
    if cost is None:
        return plant.default_cost(law)
    if isinstance(cost, AbstractCost):
        return cost
    if callable(cost):
        return CallableCost(fn=cost)
    raise ValueError(f"cost: expected None, an AbstractCost or a callable (SimResult, plant) -> scalar, "
                     f"got {type(cost).__name__}")
