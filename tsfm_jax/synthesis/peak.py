"""Peak limits as LMIs (docs/METHOD.md section 12; beyond the paper): energy-to-peak
(generalized H2) channels and the peak input bound from a set of initial states (Tanaka &
Wang, ch. 3), in form (b) (common X, Y_j = K_j X) and form (c) (the slack G_j of eq. (33)),
as cvxpy expressions for the design SDP; and the independent numbers the certificate checks
them against (controllability Gramians, direct evaluation on the returned X and K).

Energy-to-peak, component-wise: for x(0) = 0 and ||w||_2 <= 1 the certified gamma bounds
sup_t |z_k(t)| for EVERY row k of the channel (a limit on each constrained output), through
  A_ij X + X A_ij' + B2_i B2_i' < 0 for all pairs (i, j), A_ij = A_i + B1_i K_j, and
  (C_ij X C_ij')_kk <= gamma^2, C_ij = C_i + D_i K_j.
Input bound: x0' X^-1 x0 <= 1 on the initial set, A_ij X + X A_ij' < 0 (w = 0) and
(K_j X K_j')_kk <= u_max_k^2 give |u_k(t)| <= u_max_k for u = sum_j h_j K_j x.

cvxpy blocks follow lmi.py's convention (lower-block-triangular with doubled off-diagonal
blocks; the PSD constraint acts on the symmetric part). The row-wise bound
(W X W')_kk <= gamma^2 is imposed as [[X, W'], [W, Q]] >= 0 with Q symmetric and
diag(Q) <= gamma^2 (one block per pair, not one per row).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import scipy.linalg

from . import lmi
from .scaling import balance


def _z(a, b):
    return np.zeros((a, b))


# ---------------------------------------------------------------------------------------
# form (b): common X, Y_j = K_j X
# ---------------------------------------------------------------------------------------
def decay_common_expr(Ai, B1i, Yj, X, B2i=None):
    """Symmetric part [[A_i X + B1_i Y_j + (.)', B2_i], [B2_i', -I]] (< 0: energy-to-peak
    Lyapunov inequality A X + X A' + B2 B2' < 0 by a Schur complement); B2i None: the plain
    decrease A_i X + B1_i Y_j + (.)' (< 0; w = 0)."""
    T11 = Ai @ X + B1i @ Yj
    if B2i is None:
        return 2 * T11
    n, p = B2i.shape
    return cp.bmat([[2 * T11, _z(n, p)], [2 * B2i.T, -np.eye(p)]])


def rows_common_expr(W, X, Q):
    """Symmetric part [[X, W'], [W, Q]] (>= 0: Q >= W X^-1 W', so with W = M X the rows of
    M X M' are bounded by diag Q). W: C_i X + D_i Y_j (output rows) or Y_j (inputs)."""
    n = X.shape[0]
    q = W.shape[0]
    return cp.bmat([[X, _z(n, q)], [2 * W, Q]])


# ---------------------------------------------------------------------------------------
# form (c): the slack G_j (eq. (33)'s dilation)
# ---------------------------------------------------------------------------------------
def decay_dilated_expr(Ai, B1i, G, Y, X, B2i=None, s=1.0):
    """Symmetric part [[-(G_j + G_j'), *, *], [A_i G_j + B1_i Y_j + s G_j + X, -2 s X, *],
    [0, B2_i', -I]] (< 0), s > 0 a constant or a cvxpy Parameter (the dilation's time
    scale; s = 1 is eq. (33)'s). With N = [[A + s I, I, 0], [0, 0, I]] (A = A_i + B1_i K_j,
    Y_j = K_j G_j) the G_j terms cancel and N (.) N' = [[A X + X A', B2], [B2', -I]]: the
    form (b) block above (docs/METHOD.md section 12). B2i None: the first two block rows
    only (w = 0)."""
    n = Ai.shape[0]
    T21 = Ai @ G + B1i @ Y + s * G + X
    if B2i is None:
        return cp.bmat([[-2 * G, _z(n, n)], [2 * T21, -2 * s * X]])
    p = B2i.shape[1]
    return cp.bmat([[-2 * G, _z(n, n), _z(n, p)], [2 * T21, -2 * s * X, _z(n, p)],
                    [_z(p, n), 2 * B2i.T, -np.eye(p)]])


def rows_dilated_expr(W, G, X, Q, F):
    """Symmetric part [[F' G_j + G_j' F, W', F' X], [W, Q, 0], [X F, 0, X]] (>= 0), F "n n"
    a constant or a cvxpy Parameter (DPP: F multiplies variables only). Its Schur complement
    in the last block is [[F' G + G' F - F' X F, W'], [W, Q]] >= 0, and since
    G' X^-1 G >= F' G + G' F - F' X F ((G - X F)' X^-1 (G - X F) >= 0) it implies
    [[G' X^-1 G, W'], [W, Q]] >= 0, hence Q >= (W G^-1) X (W G^-1)': with
    W = C_i G_j + D_i Y_j the rows of C_ij X C_ij' are bounded by diag Q (W = Y_j: those of
    K_j X K_j'). F = I is the bound G + G' - X <= G' X^-1 G; F = beta I gives
    beta (G + G') - beta^2 X; F = X^-1 G makes it exact (docs/METHOD.md section 12)."""
    n = X.shape[0]
    q = W.shape[0]
    return cp.bmat([[2 * F.T @ G, _z(n, q), _z(n, n)], [2 * W, Q, _z(q, n)], [2 * X @ F, _z(n, q), X]])


def vertex_expr(v, X):
    """[[1, v'], [v, X]] (>= 0: v' X^-1 v <= 1, the initial state v inside the ellipsoid)."""
    v = np.asarray(v, float).reshape(-1, 1)
    n = v.shape[0]
    return cp.bmat([[np.ones((1, 1)), _z(1, n)], [2 * v, X]])


def row_bound_matrix(g2, q: int, name: str):
    """(Q, constraints): Q symmetric "q q" with diag(Q) <= g2 (g2 a cvxpy scalar or a vector
    "q" of constants); q == 1 with scalar g2: Q is g2 itself and no constraint."""
    if q == 1 and not isinstance(g2, np.ndarray):
        return cp.reshape(g2, (1, 1), order="F"), []
    Q = cp.Variable((q, q), symmetric=True, name=name)
    return Q, [cp.diag(Q) <= g2]


# ---------------------------------------------------------------------------------------
# the independent numbers (certificate)
# ---------------------------------------------------------------------------------------
def peak_rows(Acl, B2, Ccl) -> np.ndarray:
    """Energy-to-peak gain of each output row of (Acl "n n", B2 "n p", Ccl "q n") from
    x(0) = 0: sqrt((Ccl W Ccl')_kk), W the controllability Gramian
    (Acl W + W Acl' + B2 B2' = 0, scipy.linalg.solve_continuous_lyapunov on an exact
    power-of-two balancing of Acl); inf when Acl is not Hurwitz. For an LTI system this is
    sup_t |z_k(t)| over ||w||_2 <= 1 exactly (Cauchy-Schwarz on the convolution)."""
    q = Ccl.shape[0]
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        return np.full(q, np.inf)
    Ab, sc = balance(Acl)
    Bb = B2 / sc[:, None]
    Cb = Ccl * sc[None, :]
    W = scipy.linalg.solve_continuous_lyapunov(Ab, -Bb @ Bb.T)
    W = 0.5 * (W + W.T)
    return np.sqrt(np.maximum(np.einsum("kn,nm,km->k", Cb, W, Cb), 0.0))


def peak_gain(Acl, B2, Ccl) -> float:
    """The largest row of `peak_rows`: the component-wise energy-to-peak gain."""
    return float(np.max(peak_rows(Acl, B2, Ccl)))


def decay_margin(Acl, X, B2=None) -> float:
    """Definiteness margin of -[[Acl X + X Acl', B2], [B2', -I]] (B2 None: of
    -(Acl X + X Acl')), exact congruence (lmi.definiteness_margin); > 0 proves the block."""
    L = Acl @ X + X @ Acl.T
    if B2 is None:
        return lmi.definiteness_margin(-L)
    p = B2.shape[1]
    return lmi.definiteness_margin(-np.block([[L, B2], [B2.T, -np.eye(p)]]))


def row_values(M, X) -> np.ndarray:
    """diag(M X M') for M "q n", X "n n"."""
    return np.einsum("kn,nm,km->k", M, X, M)


def vertex_values(V, X) -> np.ndarray:
    """v' X^-1 v for each row v of V "k n" (Cholesky solve; inf if X is not positive definite)."""
    try:
        c = scipy.linalg.cho_factor(0.5 * (X + X.T))
    except np.linalg.LinAlgError:
        return np.full(V.shape[0], np.inf)
    return np.einsum("kn,nk->k", V, scipy.linalg.cho_solve(c, V.T))


def ellipsoid_value(E, X) -> float:
    """max over x' E^-1 x <= 1 of x' X^-1 x: the largest generalized eigenvalue of (E, X)
    (<= 1 iff E <= X); inf if X is not positive definite."""
    try:
        return float(scipy.linalg.eigh(0.5 * (E + E.T), 0.5 * (X + X.T), eigvals_only=True)[-1])
    except np.linalg.LinAlgError:
        return float("inf")
