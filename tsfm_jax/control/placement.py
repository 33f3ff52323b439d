"""A quick non-LMI design for tests and benchmarks: pole placement per rule with lambda
of multiplicity m, and the exact surfaces (section 6). It carries no H2 certificate;
use `tsfm_jax.synthesis` for the paper's designs."""

from __future__ import annotations

import numpy as np


def placement_design(model, lam: float, poles=None) -> dict:
    """{K "r m n", S "r m n", lam} with eig(A_j + B1_j K_j) = poles and lambda repeated m
    times among them (so S_j (A_j + B1_j K_j - lambda I) = 0 with S_j B1_j = I is solvable).

    poles: the other n - m closed-loop poles (default: the open-loop poles of rule 1 with
    real parts clipped to <= -1 and the m slowest replaced by lambda).
    """
    import scipy.signal  # here, not at import: scipy.signal takes seconds to import

    A, B1 = np.asarray(model.A, float), np.asarray(model.B1, float)
    r, n, m = B1.shape
    if poles is None:
        ev = np.linalg.eigvals(A[0])
        ev = ev[ev.imag >= 0]  # one of each conjugate pair, and the real poles
        ev = ev[np.argsort(ev.real)]  # fastest first
        poles = []
        for p in ev:
            re = min(p.real, -1.0)
            group = [complex(re, p.imag), complex(re, -p.imag)] if p.imag > 1e-12 else [complex(re, 0.0)]
            if len(poles) + len(group) <= n - m:
                poles += group
        while len(poles) < n - m:
            poles.append(complex(lam * (1.5 + 0.25 * len(poles)), 0.0))
    poles = np.concatenate([np.full(m, lam, dtype=complex), np.asarray(poles, dtype=complex)])
    K = np.stack([-scipy.signal.place_poles(A[j], B1[j], poles, method="YT").gain_matrix for j in range(r)])
    from ..synthesis import surfaces_from_gains  # the design layer's exact surfaces (NumPy)

    S, _ = surfaces_from_gains(A, B1, K, lam)
    return {"K": K, "S": S, "lam": float(lam)}
