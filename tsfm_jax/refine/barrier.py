"""The analysis LMIs of fixed gains (eqs. (29)-(31), (34); design/gradient.py) in JAX, as
a log-det barrier over the gains and the analysis variables together, so that every
iterate of a certified refinement carries its own certificate.

Per channel c, in the design's scaled coordinates (design/scaling.py: As = T^-1 A T,
B1s = T^-1 B1 Tu, B2s = T^-1 B2, Cs = C T, Ds = D Tu, Ks = Tu^-1 K T, Xs = T^-1 X T^-1;
every H2 norm is unchanged), with the cap gamma_c fixed:

    Phi_ij(Xs; K) = [[Acl Xs + Xs Acl', Xs Ccl'], [Ccl Xs, -cap_c I]] < 0  (all ordered pairs),
    Acl = As_i + B1s_i Ks_j,  Ccl = Cs_i + Ds_i Ks_j,
    Gram_i = [[Xs, B2s_i], [B2s_i', Z]] > 0,  trace Z < 1.

Such (Xs, Z) prove squared H2 norm < cap_c for every frozen pair loop (with P = X^-1:
P Acl + Acl' P + Ccl' Ccl / cap < 0, so P > Wo / cap and B2' P B2 < Z, trace Z < 1).

Why the cap and not a free gamma: gamma enters Phi only as -gamma I, so the largest
feasible set in (Xs, Z) at given gains is the one at gamma = cap; a free gamma would be a
thin extra direction (at the start it has room eps only). The certified gamma an iterate
carries is the smallest gamma its own Xs admits (`carried_gamma`, a Schur complement):
g_min = max_ij lambda_max(Ccl Xs Q^-1 Xs Ccl'), Q = -(Acl Xs + Xs Acl') > 0, and it is < cap.

Variables: (Xs, Z) themselves, starting at the start's SDP point. They are not moved by
the optimizer's gradient steps: after each step of the gains they are re-centred by damped
Newton steps on the barrier at the new gains (`newton_step`: for fixed gains every block
is affine in (Xs, Z), so the barrier is convex there and Newton converges in a few
steps). Adam's per-coordinate steps would otherwise move every entry of Xs by the same
relative amount, while the set of certifying Xs is, at the start, as thin as the SDP's
margin. The gradient in the gains is then the barrier's partial derivative at the
centre (envelope theorem), which points to where the certified set widens. The barrier is -sum logdet(-Phi_ij - margin I) - sum logdet(Gram_i - margin I)
- log(1 - trace Z), each logdet by Cholesky (a failed Cholesky is NaN: infeasible, and
the loop rejects the step). The analysis SDP solves with margin EPS (design/h2.py), so
its optimum (Xs0, Z0) at the start's gains is interior to the barrier's set whenever the
barrier's margin is smaller (MARGIN = EPS / 100), with trace Z0 <= 1 shrunk by 1e-9 to be
strict; `start_point` checks it.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..design import Scaling
from ..design.h2 import EPS

#: the barrier's own strictness margin (scaled coordinates); below the SDP's EPS so that
#: the SDP's optimum is strictly inside, above float64 rounding so that the NumPy check
#: (design.certify.analysis_margins) of an accepted point has a clear sign
MARGIN = EPS / 100
#: trace Z of the start shrunk by this relative amount (the SDP's trace Z <= 1 has no margin)
TRACE_SHRINK = 1e-9


class CertificateVars(eqx.Module):
    """One channel's analysis variables in scaled coordinates: Xs "n n", Z "p p" (symmetric;
    only their symmetric parts are read)."""

    Xs: Float[Array, "n n"]
    Z: Float[Array, "p p"]


def _sym(M):
    return 0.5 * (M + jnp.swapaxes(M, -1, -2))


def _vech_index(k: int):
    return np.triu_indices(k)


def _logdet_chol(M):
    """log det M by Cholesky (NaN when M is not positive definite)."""
    Lc = jnp.linalg.cholesky(M)
    return 2.0 * jnp.sum(jnp.log(jnp.diagonal(Lc, axis1=-2, axis2=-1)), axis=-1)


class ChannelBarrier(eqx.Module):
    """Fixed data of one channel's analysis LMIs (scaled), its cap and its start point."""

    As: Float[Array, "r n n"]
    B1s: Float[Array, "r n m"]
    B2s: Float[Array, "r n p"]
    Cs: Float[Array, "r q n"]
    Ds: Float[Array, "r q m"]
    Xs0: Float[Array, "n n"]
    Z0: Float[Array, "p p"]
    cap: Float[Array, ""]
    t: Float[Array, " n"]
    tu: Float[Array, " m"]
    margin: float = eqx.field(static=True)

    def init(self) -> CertificateVars:
        return CertificateVars(self.Xs0, self.Z0)

    def point(self, v: CertificateVars):
        """(Xs "n n", Z "p p"), symmetrized."""
        return _sym(v.Xs), _sym(v.Z)

    def _pack(self, v: CertificateVars):
        n, p = self.Xs0.shape[0], self.Z0.shape[0]
        (ia, ja), (ib, jb) = _vech_index(n), _vech_index(p)
        return jnp.concatenate([_sym(v.Xs)[ia, ja], _sym(v.Z)[ib, jb]])

    def _unpack(self, x) -> CertificateVars:
        n, p = self.Xs0.shape[0], self.Z0.shape[0]
        (ia, ja), (ib, jb) = _vech_index(n), _vech_index(p)
        k = len(ia)
        X = jnp.zeros((n, n)).at[ia, ja].set(x[:k])
        Z = jnp.zeros((p, p)).at[ib, jb].set(x[k:])
        return CertificateVars(X + jnp.triu(X, 1).T, Z + jnp.triu(Z, 1).T)

    def predict(self, K0, K1, v: CertificateVars) -> CertificateVars:
        """The centre's first-order move when the gains go K0 -> K1 (predictor): dx = -H^-1
        (d/dK grad_x barrier) . (K1 - K0), H the barrier's Hessian in (Xs, Z) at (K0, v)
        (implicit function theorem on grad_x barrier = 0)."""
        K0, K1 = jax.lax.stop_gradient(K0), jax.lax.stop_gradient(K1)
        x0 = self._pack(v)
        gx = lambda x, K: jax.grad(lambda y: self.barrier(K, self._unpack(y)))(x)  # noqa: E731
        H = jax.jacfwd(gx, argnums=0)(x0, K0)
        _, dg = jax.jvp(lambda K: gx(x0, K), (K0,), (K1 - K0,))
        dx = -jnp.linalg.solve(H + 1e-12 * jnp.trace(H) / H.shape[0] * jnp.eye(H.shape[0]), dg)
        dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, 0.0)
        return self._unpack(x0 + dx)

    def newton_step(self, K, v: CertificateVars, n_ls: int = 40):
        """One damped Newton step of the barrier in (Xs, Z) at fixed gains K (convex there: each
        block is affine in (Xs, Z)), with a backtracking line search that keeps every block
        positive definite and satisfies Armijo's condition. Returns (v_new, Newton decrement^2)."""
        K = jax.lax.stop_gradient(K)
        f = lambda x: self.barrier(K, self._unpack(x))  # noqa: E731
        x0 = self._pack(v)
        f0, g = jax.value_and_grad(f)(x0)
        H = jax.hessian(f)(x0)
        d = -jnp.linalg.solve(H + 1e-12 * jnp.trace(H) / H.shape[0] * jnp.eye(H.shape[0]), g)
        dec = -jnp.dot(g, d)
        ts = 0.5 ** jnp.arange(n_ls)
        fs = jax.vmap(lambda t: f(x0 + t * d))(ts)
        ok = jnp.isfinite(fs) & (fs <= f0 - 0.25 * ts * dec)
        k = jnp.argmax(ok)
        t = jnp.where(jnp.any(ok) & jnp.isfinite(dec), ts[k], 0.0)
        return self._unpack(x0 + t * d), dec

    def scaled_gains(self, K: Float[Array, "r m n"]) -> Float[Array, "r m n"]:
        return K / self.tu[None, :, None] * self.t[None, None, :]

    def blocks(self, K, v: CertificateVars):
        """(-Phi_ij - margin I "r r k k", Gram_i - margin I "r l l", 1 - trace Z, Q_ij, Xs Ccl_ij')."""
        Xs, Z = self.point(v)
        Ks = self.scaled_gains(K)
        Acl = self.As[:, None] + jnp.einsum("ina,jab->ijnb", self.B1s, Ks)
        Ccl = self.Cs[:, None] + jnp.einsum("iqa,jab->ijqb", self.Ds, Ks)
        AX = Acl @ Xs
        Q = -(AX + jnp.swapaxes(AX, -1, -2))
        XC = jnp.einsum("ab,ijqb->ijaq", Xs, Ccl)
        r, q = Ccl.shape[0], Ccl.shape[2]
        capI = jnp.broadcast_to(self.cap * jnp.eye(q), (r, r, q, q))
        negphi = jnp.concatenate([jnp.concatenate([Q, -XC], axis=-1),
                                  jnp.concatenate([-jnp.swapaxes(XC, -1, -2), capI], axis=-1)], axis=-2)
        k = negphi.shape[-1]
        negphi = negphi - self.margin * jnp.eye(k)
        n, p = Xs.shape[0], Z.shape[0]
        XB = jnp.broadcast_to(Xs, (r, n, n))
        ZB = jnp.broadcast_to(Z, (r, p, p))
        gram = jnp.concatenate([jnp.concatenate([XB, self.B2s], axis=-1),
                                jnp.concatenate([jnp.swapaxes(self.B2s, -1, -2), ZB], axis=-1)], axis=-2)
        gram = gram - self.margin * jnp.eye(n + p)
        return negphi, gram, 1.0 - jnp.trace(Z), Q, XC

    def barrier(self, K, v: CertificateVars) -> Float[Array, ""]:
        """-sum logdet(-Phi_ij - margin) - sum logdet(Gram_i - margin) - log(1 - trace Z); NaN outside."""
        negphi, gram, slack, _, _ = self.blocks(K, v)
        return -jnp.sum(_logdet_chol(negphi)) - jnp.sum(_logdet_chol(gram)) - jnp.log(slack)

    def feasible(self, K, v: CertificateVars) -> jax.Array:
        """Every block positive definite (Cholesky finite) and trace Z < 1."""
        negphi, gram, slack, _, _ = self.blocks(K, v)
        ok = jnp.all(jnp.isfinite(jnp.linalg.cholesky(negphi))) & jnp.all(jnp.isfinite(jnp.linalg.cholesky(gram)))
        return ok & (slack > 0)

    def carried_gamma(self, K, v: CertificateVars) -> Float[Array, ""]:
        """The smallest gamma the carried Xs proves: max_ij lambda_max(Ccl Xs Q^-1 Xs Ccl')
        (Schur complement of Phi_ij), times max(trace Z, 1) (the certificate's proved gamma)."""
        _, _, slack, Q, XC = self.blocks(K, v)
        S = jnp.swapaxes(XC, -1, -2) @ jnp.linalg.solve(Q, XC)
        g = jnp.max(jnp.linalg.eigvalsh(0.5 * (S + jnp.swapaxes(S, -1, -2)))[..., -1])
        return g * jnp.maximum(1.0 - slack, 1.0)

    def unscaled(self, v: CertificateVars) -> tuple[np.ndarray, np.ndarray]:
        """(X "n n" unscaled = T Xs T, Z) as NumPy arrays (for design.certify.analysis_margins)."""
        Xs, Z = self.point(v)
        Xs = np.asarray(Xs)
        t = np.asarray(self.t)
        return Xs * t[:, None] * t[None, :], np.asarray(Z)


def channel_barrier(sys, scaling: Scaling, channel: str, X0, Z0, cap: float,
                    margin: float = MARGIN) -> ChannelBarrier:
    """The barrier data of `channel` of the NumPy system `sys` (design._system.System) in
    `scaling`, around the start's analysis point X0 (unscaled) "n n", Z0 "p p", with its cap.
    Z0 is shrunk so that trace Z0 <= 1 - TRACE_SHRINK (strict)."""
    ss = scaling.apply(sys)
    B2s, Cs, Ds = ss.channel(channel)
    t, tu = np.asarray(scaling.t, float), np.asarray(scaling.tu, float)
    Xs0 = np.asarray(X0, float) / t[:, None] / t[None, :]
    Xs0 = 0.5 * (Xs0 + Xs0.T)
    Z0 = np.asarray(Z0, float)
    Z0 = 0.5 * (Z0 + Z0.T)
    tr = float(np.trace(Z0))
    if tr > 1 - TRACE_SHRINK:
        Z0 = Z0 * (1 - TRACE_SHRINK) / tr
    a = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return ChannelBarrier(a(ss.A), a(ss.B1), a(B2s), a(Cs), a(Ds), a(Xs0), a(Z0), a(cap), a(t), a(tu),
                          float(margin))
