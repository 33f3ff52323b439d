"""Ref. [30]'s gain design, reconstructed: a PDC state feedback from an H-infinity LMI.

The paper compares against ref. [30] (Li, Yu, Hilton, Liu, IEEE TIE 60(8), 2013), which
designs T-S fuzzy gains u = sum h_j K_j x from a bounded-real-lemma LMI and adds an
(integral-type, adaptive) sliding mode term. The paper gives neither [30]'s matrices nor
its LMIs, so this is a RECONSTRUCTION: the textbook PDC H-infinity synthesis with a
common Lyapunov matrix (X > 0, Y_j = K_j X) and Tanaka's relaxation

    Phi_ii < 0,  Phi_ij + Phi_ji < 0 (i < j),
    Phi_ij = [[He(A_i X + B1_i Y_j), B2_i, (C_i X + D_i Y_j)'],
              [B2_i', -g I, 0], [C_i X + D_i Y_j, 0, -g I]],

which certifies ||T_wz||_inf < g for every membership. Channels: minimize g on the
objective channel, with other channels' H-infinity gains bounded. NumPy + cvxpy only.
The returned point goes through the design layer's one certify path
(`tsfm_jax.synthesis.certificate`, norm "hinf"): the margins of every relaxed block, on the
unscaled point with Y_j := K_j X (the gains the law uses), and the H-infinity norm
(Hamiltonian bisection) and spectral abscissa of the blended loop on the membership grid
(rule vertices, pairwise midpoints, centroid, random memberships; the relaxation certifies
blends, not cross pairs).
"""

from __future__ import annotations

import dataclasses
import time

import cvxpy as cp
import numpy as np

from ..core.relaxation import Tanaka
from ..synthesis import (
    AbstractSDPSolver,
    Auto,
    Certificate,
    CertifiedRecord,
    DesignError,
    as_solver,
    as_system,
    certificate,
    check_channels,
    compute_scaling,
    definiteness_margin,
)


@dataclasses.dataclass(frozen=True)
class HinfDesign(CertifiedRecord):
    """K (r,m,n) PDC gains; X "n n": the common Lyapunov matrix (unscaled); certificate:
    the a-posteriori checks (norm "hinf": LMI margins, blended-grid H-infinity norms and
    abscissae; `verified` derived from it).

    g: channel -> the H-infinity level (NOT squared); worst: channel -> the largest
    H-infinity norm of the blended loops checked (infinite if one is not Hurwitz)."""

    K: np.ndarray
    X: np.ndarray
    certificate: Certificate
    seconds: float

    @property
    def g(self) -> dict[str, float]:
        return self.certificate.gamma

    @property
    def worst(self) -> dict[str, float]:
        return {c: ch.worst_blend for c, ch in self.certificate.channels.items()}


def brl_block(Ai, B1i, B2i, Ci, Di, Kj, X, g) -> np.ndarray:
    """Phi_ij of the module docstring with Y_j = K_j X, as a symmetric NumPy matrix (< 0)."""
    AX = (Ai + B1i @ Kj) @ X
    CX = (Ci + Di @ Kj) @ X
    p, q = B2i.shape[1], Ci.shape[0]
    return np.block([[AX + AX.T, B2i, CX.T], [B2i.T, -g * np.eye(p), np.zeros((p, q))],
                     [CX, np.zeros((q, p)), -g * np.eye(q)]])


def brl_margin(sys, K, X, channel: str, g: float) -> float:
    """Smallest definiteness margin of -(Phi_ii) and -(Phi_ij + Phi_ji), i < j (as solved)."""
    B2, C, D = sys.channel(channel)
    out = np.inf
    for i in range(sys.r):
        for j in range(i, sys.r):
            M = brl_block(sys.A[i], sys.B1[i], B2[i], C[i], D[i], K[j], X, g)
            if i != j:
                M = M + brl_block(sys.A[j], sys.B1[j], B2[j], C[j], D[j], K[i], X, g)
            out = min(out, definiteness_margin(-M))
    return float(out)


def hinf_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float = 1e-9) -> float:
    """||C (sI - A)^-1 B||_inf for Hurwitz A (no feedthrough), by Hamiltonian bisection
    (Boyd-Balakrishnan-Kabamba): g > norm iff the Hamiltonian has no imaginary eigenvalue."""
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return float("inf")
    w = np.logspace(-3, 4, 200)
    n = A.shape[0]
    lo = max(np.linalg.norm(C @ np.linalg.solve(1j * wk * np.eye(n) - A, B), 2) for wk in w)
    lo = max(lo, np.linalg.norm(C @ np.linalg.solve(-A, B), 2))
    hi = 2.0 * lo + 1e-12

    def has_imag(g):
        H = np.block([[A, B @ B.T / g**2], [-C.T @ C, -A.T]])
        ev = np.linalg.eigvals(H)
        return bool(np.any(np.abs(ev.real) < 1e-8 * max(1.0, np.abs(ev).max())))

    while has_imag(hi):
        lo, hi = hi, 2.0 * hi
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if has_imag(mid):
            lo = mid
        else:
            hi = mid
    return hi


def hinf_pdc(model, objective: str, bounds: dict[str, float] | None = None, *,
             solver: AbstractSDPSolver = Auto(), scaling="auto", n_check: int = 64,
             pole_radius: float | None = None) -> HinfDesign:
    """Minimize the H-infinity bound of channel `objective` with `bounds` (channel ->
    H-infinity level) on the others. Raises `DesignError` when infeasible.

    solver: an `AbstractSDPSolver` (default `Auto()`: by the SDP's PSD cone dimension, the
    other solver when the first returns no point).

    pole_radius: if given, also place the poles of every blended loop in the disk |s| < R
    (Chilali-Gahinet disk region with the same common X: [[-R X, A X + B1 Y], [., -R X]] < 0,
    relaxed like the H-infinity blocks). Without it the H-infinity optimum of a channel with
    no input weight drives some gain entries to ~1e6 (fast modes the channel does not see),
    and the loop is too stiff to simulate.
    """
    if pole_radius is not None and not (np.isfinite(pole_radius) and pole_radius > 0):
        raise ValueError(f"pole_radius: must be finite and > 0, got {pole_radius}")
    sys = as_system(model)
    channels, bounds = check_channels(sys, (objective,), bounds or {})
    solver = as_solver(solver)
    sc = compute_scaling(sys, scaling)
    s = sc.apply(sys)
    r, n, m = s.r, s.n, s.m
    t0 = time.perf_counter()
    X = cp.Variable((n, n), symmetric=True)
    Y = [cp.Variable((m, n)) for _ in range(r)]
    g = {name: cp.Variable(nonneg=True) for name in channels}
    cons = [X >> 1e-6 * np.eye(n)]
    names = list(channels) + [b for b in bounds if b not in channels]
    for name in names:
        B2, C, D = s.channel(name)
        gam = g[name] if name in g else float(bounds[name])
        p, q = B2.shape[2], C.shape[1]

        def phi(i, j, B2=B2, C=C, D=D, gam=gam, p=p, q=q):
            AXB = s.A[i] @ X + s.B1[i] @ Y[j]
            CD = C[i] @ X + D[i] @ Y[j]
            return cp.bmat([
                [AXB + AXB.T, B2[i], CD.T],
                [B2[i].T, -gam * np.eye(p), np.zeros((p, q))],
                [CD, np.zeros((q, p)), -gam * np.eye(q)],
            ])

        size = n + p + q
        for i in range(r):
            for j in range(i, r):
                M = phi(i, i) if i == j else phi(i, j) + phi(j, i)
                M = 0.5 * (M + M.T)
                cons.append(M << -1e-7 * np.eye(size))
        if name in bounds and name in g:
            cons.append(g[name] <= float(bounds[name]))
    if pole_radius is not None:
        R = float(pole_radius)

        def disk(i, j):
            AXB = s.A[i] @ X + s.B1[i] @ Y[j]
            return cp.bmat([[-R * X, AXB], [AXB.T, -R * X]])

        for i in range(r):
            for j in range(i, r):
                M = disk(i, i) if i == j else disk(i, j) + disk(j, i)
                cons.append(0.5 * (M + M.T) << -1e-7 * np.eye(2 * n))
    spec = f"minimize channel {objective}" + "".join(f", channel {k} bounded by {v}" for k, v in bounds.items())
    prob = cp.Problem(cp.Minimize(g[objective]), cons)
    outcome = solver.solve(prob, f"H-infinity PDC design, {spec}", [X, *Y, *g.values()])
    Xs = X.value
    Ks = np.stack([Yj.value @ np.linalg.inv(Xs) for Yj in Y])
    K = Ks * sc.tu[None, :, None] / sc.t[None, None, :]
    Xu = Xs * sc.t[:, None] * sc.t[None, :]
    gv = {k: float(v.value) for k, v in g.items()}
    gv.update({k: float(v) for k, v in bounds.items() if k not in gv})
    margins = {name: (brl_margin(sys, K, Xu, name, gv[name]), None, None) for name in names}
    cert = certificate(sys, K, {name: gv[name] for name in names}, margins, outcome, bounds=bounds,
                       X={name: Xu for name in names}, pairs=False, relaxation=Tanaka(), norm="hinf", norm_fn=hinf_norm,
                       n_random=n_check)
    if not all(np.isfinite(ch.worst_blend) for ch in cert.channels.values()):
        # an inaccurate solver point whose gains do not even stabilize: report it as what
        # it is (an LMI at the feasibility boundary), not as a design
        raise DesignError(f"infeasible (numerically): H-infinity PDC design, {spec}; solver status "
                          f"{outcome.status!r} and the returned gains leave a blended loop unstable",
                          outcome.status, spec)
    return HinfDesign(K=K, X=Xu, certificate=cert, seconds=time.perf_counter() - t0)
