"""Certified refinement: the free entries (and, when tuned, lambda) and each capped
channel's analysis variables (X_c, Z_c) trained together under a log-det barrier
(barrier.py), so that every accepted iterate carries a certificate gamma_c < cap_c.

    J_cert(theta, X, Z) = J(theta) + mu * sum_c barrier_c(K(theta), X_c, Z_c)

J is the uncapped objective (objective.py). The optimizer moves the free entries; after
each move the (X_c, Z_c) are re-centred by Newton steps at the new gains (barrier.py says
why). The loop (loop.adam_loop with the `CertifiedSteps` control: its line search) only
evaluates candidates inside the barrier's set; the best accepted point is chosen by J
alone (the barrier is the means, not the goal). At the end the carried (X_c, Z_c) are
checked in NumPy (design.certify.analysis_margins) on the returned gains, and the gains
are re-certified by the analysis SDP (recertify.refined_design).

Caps (`resolve_caps`): by default each channel's certified gamma at the start (analysis
LMI, gains fixed), so no channel gets worse; "spec": the specification's bounds (the
bounded channels at their bounds, the others at their start gamma); or {channel: value}
(the others keep the default).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..core.lyapunov import Common
from ..core.relaxation import EveryPair
from ..synthesis import Certificate, as_system
from ..synthesis.certify import analysis_margins
from .barrier import CertificateVars, ChannelBarrier, channel_barrier
from .loop import StepControl
from .params import AbstractParametrization
from .region_barrier import RegionBarrier, region_barrier

#: Newton centring stops once the decrement^2 of a step is below this (the barrier is then
#: within about CENTER_TOL / 2 of its minimum in (X, Z) at the current gains)
CENTER_TOL = 1e-6
#: relative slack on the carried gamma of the a-posteriori check (Phi(X, g) < 0 needs g > g_min)
CARRIED_SLACK = 1e-7


class CertifiedEntries(eqx.Module):
    """The trained PyTree of a certified refinement: `free` (the inner parametrization's
    entries: FreeEntries, or TunedEntries with lambda) and one CertificateVars per capped
    channel (`cert`, in the order of CertifiedParametrization.channels)."""

    free: object
    cert: tuple
    region: object = None


class CertifiedParametrization(AbstractParametrization):
    """An inner parametrization (params.Parametrization or lam.TunedParametrization: its
    gains, surfaces, slack and law's lambda) and each capped channel's barrier."""

    inner: AbstractParametrization
    barriers: tuple
    channels: tuple = eqx.field(static=True)
    region: RegionBarrier | None = None

    def init(self) -> CertifiedEntries:
        return CertifiedEntries(self.inner.init(), tuple(b.init() for b in self.barriers),
                                None if self.region is None else self.region.init())

    def gains(self, theta: CertifiedEntries):
        return self.inner.gains(theta.free)

    def surfaces(self, theta: CertifiedEntries, A, B1):
        return self.inner.surfaces(theta.free, A, B1)

    def slack(self, theta: CertifiedEntries):
        return self.inner.slack(theta.free)

    def scaled_slack(self, theta: CertifiedEntries):
        return self.inner.scaled_slack(theta.free)

    def free(self, theta: CertifiedEntries):
        return self.inner.free(theta.free)

    def law_lam(self, theta: CertifiedEntries):
        return self.inner.law_lam(theta.free)

    def barrier(self, theta: CertifiedEntries) -> jax.Array:
        K = self.gains(theta)
        out = sum(b.barrier(K, v) for b, v in zip(self.barriers, theta.cert, strict=True))
        return out if self.region is None else out + self.region.barrier(K, theta.region)

    def feasible(self, theta: CertifiedEntries) -> jax.Array:
        K = self.gains(theta)
        ok = jnp.all(jnp.isfinite(K))
        for b, v in zip(self.barriers, theta.cert, strict=True):
            ok = ok & b.feasible(K, v)
        return ok if self.region is None else ok & self.region.feasible(K, theta.region)

    def center(self, theta: CertifiedEntries, iters: int = 30, tol: float = CENTER_TOL) -> CertifiedEntries:
        """theta with each channel's (Xs, Z) moved by damped Newton steps of its barrier at the
        gains of theta (barrier.ChannelBarrier.newton_step), at most `iters`, stopping once
        the Newton decrement^2 of the last step is below `tol` (centred to about tol / 2 in
        barrier value); feasible in, feasible out."""
        K = self.gains(theta)
        out = tuple(_centre(b, K, v, iters, tol) for b, v in zip(self.barriers, theta.cert, strict=True))
        return CertifiedEntries(theta.free, out, None if self.region is None else
                                _centre(self.region, K, theta.region, iters, tol))

    def predict(self, base: CertifiedEntries, cand: CertifiedEntries) -> CertifiedEntries:
        """cand with each channel's (Xs, Z) moved from base's by the centre's first-order
        change for the gains' move base -> cand (barrier.ChannelBarrier.predict)."""
        K0, K1 = self.gains(base), self.gains(cand)
        return CertifiedEntries(cand.free, tuple(b.predict(K0, K1, v)
                                                 for b, v in zip(self.barriers, base.cert, strict=True)),
                                None if self.region is None else self.region.predict(K0, K1, base.region))

    def project(self, theta: CertifiedEntries, updates: CertifiedEntries) -> CertifiedEntries:
        """The optimizer's update with its component towards each channel's certified-set
        boundary removed: n_c = d barrier_c / d free entries at theta (the outward normal,
        with (X, Z) held), u <- u - relu(<u, n_c>) n_c / |n_c|^2, over the channels twice.
        Moves along the boundary pass, moves into it do not (the barrier's own inward
        push, part of the gradient, is kept)."""
        cert = jax.lax.stop_gradient(theta.cert)
        leaves_u, tdef = jax.tree_util.tree_flatten(updates.free)
        u = jnp.concatenate([jnp.ravel(x) for x in leaves_u])
        parts = [(b, cert[k]) for k, b in enumerate(self.barriers)]
        if self.region is not None:
            parts.append((self.region, jax.lax.stop_gradient(theta.region)))
        normals = []
        for b, v in parts:
            g = jax.grad(lambda f, b=b, v=v: b.barrier(self.inner.gains(f), v))(theta.free)
            normals.append(jnp.concatenate([jnp.ravel(x) for x in jax.tree_util.tree_leaves(g)]))
        for _ in range(2):
            for nv in normals:
                nn = jnp.dot(nv, nv)
                ok = jnp.isfinite(nn) & (nn > 0)
                u = u - jnp.where(ok, jax.nn.relu(jnp.dot(u, nv)) / jnp.where(ok, nn, 1.0), 0.0) * jnp.where(ok, nv, 0.0)
        out, i = [], 0
        for x in leaves_u:
            out.append(u[i:i + x.size].reshape(x.shape))
            i += x.size
        return CertifiedEntries(jax.tree_util.tree_unflatten(tdef, out), updates.cert, updates.region)

    def carried(self, theta: CertifiedEntries) -> jax.Array:
        """The certified gamma "c" each capped channel's carried (X, Z) proves at theta."""
        K = self.gains(theta)
        return jnp.stack([b.carried_gamma(K, v) for b, v in zip(self.barriers, theta.cert, strict=True)])

    def region_ratio(self, theta: CertifiedEntries) -> jax.Array:
        """The carried region's largest face ratio (< 1: inside every face; NaN without a
        carried region)."""
        if self.region is None:
            return jnp.asarray(jnp.nan)
        return self.region.face_ratio(self.gains(theta), theta.region)

    def caps(self) -> np.ndarray:
        return np.array([float(b.cap) for b in self.barriers])

    def points(self, theta: CertifiedEntries) -> tuple[dict, dict]:
        """({channel: X unscaled}, {channel: Z}) of the carried certificate, NumPy."""
        X, Z = {}, {}
        for c, b, v in zip(self.channels, self.barriers, theta.cert, strict=True):
            X[c], Z[c] = b.unscaled(v)
        return X, Z


def _centre(barrier, K, v, iters: int, tol: float):
    """v moved by damped Newton steps of `barrier` at gains K (CertifiedParametrization.center)."""
    def body(c):
        i, w, _ = c
        w, dec = barrier.newton_step(K, w)
        return i + 1, w, dec

    def cond(c):
        i, _, dec = c
        return (i < iters) & ~(dec < tol)

    _, v, _ = jax.lax.while_loop(cond, body, (jnp.asarray(0), v, jnp.asarray(jnp.inf, v.Xs.dtype)))
    return v


class CertifiedSteps(StepControl):
    """The loop's control of a certified refinement: the line search inside the barrier's
    set of `param` (`feasible`, Newton `center`, first-order `predict`, and `project` when
    `project_updates`), recording each step's carried gammas and barrier, ranking by the
    objective J alone (certified_objective's aux)."""

    param: CertifiedParametrization
    project_updates: bool = eqx.field(static=True, default=False)
    record: tuple[str, ...] = eqx.field(static=True, kw_only=True, default=("gamma", "barrier", "region_ratio"))
    rank: str | None = eqx.field(static=True, kw_only=True, default="objective")
    max_halvings: int = eqx.field(static=True, kw_only=True, default=40)

    line_search = True

    def feasible(self, theta):
        return self.param.feasible(theta)

    def center(self, theta):
        return self.param.center(theta)

    def predict(self, base, candidate):
        return self.param.predict(base, candidate)

    def project(self, theta, updates):
        return self.param.project(theta, updates) if self.project_updates else updates


def resolve_caps(caps, start: Certificate, spec) -> dict[str, float]:
    """{channel: cap} from `caps` (None: every certified H2 channel at its start gamma; "spec":
    the specification's bounded channels at their bounds, the others at their start gamma;
    a mapping {channel: value}, the other channels at their start gamma). Peak channels
    (spec.peak) get no cap: the barrier holds the H2 analysis LMIs only; their gains and the
    input bound are re-certified at the end (recertify.certify_fixed), their bounds as
    clauses of `verified`. ValueError naming `caps` for an unknown channel, a peak channel,
    a cap that is not a positive finite number or one below the start's certified gamma."""
    peak = tuple(spec.peak or ())
    start_gamma = {c: g for c, g in start.gamma.items() if c not in peak}
    for c in (caps if isinstance(caps, dict) else {}):
        if c in peak:
            raise ValueError(f"caps: channel {c!r} is a peak (energy-to-peak) channel; the barrier caps H2 "
                             "channels only, and a peak channel's bound is re-certified at the end")
    if caps is None:
        return start_gamma
    if isinstance(caps, str):
        if caps != "spec":
            raise ValueError(f"caps: expected None, 'spec' or {{channel: value}}, got {caps!r}")
        bounds = {c: b for c, b in dict(spec.bounds).items() if c not in peak}
        if not bounds:
            raise ValueError("caps: 'spec' caps the specification's bounded channels, and it bounds none")
        out = {**start_gamma, **{c: float(b) for c, b in bounds.items()}}
    else:
        try:
            out = {str(c): float(v) for c, v in dict(caps).items()}
        except (TypeError, ValueError):
            raise ValueError(f"caps: expected None, 'spec' or {{channel: value}}, got {caps!r}") from None
        for c in out:
            if c not in start_gamma:
                raise ValueError(f"caps: no channel named {c!r}; the design certifies {tuple(start_gamma)}")
        out = {**start_gamma, **out}
    for c, v in out.items():
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"caps: channel {c!r}: must be a positive finite number, got {v!r}")
        if c not in start_gamma:
            raise ValueError(f"caps: channel {c!r} has no certificate at the start")
        if v < start_gamma[c]:
            raise ValueError(f"caps: channel {c!r}: cap {v:.6g} is below what the starting design certifies "
                             f"({start_gamma[c]:.6g}, analysis LMI (gains fixed))")
    return out


def check_caps_given(caps, channels) -> None:
    """The checks of `caps` that need no solve (ValueError naming `caps`): its type, its
    channel names (of `channels`) and its values."""
    if caps is None or caps == "spec":
        return
    if isinstance(caps, str) or not hasattr(caps, "items"):
        raise ValueError(f"caps: expected None, 'spec' or {{channel: value}}, got {caps!r}")
    for c, v in caps.items():
        if c not in channels:
            raise ValueError(f"caps: no channel named {c!r}; the design certifies {tuple(channels)}")
        try:
            ok = math.isfinite(float(v)) and float(v) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"caps: channel {c!r}: must be a positive finite number, got {v!r}")


def certified_parametrization(inner, model, start: Certificate, caps: dict[str, float],
                              scaling, region=None, relaxation=None, lyapunov=None) -> CertifiedParametrization:
    """The barriers of the capped channels around the start certificate's (X, Z) (the
    analysis SDP's point at the start gains, in `scaling`: the one the SDP was solved in),
    and, when `region` (a verified synthesis.region.RegionCertificate of the start gains) is
    given, the region barrier around its (X, mu) (region_barrier.py, every ordered pair).
    relaxation, lyapunov: the class of the channels' carried certificate (barrier.py; None:
    every ordered pair, common X); `start` must be a certificate of that class."""
    sys = as_system(model)
    barriers = []
    for c, cap in caps.items():
        ch = start.channels[c]
        if ch.X is None or ch.Z is None:
            raise ValueError(f"design: the start certificate of channel {c!r} carries no (X, Z)")
        barriers.append(channel_barrier(sys, scaling, c, ch.X, ch.Z, cap, relaxation=relaxation,
                                        lyapunov=lyapunov))
    rb = None if region is None else region_barrier(sys, scaling, region, EveryPair())
    return CertifiedParametrization(inner, tuple(barriers), tuple(caps), rb)


def check_carried_region(model, K, cparam: CertifiedParametrization, theta, start, relaxation=None):
    """The a-posteriori NumPy check of the carried region on gains K
    (synthesis.region.region_check on the carried X, mu and the alpha, faces, initial set
    and disturbance of `start`, the region certificate the barrier started from): a
    RegionCertificate, or None without a carried region."""
    rb = cparam.region
    if rb is None:
        return None
    from ..synthesis.region import region_check

    X, mu = rb.unscaled(theta.region)
    st = start
    return region_check(as_system(model), np.asarray(K, float), X, mu, float(rb.alpha), st.faces, st.initial_set,
                        st.disturbance, relaxation or EveryPair())


def certified_objective(cparam: CertifiedParametrization, base_loss, mu: float) -> CertifiedObjective:
    """loss(theta: CertifiedEntries, key) -> (J + mu * barrier, aux) with aux["objective"]
    (J alone), aux["barrier"], aux["gamma"] (the carried gammas "c", no gradient) and
    aux["feasible_cert"] (every barrier block positive definite): a `CertifiedObjective`."""
    return CertifiedObjective(cparam, base_loss, float(mu))


class CertifiedObjective(eqx.Module):
    """The certified refinement's loss (certified_objective) as a PyTree: the barriers' data
    (start point, caps, scaled model) and the base objective's arrays are leaves, so that a
    second refinement of the same structure reuses the loop's compiled value-and-gradient."""

    cparam: CertifiedParametrization
    base: object
    mu: float = eqx.field(static=True)

    def __call__(self, theta, key):
        J, aux = self.base(theta, key)
        # (X, Z) are re-centred by Newton steps, not trained: no gradient reaches them
        theta = CertifiedEntries(theta.free, jax.lax.stop_gradient(theta.cert), jax.lax.stop_gradient(theta.region))
        B = self.cparam.barrier(theta)
        feas = self.cparam.feasible(theta) & jnp.isfinite(B)
        aux = {**aux, "objective": J, "barrier": B, "feasible_cert": feas,
               "gamma": jax.lax.stop_gradient(self.cparam.carried(theta)),
               "region_ratio": jax.lax.stop_gradient(self.cparam.region_ratio(theta))}
        aux["feasible"] = aux["feasible"] & feas
        return J + self.mu * B, aux


@eqx.filter_jit
def _carried(cparam: CertifiedParametrization, theta) -> jax.Array:
    """cparam.carried(theta) in one compiled call (module-level: once per structure)."""
    return cparam.carried(theta)


def check_carried(model, K, cparam: CertifiedParametrization, theta, relaxation=None, lyapunov=None) -> dict:
    """The a-posteriori NumPy check of the carried certificate on the returned gains K:
    {channel: {"gamma", "cap", "lmi_margin", "gram_margin", "trace_Z", "ok"}} with gamma the
    carried gamma times (1 + CARRIED_SLACK) (design.certify.analysis_margins: the conditions
    of `relaxation` for `lyapunov`, default every ordered pair with a common X)."""
    sys = as_system(model)
    K = np.asarray(K, float)
    X, Z = cparam.points(theta)
    g = np.asarray(_carried(cparam, theta), float)
    out = {}
    for k, c in enumerate(cparam.channels):
        gc = float(g[k]) * (1 + CARRIED_SLACK)
        main, gram, tr = analysis_margins(sys, K, {c: X[c]}, {c: Z[c]}, {c: gc}, relaxation or EveryPair(),
                                          lyapunov or Common())[c]
        cap = float(cparam.barriers[k].cap)
        out[c] = {"gamma": gc, "cap": cap, "lmi_margin": float(main), "gram_margin": float(gram),
                  "trace_Z": float(tr), "ok": bool(main > 0 and gram > 0 and tr <= 1 and gc <= cap)}
    return out


__all__ = ["CARRIED_SLACK", "CENTER_TOL", "CertificateVars", "CertifiedEntries", "CertifiedParametrization",
           "CertifiedObjective", "CertifiedSteps", "ChannelBarrier",
           "certified_objective", "certified_parametrization", "check_caps_given", "check_carried",
           "check_carried_region",
           "resolve_caps"]
