"""The region of validity, certified (docs/METHOD.md section 15): an invariant ellipsoid
E = {x : x' X^-1 x <= 1} of the closed loop x' = A(h) x + B2(h) w, A(h) = sum_ij h_i h_j
(A_i + B1_i K_j), that holds the declared initial set, absorbs the disturbance and lies
inside every face a_l' x <= b_l of the sector region. While x stays in E it stays in the
region, where the T-S model is exact; so the T-S certificate holds for the nonlinear plant
from that initial set and under that disturbance.

The conditions on (X, mu), with Phi_ij the block of pair (i, j) (reduced by a relaxation,
core/relaxation.py; `EveryPair` by default):

- energy bound ||w||_2 <= W:  Phi_ij = [[A_ij X + X A_ij', B2_i], [B2_i', -mu I]] < 0,
  v' X^-1 v + mu W^2 <= 1 at every vertex v of the initial set;
- peak bound |w(t)| <= W, decay rate alpha > 0:  Phi_ij = [[A_ij X + X A_ij' + alpha X,
  B2_i], [B2_i', -mu I]] < 0 with mu = alpha / W^2, v' X^-1 v <= 1 at every vertex;
- no disturbance: A_ij X + X A_ij' < 0, v' X^-1 v <= 1;
- faces: a_l' X a_l <= b_l^2 (max over E of a_l' x is sqrt(a_l' X a_l)).

`region_blocks` adds them to the design SDP (the common X of form "common", or an X of its
own with the slack G_j of form "dilated"); `certify_region` solves them for fixed gains
(minimizing the largest face ratio); `region_check` re-derives every number on the returned
X and gains with NumPy and names the face, vertex or pair that fails; `largest_scale` and
`largest_disturbance` bisect the declared initial set's scale and the disturbance size.
"""

from __future__ import annotations

import dataclasses
import math

import cvxpy as cp
import numpy as np
import scipy.linalg

from ..core.initial_set import InitialSet
from ..core.region import Disturbance, Faces, RegionRequest
from ..core.relaxation import AbstractRelaxation, EveryPair
from . import lmi
from ._errors import DesignError
from ._system import System, as_system, check_rule_gains
from .scaling import Scaling, compute_scaling
from .solver import AbstractSDPSolver, Auto, as_solver

#: strictness margin of the decay blocks in the scaled data (as design.h2.EPS)
EPS = 1e-5
#: relative tolerance of the face and initial-set clauses (the certificate's H2_RTOL)
RTOL = 1e-6
#: the initial-set and face conditions are imposed at 1 - MARGIN instead of 1, so that the
#: solver's feasibility tolerance stays inside the certificate's RTOL
MARGIN = 1e-5
#: bisection steps of `largest_scale` / `largest_disturbance` (relative width 2^-12 of the bracket)
BISECT_STEPS = 12
#: the decay rate used by the design SDP for a peak bound without alpha (the a-posteriori
#: analysis `certify_region` line-searches it instead)
DESIGN_ALPHA = 0.5


# ---------------------------------------------------------------------------------------
# what the model and the request give
# ---------------------------------------------------------------------------------------
def region_faces(model) -> Faces:
    """The faces of the sector region of a plant (its `sector()` declaration: a box on the
    states the premises read) or of a `fuzzy.SectorModel`; ValueError naming `region` for a
    model whose premises are all constant parameters (no region certificate is needed:
    its T-S model is exact at every state) or that declares no sector region."""
    sm = model
    if callable(getattr(model, "sector_model", None)):
        try:
            sm = model.sector_model()
        except (NotImplementedError, TypeError) as e:
            raise ValueError(f"region: {type(model).__name__} declares no sector region (sector()): {e}") from None
    spec = getattr(sm, "spec", None)
    if spec is None or not hasattr(spec, "region"):
        raise ValueError(f"region: {type(model).__name__} carries no sector region; pass a plant with sector(), "
                         f"or give the faces (RegionRequest(faces=...))")
    if not spec.region:
        raise ValueError(f"region: the premises of {type(model).__name__} are all constant parameters (no state "
                         f"premise): its T-S model is exact at every state, so it needs no region certificate")
    return Faces.box(dict(spec.region), int(spec.n), tuple(spec.state_names))


def set_outside(iset: InitialSet, faces: Faces) -> str | None:
    """A line naming the vertex (or the face, for an ellipsoid) of `iset` outside the
    region, or None when the set lies inside."""
    if iset.kind == "vertices":
        lhs = iset.vertices @ faces.a.T
        bad = np.argwhere(lhs > faces.b[None, :] * (1 + 1e-12))
        if bad.size:
            k, l = (int(v) for v in bad[0])
            x0 = ", ".join(f"{v:.4g}" for v in iset.vertices[k])
            return f"vertex {k} (x0 = [{x0}]) is outside the region face {faces.names[l]!r}"
        return None
    reach = np.sqrt(np.einsum("ln,nm,lm->l", faces.a, iset.E, faces.a))
    bad = np.flatnonzero(reach > faces.b * (1 + 1e-12))
    if bad.size:
        return f"the ellipsoid crosses the region face {faces.names[int(bad[0])]!r}"
    return None


def resolved(model, request: RegionRequest) -> RegionRequest:
    """`request` with its faces and initial set filled in from `model` and checked
    (`resolve_request`): what `design` records in the specification."""
    faces, iset, dist = resolve_request(model, request)
    return RegionRequest(initial_set=iset, disturbance=dist, faces=faces)


def resolve_request(model, request: RegionRequest, faces: Faces | None = None
                    ) -> tuple[Faces, InitialSet, Disturbance | None]:
    """(faces, initial set, disturbance) of `request` for `model`, checked before any
    solve: the faces of the model's region (or `faces`), the request's initial set or the
    plant's `initial_set()`, of the model's dimension and inside the region."""
    if not isinstance(request, RegionRequest):
        raise ValueError(f"region: expected a RegionRequest, got {type(request).__name__}")
    faces = faces if faces is not None else request.faces if request.faces is not None else region_faces(model)
    iset = request.initial_set
    if iset is None:
        hook = getattr(model, "initial_set", None)
        iset = hook() if callable(hook) else None
        if iset is None:
            raise ValueError("region.initial_set: none given and the plant declares no initial_set()")
    iset = InitialSet.from_dict(iset, "region.initial_set").check_states(faces.n, "region.initial_set")
    why = set_outside(iset, faces)
    if why is not None:
        raise ValueError(f"region.initial_set: not inside the region: {why}")
    return faces, iset, request.disturbance


def scaled_set(iset: InitialSet, s: float) -> InitialSet:
    """The initial set scaled by s > 0 about the equilibrium."""
    if iset.kind == "vertices":
        if iset.box_lo is not None:
            return InitialSet.box(np.asarray(iset.box_lo) * s, np.asarray(iset.box_hi) * s)
        return InitialSet.points(iset.vertices * s)
    return InitialSet.ellipsoid(iset.E * s * s)


# ---------------------------------------------------------------------------------------
# the blocks (cvxpy)
# ---------------------------------------------------------------------------------------
def _mu_alpha(dist: Disturbance | None, alpha: float | None):
    """(mu variable or constant or None, alpha): energy -> (Variable, 0); peak -> (alpha /
    W^2, alpha); none -> (None, 0)."""
    if dist is None:
        return None, 0.0
    if dist.kind == "energy":
        return cp.Variable(nonneg=True, name="mu_region"), 0.0
    a = float(alpha if alpha is not None else dist.alpha if dist.alpha is not None else DESIGN_ALPHA)
    return a / dist.size**2, a


def _block_common(A, B1, B2, K_or_Y, X, mu, alpha, fixed: bool):
    """Phi_ij of the module docstring (form (b)): K fixed (fixed=True, A_ij = A + B1 K) or
    Y_j = K_j X a variable; symmetric."""
    n = A.shape[0]
    L = (A + B1 @ K_or_Y) @ X if fixed else A @ X + B1 @ K_or_Y
    T = L + L.T + alpha * X
    if mu is None:
        return T
    p = B2.shape[1]
    muI = mu * np.eye(p) if not isinstance(mu, cp.Expression) else mu * np.eye(p)
    return cp.bmat([[T, B2], [B2.T, -muI]]) if n else T


def _block_dilated(A, B1, B2, G, Y, X, mu, alpha, s):
    """Phi_ij in the dilated form (peak.decay_dilated_expr with -mu I and A + alpha/2 I):
    [[-(G + G'), *, *], [(A + alpha/2) G + B1 Y + s G + X, -2 s X, *], [0, B2', -mu I]];
    with N = [[A_ij + (alpha/2 + s) I, I, 0], [0, 0, I]] the G terms cancel and N (.) N' is
    the form (b) block (docs/METHOD.md section 15)."""
    n = A.shape[0]
    T21 = A @ G + (0.5 * alpha + s) * G + B1 @ Y + X
    rows = [[-(G + G.T), T21.T], [T21, -2 * s * X]]
    if mu is None:
        return cp.bmat(rows)
    p = B2.shape[1]
    z = np.zeros((n, p))
    return cp.bmat([[rows[0][0], rows[0][1], z], [rows[1][0], rows[1][1], B2], [z.T, B2.T, -mu * np.eye(p)]])


def _set_and_faces(X, mu, dist, iset: InitialSet, faces: Faces, sc: Scaling, t=None) -> list:
    """The initial-set and face constraints in the scaled data (x = T xs); t: a face ratio
    variable (a_l' X a_l <= t b_l^2), None: t = 1."""
    n = X.shape[0]
    cons = []
    one = 1.0 - MARGIN
    slack = one if (mu is None or dist.kind != "energy") else one - dist.size**2 * mu
    if iset.kind == "vertices":
        for v in iset.vertices / sc.t[None, :]:
            if np.any(v):
                col = v.reshape(-1, 1)
                top = cp.reshape(slack, (1, 1), order="F") if isinstance(slack, cp.Expression) else np.array([[slack]])
                cons.append(cp.bmat([[top, col.T], [col, X]]) >> 0)
    else:
        Es = iset.E / sc.t[:, None] / sc.t[None, :]
        cons.append(slack * X - Es >> 0 if not isinstance(slack, cp.Expression) else
                    cp.bmat([[X, np.eye(n)], [np.eye(n), _inv_lower(Es, slack)]]) >> 0)
    if isinstance(slack, cp.Expression):
        cons.append(slack >= 0)
    As = faces.a * sc.t[None, :]
    for a, b in zip(As, faces.b, strict=True):
        lhs = a @ X @ a
        cons.append(lhs <= (t if t is not None else one) * b * b)
    return cons


def _inv_lower(Es, slack):
    """E^-1 slack for the ellipsoid set under an energy bound: x' X^-1 x + mu W^2 <= 1 on
    x' E^-1 x <= 1 iff X^-1 <= (1 - mu W^2) E^-1, i.e. [[X, I], [I, slack E^-1]] >= 0."""
    return slack * np.linalg.inv(0.5 * (Es + Es.T))


def region_blocks(problem) -> list:
    """The region conditions for a `DesignProblem` whose spec has `region` (resolved: a
    `RegionRequest` with its faces, initial set and disturbance in `problem.region_data`):
    form "common": on the common X with Y_j; form "dilated": an X of its own with the G_j,
    Y_j of eq. (33) and the time scale problem.sdil. Sets problem.X_region and
    problem.mu_region."""
    s = problem.ssys
    faces, iset, dist = problem.region_data
    relax = problem.relaxation
    eps, n = problem.eps, s.n
    if problem.form == "dilated":
        X = cp.Variable((n, n), symmetric=True, name="X_region")
    else:
        X = problem.Xc
    mu, alpha = _mu_alpha(dist, None)
    B2 = s.B2
    cons = []
    blocks = {}
    for i in range(s.r):
        for j in range(s.r):
            if problem.form == "dilated":
                blocks[(i, j)] = _block_dilated(s.A[i], s.B1[i], B2[i], problem.G[j], problem.Y[j], X, mu, alpha,
                                                problem.sdil)
            else:
                blocks[(i, j)] = _block_common(s.A[i], s.B1[i], B2[i], problem.Y[j], X, mu, alpha, fixed=False)
    for cond in relax.conditions(s.r, 2):
        M = sum(w * blocks[idx] for idx, w in cond.terms)
        d = M.shape[0]
        cons.append(-M - eps * np.eye(d) >> 0)
    cons += _set_and_faces(X, mu, dist, iset, faces, problem.scaling)
    problem.X_region, problem.mu_region, problem.alpha_region = X, mu, alpha
    return cons


# ---------------------------------------------------------------------------------------
# the certificate
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RegionCertificate:
    """The region of validity, checked on the returned X and gains alone (module docstring).

    X "n n": the ellipsoid {x' X^-1 x <= 1}; mu, alpha: the disturbance multiplier and the
    decay rate; disturbance: the bound certified (None: w = 0). faces: the region's faces;
    face_ratios: sqrt(a_l' X a_l) / b_l per face (<= 1: the ellipsoid inside the face).
    decay_margin: the smallest definiteness margin of -Phi over the relaxation's conditions
    (> 0 required), decay_where: which condition. set_kind, set_values: per vertex
    v' X^-1 v (+ mu W^2 for an energy bound; an ellipsoid: the one largest value), each <= 1;
    vertices: the initial set's (None: ellipsoid). relaxation: its name. largest_scale,
    largest_disturbance: the bisected figures (informational; None: not computed)."""

    X: np.ndarray
    mu: float
    alpha: float
    disturbance: Disturbance | None
    faces: Faces
    face_ratios: tuple[float, ...]
    decay_margin: float
    decay_where: str
    set_kind: str
    set_values: tuple[float, ...]
    initial_set: InitialSet
    relaxation: str = "every-pair"
    largest_scale: float | None = None
    largest_disturbance: float | None = None
    rtol: float = RTOL

    @property
    def reasons(self) -> list[str]:
        out, rtol = [], self.rtol
        if not self.decay_margin > 0:
            out.append(f"region: the invariance block fails at {self.decay_where} (margin {self.decay_margin:.3g} <= 0)")
        if self.disturbance is not None and self.disturbance.kind == "peak" and \
                not self.mu * self.disturbance.size**2 <= self.alpha * (1 + rtol):
            out.append(f"region: mu W^2 = {self.mu * self.disturbance.size ** 2:.6g} exceeds alpha {self.alpha:.6g}")
        for name, r in zip(self.faces.names, self.face_ratios, strict=True):
            if not (math.isfinite(r) and r <= 1 + rtol):
                out.append(f"region: the invariant ellipsoid crosses the face {name!r} (reaches {r:.6g} of it)")
        V = self.initial_set.vertices if self.set_kind == "vertices" else None
        for k, val in enumerate(self.set_values):
            if not (math.isfinite(val) and val <= 1 + rtol):
                if V is not None:
                    x0 = ", ".join(f"{a:.4g}" for a in V[k])
                    out.append(f"region: initial-set vertex {k} (x0 = [{x0}]) is outside the invariant ellipsoid "
                               f"(value {val:.6g} > 1)")
                else:
                    out.append(f"region: the initial ellipsoid is not inside the invariant ellipsoid ({val:.6g} > 1)")
        return out

    @property
    def verified(self) -> bool:
        return not self.reasons

    def summary(self) -> str:
        w = "w = 0" if self.disturbance is None else str(self.disturbance)
        head = "certified" if self.verified else "NOT certified"
        extra = ""
        if self.largest_scale is not None:
            extra += f"; largest certified initial set: {self.largest_scale:.4g} x the declared one"
        if self.largest_disturbance is not None:
            extra += f"; largest certified disturbance at the declared set: {self.largest_disturbance:.4g}"
        return (f"region {head}: trajectories from the initial set with {w} stay inside the region "
                f"(worst face {max(self.face_ratios):.4g} of its distance){extra}")

    def to_dict(self) -> dict:
        return {"verified": self.verified, "reasons": self.reasons, "X": np.asarray(self.X).tolist(),
                "mu": self.mu, "alpha": self.alpha,
                "disturbance": None if self.disturbance is None else self.disturbance.to_dict(),
                "faces": self.faces.to_dict(), "face_ratios": list(self.face_ratios),
                "decay_margin": self.decay_margin, "decay_where": self.decay_where, "set_kind": self.set_kind,
                "set_values": list(self.set_values), "initial_set": self.initial_set.to_dict(),
                "relaxation": self.relaxation, "largest_scale": self.largest_scale,
                "largest_disturbance": self.largest_disturbance}

    @classmethod
    def from_dict(cls, d: dict | None) -> RegionCertificate | None:
        if not d:
            return None
        opt = lambda k: None if d.get(k) is None else float(d[k])  # noqa: E731
        return cls(X=np.asarray(d["X"], dtype=float), mu=float(d["mu"]), alpha=float(d["alpha"]),
                   disturbance=None if d.get("disturbance") is None else Disturbance.from_dict(d["disturbance"]),
                   faces=Faces.from_dict(d["faces"]), face_ratios=tuple(float(v) for v in d["face_ratios"]),
                   decay_margin=float(d["decay_margin"]), decay_where=str(d["decay_where"]),
                   set_kind=str(d["set_kind"]), set_values=tuple(float(v) for v in d["set_values"]),
                   initial_set=InitialSet.from_dict(d["initial_set"]), relaxation=str(d.get("relaxation", "")),
                   largest_scale=opt("largest_scale"), largest_disturbance=opt("largest_disturbance"))


def region_check(sys: System, K, X, mu: float, alpha: float, faces: Faces, iset: InitialSet,
                 dist: Disturbance | None, relaxation: AbstractRelaxation | None = None) -> RegionCertificate:
    """Every number of the region certificate re-derived with NumPy on the unscaled X "n n"
    and gains K "r m n" (module docstring): the relaxation's weighted sums of the blocks
    Phi_ij (lmi.definiteness_margin), v' X^-1 v at the initial set's vertices (Cholesky) or
    the largest generalized eigenvalue of (E, X), and sqrt(a_l' X a_l) / b_l per face."""
    K = check_rule_gains(sys, K)
    relaxation = EveryPair() if relaxation is None else relaxation
    X = 0.5 * (np.asarray(X, float) + np.asarray(X, float).T)
    mu = float(mu) if dist is not None else 0.0
    blocks = {}
    for i in range(sys.r):
        for j in range(sys.r):
            Acl = sys.A[i] + sys.B1[i] @ K[j]
            T = Acl @ X + X @ Acl.T + alpha * X
            if dist is not None:
                p = sys.B2.shape[2]
                T = np.block([[T, sys.B2[i]], [sys.B2[i].T, -mu * np.eye(p)]])
            blocks[(i, j)] = T
    margin, where = np.inf, ""
    for cond in relaxation.conditions(sys.r, 2):
        M = sum(w * blocks[idx] for idx, w in cond.terms)
        mg = lmi.definiteness_margin(-M)
        if mg < margin:
            margin, where = mg, "pair " + " + ".join(f"{w:.3g} ({i}, {j})" for (i, j), w in cond.terms)
    try:
        c = scipy.linalg.cho_factor(X)
        ok = True
    except np.linalg.LinAlgError:
        ok = False
    extra = mu * dist.size**2 if (dist is not None and dist.kind == "energy") else 0.0
    if iset.kind == "vertices":
        V = iset.vertices
        vals = np.einsum("kn,nk->k", V, scipy.linalg.cho_solve(c, V.T)) + extra if ok else np.full(len(V), np.inf)
    else:
        vals = np.array([float(scipy.linalg.eigh(iset.E, X, eigvals_only=True)[-1]) + extra]) if ok \
            else np.array([np.inf])
    ratios = np.sqrt(np.maximum(np.einsum("ln,nm,lm->l", faces.a, X, faces.a), 0.0)) / faces.b if ok \
        else np.full(len(faces.b), np.inf)
    return RegionCertificate(X=X, mu=mu, alpha=float(alpha), disturbance=dist, faces=faces,
                             face_ratios=tuple(float(v) for v in ratios), decay_margin=float(margin),
                             decay_where=where, set_kind=iset.kind, set_values=tuple(float(v) for v in vals),
                             initial_set=iset, relaxation=relaxation.name)


# ---------------------------------------------------------------------------------------
# fixed gains: the analysis SDP, the line search and the bisections
# ---------------------------------------------------------------------------------------
def _scaled_gains(K, sc: Scaling):
    return np.asarray(K, float) * sc.t[None, None, :] / sc.tu[None, :, None]


def _analysis(ss: System, Ks, sc: Scaling, faces, iset, dist, alpha, relaxation, solver, eps):
    """min t over (X, mu) of the region conditions with the faces a' X a <= t b^2 (scaled
    data) -> (t, X unscaled, mu, alpha); t = inf when the SDP has no point."""
    n = ss.n
    X = cp.Variable((n, n), symmetric=True, name="X_region")
    t = cp.Variable(name="t_region")
    mu, alpha = _mu_alpha(dist, alpha)
    blocks = {(i, j): _block_common(ss.A[i], ss.B1[i], ss.B2[i], Ks[j], X, mu, alpha, fixed=True)
              for i in range(ss.r) for j in range(ss.r)}
    cons = []
    for cond in relaxation.conditions(ss.r, 2):
        M = sum(w * blocks[idx] for idx, w in cond.terms)
        cons.append(-M - eps * np.eye(M.shape[0]) >> 0)
    cons += _set_and_faces(X, mu, dist, iset, faces, sc, t)
    prob = cp.Problem(cp.Minimize(t), cons)
    try:
        solver.solve(prob, "region of validity of fixed gains", [X, t])
    except DesignError:
        return math.inf, None, None, alpha
    muv = float(mu.value) if isinstance(mu, cp.Variable) else (0.0 if mu is None else float(mu))
    return float(t.value), sc.unscale_x(np.asarray(X.value)), muv, alpha


def _decay_rate(sys: System, K) -> float:
    """-max spectral abscissa over the pair loops A_i + B1_i K_j (> 0 when all are Hurwitz)."""
    return -max(float(np.max(np.linalg.eigvals(sys.A[i] + sys.B1[i] @ K[j]).real))
                for i in range(sys.r) for j in range(sys.r))


def _best(ss, Ks, sc, faces, iset, dist, relaxation, solver, eps, sys, K):
    """The analysis at the given alpha, or (peak bound without alpha) the golden-section
    line search over alpha in (0, 2 * decay rate) of the face ratio t."""
    if dist is None or dist.kind == "energy" or dist.alpha is not None:
        return _analysis(ss, Ks, sc, faces, iset, dist, None, relaxation, solver, eps)
    rate = _decay_rate(sys, K)
    if not rate > 0:
        return math.inf, None, None, 0.0
    f = lambda a: _analysis(ss, Ks, sc, faces, iset, dist, a, relaxation, solver, eps)  # noqa: E731
    grid = [2 * rate * q for q in (0.02, 0.08, 0.2, 0.4, 0.6, 0.8, 0.95)]
    vals = [f(a) for a in grid]
    k = int(np.argmin([v[0] for v in vals]))
    if not math.isfinite(vals[k][0]):
        return vals[k]
    lo = grid[k - 1] if k > 0 else 0.5 * grid[0]
    hi = grid[k + 1] if k + 1 < len(grid) else 0.5 * (grid[-1] + 2 * rate)
    best = vals[k]
    g = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(8):
        if fc[0] <= fd[0]:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
        for cand in (fc, fd):
            if cand[0] < best[0]:
                best = cand
    return best


def certify_region(model, K, request: RegionRequest | None = None, *, faces: Faces | None = None,
                   relaxation: AbstractRelaxation | None = None, solver: AbstractSDPSolver = Auto(),
                   eps: float = EPS, bisect: bool = True, scaling=None) -> RegionCertificate:
    """The region certificate of fixed gains K "r m n" on `model` (a plant: its sector
    region's faces and `initial_set()`; otherwise give `faces`): the analysis SDP (min the
    largest face ratio over X, mu; a peak bound without alpha line-searches alpha), checked
    by `region_check`; with `bisect`, also the largest certified scale of the initial set
    (at the request's disturbance) and the largest certified disturbance size (at the
    declared set), each by bisection. Bad input raises ValueError before any solve."""
    sys = as_system(model)
    K = check_rule_gains(sys, K)
    request = RegionRequest() if request is None else request
    relaxation = EveryPair() if relaxation is None else relaxation
    faces, iset, dist = resolve_request(model, request, faces)
    if faces.n != sys.n:
        raise ValueError(f"faces: of dimension {faces.n}, the model has n={sys.n} states")
    solver = as_solver(solver)
    sc = compute_scaling(sys, "auto" if scaling is None else scaling)
    ss, Ks = sc.apply(sys), _scaled_gains(K, sc)
    args = (ss, Ks, sc, faces)
    tail = (relaxation, solver, eps, sys, K)
    t, X, mu, alpha = _best(*args, iset, dist, *tail)
    if X is None:  # no invariant ellipsoid at all for these gains: every clause fails, saying so
        nv = len(iset.vertices) if iset.kind == "vertices" else 1
        return RegionCertificate(X=np.full((sys.n, sys.n), np.nan), mu=0.0, alpha=float(alpha), disturbance=dist,
                                 faces=faces, face_ratios=(math.inf,) * len(faces.b), decay_margin=-math.inf,
                                 decay_where="the analysis SDP, which has no point (no invariant ellipsoid for "
                                             "these gains)", set_kind=iset.kind, set_values=(math.inf,) * nv,
                                 initial_set=iset, relaxation=relaxation.name)
    cert = region_check(sys, K, X, mu, alpha, faces, iset, dist, relaxation)
    if not bisect:
        return cert
    if dist is not None and dist.kind == "peak" and dist.alpha is None:
        dist_b = dataclasses.replace(dist, alpha=alpha)  # the bisections at the line search's alpha
    else:
        dist_b = dist
    ok = lambda s, d: _best(*args, scaled_set(iset, s), d, *tail)[0] <= 1.0 - 1e-7  # noqa: E731
    s_max = _bisect(lambda s: ok(s, dist_b))
    w_max = None
    if dist is not None:
        w_max = _bisect(lambda w: ok(1.0, dist_b.with_size(w)), start=dist.size)
    return dataclasses.replace(cert, largest_scale=s_max, largest_disturbance=w_max)


def _bisect(feasible, start: float = 1.0, steps: int = BISECT_STEPS) -> float:
    """The largest s > 0 with feasible(s) (monotone: feasible for every smaller s): doubling
    or halving from `start` to a bracket, then `steps` bisections; 0.0 when even
    start * 2^-30 fails."""
    lo, hi = 0.0, None
    s = start
    if feasible(s):
        lo = s
        for _ in range(30):
            s *= 2.0
            if not feasible(s):
                hi = s
                break
            lo = s
        if hi is None:
            return lo
    else:
        hi = s
        for _ in range(30):
            s *= 0.5
            if feasible(s):
                lo = s
                break
            hi = s
        if lo == 0.0:
            return 0.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    return lo


def largest_scale(model, K, request: RegionRequest | None = None, **kw) -> float:
    """The largest s such that s x (the declared initial set) is certified (bisection)."""
    return certify_region(model, K, request, bisect=True, **kw).largest_scale


def largest_disturbance(model, K, request: RegionRequest, **kw) -> float:
    """The largest disturbance size certified from the declared initial set (bisection)."""
    if request.disturbance is None:
        raise ValueError("region.disturbance: needed (its kind) for the largest certified size")
    return certify_region(model, K, request, bisect=True, **kw).largest_disturbance


def region_check_of(problem, sys: System, K) -> RegionCertificate:
    """`region_check` on a solved `DesignProblem`'s X_region (unscaled) and mu, with the
    gains K "r m n" the laws use."""
    faces, iset, dist = problem.region_data
    X = problem.scaling.unscale_x(np.asarray(problem.X_region.value, dtype=float))
    mu = problem.mu_region
    mu = 0.0 if mu is None else float(mu.value) if isinstance(mu, cp.Variable) else float(mu)
    relax = problem.relaxation
    return region_check(sys, K, X, mu, problem.alpha_region, faces, iset, dist, relax)
