"""Adam over a PyTree of parameters with a learning-rate schedule, guarded steps, a
progress bar and exact checkpoint / resume.

Determinism: the only randomness is the per-step key fold_in(PRNGKey(seed), step) passed
to the loss (e.g. to pick a minibatch of load cases); it depends on the step number alone,
so a run resumed from a checkpoint repeats an uninterrupted one step for step.

Guarded steps: the loss returns (value, aux) with aux["feasible"] a boolean. A step whose
point is infeasible, or whose value or gradient is not finite, is rejected: parameters and
optimizer state go back to the last accepted point and the step scale is halved.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from . import checkpoint as ckpt
from .config import SCHEDULES, Adam, resolve


def make_schedule(lr: float, steps: int, schedule: str = "cosine", warmup: int = 0) -> optax.Schedule:
    """`cosine`: linear warmup then cosine decay to lr/10; `constant`; `exponential`: decay to
    lr/10 over `steps`."""
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule: expected one of {SCHEDULES}, got {schedule!r}")
    if not (np.isfinite(lr) and lr > 0):
        raise ValueError(f"lr: must be finite and > 0, got {lr}")
    steps = max(int(steps), 1)
    if schedule == "constant":
        return optax.constant_schedule(lr)
    if schedule == "exponential":
        return optax.exponential_decay(lr, transition_steps=steps, decay_rate=0.1)
    warmup = min(int(warmup), steps - 1)
    return optax.warmup_cosine_decay_schedule(0.0 if warmup else lr, lr, max(warmup, 0),
                                              steps, end_value=lr / 10)


class LoopState(eqx.Module):
    """Everything a resumed run needs (all leaves are arrays)."""

    step: jax.Array
    theta: object
    opt_state: object
    good_theta: object  # last accepted point and its optimizer state (where a rejection returns)
    good_opt_state: object
    scale: jax.Array
    best_theta: object
    best_value: jax.Array
    history: jax.Array  # (steps,) value at the point of step k; nan where rejected
    accepted: jax.Array  # (steps,) bool


@dataclasses.dataclass(frozen=True)
class LoopResult:
    last_theta: object  # last accepted (evaluated, feasible) parameters
    best_theta: object  # accepted parameters with the lowest loss value
    best_value: float
    history: np.ndarray
    accepted: np.ndarray
    steps_run: int  # steps computed in this call (0 if fully restored from a checkpoint)
    resumed_from: int | None


def adam_loop(loss: Callable, theta0, optimiser: Adam | None = None, *, seed: int = 0,
              fingerprint: dict | None = None, progress: bool = True, callback: Callable | None = None,
              desc: str = "refine", **flat) -> LoopResult:
    """Minimize `loss(theta, key) -> (value, aux)` by optax Adam as the `optimiser` record
    says (default `Adam()`), the way optimistix's OptaxMinimiser carries its optax
    configuration into the loop: `optimiser.steps` steps of rate `lr` on `schedule`
    (make_schedule, with `warmup`).

    optimiser.checkpoint: path of an .npz file written every `checkpoint_every` steps and
    at the end; with `resume`, an existing file whose fingerprint matches continues the run
    (a mismatching one raises ValueError). optimiser.stop_after: stop after this global
    step (to simulate an interruption in tests). seed: of the per-step keys.
    callback(step, theta, value, aux): called at every accepted point (before its update).
    The record's fields as flat keywords (steps=, lr=, ...) are deprecated aliases
    (tsfm_jax._aliases). Returns a `LoopResult`.
    """
    opt_cfg = resolve("adam_loop", {"optimiser": optimiser}, flat)["optimiser"]
    steps, checkpoint = int(opt_cfg.steps), opt_cfg.checkpoint
    opt = optax.adam(make_schedule(opt_cfg.lr, steps, opt_cfg.schedule, opt_cfg.warmup))
    meta = {"steps": steps, "lr": float(opt_cfg.lr), "schedule": opt_cfg.schedule, "warmup": int(opt_cfg.warmup),
            "seed": int(seed), **(fingerprint or {})}
    meta = {k: (v if isinstance(v, (int, float, str, bool, type(None))) else str(v)) for k, v in meta.items()}
    theta0 = jax.tree_util.tree_map(jnp.asarray, theta0)
    opt0 = opt.init(theta0)
    state = LoopState(step=jnp.asarray(0), theta=theta0, opt_state=opt0, good_theta=theta0,
                      good_opt_state=opt0, scale=jnp.asarray(1.0), best_theta=theta0, best_value=jnp.asarray(jnp.inf),
                      history=jnp.full((steps,), jnp.nan), accepted=jnp.zeros((steps,), bool))
    resumed_from = None
    if checkpoint is not None and opt_cfg.resume and Path(checkpoint).exists():
        state, got = ckpt.load(checkpoint, state)
        if got != meta:
            diff = {k: (got.get(k), meta.get(k)) for k in set(got) | set(meta) if got.get(k) != meta.get(k)}
            raise ValueError(f"checkpoint {str(checkpoint)!r} belongs to another run "
                             f"(differs in {diff}); delete it or pass Adam(resume=False)")
        resumed_from = int(state.step)

    vg = eqx.filter_jit(jax.value_and_grad(loss, has_aux=True))

    @eqx.filter_jit
    def apply(theta, opt_state, grads, scale):
        updates, opt_state = opt.update(grads, opt_state, theta)
        updates = jax.tree_util.tree_map(lambda u: scale * u, updates)
        return optax.apply_updates(theta, updates), opt_state

    key0 = jax.random.PRNGKey(seed)
    start = int(state.step)
    end = steps if opt_cfg.stop_after is None else min(steps, int(opt_cfg.stop_after))
    theta, opt_state, scale = state.theta, state.opt_state, state.scale
    best_theta, best_value = state.best_theta, state.best_value
    history, accepted = np.array(state.history), np.array(state.accepted)
    good = (state.good_theta, state.good_opt_state)
    bar = None
    if progress and end > start:
        from .._progress import bar as progress_bar

        # progress=True allows a bar (a terminal, outside CI); False silences it
        bar = progress_bar(total=end - start, desc=desc, unit="step")

    def snapshot(k):
        return LoopState(step=jnp.asarray(k), theta=theta, opt_state=opt_state, good_theta=good[0],
                         good_opt_state=good[1], scale=scale,
                         best_theta=best_theta, best_value=best_value,
                         history=jnp.asarray(history), accepted=jnp.asarray(accepted))

    for k in range(start, end):
        (value, aux), grads = vg(theta, jax.random.fold_in(key0, k))
        finite = bool(jnp.isfinite(value)) and all(
            bool(jnp.all(jnp.isfinite(g))) for g in jax.tree_util.tree_leaves(grads))
        ok = finite and bool(aux.get("feasible", True))
        if ok:
            history[k], accepted[k] = float(value), True
            if float(value) < float(best_value):
                best_theta, best_value = theta, jnp.asarray(value)
            good = (theta, opt_state)
            if callback is not None:
                callback(k, theta, value, aux)
            theta, opt_state = apply(theta, opt_state, grads, scale)
        else:
            theta, opt_state = good
            scale = scale * 0.5
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{float(value):.4g}", scale=f"{float(scale):.3g}")
        if checkpoint is not None and ((k + 1) % max(int(opt_cfg.checkpoint_every), 1) == 0 or k + 1 == end):
            ckpt.save(checkpoint, snapshot(k + 1), meta)
    if bar is not None:
        bar.close()
    if checkpoint is not None and end == start and resumed_from is None:
        ckpt.save(checkpoint, snapshot(end), meta)
    return LoopResult(last_theta=good[0], best_theta=best_theta, best_value=float(best_value),
                      history=history, accepted=accepted, steps_run=end - start,
                      resumed_from=resumed_from)
