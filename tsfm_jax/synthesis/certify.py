"""The one certify path: a-posteriori checks on returned numbers -> `Certificate`
(_certificate.py), for the design SDP (`certify_design`), for fixed gains (`certify_gains`:
the analysis LMI, used by refinement's re-certification) and for the ref. [30] baseline
(`certificate` with norm "hinf"; baselines/hinf.py).

Tolerances (documented once, in _certificate.py): LMI blocks must have definiteness margin
> 0 (lmi.definiteness_margin, an exact power-of-two congruence of the unscaled block); true
norms (controllability Gramian from scipy.linalg.solve_continuous_lyapunov on an exact
power-of-two balancing of A_cl) <= gamma (1 + H2_RTOL); bounded channels' gamma <= bound
(1 + H2_RTOL); Lemma 3 by singular values relative to max(||.||_2, 1) <= LAM_RTOL.

The checks run on the gains the laws use: the dilated blocks (eq. (33)) are evaluated with
Y_j := K_j G_j (K the returned gains), not with the solver's Y_j, so whatever rounding
K = Y G^-1 introduced is inside the check.
"""

from __future__ import annotations

import dataclasses

import cvxpy as cp
import numpy as np
import scipy.linalg

from ..core.lyapunov import AbstractLyapunov, MembershipDependent, ParameterDependent
from ..core.relaxation import AbstractRelaxation
from . import _relax, fuzzy_lyapunov as _fl, lmi, peak as _peak, rates as _rates, region as _region
from ._certificate import (
    H2_RTOL as H2_RTOL,
    LAM_RTOL as LAM_RTOL,
    Certificate,
    ChannelCertificate,
    InputBoundCertificate,
    RuleLemma3,
)
from ._errors import DesignError
from ._relax import COMMON, EVERY_PAIR
from ._system import System, as_system, check_channels, check_lam, check_rule_gains
from .h2 import EPS
from .scaling import balance, compute_scaling
from .solver import AbstractSDPSolver, Auto, SolverOutcome, as_solver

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
    per channel, beside gamma[channel] (the verdict on them is `ChannelCertificate.reasons`)."""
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
        out[c] = {
            "gamma": float(g), "worst_pair": worst_pair, "worst_blend": worst_blend,
            "pair_h2sq": pair.tolist(), "n_grid": len(grid),
        }
    return out


def lam_residuals(A, B1, K, lam: float, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Lemma 3 test per rule (NumPy twin of refine.guards.lam_residuals): (m-th smallest,
    (m+1)-th smallest) singular value of A_j + B1_j K_j - lam I, both relative to
    max(||.||_2, 1). A "r n n", B1 "r n m", K "r m n" -> two arrays "r"."""
    A, B1, K = (np.asarray(a, float) for a in (A, B1, K))
    n = A.shape[-1]
    s = np.linalg.svd(A + B1 @ K - lam * np.eye(n), compute_uv=False)
    scale = np.maximum(s[..., 0], 1.0)
    gap = s[..., n - m - 1] / scale if n - m - 1 >= 0 else np.full(s.shape[:-1], np.inf)
    return s[..., n - m] / scale, gap


def lemma3_checks(sys: System, K, lam: float, rtol: float = LAM_RTOL) -> tuple[RuleLemma3, ...]:
    """Lemma 3 on each rule's own loop A_j + B1_j K_j (not cross pairs, not the blend)."""
    n = sys.n
    out = []
    for j in range(sys.r):
        s = np.linalg.svd(sys.A[j] + sys.B1[j] @ K[j] - lam * np.eye(n), compute_uv=False)
        rel = s / max(float(s[0]), 1.0)
        gap = float(rel[n - sys.m - 1]) if n - sys.m - 1 >= 0 else float("inf")
        out.append(RuleLemma3(residual=float(rel[n - sys.m]), gap=gap, multiplicity=int(np.sum(rel <= rtol))))
    return tuple(out)


def pair_abscissa(sys: System, K) -> np.ndarray:
    """Spectral abscissa of every pair loop A_i + B1_i K_j, "r r" (index [i, j])."""
    return np.array([[float(np.max(np.linalg.eigvals(sys.A[i] + sys.B1[i] @ K[j]).real))
                      for j in range(sys.r)] for i in range(sys.r)])


def _gram_margin(sys: System, B2c, X, Z) -> float:
    """eq. (34)'s margin: per rule i with the common X "n n", per rule k with X_k of a
    parameter-dependent X "r n n" ([[X(h), B2(h)], [B2(h)', Z]] is affine in h)."""
    Xs = X if np.ndim(X) == 3 else [X] * sys.r
    return min(lmi.definiteness_margin(lmi.gram_num(Xs[i], B2c[i], Z)) for i in range(sys.r))


def design_margins(sys: System, form: str, G, K, X: dict, Z: dict, gamma: dict,
                   relaxation: AbstractRelaxation = EVERY_PAIR,
                   lyapunov: AbstractLyapunov = COMMON) -> dict[str, tuple[float, float, float]]:
    """{channel: (main margin, eq. (34) margin, trace Z)} of the design LMIs on the unscaled
    point, for the conditions of `relaxation`: eq. (33) with Y_j := K_j G_j (form
    "dilated": every ordered pair; `ParameterDependent`: X "r n n", the blocks
    Psi_ijk = eq. (33)(A_i, G_j, K_j G_j, X_k), the relaxation over (i, k) for each j) or
    form (b) with Y_j = K_j X (form "common": the relaxation's weighted sums of Phi_ij)."""
    r = sys.r
    out = {}
    for c, g in gamma.items():
        if c not in Z:  # a peak channel (no Z): checked by peak_channel_check
            continue
        B2c, Cc, Dc = sys.channel(c)
        Xc, Zc = X[c], Z[c]
        if isinstance(lyapunov, ParameterDependent):
            blocks = [_relax.weighted(cond, lambda ik, j=j, Cc=Cc, Dc=Dc, Xc=Xc, g=g: lmi.dilated_num(
                sys.A[ik[0]], sys.B1[ik[0]], Cc[ik[0]], Dc[ik[0]], G[j], K[j] @ G[j], Xc[ik[1]], g))
                for j in range(r) for cond in relaxation.conditions(r, 2)]
        elif form == "dilated":
            blocks = [lmi.dilated_num(sys.A[i], sys.B1[i], Cc[i], Dc[i], G[j], K[j] @ G[j], Xc, g)
                      for j in range(r) for i in range(r)]
        else:
            blocks = [_relax.weighted(cond, lambda ij, Cc=Cc, Dc=Dc, Xc=Xc, g=g: lmi.common_num(
                sys.A[ij[0]], sys.B1[ij[0]], Cc[ij[0]], Dc[ij[0]], K[ij[1]], Xc, g))
                for cond in relaxation.conditions(r, 2)]
        m_main = min(lmi.definiteness_margin(-b) for b in blocks)
        out[c] = (float(m_main), float(_gram_margin(sys, B2c, Xc, Zc)), float(np.trace(Zc)))
    return out


def analysis_blocks(sys: System, K, c: str, X, g, relaxation: AbstractRelaxation = EVERY_PAIR,
                    lyapunov: AbstractLyapunov = COMMON) -> list[np.ndarray]:
    """The analysis LMIs of channel c with the gains K fixed, as NumPy matrices (each must
    be < 0): the relaxation's weighted sums of Phi_ij = [[Acl_ij X + X Acl_ij', X Ccl_ij'],
    [Ccl_ij X, -g I]] (`Common`, X "n n") or of Phi_ijk (the same with X_k,
    `ParameterDependent`, X "r n n": the three-fold sum of A_cl(h) X(h)); for
    `MembershipDependent` X holds P_k "r n n" and the blocks are fuzzy_lyapunov's (P form,
    one per condition and rate vertex)."""
    if isinstance(lyapunov, MembershipDependent):
        return _fl.analysis_blocks(sys, K, c, X, g, relaxation, _rates.rate_vertices(lyapunov.rate_bounds))
    _, Cc, Dc = sys.channel(c)

    def phi(idx):
        i, j = idx[0], idx[1]
        Xk = X[idx[2]] if len(idx) == 3 else X
        return lmi.analysis_num(sys.A[i] + sys.B1[i] @ K[j], Cc[i] + Dc[i] @ K[j], Xk, g)

    return [_relax.weighted(cond, phi) for cond in relaxation.conditions(sys.r, _relax.lyapunov_q(lyapunov))]


def analysis_margins(sys: System, K, X: dict, Z: dict, gamma: dict,
                     relaxation: AbstractRelaxation = EVERY_PAIR,
                     lyapunov: AbstractLyapunov = COMMON) -> dict[str, tuple[float, float, float]]:
    """{channel: (main margin, eq. (34) margin, trace Z)} of the analysis LMIs with K
    fixed (`analysis_blocks`: the conditions of `relaxation` for `lyapunov`), as solved."""
    out = {}
    for c, g in gamma.items():
        B2c, _, _ = sys.channel(c)
        m_main = min(lmi.definiteness_margin(-b) for b in analysis_blocks(sys, K, c, X[c], g, relaxation, lyapunov))
        gram = _fl.gram_margin(sys, B2c, X[c], Z[c]) if isinstance(lyapunov, MembershipDependent) else \
            _gram_margin(sys, B2c, X[c], Z[c])
        out[c] = (float(m_main), float(gram), float(np.trace(Z[c])))
    return out


def _decay_num(Acl, X, B2=None) -> np.ndarray:
    """[[Acl X + X Acl', B2], [B2', -I]] (B2 None: Acl X + X Acl'), symmetric (< 0)."""
    L = Acl @ X + X @ Acl.T
    if B2 is None:
        return L
    return np.block([[L, B2], [B2.T, -np.eye(B2.shape[1])]])


def peak_channel_check(sys: System, K, c: str, X, solver_gamma: float, grid, bound: float | None = None,
                       relaxation: AbstractRelaxation = EVERY_PAIR) -> ChannelCertificate:
    """The checks of energy-to-peak channel c on the returned X "n n" and K "r m n" alone
    (docs/METHOD.md section 12): the Lyapunov inequality A_ij X + X A_ij' + B2_i B2_i' < 0
    for the conditions of `relaxation` (their margin; every pair for `EveryPair`), the
    proved gain sqrt(max(solver_gamma^2, max_ijk (C_ij X C_ij')_kk)) (the pair maximum
    bounds every blend: c -> c X c' is convex), and, independently, the Gramian
    energy-to-peak gain of every pair loop and of the blended loops of `grid`
    (peak.peak_gain)."""
    K = np.asarray(K, float)
    X = np.asarray(X, float)
    B2c, Cc, Dc = sys.channel(c)
    r = sys.r
    margin, rows = np.inf, 0.0
    pair = np.zeros((r, r))
    for i in range(r):
        for j in range(r):
            Acl, Ccl = sys.A[i] + sys.B1[i] @ K[j], Cc[i] + Dc[i] @ K[j]
            rows = max(rows, float(np.max(_peak.row_values(Ccl, X))))
            pair[i, j] = _peak.peak_gain(Acl, B2c[i], Ccl)
    for cond in relaxation.conditions(r, 2):
        blk = _relax.weighted(cond, lambda ij: _decay_num(sys.A[ij[0]] + sys.B1[ij[0]] @ K[ij[1]], X, B2c[ij[0]]))
        margin = min(margin, lmi.definiteness_margin(-blk))
    blend = max(_peak.peak_gain(*blended_loop(sys, K, h, c)) for h in grid)
    proved = float(np.sqrt(max(float(solver_gamma) ** 2, rows)))
    return ChannelCertificate(name=c, gamma=proved, solver_gamma=float(solver_gamma), lmi_margin=float(margin),
                              gram_margin=None, trace_Z=None, worst_pair=float(pair.max()), worst_blend=float(blend),
                              pair=pair, n_grid=len(grid), bound=bound, norm="peak", X=X, Z=None)


def input_bound_check(sys: System, K, X, u_max, initial_set,
                      relaxation: AbstractRelaxation = EVERY_PAIR) -> InputBoundCertificate:
    """The peak input bound on the returned X_input "n n" and K "r m n" alone
    (docs/METHOD.md section 12): the decrease A_ij X + X A_ij' < 0 for the conditions of
    `relaxation` (every pair loop for `EveryPair`; decay_pair: the first block of the
    worst condition),
    x0' X^-1 x0 <= 1 at every vertex of `initial_set` (an ellipsoid: E <= X), and
    mu_k = sqrt(max_j (K_j X K_j')_kk) against u_max_k."""
    K = np.asarray(K, float)
    X = np.asarray(X, float)
    margin, worst = np.inf, (0, 0)
    for cond in relaxation.conditions(sys.r, 2):
        mg = lmi.definiteness_margin(-_relax.weighted(cond, lambda ij: _decay_num(sys.A[ij[0]] + sys.B1[ij[0]] @ K[ij[1]], X)))
        if mg < margin:
            margin, worst = mg, cond.terms[0][0]
    rows = np.max([_peak.row_values(K[j], X) for j in range(sys.r)], axis=0)
    mu = tuple(float(v) for v in np.sqrt(np.maximum(rows, 0.0)))
    if initial_set.kind == "vertices":
        vals = tuple(float(v) for v in _peak.vertex_values(initial_set.vertices, X))
        V = initial_set.vertices
    else:
        vals, V = (_peak.ellipsoid_value(initial_set.E, X),), None
    return InputBoundCertificate(u_max=tuple(float(v) for v in u_max), mu=mu, decay_margin=float(margin),
                                 decay_pair=worst, set_kind=initial_set.kind, set_values=vals, vertices=V, X=X)


def certificate(sys: System, K, solver_gamma: dict, margins: dict, outcome: SolverOutcome, *,
                lam: float | None = None, lemma3_required: bool = False, bounds: dict | None = None,
                X: dict | None = None, Z: dict | None = None, pairs: bool = True, norm: str = "h2sq",
                norm_fn=None, n_random: int = 32, surfaces=None, cond_G=(), peak=(),
                input_bound: InputBoundCertificate | None = None, relaxation: AbstractRelaxation = EVERY_PAIR,
                lyapunov: AbstractLyapunov = COMMON) -> Certificate:
    """The one assembly of a `Certificate` from an LMI point's margins and the gains K "r m n".

    solver_gamma: channel -> the solver's gamma; margins: channel -> (main, gram | None,
    trace_Z | None). The proved gamma is solver_gamma * max(trace_Z, 1) (module docstring of
    _certificate.py). pairs: the form certifies every frozen pair loop (i, j) (True for the
    dilated form, form (b) over all pairs, the analysis LMI; False for the Phi_ij + Phi_ji
    relaxation, which certifies blends only): the pairs' true norms and abscissae are then
    checked, else the blended grid's abscissae. norm_fn(Acl, B2, Ccl) -> true norm
    (default h2_squared; baselines pass their H-infinity norm with norm="hinf").
    peak: the energy-to-peak channels (peak_channel_check; they need X, no margins).
    input_bound: the input bound's checks (input_bound_check), a clause when given.
    relaxation, lyapunov: the classes the margins were computed for (recorded).
    """
    K = np.asarray(K, float)
    bounds = dict(bounds or {})
    fn = h2_squared if norm_fn is None else norm_fn
    grid = membership_grid(sys.r, n_random)
    chans = {}
    for c, g in solver_gamma.items():
        if c in peak:
            chans[c] = peak_channel_check(sys, K, c, X[c], g, grid, bounds.get(c), relaxation)
            continue
        main, gram, tr = margins[c]
        proved = float(g) * max(tr, 1.0) if tr is not None else float(g)
        B2c, Cc, Dc = sys.channel(c)
        pair = None
        if pairs:
            pair = np.array([[fn(sys.A[i] + sys.B1[i] @ K[j], B2c[i], Cc[i] + Dc[i] @ K[j])
                              for j in range(sys.r)] for i in range(sys.r)])
        blend = max(fn(*blended_loop(sys, K, h, c)) for h in grid)
        chans[c] = ChannelCertificate(
            name=c, gamma=proved, solver_gamma=float(g), lmi_margin=float(main), gram_margin=gram,
            trace_Z=tr, worst_pair=None if pair is None else float(pair.max()), worst_blend=float(blend),
            pair=pair, n_grid=len(grid), bound=bounds.get(c), norm=norm,
            X=None if X is None else np.asarray(X[c], float), Z=None if Z is None or c not in Z else
            np.asarray(Z[c], float))
    if pairs:
        absc = float(pair_abscissa(sys, K).max())
    else:
        absc = max(float(np.max(np.linalg.eigvals(blended_loop(sys, K, h, next(iter(sys.channels)))[0]).real))
                   for h in grid)
    lem = () if lam is None else lemma3_checks(sys, K, lam)
    return Certificate(channels=chans, solver=outcome, lam=None if lam is None else float(lam), m=sys.m,
                       lemma3=lem, lemma3_required=bool(lemma3_required), abscissa=absc,
                       stability_over="pairs" if pairs else "grid", surfaces=surfaces,
                       cond_G=tuple(float(v) for v in cond_G), input_bound=input_bound, relaxation=relaxation,
                       lyapunov=lyapunov)


def certify_design(sys: System, form: str, K, G, X: dict, Z: dict, gamma: dict, lam, outcome: SolverOutcome,
                   *, structured: bool = True, relaxation: AbstractRelaxation = EVERY_PAIR,
                   lyapunov: AbstractLyapunov = COMMON, bounds: dict | None = None,
                   n_random: int = 32, surfaces=None, peak=(), X_input=None, input_bound=None,
                   initial_set=None) -> Certificate:
    """The certificate of a design point (unscaled K, G, X, Z; the solver's gamma): eq. (33)
    with Y_j := K_j G_j or form (b), eq. (34), true H2 of pairs and grid blends, stability,
    bounds, and Lemma 3 (a clause when `structured`; recorded otherwise). peak: the
    energy-to-peak channels (peak_channel_check); input_bound (u_max), initial_set and
    X_input: the peak input bound (input_bound_check). relaxation, lyapunov: the classes the
    design LMIs were posed in (their conditions are the ones recomputed)."""
    margins = design_margins(sys, form, G, K, X, Z, gamma, relaxation, lyapunov)
    cond = [float(np.linalg.cond(G[j])) for j in range(sys.r)] if G is not None else ()
    ib = None if input_bound is None else input_bound_check(sys, K, X_input, input_bound, initial_set, relaxation)
    return certificate(sys, K, gamma, margins, outcome, lam=lam, lemma3_required=structured, bounds=bounds,
                       X=X, Z=Z, pairs=_relax.certifies_pairs(relaxation), n_random=n_random, surfaces=surfaces,
                       cond_G=cond, peak=tuple(peak), input_bound=ib, relaxation=relaxation, lyapunov=lyapunov)


def certify_gains(model, K, channels=None, *, lam: float | None = None, bounds: dict | None = None,
                  solver: AbstractSDPSolver = Auto(), relaxation: AbstractRelaxation = EVERY_PAIR,
                  lyapunov: AbstractLyapunov = COMMON, scaling="auto",
                  eps: float = EPS, n_random: int = 32, peak=(), input_bound=None,
                  initial_set=None, region=None) -> Certificate:
    """The certificate of FIXED gains K "r m n" (analysis LMI, form (b)).

    For each channel psi (default: all of the model's channels, plus those of `bounds`),
    minimize gamma_psi over a common X_psi > 0, Z_psi subject to, for all ordered pairs
    (i, j), [[Acl_ij X + X Acl_ij', X Ccl_ij'], [Ccl_ij X, -gamma I]] < 0 with
    Acl_ij = A_i + B1_i K_j, Ccl_ij = C_i + D_i K_j, and [[X, B2_i], [B2_i', Z]] > 0,
    trace(Z) <= 1 (eqs. (29)-(31)). relaxation (core/relaxation.py; default `EveryPair()`,
    the ordered pairs above): the weighted sums of the blocks Phi_ij its conditions name
    instead (e.g. `Tanaka()`: Phi_ii and (Phi_ij + Phi_ji)/2), for the H2 and peak channels
    and the input bound's decay blocks. lyapunov: `Common()` (one X_psi) or
    `ParameterDependent()` (X_psi(h) = sum_k h_k X_psi,k, H2 channels only, for models
    with `constant_premises`: the blocks Phi_ijk with X_k, a three-fold rule sum
    relaxed by `relaxation`; docs/METHOD.md section 14; the certificate then holds for
    each constant h, `Certificate.holds_for`) or `MembershipDependent()`
    (P(h) = sum_k h_k P_k with |dh_k/dt| <= phi_k, H2 channels only: fuzzy_lyapunov.py;
    the rates are derived on the invariant ellipsoid of `region` (a RegionRequest, certified
    here for K, or a RegionCertificate) by rates.membership_rates, or taken from
    `rate_bounds`; the certificate records the rates and their source in its `lyapunov`,
    the region as a clause, and holds only for trajectories with w = 0 that stay in that
    ellipsoid; X of each channel holds the P_k "r n n").

    peak: channels certified by their energy-to-peak gain instead (common X for every pair,
    peak_channel_check on the result; gamma and bounds are the gain itself, not squared);
    refinement passes a design's `spec.peak` so that its peak bounds stay checked.
    input_bound u_max "m" with initial_set (an InitialSet): the peak input bound of the PDC
    law for these gains is re-derived (its own X_input: `_input_bound_analysis`) and checked
    (input_bound_check): mu_k <= u_max_k is a clause of `verified`.

    Returns a `Certificate` (`.gamma`, `.verified`, `.reasons`, `.X`); lam given: Lemma 3
    on each rule's own loop is a clause; bounds {channel: b}: gamma <= b is a clause.
    Raises DesignError if an analysis SDP returns no point (e.g. a pair loop is unstable).

    solver: an `AbstractSDPSolver` (default `Auto()`). `Auto` decides on the largest
    channel's PSD cone dimension (each channel's SDP has a common X: n(n+1)/2 + p(p+1)/2 + 1
    scalar variables; Example 1: Clarabel; Example 2: ipm, measured 2-3x faster there);
    when the certificate does not verify, the whole analysis is re-solved with the other
    solver and its certificate returned if it verifies (else the one with fewer failed
    clauses, the first on a tie). The outcome records `requested="auto"` and both
    attempts. Its options are the solver object's fields.
    """
    relaxation = _relax.check_relaxation(relaxation)
    lyapunov = _relax.check_lyapunov(lyapunov, membership=True)
    _relax.check_model_lyapunov(model, lyapunov)
    md = isinstance(lyapunov, MembershipDependent)
    if isinstance(lyapunov, ParameterDependent | MembershipDependent) and (peak or input_bound is not None):
        raise ValueError(f"lyapunov: {type(lyapunov).__name__}() covers H2 channels only; peak channels and the "
                         f"input bound need Common()")
    if region is not None and not md:
        raise ValueError("region: used to derive the membership rates of lyapunov=MembershipDependent() only")
    if md:
        _rates.check_derivable(model, lyapunov, region)
    if region is not None and not isinstance(region, _region.RegionCertificate):
        _region.resolve_request(model, region)  # bad input named before any solve
    sys = as_system(model)
    solver = as_solver(solver)
    n, r = sys.n, sys.r
    npairs = relaxation.n_conditions(r, _relax.lyapunov_q(lyapunov))
    if md:
        if lyapunov.rate_bounds is not None and len(lyapunov.rate_bounds) != r:
            raise ValueError(f"lyapunov: rate_bounds has {len(lyapunov.rate_bounds)} entries, the model has "
                             f"{r} memberships")
        npairs *= len(_rates.check_vertices(np.ones(r) if lyapunov.rate_bounds is None else lyapunov.rate_bounds))
    dims = [0]
    chs = (channels,) if isinstance(channels, str) else tuple(channels or sys.channels)
    for c in chs + tuple(bounds or ()):
        if c not in sys.channels:  # named in the ValueError of _certify_gains_with
            continue
        B2c, Cc, _ = sys.channel(c)
        k, kg = n + Cc.shape[1], n + B2c.shape[2]
        dims.append(npairs * k * (k + 1) // 2 + r * kg * (kg + 1) // 2)
    if (input_bound is None) != (initial_set is None):
        raise ValueError("input_bound: needs initial_set, and initial_set needs input_bound")
    region_cert = None
    if md:
        K = check_rule_gains(sys, K)
        if region is not None:
            region_cert = region if isinstance(region, _region.RegionCertificate) else \
                _region.certify_region(model, K, region, relaxation=relaxation, solver=solver, bisect=False)
        if lyapunov.rate_bounds is None:
            if not np.all(np.isfinite(region_cert.X)):
                raise DesignError("lyapunov: MembershipDependent(): no invariant ellipsoid of the region of "
                                  "validity for these gains, so no membership rates to derive "
                                  f"({'; '.join(region_cert.reasons[:1])})", "infeasible")
            lyapunov = _rates.membership_rates(model, K, region_cert.X)
    kw = dict(channels=channels, lam=lam, bounds=bounds, relaxation=relaxation, lyapunov=lyapunov,
              scaling=scaling, eps=eps,
              n_random=n_random, peak=peak, input_bound=input_bound, initial_set=initial_set)
    cert, outcome = solver.run(lambda s: (c := _certify_gains_with(sys, K, solver=s, **kw), c.solver, c.reasons),
                               max(dims))  # the largest per-channel analysis SDP (the region: its own solves)
    cert = cert if outcome is cert.solver else dataclasses.replace(cert, solver=outcome)
    return cert if region_cert is None else dataclasses.replace(cert, region=region_cert)


def _peak_analysis(ss: System, Ks, c: str, solver: AbstractSDPSolver, eps: float,
                   relaxation: AbstractRelaxation = EVERY_PAIR):
    """min gamma^2 over a common X of the energy-to-peak LMIs of channel c with the (scaled)
    gains Ks fixed: [[A_ij X + X A_ij', B2_i], [B2_i', -I]] < 0 and
    [[X, X C_ij'], [C_ij X, Q_ij]] >= 0, diag(Q_ij) <= gamma^2 (peak.py), every pair or the
    conditions of `relaxation` (weighted sums of the blocks, one Q per block).
    -> (gamma, X scaled, outcome)."""
    B2c, Cc, Dc = ss.channel(c)
    n, pc, qc = ss.n, B2c.shape[2], Cc.shape[1]
    Xv, g2 = cp.Variable((n, n), symmetric=True), cp.Variable()
    cons, Qs = [], {}
    acl = lambda i, j: ss.A[i] + ss.B1[i] @ Ks[j]  # noqa: E731

    def rows(ij):
        i, j = ij
        if ij not in Qs:
            Q, qcons = _peak.row_bound_matrix(g2, qc, f"Q_{i}_{j}")
            cons.extend(qcons)
            Qs[ij] = Q
        return _peak.rows_common_expr((Cc[i] + Dc[i] @ Ks[j]) @ Xv, Xv, Qs[ij])

    for cond in _relax.conditions(relaxation, ss.r, 2):
        blk = _relax.weighted(cond, lambda ij: _peak.decay_common_expr(
            acl(*ij), np.zeros((n, 0)), np.zeros((0, n)), Xv, B2c[ij[0]]))
        cons.append(-blk - eps * np.eye(n + pc) >> 0)
        cons.append(_relax.weighted(cond, rows) >> 0)  # non-strict: gamma re-derived from X
    prob = cp.Problem(cp.Minimize(g2), cons)
    out = solver.solve(prob, f"energy-to-peak analysis of fixed gains, channel {c}", [g2, Xv])
    return float(np.sqrt(max(float(g2.value), 0.0))), np.asarray(Xv.value), out


def _input_bound_analysis(ss: System, sc, Ks, u_max, initial_set, solver: AbstractSDPSolver, eps: float,
                          relaxation: AbstractRelaxation = EVERY_PAIR):
    """min t over X_input of the peak input bound of the (scaled) gains Ks fixed (docs/METHOD.md
    section 12): A_ij X + X A_ij' < 0 for every pair (or the conditions of `relaxation`),
    the initial set inside
    {x : x' X^-1 x <= 1} ([[1, v'], [v, X]] >= 0 at every vertex v, or X >= E), and
    (K_j X K_j')_kk <= t (u_max_k / tu_k)^2 for every rule j and input k. -> (X unscaled, outcome);
    the bound itself is read off X afterwards (input_bound_check)."""
    n = ss.n
    Xv, t = cp.Variable((n, n), symmetric=True), cp.Variable()
    cons = []
    for cond in _relax.conditions(relaxation, ss.r, 2):
        blk = _relax.weighted(cond, lambda ij: (ss.A[ij[0]] + ss.B1[ij[0]] @ Ks[ij[1]]) @ Xv
                              + Xv @ (ss.A[ij[0]] + ss.B1[ij[0]] @ Ks[ij[1]]).T)
        cons.append(-blk - eps * np.eye(n) >> 0)
    if initial_set.kind == "vertices":
        for v in initial_set.vertices / sc.t[None, :]:
            if np.any(v):
                cons.append(_peak.vertex_expr(v, Xv) >> 0)
    else:
        cons.append(Xv - initial_set.E / sc.t[:, None] / sc.t[None, :] >> 0)
    u2 = (np.asarray(u_max, float) / sc.tu) ** 2
    for j in range(ss.r):
        cons.append(cp.diag(Ks[j] @ Xv @ Ks[j].T) <= t * u2)
    prob = cp.Problem(cp.Minimize(t), cons)
    out = solver.solve(prob, "peak input bound of fixed gains", [t, Xv])
    return sc.unscale_x(np.asarray(Xv.value)), out


def _certify_gains_with(sys: System, K, channels=None, *, lam, bounds, solver: AbstractSDPSolver, relaxation,
                        lyapunov, scaling, eps, n_random, peak=(), input_bound=None, initial_set=None) -> Certificate:
    """`certify_gains` with one solver: each channel's analysis SDP (eqs. (29)-(31)) is
    built and solved here (its constraints `cons`, hence their duals, are local to the
    channel loop)."""
    K = check_rule_gains(sys, K)
    if lam is not None:
        lam = check_lam(lam)
    if channels is None:
        channels = tuple(sys.channels)
    elif isinstance(channels, str):
        channels = (channels,)
    bounds = dict(bounds or {})
    for c in list(channels) + list(bounds):
        if c not in sys.channels:
            raise ValueError(f"channels: no channel named {c!r}; the model has "
                             f"{tuple(sys.channels)}")
    if bounds:
        check_channels(sys, (), bounds)
    channels = tuple(channels) + tuple(c for c in bounds if c not in channels)
    sc = compute_scaling(sys, scaling)
    ss = sc.apply(sys)
    Ks = K / sc.tu[None, :, None] * sc.t[None, None, :]
    gamma, X, Z, notes = {}, {}, {}, []
    outs = []  # every SDP's SolverOutcome, summed into one at the end
    n, r = sys.n, sys.r
    peak = (peak,) if isinstance(peak, str) else tuple(peak)
    unknown = [c for c in peak if c not in channels]
    if unknown:
        raise ValueError(f"peak: channel(s) {unknown} are not among the certified channels {channels}")
    pd = isinstance(lyapunov, ParameterDependent)
    md = isinstance(lyapunov, MembershipDependent)
    vertices = _rates.rate_vertices(lyapunov.rate_bounds) if md else None
    q = _relax.lyapunov_q(lyapunov)
    for c in channels:
        if c in peak:
            gamma[c], Xs, out = _peak_analysis(ss, Ks, c, solver, eps, relaxation)
            X[c] = sc.unscale_x(Xs)
            outs.append(out)
            continue
        B2c, Cc, Dc = ss.channel(c)
        pc, qc = B2c.shape[2], Cc.shape[1]
        if md:  # P_k per rule (fuzzy_lyapunov.py), one LMI per condition and rate vertex
            Xv = [cp.Variable((n, n), symmetric=True) for _ in range(r)]
            Zv, g = cp.Variable((pc, pc), symmetric=True), cp.Variable()
            cons = [cp.trace(Zv) <= 1] + [_fl.gram_expr(Xv[k], B2c[i], Zv) - eps * np.eye(n + pc) >> 0
                                          for i, k in _fl.gram_pairs(B2c)]

            def blk(idx, Cc=Cc, Dc=Dc, Xv=Xv, g=g):
                i, j, k = idx
                return _fl.block_expr(ss.A[i] + ss.B1[i] @ Ks[j], Cc[i] + Dc[i] @ Ks[j], Xv[k], g)

            for cond in _relax.conditions(relaxation, r, q):
                base = _relax.weighted(cond, blk)
                cons.extend(-(base + _fl.rate_expr(Xv, d, qc)) - eps * np.eye(n + qc) >> 0 for d in vertices)
            xval = lambda Xv=Xv: _fl.unscale_p(np.stack([np.asarray(x.value) for x in Xv]), sc.t)  # noqa: E731
            xvars = Xv
        else:
            # X "n n", or X_k per rule (ParameterDependent: X(h) = sum_k h_k X_k)
            Xv = [cp.Variable((n, n), symmetric=True) for _ in range(r)] if pd else cp.Variable((n, n), symmetric=True)
            Zv = cp.Variable((pc, pc), symmetric=True)
            g = cp.Variable()
            cons = [cp.trace(Zv) <= 1]
            for i in range(r):
                # eq. (34) (erratum fixed): [[X, B2_i], [B2_i', Z]] > 0, as in the design SDP
                cons.append(lmi.gram_expr(Xv[i] if pd else Xv, B2c[i], Zv) - eps * np.eye(n + pc) >> 0)

            def phi(idx, Cc=Cc, Dc=Dc, Xv=Xv, g=g):
                i, j = idx[0], idx[1]
                return lmi.analysis_expr(ss.A[i] + ss.B1[i] @ Ks[j], Cc[i] + Dc[i] @ Ks[j],
                                         Xv[idx[2]] if pd else Xv, g)

            for cond in _relax.conditions(relaxation, r, q):
                cons.append(-_relax.weighted(cond, phi) - eps * np.eye(n + qc) >> 0)
            xval = lambda Xv=Xv: sc.unscale_x(np.stack([np.asarray(x.value) for x in Xv]) if pd  # noqa: E731
                                        else np.asarray(Xv.value))
            xvars = Xv if pd else [Xv]
        prob = cp.Problem(cp.Minimize(g), cons)
        out = solver.solve(prob, f"analysis of fixed gains, channel {c}", [g, *xvars, Zv])
        outs.append(out)
        gamma[c] = float(g.value)
        X[c] = xval()
        Z[c] = np.asarray(Zv.value)
        if not analysis_margins(sys, K, {c: X[c]}, {c: Z[c]}, {c: gamma[c]}, relaxation, lyapunov)[c][0] > 0:
            # the minimizer sits on the boundary of the LMI set, where an inaccurate solver
            # point can miss the margins by rounding: back off to gamma (1 + BACKOFF) and ask
            # for any feasible (interior-point: central) X, Z; the larger gamma is reported
            g_back = gamma[c] * (1 + BACKOFF)
            back = cp.Problem(cp.Minimize(0), cons + [g == g_back])
            try:
                ob = solver.solve(back, f"back-off of channel {c}", [*xvars, Zv])
                notes.append(f"{c}: backoff to gamma (1 + {BACKOFF:g}): {ob.status}")
                gamma[c] = g_back
                X[c] = xval()
                Z[c] = np.asarray(Zv.value)
            except DesignError as e:
                notes.append(f"{c}: backoff to gamma (1 + {BACKOFF:g}): {e.status}")
    ib = None
    if input_bound is not None:
        X_in, out = _input_bound_analysis(ss, sc, Ks, input_bound, initial_set, solver, eps, relaxation)
        outs.append(out)
        ib = input_bound_check(sys, K, X_in, input_bound, initial_set, relaxation)
    worst = next((o.status for o in outs if o.status != "optimal"), "optimal")
    outcome = SolverOutcome(solver=solver.name, status=worst, iterations=sum(o.iterations or 0 for o in outs),
                            solve_seconds=sum(o.solve_seconds for o in outs),
                            wall_seconds=sum(o.wall_seconds for o in outs), note="; ".join(notes))
    margins = analysis_margins(sys, K, X, Z, {c: g for c, g in gamma.items() if c not in peak}, relaxation,
                               lyapunov)
    return certificate(sys, K, gamma, margins, outcome, lam=lam, lemma3_required=lam is not None,
                       bounds=bounds, X=X, Z=Z, pairs=_relax.certifies_pairs(relaxation), n_random=n_random,
                       peak=peak, input_bound=ib, relaxation=relaxation, lyapunov=lyapunov)
