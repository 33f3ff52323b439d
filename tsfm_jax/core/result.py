"""SimResult: the saved closed-loop trajectory of one case (or a batch: leading axis), and
`Status`, the per-case outcome of the simulation."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._io import jsonable


class Status(eqx.Enumeration):
    """Per-case outcome of a closed-loop simulation (`SimResult.status`); the item names are
    the status strings of the results files and the command line."""

    ok = "the rollout reached the end of the horizon with a finite state"
    max_steps = "the solver's step budget (max_steps) ran out before the end of the horizon"
    diverged = ("the state left the divergence bound |x_i| <= x_max, or turned non-finite; the rollout "
                "stopped there")
    solver_failed = "the ODE solver failed (e.g. the step size fell below its minimum)"


#: the names of `Status`, in the order of their integer codes (`status_code`; equinox keeps the
#: items in definition order in this class attribute, the one place it is read)
STATUS_NAMES: tuple[str, ...] = tuple(Status._name_to_item)
_TREEDEF = jax.tree_util.tree_structure(Status.ok)


def status_code(status: Status) -> Int[Array, "*B"]:
    """The integer codes of a (batched) Status item: the index of each case's status in
    `STATUS_NAMES`, as saved in the sweep's chunk files (the item's single array leaf)."""
    (code,) = jax.tree_util.tree_leaves(status)
    return code


def status_from_code(code: Int[ArrayLike, "*B"]) -> Status:
    """The (batched) Status item of integer codes (the inverse of `status_code`)."""
    code = jnp.asarray(code)
    if not jnp.issubdtype(code.dtype, jnp.integer):
        raise ValueError(f"code: expected integer status codes, got dtype {code.dtype}")
    code = code.astype(jnp.int32)
    if not isinstance(code, jax.core.Tracer) and np.any((np.asarray(code) < 0) | (np.asarray(code) >= len(Status))):
        raise ValueError(f"code: status codes are 0..{len(Status) - 1} ({', '.join(STATUS_NAMES)}), got {code}")
    return jax.tree_util.tree_unflatten(_TREEDEF, [code])


class SimResult(eqx.Module):
    """Saved on the time grid t "T" (a batch adds a leading case axis to every field):
    x "T n", u "T m", sigma "T m" (blended surface value; zeros for PDC), z "T q"
    (plant.outputs), x_d "T n" (desired state; zeros unless tracking), h "T r" (the
    simulated plant's memberships), in_region "T" (plant.in_region at the saved times),
    status (a `Status` item, batched with the cases: compare with `res.status ==
    Status.diverged`, or `res.ok`), left_region "" (the state left the region where the
    T-S model is exact at some saved time), n_steps "" (accepted steps).
    After a stop (divergence, max_steps) the remaining saved values are inf/NaN.

    Actuator limits (`AbstractPlant.actuator_limits`): u is the law's command;
    u_applied "T m" the input the plant received (clip(u, lo, hi) when the loop saturates,
    `SimConfig.saturate`; u itself otherwise, and without limits); z is computed from
    u_applied. at_limit "T": some input's command is at or beyond a finite limit at that
    saved time (against the declared limits, also when the loop does not apply them);
    saturated "": at_limit at some saved time with a finite state. Saturation is a flag,
    not a `Status`: a saturated case that reaches the end is ok. The three default to None
    for a result built by hand (then read as u_applied = u, never at a limit).
    """

    t: Float[Array, "*B T"]
    x: Float[Array, "*B T n"]
    u: Float[Array, "*B T m"]
    sigma: Float[Array, "*B T m"]
    z: Float[Array, "*B T q"]
    x_d: Float[Array, "*B T n"]
    h: Float[Array, "*B T r"]
    in_region: Bool[Array, "*B T"]
    status: Status
    left_region: Bool[Array, "*B"]
    n_steps: Int[Array, "*B"]
    u_applied: Float[Array, "*B T m"] | None = None
    at_limit: Bool[Array, "*B T"] | None = None
    saturated: Bool[Array, "*B"] | None = None

    @property
    def ok(self) -> Bool[Array, "*B"]:
        """The cases whose status is `Status.ok`."""
        return self.status == Status.ok

    @property
    def status_code(self) -> Int[Array, "*B"]:
        """`status_code(self.status)`: the integer codes (indices into STATUS_NAMES)."""
        return status_code(self.status)

    def status_names(self) -> list[str] | str:
        """The status name of the case (a str) or of every case of a batch (a list)."""
        s = np.asarray(self.status_code)
        return STATUS_NAMES[int(s)] if s.ndim == 0 else [STATUS_NAMES[int(v)] for v in s]

    def to_dict(self) -> dict:
        """JSON-able dict; non-finite floats as "inf" / "-inf" / "nan", status as names."""
        d = {name: jsonable(getattr(self, name)) for name in
             ("t", "x", "u", "sigma", "z", "x_d", "h", "in_region", "left_region", "n_steps")}
        for name in ("u_applied", "at_limit", "saturated"):
            if getattr(self, name) is not None:
                d[name] = jsonable(getattr(self, name))
        d["status"] = self.status_names()
        return d
