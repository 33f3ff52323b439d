"""Independent references shared by the tests: written from the paper's equations with NumPy
and SciPy, never calling the package's own certificate, law or metric code.

- `h2sq`: squared H2 norm trace(C Wc C') with Wc from scipy.linalg.solve_continuous_lyapunov.
- `true_worst_h2`: the largest squared H2 norm over every frozen rule pair (A_i + B1_i K_j) and
  over blended loops (vertices, pairwise midpoints, Dirichlet samples) of one channel.
- `lemma3_holds`: lam is an eigenvalue of A_j + B1_j K_j of geometric multiplicity m (singular
  values of A_cl - lam I).
- `surfaces_ok`: S_j B1_j = I and S_j (A_j + B1_j K_j - lam I) = 0 (section 6).
- `law_at`: what a law outputs at given states, read from a simulation's first saved point
  (the public `simulate`, so the test does not depend on how laws are bound internally).
- `two_rule_model`: the tests' smallest T-S model (arrays only).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def arrays(model) -> dict:
    """A, B1, B2, C, D of a TSModel (or a plant's ts_model()) as NumPy arrays."""
    if isinstance(model, dict):
        return {k: np.asarray(model[k], dtype=float) for k in ("A", "B1", "B2", "C", "D")}
    if hasattr(model, "ts_model"):
        model = model.ts_model()
    return {k: np.asarray(getattr(model, k), dtype=float) for k in ("A", "B1", "B2", "C", "D")}


def channel(model, name: str):
    """(B2, C, D) restricted to one channel, as NumPy arrays "r n p", "r q n", "r q m". A plain
    mapping of matrices has the one channel "z" (all outputs, all disturbances)."""
    if isinstance(model, dict):
        if name != "z":
            raise ValueError(name)
        a = arrays(model)
        return a["B2"], a["C"], a["D"]
    if hasattr(model, "ts_model"):
        model = model.ts_model()
    return tuple(np.asarray(a, dtype=float) for a in model.channel(name))


def h2sq(A, B, C) -> float:
    """Squared H2 norm of (A, B, C, 0); inf unless A is Hurwitz."""
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return float("inf")
    W = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.trace(C @ W @ C.T))


def blend_grid(r: int, n_random: int = 16, seed: int = 12345) -> np.ndarray:
    pts = [np.eye(r)[i] for i in range(r)]
    pts += [(np.eye(r)[i] + np.eye(r)[j]) / 2 for i in range(r) for j in range(i + 1, r)]
    if r > 1:
        pts += list(np.random.default_rng(seed).dirichlet(np.ones(r), size=n_random))
    return np.asarray(pts)


def true_worst_h2(model, K, name: str, n_random: int = 16) -> float:
    """max over frozen pairs and a blended grid of the squared H2 norm w -> z_name."""
    a = arrays(model)
    B2, C, D = channel(model, name)
    K = np.asarray(K, dtype=float)
    r = K.shape[0]
    worst = max(h2sq(a["A"][i] + a["B1"][i] @ K[j], B2[i], C[i] + D[i] @ K[j])
                for i in range(r) for j in range(r))
    for h in blend_grid(r, n_random):
        def bl(M, h=h):
            return np.einsum("r,rab->ab", h, M)

        Kh = bl(K)
        worst = max(worst, h2sq(bl(a["A"]) + bl(a["B1"]) @ Kh, bl(B2), bl(C) + bl(D) @ Kh))
    return worst


def lemma3_holds(model, K, lam: float, rtol: float = 1e-7) -> bool:
    """lam has geometric multiplicity exactly m in every A_j + B1_j K_j."""
    a = arrays(model)
    r, n, m = a["B1"].shape
    for j in range(r):
        sv = np.linalg.svd(a["A"][j] + a["B1"][j] @ np.asarray(K)[j] - lam * np.eye(n), compute_uv=False)
        scale = max(sv[0], 1.0)
        if not (sv[n - m] <= rtol * scale and (m == n or sv[n - m - 1] > rtol * scale)):
            return False
    return True


def surfaces_ok(model, K, S, lam: float, tol: float = 1e-7) -> bool:
    a = arrays(model)
    r, n, m = a["B1"].shape
    K, S = np.asarray(K), np.asarray(S)
    for j in range(r):
        Acl = a["A"][j] + a["B1"][j] @ K[j] - lam * np.eye(n)
        if np.max(np.abs(S[j] @ a["B1"][j] - np.eye(m))) > tol:
            return False
        if np.linalg.norm(S[j] @ Acl, 2) > tol * np.linalg.norm(Acl, 2) * max(np.linalg.norm(S[j], 2), 1.0):
            return False
    return True


def mass_spring_h(X, X1_bound=1.0, X3_bound=1.0) -> np.ndarray:
    """Example 1 memberships (eq. (82)): theta1 = X1^2 in [0, X1_bound^2], theta2 = X3^2;
    rules (lower, lower), (lower, upper), (upper, lower), (upper, upper)."""
    th1, th3 = X[0] ** 2 / X1_bound**2, X[2] ** 2 / X3_bound**2
    w1, w3 = (1 - th1, th1), (1 - th3, th3)
    return np.array([w1[a] * w3[b] for a, b in ((0, 0), (0, 1), (1, 0), (1, 1))])


def half_car_h(ms=690.0, muf=40.0, mur=45.0) -> np.ndarray:
    """Example 2 memberships in the paper's rule order M1N1O1, M1N2O1, M2N1O1, M2N2O1, M2N2O2,
    M2N1O2, M1N2O2, M1N1O2 (index 1: the upper premise value 1/lo, the light mass)."""
    def w(v, lo, hi):
        up = (1 / v - 1 / hi) / (1 / lo - 1 / hi)
        return (1 - up, up)

    W = (w(ms, 621, 759), w(muf, 39.6, 40.4), w(mur, 44.55, 45.45))
    order = ("M1N1O1", "M1N2O1", "M2N1O1", "M2N2O1", "M2N2O2", "M2N1O2", "M1N2O2", "M1N1O2")
    return np.array([np.prod([W[k][1 if s[2 * k + 1] == "1" else 0] for k in range(3)]) for s in order])


def mass_spring_rhs(X, u, k=1.0, ka=1.0, c=0.5, fault=0.1, w_amp=0.01):
    """Example 1, eq. (82), written out: X1' = X2, X2' = -(k + ka^2 X1^2) X1 - c X2 + u + g - w,
    X3' = X4, X4' = (k + ka^2 X1^2) X1 + c X2 - (k + ka^2 X3^2) X3 - c X4 - w, g = 0.1 X1,
    w = 0.01 sin(pi X1) on 0 <= X1 <= 0.1."""
    X1, X2, X3, X4 = X
    w = w_amp * np.sin(np.pi * X1) if 0.0 <= X1 <= 0.1 else 0.0
    s1, s3 = k + ka**2 * X1**2, k + ka**2 * X3**2
    return np.array([X2, -s1 * X1 - c * X2 + u[0] + fault * X1 - w, X4,
                     s1 * X1 + c * X2 - s3 * X3 - c * X4 - w])


def half_car_rhs(t, x, u, ms=690.0, muf=40.0, mur=45.0):
    """Example 2, eqs. (83)-(84), written out with the bump road (height 0.1 m, length 2.5 m,
    20 km/h, rear wheel delayed by (l1 + l2)/V) and g(x) = 0.5 (x1, x1)."""
    I, l1, l2 = 1222.0, 1.3, 1.5
    ksf, ksr, ktf, ktr, csf, csr = 18000.0, 22000.0, 2e5, 2e5, 1000.0, 1000.0
    V, L, Hb = 20 / 3.6, 2.5, 0.1
    om = 2 * np.pi * V / L

    def bump(tt):
        return 0.5 * Hb * om * np.sin(om * tt) if 0 <= tt <= L / V else 0.0

    zf, zr = bump(t), bump(t - (l1 + l2) / V)
    uf, ur = u[0] + 0.5 * x[0], u[1] + 0.5 * x[0]
    a1, a2, a3 = 1 / ms + l1**2 / I, 1 / ms - l1 * l2 / I, 1 / ms + l2**2 / I
    x1, x2, x3, x4, x5, x6, x7, x8 = x
    return np.array([
        x5 - x7, x6 - x8, x7 - zf, x8 - zr,
        -a1 * ksf * x1 - a2 * ksr * x2 - a1 * csf * x5 - a2 * csr * x6 + a1 * csf * x7 + a2 * csr * x8 + a1 * uf + a2 * ur,
        -a2 * ksf * x1 - a3 * ksr * x2 - a2 * csf * x5 - a3 * csr * x6 + a2 * csf * x7 + a3 * csr * x8 + a2 * uf + a3 * ur,
        (ksf * x1 - ktf * x3 + csf * x5 - csf * x7 - uf) / muf,
        (ksr * x2 - ktr * x4 + csr * x6 - csr * x8 - ur) / mur,
    ])


def law_at(plant, law, X, t: float = 0.0, via_simulate: bool = False):
    """(u "B m", sigma "B m", x_d "B n") of `law` on `plant` at states X "B n" and time t, with
    the law's internal state as a run started at (t, x) has it.

    Evaluated eagerly through the law's binding to the plant (cheap: no ODE compilation);
    via_simulate=True reads the first saved point of the public `simulate` instead (the two
    are compared in test_control_laws)."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if via_simulate or not hasattr(law, "bind"):  # the public path, if the binding API changes
        from tsfm_jax.sim import make_config, simulate

        res = simulate(plant, law, make_config(t + 1e-6, t0=t, ts=[t]), x0=X)
        return np.asarray(res.u)[:, 0], np.asarray(res.sigma)[:, 0], np.asarray(res.x_d)[:, 0]
    import jax.numpy as jnp

    bound = law.bind(plant)
    outs = []
    for x in X:
        xj = jnp.asarray(x)
        o = bound(t, xj, bound.init_aux(t, xj))
        outs.append((np.asarray(o.u), np.asarray(o.sigma), np.asarray(o.x_d)))
    return tuple(np.stack(v) for v in zip(*outs, strict=True))


def _negdef(M) -> bool:
    """M (symmetrized) < 0, judged on D M D with D = diag(1/sqrt|M_kk|) (a congruence)."""
    M = 0.5 * (M + M.T)
    d = np.abs(np.diag(M))
    d = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    return bool(np.max(np.linalg.eigvalsh(d[:, None] * M * d[None, :])) < 0)


def analysis_lmi_certifies(model, K, X, gamma: float, name: str, trace_tol: float = 1e-6) -> bool:
    """The analysis LMI of eqs. (29)-(31) re-derived: for every ordered pair (i, j)
    [[Acl X + X Acl', X Ccl'], [Ccl X, -gamma I]] < 0 with Acl = A_i + B1_i K_j,
    Ccl = C_i + D_i K_j, and trace(B2_i' X^-1 B2_i) <= 1. Then P = gamma X^-1 solves
    Acl' P + P Acl + Ccl' Ccl < 0 and every frozen loop has squared H2 norm
    <= trace(B2' P B2) <= gamma."""
    a = arrays(model)
    B2, C, D = channel(model, name)
    K, X = np.asarray(K), np.asarray(X)
    r = K.shape[0]
    if np.min(np.linalg.eigvalsh(0.5 * (X + X.T))) <= 0:
        return False
    for i in range(r):
        if np.trace(B2[i].T @ np.linalg.solve(X, B2[i])) > 1 + trace_tol:
            return False
        for j in range(r):
            Acl, Ccl = a["A"][i] + a["B1"][i] @ K[j], C[i] + D[i] @ K[j]
            q = Ccl.shape[0]
            Phi = np.block([[Acl @ X + X @ Acl.T, X @ Ccl.T], [Ccl @ X, -gamma * np.eye(q)]])
            if not _negdef(Phi):
                return False
    return True


def two_rule_model(a: float = 1.0) -> dict:
    """Two rules, n = 2, m = 1: x1' = x2, x2' = a_i x1 + b_i x2 + u + w with a = (a, 2) and
    b = (-0.5, -0.2), z = [x1; 0.1 u]; the arrays A, B1, B2, C, D."""
    A = np.array([[[0.0, 1.0], [a, -0.5]], [[0.0, 1.0], [2.0, -0.2]]])
    B1 = np.tile(np.array([[0.0], [1.0]]), (2, 1, 1))
    C = np.tile(np.array([[1.0, 0.0], [0.0, 0.0]]), (2, 1, 1))
    D = np.tile(np.array([[0.0], [0.1]]), (2, 1, 1))
    return {"A": A, "B1": B1, "B2": B1.copy(), "C": C, "D": D}
