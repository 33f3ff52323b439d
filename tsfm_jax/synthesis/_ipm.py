"""A primal-dual interior-point method for LMI problems with many small PSD blocks,
offered to cvxpy as a custom solver (`CvxpyIPM`; the design layer's solver object is
`solver.IPM`, whose fields are `solve_lmi`'s options).

The conic form cvxpy hands a solver is min c'x s.t. A_e x = b_e, h - G x in K, with K a
product of nonnegative rays and PSD cones. Every cone is treated as a PSD block (a ray is
a 1 x 1 block): S_k(x) = C_k - sum_a x_a F_ka, C_k, F_ka symmetric n_k x n_k (the
symmetric parts of what cvxpy writes: our LMIs are lower-block-triangular, see lmi.py).

Each iteration is a Mehrotra predictor-corrector step with the Nesterov-Todd scaling
W_k = R_k R_k' (R_k^-1 S_k R_k^-T = R_k' Z_k R_k = Lambda_k diagonal), solved through the
Schur complement H = sum_k H_k, H_k[a, b] = tr(F_ka W_k^-1 F_kb W_k^-1), a dense matrix
of the scalar variables only, with the equality constraints eliminated by a second
(small) Schur complement. Blocks of one size are grouped: the NT scalings, steps and
directions are batched over a group, and H_k is assembled per block from the sparse F_ka
and one dense product with W_k^-1 (`_schur`). Where H is an arrow (the design SDPs: gain
j's variables meet only themselves and the shared ones), it is factored per diagonal
block and through the border's Schur complement (`_arrow`, `_cholesky`).
A general-purpose sparse conic solver (Clarabel) instead factors a KKT matrix that holds
one dense n_k(n_k+1)/2 square block per cone; with ~130 blocks of 22 x 22 and ~750
variables (Example 2) the Schur complement is far smaller.

No homogeneous embedding: infeasibility is reported from the dual (primal) iterates
growing along a certificate direction, see `solve_lmi`. The returned point is what the
caller's a-posteriori certificate checks; this module claims only its own residuals.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
import time

import cvxpy.settings as _s
import numpy as np
import scipy.linalg
import scipy.sparse as sp
from cvxpy.constraints import PSD as _PSD, NonNeg as _NonNeg, Zero as _Zero
from cvxpy.reductions.solution import Solution as _Solution, failure_solution as _failure
from cvxpy.reductions.solvers import utilities as _util
from cvxpy.reductions.solvers.conic_solvers.conic_solver import ConicSolver as _ConicSolver

__all__ = ["SOLVER", "CvxpyIPM", "blas_threads", "solve_lmi"]

_BLAS_SETTERS: list | None = None
#: factor the Schur complement by its arrow structure where it has one (`_arrow`); False:
#: always the dense Cholesky (kept for comparisons: tests/test_design_ipm.py)
ARROW = True


def _blas_setters() -> list:
    """The `openblas_set_num_threads_local` functions of the OpenBLAS libraries loaded in
    this process (numpy's and scipy's wheels each bundle one); empty when none is found
    (another BLAS, or no /proc): `blas_threads` is then a no-op."""
    global _BLAS_SETTERS
    if _BLAS_SETTERS is None:
        paths = set()
        try:
            with open("/proc/self/maps") as f:
                paths |= {ln.split()[-1] for ln in f if "openblas" in ln.lower() and "/" in ln}
        except OSError:
            pass
        for mod in (np, scipy):
            root = os.path.dirname(os.path.dirname(mod.__file__))
            paths |= set(glob.glob(os.path.join(root, "*", "*openblas*")))
        out = []
        for p in sorted(paths):
            try:
                fn = getattr(ctypes.CDLL(p), "openblas_set_num_threads_local", None)
            except OSError:
                continue
            if fn is not None:
                fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_int]
                out.append(fn)
        _BLAS_SETTERS = out
    return _BLAS_SETTERS


@contextlib.contextmanager
def blas_threads(n: int | None):
    """Run the block with OpenBLAS limited to `n` threads in the calling thread (restored
    on exit; None: unchanged). The IPM's work is thousands of products and factorizations
    of 10-30 x 10-30 blocks plus one Schur-complement Cholesky: threads only add
    synchronization there. Measured (experiments/benchmarks/design.py, 2 loaded cores):
    the 4-rule half-car-size model took 5.3 s with OpenBLAS' default threads and 0.77 s
    with one."""
    prev = [] if n is None else [(f, f(int(n))) for f in _blas_setters()]
    try:
        yield
    finally:
        for f, old in reversed(prev):
            f(old)


class _Group:
    """Blocks of one size n, F stored as symmetrized triplets: block k, variable slot a,
    entry (i, j), value v (sorted by block, then slot); idx "nb na" maps slots to columns
    of x (padded with column 0), cnt[k] the slots in use; C "nb n n" (symmetric)."""

    def __init__(self, n, N, idx, cnt, k, a, i, j, v, C):
        self.n, self.N, self.idx, self.cnt = n, N, idx, cnt
        self.k, self.a, self.i, self.j, self.v, self.C = k, a, i, j, v, C
        self.nb, self.na = idx.shape

    def norms(self):
        """Frobenius norm of each F_ka, "nb na"."""
        return np.sqrt(np.bincount(self.k * self.na + self.a, weights=self.v ** 2,
                                   minlength=self.nb * self.na)).reshape(self.nb, self.na)

    def _sparse(self):
        """Per-block sparse copies of F (rebuilt after equilibration): BF[k] "(i a) j" and
        BG[k] "a (i j)" (CSR), for F_ka W_k^-1 (rows ordered so that the product reshapes
        to "i (a j)", the operand of one matrix product with W_k^-1) and <F_ka, T_kb> in
        one product each; pattern, flat: blocks with the same variables (the same columns of
        x, in the same slots) share a pattern, and flat[p] says where a c x c Schur block of
        pattern p adds into the N x N Schur complement, no position twice (`_schur` sums the
        blocks of a pattern first); Gs "(k i j) N" for G x and G'Z."""
        nb, n = self.nb, self.n
        k, a, i, j, v = self.k, self.a, self.i, self.j, self.v
        cut = np.searchsorted(k, np.arange(nb + 1))
        self.BF, self.BG, self.pattern, self.flat, self.pvars = [], [], [], [], []
        seen: dict[bytes, int] = {}
        for kk in range(nb):
            sl = slice(cut[kk], cut[kk + 1])
            c = self.cnt[kk]
            self.BF.append(sp.csr_matrix((v[sl], (i[sl] * c + a[sl], j[sl])), shape=(c * n, n)))
            self.BG.append(sp.csr_matrix((v[sl], (a[sl], i[sl] * n + j[sl])), shape=(c, n * n)))
            ix = self.idx[kk, :c]
            key = ix.tobytes()
            if key not in seen:
                seen[key] = len(self.flat)
                self.flat.append((ix[:, None] * self.N + ix[None, :]).ravel())
                self.pvars.append(ix)
            self.pattern.append(seen[key])
        self.Gs = sp.csr_matrix((v, ((k * n + i) * n + j, self.idx[k, a])), shape=(nb * n * n, self.N))
        self.GsT = self.Gs.T.tocsr()

    def op(self, x):
        """sum_a x_a F_ka "nb n n"."""
        return (self.Gs @ x).reshape(self.nb, self.n, self.n)

    def adj(self, Z, N):
        """(G' z) restricted to this group: <F_ka, Z_k> as a vector of R^N."""
        return self.GsT @ Z.reshape(-1)


def _sym(M):
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def _groups(G: sp.csr_matrix, h: np.ndarray, nonneg: int, psd: list[int]) -> list[_Group]:
    """Split the cone rows of (G, h) (rays first, then PSD cones column-major n^2 each) into
    size groups."""
    Gc = G.tocoo()
    blocks = [(1, r, r + 1) for r in range(nonneg)]
    off = nonneg
    for n in psd:
        blocks.append((n, off, off + n * n))
        off += n * n
    starts = np.array([a for _, a, _ in blocks] + [off])
    sizes = np.array([n for n, _, _ in blocks])
    blk = np.searchsorted(starts, Gc.row, side="right") - 1  # block of each nonzero
    pos = Gc.row - starts[blk]
    order = np.lexsort((Gc.col, blk))
    blk, pos, col, val = blk[order], pos[order], Gc.col[order], Gc.data[order]
    out = []
    for n in sorted(set(sizes.tolist())):
        ks = np.nonzero(sizes == n)[0]
        local = np.full(len(blocks), -1)
        local[ks] = np.arange(len(ks))
        m = local[blk] >= 0
        b_, p_, c_, v_ = local[blk[m]], pos[m], col[m], val[m]
        # distinct (block, column) pairs -> local variable slot a within the block
        key = b_ * (G.shape[1] + 1) + c_
        uk, inv = np.unique(key, return_inverse=True)
        ub = uk // (G.shape[1] + 1)
        first = np.searchsorted(ub, np.arange(len(ks)))
        slot_of_key = np.arange(len(uk)) - first[ub]
        na = max(1, int(np.bincount(ub, minlength=len(ks)).max(initial=1)))
        idx = np.zeros((len(ks), na), dtype=np.int64)
        idx[ub, slot_of_key] = uk % (G.shape[1] + 1)
        slot = slot_of_key[inv]
        # column-major vec: position p = i + n j -> entry (i, j); symmetric part: half of
        # each value at (i, j) and at (j, i), duplicates summed, exact zeros dropped
        ii, jj = p_ % n, p_ // n
        kk = np.concatenate([b_, b_])
        aa = np.concatenate([slot, slot])
        i2, j2 = np.concatenate([ii, jj]), np.concatenate([jj, ii])
        key = ((kk * na + aa) * n + i2) * n + j2
        ukey, kinv = np.unique(key, return_inverse=True)
        vv = np.bincount(kinv, weights=np.concatenate([v_, v_]) * 0.5, minlength=len(ukey))
        keep = vv != 0
        ukey, vv = ukey[keep], vv[keep]
        t_, jj_ = np.divmod(ukey, n)
        t_, ii_ = np.divmod(t_, n)
        kb_, aa_ = np.divmod(t_, na)
        cnt = np.zeros(len(ks), dtype=np.int64)
        np.maximum.at(cnt, kb_, aa_ + 1)
        C = np.zeros((len(ks), n * n))
        hb = np.asarray(h, float)
        for t, kb in enumerate(ks):
            C[t] = hb[blocks[kb][1]:blocks[kb][2]]
        C = C.reshape(len(ks), n, n).swapaxes(1, 2)
        out.append(_Group(n, G.shape[1], idx, [int(t) for t in cnt], kb_, aa_, ii_, jj_, vv, _sym(C)))
    return out


class _Scaling:
    """NT scaling of one group: R with R^-1 S R^-T = R' Z R = diag(lam), kept as P = R^-1
    (R itself, Ls V diag(lam^-1/2), is never needed: directions map S by P and Z by P')."""

    def __init__(self, S, Z):
        Ls = np.linalg.cholesky(S)
        Lz = np.linalg.cholesky(Z)
        U, lam, Vt = np.linalg.svd(np.swapaxes(Lz, -1, -2) @ Ls)
        del U
        self.lam = lam
        sq = np.sqrt(lam)
        Lsinv = np.linalg.inv(Ls)
        self.P = sq[:, :, None] * (Vt @ Lsinv)  # diag(sqrt lam) V' Ls^-1
        self.Winv = np.swapaxes(self.P, -1, -2) @ self.P  # W^-1 = P'P

    def to_scaled_s(self, M):  # P M P'
        return self.P @ M @ np.swapaxes(self.P, -1, -2)

    def from_scaled_z(self, M):  # P' M P
        return np.swapaxes(self.P, -1, -2) @ M @ self.P


def _schur(groups, scal, N):
    """H = sum_k H_k, H_k[a, b] = <F_ka, W_k^-1 F_kb W_k^-1> (W = I when scal is None).

    Per block: Y = [F_a W^-1]_a (sparse F, rows "i (a j)"), T = W^-1 Y = [W^-1 F_a W^-1]_a
    in ONE matrix product (n x n times n x c n), then H_k = BG_k T' (sparse F again). A
    block's operands stay in cache, which on a CPU beats one batched product over all
    blocks (measured ~3x on Example 2's 22 x 22 group); one product per block instead of
    c small ones took the step from 124-132 ms to 74-118 ms on Example 2 (same runs, a
    loaded 2-core machine). The H_k of blocks that share their variables (a pattern,
    `_Group._sparse`) are summed first and each sum is added into H at its positions: one
    bincount of every block's part into N x N had taken 23% of the assembly (Example 2:
    35 -> 21 ms per assembly). Neither a block-diagonal batch of all of a group's blocks
    (70-103 ms against 39-41 ms) nor two threads over the blocks (42-54 ms against 30-35
    ms; the per-block work holds the GIL) was faster, measured on Example 2's data."""
    H = np.zeros(N * N)
    for g, sc in zip(groups, scal, strict=True):
        n = g.n
        Wi = None if sc is None else sc.Winv
        acc = [None] * len(g.flat)  # the sum of each pattern's blocks
        for k in range(g.nb):
            c = g.cnt[k]
            if c == 0:
                continue
            if Wi is None:
                Hk = (g.BG[k] @ g.BG[k].T).toarray().ravel()
            elif n == 1:
                f = g.BG[k].toarray()[:, 0] * Wi[k, 0, 0]
                Hk = np.outer(f, f).ravel()
            else:
                T = Wi[k] @ (g.BF[k] @ Wi[k]).reshape(n, c * n)  # T[i, (b j)] = (W^-1 F_b W^-1)[i, j]
                Hk = (g.BG[k] @ T.reshape(n, c, n).transpose(0, 2, 1).reshape(n * n, c)).ravel()
            p = g.pattern[k]
            if acc[p] is None:
                acc[p] = Hk
            else:
                acc[p] += Hk
        for where, Hp in zip(g.flat, acc, strict=True):
            if Hp is not None:
                H[where] += Hp  # no position twice within a pattern
    return H.reshape(N, N)


class _Arrow:
    """The sparsity of the Schur complement H when it is an arrow: after a symmetric
    permutation, [[D, E], [E', F]] with D block diagonal. The design SDPs have it: a
    block of rule pair (i, j) holds the variables of gain j (G_j, Y_j) and the shared
    ones (X, gamma, the H2 bounds), so H couples gain j's variables only with themselves
    and with the shared "border" (Example 2, basis form: 8 diagonal blocks of 64, two of 3
    and a border of 74, N = 592; 16 rules: 16 of 64, N = 1104). H is then factored per
    diagonal block and through the border's Schur complement S = F - E' D^-1 E, about
    r (64^3 / 3 + 64^2 74) + 74^3 / 3 flops against N^3 / 3 for the dense Cholesky
    (16 rules: 4 ms against 15 ms per factorization, measured on the 2-core machine).

    parts: index arrays "k s" (the diagonal blocks, grouped by size s); border: indices."""

    def __init__(self, parts, border):
        self.parts, self.border = parts, border


def _arrow(groups, N: int) -> _Arrow | None:
    """The arrow structure of H (structural nonzeros: the union of the patterns' c x c
    squares), or None where it does not pay: the border is the variables coupled with more
    than half of all, the diagonal blocks are the connected components of the rest; None
    unless that leaves two or more components, the largest at most half of N, and a
    factorization at most a third of the dense one's flops."""
    if N < 64:
        return None
    pv = [ix for g in groups for ix in g.pvars]
    rows = np.concatenate([np.full(len(ix), t) for t, ix in enumerate(pv)])
    P = sp.csr_matrix((np.ones(len(rows)), (rows, np.concatenate(pv))), shape=(len(pv), N))
    A = (P.T @ P).tocsr()  # structural nonzeros of H
    deg = np.diff(A.indptr)
    border = np.nonzero(deg > N // 2)[0]
    rest = np.nonzero(deg <= N // 2)[0]
    if len(rest) < 2:
        return None
    from scipy.sparse.csgraph import connected_components

    ncomp, label = connected_components(A[rest][:, rest], directed=False)
    sizes = np.bincount(label, minlength=ncomp)
    nb = len(border)
    flops = float(np.sum(sizes.astype(float) ** 3 / 3 + sizes.astype(float) ** 2 * nb + sizes * nb ** 2)) \
        + nb ** 3 / 3
    if ncomp < 2 or sizes.max() > N // 2 or flops > N ** 3 / 9:
        return None
    members = [rest[label == c] for c in range(ncomp)]
    parts = [np.stack([m for m in members if len(m) == n]) for n in sorted(set(sizes.tolist()))]
    return _Arrow(parts, border)


def _cholesky(H, dg, r, arrow: _Arrow | None):
    """A Cholesky factorization L L' of H + r diag(dg) (LinAlgError if not positive
    definite): returns solve(R) -> (L L')^-1 R and half(R) -> L^-1 R (its rows in the
    factor's own order), R "N" or "N q"."""
    if arrow is None:
        cf = scipy.linalg.cho_factor(H + np.diag(r * dg), lower=True, check_finite=False)
        return (lambda R: scipy.linalg.cho_solve(cf, R, check_finite=False),
                lambda R: scipy.linalg.solve_triangular(cf[0], R, lower=True, check_finite=False))
    b = arrow.border
    blocks = []
    Sf = H[np.ix_(b, b)] + np.diag(r * dg[b])
    for ix in arrow.parts:
        D = H[ix[:, :, None], ix[:, None, :]]
        D = D + (r * dg[ix])[:, :, None] * np.eye(ix.shape[1])[None]
        L = np.linalg.cholesky(D)  # LinAlgError where a block is not positive definite
        Li = np.empty_like(L)  # "k s s", L^-1 per diagonal block (LAPACK's triangular inverse)
        for k in range(len(L)):
            Li[k], info = scipy.linalg.lapack.dtrtri(L[k], lower=1)
            if info != 0:
                raise np.linalg.LinAlgError("singular Cholesky factor")
        W = Li @ H[ix[:, :, None], b[None, None, :]]  # L^-1 E, "k s nb"
        Sf -= W.reshape(-1, len(b)).T @ W.reshape(-1, len(b))
        blocks.append((ix, Li, W))
    cf = scipy.linalg.cho_factor(Sf, lower=True, check_finite=False)

    # in the permuted order L = [[L_D, 0], [W', L_S]]: L^-1 R = [L_D^-1 R_D; L_S^-1 (R_b - W' L_D^-1 R_D)]
    def forward(R2):
        ys = [Li @ R2[ix] for ix, Li, _ in blocks]  # "k s q"
        rb = R2[b]
        for (_, _, W), y in zip(blocks, ys, strict=True):
            rb = rb - W.reshape(-1, len(b)).T @ y.reshape(-1, R2.shape[1])
        return ys, rb

    def solve(R):
        R2 = R.reshape(R.shape[0], -1)  # "N q"
        ys, rb = forward(R2)
        out = np.empty(R2.shape)
        xb = scipy.linalg.cho_solve(cf, rb, check_finite=False)
        out[b] = xb
        for (ix, Li, W), y in zip(blocks, ys, strict=True):
            out[ix] = np.swapaxes(Li, 1, 2) @ (y - W @ xb)
        return out.reshape(R.shape)

    def half(R):
        R2 = R.reshape(R.shape[0], -1)
        ys, rb = forward(R2)
        yb = scipy.linalg.solve_triangular(cf[0], rb, lower=True, check_finite=False)
        return np.concatenate([y.reshape(-1, R2.shape[1]) for y in ys] + [yb]).reshape((-1,) + R.shape[1:])

    return solve, half


def _kkt(H, Ae, reg, arrow: _Arrow | None = None):
    """Factor [[H, Ae'], [Ae, 0]]: returns solve(r1, r2) -> (dx, dy) (with iterative
    refinement against the unregularized H). H is regularized by reg * max diag, raised
    by factors of 100 from 1e-14 if the Cholesky factorization fails; arrow: H's arrow
    structure (`_arrow`), factored per diagonal block, or None (dense)."""
    dg = np.maximum(np.abs(np.diag(H)), 1e-300)
    hsolve = None
    for r in [reg] + [1e-14 * 100.0 ** k for k in range(5)]:
        if r < reg:
            continue
        try:
            hsolve, half = _cholesky(H, dg, r, arrow)
            break
        except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
            continue
    if hsolve is None:
        raise np.linalg.LinAlgError("Schur complement not positive definite")
    if Ae.shape[0]:
        Aed = Ae.toarray() if sp.issparse(Ae) else np.asarray(Ae)
        # Ae H^-1 Ae' = M'M with M = L^-1 Ae' (H = L L'): one triangular solve with the
        # equalities as right-hand sides, where H^-1 Ae' took two
        M = half(Aed.T)
        Se = M.T @ M
        cfe = scipy.linalg.cho_factor(Se + 1e-14 * max(1.0, float(np.diag(Se).max())) * np.eye(Se.shape[0]),
                                      lower=True, check_finite=False)
    else:
        Aed = cfe = None

    def solve(r1, r2):
        u = hsolve(r1)
        if Aed is None:
            return u, np.zeros(0)
        dy = scipy.linalg.cho_solve(cfe, Aed @ u - r2, check_finite=False)
        return u - hsolve(Aed.T @ dy), dy

    def refine(r1, r2, k=4):
        dx, dy = solve(r1, r2)
        scale = max(float(np.abs(r1).max(initial=0.0)), float(np.abs(r2).max(initial=0.0)), 1e-300)
        for _ in range(k):
            e1 = r1 - H @ dx - (Aed.T @ dy if Aed is not None else 0.0)
            e2 = r2 - (Aed @ dx if Aed is not None else 0.0)
            if max(float(np.abs(e1).max(initial=0.0)), float(np.abs(e2).max(initial=0.0))) <= 1e-14 * scale:
                break
            ex, ey = solve(e1, e2)
            dx, dy = dx + ex, dy + ey
        return dx, dy

    return refine


def _max_step(lam, D):
    """Largest alpha with diag(lam) + alpha D > 0 (per block, then min), capped at 1e30."""
    isq = 1.0 / np.sqrt(lam)
    M = isq[:, :, None] * D * isq[:, None, :]
    emin = np.linalg.eigvalsh(_sym(M))[:, 0].min()
    return 1e30 if emin >= 0 else -1.0 / emin


def _jordan_div(lam, B):
    """U with diag(lam) o U = B, o the symmetrized product: U_ij = 2 B_ij / (l_i + l_j)."""
    return 2.0 * B / (lam[:, :, None] + lam[:, None, :])


def _direction(sc, kkt, Gop, Gadj, bx, by, bz, bs):
    """Solve diag(lam) o (P dS P' + R' dZ R) = bs, G dx + dS = bz, G'dZ + A'dy = bx,
    A dx = by (per block, o the symmetrized product) through the Schur complement."""
    Ut = [_jordan_div(s.lam, b) for s, b in zip(sc, bs, strict=True)]
    q = [s.from_scaled_z(u - s.to_scaled_s(z)) for s, u, z in zip(sc, Ut, bz, strict=True)]
    dx, dy = kkt(bx - Gadj(q), by)
    dS = [z - gd for z, gd in zip(bz, Gop(dx), strict=True)]
    dSt = [s.to_scaled_s(d) for s, d in zip(sc, dS, strict=True)]
    dZt = [u - d for u, d in zip(Ut, dSt, strict=True)]
    dZ = [s.from_scaled_z(d) for s, d in zip(sc, dZt, strict=True)]
    return dx, dy, dS, dZ, dSt, dZt


def _equilibrate(groups, Ae, N, iters=8, lo=1e-4, hi=1e4):
    """Ruiz scaling in place: block k multiplied by d_k, variable a by e_a (x = e x_hat),
    equality row i by r_i, so the Frobenius norms ||d_k e_a F_ka|| and |r_i e_a Ae_ia| are
    near one at their maxima. Returns (e, d per group, r)."""
    e = np.ones(N)
    d = [np.ones(g.nb) for g in groups]
    Ae = Ae.tocsr().astype(float)
    r = np.ones(Ae.shape[0])
    nrm = [g.norms() for g in groups]
    Aabs = abs(Ae).tocsc()
    for _ in range(iters):
        colmax = np.zeros(N)
        for g, B, dk in zip(groups, nrm, d, strict=True):
            Bs = B * dk[:, None] * e[g.idx]
            np.maximum.at(colmax, g.idx.ravel(), Bs.ravel())
            rowmax = Bs.max(axis=1)
            dk *= 1.0 / np.sqrt(np.where(rowmax > 0, rowmax, 1.0))
        if Ae.shape[0]:
            As = sp.diags(r) @ Aabs @ sp.diags(e)
            colmax = np.maximum(colmax, np.asarray(As.max(axis=0).todense()).ravel())
            rm = np.asarray(As.max(axis=1).todense()).ravel()
            r *= 1.0 / np.sqrt(np.where(rm > 0, rm, 1.0))
        e *= 1.0 / np.sqrt(np.where(colmax > 0, colmax, 1.0))
        np.clip(e, lo, hi, out=e)
        for dk in d:
            np.clip(dk, lo, hi, out=dk)
        np.clip(r, lo, hi, out=r)
    for g, dk in zip(groups, d, strict=True):
        g.v = g.v * dk[g.k] * e[g.idx[g.k, g.a]]
        g.C *= dk[:, None, None]
    return e, d, r


def solve_lmi(c, Ae, be, G, h, nonneg, psd, *, tol=1e-7, max_iter=100, verbose=False,
              reg=0.0, equilibrate=True):
    """min c'x s.t. Ae x = be, h - G x in K (nonneg rays, then PSD cones vectorized
    column-major, their symmetric parts constrained).

    Returns {status: "optimal" | "optimal_inaccurate" | "infeasible" | "unbounded" |
    "solver_error", x, y (equality duals), z (cone duals, same layout as h), iterations,
    seconds, pres, dres, gap}. Stopping: relative primal residual, dual residual and
    relative gap all <= tol ("optimal"); <= sqrt(tol) after max_iter or a stalled step
    ("optimal_inaccurate"). Without convergence the best iterate (smallest max of the three
    measures) is returned, not the last one; the iteration stops early when the measures grow
    1000-fold from a best point already within sqrt(tol) (the KKT solves have run out of
    accuracy as mu -> 0: seen at tol 1e-10 on Example 1's design SDP, whose dual residual went
    from 1e-8 to 2e-5 in two iterations). The data are Ruiz-equilibrated first (`_equilibrate`)."""
    t0 = time.perf_counter()
    N = G.shape[1]
    groups = _groups(G, h, nonneg, psd)
    Ae = sp.csr_matrix(Ae) if Ae is not None else sp.csr_matrix((0, N))
    be = np.asarray(be, float) if be is not None else np.zeros(0)
    c = np.asarray(c, float)
    if equilibrate:
        e, d, r = _equilibrate(groups, Ae, N)
    else:
        e, d, r = np.ones(N), [np.ones(g.nb) for g in groups], np.ones(Ae.shape[0])
    for g in groups:
        g._sparse()
    Ae0, be0 = Ae, be
    Ae = (sp.diags(r) @ Ae @ sp.diags(e)).tocsr()
    be = r * be
    c = e * c
    sig = 1.0 / max(1.0, float(np.abs(c).max(initial=0.0)))
    c = sig * c
    out = _core(groups, c, Ae, be, N, tol=tol, max_iter=max_iter, verbose=verbose, reg=reg)
    out["x"] = e * out["x"]
    if Ae0.shape[0] and out["status"] in ("optimal", "optimal_inaccurate"):
        # the equalities (e.g. the eigenstructure constraints, eq. (49)) hold to the
        # solver's tolerance; project x onto them exactly (least-norm correction): it moves
        # the PSD blocks by O(residual), far inside their strictness margin
        Ad = Ae0.toarray()
        res = Ad @ out["x"] - be0
        out["x"] = out["x"] - Ad.T @ np.linalg.lstsq(Ad @ Ad.T, res, rcond=None)[0]
        out["eq_residual"] = {"before": float(np.abs(res).max(initial=0.0)),
                              "after": float(np.abs(Ad @ out["x"] - be0).max(initial=0.0))}
    out["y"] = r * out["y"] / sig
    Z = [Zg * dk[:, None, None] / sig for Zg, dk in zip(out.pop("Z"), d, strict=True)]
    out["value"] = out["value"] / sig
    # cone duals in cvxpy's layout (rays, then column-major n^2 per cone)
    z = np.zeros(h.shape[0])
    per_size = {g.n: Zg for g, Zg in zip(groups, Z, strict=True)}
    if nonneg:
        z[:nonneg] = per_size[1][:nonneg, 0, 0]
    used = {n: 0 for n in per_size}
    used[1] = nonneg
    off = nonneg
    for n in psd:
        z[off:off + n * n] = per_size[n][used[n]].T.reshape(-1)
        used[n] += 1
        off += n * n
    out["z"] = z
    out["seconds"] = time.perf_counter() - t0
    return out


def _core(groups, c, Ae, be, N, *, tol, max_iter, verbose, reg):
    deg = sum(g.nb * g.n for g in groups)

    def Gop(x):
        return [g.op(x) for g in groups]

    def Gadj(Zs):
        out = np.zeros(N)
        for g, Z in zip(groups, Zs, strict=True):
            out += g.adj(Z, N)
        return out

    def inner(As, Bs):
        return sum(float(np.einsum("kij,kij->", a, b)) for a, b in zip(As, Bs, strict=True))

    C = [g.C for g in groups]
    nh = np.sqrt(inner(C, C))
    nc = float(np.linalg.norm(c))
    nb_ = float(np.linalg.norm(be))

    # initial point (as CVXOPT's conelp): least squares x, minimum-norm z, shifted inside
    H0 = _schur(groups, [None] * len(groups), N)
    arrow = _arrow(groups, N) if ARROW else None
    kkt = _kkt(H0, Ae, 1e-10, arrow)
    x, _ = kkt(Gadj(C), be)
    S = [Cg - Gx for Cg, Gx in zip(C, Gop(x), strict=True)]
    v, y = kkt(-c, np.zeros(Ae.shape[0]))
    Z = Gop(v)

    def shift(Ms):
        """M + (1 - lam_min) I unless M is already inside the cone (CVXOPT's rule)."""
        emin = min(float(np.linalg.eigvalsh(M)[:, 0].min()) for M in Ms)
        if emin > 1e-8 * max(np.sqrt(inner(Ms, Ms)), 1.0):
            return Ms
        return [M + (1.0 - emin) * np.eye(M.shape[-1])[None] for M in Ms]

    # z = G v satisfies G'z + Ae'y + c = 0 (the min-norm dual point), then both shifted inside
    S, Z = shift(S), shift(Z)
    status, it = "solver_error", 0
    hist = {}
    best = None  # (max(pres, dres, gap), x, y, S, Z, hist) of the best iterate
    for it in range(1, max_iter + 1):
        Gx = Gop(x)
        rz = [gx + s - cc for gx, s, cc in zip(Gx, S, C, strict=True)]
        GtZ = Gadj(Z)
        Aty = Ae.T @ y if Ae.shape[0] else np.zeros(N)
        rx = c + GtZ + Aty
        Ax = Ae @ x if Ae.shape[0] else np.zeros(0)
        ry = Ax - be
        sz = inner(S, Z)
        mu = sz / deg
        pcost = float(c @ x)
        dcost = -inner(C, Z) - float(be @ y)
        pres = max(np.sqrt(inner(rz, rz)) / (1.0 + max(nh, np.sqrt(inner(Gx, Gx)))),
                   float(np.linalg.norm(ry)) / (1.0 + max(nb_, float(np.linalg.norm(Ax)))))
        dres = float(np.linalg.norm(rx)) / (1.0 + max(nc, float(np.linalg.norm(GtZ)),
                                                      float(np.linalg.norm(Aty))))
        gap = sz
        rgap = gap / max(1.0, min(abs(pcost), abs(dcost)))
        hist = {"pres": pres, "dres": dres, "gap": rgap, "pcost": pcost, "dcost": dcost}
        score = max(pres, dres, rgap)
        if best is None or score < best[0]:
            best = (score, x, y, S, Z, dict(hist))
        elif score > 1e3 * best[0] and best[0] <= np.sqrt(tol):
            # the residuals diverge from a point already within sqrt(tol) (the KKT solves have
            # run out of accuracy as mu -> 0): stop; the best point is returned below
            status = "stalled"
            break
        if verbose:
            print(f"{it:3d} pcost {pcost:+.6e} dcost {dcost:+.6e} gap {rgap:.1e} pres {pres:.1e} "
                  f"dres {dres:.1e} mu {mu:.1e}")
        if pres <= tol and dres <= tol and rgap <= tol:
            status = "optimal"
            break
        # certificates (no embedding): a dual ray (h'z + b'y < 0, G'z + A'y ~ 0) proves primal
        # infeasibility, a primal ray (c'x < 0, G x + s ~ h, A x ~ b) unboundedness; the
        # iterates run off along them, so test the normalized residuals once the ray's
        # objective dominates the other one. The infeasibility test asks only that
        # -(h'z + b'y) exceed max(1, |c'x|) (it asked 1e6 times that, which the primal
        # iterates, drifting too, often kept out of reach: solver_error after max_iter).
        # Measured on 112 solves (Examples 1 and 2, the 16-rule model, the pendulum, the
        # peak design, the flexible arm with input bounds 14 and 200): no solve that ends
        # optimal passes it at any iteration; the 20 infeasible attempts stop after 23-57
        # iterations (635 in all) instead of 41-100 (1724, 11 of them solver_error)
        hz = -dcost
        if hz < -max(1.0, abs(pcost)) and np.linalg.norm(rx - c) / -hz < tol:
            status = "infeasible"
            break
        if pcost < -1e6 * max(1.0, abs(dcost)) and np.sqrt(inner(rz, rz)) / -pcost < tol and \
                float(np.linalg.norm(ry)) / -pcost < tol:
            status = "unbounded"
            break
        try:
            sc = [_Scaling(s, z) for s, z in zip(S, Z, strict=True)]
        except np.linalg.LinAlgError:
            status = "solver_error"
            break
        H = _schur(groups, sc, N)
        try:
            kkt = _kkt(H, Ae, reg, arrow)
        except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
            status = "solver_error"
            break

        lamsq = [s.lam[:, :, None] * np.eye(s.lam.shape[1])[None] * s.lam[:, None, :] for s in sc]
        bz0 = [-r for r in rz]
        # predictor
        dx, dy, dS, dZ, dSt, dZt = _direction(sc, kkt, Gop, Gadj, -rx, -ry, bz0, [-m for m in lamsq])
        a_p = min(_max_step(s.lam, d) for s, d in zip(sc, dSt, strict=True))
        a_d = min(_max_step(s.lam, d) for s, d in zip(sc, dZt, strict=True))
        a = min(1.0, a_p, a_d)
        mu_aff = inner([s + a * d for s, d in zip(S, dS, strict=True)],
                       [z + a * d for z, d in zip(Z, dZ, strict=True)]) / deg
        sigma = min(1.0, max(0.0, mu_aff / mu)) ** 3
        # corrector
        bs = []
        for s, m, ds, dz in zip(sc, lamsq, dSt, dZt, strict=True):
            corr = _sym(ds @ dz)
            bs.append(-m - corr + sigma * mu * np.eye(s.lam.shape[1])[None])
        dx, dy, dS, dZ, dSt, dZt = _direction(sc, kkt, Gop, Gadj, -rx, -ry, bz0, bs)
        a_p = min(_max_step(s.lam, d) for s, d in zip(sc, dSt, strict=True))
        a_d = min(_max_step(s.lam, d) for s, d in zip(sc, dZt, strict=True))
        a = min(1.0, 0.99 * min(a_p, a_d))
        if a < 1e-10:
            status = "stalled"
            break
        x = x + a * dx
        y = y + a * dy if Ae.shape[0] else y
        S = [_sym(s + a * d) for s, d in zip(S, dS, strict=True)]
        Z = [_sym(z + a * d) for z, d in zip(Z, dZ, strict=True)]
    else:
        status = "max_iter"
    if status in ("stalled", "max_iter", "solver_error") and best is not None:
        _, x, y, S, Z, hist = best  # not converged: the best iterate, not the last one
    hist["stop"] = status
    if status in ("stalled", "max_iter", "solver_error") and hist:
        lim = np.sqrt(tol)
        if hist["pres"] <= lim and hist["dres"] <= lim and hist["gap"] <= lim:
            status = "optimal_inaccurate"
        elif status != "solver_error":
            status = "solver_error"
    return {"status": status, "x": x, "y": y, "Z": Z, "iterations": it, "value": float(c @ x), **hist}


# ---------------------------------------------------------------------------------------
# cvxpy interface
# ---------------------------------------------------------------------------------------
_STATUS = {"optimal": _s.OPTIMAL, "optimal_inaccurate": _s.OPTIMAL_INACCURATE,
           "infeasible": _s.INFEASIBLE, "unbounded": _s.UNBOUNDED, "solver_error": _s.SOLVER_ERROR}


class CvxpyIPM(_ConicSolver):
    """cvxpy custom solver wrapping `solve_lmi` (use ONE instance, `SOLVER`: cvxpy caches
    the compiled problem per solver object). Options: those of `solve_lmi` (tol 1e-7,
    max_iter 100, reg, equilibrate), verbose, threads (OpenBLAS threads during the solve,
    default 1, see `blas_threads`; None: unchanged)."""

    MIP_CAPABLE = False
    SUPPORTED_CONSTRAINTS = [_Zero, _NonNeg, _PSD]

    def name(self):
        return "TSFM_IPM"

    def import_solver(self):
        return None

    def cite(self, data):
        return ""

    def solve_via_data(self, data, warm_start, verbose, solver_opts, solver_cache=None):
        dims = data[_ConicSolver.DIMS]
        A = sp.csr_matrix(data[_s.A])
        b = np.asarray(data[_s.B], float)
        c = np.asarray(data[_s.C], float)
        nz = int(dims.zero)
        if dims.soc or dims.exp or getattr(dims, "p3d", None):
            raise ValueError("ipm: only zero, nonnegative and PSD cones are supported")
        opts = dict(solver_opts)
        opts["verbose"] = bool(verbose or opts.get("verbose", False))
        with blas_threads(opts.pop("threads", 1)):
            return solve_lmi(c, A[:nz], b[:nz], A[nz:], b[nz:], int(dims.nonneg),
                             [int(v) for v in dims.psd], **opts)

    def invert(self, solution, inverse_data):
        status = _STATUS.get(solution["status"], _s.SOLVER_ERROR)
        attr = {_s.SOLVE_TIME: solution["seconds"], _s.NUM_ITERS: solution["iterations"]}
        if status in _s.SOLUTION_PRESENT:
            nz = inverse_data[_ConicSolver.DIMS].zero
            eq = _util.get_dual_values(solution["y"], _util.extract_dual_value,
                                       inverse_data[_ConicSolver.EQ_CONSTR])
            ineq = _util.get_dual_values(solution["z"], _util.extract_dual_value,
                                         inverse_data[_ConicSolver.NEQ_CONSTR])
            del nz
            opt = solution["value"] + inverse_data[_s.OFFSET]
            return _Solution(status, opt, {inverse_data[_ConicSolver.VAR_ID]: solution["x"]},
                             eq | ineq, attr)
        return _failure(status, attr)


#: the one instance the design layer hands to cvxpy (`solver.IPM.cvxpy_solver`)
SOLVER = CvxpyIPM()
