"""The optimizer loop of a refinement: an optax transform over a PyTree of parameters,
guarded steps, a progress bar and exact checkpoint / resume.

Determinism: the only randomness is the per-step key fold_in(PRNGKey(seed), step) passed
to the loss (e.g. to pick a minibatch of load cases); it depends on the step number alone,
so a run resumed from a checkpoint repeats an uninterrupted one step for step.

Guarded steps: the loss returns (value, aux) with aux["feasible"] a boolean. A step whose
point is infeasible, or whose value or gradient is not finite, is rejected: parameters and
optimizer state go back to the last accepted point and the step scale is halved. Each
step's outcome is recorded (`LoopResult.reasons`, codes of REASONS): accepted, infeasible
certificate (aux["feasible_cert"] False), non-finite value or gradient, or a guard
(aux["feasible"] False otherwise).

What the loop does around each update is ONE object, a `StepControl`: the aux entries it
records and ranks by, and (a subclass with `line_search = True`, e.g. the certified
refinement's capped.CertifiedSteps) an interior-point line search. After an accepted point
the step scale first doubles (up to 1), then halves until the candidate passes
`feasible` (at most `max_halvings` times; no feasible candidate ends the run), so every
evaluated point is inside the certified set and the scale recovers after the thin start.
A rejected candidate is replaced by the midpoint between it and the last accepted point
(the same update at half the scale), without re-evaluating the accepted point.
"""

from __future__ import annotations

import dataclasses
import functools as ft
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from . import checkpoint as ckpt
from .objective import LinearizedTerm, SimulatedTerm, simulated_part, with_term
from .optimizer import Optimizer


class StepControl(eqx.Module):
    """What `adam_loop` does around each update. This class is the plain guarded step (its
    methods are the documented no-ops); a subclass that sets `line_search = True` and
    overrides `feasible` (and any of `center`, `predict`, `project`) turns on the
    interior-point line search of the module docstring.

    record: aux entries (scalars or vectors, flattened) kept per step in
    `LoopResult.recorded`. rank: an aux entry that chooses the best accepted point (None:
    the loss value) and goes into `history` in its place. max_halvings: the line search's
    halvings of a step before the run ends."""

    record: tuple[str, ...] = eqx.field(static=True, kw_only=True, default=())
    rank: str | None = eqx.field(static=True, kw_only=True, default=None)
    max_halvings: int = eqx.field(static=True, kw_only=True, default=40)

    #: True: every candidate must pass `feasible` (the line search); False: the plain step
    line_search: ClassVar[bool] = False

    def feasible(self, theta) -> jax.Array:
        """A cheap test of a candidate point (e.g. the barrier's Cholesky factorizations);
        the plain step: every point."""
        return jnp.asarray(True)

    def center(self, theta):
        """Applied to the start and to every candidate that passed `feasible` (e.g. Newton
        re-centring of variables the gradient does not move); the plain step: theta."""
        return theta

    def predict(self, base, candidate):
        """Applied to each candidate before the `feasible` test (e.g. the centre's
        first-order move from `base`); the plain step: the candidate."""
        return candidate

    def project(self, theta, updates):
        """Applied to the optimizer's update before the line search (e.g. removing its
        component into the certified set's boundary); the plain step: the update."""
        return updates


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


def adam_loop(loss: Callable, theta0, optimizer: Optimizer, *, seed: int = 0, fingerprint: dict | None = None,
              progress: bool = True, callback: Callable | None = None, desc: str = "refine",
              control: StepControl = StepControl()) -> LoopResult:
    """Minimize `loss(theta, key) -> (value, aux)` by `optimizer.steps` steps of
    `optimizer.transform` (an optax GradientTransformation; `Optimizer.adam()` is refine's),
    the way optimistix's OptaxMinimiser carries its optax transform into the loop.

    optimizer.checkpoint: a `Checkpoint`, an .npz file written every `every` steps and at
    the end; with `resume`, an existing file whose fingerprint matches continues the run (a
    mismatching one raises ValueError). The fingerprint is `optimizer.describe()` (steps and
    the transform's settings), `seed` and `fingerprint` (the caller's configuration).
    optimizer.stop_after: stop after this global step. seed: of the per-step keys.
    callback(step, theta, value, aux): called at every accepted point (before its update).
    control: a `StepControl` (the module docstring; default the plain guarded step).
    Returns a `LoopResult`.
    """
    if not isinstance(optimizer, Optimizer):
        raise ValueError(f"optimizer: expected an Optimizer (e.g. Optimizer.adam()), got {type(optimizer).__name__}")
    if not isinstance(control, StepControl):
        raise ValueError(f"control: expected a StepControl, got {type(control).__name__}")
    steps, ck = int(optimizer.steps), optimizer.checkpoint
    checkpoint = None if ck is None else ck.path
    opt = optimizer.transform
    meta = {**optimizer.describe(), "seed": int(seed), **(fingerprint or {})}
    meta = {k: (v if isinstance(v, (int, float, str, bool, type(None))) else str(v)) for k, v in meta.items()}
    theta0 = jax.tree_util.tree_map(jnp.asarray, theta0)
    opt0 = opt.init(theta0)
    record, rank, max_halvings = tuple(control.record), control.rank, int(control.max_halvings)
    sizes = [1] * len(record)
    if record:  # the recorded aux entries' sizes, from the loss's shapes (nothing computed)
        aux_shape = _aux_shapes(loss, theta0, jax.random.PRNGKey(0))
        sizes = [int(np.prod(aux_shape[name].shape)) for name in record]
    width = int(sum(sizes))
    state = LoopState(step=jnp.asarray(0), theta=theta0, opt_state=opt0, good_theta=theta0,
                      good_opt_state=opt0, scale=jnp.asarray(1.0), best_theta=theta0, best_value=jnp.asarray(jnp.inf),
                      history=jnp.asarray(np.full((steps,), np.nan)), accepted=jnp.asarray(np.zeros((steps,), bool)),
                      reasons=jnp.asarray(np.full((steps,), -1)), recorded=jnp.asarray(np.full((steps, width), np.nan)),
                      best_step=jnp.asarray(-1))
    resumed_from = None
    if checkpoint is not None and ck.resume and Path(checkpoint).exists():
        state, got = ckpt.load(checkpoint, state)
        if got != meta:
            diff = {k: (got.get(k), meta.get(k)) for k in set(got) | set(meta) if got.get(k) != meta.get(k)}
            raise ValueError(f"checkpoint {str(checkpoint)!r} belongs to another run "
                             f"(differs in {diff}); delete it or pass Checkpoint(..., resume=False)")
        resumed_from = int(state.step)

    vg = ft.partial(value_and_grad, loss)
    apply, direction = ft.partial(_apply, opt), ft.partial(_direction, opt)
    searching = control.line_search
    feas, centre, pred, proj = (ft.partial(f, control) for f in (_feasible, _center, _predict, _project))

    def search(base, updates, s):
        """(candidate, scale): halve s until base + s updates passes `feasible` (None: none did)."""
        for _ in range(int(max_halvings) + 1):
            cand = pred(base, _move(base, updates, s))
            if bool(feas(cand)):
                return centre(cand), s
            s = s * 0.5
        return None, s

    key0 = jax.random.PRNGKey(seed)
    start = int(state.step)
    end = steps if optimizer.stop_after is None else min(steps, int(optimizer.stop_after))
    theta, opt_state, scale = state.theta, state.opt_state, state.scale
    if searching and start == 0:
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
        # in NumPy: the tests on the host need no compiled op of their own
        finite = bool(np.isfinite(float(value))) and all(
            bool(np.all(np.isfinite(np.asarray(g)))) for g in jax.tree_util.tree_leaves(grads))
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
            if not searching:
                theta, opt_state = apply(theta, opt_state, grads, scale)
            else:  # grow back, then the line search inside the certified set
                updates, opt_new = direction(theta, opt_state, grads)
                updates = proj(theta, updates)
                cand, scale = search(theta, updates, jnp.minimum(2.0 * scale, 1.0))
                if cand is None:
                    stopped = (f"step {k + 1}: no certified candidate after {int(max_halvings)} halvings "
                               f"of the step (scale {float(scale):.3g})")
                    theta = good[0]
                    break
                theta, opt_state = cand, opt_new
        elif not searching:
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
        if checkpoint is not None and ((k + 1) % ck.every == 0 or k + 1 == end):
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


# ---- the loop's compiled pieces: module-level, so that they compile once per structure --------
# The loss, the control and the optax transform are arguments (PyTrees: their arrays are
# traced, the rest, e.g. the transform's functions, static), not closed-over constants: a
# second run whose loss has the same structure (another design of the same shapes, a re-run
# in a notebook) finds them compiled.
def value_and_grad(loss: Callable, theta, key):
    """((loss(theta, key) value, aux), d value / d theta), compiled once per structure of `loss`.

    A loss with a simulated term (objective.simulated_part: a SimulatedObjective, or a loss
    wrapping one as `base`, e.g. the certified refinement's) is differentiated in three
    compiled calls: the term's inputs (K, S, lam) at theta; the term's value and gradient in
    those inputs (the rollouts' reverse pass, most of the whole compile); and the loss with
    the term replaced by its value and gradient (objective.LinearizedTerm). The middle call
    depends on the term alone (its cost, cases, law and simulation), so refinements that
    differ only around it (uncapped and certified, other caps or guards, lambda fixed or
    trained: objective.make_objective's lam0) share its compile.
    The value is the same and the gradient the same chain rule, summed in another order."""
    obj = simulated_part(loss)
    if obj is None or not isinstance(obj.term, SimulatedTerm):
        return _value_and_grad(loss, theta, key)
    value, grads = _term_value_and_grad(obj.term, _term_inputs(obj, theta), key)
    return _value_and_grad(with_term(loss, LinearizedTerm(value, grads)), theta, key)


def _aux_shapes(loss, theta, key):
    """The aux of loss(theta, key) as shapes, traced without the simulated term (its
    place taken by a LinearizedTerm of zeros: the aux of `value_and_grad` is the same)."""
    obj = simulated_part(loss)
    if obj is not None and isinstance(obj.term, SimulatedTerm):
        shapes = eqx.filter_eval_shape(_term_inputs, obj, theta)
        zeros = tuple(None if x is None else jnp.zeros(x.shape, x.dtype) for x in shapes)
        loss = with_term(loss, LinearizedTerm(jnp.zeros(()), zeros))
    (_, aux), _ = eqx.filter_eval_shape(_value_and_grad, loss, theta, key)
    return aux


@eqx.filter_jit
def _value_and_grad(loss: Callable, theta, key):
    return jax.value_and_grad(loss, has_aux=True)(theta, key)


@eqx.filter_jit
def _term_inputs(obj, theta):
    return obj.term_inputs(theta)


@eqx.filter_jit
def _term_value_and_grad(term, inputs, key):
    """(value, (dK, dS, dlam)) of the simulated term at its inputs (K, S, lam)."""
    return jax.value_and_grad(lambda i: term(*i, key))(inputs)


@eqx.filter_jit
def _apply(opt, theta, opt_state, grads, scale):
    updates, opt_state = opt.update(grads, opt_state, theta)
    updates = jax.tree_util.tree_map(lambda u: scale * u, updates)
    return optax.apply_updates(theta, updates), opt_state


@eqx.filter_jit
def _direction(opt, theta, opt_state, grads):
    return opt.update(grads, opt_state, theta)


@eqx.filter_jit
def _move(theta, updates, s):
    return jax.tree_util.tree_map(lambda x, u: x + s * u, theta, updates)


@eqx.filter_jit
def _feasible(control: StepControl, theta):
    return control.feasible(theta)


#: the loop's compiled `control.feasible(theta)` (refine's start test calls it, so that the
#: loop finds it compiled)
compiled_feasible = _feasible


@eqx.filter_jit
def _center(control: StepControl, theta):
    return control.center(theta)


@eqx.filter_jit
def _predict(control: StepControl, base, candidate):
    return control.predict(base, candidate)


@eqx.filter_jit
def _project(control: StepControl, theta, updates):
    return control.project(theta, updates)
