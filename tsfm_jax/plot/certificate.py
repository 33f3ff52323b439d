"""The certificate at a glance: certified gamma beside the true squared H2 norms it
bounds, per channel; the closed-loop eigenvalues of every rule against lambda (Lemma 3)."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np


def _system(model):
    from ..synthesis import as_system

    if hasattr(model, "ts_model") and callable(model.ts_model) and not hasattr(model, "all_channels"):
        model = model.ts_model()
    return as_system(model)


def _channel_rows(design) -> list[tuple[str, float, float, float, float | None]]:
    """(name, gamma, worst pair, worst blend, bound) per channel, from the typed
    `design.certificate`."""
    cert = getattr(design, "certificate", None)
    chans = getattr(cert, "channels", None)
    if not isinstance(chans, dict):
        return []
    return [(c, float(ch.gamma), np.nan if ch.worst_pair is None else float(ch.worst_pair),
             float(ch.worst_blend), None if ch.bound is None else float(ch.bound)) for c, ch in chans.items()]


def certificate(design, *, title: str = ""):
    """Per channel: the certified bound gamma (the LMI's number), the true worst squared H2
    norm over every frozen rule pair (i, j), and over blended memberships on a grid (both
    Lyapunov solves on the returned gains, from `design.certificate`), log scale; a bounded
    channel's bound from the specification as a black tick. A bar above gamma would mean a
    wrong certificate: the title says whether the design is verified. Returns the Figure."""
    rows = _channel_rows(design)
    if not rows:
        raise ValueError("design: it holds no H2 certificate (design.certificate.channels)")
    chans = [r[0] for r in rows]
    g, pair, blend = (np.array([r[k] for r in rows]) for k in (1, 2, 3))
    fig, ax = plt.subplots(figsize=(1.9 * len(chans) + 3.2, 3.6), layout="constrained")
    xs = np.arange(len(chans))
    w = 0.26
    bars = [ax.bar(xs - w, g, w, color="C0", label="gamma (certified bound)"),
            ax.bar(xs, pair, w, color="C1", label="true worst, rule pairs (i, j)"),
            ax.bar(xs + w, blend, w, color="C2", label="true worst, blended grid")]
    for b, vals in zip(bars, (g, pair, blend), strict=True):
        ax.bar_label(b, labels=["n/a" if not np.isfinite(v) else f"{v:.4g}" for v in vals], fontsize=7, padding=1)
    bounded = [(x, r[4]) for x, r in zip(xs, rows, strict=True) if r[4] is not None]
    for k, (x, bnd) in enumerate(bounded):
        ax.plot([x - 1.5 * w, x + 1.5 * w], [bnd, bnd], color="k", lw=1.2,
                label="bound in the specification" if k == 0 else None)
    ax.set_xticks(xs, [f"channel {c}" for c in chans])
    ax.set_yscale("log")
    ax.set_ylabel("squared H2 norm")
    allv = np.concatenate([g, pair, blend, [b for _, b in bounded]])
    allv = allv[np.isfinite(allv) & (allv > 0)]
    ax.set_ylim(bottom=allv.min() / 4, top=allv.max() * 6)
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(fontsize=7, loc="upper left", ncols=1, framealpha=0.85)
    state = "verified" if design.verified else "NOT verified"
    ax.set_title((title + ": " if title else "") + f"lambda = {design.lam:g}, {state}", fontsize=10)
    return fig


def _rule_eigs(sys, K) -> list[np.ndarray]:
    return [np.linalg.eigvals(sys.A[j] + sys.B1[j] @ K[j]) for j in range(sys.r)]


def eigenvalues(design, model, *, title: str = "", xlim: float | None = None):
    """Eigenvalues of every rule's own loop A_j + B1_j K_j in the complex plane, with
    lambda marked: Lemma 3 puts lambda in each spectrum with multiplicity m. xlim: the
    left end of the real axis shown (default: the whole spectrum; the number of eigenvalues
    left of it is printed, and the right end always shows every unstable one). design: any
    object with K "r m n" and lam. Returns the Figure."""
    sys = _system(model)
    K = np.asarray(design.K)
    if K.shape != (sys.r, sys.m, sys.n):
        raise ValueError(f"design: K has shape {K.shape}, the model needs {(sys.r, sys.m, sys.n)}")
    fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    marks = "o^sv<>Dp*h"
    eigs = _rule_eigs(sys, K)
    for j, ev in enumerate(eigs):
        ax.plot(ev.real, ev.imag, marks[j % len(marks)], mfc="none", ms=6, ls="none", label=f"rule {j + 1}")
    ax.axvline(design.lam, color="k", lw=0.9, ls="--", label=f"lambda = {design.lam:g}")
    ax.axvline(0.0, color="r", lw=0.8, ls=":", label="stability boundary")
    if xlim is not None:
        # never hide an unstable eigenvalue: the right end covers the largest real part
        top = max(float(np.max(ev.real)) for ev in eigs)
        ax.set_xlim(left=xlim, right=max(1.0, 0.05 * abs(xlim), 1.1 * top + 1.0))
    hidden = 0 if xlim is None else sum(int(np.sum(ev.real < xlim)) for ev in eigs)
    ax.set_xlabel("real part [1/s]" + (f"  ({hidden} eigenvalue(s) left of {xlim:g} not shown)" if hidden else ""))
    ax.set_ylabel("imaginary part [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best", ncols=2 if sys.r > 4 else 1, framealpha=0.85)
    ax.set_title(title or "closed-loop eigenvalues of each rule (A_j + B1_j K_j)", fontsize=10)
    return fig


def eigenvalues_vs_lambda(designs: Sequence, model, *, title: str = "", clip: float | None = None):
    """Real parts of every rule's closed-loop eigenvalues for each design of a lambda sweep,
    against the design's lambda; the diagonal real part = lambda is where Lemma 3 puts one
    eigenvalue per input. clip: hide real parts below this value. Returns the Figure."""
    from ..synthesis import Design

    sys = _system(model)
    good = [d for d in designs if isinstance(d, Design)]
    if not good:
        raise ValueError("designs: no design with gains (all failed?)")
    fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    lams = np.array([d.lam for d in good])
    for k, d in enumerate(good):
        re = np.concatenate([ev.real for ev in _rule_eigs(sys, np.asarray(d.K))])
        if clip is not None:
            re = re[re >= clip]
        ax.plot(np.full(re.shape, d.lam), re, "o", mfc="none", color="C0", ms=4, alpha=0.6,
                label="eigenvalues, all rules" if k == 0 else None)
    lo, hi = lams.min(), lams.max()
    pad = 0.05 * (hi - lo or 1.0)
    ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k--", lw=0.9, label="real part = lambda (Lemma 3)")
    ax.axhline(0.0, color="r", lw=0.8, ls=":", label="stability boundary")
    ax.set_xlabel("lambda of the design [1/s]")
    ax.set_ylabel("real part of eigenvalue [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best", framealpha=0.85)
    ax.set_title(title or "closed-loop eigenvalues against lambda", fontsize=10)
    return fig
