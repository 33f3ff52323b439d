"""The LMI blocks of Lemma 2, as cvxpy expressions (for the SDPs) and as NumPy matrices
(for the a-posteriori certificate).

gamma bounds the SQUARED H2 norm. Strict inequalities "< 0" are imposed as "<= -eps I".

cvxpy's PSD constraint acts on the symmetric part (X + X')/2, so the cvxpy blocks are
written lower-block-triangular with doubled off-diagonal blocks: the symmetric part is the
full LMI and the expression is half the size.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np


def _zeros(a, b):
    return np.zeros((a, b))


# ---------------------------------------------------------------------------------------
# form (c): the dilated LMI, eq. (33); eq. (34) with the erratum fixed; eq. (35)
# ---------------------------------------------------------------------------------------
def dilated_expr(Ai, B1i, Ci, Di, G, Y, X, gamma):
    """Lower-triangular cvxpy expression whose symmetric part is eq. (33):
    [[-(G_j + G_j'), *, *], [A_i G_j + B1_i Y_j + X + G_j, -2X, *],
     [C_i G_j + D_i Y_j, 0, -gamma I]]  (n + n + q square).

    Written as (L_G G + L_Y Y) E_1' + E_2 X (2 E_1 - 2 E_2)' - gamma E_3 E_3' with the
    block-row selectors E_1, E_2, E_3 (columns of the identity) and L_G = 2 E_2 (A_i + I)
    + 2 E_3 C_i - 2 E_1, L_Y = 2 E_2 B1_i + 2 E_3 D_i: the same matrix, entry for entry, as
    the block matrix of its docstring's lower triangle (`cvxpy.bmat` of nine blocks), in
    about a third of the expression nodes, which is what cvxpy's compilation time goes
    with (`_dilated_expr_bmat` is the nine-block form, kept as the reference; measured
    back to back in experiments/benchmarks/design.py --profile, docs/benchmarks/
    ipm_profile.json)."""
    n, q = Ai.shape[0], Ci.shape[0]
    eye = np.eye(2 * n + q)
    E1, E2, E3 = eye[:, :n], eye[:, n:2 * n], eye[:, 2 * n:]
    LG = E2 @ (2.0 * (Ai + np.eye(n))) + E3 @ (2.0 * Ci) - 2.0 * E1
    LY = E2 @ (2.0 * B1i) + E3 @ (2.0 * Di)
    return (LG @ G + LY @ Y) @ E1.T + E2 @ X @ (2.0 * (E1 - E2).T) - gamma * (E3 @ E3.T)


def _dilated_expr_bmat(Ai, B1i, Ci, Di, G, Y, X, gamma):
    """`dilated_expr` as the block matrix of its lower triangle (`cvxpy.bmat` of nine
    blocks): the reference it is tested and timed against."""
    n = Ai.shape[0]
    q = Ci.shape[0]
    T21 = Ai @ G + B1i @ Y + X + G
    T31 = Ci @ G + Di @ Y
    return cp.bmat([
        [-2 * G, _zeros(n, n), _zeros(n, q)],
        [2 * T21, -2 * X, _zeros(n, q)],
        [2 * T31, _zeros(q, n), -gamma * np.eye(q)],
    ])


def dilated_num(Ai, B1i, Ci, Di, G, Y, X, gamma) -> np.ndarray:
    """eq. (33) as a symmetric NumPy matrix (must be negative definite)."""
    n, q = Ai.shape[0], Ci.shape[0]
    T21 = Ai @ G + B1i @ Y + X + G
    T31 = Ci @ G + Di @ Y
    return np.block([
        [-(G + G.T), T21.T, T31.T],
        [T21, -2 * X, np.zeros((n, q))],
        [T31, np.zeros((q, n)), -gamma * np.eye(q)],
    ])


def gram_expr(X, B2i, Z):
    """eq. (34) with the erratum fixed: [[X, B2_i], [B2_i', Z]] (> 0)."""
    n, p = B2i.shape
    return cp.bmat([[X, _zeros(n, p)], [2 * B2i.T, Z]])


def gram_num(X, B2i, Z) -> np.ndarray:
    return np.block([[X, B2i], [B2i.T, Z]])


# ---------------------------------------------------------------------------------------
# form (b): common X, Y_j = K_j X (eqs. (29)-(31))
# ---------------------------------------------------------------------------------------
def common_expr(Ai, B1i, Ci, Di, Yj, X, gamma, Yj2=None, Ai2=None, B1i2=None, Ci2=None,
                Di2=None):
    """Lower-triangular cvxpy expression whose symmetric part is form (b):
    [[A_i X + B1_i Y_j + (.)', *], [C_i X + D_i Y_j, -gamma I]]. With the optional second
    pair it returns the sum Phi_ij + Phi_ji (the relaxation), where the caller passes
    (A_j, B1_j, C_j, D_j, Y_i) as the second pair and gamma doubled."""
    q = Ci.shape[0]
    n = Ai.shape[0]
    T11 = Ai @ X + B1i @ Yj
    T21 = Ci @ X + Di @ Yj
    if Yj2 is not None:
        T11 = T11 + Ai2 @ X + B1i2 @ Yj2
        T21 = T21 + Ci2 @ X + Di2 @ Yj2
    return cp.bmat([[2 * T11, _zeros(n, q)], [2 * T21, -gamma * np.eye(q)]])


def common_num(Ai, B1i, Ci, Di, Kj, X, gamma) -> np.ndarray:
    """form (b) with Y_j = K_j X, as a symmetric NumPy matrix (must be < 0)."""
    Acl = (Ai + B1i @ Kj) @ X
    Ccl = (Ci + Di @ Kj) @ X
    q = Ci.shape[0]
    return np.block([[Acl + Acl.T, Ccl.T], [Ccl, -gamma * np.eye(q)]])


def analysis_expr(Acl, Ccl, X, gamma):
    """form (b) for FIXED gains (analysis): symmetric part
    [[Acl X + X Acl', X Ccl'], [Ccl X, -gamma I]]."""
    n, q = Acl.shape[0], Ccl.shape[0]
    return cp.bmat([[2 * Acl @ X, _zeros(n, q)], [2 * Ccl @ X, -gamma * np.eye(q)]])


def analysis_num(Acl, Ccl, X, gamma) -> np.ndarray:
    q = Ccl.shape[0]
    return np.block([[Acl @ X + X @ Acl.T, X @ Ccl.T], [Ccl @ X, -gamma * np.eye(q)]])


def definiteness_margin(Phi: np.ndarray) -> float:
    """Smallest eigenvalue of D Phi D, D = diag(2^-round(log2 sqrt|Phi_kk|)): an exact
    (power-of-two) congruence, so its sign is that of Phi's smallest eigenvalue
    (Sylvester's law of inertia) while the value is a relative margin of order one.
    Positive means Phi > 0."""
    Phi = 0.5 * (Phi + Phi.T)
    dg = np.abs(np.diag(Phi))
    dg = np.where(dg > 0, dg, 1.0)
    d = 2.0 ** (-np.round(0.5 * np.log2(dg)))
    return float(np.linalg.eigvalsh(d[:, None] * Phi * d[None, :])[0])
