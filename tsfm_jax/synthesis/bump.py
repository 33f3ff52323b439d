"""A certified bound on the peak of chosen output rows along ONE known road signal, for every
constant parameter in the box (docs/METHOD.md section 12, "The bump itself"; beyond the paper).

The energy-to-peak gain bounds the peak for every input of the road's energy; this module
bounds it for the road itself. The road is a set of one-period sine bumps
w_k(t) = a sin(omega (t - d_k)) on [d_k, d_k + 2 pi / omega] (one per disturbance column, the
rear wheel's delay d_k), zero elsewhere: between the events the road is the output of an
exosystem xi' = S xi (S = [[0, omega], [-omega, 0]], xi = (sin, cos) of the local phase,
xi = (0, 1) when a bump starts), so on each phase the loop with its exosystem is autonomous.

The premises are constant uncertain parameters, normalized to theta in [0, 1]^k (theta_k = 1:
the rule value 1 of `rules`); the box is tiled by cells. For a cell with centre theta0 and
vertices theta_v, every theta in it and the PDC loop with the linear matched term
g(x) = G x (x' = A_cl(theta) x + B2 w, A_cl = A + B1 (K + G)):

1. x0, the centre's loop along the road, and for each of the cell's pair matrices
   Delta_vu = A(theta_v) + B1(theta_v)(K(theta_u) + G) - A_cl(theta0) the first-order error
   e1' = A_cl(theta0) e1 + Delta_vu x0 (exact transition matrices per phase); the rows'
   peak of x0 + e1 over [0, t_end] for every pair row c^vu (samples plus a Taylor margin for
   the time between them) bounds the first-order part for every theta of the cell (convexity);
2. the rest e2 = x - x0 - e1 obeys e2' = A_cl(theta) e2 + Delta(theta) e1, so
   |c(theta) e2(t)| <= gamma_l max ||Delta_vu e1_v'u'||_2, gamma_l the component-wise
   energy-to-peak gain from the varying state rows certified by ONE common X for the whole
   box (`error_gains`: `certify_gains`' fixed-gain energy-to-peak analysis, its row blocks
   reduced to the linear rows they are for fixed gains), the L2 norms from the Gram matrices
   of e1 (Van Loan per step, Lyapunov tail);
3. after t_end the loop is autonomous and x' X^-1 x does not increase.

The bound of row l on the cell is max(peak_l, tail_l) + gamma_l R, times the largest row
scale over the cell's vertices (`row_scale`, which must be monotone in each coordinate, as
the half-car's true static loads are). The checks are recomputed on the returned numbers
(`BumpCertificate.reasons`: the error system's certificate and pair margins, the centres'
eigenvalues, the tiling).
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools

import cvxpy as cp
import numpy as np
import scipy.linalg
from jaxtyping import Float

from . import peak as _peak
from ._system import System, as_system, check_rule_gains
from .h2 import EPS
from .scaling import compute_scaling

try:  # the matrices here are small (n + 2 bumps + n): one BLAS thread is faster than many
    from threadpoolctl import threadpool_limits as _blas_limits
except ImportError:  # pragma: no cover - threadpoolctl absent: BLAS as configured
    def _blas_limits(limits=None):
        return contextlib.nullcontext()

#: default sampling step of the trajectories (s)
DT = 2e-4


@dataclasses.dataclass(frozen=True)
class SineBumps:
    """w_k(t) = amplitude sin(omega (t - delays[k])) for delays[k] <= t <= delays[k] + 2 pi /
    omega, zero elsewhere (one bump per disturbance column k). The half-car's cosine bump of
    height H and length L at speed V has amplitude H pi V / L and omega = 2 pi V / L."""

    amplitude: float
    omega: float
    delays: tuple[float, ...]

    def __post_init__(self):
        if not (np.isfinite(self.amplitude) and np.isfinite(self.omega) and self.omega > 0):
            raise ValueError(f"road: amplitude must be finite and omega > 0, got {self.amplitude}, {self.omega}")
        if any(not np.isfinite(d) or d < 0 for d in self.delays):
            raise ValueError(f"road: delays must be finite and >= 0, got {self.delays}")

    @property
    def duration(self) -> float:
        return 2.0 * np.pi / self.omega

    def __call__(self, t) -> np.ndarray:
        """w(t) "... p" (for dense checks)."""
        t = np.asarray(t, float)[..., None] - np.asarray(self.delays)
        on = (t >= 0) & (t <= self.duration)
        return np.where(on, self.amplitude * np.sin(self.omega * t), 0.0)

    def phases(self, t_end: float) -> list[tuple[float, float, tuple[int, ...]]]:
        """(start, stop, active columns) between consecutive events up to t_end."""
        ev = sorted({0.0, t_end, *self.delays, *(d + self.duration for d in self.delays)})
        ev = [e for e in ev if e <= t_end]
        out = []
        for a, b in itertools.pairwise(ev):
            mid = 0.5 * (a + b)
            out.append((a, b, tuple(k for k, d in enumerate(self.delays) if d <= mid <= d + self.duration)))
        return out


def memberships(rules, theta) -> np.ndarray:
    """h_i(theta) = prod_k (theta_k if rules[i, k] else 1 - theta_k): "... r" for theta "... k"."""
    rules = np.asarray(rules)
    theta = np.asarray(theta, float)[..., None, :]
    return np.prod(np.where(rules == 1, theta, 1.0 - theta), axis=-1)


@dataclasses.dataclass(frozen=True)
class CellBound:
    """One cell [lo, hi] of the normalized box: the bound of every row, its parts."""

    lo: np.ndarray
    hi: np.ndarray
    bound: np.ndarray        # "q": (max(peak, tail) + gamma v_norm) x scale
    center_peak: np.ndarray  # "q": the centre's own rows (its gains) along x0, samples only, unscaled
    peak: np.ndarray         # "q": max over pair rows and errors of |c (x0 + e1)|, with the sampling margin
    tail: np.ndarray         # "q": gamma max ||(x0 + e1)(t_end)||_{X^-1}
    v_norm: float            # R: max ||Delta_vu e1_v'u'||_2 (the second-order input's L2 norm)
    scale: np.ndarray        # "q": the rows' largest scale over the cell's vertices


@dataclasses.dataclass(frozen=True)
class BumpCertificate:
    """The bound over the box: `bound` "q" the maximum over the cells; `gamma` "q" the error
    gains from X; `verified` and `reasons` from the a-posteriori checks."""

    bound: np.ndarray
    cells: tuple[CellBound, ...]
    gamma: np.ndarray
    X: np.ndarray
    decay_margin: float
    t_end: float
    dt: float
    reasons: tuple[str, ...]

    @property
    def verified(self) -> bool:
        return not self.reasons


def _aug(Acl, B2, road: SineBumps, active):
    """Phase matrix of (x, xi_k for k active)."""
    n = Acl.shape[0]
    N = n + 2 * len(active)
    F = np.zeros((N, N))
    F[:n, :n] = Acl
    S = np.array([[0.0, road.omega], [-road.omega, 0.0]])
    for a, k in enumerate(active):
        s = n + 2 * a
        F[:n, s] = road.amplitude * B2[:, k]
        F[s:s + 2, s:s + 2] = S
    return F


def _van_loan(F, Z, dt):
    """int_0^dt e^{F t} Z e^{F' t} dt (batched over leading axes)."""
    N = F.shape[-1]
    M = np.zeros(F.shape[:-2] + (2 * N, 2 * N))
    M[..., :N, :N], M[..., :N, N:], M[..., N:, N:] = F, Z, -np.swapaxes(F, -1, -2)
    E = scipy.linalg.expm(M * dt)
    return E[..., :N, N:] @ np.swapaxes(E[..., :N, :N], -1, -2)


def responses(Acl0, B2, road: SineBumps, t_end: float, deltas, rows, dt: float = DT) -> dict:
    """The centre's trajectory x0 (x0' = Acl0 x0 + B2 w(t), x0(0) = 0) and, for each
    delta_k "k n n", the first-order error e1_k (e1' = Acl0 e1 + delta_k x0, e1(0) = 0), phase
    by phase with exact transition matrices of the loop with its exosystem: per phase one
    batched matrix exponential of [[F, 0], [delta_k [I 0], Acl0]] over the step h (the step is
    constant on the phase), then (x0, xi) propagated once by its block P and each e1_k by the
    blocks Gamma_k and Q (e1_{s+1} = Q e1_s + Gamma_k (x0, xi)_s), all k in one product per step.

    rows "q n": output rows. Returns peak "k q" (max over [0, t_end] of |rows (x0 + e1_k)|:
    samples plus dt^2/8 sup|f''| of the linear interpolant, with sup|f''| <= |c F^2 z_s| +
    dt ||c F^3|| e^{||F|| dt} |z_s| on each step), center "q" (samples of |rows x0|), gram "k n n"
    (int_0^inf e1_k e1_k': Van Loan per step, Lyapunov tail), end "k n" (x0 + e1_k at t_end),
    and the samples t, x0 (for tests)."""
    n = Acl0.shape[0]
    deltas = np.asarray(deltas, float)
    rows = np.atleast_2d(rows)
    nk, q = deltas.shape[0], rows.shape[0]
    peak, center = np.zeros((nk, q)), np.zeros(q)
    gram = np.zeros((nk, n, n))
    z = np.zeros((nk, 2 * n))  # (x0, e1_k)
    ts, xs = [0.0], [np.zeros(n)]
    for a, b, active in road.phases(t_end):
        F = _aug(Acl0, B2, road, active)
        N = F.shape[0]
        Fk = np.zeros((nk, N + n, N + n))
        Fk[:, :N, :N] = F
        Fk[:, N:, :n] = deltas
        Fk[:, N:, N:] = Acl0
        steps = max(1, int(np.ceil((b - a) / dt)))
        h = (b - a) / steps
        Phi = scipy.linalg.expm(Fk * h)   # [[P, 0], [Gamma_k, Q]]: P, Q shared, Gamma_k per error
        P, Q, Gam = Phi[0, :N, :N], Phi[0, N:, N:], Phi[:, N:, :N]
        Y = np.empty((steps + 1, N))                                  # (x0, xi), shared by every k
        Y[0, :n] = z[0, :n]
        for i, k in enumerate(active):  # xi_k = (sin, cos) of the bump's phase at t = a: (0, 1) at its start
            ph = road.omega * (a - road.delays[k])
            Y[0, n + 2 * i], Y[0, n + 2 * i + 1] = np.sin(ph), np.cos(ph)
        for s in range(steps):
            Y[s + 1] = P @ Y[s]
        U = (Y[:-1] @ Gam.reshape(nk * n, N).T).reshape(steps, nk, n)   # Gamma_k y_s
        E = np.empty((steps + 1, nk, n))                              # e1_k
        E[0] = z[:, n:]
        Qt = Q.T
        for s in range(steps):
            E[s + 1] = E[s] @ Qt + U[s]
        Z = np.concatenate([np.broadcast_to(Y[:, None], (steps + 1, nk, N)), E], axis=2)   # "s k (N + n)"
        f = (Y[:, :n] @ rows.T)[:, None] + E @ rows.T                 # "s k q": rows (x0 + e1_k)
        F2 = Fk @ Fk
        c = np.zeros((q, N + n))
        c[:, :n], c[:, N:] = rows, rows
        c2 = np.einsum("qa,kab->kqb", c, F2)
        c3 = np.linalg.norm(np.einsum("kqa,kab->kqb", c2, Fk), axis=-1)    # "k q"
        grow = np.exp(np.linalg.norm(Fk, 2, axis=(1, 2)) * h)               # "k"
        Zk = np.ascontiguousarray(Z[:-1].transpose(1, 0, 2))                # "k s (N + n)"
        f2 = np.abs(Zk @ c2.transpose(0, 2, 1)).transpose(1, 0, 2)          # "s k q"
        znorm = np.linalg.norm(Z[:-1], axis=-1)                             # "s k"
        sup2 = f2 + h * (grow[None, :, None] * c3[None]) * znorm[..., None]
        ends = np.maximum(np.abs(f[:-1]), np.abs(f[1:]))
        peak = np.maximum(peak, np.max(ends + h * h / 8.0 * sup2, axis=0))
        center = np.maximum(center, np.max(np.abs(Y[:, :n] @ rows.T), axis=0))
        S = Zk.transpose(0, 2, 1) @ Zk                                      # "k a b": sum_s z_s z_s'
        gram += _van_loan(Fk, S, h)[:, N:, N:]
        z = np.concatenate([np.broadcast_to(Y[-1, :n], (nk, n)), E[-1]], axis=1)
        ts.extend(a + h * np.arange(1, steps + 1))
        xs.extend(Y[1:, :n])
    for k in range(nk):  # the autonomous tail of (x0, e1_k) after t_end
        Ft = np.block([[Acl0, np.zeros((n, n))], [deltas[k], Acl0]])
        W = scipy.linalg.solve_continuous_lyapunov(Ft, -np.outer(z[k], z[k]))
        gram[k] += W[n:, n:]
    gram = 0.5 * (gram + np.swapaxes(gram, 1, 2))
    return {"peak": peak, "center": center, "gram": gram, "end": z[:, :n] + z[:, n:],
            "t": np.asarray(ts), "x0": np.asarray(xs)}


def _error_system(sys: System, G, rows, vary):
    """The model of e' = (A + B1 G) e + B1 u + E v, outputs `rows` (E: the columns `vary`)."""
    r, n = sys.r, sys.n
    E = np.zeros((r, n, len(vary)))
    E[:, vary, np.arange(len(vary))] = 1.0
    A = sys.A + np.einsum("rnm,mk->rnk", sys.B1, G)
    return System.from_arrays({"A": A, "B1": sys.B1, "B2": E, "C": sys.C[:, rows], "D": sys.D[:, rows]},
                              {"err": (tuple(range(len(rows))), tuple(range(len(vary))))}, "model")


def error_gains(esys: System, K, solver, eps: float = EPS):
    """min gamma^2 over ONE X > 0 with A_ij X + X A_ij' + E E' < 0 (the decay blocks of
    `certify_gains`' energy-to-peak analysis, every ordered pair, A_ij = A_i + B1_i K_j) and
    (C_ij X C_ij')_ll <= gamma^2 for every row l and pair: the same optimum as `certify_gains`'
    peak analysis, whose row blocks [[X, X C_ij'], [C_ij X, Q_ij]] >= 0 with diag(Q_ij) <=
    gamma^2 reduce, for fixed gains, to these linear rows (Q_ij = C_ij X C_ij'), so the SDP
    has X and gamma^2 only. State-scaled as `certify_gains` (scaling.py). -> (X unscaled,
    SolverOutcome); the point is judged by the caller's checks (decay margins, row values)."""
    sc = compute_scaling(esys, "auto")
    ss = sc.apply(esys)
    Ks = K / sc.tu[None, :, None] * sc.t[None, None, :]
    n, r, p = ss.n, ss.r, ss.B2.shape[2]
    Xv, g2 = cp.Variable((n, n), symmetric=True), cp.Variable()
    cons, R = [], []
    for i in range(r):
        for j in range(r):
            Aij = ss.A[i] + ss.B1[i] @ Ks[j]
            blk = _peak.decay_common_expr(Aij, np.zeros((n, 0)), np.zeros((0, n)), Xv, ss.B2[i])
            cons.append(-blk - eps * np.eye(n + p) >> 0)
            Cij = ss.C[i] + ss.D[i] @ Ks[j]
            R.append(np.einsum("la,lb->lab", Cij, Cij).reshape(len(Cij), -1))
    cons.append(np.vstack(R) @ cp.vec(Xv, order="F") <= g2)
    out = solver.solve(cp.Problem(cp.Minimize(g2), cons), "energy-to-peak gains of the bump's error system",
                       [g2, Xv])
    return sc.unscale_x(np.asarray(Xv.value)), out


def varying_rows(sys: System) -> np.ndarray:
    """The state rows where A_i or B1_i differ between rules (where the error input enters)."""
    d = np.any(np.abs(sys.A - sys.A[:1]) > 0, axis=(0, 2)) | np.any(np.abs(sys.B1 - sys.B1[:1]) > 0, axis=(0, 2))
    return np.flatnonzero(d)


def grid_cells(splits) -> list[tuple[np.ndarray, np.ndarray]]:
    """Uniform tiling of [0, 1]^k: splits[k] cells along coordinate k."""
    edges = [np.linspace(0.0, 1.0, s + 1) for s in splits]
    out = []
    for idx in itertools.product(*(range(s) for s in splits)):
        lo = np.array([e[i] for e, i in zip(edges, idx, strict=True)])
        hi = np.array([e[i + 1] for e, i in zip(edges, idx, strict=True)])
        out.append((lo, hi))
    return out


def tiling_gap(cells) -> str | None:
    """None when the cells tile [0, 1]^k: inside it, interiors pairwise disjoint and volumes
    summing to 1 (then their closed union is the box); else the reason."""
    vol = sum(float(np.prod(hi - lo)) for lo, hi in cells)
    if abs(vol - 1.0) > 1e-9:
        return f"cells: volumes sum to {vol:.12g}, not 1 (the box is not covered)"
    for (a, (lo1, hi1)), (b, (lo2, hi2)) in itertools.combinations(enumerate(cells), 2):
        if np.all(np.minimum(hi1, hi2) - np.maximum(lo1, lo2) > 1e-12):
            return f"cells: cells {a} and {b} overlap"
    return None


def bump_bound(model, K: Float[np.ndarray, "r m n"], rules, road: SineBumps, rows, *, cells=None, G=None,
               row_scale=None, t_end: float = 2.0, dt: float = DT, solver=None) -> BumpCertificate:
    """The certified peak of output rows `rows` along `road`, for every constant theta in
    [0, 1]^k (docs/METHOD.md section 12, "The bump itself").

    model: the T-S model (every rule a vertex of the premise box, `rules` "r k" its 0/1
    corner); K: PDC gains; G "m n": the linear matched term g(x) = G x (None: 0); rows: output
    indices; cells: [(lo, hi)] tiling [0, 1]^k (default: each coordinate halved, `grid_cells`);
    row_scale(theta "v k") -> "v len(rows)" multiplies the rows
    (monotone in each coordinate: its maximum over a cell is at a vertex). The error gains
    come from one SDP over the whole box (`error_gains`), solved once for every cell; the
    small dense matrix work runs with BLAS limited to one thread (threadpoolctl, when
    installed), faster than many on these sizes."""
    from .solver import Auto

    sys = as_system(model)
    K = check_rule_gains(sys, K)
    r, n, m = sys.r, sys.n, sys.m
    rules = np.asarray(rules)
    if rules.shape[0] != r or not np.isin(rules, (0, 1)).all():
        raise ValueError(f"rules: expected a 0/1 array with {r} rows (one corner per rule), got shape {rules.shape}")
    kdim = rules.shape[1]
    if r != 2 ** kdim or len({tuple(row) for row in rules.tolist()}) != r:
        raise ValueError(f"rules: the {r} rules must be the {2 ** kdim} distinct corners of the premise box")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be finite and > 0, got {dt}")
    if len(road.delays) != sys.B2.shape[2]:
        raise ValueError(f"road: {len(road.delays)} delays for {sys.B2.shape[2]} disturbance columns")
    if np.any(np.abs(sys.B2 - sys.B2[:1]) > 0):
        raise ValueError("model: B2 differs between rules; the bump bound needs one B2")
    rows = tuple(int(k) for k in rows)
    if not rows or any(not 0 <= k < sys.C.shape[1] for k in rows):
        raise ValueError(f"rows: output indices in 0..{sys.C.shape[1] - 1}, got {rows}")
    G = np.zeros((m, n)) if G is None else np.asarray(G, float)
    if G.shape != (m, n):
        raise ValueError(f"G: expected shape {(m, n)}, got {G.shape}")
    if not t_end > max(road.delays) + road.duration:
        raise ValueError(f"t_end: must exceed the last bump's end {max(road.delays) + road.duration}")
    cells = grid_cells((2,) * kdim) if cells is None else list(cells)
    cells = [(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in cells]
    if any(lo.shape != (kdim,) or hi.shape != (kdim,) or np.any(lo < 0) or np.any(hi > 1) or np.any(hi <= lo)
           for lo, hi in cells):
        raise ValueError(f"cells: each (lo, hi) must have {kdim} coordinates with 0 <= lo < hi <= 1")

    # one common X for the error system over the whole box
    vary = varying_rows(sys)
    if vary.size == 0:  # one rule (or identical rules): no error input; any E gives a valid X for the tail
        vary = np.arange(n)
    esys = _error_system(sys, G, list(rows), vary)
    with _blas_limits(1):
        return _bump_bound(sys, esys, K, rules, road, rows, cells, G, row_scale, t_end, dt, solver or Auto())


def _bump_bound(sys, esys, K, rules, road, rows, cells, G, row_scale, t_end, dt, solver) -> BumpCertificate:
    r, n = sys.r, sys.n
    B2 = sys.B2[0]
    Cr, Dr = sys.C[:, rows], sys.D[:, rows]
    q = len(rows)
    X, _ = error_gains(esys, K, solver)
    reasons = []
    Ebox = esys.B2[0]
    margin = np.inf
    rowsX = np.zeros(q)
    for i in range(r):
        for j in range(r):
            Aij = esys.A[i] + esys.B1[i] @ K[j]
            margin = min(margin, _peak.decay_margin(Aij, X, Ebox))
            rowsX = np.maximum(rowsX, _peak.row_values(Cr[i] + Dr[i] @ K[j], X))
    if not margin > 0:
        reasons.append(f"error system: decay block margin {margin:.3g} <= 0")
    gamma = np.sqrt(rowsX)
    try:
        Xc = scipy.linalg.cho_factor(0.5 * (X + X.T))
    except np.linalg.LinAlgError:
        reasons.append("error system: X is not positive definite")
        Xc = None
    gap = tiling_gap(cells)
    if gap:
        reasons.append(gap)

    out = []
    for lo, hi in cells:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        c0 = 0.5 * (lo + hi)
        verts = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
        h0 = memberships(rules, c0)
        hv = memberships(rules, verts)                                # "v r"
        A0, B10 = np.tensordot(h0, sys.A, 1), np.tensordot(h0, sys.B1, 1)
        K0 = np.tensordot(h0, K, 1)
        Acl0 = A0 + B10 @ (K0 + G)
        if np.max(np.linalg.eigvals(Acl0).real) >= 0:
            reasons.append(f"cell {lo}-{hi}: the centre's loop is not Hurwitz")
            continue
        Av, B1v, Kv = (np.tensordot(hv, M, 1) for M in (sys.A, sys.B1, K))
        Cv, Dv = np.tensordot(hv, Cr, 1), np.tensordot(hv, Dr, 1)
        pair_rows = (Cv[:, None] + np.einsum("iqm,jmn->ijqn", Dv, Kv)).reshape(-1, n)   # "(v v q) n"
        pair_rows, inv = np.unique(pair_rows, axis=0, return_inverse=True)
        own = np.tensordot(h0, Cr, 1) + np.tensordot(h0, Dr, 1) @ K0
        delta = (Av[:, None] + np.einsum("inm,jmk->ijnk", B1v, Kv + G[None]) - Acl0).reshape(-1, n, n)
        tr = responses(Acl0, B2, road, t_end, delta, np.vstack([pair_rows, own]), dt)
        npr = len(pair_rows)
        pk = tr["peak"][:, :npr].max(axis=0)[inv.ravel()].reshape(-1, q).max(axis=0)
        center_peak = tr["center"][npr:]
        v2 = np.einsum("ian,knm,iam->ik", delta, tr["gram"], delta)   # ||delta_i e1_k||_2^2
        v_norm = float(np.sqrt(max(float(v2.max()), 0.0)))
        if Xc is not None:
            ends = tr["end"]
            vend = float(np.sqrt(max(float(np.max(np.einsum("kn,nk->k", ends, scipy.linalg.cho_solve(Xc, ends.T)))),
                                     0.0)))
        else:
            vend = np.inf
        tail = gamma * vend
        scale = np.ones(q) if row_scale is None else np.max(np.asarray(row_scale(verts), float), axis=0)
        bound = (np.maximum(pk, tail) + gamma * v_norm) * scale
        out.append(CellBound(lo=lo, hi=hi, bound=bound, center_peak=center_peak, peak=pk, tail=tail,
                             v_norm=v_norm, scale=scale))
    total = np.max(np.stack([c.bound for c in out]), axis=0) if out else np.full(q, np.inf)
    return BumpCertificate(bound=total, cells=tuple(out), gamma=gamma, X=X, decay_margin=float(margin),
                           t_end=float(t_end), dt=float(dt), reasons=tuple(reasons))
