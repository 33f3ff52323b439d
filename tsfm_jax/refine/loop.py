"""Adam over a PyTree of parameters with a learning-rate schedule, guarded steps, a
progress bar and exact checkpoint / resume.

Determinism: the only randomness is the per-step key fold_in(PRNGKey(seed), step) passed
to the loss (e.g. to pick a minibatch of load cases); it depends on the step number alone,
so a run resumed from a checkpoint repeats an uninterrupted one step for step.

Guarded steps: the loss returns (value, aux) with aux["feasible"] a boolean. A step whose
point is infeasible, or whose value or gradient is not finite, is rejected: parameters and
optimizer state go back to the last accepted point and the step scale is halved. Each
step's outcome is recorded (`LoopResult.reasons`, codes of REASONS): accepted, infeasible
certificate (aux["feasible_cert"] False), non-finite value or gradient, or a guard
(aux["feasible"] False otherwise).

Certified mode (`feasible` given, a cheap test of a candidate point, e.g. the barrier's
Cholesky factorizations in barrier.py): an interior-point line search. After an accepted
point the step scale first doubles (up to 1), then halves until the candidate passes
`feasible` (at most `max_halvings` times; no feasible candidate ends the run), so every
evaluated point is inside the certified set and the scale recovers after the thin start.
A rejected candidate is replaced by the midpoint between it and the last accepted point
(the same Adam update at half the scale), without re-evaluating the accepted point.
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
    reasons: jax.Array  # (steps,) int: REASONS code of step k (-1: not run)
    recorded: jax.Array  # (steps, k) the aux entries of `record` at step k; nan where rejected
    best_step: jax.Array  # the step of best_theta (-1: none yet)


#: step outcomes, by code (LoopResult.reasons)
REASONS = ("accepted", "infeasible certificate", "non-finite", "guard")


@dataclasses.dataclass(frozen=True)
class LoopResult:
    last_theta: object  # last accepted (evaluated, feasible) parameters
    best_theta: object  # accepted parameters with the lowest loss value
    best_value: float
    history: np.ndarray
    accepted: np.ndarray
    steps_run: int  # steps computed in this call (0 if fully restored from a checkpoint)
    resumed_from: int | None
    reasons: np.ndarray | None = None  # (steps,) REASONS codes (-1: not run)
    recorded: np.ndarray | None = None  # (steps, k): aux[record[i]] per step (nan where rejected)
    best_step: int | None = None  # the step whose point is best_theta (None: no accepted step)
    stopped: str | None = None  # why the loop ended before its last step (certified line search)
    scales: np.ndarray | None = None  # (steps run,) the step scale after each step (this call's steps)

    def rejected(self) -> dict[str, int]:
        """{reason: count} of the rejected steps (those run)."""
        codes = np.asarray(self.reasons if self.reasons is not None else [], int)
        return {name: int(np.sum(codes == k)) for k, name in enumerate(REASONS) if k > 0 and np.any(codes == k)}


def adam_loop(loss: Callable, theta0, optimiser: Adam | None = None, *, seed: int = 0,
              fingerprint: dict | None = None, progress: bool = True, callback: Callable | None = None,
              desc: str = "refine", feasible: Callable | None = None, record: tuple[str, ...] = (),
              rank: str | None = None, max_halvings: int = 40, center: Callable | None = None,
              predict: Callable | None = None, project: Callable | None = None, **flat) -> LoopResult:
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
    feasible(theta) -> bool: the certified mode's line search (module docstring); record:
    aux entries (scalars or vectors, flattened) kept per step in `LoopResult.recorded`;
    rank: an aux entry that chooses the best accepted point (default: the loss value) and
    goes into `history` in its place. center(theta) -> theta: applied to the start and to
    every candidate that passed `feasible` (e.g. Newton re-centring of variables the
    gradient does not move; capped.py). predict(base, candidate) -> candidate: applied to
    each candidate before the `feasible` test (e.g. the centre's first-order move).
    project(theta, updates) -> updates: applied to the optimizer's update before the line
    search (e.g. removing the component into the certified set's boundary).
    """
    opt_cfg = resolve("adam_loop", {"optimiser": optimiser}, flat)["optimiser"]
    steps, checkpoint = int(opt_cfg.steps), opt_cfg.checkpoint
    opt = optax.adam(make_schedule(opt_cfg.lr, steps, opt_cfg.schedule, opt_cfg.warmup))
    meta = {"steps": steps, "lr": float(opt_cfg.lr), "schedule": opt_cfg.schedule, "warmup": int(opt_cfg.warmup),
            "seed": int(seed), **(fingerprint or {})}
    meta = {k: (v if isinstance(v, (int, float, str, bool, type(None))) else str(v)) for k, v in meta.items()}
    theta0 = jax.tree_util.tree_map(jnp.asarray, theta0)
    opt0 = opt.init(theta0)
    record = tuple(record)
    sizes = [1] * len(record)
    if record:  # the recorded aux entries' sizes, from the loss's shapes (nothing computed)
        _, aux_shape = eqx.filter_eval_shape(loss, theta0, jax.random.PRNGKey(0))
        sizes = [int(np.prod(aux_shape[name].shape)) for name in record]
    width = int(sum(sizes))
    state = LoopState(step=jnp.asarray(0), theta=theta0, opt_state=opt0, good_theta=theta0,
                      good_opt_state=opt0, scale=jnp.asarray(1.0), best_theta=theta0, best_value=jnp.asarray(jnp.inf),
                      history=jnp.full((steps,), jnp.nan), accepted=jnp.zeros((steps,), bool),
                      reasons=jnp.full((steps,), -1), recorded=jnp.full((steps, width), jnp.nan),
                      best_step=jnp.asarray(-1))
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

    @eqx.filter_jit
    def direction(theta, opt_state, grads):
        return opt.update(grads, opt_state, theta)

    @eqx.filter_jit
    def move(theta, updates, s):
        return jax.tree_util.tree_map(lambda x, u: x + s * u, theta, updates)

    feas = None if feasible is None else eqx.filter_jit(feasible)
    centre = (lambda th: th) if center is None else eqx.filter_jit(center)
    pred = (lambda b, th: th) if predict is None else eqx.filter_jit(predict)
    proj = None if project is None else eqx.filter_jit(project)

    def search(base, updates, s):
        """(candidate, scale): halve s until base + s updates passes `feasible` (None: none did)."""
        for _ in range(int(max_halvings) + 1):
            cand = pred(base, move(base, updates, s))
            if bool(feas(cand)):
                return centre(cand), s
            s = s * 0.5
        return None, s

    key0 = jax.random.PRNGKey(seed)
    start = int(state.step)
    end = steps if opt_cfg.stop_after is None else min(steps, int(opt_cfg.stop_after))
    theta, opt_state, scale = state.theta, state.opt_state, state.scale
    if center is not None and start == 0:
        theta = centre(theta)
    best_theta, best_value = state.best_theta, state.best_value
    history, accepted = np.array(state.history), np.array(state.accepted)
    reasons, recorded, best_step = np.array(state.reasons), np.array(state.recorded), int(state.best_step)
    good = (state.good_theta, state.good_opt_state)
    stopped = None
    bar = None
    if progress and end > start:
        from .._progress import bar as progress_bar

        # progress=True allows a bar (a terminal, outside CI); False silences it
        bar = progress_bar(total=end - start, desc=desc, unit="step")

    def snapshot(k):
        return LoopState(step=jnp.asarray(k), theta=theta, opt_state=opt_state, good_theta=good[0],
                         good_opt_state=good[1], scale=scale,
                         best_theta=best_theta, best_value=best_value,
                         history=jnp.asarray(history), accepted=jnp.asarray(accepted),
                         reasons=jnp.asarray(reasons), recorded=jnp.asarray(recorded),
                         best_step=jnp.asarray(best_step))

    k_done = start
    scales = []
    for k in range(start, end):
        (value, aux), grads = vg(theta, jax.random.fold_in(key0, k))
        finite = bool(jnp.isfinite(value)) and all(
            bool(jnp.all(jnp.isfinite(g))) for g in jax.tree_util.tree_leaves(grads))
        cert_ok = bool(aux.get("feasible_cert", True))
        ok = finite and cert_ok and bool(aux.get("feasible", True))
        reasons[k] = 0 if ok else (1 if not cert_ok else (2 if not finite else 3))
        k_done = k + 1
        if ok:
            ranked = float(value) if rank is None else float(aux[rank])
            history[k], accepted[k] = ranked, True
            if record:
                recorded[k] = np.concatenate([np.ravel(np.asarray(aux[name], float)) for name in record])
            if ranked < float(best_value):
                best_theta, best_value, best_step = theta, jnp.asarray(ranked), k
            good = (theta, opt_state)
            if callback is not None:
                callback(k, theta, value, aux)
            if feas is None:
                theta, opt_state = apply(theta, opt_state, grads, scale)
            else:  # grow back, then the line search inside the certified set
                updates, opt_new = direction(theta, opt_state, grads)
                if proj is not None:
                    updates = proj(theta, updates)
                cand, scale = search(theta, updates, jnp.minimum(2.0 * scale, 1.0))
                if cand is None:
                    stopped = (f"step {k + 1}: no certified candidate after {int(max_halvings)} halvings "
                               f"of the step (scale {float(scale):.3g})")
                    theta = good[0]
                    break
                theta, opt_state = cand, opt_new
        elif feas is None:
            theta, opt_state = good
            scale = scale * 0.5
        else:  # the same update from the accepted point at half the scale (no re-evaluation)
            half = jax.tree_util.tree_map(lambda a, b: 0.5 * (a - b), theta, good[0])
            cand, s = search(good[0], half, jnp.asarray(1.0))
            scale = 0.5 * scale * s
            if cand is None:
                stopped = f"step {k + 1}: no certified candidate after a rejected step"
                theta = good[0]
                break
            theta = cand
        scales.append(float(scale))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{float(value):.4g}", scale=f"{float(scale):.3g}")
        if checkpoint is not None and ((k + 1) % max(int(opt_cfg.checkpoint_every), 1) == 0 or k + 1 == end):
            ckpt.save(checkpoint, snapshot(k + 1), meta)
    if bar is not None:
        bar.close()
    if checkpoint is not None and (stopped is not None or (end == start and resumed_from is None)):
        ckpt.save(checkpoint, snapshot(k_done), meta)
    return LoopResult(last_theta=good[0], best_theta=best_theta, best_value=float(best_value),
                      history=history, accepted=accepted, steps_run=k_done - start,
                      resumed_from=resumed_from, reasons=reasons, recorded=recorded,
                      best_step=None if best_step < 0 else best_step, stopped=stopped,
                      scales=np.asarray(scales, float))
