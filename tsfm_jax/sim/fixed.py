"""A fixed-step RK4 closed loop by `lax.scan`: the training integrator.

`make_config(..., steps=N)` selects it: N classical Runge-Kutta steps of h = (t1 - t0) / N
(4 right-hand-side evaluations each), the state saved every N / (n_save - 1) steps, so the
saved times are points of the step grid and need no interpolation. Reverse-mode
differentiation goes through plain `lax.scan` (each step's values are kept for the reverse
pass, no recomputation), which XLA compiles and runs several times faster than diffrax's
adaptive loop with its checkpointed while loop, its step-size controller and its dense
output (experiments/benchmarks/grad.py measures both). Its error is that of RK4 at step h,
not controlled: pick N by comparing the cost with the adaptive solve (the benchmark reports
`cost_rel_dev`), use it for training and evaluate with the adaptive solver (refinement's
`Objective(train_steps=N)` does exactly that).

No event stops a blown-up case: a case whose saved states leave |x_k| <= x_max (or become
non-finite) is marked DIVERGED after the fact; the result has the same fields as the
adaptive one (`closed_loop.rollout`), n_steps = N.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..core.result import Status
from .config import SimConfig


def _axpy(y, k, c):
    return jax.tree_util.tree_map(lambda a, b: a + c * b, y, k)


def rk4_solve(f, y0, cfg: SimConfig):
    """States at cfg.ts (a leading axis of length n_save on every leaf of y0) of
    y' = f(t, y) by cfg.steps RK4 steps; ts must be the step grid's every `cfg.save_every`-th
    point (make_config checks it)."""
    h = (cfg.t1 - cfg.t0) / cfg.steps
    every = cfg.save_every

    def step(y, i):
        t = cfg.t0 + i * h
        k1 = f(t, y)
        k2 = f(t + 0.5 * h, _axpy(y, k1, 0.5 * h))
        k3 = f(t + 0.5 * h, _axpy(y, k2, 0.5 * h))
        k4 = f(t + h, _axpy(y, k3, h))
        y = jax.tree_util.tree_map(lambda a, b, c, d, e: a + (h / 6.0) * (b + 2.0 * c + 2.0 * d + e),
                                   y, k1, k2, k3, k4)
        return y, None

    def segment(y, j):
        y, _ = jax.lax.scan(step, y, j * every + jnp.arange(every))
        return y, y

    n_seg = cfg.steps // every
    _, ys = jax.lax.scan(segment, y0, jnp.arange(n_seg))
    return jax.tree_util.tree_map(lambda a0, a: jnp.concatenate([a0[None], a]), y0, ys)


def fixed_status(xs, x_max: float) -> Status:
    """Status.ok, or Status.diverged when some saved state is non-finite or beyond x_max."""
    bad = ~jnp.all(jnp.abs(xs) <= x_max)  # NaN fails every comparison
    return Status.where(bad, Status.diverged, Status.ok)
