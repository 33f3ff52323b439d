"""Certified gamma as a differentiable function of the gains: the analysis SDP's optimal
value gamma_psi(K) per channel and its gradient d gamma_psi / dK "r m n", from the SDP's
duals (envelope theorem). NumPy + cvxpy (the JAX wrapper is tsfm_jax.refinement.certified).

The analysis SDP (form (b) with the gains fixed, eqs. (29)-(31); the one `certify_gains`
solves, same scaling and strictness margin eps): for each channel psi,

    gamma_psi(K) = min over X = X' , Z = Z', g of g   subject to
      Phi_ij(X, g; K) = [[Acl_ij X + X Acl_ij', X Ccl_ij'], [Ccl_ij X, -g I]] <= -eps I,
      Acl_ij = A_i + B1_i K_j,  Ccl_ij = C_i + D_i K_j,  for all ordered pairs (i, j);
      [[X, B2_i], [B2_i', Z]] >= eps I  (eq. (34), erratum fixed);  trace(Z) <= 1.

A relaxation (core/relaxation.py; default `EveryPair()`, the pairs above) imposes instead
each of its conditions sum_t w_t Phi_t <= -eps I (weights w_t > 0 summing to one, so g
enters each with coefficient one); `ParameterDependent()` (models with constant premises)
has X_k per rule and blocks Phi_ijk = Phi_ij(X_k), a three-fold rule sum, and eq. (34) per
rule k with X_k.

Which variables enter: Phi_ij is bilinear in (K, X) -- Acl_ij X is a product -- so the
SDP is not jointly convex in (K, X). It does not need to be. For FIXED K the problem is a
convex SDP in (X, Z, g) whose data depend smoothly (affinely) on K, and that is what the
envelope theorem asks for. With duals Lambda_ij >= 0 (of -Phi_ij - eps I >= 0),
W_i >= 0 (of eq. (34)) and nu >= 0 (of the trace), the Lagrangian is

    L = g + sum_ij <Lambda_ij, Phi_ij(X, g; K) + eps I> - sum_i <W_i, [[X, B2_i], [B2_i', Z]] - eps I>
          + nu (trace Z - 1),

and at a primal-dual optimum with unique duals, d gamma/dK = dL/dK with (X, g, Lambda)
held at the optimum (the optimum's own movement is second order: L is stationary in the
primal variables). Only Phi_ij depends on K, through K_j alone. Partition Lambda_ij as
[[L11 (n n), L21' ], [L21 (q n), L22]]; with X and L11 symmetric,

    <Lambda, Phi> = 2 tr(L11 Acl X) + 2 tr(L21' Ccl X) - g tr L22,
    d/dK_j tr(L11 B1_i K_j X) = B1_i' L11 X,   d/dK_j tr(L21' D_i K_j X) = D_i' L21 X,

so  d gamma / dK_j = sum_c sum_t w_t 2 (B1_i' L11^c + D_i' L21^c) X_k  over the conditions
c and their terms t = (i, j[, k]) that hold K_j (X_k = X for `Common`). The SDP is solved on the scaled data (scaling.py: Ks = Tu^-1 K T), so the
gradient of the unscaled K is dgamma/dKs[a, b] t_b / tu_a.

A posteriori, the returned point is checked as a KKT point (`ChannelGradient.kkt`): the
complementary slackness sum_k |<y_k, slack_k>| relative to gamma (the duality gap),
stationarity in g (1 = sum_c tr L22^c: every condition's weights sum to one) and in each
X_k (sum_c sum_t w_t sym(2 Acl_t' L11^c + 2 Ccl_t' L21^c) over the terms with X_k =
W_k[:n, :n], the eq. (34) dual of rule k; `Common`: one X, the sum of every W_i), dual
feasibility (smallest
eigenvalue of each dual block), and the primal LMI margins (certify.analysis_margins on
the unscaled point). The gradient is as good as these residuals; it is a gradient only
where the dual is unique (away from points where the optimum switches between pair
blocks with different K-dependence); elsewhere it is one element of the
superdifferential's neighbourhood, as every dual method gives.
"""

from __future__ import annotations

import dataclasses
import time

import cvxpy as cp
import numpy as np

from ..core.lyapunov import AbstractLyapunov, MembershipDependent, ParameterDependent
from ..core.relaxation import AbstractRelaxation
from . import _relax, fuzzy_lyapunov as _fl, lmi, rates as _rates
from ._duals import DualSolve, dual_psd_margin
from ._relax import COMMON, EVERY_PAIR
from ._system import as_system, check_rule_gains
from .certify import analysis_margins
from .h2 import EPS
from .scaling import compute_scaling


@dataclasses.dataclass(frozen=True)
class ChannelGradient:
    """One channel's analysis-SDP value and its dual gradient.

    gamma: the optimal value of the analysis SDP (certify_gains' `solver_gamma`; the
    certificate's proved gamma is gamma * max(trace_Z, 1)). grad "r m n": d gamma / dK
    (unscaled K). X "n n" (unscaled), Z "p p": the primal optimum. status, iterations,
    solve_seconds: the solver's (X "r n n" for `ParameterDependent`). kkt: {"complementarity": sum |<y, slack>| / gamma,
    "stationarity_gamma": |1 - sum c tr L22|, "stationarity_X": relative residual of
    dL/dX = 0, "dual_margin": min normalized eigenvalue of the dual blocks (>= -tol),
    "lmi_margin", "gram_margin": primal margins (> 0)}."""

    name: str
    gamma: float
    grad: np.ndarray
    X: np.ndarray
    Z: np.ndarray
    trace_Z: float
    status: str
    iterations: int | None
    solve_seconds: float
    kkt: dict

    @property
    def kkt_ok(self) -> bool:
        """Every KKT residual below 1e-6 and the primal margins positive."""
        k = self.kkt
        return (k["complementarity"] < 1e-6 and k["stationarity_gamma"] < 1e-6 and k["stationarity_X"] < 1e-6
                and k["dual_margin"] > -1e-6 and k["lmi_margin"] > 0 and k["gram_margin"] > 0)


class GammaAnalysis:
    """The analysis SDP of every channel of `channels` compiled once, with the gains as
    cvxpy Parameters (DPP): `.solve(K)` re-solves for new gains without recompiling.

    model: a TSModel, a plant or a mapping (design._system.as_system). channels: names
    (default: all the model's channels). relaxation, lyapunov, scaling, eps: as
    `certify_gains` (lyapunov=ParameterDependent() needs a model with constant premises;
    MembershipDependent(rate_bounds=phi) is solved in the P form of fuzzy_lyapunov.py with
    phi fixed, so the value and gradient are those of the SDP at these rates: the rates of
    a plant depend on the gains, and a certificate re-derives them, certify_gains(...,
    region=...); ChannelGradient.X then holds P_k "r n n").
    solver: a backend solver object; default `IPM(tol=1e-10)` (_duals.DUAL_IPM, whose
    comment says why: duals need a tighter KKT point than a certificate).
    """

    def __init__(self, model, channels=None, *, relaxation: AbstractRelaxation = EVERY_PAIR,
                 lyapunov: AbstractLyapunov = COMMON, scaling="auto", eps: float = EPS, solver=None):
        relaxation = _relax.check_relaxation(relaxation)
        lyapunov = _relax.check_lyapunov(lyapunov, membership=True)
        _relax.check_model_lyapunov(model, lyapunov)
        sys = as_system(model)
        self.md = isinstance(lyapunov, MembershipDependent)
        if self.md:
            if lyapunov.rate_bounds is None:
                raise ValueError("lyapunov: GammaAnalysis needs MembershipDependent(rate_bounds=...) (the rates "
                                 "depend on the gains: derive them with rates.membership_rates(model, K, X_region) "
                                 "or read them off a certify_gains(..., region=...) certificate's lyapunov)")
            if len(lyapunov.rate_bounds) != sys.r:
                raise ValueError(f"lyapunov: rate_bounds has {len(lyapunov.rate_bounds)} entries, the model has "
                                 f"{sys.r} memberships")
            self.vertices = _rates.check_vertices(lyapunov.rate_bounds)
        if channels is None:
            channels = tuple(sys.channels)
        elif isinstance(channels, str):
            channels = (channels,)
        channels = tuple(channels)
        if not channels:
            raise ValueError("channels: need at least one channel")
        for c in channels:
            if c not in sys.channels:
                raise ValueError(f"channels: no channel named {c!r}; the model has {tuple(sys.channels)}")
        if len(set(channels)) != len(channels):
            raise ValueError(f"channels: duplicate names in {channels}")
        eps = float(eps)
        if not np.isfinite(eps) or eps < 0:
            raise ValueError(f"eps: must be finite and >= 0, got {eps}")
        self.sys, self.channels, self.eps = sys, channels, eps
        self.relaxation, self.lyapunov = relaxation, lyapunov
        self.pd = isinstance(lyapunov, ParameterDependent)
        self.dual = DualSolve(solver)
        self.scaling = compute_scaling(sys, scaling)
        self.ssys = self.scaling.apply(sys)
        t0 = time.perf_counter()
        self._build()
        self.build_seconds = time.perf_counter() - t0

    def _build(self):
        s, r, n, m = self.ssys, self.sys.r, self.sys.n, self.sys.m
        eps = self.eps
        self.K = [cp.Parameter((m, n), name=f"K{j}", value=np.zeros((m, n))) for j in range(r)]
        self._chan = {}
        for c in self.channels:
            if self.md:
                self._build_md(c)
                continue
            B2c, Cc, Dc = s.channel(c)
            pc, qc = B2c.shape[2], Cc.shape[1]
            nx = r if self.pd else 1  # X_k per rule, or the one X
            X = [cp.Variable((n, n), symmetric=True, name=f"X_{c}" + (f"_{k}" if self.pd else ""))
                 for k in range(nx)]
            Z = cp.Variable((pc, pc), symmetric=True, name=f"Z_{c}")
            g = cp.Variable(name=f"gamma_{c}")
            trace = cp.trace(Z) <= 1
            grams = [lmi.gram_expr(X[i if self.pd else 0], B2c[i], Z) - eps * np.eye(n + pc) >> 0 for i in range(r)]
            blocks = []  # (constraint, ((i, j, k), w) terms: plant i, gain j, Lyapunov index k)

            def phi(idx, Cc=Cc, Dc=Dc, X=X, g=g):
                i, j = idx[0], idx[1]
                return lmi.analysis_expr(s.A[i] + s.B1[i] @ self.K[j], Cc[i] + Dc[i] @ self.K[j],
                                         X[idx[2] if self.pd else 0], g)

            for cond in _relax.conditions(self.relaxation, r, _relax.lyapunov_q(self.lyapunov)):
                con = -_relax.weighted(cond, phi) - eps * np.eye(n + qc) >> 0
                terms = tuple(((idx[0], idx[1], idx[2] if self.pd else 0), w) for idx, w in cond.terms)
                blocks.append((con, terms))
            prob = cp.Problem(cp.Minimize(g), [trace, *grams, *(b[0] for b in blocks)])
            assert prob.is_dpp()
            self._chan[c] = {"problem": prob, "X": X, "Z": Z, "g": g, "trace": trace, "grams": grams,
                             "blocks": blocks, "B2": B2c, "C": Cc, "D": Dc}

    def _build_md(self, c):
        """Channel c's SDP in the P form of fuzzy_lyapunov.py (`MembershipDependent`): P_k per
        rule, one LMI per relaxation condition (q = 3) and vertex d of the rate set."""
        s, r, n = self.ssys, self.sys.r, self.sys.n
        eps = self.eps
        B2c, Cc, Dc = s.channel(c)
        pc, qc = B2c.shape[2], Cc.shape[1]
        P = [cp.Variable((n, n), symmetric=True, name=f"P_{c}_{k}") for k in range(r)]
        Z = cp.Variable((pc, pc), symmetric=True, name=f"Z_{c}")
        g = cp.Variable(name=f"gamma_{c}")
        trace = cp.trace(Z) <= 1
        grams = [(_fl.gram_expr(P[k], B2c[i], Z) - eps * np.eye(n + pc) >> 0, i, k) for i, k in _fl.gram_pairs(B2c)]

        def blk(idx):
            i, j, k = idx
            return _fl.block_expr(s.A[i] + s.B1[i] @ self.K[j], Cc[i] + Dc[i] @ self.K[j], P[k], g)

        blocks = []  # (constraint, ((i, j, k), w) terms, rate vertex d)
        for cond in _relax.conditions(self.relaxation, r, 3):
            base = _relax.weighted(cond, blk)
            for d in self.vertices:
                con = -(base + _fl.rate_expr(P, d, qc)) - eps * np.eye(n + qc) >> 0
                blocks.append((con, cond.terms, d))
        prob = cp.Problem(cp.Minimize(g), [trace, *(gr[0] for gr in grams), *(b[0] for b in blocks)])
        assert prob.is_dpp()
        self._chan[c] = {"problem": prob, "X": P, "Z": Z, "g": g, "trace": trace, "grams": grams,
                         "blocks": blocks, "B2": B2c, "C": Cc, "D": Dc}

    def _solve_md(self, c, K, Ks, d, info) -> ChannelGradient:
        """`_solve_channel` for the P form: d gamma / dK_j = sum_c sum_t w_t 2 (B1_i' P_k L11^c
        + D_i' L21^c); stationarity in P_k: sum_c [sum_t w_t (Acl_t L11^c + L11^c Acl_t')
        + d_k L11^c] = sum_(i,k) (W21 B2_i' + B2_i W21' + W22) over the G_ik duals."""
        s, sc, n = self.ssys, self.scaling, self.sys.n
        g = float(d["g"].value)
        Ps = np.stack([np.asarray(x.value, float) for x in d["X"]])
        Ps = 0.5 * (Ps + np.swapaxes(Ps, 1, 2))
        Zv = np.asarray(d["Z"].value, float)
        B2c, Cc, Dc = d["B2"], d["C"], d["D"]
        qc, pc = Cc.shape[1], B2c.shape[2]
        grad_s = np.zeros_like(Ks)
        comp, st_g = 0.0, 1.0
        dLdP = np.zeros_like(Ps)
        for con, terms, dv in d["blocks"]:
            Lam = np.asarray(con.dual_value, float)
            Lam = 0.5 * (Lam + Lam.T)
            L11, L21, L22 = Lam[:n, :n], Lam[n:, :n], Lam[n:, n:]
            blk = _fl.rate_num(Ps, dv, qc)
            for (i, j, k), w in terms:
                Acl, Ccl = s.A[i] + s.B1[i] @ Ks[j], Cc[i] + Dc[i] @ Ks[j]
                grad_s[j] += w * 2.0 * (s.B1[i].T @ Ps[k] @ L11 + Dc[i].T @ L21)
                dLdP[k] += w * (Acl @ L11 + L11 @ Acl.T)
                blk = blk + w * _fl.block_num(Acl, Ccl, Ps[k], g)
            dLdP += np.asarray(dv, float)[:, None, None] * L11[None]
            st_g -= float(np.trace(L22))
            comp += abs(float(np.sum(Lam * (-blk - self.eps * np.eye(Lam.shape[0])))))
        Wsum = np.zeros_like(Ps)
        for con, i, k in d["grams"]:
            W = np.asarray(con.dual_value, float)
            W = 0.5 * (W + W.T)
            W21, W22 = W[pc:, :pc], W[pc:, pc:]
            Wsum[k] += W21 @ B2c[i].T + B2c[i] @ W21.T + W22
            slack = _fl.gram_num(Ps[k], B2c[i], Zv) - self.eps * np.eye(W.shape[0])
            comp += abs(float(np.sum(W * slack)))
        return self._result(c, K, d, info, g, _fl.unscale_p(Ps, sc.t), Zv, grad_s, comp, st_g, dLdP, Wsum)

    def solve(self, K) -> dict[str, ChannelGradient]:
        """{channel: ChannelGradient} at the gains K "r m n" (unscaled). Raises DesignError
        when a channel's SDP returns no point (e.g. a pair loop A_i + B1_i K_j is not
        Hurwitz: no X exists)."""
        sys, sc = self.sys, self.scaling
        K = check_rule_gains(sys, K)
        Ks = K / sc.tu[None, :, None] * sc.t[None, None, :]
        for j in range(sys.r):
            self.K[j].value = Ks[j]
        out = {}
        for c in self.channels:
            out[c] = self._solve_channel(c, K, Ks)
        return out

    def _solve_channel(self, c, K, Ks) -> ChannelGradient:
        d = self._chan[c]
        prob = d["problem"]
        info = self.dual.solve(prob, f"analysis of fixed gains, channel {c}")
        if self.md:
            return self._solve_md(c, K, Ks, d, info)
        s, sc = self.ssys, self.scaling
        n = self.sys.n
        g = float(d["g"].value)
        Xs = np.stack([np.asarray(x.value, float) for x in d["X"]])
        Xs = 0.5 * (Xs + np.swapaxes(Xs, 1, 2))
        Zv = np.asarray(d["Z"].value, float)
        B2c, Cc, Dc = d["B2"], d["C"], d["D"]
        grad_s = np.zeros_like(Ks)
        comp, st_g = 0.0, 1.0
        dLdX = np.zeros_like(Xs)
        for con, terms in d["blocks"]:
            Lam = np.asarray(con.dual_value, float)
            Lam = 0.5 * (Lam + Lam.T)
            L11, L21, L22 = Lam[:n, :n], Lam[n:, :n], Lam[n:, n:]
            blk = 0.0
            for (i, j, k), w in terms:
                Acl, Ccl = s.A[i] + s.B1[i] @ Ks[j], Cc[i] + Dc[i] @ Ks[j]
                grad_s[j] += w * 2.0 * (s.B1[i].T @ L11 + Dc[i].T @ L21) @ Xs[k]
                M = w * 2.0 * (Acl.T @ L11 + Ccl.T @ L21)
                dLdX[k] += 0.5 * (M + M.T)
                blk = blk + w * lmi.analysis_num(Acl, Ccl, Xs[k], g)
            st_g -= float(np.trace(L22))
            slack = -blk - self.eps * np.eye(Lam.shape[0])
            comp += abs(float(np.sum(Lam * slack)))
        Wsum = np.zeros_like(Xs)
        for i, con in enumerate(d["grams"]):
            k = i if self.pd else 0
            W = np.asarray(con.dual_value, float)
            Wsum[k] += 0.5 * (W[:n, :n] + W[:n, :n].T)
            slack = lmi.gram_num(Xs[k], B2c[i], Zv) - self.eps * np.eye(W.shape[0])
            comp += abs(float(np.sum(W * slack)))
        return self._result(c, K, d, info, g, sc.unscale_x(Xs if self.pd else Xs[0]), Zv, grad_s, comp, st_g,
                            dLdX, Wsum)

    def _result(self, c, K, d, info, g, X, Zv, grad_s, comp, st_g, dLdX, Wsum) -> ChannelGradient:
        """The KKT record and the ChannelGradient of channel c, from the sums both Lyapunov
        forms accumulate: grad_s (d gamma / dK in the scaled coordinates), the
        complementarity comp so far (the trace constraint's is added here), st_g = 1 - sum
        tr L22, and the stationarity in X (dLdX against the Gram duals' Wsum). X: the
        returned (unscaled) Lyapunov variable of the channel."""
        sc = self.scaling
        nu = float(np.asarray(d["trace"].dual_value))
        comp += abs(nu * (1.0 - float(np.trace(Zv))))
        st_X = float(np.linalg.norm(dLdX - Wsum) / max(np.linalg.norm(Wsum), np.linalg.norm(dLdX), 1e-300))
        grad = grad_s * sc.t[None, None, :] / sc.tu[None, :, None]
        main, gram, trz = analysis_margins(self.sys, K, {c: X}, {c: Zv}, {c: g}, self.relaxation, self.lyapunov)[c]
        kkt = {"complementarity": comp / max(abs(g), 1e-300), "stationarity_gamma": abs(st_g),
               "stationarity_X": st_X, "dual_margin": dual_psd_margin(d["problem"]), "lmi_margin": float(main),
               "gram_margin": float(gram)}
        return ChannelGradient(
            name=c, gamma=g, grad=grad, X=X, Z=Zv, trace_Z=float(trz), status=info["status"],
            iterations=info["iterations"], solve_seconds=info["solve_seconds"], kkt=kkt)


def certified_gamma(model, K, channels=None, *, relaxation: AbstractRelaxation = EVERY_PAIR,
                    lyapunov: AbstractLyapunov = COMMON, scaling="auto", eps: float = EPS,
                    solver=None) -> dict[str, ChannelGradient]:
    """Each channel's analysis-SDP gamma(K) and d gamma / dK "r m n" (module docstring).

    K "r m n": the fixed PDC gains (unscaled). channels: default all of the model's.
    Returns {channel: ChannelGradient} (`.gamma`, `.grad`, `.kkt`). For repeated calls on
    one model (an optimizer, finite differences) build a `GammaAnalysis` once and call its
    `solve`: the SDP is compiled once (DPP) and re-solved."""
    return GammaAnalysis(model, channels, relaxation=relaxation, lyapunov=lyapunov, scaling=scaling, eps=eps,
                         solver=solver).solve(K)
