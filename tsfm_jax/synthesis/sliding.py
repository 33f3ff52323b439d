"""Sliding surface gains S_j (eqs. (56)-(59)).

u_eq,j = K_j x exactly when S_j (A_j + B1_j K_j - lam I) = 0 with S_j B1_j invertible, i.e.
the rows of S_j span the left eigenspace of A_j + B1_j K_j at lam (section 6).

Two solutions, both normalized S_j B1_j = I_m, both reported with the residual
||S_j (A_j + B1_j K_j - lam I)||_2:
- `surfaces_from_gains`: left singular vectors of A_cl - lam I for its m smallest singular
  values (the left eigenspace when lam has geometric multiplicity m), W -> (W B1)^-1 W.
  W B1 is invertible: a left eigenvector v with v' B1 = 0 would make lam an
  uncontrollable mode of (A_j, B1_j), excluded by the input checks.
- `sliding_lmi`: eq. (58) with the erratum fixed. As printed (min delta, S = B1' P,
  P >= 0) P = 0 is optimal, so we add the normalization B1' P B1 = I_m and bound the
  residual by the spectral norm:
      minimize delta  s.t.  P = P' >= 0,  B1' P B1 = I_m,
      [[delta I_m, R], [R', delta I_n]] >= 0,  R = B1' P (A_cl - lam I) D,
  solved in exactly balanced coordinates (D = power-of-two diagonal from
  scipy.linalg.matrix_balance of A_cl; P = D^-1 Pt D^-1 stays >= 0, S = B1' P).
  The exact solution is feasible for it (P = S' S gives B1' P = S), so its optimum is
  delta = 0 up to the solver's tolerance; it is kept for comparison with the paper.
  A rule whose SDP returns no point raises `DesignError` (solver.py), never a NaN surface.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from ._certificate import SurfaceCheck
from ._errors import DesignError
from .scaling import balance
from .solver import AbstractSDPSolver, Auto, as_solver


def _closed(A, B1, K):
    return np.asarray(A) + np.asarray(B1) @ np.asarray(K)


def surface_residual(A, B1, K, S, lam: float) -> np.ndarray:
    """||S_j (A_j + B1_j K_j - lam I)||_2 per rule; inputs "r ..." -> "r"."""
    A, B1, K, S = (np.asarray(a, float) for a in (A, B1, K, S))
    n = A.shape[-1]
    return np.array([np.linalg.norm(S[j] @ (_closed(A[j], B1[j], K[j]) - lam * np.eye(n)), 2)
                     for j in range(A.shape[0])])


def surfaces_from_gains(A, B1, K, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact left-eigenvector surfaces (NumPy twin of control.surfaces_from_gains).
    A "r n n", B1 "r n m", K "r m n" -> (S "r m n" with S_j B1_j = I, residual "r")."""
    A, B1, K = (np.asarray(a, float) for a in (A, B1, K))
    r, n, m = B1.shape
    S = np.zeros((r, m, n))
    for j in range(r):
        Acl = _closed(A[j], B1[j], K[j]) - lam * np.eye(n)
        Ab, d = balance(Acl)  # D^-1 Acl D (exact)
        U, _, _ = np.linalg.svd(Ab)
        Wb = U[:, n - m:].T  # Wb Ab ~ 0
        W = Wb / d[None, :]  # W Acl = Wb D^-1 Acl = Wb Ab D^-1 ~ 0
        S[j] = np.linalg.solve(W @ B1[j], W)
    return S, surface_residual(A, B1, K, S, lam)


def sliding_lmi(A, B1, K, lam: float, solver: AbstractSDPSolver = Auto()
                ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """eq. (58) with the normalization B1_j' P_j B1_j = I (see module docstring).
    Returns (S "r m n", residual "r", statuses). Raises DesignError when the SDP of a rule
    returns no point. solver: an `AbstractSDPSolver`; `Auto()` (default) sends each rule's
    SDP (PSD cone dimension n(n+1)/2 + (n+m)(n+m+1)/2, 91 for the half-car) to its small
    solver, Clarabel, below its threshold (measured faster there), with IPM as the
    fallback when it returns no point."""
    solver = as_solver(solver)
    A, B1, K = (np.asarray(a, float) for a in (A, B1, K))
    r, n, m = B1.shape
    S = np.zeros((r, m, n))
    statuses = []
    for j in range(r):
        Acl = _closed(A[j], B1[j], K[j]) - lam * np.eye(n)
        Ab, d = balance(Acl)
        Bt = B1[j] / d[:, None]
        Pt = cp.Variable((n, n), symmetric=True)
        delta = cp.Variable()
        R = Bt.T @ Pt @ Ab
        cons = [Pt >> 0, Bt.T @ Pt @ Bt == np.eye(m),
                cp.bmat([[delta * np.eye(m), np.zeros((m, n))], [2 * R.T, delta * np.eye(n)]])
                >> 0]
        prob = cp.Problem(cp.Minimize(delta), cons)
        out = solver.solve(prob, f"sliding surface LMI (eq. (58)) of rule {j}", [Pt, delta])
        statuses.append(out.status)
        P = np.asarray(Pt.value) / d[:, None] / d[None, :]
        S[j] = B1[j].T @ P
    return S, surface_residual(A, B1, K, S, lam), tuple(statuses)


def surface_record(A, B1, K, lam: float, lmi_surfaces: bool, solver: AbstractSDPSolver = Auto()):
    """The sliding gains of a design's K "r m n" and their check: (S, S_lmi | None,
    SurfaceCheck). S: `surfaces_from_gains`; S_lmi: eq. (58) (`sliding_lmi`, when
    `lmi_surfaces`; a comparison with the paper, so a rule without a point is recorded in
    `lmi_status`, not raised); the residuals absolute and relative to
    ||A_j + B1_j K_j - lam I||_2 ||S_j||_2."""
    A, B1, K = (np.asarray(a, float) for a in (A, B1, K))
    S, res = surfaces_from_gains(A, B1, K, lam)
    S_lmi, res_lmi, st_lmi = None, None, ()
    if lmi_surfaces:
        try:
            S_lmi, res_lmi, st_lmi = sliding_lmi(A, B1, K, lam, solver=solver)
        except DesignError as e:  # eq. (58) is a comparison with the paper, not a clause
            st_lmi = (f"no surface: {e}",)
    n = A.shape[-1]
    scale = [float(np.linalg.norm(A[j] + B1[j] @ K[j] - lam * np.eye(n), 2) * np.linalg.norm(S[j], 2))
             for j in range(K.shape[0])]
    check = SurfaceCheck(
        exact_residual=tuple(float(v) for v in res),
        exact_residual_rel=tuple(float(a / b) if b > 0 else float(a) for a, b in zip(res, scale, strict=True)),
        lmi_residual=None if res_lmi is None else tuple(float(v) for v in res_lmi), lmi_status=tuple(st_lmi))
    return S, S_lmi, check
