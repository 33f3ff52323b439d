"""The learning curve of a gradient refinement (`tsfm_jax.refinement.refine`)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np


def learning_curve(result, *, title: str = "", logy: bool | None = None):
    """Training objective per step (rejected steps, NaN in the history, as red x on the
    axis), the best-so-far curve, and, if `result` is a RefineResult, the held-out cost
    before and after as horizontal lines (the number that says whether refinement helped
    on cases it never saw). result: a RefineResult or a 1-D history. logy: log scale
    (default: when the finite values are positive and span more than a factor 20).
    Returns the Figure."""
    hist = np.asarray(getattr(result, "history", result), dtype=float).ravel()
    if hist.size == 0:
        raise ValueError("result: empty history")
    steps = np.arange(hist.size)
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    ax.plot(steps, hist, marker=".", color="C0", lw=1.2, label="training objective")
    finite = np.where(np.isfinite(hist), hist, np.inf)
    best = np.minimum.accumulate(finite)
    ax.plot(steps, np.where(np.isfinite(best), best, np.nan), color="C0", lw=0.8, ls="--", label="best so far")
    rej = ~np.isfinite(hist)
    if rej.any():
        y0 = np.nanmin(hist) if np.isfinite(hist).any() else 0.0
        ax.plot(steps[rej], np.full(rej.sum(), y0), "x", color="r", ls="none", label="rejected step")
    held = getattr(result, "heldout", None)
    held = held.to_dict() if hasattr(held, "to_dict") else held  # a refine.Comparison, or its dict
    if isinstance(held, dict):
        for key, ls in (("before", ":"), ("after", "-.")):
            v = held.get(key, {}).get("cost") if isinstance(held.get(key), dict) else None
            if v is not None and np.isfinite(v):
                ax.axhline(float(v), color="C3", lw=1.0, ls=ls, label=f"held-out cost {key} ({float(v):.3g})")
    fin = hist[np.isfinite(hist)]
    if logy is None:
        logy = bool(fin.size and fin.min() > 0 and fin.max() / fin.min() > 20)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("objective (cost terms normalized\nby the LMI design's, + penalties)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best", framealpha=0.85)
    ax.set_title(title or "refinement: learning curve", fontsize=10)
    return fig
