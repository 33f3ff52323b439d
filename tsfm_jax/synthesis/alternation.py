"""Alternating gain and Lyapunov steps on a structured design (docs/METHOD.md section 14,
"Alternating gain and Lyapunov steps"; `Specification.alternations`).

Lemma 3 as an affine set: with [M_j; N_j] the basis of null([A_j - lam I, B1_j]) (eq. (48)),
(A_j + B1_j K_j) M_j H_j = lam M_j H_j for an invertible H_j iff K_j M_j = N_j, i.e.

    K_j = N_j M_j^+ + Xi_j Q_j,    Q_j "n-m n" spanning the left null space of M_j,
                                   Xi_j "m n-m" free                      (`lemma3_affine`).

X-step: the gains fixed, the analysis LMI of the specification's class (`lyapunov`,
`relaxation`; certify.certify_gains' SDP, one per channel) gives X_psi (X_psi,k per rule for
`ParameterDependent()`), Z_psi and gamma_psi, with its a-posteriori certificate.
K-step: every X_psi fixed, the same LMIs

    [[Acl_ij X_k + X_k Acl_ij', X_k Ccl_ij'], [Ccl_ij X_k, -g_psi I]] (weighted by the relaxation) <= -eps I,
    Acl_ij = A_i + B1_i K_j,  Ccl_ij = C_i + D_i K_j,  K_j = N_j M_j^+ + Xi_j Q_j,

are affine in (Xi, g); minimize sum over the objective channels of g_psi with g_psi <= b_psi for
the bounded ones (eq. (34) does not contain K: the X-step's Z_psi stays feasible). The gains
of the X-step are feasible for the K-step and the K-step's X are feasible for the next X-step,
so the objective does not increase (up to solver accuracy; a round whose X-step certifies a
larger objective, or fails a clause the previous one passed, is not taken).
"""

from __future__ import annotations

import dataclasses
import time

import cvxpy as cp
import numpy as np
import scipy.linalg

from ..core.lyapunov import ParameterDependent
from . import _relax, lmi
from ._certificate import ANALYSIS_LMI, DESIGN_LMI, Certificate
from ._errors import DesignError
from ._gains import Gains
from ._result import Design
from ._system import System
from .certify import _certify_gains_with
from .eigenstructure import null_basis, structured_slack
from .h2 import EPS
from .scaling import compute_scaling
from .sliding import surface_record
from .solver import AbstractSDPSolver

#: the alternation stops when a round decreases the certified objective by less than this (relative)
RTOL = 1e-3
#: the relative slack of gamma at which the K-step's X is centred (centre_step), at first; a round
#: that is not taken divides it by SHRINK, and the alternation stops below MIN_SLACK
CENTRE, SHRINK, MIN_SLACK = 0.1, 4.0, 0.005


def lemma3_affine(M, N) -> tuple[np.ndarray, np.ndarray]:
    """(K0 "r m n", Q "r n-m n") with {K : K_j M_j = N_j} = {K0_j + Xi_j Q_j}: K0_j = N_j M_j^+,
    Q_j orthonormal rows spanning the left null space of M_j "n m" (full column rank)."""
    M, N = np.asarray(M, float), np.asarray(N, float)
    K0 = N @ np.linalg.pinv(M)
    Q = np.stack([scipy.linalg.null_space(Mj.T).T for Mj in M])
    return K0, Q


def _neg_conditions(ss: System, c: str, K, X, g, relaxation, lyapunov) -> list:
    """-sum_t w_t Phi_t of every condition of `relaxation` for `lyapunov` on channel c of the
    scaled data `ss`: Phi_ij(X_k) = lmi.analysis_expr(A_i + B1_i K_j, C_i + D_i K_j, X_k, g),
    K per rule (arrays or cvxpy expressions), X "n n" (X_k "r n n" or a list per rule for
    `ParameterDependent`), g a number or a variable; each block is built once (the
    conditions of a Polya relaxation repeat them)."""
    _, Cc, Dc = ss.channel(c)
    pd = isinstance(lyapunov, ParameterDependent)
    cache = {}

    def phi(idx):
        if idx not in cache:
            i, j = idx[0], idx[1]
            cache[idx] = lmi.analysis_expr(ss.A[i] + ss.B1[i] @ K[j], Cc[i] + Dc[i] @ K[j], X[idx[2]] if pd else X, g)
        return cache[idx]

    return [-_relax.weighted(cond, phi) for cond in _relax.conditions(relaxation, ss.r, _relax.lyapunov_q(lyapunov))]


def k_step(ss: System, K0, Q, X: dict, objective: tuple[str, ...], bounds: dict, relaxation, lyapunov,
           eps: float, solver: AbstractSDPSolver):
    """The K-step (module docstring) in the scaled data `ss`: X {channel: "n n" or "r n n"}
    fixed (scaled), K_j = K0_j + Xi_j Q_j. -> (K "r m n" scaled, {channel: g}, SolverOutcome).
    Raises DesignError when the solver returns no point."""
    r, m = ss.r, ss.m
    Xi = [cp.Variable((m, Q[j].shape[0]), name=f"Xi_{j}") for j in range(r)]
    K = [K0[j] + Xi[j] @ Q[j] for j in range(r)]
    g = {c: cp.Variable(name=f"g_{c}") for c in tuple(objective) + tuple(bounds)}
    cons = []
    for c, gc in g.items():
        for blk in _neg_conditions(ss, c, K, X[c], gc, relaxation, lyapunov):
            cons.append(blk - eps * np.eye(blk.shape[0]) >> 0)
        if c in bounds:
            cons.append(gc <= float(bounds[c]))
    prob = cp.Problem(cp.Minimize(sum(g[c] for c in objective)), cons)
    out = solver.solve(prob, f"K-step of the alternation (X fixed; {relaxation}, {lyapunov})", [*Xi, *g.values()])
    Ks = np.stack([K0[j] + np.asarray(Xi[j].value) @ Q[j] for j in range(r)])
    return Ks, {c: float(v.value) for c, v in g.items()}, out


def centre_step(ss: System, Ks, gamma: dict, relaxation, lyapunov, eps: float, solver: AbstractSDPSolver,
                slack: float) -> dict:
    """The X the K-step holds fixed: for each channel, with the (scaled) gains Ks fixed and
    g = gamma (1 + slack), the X (X_k per rule) of the analysis LMIs that maximizes their
    smallest margin t (-Phi >= (eps + t) I, eq. (34) >= eps I, trace Z <= 1). At the X-step's
    minimizer the blocks are active and the K-step has no room; this X is interior, so the
    K-step can move K (and Ks itself stays feasible at gamma (1 + slack)). -> {channel: X scaled}."""
    r, n = ss.r, ss.n
    pd = isinstance(lyapunov, ParameterDependent)
    out = {}
    for c, gc in gamma.items():
        B2c, Cc, _ = ss.channel(c)
        pc, qc = B2c.shape[2], Cc.shape[1]
        Xv = [cp.Variable((n, n), symmetric=True) for _ in range(r if pd else 1)]
        Zv, t = cp.Variable((pc, pc), symmetric=True), cp.Variable()
        g = float(gc) * (1.0 + slack)
        cons = [cp.trace(Zv) <= 1, t <= 1.0]
        cons += [lmi.gram_expr(Xv[i if pd else 0], B2c[i], Zv) - eps * np.eye(n + pc) >> 0 for i in range(r)]
        for blk in _neg_conditions(ss, c, Ks, Xv if pd else Xv[0], g, relaxation, lyapunov):
            cons.append(blk - eps * np.eye(n + qc) - t * np.eye(n + qc) >> 0)
        solver.solve(cp.Problem(cp.Maximize(t), cons), f"centring X of channel {c} (gains fixed)", [t, *Xv])
        X = np.stack([np.asarray(x.value) for x in Xv])
        out[c] = X if pd else X[0]
    return out


def x_step(sys: System, K, spec, lam: float, solver: AbstractSDPSolver) -> Certificate:
    """The X-step: certify_gains' analysis SDP and certificate of K "r m n" (unscaled) for the
    resolved record `spec` (its channels, bounds, class, scaling, eps, blend samples; Lemma 3
    at lam a clause), with `solver`'s strategy (`Auto`: the other solver when not verified)."""
    kw = dict(channels=tuple(spec.objective), lam=lam, bounds=dict(spec.bounds), relaxation=spec.relaxation,
              lyapunov=spec.lyapunov, scaling=spec.scaling or "auto", eps=EPS if spec.eps is None else spec.eps,
              n_random=spec.blend_samples)
    q = _relax.lyapunov_q(spec.lyapunov)
    size = 0
    for c in spec.channels:
        B2c, Cc, _ = sys.channel(c)
        k, kg = sys.n + Cc.shape[1], sys.n + B2c.shape[2]
        size = max(size, spec.relaxation.n_conditions(sys.r, q) * k * (k + 1) // 2 + sys.r * kg * (kg + 1) // 2)
    cert, outcome = solver.run(lambda s: (c := _certify_gains_with(sys, K, solver=s, **kw), c.solver, c.reasons),
                               size)
    return cert if outcome is cert.solver else dataclasses.replace(cert, solver=outcome)


def _value(cert: Certificate, objective) -> float:
    return float(sum(cert.gamma[c] for c in objective))


def _round(t: int, cert: Certificate, objective, taken: bool, k_seconds: float, x_seconds: float) -> dict:
    """One round's record: the X-step's certified gammas, their loops' true worst over the blended grid."""
    return {"round": t, "gamma": dict(cert.gamma), "objective": _value(cert, objective), "verified": cert.verified,
            "worst_blend": {c: ch.worst_blend for c, ch in cert.channels.items()},
            "k_step_seconds": k_seconds, "x_step_seconds": x_seconds, "taken": taken}


def alternate(sys: System, d0: Design, lam: float, solver: AbstractSDPSolver, sliding_solver: AbstractSDPSolver,
              say=lambda _: None) -> Design:
    """Up to `d0.spec.alternations` rounds of X-step then K-step from the design `d0` (its
    recorded, resolved spec and its gains) -> the `Design` of the last gains taken: K, the
    sliding gains S recomputed from it, and the X-step's analysis certificate of those gains.
    Its Gains carry M, N and the completion H_j = I, L_j = Q_j', F_j = K_j L_j (so G_j =
    [M_j, Q_j'], Y_j = K_j G_j, K = Y G^-1: the structured parametrization of the returned K,
    not a point of eq. (33)). The record's extra["alternation"] lists every round."""
    spec = d0.spec
    t0 = time.perf_counter()
    sc = compute_scaling(sys, spec.scaling or "auto")
    ss = sc.apply(sys)
    eps = EPS if spec.eps is None else spec.eps
    K0s, Qs = lemma3_affine(*null_basis(ss.A, ss.B1, lam))
    obj, bounds = tuple(spec.objective), dict(spec.bounds)
    ts = time.perf_counter()
    cert = x_step(sys, d0.K, spec, lam, solver)
    K, value = np.asarray(d0.K, float), _value(cert, obj)
    rounds = [_round(0, cert, obj, True, 0.0, time.perf_counter() - ts)]
    say(f"alternation 0 (X-step of the design's gains): {value:.6g}" + ("" if cert.verified else ", NOT verified"))
    stopped, slack = f"{spec.alternations} rounds", CENTRE
    for t in range(1, spec.alternations + 1):
        tk = time.perf_counter()
        try:
            Ks_prev = K / sc.tu[None, :, None] * sc.t[None, None, :]
            Xs = centre_step(ss, Ks_prev, {c: cert.channels[c].solver_gamma for c in spec.channels},
                             spec.relaxation, spec.lyapunov, eps, solver, slack)
            Ks, _, _ = k_step(ss, K0s, Qs, Xs, obj, bounds, spec.relaxation, spec.lyapunov, eps, solver)
            Kn = Ks * sc.tu[None, :, None] / sc.t[None, None, :]
            tx = time.perf_counter()
            cn = x_step(sys, Kn, spec, lam, solver)
        except DesignError as e:
            rounds.append({"round": t, "slack": slack, "error": str(e), "taken": False,
                           "k_step_seconds": time.perf_counter() - tk, "x_step_seconds": 0.0})
            stopped = f"round {t}: no point ({e.status})"
            break
        vn = _value(cn, obj)
        taken = vn <= value and (cn.verified or not cert.verified)
        rounds.append({**_round(t, cn, obj, taken, tx - tk, time.perf_counter() - tx), "slack": slack})
        say(f"alternation {t}: {vn:.6g}" + ("" if cn.verified else ", NOT verified") + ("" if taken else ", not taken"))
        if not taken:  # the centred X was too far from the minimizer: centre closer
            slack /= SHRINK
            if slack < MIN_SLACK:
                stopped = f"round {t}: not taken at the smallest slack (objective {vn:.6g} against {value:.6g})"
                break
            continue
        decrease = (value - vn) / value if value > 0 else 0.0
        K, cert, value = Kn, cn, vn
        if decrease < RTOL:
            stopped = f"round {t}: relative decrease {decrease:.3g} < {RTOL:g}"
            break
    M, N = null_basis(sys.A, sys.B1, lam)
    L = np.stack([scipy.linalg.null_space(Mj.T) for Mj in M])
    H = np.broadcast_to(np.eye(sys.m), (sys.r, sys.m, sys.m)).copy()
    G, Y = structured_slack(M, N, H, L, K @ L)
    S, S_lmi, surfaces = surface_record(sys.A, sys.B1, K, lam, spec.lmi_surfaces, sliding_solver)
    cert = dataclasses.replace(cert, surfaces=surfaces)
    n_taken = sum(1 for x in rounds[1:] if x["taken"])
    record = dataclasses.replace(
        spec, text=f"{spec.text}; then {n_taken} alternation(s) of gain and Lyapunov steps ({spec.relaxation}, "
                   f"{spec.lyapunov}), gamma: {ANALYSIS_LMI}",
        extra={**spec.extra, "alternation": {
            "relaxation": str(spec.relaxation), "lyapunov": str(spec.lyapunov), "gamma_source": ANALYSIS_LMI,
            "start_gamma": dict(d0.gamma), "start_gamma_source": DESIGN_LMI, "start_verified": d0.verified,
            "rounds": rounds, "taken": n_taken, "stopped": stopped, "rtol": RTOL,
            "centre_slack": CENTRE}})
    seconds = {**d0.seconds, "alternation": time.perf_counter() - t0}
    seconds["total"] = seconds.get("total", 0.0) + seconds["alternation"]
    gains = Gains(lam=lam, K=K, S=S, S_lmi=S_lmi, G=G, Y=Y, M=M, N=N, H=H, L=L, F=K @ L)
    return Design(spec=record, gains=gains, certificate=cert, seconds=seconds)


__all__ = ["RTOL", "alternate", "k_step", "lemma3_affine", "x_step"]
