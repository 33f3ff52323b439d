"""After refinement: recompute S_j, re-certify the fixed refined gains, and package the
result as a `Design` (docs/METHOD.md section 5: the H2 bound must be re-checked with an
analysis LMI once the free entries have moved).

The certificate comes from `design.certify_gains` (analysis LMI of eqs. (29)-(31), common
X per channel, all ordered pairs (i, j)) with K fixed, Lemma 3 per rule as a clause and the
design's bounded channels as bound clauses: the one certify path of the design layer, so
`verified` is derived exactly as for `design()`. A start design with a region of validity
(spec.region) has it re-derived for the refined gains (fixed-gain analysis), a clause too
(a certified refinement's carried region replaces it when it does not verify).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..core.lyapunov import Common
from ..core.relaxation import EveryPair
from ..synthesis import (
    AbstractSDPSolver,
    Auto,
    Certificate,
    Design,
    DesignError,
    Gains,
    SurfaceCheck,
    as_solver,
    as_system,
    certify_gains,
    pair_abscissa,
    sliding_lmi,
    surfaces_from_gains,
)


def design_bounds(design: Design) -> dict:
    """The bounded channels {name: bound} of the design's specification (may be empty)."""
    return dict(design.spec.bounds)


def certify_fixed(model, K, design: Design, *, solver: AbstractSDPSolver = Auto(), relaxation=None,
                  lyapunov=None):
    """The `Certificate` of fixed gains K "r m n" for `design`'s channels, bounds and lam, its
    peak channels by their energy-to-peak gain and its peak input bound re-derived for K
    (solver: an `AbstractSDPSolver`, default `Auto()`); relaxation, lyapunov: the certificate
    class (None: every ordered pair, common X)."""
    solver = as_solver(solver)
    spec = design.spec
    ib = spec.input_bound
    cls = {k: v for k, v in (("relaxation", relaxation), ("lyapunov", lyapunov)) if v is not None}
    return certify_gains(model, np.asarray(K, float), tuple(design.gamma) or spec.channels,
                         lam=design.lam, bounds=design_bounds(design), solver=solver,
                         peak=tuple(spec.peak or ()), input_bound=ib,
                         initial_set=spec.initial_set if ib is not None else None, **cls)


def refined_design(model, design: Design, K, G, Y, H, L, F, *, solver: AbstractSDPSolver = Auto(),
                   extra_spec: dict | None = None, relaxation=None, lyapunov=None) -> Design:
    """A `Design` for the refined gains: S_j from the exact left eigenspaces (section 6),
    the certificate of the analysis LMI with K fixed (bounds and Lemma 3 as clauses). When
    that LMI has no point (infeasible for these gains), the design is returned unverified,
    its certificate naming the solver's answer."""
    t0 = time.perf_counter()
    solver = as_solver(solver)
    sys = as_system(model)
    K = np.asarray(K, float)
    S, res = surfaces_from_gains(sys.A, sys.B1, K, design.lam)
    try:
        S_lmi, res_lmi, st_lmi = sliding_lmi(sys.A, sys.B1, K, design.lam, solver=solver)
    except DesignError as e:
        S_lmi, res_lmi, st_lmi = None, None, (f"no surface: {e}",)
    try:
        cert = certify_fixed(model, K, design, solver=solver, relaxation=relaxation, lyapunov=lyapunov)
    except DesignError as e:  # no point: the refined gains are returned, not certified
        cert = dataclasses.replace(
            Certificate.uncertified(f"re-certification of the refined gains found no point: {e}"),
            abscissa=float(pair_abscissa(sys, K).max()))
    if design.spec.region is not None:  # the region of validity, re-derived for the refined gains (issue 26)
        cert = dataclasses.replace(cert, region=_region_for(model, K, design, solver))
    cert = dataclasses.replace(
        cert, surfaces=SurfaceCheck(tuple(float(x) for x in res), (),
                                    None if res_lmi is None else tuple(float(x) for x in res_lmi), tuple(st_lmi)),
        cond_G=tuple(float(np.linalg.cond(g)) for g in np.asarray(G)))
    relaxation, lyapunov = relaxation or EveryPair(), lyapunov or Common()
    where = ("common X per channel" if (relaxation, lyapunov) == (EveryPair(), Common())
             else f"certificate class {relaxation}, {lyapunov}")
    extra = {**design.spec.extra, "gamma_source": f"analysis LMI with K fixed (eqs. (29)-(31), {where}; "
             "design.certify_gains)", "refined": True, **(extra_spec or {})}
    spec = dataclasses.replace(design.spec, form="analysis", relaxation=relaxation, lyapunov=lyapunov, extra=extra)
    gains = Gains(lam=design.lam, K=K, S=S, S_lmi=S_lmi, G=np.asarray(G, float), Y=np.asarray(Y, float),
                  M=design.M, N=design.N, H=np.asarray(H, float), L=np.asarray(L, float), F=np.asarray(F, float))
    return Design(spec=spec, gains=gains, certificate=cert,
                  seconds={"certify": time.perf_counter() - t0, "total": time.perf_counter() - t0})


def _region_for(model, K, design: Design, solver):
    """The region certificate of the fixed refined gains for the start design's request
    (synthesis/region.certify_region: its own X, checked with NumPy); a clause of the refined
    design's certificate. A certified refinement also carries the region through its steps
    (region_barrier.py) and keeps its carried one when this re-derivation does not verify
    (api._region_after); an uncapped one has only this check, so a refined design that
    leaves the region is returned unverified, naming the face or vertex."""
    from ..synthesis.region import certify_region

    return certify_region(model, K, design.spec.region, solver=solver, bisect=False)
