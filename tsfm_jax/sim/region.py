"""The simulated cross-check of a region certificate (synthesis/region.py): cases drawn from
the certified initial set, simulated on the NONLINEAR plant with the PDC law of the
certified gains, must never leave the sector region; and per case, whether an initial
state lies inside the certified set (for `simulate` / `sweep` reports)."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from ..control import make_law
from ..core.initial_set import InitialSet
from .closed_loop import simulate
from .config import make_config


def inside_certified(cert, x0) -> np.ndarray:
    """Per row of x0 "k n": True when the initial state lies in the certified initial set
    (the invariant ellipsoid's: x0' X^-1 x0 + mu W^2 <= 1 for an energy bound, x0' X^-1 x0
    <= 1 otherwise), so its trajectory is certified to stay in the region."""
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    X = np.asarray(cert.X, dtype=float)
    v = np.einsum("kn,nk->k", x0, np.linalg.solve(X, x0.T))
    d = cert.disturbance
    extra = cert.mu * d.size**2 if (d is not None and d.kind == "energy") else 0.0
    return v + extra <= 1.0 + cert.rtol


def draw_initial(iset: InitialSet, n: int, seed: int = 0) -> np.ndarray:
    """n initial states of `iset`: its vertices first, then points drawn uniformly (a box:
    uniform in the box; otherwise `InitialSet.sample`)."""
    rng = np.random.default_rng(int(seed))
    if iset.box_lo is not None:
        lo, hi = np.asarray(iset.box_lo), np.asarray(iset.box_hi)
        V = iset.vertices[: min(n, len(iset.vertices))]
        rest = rng.uniform(lo, hi, size=(max(n - len(V), 0), lo.size))
        return np.vstack([V, rest])
    return iset.sample(rng, n)


@dataclasses.dataclass(frozen=True)
class CrossCheck:
    """n cases simulated: how many left the region (`left`: status flag or a saved state
    outside), and the largest |x_i| / bound over the region's states and saved times
    (`worst_ratio` <= 1: inside)."""

    n: int
    left: int
    worst_ratio: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def crosscheck(plants, design, cert, iset: InitialSet, n: int, *, seed: int = 0, t1: float = 5.0,
               n_save: int = 401) -> CrossCheck:
    """Simulate n cases of `plants` (a plant, or a batch of n load cases, with its
    disturbance at the size to check) from `draw_initial(iset, n, seed)` with the PDC law
    of `design` (the law the region certificate is for) and count those that leave the
    sector region (cert.faces)."""
    x0 = draw_initial(iset, n, seed)
    law = make_law("pdc", design)
    res = simulate(plants, law, make_config(float(t1), n_save=int(n_save)), x0=jnp.asarray(x0))
    xs = np.asarray(res.x)  # (n, T, states)
    faces = cert.faces
    lhs = np.einsum("btn,ln->btl", xs, faces.a) / faces.b[None, None, :]
    worst = np.max(lhs, axis=(1, 2))
    left = np.asarray(res.left_region) | (worst > 1.0) | ~np.all(np.isfinite(xs), axis=(1, 2))
    return CrossCheck(n=int(n), left=int(np.sum(left)), worst_ratio=float(np.max(worst)))
