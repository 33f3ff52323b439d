"""The peak input bound when the form (c) design of it has no point (issue 26): the design
without the input bound, then the fixed-gain analysis of its gains (form (b), one X_input
for every pair: certify._input_bound_analysis, docs/METHOD.md section 12) from the same
initial set. Its certified mu is a valid bound for the PDC law of those gains; when it is
within u_max the design is returned with that input-bound certificate, else the error says
the smallest bound this route certifies.

Why the detour: in form (c) the input bound's X_input meets the H2 channels through the
shared slack G_j (its rows need beta (G_j + G_j') - beta^2 X_input >= 0 and its decay block
X_input below a multiple of G_j), so an initial set much larger than the H2 problem's scale
of G_j has no point at all. With the gains fixed, X_input is free of G_j. Measured on the
flexible-joint arm of tests/_flexible_arm.py: form (c) certifies |u| <= 194 N m when asked
for 200 and nothing below ~120 N m; the fixed-gain analysis of the H2 design certifies
13.9 N m from the same box, against a simulated peak of 11.9 N m over 1024 cases.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._errors import DesignError
from .certify import _input_bound_analysis, input_bound_check
from .scaling import compute_scaling


def fixed_gain_input_bound(sys, K, u_max, initial_set, solver, eps: float):
    """`InputBoundCertificate` of the gains K "r m n" on `sys` from `initial_set` (its mu
    is the certified bound; u_max only the limit it is compared with)."""
    sc = compute_scaling(sys, "auto")
    Ks = np.asarray(K, float) * sc.t[None, None, :] / sc.tu[None, :, None]
    X, _ = _input_bound_analysis(sc.apply(sys), sc, Ks, u_max, initial_set, solver, eps)
    return input_bound_check(sys, K, X, u_max, initial_set)


def design_input_bound_fallback(design_fn, model, sys, spec, lam, solver, error: DesignError):
    """The design of `spec` without its input bound, certified for the input bound by the
    fixed-gain analysis; DesignError (the form (c) `error`, with the smallest bound this
    route certifies) when mu exceeds u_max or the design without the bound fails."""
    plain = dataclasses.replace(spec, input_bound=None, initial_set=None)
    try:
        d = design_fn(model, lam, plain, solver=solver)
        ib = fixed_gain_input_bound(sys, d.K, spec.input_bound, spec.initial_set, solver,
                                    1e-5 if spec.eps is None else spec.eps)
    except DesignError:
        raise error from None
    mu = "(" + ", ".join(f"{v:.4g}" for v in ib.mu) + ")"
    if ib.reasons:
        raise DesignError(f"{error}; the design without the input bound certifies |u| <= {mu} from this initial "
                          f"set (its gains fixed, form (b) analysis): ask for that or more",
                          status=error.status, spec=error.spec) from None
    note = (f"input bound certified by the fixed-gain analysis (form (b)) of the design without it; the form (c) "
            f"design of it had no point: {str(error)[:300]}")
    rec = dataclasses.replace(d.spec, input_bound=spec.input_bound, initial_set=spec.initial_set,
                              extra={**d.spec.extra, "input_bound_by": note})
    return d.replace(spec=rec, certificate=dataclasses.replace(d.certificate, input_bound=ib))
