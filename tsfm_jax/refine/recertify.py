"""After refinement: recompute S_j, re-certify the fixed refined gains, and package the
result as a `Design` (docs/METHOD.md section 5: the H2 bound must be re-checked with an
analysis LMI once the free entries have moved).

The new gamma comes from `design.certify.certify_gains` (analysis LMI of eqs. (29)-(31),
common X per channel, all ordered pairs (i, j)) with K fixed. `verified` is that
function's verdict (LMI margins, true pair and blended H2 <= gamma, pair stability,
Lemma 3 per rule) AND every bounded channel of the design's spec still within its bound;
never assumed.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..design._result import Design
from ..design._system import as_system
from ..design.certify import certify_gains
from ..design.sliding import sliding_exact, sliding_lmi


def design_bounds(design) -> dict:
    """The bounded channels {name: bound} of the design's specification (may be empty)."""
    b = (design.spec or {}).get("bounds") or {}
    return {str(k): float(v) for k, v in dict(b).items()}


def certify_fixed(model, design_like_K, channels, lam: float, *, solver: str = "clarabel") -> dict:
    """certify_gains on fixed gains K "r m n": {gamma, verified, checks, seconds}."""
    t0 = time.perf_counter()
    gamma, verified, checks, X = certify_gains(model, np.asarray(design_like_K, float), tuple(channels),
                                               lam=lam, solver=solver, return_x=True)
    return {"gamma": gamma, "verified": bool(verified), "checks": checks, "X": X,
            "seconds": time.perf_counter() - t0}


def refined_design(model, design: Design, K, G, Y, H, L, F, *, solver: str = "clarabel",
                   extra_spec: dict | None = None) -> Design:
    """A `Design` for the refined gains: S_j from the exact left eigenspaces (section 6),
    gamma / verified / checks from the analysis LMI with K fixed, bounds re-checked."""
    t0 = time.perf_counter()
    sys = as_system(model)
    K = np.asarray(K, float)
    S, res = sliding_exact(sys.A, sys.B1, K, design.lam)
    S_lmi, res_lmi, _ = sliding_lmi(sys.A, sys.B1, K, design.lam, solver=solver)
    cert = certify_fixed(model, K, tuple(design.gamma), design.lam, solver=solver)
    bounds = design_bounds(design)
    within = {c: bool(cert["gamma"][c] <= b) for c, b in bounds.items() if c in cert["gamma"]}
    checks = dict(cert["checks"])
    checks["surface_residual"] = [float(x) for x in res]
    checks["surface_residual_lmi"] = None if res_lmi is None else [float(x) for x in res_lmi]
    checks["cond_G"] = [float(np.linalg.cond(g)) for g in np.asarray(G)]
    checks["bounds"] = {"bounds": bounds, "within": within, "ok": all(within.values())}
    checks["certificate_ok"] = cert["verified"]
    # verified: the certificate holds AND the specification's bounded channels still hold
    verified = bool(cert["verified"] and checks["bounds"]["ok"])
    checks["verified"] = verified
    spec = dict(design.spec or {})
    spec.update({"gamma_source": "analysis LMI with K fixed (eqs. (29)-(31), common X per channel; "
                 "design.certify.certify_gains)", "refined": True, **(extra_spec or {})})
    t1 = time.perf_counter()
    return dataclasses.replace(
        design, K=K, S=S, S_lmi=S_lmi, gamma=cert["gamma"], X=cert["X"], G=np.asarray(G, float),
        Y=np.asarray(Y, float), H=np.asarray(H, float), L=np.asarray(L, float),
        F=np.asarray(F, float), verified=verified, checks=checks, solver=solver,
        status="refined", seconds={"certify": cert["seconds"], "total": t1 - t0}, spec=spec)
