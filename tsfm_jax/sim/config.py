"""Solver and saving options of a closed-loop run (one static description per sweep)."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


class SimConfig(eqx.Module):
    """ts: saved times "T" (an array leaf, so new times do not recompile); the rest is static.

    x_max: a case whose ||x||_inf exceeds it (or becomes non-finite) is stopped and marked
    "diverged" (a terminating event, so a blown-up case does not burn max_steps).
    controller: None -> diffrax.PIDController(rtol, atol); pass
    diffrax.ConstantStepSize() (with dt0) for a fixed step.
    steps: None (diffrax, the fields above) or the number of fixed RK4 steps of the
    training integrator (`sim.fixed`; rtol, atol, solver, controller, adjoint unused).
    saturate: apply the plant's actuator limits (`AbstractPlant.actuator_limits`), u_applied
    = clip(u, lo, hi) inside the vector field (default); False integrates the law's command
    as it is (the results are then those of a plant without limits, bit for bit).
    """

    ts: Float[Array, " T"]
    t0: float = eqx.field(static=True, default=0.0)
    t1: float = eqx.field(static=True, default=1.0)
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-9)
    max_steps: int = eqx.field(static=True, default=16384)
    dt0: float | None = eqx.field(static=True, default=None)
    x_max: float = eqx.field(static=True, default=1e6)
    solver: diffrax.AbstractSolver = diffrax.Tsit5()
    controller: diffrax.AbstractStepSizeController | None = None
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint()
    steps: int | None = eqx.field(static=True, default=None)
    saturate: bool = eqx.field(static=True, default=True)

    @property
    def save_every(self) -> int:
        """Fixed steps between saved points (steps / (n_save - 1)); fixed-step configs only."""
        return self.steps // max(int(self.ts.shape[0]) - 1, 1)

    def step_controller(self):
        if self.controller is not None:
            return self.controller
        return diffrax.PIDController(rtol=self.rtol, atol=self.atol)


def make_config(t1: float, *, ts=None, n_save: int = 101, t0: float = 0.0, rtol: float = 1e-6,
                atol: float = 1e-9, max_steps: int = 16384, solver=None, dt0: float | None = None,
                controller=None, adjoint=None, x_max: float = 1e6, steps: int | None = None,
                saturate: bool = True) -> SimConfig:
    """Validated SimConfig (ValueError naming the argument). ts: saved times in [t0, t1]
    (default: n_save equally spaced, both ends included).

    steps: run the fixed-step RK4 training integrator (`sim.fixed`) with this many steps
    instead of diffrax; the saved times must then be equally spaced from t0 to t1 with
    (n_save - 1) dividing steps, and solver / controller / dt0 / adjoint are refused.

    saturate: apply the plant's actuator limits in the loop (True, default) or not (False:
    the command u drives the plant unclipped; the limits are still reported against)."""
    t0, t1 = float(t0), float(t1)
    if not (np.isfinite(t1) and np.isfinite(t0) and t1 > t0):
        raise ValueError(f"t1: must be finite and > t0 = {t0}, got {t1}")
    if ts is None:
        if int(n_save) < 2:
            raise ValueError(f"n_save: must be >= 2, got {n_save}")
        ts = np.linspace(t0, t1, int(n_save))
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size < 1 or ts[0] < t0 or ts[-1] > t1 or np.any(np.diff(ts) < 0):
        raise ValueError(f"ts: must be 1-D, non-decreasing, inside [t0, t1] = [{t0}, {t1}]")
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: must be finite and > 0, got {v}")
    if int(max_steps) < 1:
        raise ValueError(f"max_steps: must be >= 1, got {max_steps}")
    if dt0 is not None and not (np.isfinite(dt0) and dt0 > 0):
        raise ValueError(f"dt0: must be finite and > 0, got {dt0}")
    if controller is not None and isinstance(controller, diffrax.ConstantStepSize) and dt0 is None:
        raise ValueError("dt0: required with a constant step size")
    if not (x_max > 0):
        raise ValueError(f"x_max: must be > 0, got {x_max}")
    if not isinstance(saturate, (bool, np.bool_)):
        raise ValueError(f"saturate: must be True or False, got {saturate!r}")
    if steps is not None:
        _check_fixed(steps, ts, t0, t1, solver=solver, controller=controller, dt0=dt0, adjoint=adjoint)
        steps = int(steps)
    return SimConfig(ts=jnp.asarray(ts), t0=t0, t1=t1, rtol=float(rtol), atol=float(atol),
                     max_steps=int(max_steps), dt0=None if dt0 is None else float(dt0), x_max=float(x_max),
                     solver=diffrax.Tsit5() if solver is None else solver, controller=controller,
                     adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
                     steps=steps, saturate=bool(saturate))


def _check_fixed(steps, ts, t0, t1, **diffrax_only) -> None:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps: must be a whole number >= 1 (fixed RK4 steps), got {steps!r}")
    given = [k for k, v in diffrax_only.items() if v is not None]
    if given:
        raise ValueError(f"steps: the fixed-step RK4 integrator takes no {', '.join(given)} (diffrax options)")
    n = ts.size - 1
    grid = np.linspace(t0, t1, n + 1)
    if n < 1 or steps % n or not np.allclose(ts, grid, rtol=0, atol=1e-12 * max(1.0, abs(t1))):
        raise ValueError(f"steps: the saved times must be {n + 1} equally spaced points from t0 to t1 "
                         f"with n_save - 1 = {n} dividing steps = {steps} (they lie on the step grid)")
