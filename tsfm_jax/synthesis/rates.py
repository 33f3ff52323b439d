"""How fast the memberships can vary: the rate bounds phi_k of a membership-dependent
Lyapunov function (docs/METHOD.md section 14), derived from the plant, not typed in.

Along the closed loop of the design model with w = 0 (the free responses an H2 bound
speaks of), x' = A_cl(h(x)) x with A_cl(h) = sum_ij h_i h_j (A_i + B1_i K_j) (PDC law),
and the memberships h(x, theta) of the plant's sector model (theta: the uncertain
parameters, constant in time), so

    dh_k/dt = grad_x h_k(x, theta) . A_cl(h(x, theta)) x.

`membership_rates` bounds |dh_k/dt| over S x box, S = {x : x' X^-1 x <= 1} the certified
invariant ellipsoid of the region of validity (synthesis/region.py: trajectories that start
in S with w = 0 stay in S, and S lies inside the sector region, where h is the plant's),
box the parameter box. The bound is **sampled**, as the premise bounds are (fuzzy/sector.py):
the largest |dh_k/dt| over a deterministic sample of S x box (points on the boundary sphere
and inside, parameter corners and centre), refined by a shrinking local search around the
largest values, then widened by the relative margin RATE_MARGIN. It is recorded as sampled
(`MembershipDependent.rate_source`), not as proved.

`rate_vertices(phi)` gives the vertices of D = {d : sum_k d_k = 0, |d_k| <= phi_k}, the set
dh/dt lies in (sum_k h_k = 1 makes sum_k dh_k/dt = 0); an LMI affine in d holds on D iff it
holds at these vertices.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..core.lyapunov import MembershipDependent
from ._system import as_system, check_rule_gains

#: relative outward margin of a sampled rate bound
RATE_MARGIN = 1e-2
#: points on the boundary of the ellipsoid, points inside, parameter samples (beside the box corners)
N_SURFACE, N_INSIDE, N_PARAMS = 2048, 1024, 8
#: local search: rounds (step halves each round), candidates kept per membership, trials per candidate
N_ROUNDS, N_KEEP, N_TRIALS = 12, 4, 64
#: the most vertices of D the analysis imposes one LMI per condition for (beyond: refused)
MAX_VERTICES = 64


def rate_vertices(phi) -> np.ndarray:
    """The vertices "v r" of D = {d in R^r : sum_k d_k = 0, -phi_k <= d_k <= phi_k}.

    A vertex has r - 1 coordinates at a bound (+-phi_k) and the last one free, fixed by
    sum d = 0 and kept when it lies within its own bound. phi = 0 (or r = 1): the single
    vertex 0. Duplicates (a free coordinate that lands on its bound) are dropped."""
    phi = np.asarray(phi, dtype=float).reshape(-1)
    r = phi.size
    if r == 1 or not np.any(phi > 0):
        return np.zeros((1, r))
    out = []
    tol = 1e-12 * max(float(phi.max()), 1.0)
    for f in range(r):
        others = [k for k in range(r) if k != f]
        for signs in itertools.product((-1.0, 1.0), repeat=r - 1):
            d = np.zeros(r)
            d[others] = np.asarray(signs) * phi[others]
            d[f] = -d.sum()
            if abs(d[f]) <= phi[f] + tol:
                d[f] = float(np.clip(d[f], -phi[f], phi[f]))
                if not any(np.allclose(d, e, rtol=0, atol=tol) for e in out):
                    out.append(d)
    return np.asarray(out)


def check_vertices(phi, arg: str = "lyapunov") -> np.ndarray:
    """rate_vertices(phi), refused (ValueError naming `arg`) beyond MAX_VERTICES."""
    V = rate_vertices(phi)
    if len(V) > MAX_VERTICES:
        raise ValueError(f"{arg}: MembershipDependent() with {len(phi)} memberships gives {len(V)} vertices of the "
                         f"rate set (at most {MAX_VERTICES} are imposed)")
    return V


def _sector_model(model, arg: str = "lyapunov"):
    """The plant's SectorModel, or ValueError naming `arg` (a bare T-S model carries no
    memberships to differentiate)."""
    fn = getattr(model, "sector_model", None)
    if not callable(fn):
        raise ValueError(f"{arg}: MembershipDependent() derives the membership rates from a plant's sector "
                         f"model; {type(model).__name__} has none (give rate_bounds=(...), one per membership)")
    try:
        sm = fn()
    except (NotImplementedError, TypeError) as e:
        raise ValueError(f"{arg}: {type(model).__name__} declares no sector model to derive the membership rates "
                         f"from: {e}") from None
    if not sm.spec.region:
        raise ValueError(f"{arg}: MembershipDependent() needs premises that read the state; those of "
                         f"{type(model).__name__} are constant parameters (use ParameterDependent())")
    return sm


def check_derivable(model, lyapunov, region, arg: str = "lyapunov") -> None:
    """ValueError (before any solve) when `lyapunov` is MembershipDependent() without
    rate bounds and they cannot be derived: no plant sector model with state premises, or
    no region of validity to derive them on."""
    if not isinstance(lyapunov, MembershipDependent) or lyapunov.rate_bounds is not None:
        return
    _sector_model(model, arg)
    if region is None:
        raise ValueError(f"{arg}: MembershipDependent() derives the membership rates on the region of validity: "
                         f"pass region=RegionRequest(initial_set, disturbance) (or rate_bounds=(...))")


def _ball_points(n: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-ball points "N n": N_SURFACE on the sphere (with +-e_i), N_INSIDE inside."""
    s = rng.standard_normal((N_SURFACE, n))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    e = np.vstack([np.eye(n), -np.eye(n)])
    inside = rng.standard_normal((N_INSIDE, n))
    inside /= np.linalg.norm(inside, axis=1, keepdims=True)
    inside *= rng.uniform(0.0, 1.0, size=(N_INSIDE, 1)) ** (1.0 / n)
    return np.vstack([e, s, inside])


def _param_points(boxes: dict, rng: np.random.Generator) -> np.ndarray:
    """Unit-cube points "M np" of the parameter box: its corners, centre and N_PARAMS random."""
    d = len(boxes)
    if d == 0:
        return np.zeros((1, 0))
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=d))) if d <= 6 else np.zeros((0, d))
    return np.vstack([corners, np.full((1, d), 0.5), rng.uniform(size=(N_PARAMS, d))])


def membership_rates(model, K, X, *, seed: int = 0) -> MembershipDependent:
    """`MembershipDependent(rate_bounds=phi, rate_source=...)` with phi_k >= max |dh_k/dt|
    over the ellipsoid {x' X^-1 x <= 1} x the parameter box (sampled; module docstring).

    model: a plant with a sector model whose premises read the state; K "r m n": the PDC
    gains; X "n n": the ellipsoid (a RegionCertificate's X). Raises ValueError for a model
    without state premises or a non-positive-definite X."""
    import jax
    import jax.numpy as jnp

    sm = _sector_model(model, "lyapunov")
    sys = as_system(model)
    K = check_rule_gains(sys, K)
    X = 0.5 * (np.asarray(X, float) + np.asarray(X, float).T)
    if X.shape != (sys.n, sys.n) or not np.all(np.isfinite(X)):
        raise ValueError(f"X: expected a finite {sys.n} x {sys.n} ellipsoid matrix")
    try:
        L = np.linalg.cholesky(X)
    except np.linalg.LinAlgError:
        raise ValueError("X: the ellipsoid matrix is not positive definite") from None
    boxes = dict(sm.spec.parameters)
    names = sorted(boxes)
    lo = np.array([boxes[k][0] for k in names], dtype=float)
    hi = np.array([boxes[k][1] for k in names], dtype=float)
    Acl = jnp.asarray(sys.A[:, None] + np.einsum("iab,jbc->ijac", sys.B1, K))  # "r r n n"
    Lj = jnp.asarray(L)

    def rate(y, u):
        x = Lj @ y
        th = {k: lo[i] + u[i] * (hi[i] - lo[i]) for i, k in enumerate(names)}
        h = lambda x_: sm.memberships(x_, th)  # noqa: E731
        hv = h(x)
        f = jnp.einsum("i,j,ijab,b->a", hv, hv, Acl, x)
        return jax.jvp(h, (x,), (f,))[1]  # dh/dt "r"

    batch = jax.jit(jax.vmap(rate))
    rng = np.random.default_rng(seed)
    Y, U = _ball_points(sys.n, rng), _param_points(boxes, rng)
    Yg = np.repeat(Y, len(U), axis=0)
    Ug = np.tile(U, (len(Y), 1))
    vals = np.abs(np.asarray(batch(jnp.asarray(Yg), jnp.asarray(Ug))))
    best = vals.max(axis=0)
    n_eval = len(Yg)
    for k in range(sys.r):  # local search around the largest |dh_k/dt|
        top = np.argsort(vals[:, k])[-N_KEEP:]
        for idx in top:
            y, u, v = Yg[idx].copy(), Ug[idx].copy(), vals[idx, k]
            step = 0.25
            for _ in range(N_ROUNDS):
                ty = y + step * rng.standard_normal((N_TRIALS, sys.n))
                nrm = np.maximum(np.linalg.norm(ty, axis=1, keepdims=True), 1.0)
                ty /= nrm  # back into the ball
                tu = np.clip(u + step * rng.standard_normal((N_TRIALS, len(names))), 0.0, 1.0)
                tv = np.abs(np.asarray(batch(jnp.asarray(ty), jnp.asarray(tu))))[:, k]
                n_eval += N_TRIALS
                j = int(np.argmax(tv))
                if tv[j] > v:
                    y, u, v = ty[j], tu[j], tv[j]
                else:
                    step *= 0.5
            best[k] = max(best[k], v)
    if not np.all(np.isfinite(best)):
        raise ValueError("lyapunov: a membership rate is not finite on the region of validity")
    phi = best * (1.0 + RATE_MARGIN)
    src = (f"sampled: max of |grad h_k . A_cl(h) x| over {n_eval} points of the invariant ellipsoid x' X^-1 x <= 1 "
           f"of the region certificate x the parameter box, local search, times 1 + {RATE_MARGIN:g}")
    return MembershipDependent(rate_bounds=tuple(float(v) for v in phi), rate_source=src)
