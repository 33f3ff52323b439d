"""Diagonal state/input scaling x = T xs, u = Tu us to condition the LMI data.

The disturbance w and output z are not scaled, so every H2 norm w -> z is unchanged:
As = T^-1 A T, B1s = T^-1 B1 Tu, B2s = T^-1 B2, Cs = C T, Ds = D Tu. The entries of T and
Tu are powers of two, so scaling and unscaling are exact in floating point.

The dilated LMI (eq. (33)) is mapped by the congruence diag(T, T, I):
G = T Gs T, Y = Tu Ys T, X = T Xs T, K = Tu Ks T^-1, Z unchanged.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from ._system import System


@dataclasses.dataclass(frozen=True)
class Scaling:
    """t: Float[ndarray, "n"] (diag of T), tu: Float[ndarray, "m"] (diag of Tu)."""

    t: np.ndarray
    tu: np.ndarray

    def apply(self, sys: System) -> System:
        t, tu = self.t, self.tu
        return System(
            A=sys.A * t[None, None, :] / t[None, :, None],
            B1=sys.B1 * tu[None, None, :] / t[None, :, None],
            B2=sys.B2 / t[None, :, None],
            C=sys.C * t[None, None, :],
            D=sys.D * tu[None, None, :],
            channels=sys.channels,
        )

    def unscale_gy(self, Gs, Ys):
        """(Gs "r n n", Ys "r m n") -> (G = T Gs T, Y = Tu Ys T)."""
        t, tu = self.t, self.tu
        return (Gs * t[None, :, None] * t[None, None, :],
                Ys * tu[None, :, None] * t[None, None, :])

    def unscale_x(self, Xs):
        return Xs * self.t[:, None] * self.t[None, :]

    def to_dict(self) -> dict:
        return {"t": self.t.tolist(), "tu": self.tu.tolist()}


def balance(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D^-1 M D, d) with D = diag(d) from scipy.linalg.matrix_balance (powers of two, no
    permutation): an exact similarity that equalizes row and column norms of M "n n"."""
    _, (d, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    return M / d[:, None] * d[None, :], d


def compute_scaling(sys: System, mode="auto") -> Scaling:
    """`mode`: "auto" (log least squares: make every nonzero entry magnitude of the scaled
    A, B1, B2, C, D as close to 1 as possible, then round to powers of two), "none", or
    an explicit (t, tu) pair of positive vectors."""
    n, m = sys.n, sys.m
    if mode is None or mode == "none" or mode is False:
        return Scaling(np.ones(n), np.ones(m))
    if isinstance(mode, (tuple, list)) and len(mode) == 2:
        t = np.asarray(mode[0], float).reshape(-1)
        tu = np.asarray(mode[1], float).reshape(-1)
        if t.shape != (n,) or tu.shape != (m,) or np.any(~np.isfinite(t)) or np.any(t <= 0) \
                or np.any(~np.isfinite(tu)) or np.any(tu <= 0):
            raise ValueError(f"scaling: need positive finite vectors of length n={n}, m={m}")
        return Scaling(t, tu)
    if mode != "auto":
        raise ValueError(f"scaling: expected 'auto', 'none' or (t, tu), got {mode!r}")
    rows, rhs = [], []
    nv = n + m  # unknowns: log2 t (n), log2 tu (m)

    def add(mag, coeffs):
        with np.errstate(divide="ignore"):
            lm = np.log2(mag)
        for idx in zip(*np.nonzero(mag > 0), strict=True):
            row = np.zeros(nv)
            for k, c in coeffs(*idx):
                row[k] += c
            rows.append(row)
            rhs.append(-lm[idx])

    add(np.abs(sys.A).max(0), lambda k, l_: [(l_, 1.0), (k, -1.0)])
    add(np.abs(sys.B1).max(0), lambda k, l_: [(n + l_, 1.0), (k, -1.0)])
    add(np.abs(sys.B2).max(0), lambda k, l_: [(k, -1.0)])
    add(np.abs(sys.C).max(0), lambda i, k: [(k, 1.0)])
    add(np.abs(sys.D).max(0), lambda i, l_: [(n + l_, 1.0)])
    reg = 1e-3
    Amat = np.vstack(rows + [reg * np.eye(nv)]) if rows else reg * np.eye(nv)
    b = np.concatenate([np.asarray(rhs), np.zeros(nv)]) if rows else np.zeros(nv)
    sol = np.linalg.lstsq(Amat, b, rcond=None)[0]
    e = np.round(sol)
    return Scaling(2.0 ** e[:n], 2.0 ** e[n:])
