"""The closed loop: nonlinear plant + law (+ its desired-state generator) with diffrax.

Functional API (pure; jit, vmap and grad work on each):
- `rollout(plant, law, cfg, x0=None) -> SimResult`: one case.
- `batch_rollout(plant, law, cfg, x0=None) -> SimResult`: vmap over every batched input
  (plant parameter leaves with ndim >= 1, laws with K "B r m n", x0 "B n"); all batched
  inputs must share the length B.
- `simulate(plant, law, config)`: validates eagerly (ValueError naming the argument),
  then runs the jitted `batch_rollout` on the SimConfig (optionally sharded over all
  devices). A result has a leading case axis iff some input is batched.

The ODE state is (x, aux): the plant state and the law's auxiliary state (the tracking
law's desired state, eq. (71)). The right-hand side is `plant.simulation_field()` (by
default `plant.vector_field`), the NONLINEAR plant with its own disturbance / road input,
not the T-S model.

Actuator limits: when the plant declares them (`AbstractPlant.actuator_limits`) and
`cfg.saturate` (the default), the right-hand side is `vector_field(t, x, clip(u, lo, hi))`:
the law's command saturated inside the vector field, at every stage of every step (so
differentiable where unsaturated: d clip / d u = 1 strictly inside the limits, 0 beyond).
The result keeps the command u and adds u_applied, at_limit and saturated (`SimResult`).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jax.interpreters import ad as _ad
from jax.sharding import PartitionSpec

from ..control import AbstractLaw
from ..core.result import SimResult, Status
from ..plants import AbstractPlant, checked_actuator_limits
from .config import SimConfig
from .fixed import fixed_status, rk4_solve
from .sharding import case_mesh, put_cases


def _rhs(t, y, args):
    field, bound = args
    x, aux = y
    out = bound(t, x, aux)
    return field(t, x, out.u), bound.aux_rhs(t, x, aux)


def _term_rhs(t, y, args):
    """`_rhs` as diffrax calls it: args = (field, bound, x_max)."""
    return _rhs(t, y, args[:2])


class Saturated(eqx.Module):
    """The plant's vector field driven by the saturated input clip(u, lo, hi)."""

    field: object
    lo: jax.Array
    hi: jax.Array

    def __call__(self, t, x, u):
        return self.field(t, x, jnp.clip(u, self.lo, self.hi))


def _limits(plant: AbstractPlant):
    """The plant's actuator limits (lo "m", hi "m") as arrays, or None (none declared)."""
    lims = plant.actuator_limits()
    if lims is None:
        return None
    return tuple(jnp.atleast_1d(jnp.asarray(v, dtype=float)) for v in lims)


def at_limit(u, limits) -> jax.Array:
    """"T" bool: at saved time k some input's command u[k, i] is at or beyond a finite
    limit, u >= hi_i or u <= lo_i (all False without limits)."""
    if limits is None:
        return jnp.zeros(u.shape[:-1], dtype=bool)
    lo, hi = limits
    hit = ((u >= hi) & jnp.isfinite(hi)) | ((u <= lo) & jnp.isfinite(lo))
    return jnp.any(hit, axis=-1)


def _diverged(t, y, args, **kwargs):
    """Some |x_k| > x_max or non-finite (NaN fails every comparison). Written out over the
    few states: a reduction over them is a separate slow kernel per step on CPU."""
    x, _ = y
    cfg_xmax = args[2]
    bad = ~(jnp.abs(x[0]) <= cfg_xmax)
    for k in range(1, x.shape[0]):
        bad = bad | ~(jnp.abs(x[k]) <= cfg_xmax)
    return bad


def rollout(plant: AbstractPlant, law: AbstractLaw, cfg: SimConfig, x0=None) -> SimResult:
    """One closed-loop case from t0 to t1, saved at cfg.ts (see `SimResult`): diffrax, or
    the fixed-step RK4 integrator when cfg.steps is set (`sim.fixed`)."""
    x0 = plant.initial_state() if x0 is None else jnp.asarray(x0, dtype=float)
    bound = law.bind(plant)
    aux0 = bound.init_aux(cfg.t0, x0)
    limits = _limits(plant)
    clip = limits if cfg.saturate else None
    field = plant.simulation_field() if clip is None else Saturated(plant.simulation_field(), *clip)
    args = (field, bound)
    if cfg.steps is not None:
        xs, auxs = rk4_solve(lambda t, y: _rhs(t, y, args), (x0, aux0), cfg)
        status = fixed_status(xs, cfg.x_max)
        n_steps = jnp.asarray(cfg.steps, dtype=jnp.int32)
        return _result(plant, bound, cfg.ts, xs, auxs, status, n_steps, limits, clip)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_term_rhs),
        cfg.solver,
        t0=cfg.t0,
        t1=cfg.t1,
        dt0=cfg.dt0,
        y0=(x0, aux0),
        args=args + (cfg.x_max,),
        saveat=diffrax.SaveAt(ts=cfg.ts),
        stepsize_controller=cfg.step_controller(),
        adjoint=cfg.adjoint,
        max_steps=cfg.max_steps,
        event=diffrax.Event(_diverged),
        throw=False,
    )
    xs, auxs = sol.ys
    finite = jnp.all(jnp.isfinite(xs))
    res = sol.result
    status = Status.where(
        res == diffrax.RESULTS.successful,
        Status.where(finite, Status.ok, Status.diverged),
        Status.where(res == diffrax.RESULTS.event_occurred, Status.diverged,
                     Status.where(res == diffrax.RESULTS.max_steps_reached, Status.max_steps,
                                  Status.solver_failed)),
    )
    return _result(plant, bound, sol.ts, xs, auxs, status, sol.stats["num_accepted_steps"], limits, clip)


def _result(plant, bound, ts, xs, auxs, status, n_steps, limits, clip) -> SimResult:
    """The saved fields of one case from its saved states (law output, the applied input,
    outputs, memberships, region and limit flags). limits: the declared actuator limits or
    None; clip: the limits the loop applied (None: none applied)."""
    out = jax.vmap(bound)(ts, xs, auxs)
    u_applied = out.u if clip is None else jnp.clip(out.u, *clip)
    z = jax.vmap(plant.outputs)(xs, u_applied)
    h = jax.vmap(plant.memberships)(xs)
    inreg = jax.vmap(lambda x: jnp.broadcast_to(plant.in_region(x), ()))(xs)
    fin_t = jnp.all(jnp.isfinite(xs), axis=-1)
    hit = at_limit(out.u, limits)
    return SimResult(
        t=ts, x=xs, u=out.u, sigma=out.sigma, z=z, x_d=out.x_d, h=h,
        in_region=inreg,
        status=status,
        left_region=jnp.any(fin_t & ~inreg),
        n_steps=jnp.asarray(n_steps, dtype=jnp.int32),
        u_applied=u_applied, at_limit=hit, saturated=jnp.any(fin_t & hit),
    )


# ---- batching ------------------------------------------------------------------------------
def _leaf_axis(leaf):
    return 0 if eqx.is_array(leaf) and jnp.ndim(leaf) >= 1 else None


def plant_axes(plant: AbstractPlant):
    """vmap in_axes for a plant: 0 on parameter leaves with ndim >= 1 (see `as_batch`)."""
    return jax.tree_util.tree_map(_leaf_axis, plant)


def law_axes(law: AbstractLaw):
    """vmap in_axes for a law: the rule leaves (K, S) are batched iff ndim == 4, every other
    array leaf iff ndim >= 1."""
    axes = jax.tree_util.tree_map(_leaf_axis, law)
    for name in law.rule_leaves:
        v = getattr(law, name)
        if v is not None:
            axes = eqx.tree_at(lambda a, nm=name: getattr(a, nm), axes, 0 if v.ndim == 4 else None,
                               is_leaf=lambda x: x is None)
    return axes


def case_axes(plant, law, x0) -> tuple:
    """vmap in_axes of (plant, law, x0): `plant_axes`, `law_axes`, and 0 for x0 "B n"."""
    return plant_axes(plant), law_axes(law), 0 if (x0 is not None and jnp.ndim(x0) == 2) else None


def batch_size(plant, law, x0) -> int | None:
    """The common batch length of the batched inputs (None when nothing is batched)."""
    def lead(tree):
        return {int(jnp.shape(v)[0]) for v in jax.tree_util.tree_leaves(tree)
                if eqx.is_array(v) and jnp.ndim(v) >= 1}

    sizes = {}
    others = law
    for name in law.rule_leaves:
        v = getattr(law, name)
        if v is not None:
            if v.ndim == 4:
                sizes.setdefault("law", set()).add(int(v.shape[0]))
            others = eqx.tree_at(lambda a, nm=name: getattr(a, nm), others, None)
    if lead(others):
        sizes.setdefault("law", set()).update(lead(others))
    if lead(plant):
        sizes["plant"] = lead(plant)
    if x0 is not None and jnp.ndim(x0) == 2:
        sizes["x0"] = {int(jnp.shape(x0)[0])}
    allsz = set().union(*sizes.values()) if sizes else set()
    if len(allsz) > 1:
        raise ValueError(f"batch: batched inputs disagree on the number of cases: "
                         f"{ {k: sorted(v) for k, v in sizes.items()} }")
    return allsz.pop() if allsz else None


#: cases per vmapped solve: a larger batch runs as ceil(B / CHUNK) equal chunks one after
#: the other (`lax.map`). On CPU the per-step work of a vmapped diffrax solve stops fitting
#: in cache beyond a few hundred cases (half-car, 4096 cases: chunks of 256 take ~0.77x the
#: time of one 4096-wide solve); each case's solution is the same either way.
CHUNK = 256


def pad_cases(tree, axes, n: int):
    """Every batched leaf of `tree` (axis 0 where `axes` says 0) padded to length n by
    repeating its last case; unbatched leaves unchanged. Used to make equal chunks and
    device-count multiples; the padded cases are cut off again by the caller."""

    def pad(leaf, ax):
        if ax is None or leaf.shape[0] == n:
            return leaf
        return jnp.concatenate([leaf, jnp.broadcast_to(leaf[-1:], (n - leaf.shape[0],) + leaf.shape[1:])])

    return jax.tree_util.tree_map(pad, tree, axes, is_leaf=lambda x: x is None)


def _vmap_rollout(plant, law, cfg, x0, axes):
    return jax.vmap(rollout, in_axes=(axes[0], axes[1], None, axes[2]))(plant, law, cfg, x0)


def _unchunked(plant, law, cfg, x0=None) -> SimResult:
    if batch_size(plant, law, x0) is None:
        return rollout(plant, law, cfg, x0)
    return _vmap_rollout(plant, law, cfg, x0, case_axes(plant, law, x0))


def _chunked(plant, law, cfg, x0, axes, B: int) -> SimResult:
    """B cases on one device: one vmapped solve, or equal chunks of at most `CHUNK` cases
    in sequence (`lax.map`), padded by repeating the last case and cut off again."""
    if B <= CHUNK:
        return _vmap_rollout(plant, law, cfg, x0, axes)
    n_chunks = -(-B // CHUNK)
    size = -(-B // n_chunks)
    pad_to = n_chunks * size

    def split(tree, ax_tree):
        dyn, static = eqx.partition(pad_cases(tree, ax_tree, pad_to), _batched_mask(ax_tree))
        return jax.tree_util.tree_map(lambda leaf: leaf.reshape((n_chunks, size) + leaf.shape[1:]), dyn), static

    parts = [split(tree, ax) for tree, ax in zip((plant, law, x0), axes, strict=True)]
    dyns = tuple(d for d, _ in parts)
    statics = tuple(s for _, s in parts)

    def one(dyn):
        p, lw, x = (eqx.combine(d, s) for d, s in zip(dyn, statics, strict=True))
        return _vmap_rollout(p, lw, cfg, x, axes)

    res = jax.lax.map(one, dyns)
    return jax.tree_util.tree_map(lambda a: a.reshape((pad_to,) + a.shape[2:])[:B], res)


def _batched_mask(ax_tree):
    return jax.tree_util.tree_map(lambda a: a == 0, ax_tree, is_leaf=lambda a: a is None)


def split_devices(B: int) -> tuple | None:
    """The devices a B-case batch is split over: this process's devices of the default
    backend (on CPU one per core, see `tsfm_jax._cores`), at most B of them; None (no
    split) with a single device or a single case, and inside a mesh context (the caller's
    own `shard_map`, `pmap` or `jax.set_mesh`: the caller has placed the work already)."""
    devs = jax.local_devices()
    if len(devs) < 2 or B < 2 or not jax.sharding.get_abstract_mesh().empty:
        return None
    return tuple(devs[: min(len(devs), B)])


def _differentiated(tree) -> bool:
    """Some leaf of `tree` is traced by forward- or reverse-mode differentiation: a
    `jax.interpreters.ad.JVPTracer` (jax.jvp), or the tracer of jax.grad / jax.vjp, which
    JAX does not export by name and which, like the JVP tracer, carries a `tangent`. A miss
    (e.g. under vmap of grad) only costs speed."""
    return any(isinstance(leaf, jax.core.Tracer) and (isinstance(leaf, _ad.JVPTracer) or hasattr(leaf, "tangent"))
               for leaf in jax.tree_util.tree_leaves(tree))


def _split(plant, law, cfg, x0, axes, B: int, devices: tuple) -> SimResult:
    """The B cases split evenly over `devices`: one `_chunked` solve per device
    (`jax.shard_map`), padded to a multiple of the device count by repeating the last case
    and cut off again; unbatched leaves and cfg are replicated.

    Differentiable. The fixed-step integrator (cfg.steps, `sim.fixed`) is differentiated
    through `shard_map` directly, every device doing its part of the reverse pass. For
    diffrax, reverse-mode differentiation of its checkpointed loop inside `shard_map` is
    refused by equinox 0.13 (a closure-conversion check that compares sharding metadata), so
    under differentiation (a custom VJP) the cases are solved and differentiated as one
    batch, exactly as with split=False; only the undifferentiated forward pass is split."""
    k = len(devices)
    per = -(-B // k)
    trees = tuple(pad_cases(tree, ax, per * k) for tree, ax in zip((plant, law, x0), axes, strict=True))
    batched, rest = zip(*(eqx.partition(t, _batched_mask(ax)) for t, ax in zip(trees, axes, strict=True)),
                        strict=True)
    shared, static = eqx.partition((rest, cfg), eqx.is_array)

    def solve(n):
        def f(batched, shared):
            rest, c = eqx.combine(shared, static)
            p, lw, x = (eqx.combine(b, r) for b, r in zip(batched, rest, strict=True))
            return _chunked(p, lw, c, x, axes, n)
        return f

    split = jax.shard_map(solve(per), mesh=case_mesh(devices), in_specs=(PartitionSpec("cases"), PartitionSpec()),
                          out_specs=PartitionSpec("cases"), check_vma=False)

    run = split
    if cfg.steps is None:  # diffrax: see above (the fixed-step lax.scan is differentiated directly)
        run = jax.custom_vjp(split)
        # under differentiation: one batch, its own reverse pass
        run.defvjp(lambda batched, shared: jax.vjp(solve(per * k), batched, shared), lambda vjp, ct: vjp(ct))
    res = run(tuple(batched), shared)
    return res if per * k == B else jax.tree_util.tree_map(lambda a: a[:B], res)


def batch_rollout(plant: AbstractPlant, law: AbstractLaw, cfg: SimConfig, x0=None, *,
                  split: bool = True) -> SimResult:
    """`rollout` vmapped over every batched input (see the module docstring).

    split: divide the cases evenly over this process's devices when it has several
    (`split_devices`; on CPU one device per core, see `tsfm_jax._cores`), one solve per
    device in parallel. On each device more than `CHUNK` cases run as equal chunks in
    sequence. Each case's solution is the same either way (the cases of a vmapped solve do
    not interact). Gradients are correct either way (how they are split: `_split`)."""
    B = batch_size(plant, law, x0)
    if B is None:
        return rollout(plant, law, cfg, x0)
    axes = case_axes(plant, law, x0)
    # diffrax under differentiation: one batch (the split's custom VJP would also differentiate
    # every unused output); the detection only decides speed, the custom VJP stays correct
    adaptive_ad = cfg.steps is None and _differentiated((plant, law, x0))
    devices = split_devices(B) if split and not adaptive_ad else None
    if devices is None:
        return _chunked(plant, law, cfg, x0, axes, B)
    return _split(plant, law, cfg, x0, axes, B, devices)


_batch_rollout_jit = eqx.filter_jit(batch_rollout)
#: one vmapped solve over all cases (`sharding`: the case axis is already split over devices)
_unchunked_jit = eqx.filter_jit(_unchunked)


def _first_case(tree, axes):
    return jax.tree_util.tree_map(lambda leaf, ax: leaf if ax is None else leaf[0], tree, axes,
                                  is_leaf=lambda x: x is None)


def validate(plant, law, x0=None) -> int | None:
    """Eager checks before any JIT (the plant, the law, x0, the plant's actuator limits
    against its number of inputs); returns the batch size (None: one case)."""
    if not isinstance(plant, AbstractPlant):
        raise ValueError(f"plant: must be an AbstractPlant, got {type(plant).__name__}")
    if not isinstance(law, AbstractLaw):
        raise ValueError(f"law: must be an AbstractLaw (see control.make_law), got {type(law).__name__}")
    B = batch_size(plant, law, x0)
    p1 = jax.tree_util.tree_map(lambda leaf, ax: leaf if ax is None else leaf[0], plant, plant_axes(plant),
                                is_leaf=lambda x: x is None)
    model = p1.ts_model()
    n = model.A.shape[-1]
    checked_actuator_limits(p1, model.B1.shape[-1])
    if x0 is not None:
        x0 = jnp.asarray(x0)
        if x0.ndim not in (1, 2) or x0.shape[-1] != n:
            raise ValueError(f"x0: must have shape (n,) or (cases, n) with n = {n}, got {x0.shape}")
    _first_case(law, law_axes(law)).check(p1)
    return B


def simulate(plant: AbstractPlant, law: AbstractLaw, config: SimConfig, *, x0=None,
             shard: bool = False) -> SimResult:
    """Simulate the closed loop (nonlinear plant, its disturbance / road, the law, the
    desired state) as `config` says (a `SimConfig`, built and checked by `make_config`):
    from t0 to t1 with diffrax (Tsit5 + PID step control by default), or with
    `config.steps` fixed RK4 steps (`sim.fixed`, the training integrator).

    Batched inputs (load cases from `as_batch`, stacks of designs, x0 "B n") give a result
    with a leading case axis; each case has its own status, so a failing case does not spoil
    the others. The cases are divided over this process's devices (one per CPU core, see
    `batch_rollout`); shard=True instead lets XLA partition one solve over all JAX devices
    (`sim.sharding`, e.g. across `jax.distributed` processes).
    """
    if not isinstance(config, SimConfig):
        raise ValueError(f"config: expected a SimConfig (see make_config), got {type(config).__name__}")
    B = validate(plant, law, x0)
    if x0 is not None:
        x0 = jnp.asarray(x0, dtype=float)
    if shard and B is not None:
        return sharded_rollout(plant, law, config, x0)
    return _batch_rollout_jit(plant, law, config, x0)


def sharded_rollout(plant, law, cfg, x0=None, mesh=None):
    """`batch_rollout` with the case axis split over `mesh` (default: all devices), padded
    to a multiple of the device count by repeating the last case (cut off again)."""
    mesh = case_mesh() if mesh is None else mesh
    B = batch_size(plant, law, x0)
    if B is None:
        raise ValueError("shard: nothing is batched")
    k = mesh.devices.size
    pa, la = plant_axes(plant), law_axes(law)
    Bp = -(-B // k) * k  # the next multiple of the device count
    plant, law = pad_cases(plant, pa, Bp), pad_cases(law, la, Bp)
    plant, law = put_cases(plant, pa, mesh), put_cases(law, la, mesh)
    if x0 is not None and jnp.ndim(x0) == 2:
        x0 = put_cases(pad_cases(x0, 0, Bp), 0, mesh)
    res = _unchunked_jit(plant, law, cfg, x0)
    return jax.tree_util.tree_map(lambda a: a[:B], res)
