"""The analysis LMIs of fixed gains (eqs. (29)-(31), (34); synthesis/gradient.py) in JAX, as
a log-det barrier over the gains and the analysis variables together, so that every
iterate of a certified refinement carries its own certificate.

Per channel c, in the design's scaled coordinates (synthesis/scaling.py: As = T^-1 A T,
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
the loop rejects the step). The analysis SDP solves with margin EPS (synthesis/h2.py), so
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

from ..core.lyapunov import Common, ParameterDependent
from ..core.relaxation import EveryPair
from ..synthesis import Scaling
from ..synthesis.h2 import EPS
from . import smallchol
from .guards import pair_closed_loops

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
    """log det M by Cholesky (NaN when M is not positive definite); smallchol's plain-op
    factor, not LAPACK's (smallchol says why: a deadlock of batched LAPACK calls in loops)."""
    return smallchol.logdet(M)


class ChannelBarrier(eqx.Module):
    """Fixed data of one channel's analysis LMIs (scaled), its cap and its start point."""

    As: Float[Array, "r n n"]
    B1s: Float[Array, "r n m"]
    B2s: Float[Array, "r n p"]
    Cs: Float[Array, "r q n"]
    Ds: Float[Array, "r q m"]
    Xs0: Float[Array, "*l n n"]
    Z0: Float[Array, "p p"]
    cap: Float[Array, ""]
    t: Float[Array, " n"]
    tu: Float[Array, " m"]
    margin: float = eqx.field(static=True)
    #: the conditions' weights "c r r l" on the blocks Phi_ij(X_k) (l = 1: one common X;
    #: l = r: X(h) = sum_k h_k X_k, `ParameterDependent`); None: every ordered pair, common X
    W: Float[Array, "c r r l"] | None = None
    pd: bool = eqx.field(static=True, default=False)

    def init(self) -> CertificateVars:
        return CertificateVars(self.Xs0, self.Z0)

    def point(self, v: CertificateVars):
        """(Xs "n n", Z "p p"), symmetrized."""
        return _sym(v.Xs), _sym(v.Z)

    def _nl(self) -> int:
        """l: the number of Lyapunov matrices (1: common X)."""
        return self.Xs0.shape[0] if self.pd else 1

    def _xs(self, v: CertificateVars):
        """The carried X_k "l n n" (a common X as l = 1), symmetrized."""
        Xs = _sym(v.Xs)
        return Xs if self.pd else Xs[None]

    def _pack(self, v: CertificateVars):
        n, p = self.Xs0.shape[-1], self.Z0.shape[0]
        (ia, ja), (ib, jb) = _vech_index(n), _vech_index(p)
        return jnp.concatenate([jnp.ravel(self._xs(v)[:, ia, ja]), _sym(v.Z)[ib, jb]])

    def _unpack(self, x) -> CertificateVars:
        n, p, nl = self.Xs0.shape[-1], self.Z0.shape[0], self._nl()
        (ia, ja), (ib, jb) = _vech_index(n), _vech_index(p)
        k = len(ia)
        X = jnp.zeros((nl, n, n)).at[:, ia, ja].set(jnp.reshape(x[:nl * k], (nl, k)))
        X = X + jnp.swapaxes(jnp.triu(X, 1), -1, -2)
        Z = jnp.zeros((p, p)).at[ib, jb].set(x[nl * k:])
        return CertificateVars(X if self.pd else X[0], Z + jnp.triu(Z, 1).T)

    def _dup(self) -> np.ndarray:
        """The duplication matrix "n*n nX" of one packed X_k: vec(X_k) = D x_k (row-major vec)."""
        n = self.Xs0.shape[-1]
        ia, ja = _vech_index(n)
        D = np.zeros((n * n, len(ia)))
        for a, (i, j) in enumerate(zip(ia, ja, strict=True)):
            D[i * n + j, a] = 1.0
            D[j * n + i, a] = 1.0
        return D

    def weights(self) -> jax.Array:
        """W "c r r l" (module docstring; None: every ordered pair, common X)."""
        if self.W is not None:
            return self.W
        r = self.As.shape[0]
        return jnp.reshape(jnp.eye(r * r), (r * r, r, r, 1))

    def _phi_factors(self, K, x):
        """(A1 "c n n", A2 "c l l n n", A3 "c l n n") of the conditions' blocks at x: with
        -Phi_c - margin I = F = L L', P = [I; 0] "k n" and R_ck = [Acl_ck; Ccl_ck] "k n" (the
        condition's weighted closed loops acting on X_k), dF along a symmetric direction E of
        X_k is -(P E R_ck' + R_ck E P'); A1 = Lp' Lp, A2_kl = Lr_k' Lr_l, A3_k = Lp' Lr_k with
        Lp = L^-1 P, Lr_k = L^-1 R_ck."""
        negphi, _, _, _, _ = self.blocks(K, self._unpack(x))
        n = self.Xs0.shape[-1]
        R = jnp.concatenate(self.closed_loops(K), axis=-2)  # "c l k n"
        Li = smallchol.inverse_lower(smallchol.cholesky(negphi))  # "c k k"
        Lp, Lr = Li[..., :, :n], jnp.einsum("cab,clbn->clan", Li, R)
        A1 = jnp.swapaxes(Lp, -1, -2) @ Lp
        A2 = jnp.einsum("ckai,claj->cklij", Lr, Lr)
        A3 = jnp.einsum("cai,claj->clij", Lp, Lr)
        return A1, A2, A3

    @staticmethod
    def _phi_gradient(D, A3):
        """The Phi blocks' part of the gradient in the packed X_k: 2 tr(E_a A3_k) summed over
        the conditions, mapped by the duplication matrix D, for each k in turn."""
        n = A3.shape[-1]
        G = 2.0 * jnp.sum(A3, axis=0)  # "l n n"
        return jnp.ravel(jnp.einsum("xa,lx->la", D, jnp.reshape(G, (G.shape[0], n * n))))

    def _rest(self, K, x):
        """The Gram blocks and the trace slack at x, and their derivatives in x (forward
        differentiation; they are small): ((gram, slack), (d gram "r l l N", d slack "N"))."""

        def fam(y):
            _, gram, slack, _, _ = self.blocks(K, self._unpack(y))
            return gram, slack

        return fam(x), jax.jacfwd(fam)(x)

    def _grad(self, K, x):
        """The barrier's gradient "N" in the packed (Xs, Z) x at gains K, in closed form:
        d/dx_a (-logdet F) = -<F^-1, F_a> (F_a = dF/dx_a); for the Phi blocks this is
        2 tr(E_a A3) (`_phi_factors`); t_a / s for -log s, s = 1 - tr Z."""
        D = jnp.asarray(self._dup())
        _, _, A3 = self._phi_factors(K, x)
        g_phi = self._phi_gradient(D, A3)
        (gram, slack), (dG, ds) = self._rest(K, x)
        Fi = smallchol.inverse_spd(smallchol.cholesky(gram))
        g = -ds / slack - jnp.einsum("...ij,...ija->a", Fi, dG)
        return g.at[:self._nl() * D.shape[1]].add(g_phi)

    def _grad_hess(self, K, x):
        """(gradient "N", Hessian "N N") of the barrier in the packed (Xs, Z) x "N" at gains K, in
        closed form. For -logdet F with F affine, F = L L' and G_a = L^-1 F_a L^-T:
        d/dx_a = -tr G_a and d2/dx_a dx_b = <G_a, G_b>. For the Phi blocks
        G_a = -(Lp E_a Lr' + Lr E_a Lp') (`_phi_factors`), so
        <G_a, G_b> = tr(E_a (A3' E_b A3' + A2 E_b A1 + A1 E_b A2 + A3 E_b A3)): one "n n n n"
        operator summed over the rule pairs, mapped to the packed coordinates by the
        duplication matrix (the Schur-complement form of SDP interior-point solvers). The Gram
        blocks use G_a directly; -log(1 - tr Z) adds t_a / s and t_a t_b / s^2 (t_a = d tr Z /
        dx_a). The closed form keeps the compiled program small (no second derivative of a
        factorization) and uses smallchol's plain-op factors."""
        n, nl = self.Xs0.shape[-1], self._nl()
        D = jnp.asarray(self._dup())
        A1, A2, A3 = self._phi_factors(K, x)
        A3t = jnp.swapaxes(A3, -1, -2)
        # <G_E^k, G_F^l> = tr(E (A3_k' F A3_l' + A2_kl F A1 + A1 F A2_lk + A3_l F A3_k)),
        # summed over the conditions c
        op = (jnp.einsum("ckai,cljb->klabij", A3t, A3t) + jnp.einsum("cklai,cjb->klabij", A2, A1)
              + jnp.einsum("cai,clkjb->klabij", A1, A2) + jnp.einsum("clai,ckjb->klabij", A3, A3))
        op = jnp.reshape(op, (nl, nl, n * n, n * n))
        nx = nl * D.shape[1]
        g_phi = self._phi_gradient(D, A3)
        H_phi = jnp.einsum("xa,klxy,yb->kalb", D, op, D).reshape(nx, nx)
        (gram, slack), (dG, ds) = self._rest(K, x)
        Li = smallchol.inverse_lower(smallchol.cholesky(gram))
        Ga = jnp.einsum("...ij,...jla,...ml->...aim", Li, dG, Li)  # L^-1 F_a L^-T
        g = -ds / slack - jnp.sum(jnp.trace(Ga, axis1=-2, axis2=-1), axis=tuple(range(Ga.ndim - 3)))
        H = jnp.outer(ds, ds) / slack ** 2 + jnp.einsum("...aij,...bij->ab", Ga, Ga)
        return g.at[:nx].add(g_phi), H.at[:nx, :nx].add(H_phi)

    @staticmethod
    def _newton_direction(g, H):
        return -jnp.linalg.solve(H + 1e-12 * jnp.trace(H) / H.shape[0] * jnp.eye(H.shape[0]), g)

    def predict(self, K0, K1, v: CertificateVars) -> CertificateVars:
        """The centre's first-order move when the gains go K0 -> K1 (predictor): dx = -H^-1
        (d/dK grad_x barrier) . (K1 - K0), H the barrier's Hessian in (Xs, Z) at (K0, v)
        (implicit function theorem on grad_x barrier = 0; `_grad_hess`)."""
        K0, K1 = jax.lax.stop_gradient(K0), jax.lax.stop_gradient(K1)
        x0 = self._pack(v)
        _, H = self._grad_hess(K0, x0)
        _, dg = jax.jvp(lambda K: self._grad(K, x0), (K0,), (K1 - K0,))
        dx = self._newton_direction(dg, H)
        dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, 0.0)
        return self._unpack(x0 + dx)

    def newton_step(self, K, v: CertificateVars):
        """One damped Newton step of the barrier in (Xs, Z) at fixed gains K. The barrier is a sum
        of -log det of affine matrix functions of (Xs, Z) (and one -log of an affine scalar), so it
        is self-concordant: with the Newton decrement lam = sqrt(g' H^-1 g), the step
        x + d / (1 + lam) stays strictly inside the barrier's set and lowers it by at least
        lam - log(1 + lam); the full step (lam < 1/4) converges quadratically (Nesterov and
        Nemirovskii; Boyd and Vandenberghe section 9.6). Longer steps (1, 1/2, 1/4) are tried
        first and taken when they pass Armijo's test; a step whose barrier is not finite
        (rounding at the boundary) is not taken. Returns (v_new, lam^2; 0 when no step was taken)."""
        K = jax.lax.stop_gradient(K)
        x0 = self._pack(v)
        g, H = self._grad_hess(K, x0)
        d = self._newton_direction(g, H)
        dec = -jnp.dot(g, d)
        lam = jnp.sqrt(jnp.maximum(dec, 0.0))
        # the guaranteed damped step, and the longer steps 1, 1/2, 1/4 (far from the centre the
        # damped step is short; the first of them that is finite and satisfies Armijo's
        # condition is taken, the damped one otherwise)
        ts = jnp.stack([jnp.asarray(1.0), jnp.asarray(0.5), jnp.asarray(0.25), 1.0 / (1.0 + lam)])
        f0 = self.barrier(K, self._unpack(x0))
        fs = jax.vmap(lambda t: self.barrier(K, self._unpack(x0 + t * d)))(ts)
        good = jnp.isfinite(fs) & (fs <= f0 - 0.25 * ts * dec)
        good = good.at[3].set(jnp.isfinite(fs[3]) & (fs[3] <= f0))
        k = jnp.argmax(good)
        ok = jnp.any(good) & jnp.isfinite(dec)
        x1 = x0 + ts[k] * d
        return self._unpack(jnp.where(ok, x1, x0)), jnp.where(ok, dec, 0.0)

    def scaled_gains(self, K: Float[Array, "r m n"]) -> Float[Array, "r m n"]:
        return K / self.tu[None, :, None] * self.t[None, None, :]

    def closed_loops(self, K):
        """(Acl_ck "c l n n", Ccl_ck "c l q n"): each condition's weighted closed loops
        sum_ij W_cijk (A_i + B1_i K_j), sum_ij W_cijk (C_i + D_i K_j) acting on X_k, scaled
        coordinates (guards.pair_closed_loops: X_i + Y_i K_j)."""
        Ks = self.scaled_gains(K)
        W = self.weights()
        Acl, Ccl = pair_closed_loops(self.As, self.B1s, Ks), pair_closed_loops(self.Cs, self.Ds, Ks)
        return jnp.einsum("cijl,ijab->clab", W, Acl), jnp.einsum("cijl,ijab->clab", W, Ccl)

    def blocks(self, K, v: CertificateVars):
        """(-Phi_c - margin I "c k k", Gram_i - margin I "r l l", 1 - trace Z, Q_c, XC_c): per
        condition c, Phi_c = [[sum_k (Acl_ck X_k + X_k Acl_ck'), XC_c], [XC_c', -s_c cap I]]
        with XC_c = sum_k X_k Ccl_ck' and s_c the condition's total weight; Gram_i holds
        X_i (`ParameterDependent`) or the common X."""
        Xk, Z = self._xs(v), _sym(v.Z)
        Acl, Ccl = self.closed_loops(K)
        AX = jnp.einsum("clab,lbd->cad", Acl, Xk)
        Q = -(AX + jnp.swapaxes(AX, -1, -2))
        XC = jnp.einsum("lab,clqb->caq", Xk, Ccl)
        q = Ccl.shape[-2]
        s = jnp.sum(self.weights(), axis=(1, 2, 3))
        capI = (s * self.cap)[:, None, None] * jnp.eye(q)
        negphi = jnp.concatenate([jnp.concatenate([Q, -XC], axis=-1),
                                  jnp.concatenate([-jnp.swapaxes(XC, -1, -2), capI], axis=-1)], axis=-2)
        k = negphi.shape[-1]
        negphi = negphi - self.margin * jnp.eye(k)
        r = self.As.shape[0]
        n, p = Xk.shape[-1], Z.shape[0]
        XB = Xk if self.pd else jnp.broadcast_to(Xk[0], (r, n, n))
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
        ok = jnp.all(jnp.isfinite(smallchol.cholesky(negphi))) & jnp.all(jnp.isfinite(smallchol.cholesky(gram)))
        return ok & (slack > 0)

    def carried_gamma(self, K, v: CertificateVars) -> Float[Array, ""]:
        """The smallest gamma the carried Xs proves: max_ij lambda_max(Ccl Xs Q^-1 Xs Ccl')
        (Schur complement of Phi_ij), times max(trace Z, 1) (the certificate's proved gamma)."""
        _, _, slack, Q, XC = self.blocks(K, v)
        W = smallchol.solve_lower(smallchol.cholesky(Q), XC)  # S = XC' Q^-1 XC = W' W
        S = jnp.swapaxes(W, -1, -2) @ W
        s = jnp.sum(self.weights(), axis=(1, 2, 3))  # the condition's -s_c gamma I
        g = jnp.max(jnp.linalg.eigvalsh(0.5 * (S + jnp.swapaxes(S, -1, -2)))[..., -1] / s)
        return g * jnp.maximum(1.0 - slack, 1.0)

    def unscaled(self, v: CertificateVars) -> tuple[np.ndarray, np.ndarray]:
        """(X "n n" (X_k "r n n" for `ParameterDependent`) unscaled = T Xs T, Z) as NumPy
        arrays (for design.certify.analysis_margins)."""
        # in NumPy (the symmetric parts as `point` takes them): no compiled op of its own
        Xs, Z = np.asarray(v.Xs, float), np.asarray(v.Z, float)
        Xs, Z = 0.5 * (Xs + np.swapaxes(Xs, -1, -2)), 0.5 * (Z + Z.T)
        t = np.asarray(self.t)
        return Xs * t[:, None] * t[None, :], Z


def condition_weights(relaxation, lyapunov, r: int) -> np.ndarray:
    """W "c r r l" of the analysis conditions of `relaxation` for `lyapunov` (Common: the
    q = 2 conditions on (i, j), l = 1; ParameterDependent: the q = 3 conditions on (i, j, k),
    l = r; docs/METHOD.md section 14)."""
    pd = isinstance(lyapunov, ParameterDependent)
    conds = relaxation.conditions(r, 3 if pd else 2)
    W = np.zeros((len(conds), r, r, r if pd else 1))
    for c, cond in enumerate(conds):
        for idx, w in cond.terms:
            W[c, idx[0], idx[1], idx[2] if pd else 0] += w
    return W


def channel_barrier(sys, scaling: Scaling, channel: str, X0, Z0, cap: float,
                    margin: float = MARGIN, relaxation=None, lyapunov=None) -> ChannelBarrier:
    """The barrier data of `channel` of the NumPy system `sys` in `scaling`, around the start's
    analysis point X0 (unscaled) "n n" (X_k "r n n" for `ParameterDependent`), Z0 "p p", with
    its cap; its blocks the conditions of `relaxation` for `lyapunov` (None, None: every
    ordered pair, common X). Z0 is shrunk so that trace Z0 <= 1 - TRACE_SHRINK (strict)."""
    ss = scaling.apply(sys)
    B2s, Cs, Ds = ss.channel(channel)
    t, tu = np.asarray(scaling.t, float), np.asarray(scaling.tu, float)
    pd = isinstance(lyapunov, ParameterDependent)
    Xs0 = np.asarray(X0, float) / t[:, None] / t[None, :]
    Xs0 = 0.5 * (Xs0 + np.swapaxes(Xs0, -1, -2))
    if Xs0.ndim != (3 if pd else 2):
        raise ValueError(f"design: the start point of channel {channel!r} has X of shape {Xs0.shape}; its "
                         f"certificate class needs {'(r, n, n)' if pd else '(n, n)'}")
    W = None if relaxation is None and lyapunov is None else \
        condition_weights(relaxation or EveryPair(), lyapunov or Common(), sys.r)
    Z0 = np.asarray(Z0, float)
    Z0 = 0.5 * (Z0 + Z0.T)
    tr = float(np.trace(Z0))
    if tr > 1 - TRACE_SHRINK:
        Z0 = Z0 * (1 - TRACE_SHRINK) / tr
    a = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return ChannelBarrier(a(ss.A), a(ss.B1), a(B2s), a(Cs), a(Ds), a(Xs0), a(Z0), a(cap), a(t), a(tu),
                          float(margin), None if W is None else a(W), pd)
