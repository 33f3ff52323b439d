"""The H2 analysis LMIs of fixed gains with a membership-dependent (fuzzy) Lyapunov
function V = x' P(h) x, P(h) = sum_k h_k P_k (docs/METHOD.md section 14; Tanaka, Hori and
Wang 2003, with the rate set's vertices instead of their P_k - P_r >= 0).

They are written in P (not X = P^-1): with the gains fixed, V' = x' (P(h) A_cl(h) +
A_cl(h)' P(h) + sum_k (dh_k/dt) P_k) x is affine in the P_k. For a channel (B2, C, D):

    Phi_ijk = [[P_k Acl_ij + Acl_ij' P_k, Ccl_ij'], [Ccl_ij, -g I]],
    Acl_ij = A_i + B1_i K_j, Ccl_ij = C_i + D_i K_j,
    R(d) = [[sum_k d_k P_k, 0], [0, 0]],

and for every condition c of the relaxation (a three-fold rule sum: P(h) A_cl(h) =
sum_ijk h_i h_j h_k P_k Acl_ij, and Ccl(h) = sum_ijk h_i h_j h_k Ccl_ij on the simplex) and
every vertex d of the rate set D = {sum_k d_k = 0, |d_k| <= phi_k} (rates.rate_vertices):

    sum_t w_t Phi_t + R(d) <= -eps I,
    G_ik = [[Z, B2_i' P_k], [P_k B2_i, P_k]] >= eps I for every (i, k),   trace Z <= 1.

R is affine in d and sum_t w_t = 1, so the blended block with the true dh/dt in D is a
convex combination of the imposed ones. Minimizing g gives the certified gamma.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from . import _relax, lmi
from ._system import System


def block_expr(Acl, Ccl, P, gamma):
    """Lower-triangular cvxpy expression whose symmetric part is Phi_ijk (module docstring)."""
    n, q = Acl.shape[0], Ccl.shape[0]
    return cp.bmat([[2 * P @ Acl, np.zeros((n, q))], [2 * Ccl, -gamma * np.eye(q)]])


def block_num(Acl, Ccl, P, gamma) -> np.ndarray:
    q = Ccl.shape[0]
    L = P @ Acl
    return np.block([[L + L.T, Ccl.T], [Ccl, -gamma * np.eye(q)]])


def rate_expr(P, d, q: int):
    """R(d) = [[sum_k d_k P_k, 0], [0, 0]] (cvxpy; P a list of variables)."""
    n = P[0].shape[0]
    S = sum(float(dk) * Pk for dk, Pk in zip(d, P, strict=True) if dk != 0.0)
    if isinstance(S, int):  # d = 0
        return np.zeros((n + q, n + q))
    return cp.bmat([[S, np.zeros((n, q))], [np.zeros((q, n)), np.zeros((q, q))]])


def rate_num(P, d, q: int) -> np.ndarray:
    n = P.shape[-1]
    out = np.zeros((n + q, n + q))
    out[:n, :n] = np.einsum("k,kab->ab", np.asarray(d, float), P)
    return out


def gram_pairs(B2c) -> list[tuple[int, int]]:
    """The (i, k) of the blocks G_ik, with rules of identical B2_i kept once per k."""
    r = B2c.shape[0]
    firsts = [i for i in range(r) if not any(np.array_equal(B2c[i], B2c[l]) for l in range(i))]
    return [(i, k) for k in range(r) for i in firsts]


def gram_expr(P, B2i, Z):
    """Lower-triangular cvxpy expression whose symmetric part is G_ik = [[Z, B2_i' P_k], [P_k B2_i, P_k]]."""
    p = B2i.shape[1]
    return cp.bmat([[Z, np.zeros((p, P.shape[0]))], [2 * P @ B2i, P]])


def gram_num(P, B2i, Z) -> np.ndarray:
    PB = P @ B2i
    return np.block([[Z, PB.T], [PB, P]])


def analysis_blocks(sys: System, K, c: str, P, g, relaxation, vertices) -> list[np.ndarray]:
    """The main LMIs of channel c as NumPy matrices (each must be < 0): for each condition
    of `relaxation` (q = 3) and each vertex d, sum_t w_t Phi_t + R(d). P "r n n" unscaled."""
    _, Cc, Dc = sys.channel(c)
    q = Cc.shape[1]

    def phi(idx):
        i, j, k = idx
        return block_num(sys.A[i] + sys.B1[i] @ K[j], Cc[i] + Dc[i] @ K[j], P[k], g)

    base = [_relax.weighted(cond, phi) for cond in relaxation.conditions(sys.r, 3)]
    return [b + rate_num(P, d, q) for b in base for d in vertices]


def gram_margin(sys: System, B2c, P, Z) -> float:
    """The smallest definiteness margin of the blocks G_ik (> 0 required)."""
    return min(lmi.definiteness_margin(gram_num(P[k], B2c[i], Z)) for i, k in gram_pairs(B2c))


def unscale_p(Ps, t) -> np.ndarray:
    """P of the unscaled states (x = T xs: x' P x = xs' Ps xs, so P = T^-1 Ps T^-1)."""
    return Ps / t[..., :, None] / t[..., None, :]
