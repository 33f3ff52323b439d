"""The multi-channel H2 design SDP (Lemma 2 forms (b)/(c), eqs. (33)-(35), (44)-(47),
(51)) compiled once and re-solved per lam (DPP).

Each channel psi has its own X_psi, Z_psi, gamma_psi; the slack G_j and Y_j are shared
(eqs. (44)-(47)). The objective is sum of gamma_psi over the objective channels, with
gamma_theta <= b_theta for the bounded channels: a plain SDP (gamma enters linearly).

How lam enters (DPP): the first m columns of G_j and Y_j are M_j H_j and N_j H_j
(eqs. (48)-(50)), [M_j; N_j] a basis of null([A_j - lam I, B1_j]). Two ways of writing it,
both DPP, so the compiled problem is re-used for every lam (`set_lam` writes lam in):
- the basis form (the default for SDPs the IPM solves): [M_j; N_j] orthonormal, held in cvxpy Parameters, H_j "m m"
  a variable; G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] is affine in (H_j, L_j, F_j), each
  term a Parameter times a variable. This is eq. (50) itself.
- the equality form (when a block multiplies G_j or Y_j by another Parameter: the form (c)
  peak rows' tangents F, the decay and region blocks' time scale s, since a product of two
  Parameters is not DPP; and for SDPs below `AUTO_IPM_MIN_CONIC_DIM`, which `Auto` gives to
  Clarabel: on Example 1's design Clarabel stalled in the basis form, "AlmostSolved" with its
  dual residual at 3.3e-8 against its 1e-8, and converges in this one): V_j "n m" free
  under the linear constraint B1_perp (A_j V_j - lam V_j) = 0 (B1_perp B1 = 0,
  B1_pinv B1 = I, both lam-independent),
  G_j = [V_j, L_j], Y_j = [-B1_pinv (A_j - lam I) V_j, F_j], with lam one scalar Parameter.
  The feasible set is the same, with 16 variables per rule of the half-car where H_j has
  4, and 12 equalities.
Measured (experiments/benchmarks/design.py's harness, one process, two runs each): the
verified Example 2 design took 2.11-2.14 s in the equality form and 1.80-1.82 s in the basis
form, the 16-rule model 10.0-10.3 s and 8.6-8.9 s; the gammas agree to 1e-10 (Example 2) and
1e-8 (16 rules) relative, within the solver's tolerance.
"""

from __future__ import annotations

import dataclasses
import time

import cvxpy as cp
import numpy as np

from ..core.lyapunov import ParameterDependent
from . import _relax, lmi, peak, solver as _solver
from ._errors import DesignError
from ._specification import Specification, resolve
from ._system import System, as_system, check_lam
from .eigenstructure import annihilators, null_basis
from .region import region_blocks, resolve_request
from .scaling import compute_scaling
from .solver import AbstractSDPSolver, Auto, SolverOutcome, as_solver

#: Strictness margin of every "< 0" / "> 0" LMI, in the scaled data (-Phi >= EPS I). With
#: 1e-7 Clarabel's returned points on Example 2 violated blocks by up to ~6e-7 (relative,
#: after the exact congruence of lmi.definiteness_margin), so the a-posteriori check failed
#: although every true H2 norm was well inside gamma; 1e-5 leaves room for the solver's
#: feasibility tolerance and moves gamma by a negligible amount.
EPS = 1e-5

def _unique(keys):
    """Indices of the first occurrence of each distinct key (redundant LMIs dropped)."""
    seen, out = set(), []
    for i, k in enumerate(keys):
        if k not in seen:
            seen.add(k)
            out.append(i)
    return out


def _key(*arrs):
    return b"".join(np.ascontiguousarray(a).tobytes() for a in arrs)


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")" if isinstance(v, tuple) else f"{v:.4g}"


@dataclasses.dataclass(frozen=True)
class SDPSolution:
    """One solve of a `DesignProblem`, in the scaled data (`problem.scaling` unscales it).

    lam: the sliding pole solved at (None: unstructured, no lam given). gamma: channel ->
    its gamma (a peak channel's: the gain itself, not its square). X: channel -> "n n"
    (form (b): the common X for every channel); Z: H2 channel -> "p p"; G "r n n" (form
    (b): X per rule), Y "r m n"; X_input "n n": the input bound's X (None without one);
    V "r n m", L "r n n-m", F "r m n-m": the free variables of eqs. (49)-(50) (structured
    only). outcome: the `SolverOutcome` (with `Auto`: of the solver that produced the
    point, every attempt recorded). seconds: compile, solve, wall, first_solve (whether
    cvxpy compiled the problem for this solver in this call). iterations: the solver's.
    dilation: the form (c) time scale s that gave the point (None: not tried).
    tangent_solves: SDP solves spent on the form (c) tangents (1: none moved)."""

    lam: float | None
    gamma: dict[str, float]
    X: dict[str, np.ndarray]
    Z: dict[str, np.ndarray]
    G: np.ndarray
    Y: np.ndarray
    outcome: SolverOutcome
    seconds: dict
    iterations: int | None = None
    X_input: np.ndarray | None = None
    V: np.ndarray | None = None
    L: np.ndarray | None = None
    F: np.ndarray | None = None
    dilation: float | None = None
    tangent_solves: int = 1

    @property
    def status(self) -> str:
        return self.outcome.status

    @property
    def solver_name(self) -> str:
        """The name of the solver that produced the point."""
        return self.outcome.solver


class DesignProblem:
    """The H2 design SDP of one model and `Specification`, compiled once; `.solve(lam)`
    re-solves it (DPP: lam, the bound values and the form (c) tangents are Parameters).

    model: a TSModel, an AbstractPlant or a mapping A, B1, B2, C, D. spec: the
    `Specification` (None: the plant's `design_spec()`, else the model's only channel),
    resolved against the model as `design` does (default objective, peak marks, the
    plant's initial set; `.spec` holds the result) and checked before anything is built.
    The spec's form, structured, relaxation, lyapunov, eps, scaling, peak and input bound
    shape the SDP: form "dilated" (Lemma 2 (c), eq. (33), every ordered pair (i, j)) or
    "common" (Lemma 2 (b), common X, Y_j = K_j X; the relaxation's weighted sums of the
    blocks Phi_ij, which are affine in (X, Y, gamma)); structured: G_j = [M_j H_j, L_j],
    Y_j = [N_j H_j, F_j] (eqs. (49)-(50)). lyapunov=ParameterDependent() (form "dilated"):
    X_c(h) = sum_k h_k X_ck per channel and the blocks Psi_ijk = eq. (33) with (A_i, B1_i,
    C_i, D_i, G_j, Y_j, X_k), the relaxation over (i, k) for each gain rule j
    (docs/METHOD.md section 14). The problem is built on the scaled data (see
    scaling.py); `solve` returns scaled values. Blocks with identical rule data are
    generated once (redundant LMIs). constant_premises: whether the model's premises are
    constant parameters (None: read from `model`; `design` passes what it read from the
    plant, since it builds the problem on the plant's System).
    """

    def __init__(self, model, spec: Specification | None = None, *, constant_premises: bool | None = None):
        sys = as_system(model)
        spec = resolve(model, sys, spec, constant_premises)
        #: the resolved specification (objective, peak channels and initial set filled in)
        self.spec = spec
        self.channels, self.bounds = tuple(spec.objective), dict(spec.bounds)
        self.peak, self.input_bound, self.initial_set = tuple(spec.peak), spec.input_bound, spec.initial_set
        self.sys = sys
        self.form, self.structured = spec.form, spec.structured
        self.relaxation, self.lyapunov = spec.relaxation, spec.lyapunov
        self.pd = isinstance(spec.lyapunov, ParameterDependent)
        #: (faces, initial set, disturbance) of spec.region (synthesis/region.py), or None
        self.region_data = None if spec.region is None else resolve_request(model, spec.region)
        self.X_region = self.mu_region = None
        self.eps = EPS if spec.eps is None else float(spec.eps)
        self.scaling = compute_scaling(sys, "auto" if spec.scaling is None else spec.scaling)
        self.ssys = self.scaling.apply(sys)
        self._solved_lams: list[float] = []
        t0 = time.perf_counter()
        basis = self.structured and self.form == "dilated" and not self._parametrized_blocks
        self._build(basis)
        if basis and self.conic_dimension < _solver.AUTO_IPM_MIN_CONIC_DIM:
            self._build(False)  # a small SDP (`Auto` gives it to Clarabel): the equality form
        self.build_seconds = time.perf_counter() - t0
        #: one cvxpy Problem per solver name used (same variables, constraints and
        #: objective): cvxpy caches one parametrized program per Problem object, so a sweep
        #: that falls back from one solver to the other and back compiles each only once
        self._problems: dict[str, cp.Problem] = {}
        #: how many times cvxpy ran its reduction chain (1 per solver used in a DPP sweep)
        self.compiles = 0

    # ------------------------------------------------------------------------------
    def _build(self, basis: bool):
        """The SDP, structured gains in the basis form when `basis`, else in the equality form
        (module docstring)."""
        s: System = self.ssys
        r, n, m = s.r, s.n, s.m
        eps = self.eps
        #: the lam last written in (`set_lam`)
        self.lam: float | None = None
        #: the basis form's Parameters M_j, N_j and variables H_j (module docstring); empty
        #: in the equality form and without structure
        self.M: list[cp.Parameter] = []
        self.N: list[cp.Parameter] = []
        self.H: list[cp.Variable] = []
        #: the equality form's lam Parameter (None in the basis form and without structure)
        self.lam_parameter: cp.Parameter | None = None
        #: the tangent matrices F of the form (c) peak rows (peak.rows_dilated_expr), one per
        #: (channel or "input", rule j); set by `solve(beta=)` and `set_tangents`
        self.F: dict[tuple[str, int], cp.Parameter] = {}
        #: the time scale s of the form (c) peak and input decay blocks (peak.decay_dilated_expr)
        self.sdil = cp.Parameter(pos=True, name="s_dilation", value=1.0)
        names = list(self.channels) + list(self.bounds)
        self.bound_params = {c: cp.Parameter(nonneg=True, name=f"bound_{c}", value=b)
                             for c, b in self.bounds.items()}
        cons = []
        bound_cons = []
        self.V = self.Lv = self.Fv = None
        if self.form == "dilated":
            if self.structured:
                if not basis:
                    self.lam_parameter = cp.Parameter(name="lam", value=-1.0)
                    self.V = [cp.Variable((n, m), name=f"V{j}") for j in range(r)]
                else:
                    self.M = [cp.Parameter((n, m), name=f"M{j}") for j in range(r)]
                    self.N = [cp.Parameter((m, m), name=f"N{j}") for j in range(r)]
                    self.H = [cp.Variable((m, m), name=f"H{j}") for j in range(r)]
                    self.V = [self.M[j] @ self.H[j] for j in range(r)]
                self.Lv = [cp.Variable((n, n - m), name=f"L{j}") for j in range(r)] \
                    if n > m else []
                self.Fv = [cp.Variable((m, n - m), name=f"F{j}") for j in range(r)] \
                    if n > m else []
                G, Y = [], []
                for j in range(r):
                    if self.lam_parameter is None:
                        NH = self.N[j] @ self.H[j]
                    else:
                        Bp, Bi = annihilators(s.B1[j])
                        W = s.A[j] @ self.V[j] - self.lam_parameter * self.V[j]
                        if n > m:
                            cons.append(Bp @ W == 0)
                        NH = -Bi @ W
                    G.append(cp.hstack([self.V[j], self.Lv[j]]) if n > m else self.V[j])
                    Y.append(cp.hstack([NH, self.Fv[j]]) if n > m else NH)
            else:
                G = [cp.Variable((n, n), name=f"G{j}") for j in range(r)]
                Y = [cp.Variable((m, n), name=f"Y{j}") for j in range(r)]
            self.G, self.Y = G, Y
        else:
            self.G = None
            self.Xc = cp.Variable((n, n), symmetric=True, name="X")
            self.Y = [cp.Variable((m, n), name=f"Y{j}") for j in range(r)]
        self.X, self.Z, self.gamma = {}, {}, {}
        self.n_psd = 0
        self.bound_params.update({c: cp.Parameter(nonneg=True, name=f"bound_{c}", value=b * b)
                                  for c, b in self.bounds.items() if c in self.peak})
        for c in names:
            if c in self.peak:
                cons.extend(self._peak_channel(c))
                if c in self.bound_params:
                    bound_cons.append((c, self.gamma[c]))
                continue
            B2c, Cc, Dc = s.channel(c)
            pc, qc = B2c.shape[2], Cc.shape[1]
            Z = cp.Variable((pc, pc), symmetric=True, name=f"Z_{c}")
            g = cp.Variable(name=f"gamma_{c}")
            if self.pd:  # X_c(h) = sum_k h_k X_ck: one X per rule, eq. (34) per rule k (affine in h)
                Xk = [cp.Variable((n, n), symmetric=True, name=f"X_{c}_{k}") for k in range(r)]
                self.X[c] = Xk
                for k in range(r):
                    cons.append(lmi.gram_expr(Xk[k], B2c[k], Z) - eps * np.eye(n + pc) >> 0)
                    self.n_psd += 1
            else:
                X = cp.Variable((n, n), symmetric=True, name=f"X_{c}") if self.form == "dilated" \
                    else self.Xc
                self.X[c] = X
                for i in _unique([_key(B2c[i]) for i in range(r)]):
                    cons.append(lmi.gram_expr(X, B2c[i], Z) - eps * np.eye(n + pc) >> 0)
                    self.n_psd += 1
            self.Z[c], self.gamma[c] = Z, g
            cons.append(cp.trace(Z) <= 1)
            data = lambda i, Cc=Cc, Dc=Dc: _key(s.A[i], s.B1[i], Cc[i], Dc[i])  # noqa: E731
            I = np.eye(2 * n + qc) if self.form == "dilated" else np.eye(n + qc)
            if self.pd:  # for each gain rule j, the relaxation over (plant i, Lyapunov k)
                for j in range(r):
                    for cond in _relax.conditions(self.relaxation, r, 2, key=lambda ik: (data(ik[0]), ik[1])):
                        blk = _relax.weighted(cond, lambda ik, j=j, Cc=Cc, Dc=Dc, g=g, Xk=Xk: lmi.dilated_expr(
                            s.A[ik[0]], s.B1[ik[0]], Cc[ik[0]], Dc[ik[0]], self.G[j], self.Y[j], Xk[ik[1]], g))
                        cons.append(-blk - eps * I >> 0)
                        self.n_psd += 1
            elif self.form == "dilated":  # EveryPair (Specification refuses others): G_j per gain rule
                for j in range(r):
                    for i in _unique([data(i) for i in range(r)]):
                        cons.append(-lmi.dilated_expr(s.A[i], s.B1[i], Cc[i], Dc[i], self.G[j],
                                                      self.Y[j], X, g) - eps * I >> 0)
                        self.n_psd += 1
            else:  # form (b): the relaxation's weighted sums of Phi_ij (affine in X, Y, gamma)
                for cond in _relax.conditions(self.relaxation, r, 2, key=lambda ij: (data(ij[0]), ij[1]),
                                              gain_major=True):
                    blk = _relax.weighted(cond, lambda ij, Cc=Cc, Dc=Dc, X=X, g=g: lmi.common_expr(
                        s.A[ij[0]], s.B1[ij[0]], Cc[ij[0]], Dc[ij[0]], self.Y[ij[1]], X, g))
                    cons.append(-blk - eps * I >> 0)
                    self.n_psd += 1
            if c in self.bound_params:
                bound_cons.append((c, g))
        self.X_input, input_cons = None, []
        if self.input_bound is not None:
            cons.extend(self._input_blocks())
            input_cons = [cp.diag(Q) <= u2 for Q, u2 in self._input_rows]
        if self.region_data is not None:
            cons.extend(region_blocks(self))
        obj = cp.sum(cp.hstack([self.gamma[c] for c in self.channels])) if self.channels \
            else cp.Constant(0.0)
        self.problem = cp.Problem(cp.Minimize(obj), cons + input_cons
                                  + [g <= self.bound_params[c] for c, g in bound_cons])
        assert self.problem.is_dpp()
        # phase one for bounded specifications (built lazily, on a failed solve only):
        # minimize t s.t. gamma_theta <= t b_theta; t* > 1 proves the bounds infeasible at lam.
        self._base_cons, self._bound_vars, self._phase1 = cons, bound_cons, None

    def _conds(self, keys_of_i):
        """The relaxation's conditions over (plant i, gain j), blocks with identical rule
        data `keys_of_i(i)` and gain j generated once (EveryPair: every ordered pair, j
        outer; form (c) takes EveryPair only)."""
        return _relax.conditions(self.relaxation, self.ssys.r, 2, key=lambda ij: (keys_of_i(ij[0]), ij[1]),
                                 gain_major=True)

    def _decay(self, i, j, X, B2i):
        s = self.ssys
        if self.form == "dilated":
            return peak.decay_dilated_expr(s.A[i], s.B1[i], self.G[j], self.Y[j], X, B2i, self.sdil)
        return peak.decay_common_expr(s.A[i], s.B1[i], self.Y[j], X, B2i)

    def _rows(self, W, j, X, Q, key):
        if self.form == "dilated":
            if (key, j) not in self.F:
                n = self.ssys.n
                self.F[(key, j)] = cp.Parameter((n, n), name=f"F_{key}_{j}", value=np.eye(n))
            return peak.rows_dilated_expr(W, self.G[j], X, Q, self.F[(key, j)])
        return peak.rows_common_expr(W, X, Q)

    def set_tangents(self, point: SDPSolution | None = None, beta: float | None = None) -> None:
        """Set every tangent F of the form (c) row blocks: beta I, or (at a `point`, an
        `SDPSolution` of `solve` or `_point()`, scaled) F_(c,j) = X_c^-1 G_j, which makes
        the row bound exact at that point (so that point stays feasible and a re-solve
        cannot do worse)."""
        for (key, j), F in self.F.items():
            if point is None:
                F.value = float(beta) * np.eye(self.ssys.n)
            else:
                X = point.X_input if key == "input" else point.X[key]
                F.value = np.linalg.solve(0.5 * (X + X.T), point.G[j])

    def _peak_channel(self, c) -> list:
        """Energy-to-peak channel c (peak.py): its own X (form (c); form (b): the common X),
        gamma^2 as the variable, the Lyapunov blocks with B2_i and the row blocks per pair."""
        s, n, eps = self.ssys, self.ssys.n, self.eps
        B2c, Cc, Dc = s.channel(c)
        pc, qc = B2c.shape[2], Cc.shape[1]
        X = cp.Variable((n, n), symmetric=True, name=f"X_{c}") if self.form == "dilated" else self.Xc
        g2 = cp.Variable(name=f"gamma2_{c}")
        self.X[c], self.Z[c], self.gamma[c] = X, None, g2
        cons = []
        dim = (2 * n if self.form == "dilated" else n) + pc
        for cond in self._conds(lambda i: _key(s.A[i], s.B1[i], B2c[i])):
            blk = _relax.weighted(cond, lambda ij: self._decay(ij[0], ij[1], X, B2c[ij[0]]))
            cons.append(-blk - eps * np.eye(dim) >> 0)
            self.n_psd += 1
        Qs = {}

        def rows(ij):  # [[X, W_ij'], [W_ij, Q_ij]], diag Q_ij <= gamma^2: one Q per block (i, j)
            i, j = ij
            if ij not in Qs:
                Q, qcons = peak.row_bound_matrix(g2, qc, f"Q_{c}_{i}_{j}")
                cons.extend(qcons)
                Qs[ij] = Q
            W = Cc[i] @ (self.G[j] if self.form == "dilated" else X) + Dc[i] @ self.Y[j]
            return self._rows(W, j, X, Qs[ij], c)

        for cond in self._conds(lambda i: _key(Cc[i], Dc[i])):
            cons.append(_relax.weighted(cond, rows) >> 0)  # non-strict: gamma is re-derived from X
            self.n_psd += 1
        return cons

    def _input_blocks(self) -> list:
        """The peak input bound (peak.py): X_input (form (c): its own; form (b): the common
        X), the decrease blocks for w = 0, the initial set and the rows of K_j X K_j'. Sets
        self._input_rows = [(Q_j, u_max_s^2)]."""
        s, n, m, eps = self.ssys, self.ssys.n, self.ssys.m, self.eps
        sc = self.scaling
        X = cp.Variable((n, n), symmetric=True, name="X_input") if self.form == "dilated" else self.Xc
        self.X_input = X
        cons = []
        dim = 2 * n if self.form == "dilated" else n
        for cond in self._conds(lambda i: _key(s.A[i], s.B1[i])):
            blk = _relax.weighted(cond, lambda ij: self._decay(ij[0], ij[1], X, None))
            cons.append(-blk - eps * np.eye(dim) >> 0)
            self.n_psd += 1
        iset = self.initial_set
        if iset.kind == "vertices":
            V = iset.vertices / sc.t[None, :]
            keep = _unique([_key(v * np.sign(v[np.flatnonzero(v)[0]]) if np.any(v) else v) for v in V])
            for k in keep:
                if np.any(V[k]):
                    cons.append(peak.vertex_expr(V[k], X) >> 0)  # non-strict: checked with rtol
                    self.n_psd += 1
        else:
            Es = iset.E / sc.t[:, None] / sc.t[None, :]
            cons.append(X - Es >> 0)
            self.n_psd += 1
        u2 = (np.asarray(self.input_bound) / sc.tu) ** 2
        self._input_rows = []
        for j in range(s.r):
            Q = cp.Variable((m, m), symmetric=True, name=f"Q_input_{j}")
            self._input_rows.append((Q, u2))
            cons.append(self._rows(self.Y[j], j, X, Q, "input") >> 0)
            self.n_psd += 1
        return cons

    @property
    def conic_dimension(self) -> int:
        """PSD cone dimension of the SDP (what `Auto` decides on)."""
        return _solver.conic_dimension(self.problem)

    def _problem_for(self, solver: str) -> cp.Problem:
        if solver not in self._problems:
            self._problems[solver] = self.problem if not self._problems else \
                cp.Problem(self.problem.objective, self.problem.constraints)
        return self._problems[solver]

    # ------------------------------------------------------------------------------
    def bound_value(self, c: str) -> float:
        """The current bound on channel c's gamma (a peak channel's parameter holds its square)."""
        v = float(self.bound_params[c].value)
        return float(np.sqrt(v)) if c in self.peak else v

    @property
    def _parametrized_blocks(self) -> bool:
        """Whether some blocks multiply G_j and Y_j by another Parameter: the form (c) peak rows'
        tangents F (peak channels, the input bound) and the decay and region blocks' time scale s."""
        return bool(self.peak) or self.input_bound is not None or self.region_data is not None

    def set_lam(self, lam: float, anchor: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Write lam into the problem (module docstring): the basis form's [M_j; N_j] = the
        orthonormal basis of null([A_j - lam I, B1_j]) of eq. (48) on the scaled data, the
        equality form's lam Parameter (without structure lam is only recorded). anchor (the
        basis form): bases (M "r n m", N "r m m") from another lam; their orthogonal
        projection onto the null spaces at this lam is written instead, a basis that moves
        smoothly with lam (for derivatives in lam, sensitivity.py). lam must have passed
        `check_lam` (a controllable mode of every rule)."""
        self.lam = float(lam)
        if self.lam_parameter is not None:
            self.lam_parameter.value = self.lam
        if not self.M:
            return
        s = self.ssys
        if anchor is None:
            M, N = null_basis(s.A, s.B1, self.lam)
        else:
            B0 = np.concatenate([np.asarray(anchor[0], float), np.asarray(anchor[1], float)], axis=1)
            W = np.concatenate([s.A - self.lam * np.eye(s.n)[None], s.B1], axis=2)  # "r n (n+m)"
            Wt = np.swapaxes(W, 1, 2)
            B = B0 - Wt @ np.linalg.solve(W @ Wt, W @ B0)
            M, N = B[:, :s.n], B[:, s.n:]
        for j in range(s.r):
            self.M[j].value, self.N[j].value = M[j], N[j]

    def spec_text(self, lam) -> str:
        obj = " + ".join(f"gamma[{c}]^2" if c in self.peak else f"gamma[{c}]" for c in self.channels) \
            or "0 (feasibility)"
        bnd = ", ".join(f"channel {c} bounded by {self.bound_value(c):g}" + (" (peak)" if c in self.peak else "")
                        for c in self.bounds)
        if self.input_bound is not None:
            ub = "|u| <= (" + ", ".join(f"{v:g}" for v in self.input_bound) + ") from the initial set"
            bnd = f"{bnd}, {ub}" if bnd else ub
        pk = f"; peak (energy-to-peak) channels {', '.join(self.peak)}" if self.peak else ""
        st = "structured (eqs. (49)-(50))" if self.structured else "unstructured PDC"
        return (f"minimize {obj}" + (f" s.t. {bnd}" if bnd else "") + pk
                + f"; lam={lam:g}; form={self.form}{self._class_text()}; {st}")

    def _class_text(self) -> str:
        """'' for the defaults (every pair, common X), else the certificate's classes."""
        rel = "" if isinstance(self.relaxation, _relax.EveryPair) else f" {self.relaxation}"
        return rel + (f" {self.lyapunov}" if self.pd else "")

    def _phase_one(self, solver: AbstractSDPSolver):
        """min t s.t. the LMIs and gamma_theta <= t b_theta: (t*, gammas) or (None, {})."""
        if self._phase1 is None:
            t = cp.Variable(name="t")
            cons = self._base_cons + [g <= t * self.bound_params[c] for c, g in self._bound_vars]
            if self.input_bound is not None:
                cons += [cp.diag(Q) <= t * u2 for Q, u2 in self._input_rows]
            self._phase1 = (cp.Problem(cp.Minimize(t), cons), t)
        prob, t = self._phase1
        try:
            solver.solve(prob, "phase one of the bounds", [t])
        except DesignError:
            return None, {}
        gam = {c: (float(np.sqrt(max(g.value, 0.0))) if c in self.peak else float(g.value))
               for c, g in self._bound_vars}
        if self.input_bound is not None:
            tu = self.scaling.tu
            gam["|u|"] = tuple(float(np.sqrt(max(np.max([Q.value[k, k] for Q, _ in self._input_rows]), 0.0)) * tu[k])
                               for k in range(self.ssys.m))
        return float(t.value), gam

    def solve(self, lam: float | None = None, *, solver: AbstractSDPSolver = Auto(), bounds=None,
              beta: float | None = None, tangent_steps: int = 0, dilation=None) -> SDPSolution:
        """Solve at `lam` (required when structured) and optional new `bounds` values
        {bounded channel: value}.

        Returns the scaled `SDPSolution`. Raises `DesignError` if the status is
        infeasible/unbounded or no solution is present; an "optimal_inaccurate" point is
        returned with its status (the certificate decides whether it is usable).
        solver: an `AbstractSDPSolver` (default `Auto()`: by `conic_dimension`, re-solved
        with the other solver when it returns no point; the verification fallback is
        `design`'s: it needs the certificate). beta, tangent_steps: the tangents F of the
        form (c) peak rows (peak.rows_dilated_expr): F = beta I first, then up to
        `tangent_steps` re-solves with F = X^-1 G of the last point (`set_tangents`);
        `.tangent_solves` counts the solves. dilation: the time scale s of the form (c) peak
        decay blocks (peak.decay_dilated_expr), a number or a sequence tried in order until
        one gives a point (`.dilation`).
        """
        solver = as_solver(solver)
        out, outcome = solver.run(lambda s: (o := self._solve_dilations(lam, s, bounds, beta, tangent_steps,
                                                                        dilation), o.outcome, None),
                                  self.conic_dimension)
        return dataclasses.replace(out, outcome=outcome)

    def _solve_dilations(self, lam, solver, bounds, beta, steps, dilation) -> SDPSolution:
        """`_solve_once` at each dilation s of `dilation` in turn, until one returns a point."""
        if dilation is None or not (self.form == "dilated" and self._parametrized_blocks):
            return self._solve_once(lam, solver, bounds, beta, steps)
        cands = [float(v) for v in np.atleast_1d(np.asarray(dilation, dtype=float))]
        if not cands or not all(np.isfinite(v) and v > 0 for v in cands):
            raise ValueError(f"dilation: every time scale must be finite and > 0, got {cands}")
        errs = []
        for k, v in enumerate(cands):
            self.sdil.value = v
            try:
                # the first time scale with phase one (the smallest achievable bounds, reported
                # when every one fails); the others one plain attempt each
                out = self._solve_once(lam, solver, bounds, beta, steps, phase_one=k == 0)
            except DesignError as e:
                errs.append((v, e))
                continue
            return dataclasses.replace(out, dilation=v)
        v, err = errs[0]
        raise DesignError(f"{err} (form (c) dilation s = {v:g}; also tried s = {', '.join(f'{c:g}' for c in cands[1:])})"
                          if len(cands) > 1 else str(err), status=err.status, spec=err.spec) from None

    def _point(self) -> SDPSolution | None:
        """The current (scaled) X per channel, X_input and G of the variables (the rest of
        the record empty); None while some of them hold no value."""
        val = lambda v: None if v.value is None else np.asarray(v.value, dtype=float)  # noqa: E731
        X, G = {c: val(x) for c, x in self.X.items()}, [val(g) for g in self.G]
        if any(x is None for x in X.values()) or any(g is None for g in G):
            return None
        return SDPSolution(lam=None, gamma={}, X=X, Z={}, G=np.stack(G), Y=np.zeros((0,)),
                           outcome=SolverOutcome(solver="", status=""), seconds={},
                           X_input=None if self.X_input is None else val(self.X_input))

    def _solve_once(self, lam, solver: AbstractSDPSolver, bounds, beta=None, steps: int = 0,
                    phase_one: bool = True) -> SDPSolution:
        """`_solve_single`, then (form (c) with peak rows, steps > 0) up to `steps` re-solves
        with the tangents F moved to the last point (set_tangents): each re-solve keeps the
        last point feasible, so the objective cannot increase; a first solve that is
        infeasible moves the tangents to the phase-one point and tries again."""
        if not (steps > 0 and self.form == "dilated" and self.F):
            return self._solve_single(lam, solver, bounds, beta, phase_one)
        n_solves = 1
        try:
            out = self._solve_single(lam, solver, bounds, beta, phase_one)
        except DesignError as e:
            err, out, best = e, None, None
            if phase_one and (self.bounds or self.input_bound is not None):
                # move the tangents along phase one (its point is in the variables) until the
                # bounds can hold, then solve the specification itself
                for _ in range(steps):
                    pt = self._point()
                    if pt is None:
                        break
                    self.set_tangents(pt)
                    t, _ = self._phase_one(solver)
                    n_solves += 1
                    if t is None:
                        break
                    best = t if best is None else min(best, t)
                    if t <= 1:
                        try:
                            out = self._solve_single(lam, solver, bounds, None)
                            n_solves += 1
                        except DesignError as e2:
                            err = e2
                        break
            if out is None:
                if best is not None:
                    err = DesignError(f"{err}; with the form (c) tangents moved {n_solves - 1} times, phase one "
                                      f"reached {best:.4g}", status=err.status, spec=err.spec)
                raise err from None
            steps = 0  # the tangents were spent on reaching feasibility
        objective = lambda o: sum(o.gamma[c] ** 2 if c in self.peak else o.gamma[c]  # noqa: E731
                                  for c in self.channels)
        tsum, wsum = out.seconds["solve"], out.seconds["wall"]
        for _ in range(steps):
            self.set_tangents(out)
            n_solves += 1
            try:
                new = self._solve_single(lam, solver, bounds, None)
            except DesignError:
                break
            tsum, wsum = tsum + new.seconds["solve"], wsum + new.seconds["wall"]
            better = objective(new) < objective(out) * (1 - 1e-3)
            if objective(new) <= objective(out):
                out = new
            if not better:
                break
        return dataclasses.replace(out, seconds={**out.seconds, "solve": tsum, "wall": wsum},
                                   tangent_solves=n_solves)

    def _solve_single(self, lam, solver: AbstractSDPSolver, bounds, beta=None, phase_one: bool = True) -> SDPSolution:
        """`solve` with one solver (no fallback), one SDP solve (and, when it fails on a
        bounded specification and `phase_one`, the phase one that says by how much)."""
        if self.structured:
            if lam is None:
                raise ValueError("lam: required for a structured design")
            lam = check_lam(lam, self.sys)
        elif lam is not None:
            lam = check_lam(lam)
        if lam is not None:
            self.set_lam(lam)
        if beta is not None:
            beta = float(beta)
            if not (np.isfinite(beta) and beta > 0):
                raise ValueError(f"beta: must be finite and > 0, got {beta}")
            self.set_tangents(beta=beta)
        if bounds is not None:
            for c, b in bounds.items():
                if c not in self.bound_params:
                    raise ValueError(f"bounds: channel {c!r} is not bounded in this problem "
                                     f"(bounded: {tuple(self.bound_params)})")
                b = float(b)
                if not np.isfinite(b) or b <= 0:
                    raise ValueError(f"bounds: bound for {c!r} must be finite and > 0")
                self.bound_params[c].value = b * b if c in self.peak else b
        spec = self.spec_text(lam if lam is not None else float("nan"))
        # a DPP problem is compiled on its first solve and whenever the solver changes (cvxpy
        # caches one parametrized program, for the last solver); the other solves re-use it
        first = solver.name not in self._problems
        variables = list(self.gamma.values())
        try:
            outcome = solver.solve(self._problem_for(solver.name), spec, variables)
        except DesignError as e:
            why = ""
            kind = str(e).split(":", 1)[0]
            if kind == "no solution":
                kind = ("no solution (the solver stopped on a numerical error; an infeasible or "
                        "nearly infeasible specification is the usual cause)")
            if phase_one and (self.bounds or self.input_bound is not None) and kind != "unbounded":
                t, gam = self._phase_one(solver)
                if t is not None and t > 1:
                    kind = "infeasible"
                    sq = " (its square for peak channels and the input bound)" \
                        if self.peak or self.input_bound is not None else ""
                    why = (f"; the bounds cannot all hold: the smallest achievable max over bounded "
                           f"channels of gamma/bound{sq} is {t:.4g} > 1 (at gamma "
                           + ", ".join(f"{c}={_fmt(v)}" for c, v in gam.items()) + ")")
            raise DesignError(f"{kind}: {spec}{why} (cvxpy status {e.status!r}, solver {solver.name})",
                              status=e.status, spec=spec) from None
        finally:
            self.compiles += int(first)
        wall, tsolve = outcome.wall_seconds, outcome.solve_seconds
        tcomp = max(wall - tsolve, 0.0) if first else 0.0
        val = lambda v: np.asarray(v.value, dtype=float)  # noqa: E731
        if self.pd:
            X = {c: np.stack([val(x) for x in xs]) for c, xs in self.X.items()}
            G = np.stack([val(g) for g in self.G])
        elif self.form == "dilated":
            X = {c: val(x) for c, x in self.X.items()}
            G = np.stack([val(g) for g in self.G])
        else:
            Xc = val(self.Xc)
            X = {c: Xc for c in self.X}
            G = np.stack([Xc] * self.ssys.r)
        V = L = F = None
        if self.structured:
            n, m, r = self.ssys.n, self.ssys.m, self.ssys.r
            V = np.stack([val(v) for v in self.V])
            L = np.stack([val(v) for v in self.Lv]) if n > m else np.zeros((r, n, 0))
            F = np.stack([val(v) for v in self.Fv]) if n > m else np.zeros((r, m, 0))
        return SDPSolution(
            lam=lam, gamma={c: (float(np.sqrt(max(g.value, 0.0))) if c in self.peak else float(g.value))
                            for c, g in self.gamma.items()},
            X=X, Z={c: val(z) for c, z in self.Z.items() if z is not None}, G=G,
            Y=np.stack([val(y) for y in self.Y]), outcome=outcome,
            seconds={"compile": tcomp, "solve": tsolve, "wall": wall, "first_solve": first},
            iterations=outcome.iterations, X_input=None if self.input_bound is None else val(self.X_input),
            V=V, L=L, F=F)
