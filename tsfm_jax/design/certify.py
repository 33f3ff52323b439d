"""A-posteriori certificates on returned numbers, and the analysis LMI for fixed gains.

Tolerances (documented once, here):
- LMI blocks: the definiteness margin (lmi.definiteness_margin, an exact power-of-two
  congruence of the unscaled block) must be > 0.
- H2: every frozen closed loop must be Hurwitz and its squared H2 norm (controllability
  Gramian from scipy.linalg.solve_continuous_lyapunov, on an exact power-of-two balancing
  of A_cl) must satisfy h2sq <= gamma * (1 + H2_RTOL), H2_RTOL = 1e-6 (well above the
  Lyapunov solve's rounding, well below any design-relevant difference).
- trace(Z_psi) <= 1 (eq. (35)) is accepted up to 1 + H2_RTOL: scaling (X, G, Y) by
  t = trace(Z) turns any point with the strict LMIs into one with trace 1 and gamma t
  (a congruence of eqs. (31)/(33)), so the LMIs certify gamma * max(trace Z, 1), recorded
  as "lmi_gamma", which is within the same relative tolerance as the H2 check.
- Lemma 3: the m smallest singular values of A_j + B1_j K_j - lam I, relative to
  max(||.||_2, 1), are <= LAM_RTOL = 1e-7 and the (m+1)-th is not.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np
import scipy.linalg

from . import lmi
from ._errors import DesignError
from ._system import System, as_system, check_lam, check_rule_gains
from .eigenstructure import lam_multiplicity
from .h2 import _FAIL, _SOLVERS, EPS, SOLVER_OPTIONS, solver_name
from .scaling import balance, compute_scaling

H2_RTOL = 1e-6
LAM_RTOL = 1e-7
#: relative increase of a fixed-gain gamma (certify_gains) when its minimizer misses the
#: LMI margins: the point is re-solved as a feasibility problem at gamma (1 + BACKOFF)
BACKOFF = 1e-3


def h2_squared(Acl, B2, Ccl) -> float:
    """Squared H2 norm of (Acl "n n", B2 "n p", Ccl "q n") (no feedthrough); inf if Acl is
    not Hurwitz. trace(Ccl Wc Ccl') with Acl Wc + Wc Acl' + B2 B2' = 0."""
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        return float("inf")
    Ab, sc = balance(Acl)
    Bb = B2 / sc[:, None]
    Cb = Ccl * sc[None, :]
    W = scipy.linalg.solve_continuous_lyapunov(Ab, -Bb @ Bb.T)
    return float(np.trace(Cb @ W @ Cb.T))


def membership_grid(r: int, n_random: int = 32, seed: int = 0) -> np.ndarray:
    """Frozen memberships h "k r" for the blended check: the r vertices, all pairwise
    midpoints, the centroid and `n_random` Dirichlet(1) samples (fixed seed)."""
    pts = [np.eye(r)[i] for i in range(r)]
    for i in range(r):
        for j in range(i + 1, r):
            h = np.zeros(r)
            h[i] = h[j] = 0.5
            pts.append(h)
    pts.append(np.full(r, 1.0 / r))
    if r > 1 and n_random:
        pts.extend(np.random.default_rng(seed).dirichlet(np.ones(r), size=n_random))
    return np.asarray(pts)


def blended_loop(sys: System, K, h, channel: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A(h) + B1(h) K(h), B2(h), C(h) + D(h) K(h)) of `channel` with the memberships
    frozen at h "r" (PDC, eq. (6)): the blended closed loop the certificates check."""
    B2c, Cc, Dc = sys.channel(channel)

    def bl(M):
        return np.einsum("r,rab->ab", h, M)

    Kh = bl(K)
    return bl(sys.A) + bl(sys.B1) @ Kh, bl(B2c), bl(Cc) + bl(Dc) @ Kh


def h2_checks(sys: System, K, gamma: dict, n_random: int = 32) -> dict:
    """True squared H2 norm of every frozen pair (i, j) closed loop
    (A_i + B1_i K_j, B2_i, C_i + D_i K_j) and of the blended loop on membership_grid,
    per channel, against gamma[channel]."""
    r = sys.r
    out = {}
    grid = membership_grid(r, n_random)
    for c, g in gamma.items():
        B2c, Cc, Dc = sys.channel(c)
        pair = np.zeros((r, r))
        for i in range(r):
            for j in range(r):
                pair[i, j] = h2_squared(sys.A[i] + sys.B1[i] @ K[j], B2c[i], Cc[i] + Dc[i] @ K[j])
        blend = [h2_squared(*blended_loop(sys, K, h, c)) for h in grid]
        worst_pair, worst_blend = float(pair.max()), float(max(blend))
        worst = max(worst_pair, worst_blend)
        out[c] = {
            "gamma": float(g), "worst_pair": worst_pair, "worst_blend": worst_blend,
            "pair_h2sq": pair.tolist(), "n_grid": len(grid),
            "ok": bool(np.isfinite(worst) and worst <= g * (1 + H2_RTOL)),
        }
    return out


def eig_checks(sys: System, K, lam: float) -> dict:
    """Lemma 3 on each rule's own loop A_j + B1_j K_j (not cross pairs, not the blend)."""
    per = [lam_multiplicity(sys.A[j] + sys.B1[j] @ K[j], lam, sys.m, LAM_RTOL)
           for j in range(sys.r)]
    return {"per_rule": per, "max_residual": max(p["residual"] for p in per),
            "min_gap": min(p["gap"] for p in per), "ok": all(p["ok"] for p in per)}


def stability_checks(sys: System, K) -> dict:
    """Spectral abscissa of every pair loop A_i + B1_i K_j."""
    ab = [[float(np.max(np.linalg.eigvals(sys.A[i] + sys.B1[i] @ K[j]).real))
           for j in range(sys.r)] for i in range(sys.r)]
    worst = max(max(a) for a in ab)
    return {"max_real_part": worst, "ok": bool(worst < 0)}


def lmi_checks(sys: System, form: str, G, Y, K, X: dict, Z: dict, gamma: dict,
               relaxed: bool = False) -> dict:
    """Definiteness margins of every LMI block of the design on the unscaled returned point:
    eq. (33) (form "dilated") or form (b) (form "common", all pairs), eq. (34) (fixed) and
    trace(Z_psi) <= 1 (eq. (35))."""
    r = sys.r
    out = {}
    for c, g in gamma.items():
        B2c, Cc, Dc = sys.channel(c)
        Xc, Zc = X[c], Z[c]
        m_main = np.inf
        for j in range(r):
            for i in range(r):
                if form == "dilated":
                    Phi = lmi.dilated_num(sys.A[i], sys.B1[i], Cc[i], Dc[i], G[j], Y[j], Xc, g)
                elif relaxed:  # Phi_ii < 0 and Phi_ij + Phi_ji < 0 (i < j), as solved
                    if i > j:
                        continue
                    Phi = lmi.common_num(sys.A[i], sys.B1[i], Cc[i], Dc[i], K[j], Xc, g)
                    if i != j:
                        Phi = Phi + lmi.common_num(sys.A[j], sys.B1[j], Cc[j], Dc[j], K[i], Xc, g)
                else:
                    Phi = lmi.common_num(sys.A[i], sys.B1[i], Cc[i], Dc[i], K[j], Xc, g)
                m_main = min(m_main, lmi.definiteness_margin(-Phi))
        m_gram = min(lmi.definiteness_margin(lmi.gram_num(Xc, B2c[i], Zc)) for i in range(r))
        tr = float(np.trace(Zc))
        out[c] = {"main_margin": float(m_main), "gram_margin": float(m_gram),
                  "trace_Z": tr, "lmi_gamma": float(g) * max(tr, 1.0),
                  "ok": bool(m_main > 0 and m_gram > 0 and tr <= 1 + H2_RTOL)}
    return out


def certify_analysis(sys: System, K, X: dict, Z: dict, gamma: dict, relaxed: bool = False) -> dict:
    """LMI margins of the analysis form (b) with fixed K: all ordered pairs, or (relaxed)
    Phi_ii and Phi_ij + Phi_ji for i < j, as solved."""
    out = {}
    r = sys.r

    def phi(c, i, j, g):
        _, Cc, Dc = sys.channel(c)
        return lmi.analysis_num(sys.A[i] + sys.B1[i] @ K[j], Cc[i] + Dc[i] @ K[j], X[c], g)

    for c, g in gamma.items():
        B2c, _, _ = sys.channel(c)
        if relaxed:
            blocks = [phi(c, i, i, g) for i in range(r)] + \
                [phi(c, i, j, g) + phi(c, j, i, g) for i in range(r) for j in range(i + 1, r)]
        else:
            blocks = [phi(c, i, j, g) for i in range(r) for j in range(r)]
        m_main = min(lmi.definiteness_margin(-b) for b in blocks)
        m_gram = min(lmi.definiteness_margin(lmi.gram_num(X[c], B2c[i], Z[c])) for i in range(sys.r))
        tr = float(np.trace(Z[c]))
        out[c] = {"main_margin": float(m_main), "gram_margin": float(m_gram), "trace_Z": tr,
                  "lmi_gamma": float(g) * max(tr, 1.0),
                  "ok": bool(m_main > 0 and m_gram > 0 and tr <= 1 + H2_RTOL)}
    return out


def certify_gains(model, K, channels=None, *, lam: float | None = None,
                  solver: str = "clarabel", relaxed: bool = False, scaling="auto",
                  eps: float = EPS, n_random: int = 32, return_x: bool = False, **solver_opts):
    """Certified H2 bound per channel for FIXED gains K "r m n" (analysis LMI, form (b)).

    For each channel psi (default: all of the model's channels), minimize gamma_psi over a
    common X_psi > 0, Z_psi subject to, for all ordered pairs (i, j),
    [[Acl_ij X + X Acl_ij', X Ccl_ij'], [Ccl_ij X, -gamma I]] < 0 with
    Acl_ij = A_i + B1_i K_j, Ccl_ij = C_i + D_i K_j, and [[Z, B2_i'], [B2_i, X]] > 0,
    trace(Z) < 1 (eqs. (29)-(31); `relaxed=True`: Phi_ii and Phi_ij + Phi_ji instead).

    Returns (gamma: dict[str, float], verified: bool, checks: dict). `verified` is True
    only if every LMI margin is positive on the returned (unscaled) X, Z, every frozen pair
    and grid-blended loop has true squared H2 norm <= gamma (1 + H2_RTOL), and (if `lam`
    is given) lam is an eigenvalue of each A_j + B1_j K_j of geometric multiplicity m.
    Raises DesignError if an analysis SDP is infeasible (e.g. a pair loop is unstable).
    return_x=True: also return X (channel -> "n n", unscaled), the Lyapunov matrices of
    the certificate, as a fourth item.
    """
    t0 = time.perf_counter()
    sys = as_system(model)
    solver = solver_name(solver)
    K = check_rule_gains(sys, K)
    if lam is not None:
        lam = check_lam(lam)
    if channels is None:
        channels = tuple(sys.channels)
    elif isinstance(channels, str):
        channels = (channels,)
    for c in channels:
        if c not in sys.channels:
            raise ValueError(f"channels: no channel named {c!r}; the model has "
                             f"{tuple(sys.channels)}")
    sc = compute_scaling(sys, scaling)
    ss = sc.apply(sys)
    Ks = K / sc.tu[None, :, None] * sc.t[None, None, :]
    gamma, X, Z, status = {}, {}, {}, {}
    opts = dict(SOLVER_OPTIONS[solver])
    opts.update(solver_opts)
    n, r = sys.n, sys.r
    for c in channels:
        B2c, Cc, Dc = ss.channel(c)
        pc, qc = B2c.shape[2], Cc.shape[1]
        Xv = cp.Variable((n, n), symmetric=True)
        Zv = cp.Variable((pc, pc), symmetric=True)
        g = cp.Variable()
        cons = [cp.trace(Zv) <= 1]
        for i in range(r):
            # eq. (34) (erratum fixed): [[X, B2_i], [B2_i', Z]] > 0, as in the design SDP
            cons.append(lmi.gram_expr(Xv, B2c[i], Zv) - eps * np.eye(n + pc) >> 0)
        for i in range(r):
            for j in range(r):
                if relaxed and i > j:
                    continue
                Acl = ss.A[i] + ss.B1[i] @ Ks[j]
                Ccl = Cc[i] + Dc[i] @ Ks[j]
                if relaxed and i != j:
                    Acl = Acl + ss.A[j] + ss.B1[j] @ Ks[i]
                    Ccl = Ccl + Cc[j] + Dc[j] @ Ks[i]
                    blk = lmi.analysis_expr(Acl, Ccl, Xv, 2 * g)
                else:
                    blk = lmi.analysis_expr(Acl, Ccl, Xv, g)
                cons.append(-blk - eps * np.eye(n + qc) >> 0)
        prob = cp.Problem(cp.Minimize(g), cons)
        try:
            prob.solve(solver=_SOLVERS[solver], **opts)
            st = prob.status
        except cp.error.SolverError as e:
            st = f"solver_error: {e}"
        status[c] = str(st)
        if st in _FAIL or g.value is None:
            spec = f"analysis of fixed gains, channel {c}"
            raise DesignError(f"{'infeasible' if 'infeasible' in str(st) else 'no solution'}: "
                              f"{spec} (cvxpy status {st!r}, solver {solver})",
                              status=str(st), spec=spec)
        gamma[c] = float(g.value)
        X[c] = sc.unscale_x(np.asarray(Xv.value))
        Z[c] = np.asarray(Zv.value)
        if not certify_analysis(sys, K, {c: X[c]}, {c: Z[c]}, {c: gamma[c]}, relaxed)[c]["ok"]:
            # the minimizer sits on the boundary of the LMI set, where an inaccurate solver
            # point can miss the margins by rounding: back off to gamma (1 + BACKOFF) and ask
            # for any feasible (interior-point: central) X, Z; the larger gamma is reported
            g_back = gamma[c] * (1 + BACKOFF)
            back = cp.Problem(cp.Minimize(0), cons + [g == g_back])
            try:
                back.solve(solver=_SOLVERS[solver], **opts)
                st_back = str(back.status)
            except cp.error.SolverError as e:
                st_back = f"solver_error: {e}"
            status[c] = f"{status[c]}; backoff to gamma (1 + {BACKOFF:g}): {st_back}"
            if Xv.value is not None and back.status not in _FAIL:
                gamma[c] = g_back
                X[c] = sc.unscale_x(np.asarray(Xv.value))
                Z[c] = np.asarray(Zv.value)
    checks = {
        "lmi": certify_analysis(sys, K, X, Z, gamma, relaxed),
        "h2": h2_checks(sys, K, gamma, n_random),
        "stability": stability_checks(sys, K),
        "status": status,
    }
    if lam is not None:
        checks["eig"] = eig_checks(sys, K, lam)
    verified = all(v["ok"] for v in checks["lmi"].values()) and \
        all(v["ok"] for v in checks["h2"].values()) and checks["stability"]["ok"] and \
        (lam is None or checks["eig"]["ok"])
    checks["verified"] = bool(verified)
    checks["seconds"] = time.perf_counter() - t0
    if return_x:
        return gamma, bool(verified), checks, X
    return gamma, bool(verified), checks


def certify_design(sys: System, form: str, K, G, Y, X, Z, gamma, lam, *, structured=True,
                   relaxed: bool = False, n_random: int = 32) -> tuple[bool, dict]:
    """All a-posteriori checks of a design point (unscaled): LMI margins, Lemma 3 (when
    structured), stability of every pair, true H2 <= gamma for pairs and blended grid."""
    checks = {
        "lmi": lmi_checks(sys, form, G, Y, K, X, Z, gamma, relaxed),
        "h2": h2_checks(sys, K, gamma, n_random),
        "stability": stability_checks(sys, K),
        "cond_G": [float(np.linalg.cond(G[j])) for j in range(sys.r)],
    }
    ok = all(v["ok"] for v in checks["lmi"].values()) and \
        all(v["ok"] for v in checks["h2"].values()) and checks["stability"]["ok"]
    if structured:
        checks["eig"] = eig_checks(sys, K, lam)
        ok = ok and checks["eig"]["ok"]
    elif lam is not None:
        checks["eig"] = eig_checks(sys, K, lam)
        checks["eig"]["required"] = False
    checks["tolerances"] = {"h2_rtol": H2_RTOL, "lam_rtol": LAM_RTOL,
                            "lmi": "definiteness margin > 0 after exact power-of-two congruence"}
    checks["verified"] = bool(ok)
    return bool(ok), checks
