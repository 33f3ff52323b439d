"""SimResult: the saved closed-loop trajectory of one case (or a batch: leading axis)."""

from __future__ import annotations

import equinox as eqx
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._io import jsonable

#: per-case status codes
OK, MAX_STEPS, DIVERGED, FAILED = 0, 1, 2, 3
STATUS_NAMES = ("ok", "max_steps", "diverged", "solver_failed")


class SimResult(eqx.Module):
    """Saved on the time grid t "T" (a batch adds a leading case axis to every field):
    x "T n", u "T m", sigma "T m" (blended surface value; zeros for PDC), z "T q"
    (plant.outputs), x_d "T n" (desired state; zeros unless tracking), h "T r" (the
    simulated plant's memberships), in_region "T" (plant.in_region at the saved times),
    status "" (OK / MAX_STEPS / DIVERGED / FAILED), left_region "" (the state left the
    region where the T-S model is exact at some saved time), n_steps "" (accepted steps).
    After a stop (divergence, max_steps) the remaining saved values are inf/NaN.
    """

    t: Float[Array, "*B T"]
    x: Float[Array, "*B T n"]
    u: Float[Array, "*B T m"]
    sigma: Float[Array, "*B T m"]
    z: Float[Array, "*B T q"]
    x_d: Float[Array, "*B T n"]
    h: Float[Array, "*B T r"]
    in_region: Bool[Array, "*B T"]
    status: Int[Array, "*B"]
    left_region: Bool[Array, "*B"]
    n_steps: Int[Array, "*B"]

    @property
    def ok(self):
        return self.status == OK

    def status_names(self) -> list[str] | str:
        s = np.asarray(self.status)
        return STATUS_NAMES[int(s)] if s.ndim == 0 else [STATUS_NAMES[int(v)] for v in s]

    def to_dict(self) -> dict:
        """JSON-able dict; non-finite floats as "inf" / "-inf" / "nan", status as names."""
        d = {name: jsonable(getattr(self, name)) for name in
             ("t", "x", "u", "sigma", "z", "x_d", "h", "in_region", "left_region", "n_steps")}
        d["status"] = self.status_names()
        return d
