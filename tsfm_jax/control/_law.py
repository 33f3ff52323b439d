"""The interface the control laws share, and the per-case binding used by the simulator.

A law is an `equinox.Module` whose gains are array leaves (K "r m n", S "r m n", lam); a
stack of designs is a leading batch axis on them ("B r m n", "B"), so `jax.vmap` runs a
lambda sweep. A law may carry a *controller plant*: the plant whose T-S model and
memberships the controller uses. `None` means "the simulated plant itself"; a nominal
plant while the simulated one varies models premise mis-estimation.

`bind(plant)` is called once per case, outside the ODE: it builds the rule tables
(inverses, products) and, when the memberships do not depend on the state (the half-car:
the premises are the masses), evaluates them once and blends the gains once. The bound
law is what the vector field calls.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..plants import AbstractPlant

SWITCHES = ("exact", "boundary")


def _abstract(tree):
    return jax.tree_util.tree_map(
        lambda a: jax.ShapeDtypeStruct(jnp.shape(a), jnp.result_type(a)) if eqx.is_array_like(a) else a, tree
    )


def memberships_depend_on_state(plant: AbstractPlant, n: int) -> bool:
    """True unless `plant.memberships(x)` provably ignores x (checked on its jaxpr, with
    abstract values, so it also works on traced / batched plants)."""
    params, static = eqx.partition(plant, eqx.is_array_like)
    p_abs = _abstract(params)

    def f(p, xx):
        return eqx.combine(p, static).memberships(xx)

    closed = jax.make_jaxpr(f)(p_abs, jax.ShapeDtypeStruct((n,), jnp.float64))
    jaxpr = closed.jaxpr
    xvar = jaxpr.invars[-1]
    if xvar in jaxpr.outvars:
        return True
    for eqn in jaxpr.eqns:
        if any(v is xvar for v in eqn.invars):
            return True
    return False


# ---- small dense algebra, written out -----------------------------------------------------
# Inside the vmapped ODE step every operand is tiny ("m n" with m, n <= 8) and carries the
# case axis. XLA on CPU runs each batched dot / reduction over such axes as a separate,
# slow kernel (the blended sliding gain alone was ~40 % of a half-car step); the unrolled
# multiply-adds below fuse into the surrounding elementwise loop (same sums up to
# floating-point reassociation). Their derivatives are given as dots / whole-array
# products, because the transpose of an unrolled slice is a pad per column.
def _zero(v):
    return isinstance(v, jax.custom_derivatives.SymbolicZero)


@jax.custom_jvp
def matvec(M: Float[Array, "*b p n"], x: Float[Array, " n"]) -> Float[Array, "*b p"]:
    """M @ x for a small static n (unrolled over n)."""
    acc = M[..., 0] * x[0]
    for k in range(1, x.shape[-1]):
        acc = acc + M[..., k] * x[k]
    return acc


def _matvec_jvp(primals, tangents):
    M, x = primals
    dM, dx = tangents
    out = matvec(M, x)
    # tangents (and so the reverse pass) as dots: the transpose of the unrolled slices
    # would be one pad per column
    parts = []
    if not _zero(dM):
        parts.append(dM @ x)
    if not _zero(dx):
        parts.append(M @ dx)
    if not parts:
        return out, jnp.zeros_like(out)
    return out, sum(parts[1:], parts[0])


matvec.defjvp(_matvec_jvp, symbolic_zeros=True)


@jax.custom_jvp
def sum_sq(v: Float[Array, "*b m"]) -> Float[Array, "*b"]:
    """sum(v**2, axis=-1) for a small static last axis (unrolled)."""
    acc = v[..., 0] ** 2
    for k in range(1, v.shape[-1]):
        acc = acc + v[..., k] ** 2
    return acc


@sum_sq.defjvp
def _sum_sq_jvp(primals, tangents):
    (v,), (dv,) = primals, tangents
    return sum_sq(v), 2.0 * jnp.sum(v * dv, axis=-1)


def max_first(v: Float[Array, "r ..."]) -> Array:
    """max over the leading (small, static) axis (unrolled)."""
    acc = v[0]
    for i in range(1, v.shape[0]):
        acc = jnp.maximum(acc, v[i])
    return acc


def unit_switch(sigma: Float[Array, "*b m"], switch: str, eps) -> Float[Array, "*b m"]:
    """The unit vector of eqs. (13), (25), (75): sigma/||sigma|| ("exact", 0 at sigma = 0)
    or the boundary layer sigma/(||sigma|| + eps) ("boundary"; continuous, for adaptive
    steps and gradients). Both are NaN-free, also in their derivatives, at sigma = 0."""
    sq = sum_sq(sigma)[..., None]
    safe = jnp.where(sq > 0, sq, 1.0)
    if switch == "boundary":
        return jnp.where(sq > 0, sigma / (jnp.sqrt(safe) + eps), sigma / eps)
    if switch == "exact":
        return jnp.where(sq > 0, sigma / jnp.sqrt(safe), 0.0)
    raise ValueError(f"switch: must be one of {SWITCHES}, got {switch!r}")


class LawOutput(eqx.Module):
    """What a law returns at (t, x, aux): the input u, the blended surface value sigma
    (zeros for PDC) and the desired state x_d (zeros when not tracking)."""

    u: Float[Array, " m"]
    sigma: Float[Array, " m"]
    x_d: Float[Array, " n"]


class AbstractLaw(eqx.Module):
    """A state-feedback law. Subclasses define `K`, `lam`, `ctrl_plant` and implement
    `tables` and `evaluate`; laws with an internal ODE state (the tracking law's desired
    state generator) also override `n_aux`, `init_aux` and `aux_rhs`.

    `rule_leaves` names the fields stacked per rule ("r m n"); they carry a batch axis iff
    their ndim is 4. Every other array leaf is batched iff its ndim >= 1 (so keep
    scalar parameters scalar).
    """

    rule_leaves = ("K",)

    @abc.abstractmethod
    def tables(self, ctrl: AbstractPlant, h0: Array | None) -> dict:
        """Rule tables built once per case from the controller plant's T-S model; h0 are the
        frozen memberships (None when they depend on the state)."""

    @abc.abstractmethod
    def evaluate(self, bound: BoundLaw, t, x, aux) -> LawOutput:
        """u, sigma and x_d at (t, x, aux)."""

    def n_aux(self, n: int) -> int:
        """Number of extra ODE states the law integrates beside the plant."""
        return 0

    def init_aux(self, bound: BoundLaw, t0, x0):
        return jnp.zeros((0,), dtype=x0.dtype)

    def aux_rhs(self, bound: BoundLaw, t, x, aux):
        return jnp.zeros((0,), dtype=x.dtype)

    def check(self, plant: AbstractPlant) -> None:
        """Eager structural checks against one (unbatched) plant; raise ValueError."""
        model = (self.ctrl_plant if self.ctrl_plant is not None else plant).ts_model()
        r, n, m = model.B1.shape
        for name in self.rule_leaves:
            v = getattr(self, name)
            if v is not None and tuple(v.shape[-3:]) != (r, m, n):
                raise ValueError(f"{type(self).__name__}: {name} must be (r, m, n) = {(r, m, n)} for "
                                 f"this plant, got {tuple(v.shape)}")

    def bind(self, plant: AbstractPlant) -> BoundLaw:
        """Attach the controller plant (default: `plant`), decide whether its memberships
        depend on x, and build the rule tables (once per case, outside the ODE)."""
        ctrl = self.ctrl_plant if self.ctrl_plant is not None else plant
        n = ctrl.ts_model().A.shape[-1]
        frozen = not memberships_depend_on_state(ctrl, n)
        h0 = ctrl.memberships(jnp.zeros(n)) if frozen else None
        return BoundLaw(law=self, ctrl=ctrl, tab=self.tables(ctrl, h0), h0=h0)


class BoundLaw(eqx.Module):
    """A law bound to one case: controller plant, rule tables, optional frozen h."""

    law: AbstractLaw
    ctrl: AbstractPlant
    tab: dict
    h0: Array | None

    def memberships(self, x):
        return self.h0 if self.h0 is not None else self.ctrl.memberships(x)

    def __call__(self, t, x, aux) -> LawOutput:
        return self.law.evaluate(self, t, x, aux)

    def init_aux(self, t0, x0):
        return self.law.init_aux(self, t0, x0)

    def aux_rhs(self, t, x, aux):
        return self.law.aux_rhs(self, t, x, aux)


def blend(h: Float[Array, " r"], M: Float[Array, "r ..."]) -> Array:
    """sum_i h_i M_i (eqs. (6), (23))."""
    return jnp.tensordot(h, M, axes=1)


def check_gains(K, S, lam, name: str) -> None:
    """Shape checks (before any solver runs). K, S: (..., r, m, n); lam scalar or (...,)."""
    if K.ndim not in (3, 4):
        raise ValueError(f"{name}: K must be stacked rule gains (r, m, n) or a stack of designs "
                         f"(B, r, m, n), got shape {K.shape}")
    if S is not None and S.shape != K.shape:
        raise ValueError(f"{name}: S must have the shape of K {K.shape}, got {S.shape}")
    if lam is not None and jnp.ndim(lam) != K.ndim - 3:
        raise ValueError(f"{name}: lam must be a scalar per design (shape {K.shape[:-3]}), "
                         f"got shape {jnp.shape(lam)}")


def sliding_gain(bound: BoundLaw, x, margin, eta):
    """rho(x) = (1 + margin) max_i ||S_i B1_i g(x)|| + eta (Lemma 1: rho >= ||S_i B1_i fbar_i||).

    The same number as `AbstractPlant.rho_bound(x, S)` of the controller plant (margin 0,
    eta 0), from the precomputed S_i B1_i. `eta > 0` turns V' <= lambda ||sigma||^2 into
    finite-time reaching: d||sigma||/dt <= lambda ||sigma|| - eta (away from sigma = 0).
    """
    g = bound.ctrl.actuator_term(x)
    v = matvec(bound.tab["SB1"], g)  # (r, m): S_i B1_i g(x)
    # max_i ||v_i|| = sqrt(max_i ||v_i||^2) (sqrt is monotone and correctly rounded)
    return (1.0 + margin) * _safe_sqrt(max_first(sum_sq(v))) + eta


def _safe_sqrt(sq):
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def safe_norm(v: Float[Array, "*b m"]) -> Float[Array, "*b"]:
    """||v|| over the last axis with a finite (zero) derivative at v = 0."""
    sq = sum_sq(v)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)
