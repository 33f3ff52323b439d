"""The region of validity (docs/METHOD.md section 15, synthesis/region.py) carried through a
certified refinement: the invariant ellipsoid's variables (X_region, mu) of the fixed-gain
analysis held under a log-det barrier beside the H2 channels' (barrier.py), so that every
accepted iterate keeps a region certificate, not only the returned one.

In the scaled coordinates (x = T xs) of the H2 barriers, with A_ij = As_i + B1s_i Ks_j and
the relaxation's conditions c (weights w_c,ij; `EveryPair`: every ordered pair):

    decay_c = -sum_ij w_c,ij [[A_ij Xs + Xs A_ij' + alpha Xs, B2s_i], [B2s_i', -mu I]] - m I > 0
        (no disturbance: the top-left block alone),
    vertex_v = [[s, vs'], [vs, Xs]] > 0 with s = 1 - mu W^2 (energy bound) or 1,
        (an ellipsoid initial set: [[Xs, I], [I, s Es^-1]] > 0),
    face_l = b_l^2 - as_l' Xs as_l > 0,   mu > 0 (energy bound: mu is a variable).

For a peak bound mu = alpha / W^2 and alpha are the start certificate's, fixed; for an
energy bound alpha = 0 and mu is a variable. Every block is affine in the packed variables
x = (vech Xs[, mu]) at fixed gains, so the barrier -sum log det is self-concordant there,
and its gradient and Hessian have the closed form of barrier.py: with F = L L' and
G_a = L^-1 (dF/dx_a) L^-T, d/dx_a = -tr G_a and d^2/dx_a dx_b = <G_a, G_b> (dF/dx_a by
forward differentiation of the affine blocks; the variables are few: 4 for the pendulum).
The decay margin m = region EPS / 100 is below the fixed-gain analysis's EPS, so the
analysis SDP's point at the start gains is strictly inside.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import smallchol
from .barrier import _sym
from .guards import pair_closed_loops

#: the barrier's decay-block margin (scaled coordinates): below synthesis.region.EPS
MARGIN = 1e-7


class RegionVars(eqx.Module):
    """The carried region variables: Xs "n n" (scaled, symmetric part read) and mu "" (the
    disturbance multiplier; a constant copy for a peak bound or w = 0)."""

    Xs: Float[Array, "n n"]
    mu: Float[Array, ""]


class RegionBarrier(eqx.Module):
    """Fixed data of the region conditions (scaled) and the start point (module docstring)."""

    As: Float[Array, "r n n"]
    B1s: Float[Array, "r n m"]
    B2s: Float[Array, "r n p"]
    W: Float[Array, "c r r"]
    V: Float[Array, "k n"]
    Einv: Float[Array, "n n"]
    fa: Float[Array, "l n"]
    fb: Float[Array, " l"]
    alpha: Float[Array, ""]
    w2: Float[Array, ""]
    Xs0: Float[Array, "n n"]
    mu0: Float[Array, ""]
    t: Float[Array, " n"]
    tu: Float[Array, " m"]
    kind: str = eqx.field(static=True)  # "energy", "peak" or "none"
    ellipsoid: bool = eqx.field(static=True)
    margin: float = eqx.field(static=True)

    # ---- variables ------------------------------------------------------------------
    def init(self) -> RegionVars:
        return RegionVars(self.Xs0, self.mu0)

    def _n(self) -> int:
        return self.Xs0.shape[0]

    def _pack(self, v: RegionVars):
        ia, ja = np.triu_indices(self._n())
        x = _sym(v.Xs)[ia, ja]
        return jnp.concatenate([x, v.mu[None]]) if self.kind == "energy" else x

    def _unpack(self, x, mu_fixed) -> RegionVars:
        n = self._n()
        ia, ja = np.triu_indices(n)
        k = len(ia)
        X = jnp.zeros((n, n), x.dtype).at[ia, ja].set(x[:k])
        mu = x[k] if self.kind == "energy" else mu_fixed
        return RegionVars(X + jnp.triu(X, 1).T, mu)

    # ---- the blocks -----------------------------------------------------------------
    def scaled_gains(self, K):
        return K / self.tu[None, :, None] * self.t[None, None, :]

    def families(self, K, v: RegionVars) -> tuple:
        """The blocks that must be positive definite: (decay "c k k", vertices "v 1+n 1+n" or
        the ellipsoid's "1 2n 2n", faces "l 1 1", mu "1 1 1" for an energy bound)."""
        Xs, mu = _sym(v.Xs), v.mu
        n = Xs.shape[0]
        Acl = pair_closed_loops(self.As, self.B1s, self.scaled_gains(K))
        AX = Acl @ Xs
        T = AX + jnp.swapaxes(AX, -1, -2) + self.alpha * Xs
        r = Acl.shape[0]
        if self.kind != "none":
            p = self.B2s.shape[-1]
            B2 = jnp.broadcast_to(self.B2s[:, None], (r, r, n, p))
            muI = jnp.broadcast_to(mu * jnp.eye(p), (r, r, p, p))
            T = jnp.concatenate([jnp.concatenate([T, B2], axis=-1),
                                 jnp.concatenate([jnp.swapaxes(B2, -1, -2), -muI], axis=-1)], axis=-2)
        decay = -jnp.einsum("cij,ijab->cab", self.W, T) - self.margin * jnp.eye(T.shape[-1])
        s = 1.0 - mu * self.w2 if self.kind == "energy" else jnp.asarray(1.0, Xs.dtype)
        if self.ellipsoid:
            I = jnp.eye(n)
            vert = jnp.concatenate([jnp.concatenate([Xs, I], axis=-1),
                                    jnp.concatenate([I, s * self.Einv], axis=-1)], axis=-2)[None]
        else:
            k = self.V.shape[0]
            top = jnp.concatenate([jnp.broadcast_to(s, (k, 1, 1)), self.V[:, None, :]], axis=-1)
            low = jnp.concatenate([self.V[:, :, None], jnp.broadcast_to(Xs, (k, n, n))], axis=-1)
            vert = jnp.concatenate([top, low], axis=-2)
        faces = (self.fb ** 2 - jnp.einsum("ln,nm,lm->l", self.fa, Xs, self.fa))[:, None, None]
        out = (decay, vert, faces)
        return out + ((mu * jnp.ones((1, 1, 1)),) if self.kind == "energy" else ())

    def barrier(self, K, v: RegionVars) -> Float[Array, ""]:
        """-sum log det of every block (NaN outside the set)."""
        return -sum(jnp.sum(smallchol.logdet(F)) for F in self.families(K, v))

    def feasible(self, K, v: RegionVars) -> jax.Array:
        ok = jnp.asarray(True)
        for F in self.families(K, v):
            ok = ok & jnp.all(jnp.isfinite(smallchol.cholesky(F)))
        return ok

    # ---- Newton centring and the predictor ---------------------------------------------
    def _grad_hess(self, K, x, mu_fixed):
        """(gradient "N", Hessian "N N") of the barrier in the packed x (module docstring)."""
        fam = lambda y: self.families(K, self._unpack(y, mu_fixed))  # noqa: E731
        Fs, dFs = fam(x), jax.jacfwd(fam)(x)
        N = x.shape[0]
        g, H = jnp.zeros(N, x.dtype), jnp.zeros((N, N), x.dtype)
        for F, dF in zip(Fs, dFs, strict=True):
            Li = smallchol.inverse_lower(smallchol.cholesky(F))
            Ga = jnp.einsum("bij,bjla,bml->baim", Li, dF, Li)
            g = g - jnp.sum(jnp.trace(Ga, axis1=-2, axis2=-1), axis=0)
            H = H + jnp.einsum("baij,bcij->ac", Ga, Ga)
        return g, H

    def _grad(self, K, x, mu_fixed):
        return jax.grad(lambda y: self.barrier(K, self._unpack(y, mu_fixed)))(x)

    @staticmethod
    def _direction(g, H):
        return -jnp.linalg.solve(H + 1e-12 * jnp.trace(H) / H.shape[0] * jnp.eye(H.shape[0]), g)

    def newton_step(self, K, v: RegionVars):
        """One damped Newton step at fixed gains K, as barrier.ChannelBarrier.newton_step
        (steps 1, 1/2, 1/4 under Armijo's test, else the damped step 1 / (1 + decrement))."""
        K = jax.lax.stop_gradient(K)
        x0 = self._pack(v)
        g, H = self._grad_hess(K, x0, v.mu)
        d = self._direction(g, H)
        dec = -jnp.dot(g, d)
        lam = jnp.sqrt(jnp.maximum(dec, 0.0))
        ts = jnp.stack([jnp.asarray(1.0), jnp.asarray(0.5), jnp.asarray(0.25), 1.0 / (1.0 + lam)])
        f0 = self.barrier(K, v)
        fs = jax.vmap(lambda t: self.barrier(K, self._unpack(x0 + t * d, v.mu)))(ts)
        good = jnp.isfinite(fs) & (fs <= f0 - 0.25 * ts * dec)
        good = good.at[3].set(jnp.isfinite(fs[3]) & (fs[3] <= f0))
        k = jnp.argmax(good)
        ok = jnp.any(good) & jnp.isfinite(dec)
        return self._unpack(jnp.where(ok, x0 + ts[k] * d, x0), v.mu), jnp.where(ok, dec, 0.0)

    def predict(self, K0, K1, v: RegionVars) -> RegionVars:
        """The centre's first-order move for the gains' move K0 -> K1 (implicit function
        theorem on grad_x barrier = 0, as barrier.ChannelBarrier.predict)."""
        K0, K1 = jax.lax.stop_gradient(K0), jax.lax.stop_gradient(K1)
        x0 = self._pack(v)
        _, H = self._grad_hess(K0, x0, v.mu)
        _, dg = jax.jvp(lambda K: self._grad(K, x0, v.mu), (K0,), (K1 - K0,))
        dx = self._direction(dg, H)
        dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, 0.0)
        return self._unpack(x0 + dx, v.mu)

    # ---- read-out -------------------------------------------------------------------
    def face_ratio(self, K, v: RegionVars) -> Float[Array, ""]:
        """max_l sqrt(a_l' X a_l) / b_l of the carried X (< 1 inside every face)."""
        Xs = _sym(v.Xs)
        return jnp.max(jnp.sqrt(jnp.einsum("ln,nm,lm->l", self.fa, Xs, self.fa)) / self.fb)

    def unscaled(self, v: RegionVars) -> tuple[np.ndarray, float]:
        """(X "n n" unscaled = T Xs T, mu) as NumPy (for synthesis.region.region_check)."""
        Xs = np.asarray(_sym(v.Xs))
        t = np.asarray(self.t)
        return Xs * t[:, None] * t[None, :], float(v.mu)


def condition_weights(relaxation, r: int) -> np.ndarray:
    """W "c r r": the relaxation's q = 2 conditions as weights on the pair blocks."""
    conds = relaxation.conditions(r, 2)
    W = np.zeros((len(conds), r, r))
    for c, cond in enumerate(conds):
        for (i, j), w in cond.terms:
            W[c, i, j] += w
    return W


def region_barrier(sys, scaling, start, relaxation, margin: float = MARGIN) -> RegionBarrier:
    """The region barrier of the NumPy system `sys` in `scaling` around a region
    certificate `start` of the start gains (synthesis.region.RegionCertificate: its X, mu,
    alpha, faces, initial set and disturbance; checked strictly inside by the caller)."""
    ss = scaling.apply(sys)
    t, tu = np.asarray(scaling.t, float), np.asarray(scaling.tu, float)
    dist = start.disturbance
    kind = "none" if dist is None else dist.kind
    iset = start.initial_set
    ell = iset.kind != "vertices"
    n = sys.n
    if ell:
        Es = np.asarray(iset.E, float) / t[:, None] / t[None, :]
        Einv, V = np.linalg.inv(0.5 * (Es + Es.T)), np.zeros((1, n))
    else:
        V = np.asarray(iset.vertices, float) / t[None, :]
        V = V[np.any(V != 0, axis=1)] if np.any(V != 0) else V[:1]
        Einv = np.eye(n)
    Xs0 = np.asarray(start.X, float) / t[:, None] / t[None, :]
    mu0 = float(start.mu) if dist is not None else 0.0
    a = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return RegionBarrier(a(ss.A), a(ss.B1), a(ss.B2), a(condition_weights(relaxation, sys.r)), a(V), a(Einv),
                         a(np.asarray(start.faces.a, float) * t[None, :]), a(start.faces.b),
                         a(float(start.alpha)), a(0.0 if dist is None else dist.size ** 2), a(0.5 * (Xs0 + Xs0.T)),
                         a(mu0), a(t), a(tu), kind, ell, float(margin))


__all__ = ["MARGIN", "RegionBarrier", "RegionVars", "condition_weights", "region_barrier"]
