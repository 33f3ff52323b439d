"""Time histories: one run or several side by side (`trajectory`), a batch as median, band
and worst case (`batch`), and the generic panel figure behind both (`time_panels`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from ..core.result import SimResult
from ._style import LIMIT_STYLE, as_np, signal_info, style

_KINDS = ("x", "z", "u", "sigma")


def _legend(ax) -> None:
    """Inside the axes for a few entries; outside on the right for many (they would cover
    the curves)."""
    handles, labels = ax.get_legend_handles_labels()
    if not (len(labels) > 1 or (labels and labels[0])):
        return
    if len(labels) > 4:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, framealpha=0.9)
    else:
        ax.legend(fontsize=7, loc="best", framealpha=0.8)


def time_panels(panels: Sequence[tuple[str, Mapping[str, tuple]]], *, title: str = "",
                hlines: Sequence[float] = (), limits: Sequence[float | None] | None = None,
                xlabel: str = "t [s]", width: float = 7.5, height: float = 2.4):
    """One figure, one row per panel; a panel is (ylabel, {label: (t "T", y "T")}).

    hlines: +-h reference lines on every panel; limits: one |limit| (or None) per panel,
    drawn as dotted red lines at +-limit labelled "limit". Returns the Figure (axes share t).
    """
    if not panels:
        raise ValueError("panels: need at least one panel")
    if limits is not None and len(limits) != len(panels):
        raise ValueError(f"limits: need one entry per panel ({len(panels)}), got {len(limits)}")
    fig, axes = plt.subplots(len(panels), 1, figsize=(width, height * len(panels) + 0.4), sharex=True,
                             squeeze=False, layout="constrained")
    for k, (ax, (ylabel, curves)) in enumerate(zip(axes[:, 0], panels, strict=True)):
        for label, (t, y) in curves.items():
            ax.plot(as_np(t), as_np(y), label=label, **style(label))
        lims = [h for h in hlines] + ([limits[k]] if limits is not None and limits[k] is not None else [])
        for i, h in enumerate(lims):
            ax.axhline(h, label="limit" if i == 0 else None, **LIMIT_STYLE)
            ax.axhline(-h, **LIMIT_STYLE)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.grid(alpha=0.3)
    # the same runs on every panel: one legend, on the top panel
    label_sets = [tuple(a.get_legend_handles_labels()[1]) for a in axes[:, 0]]
    for k, ax in enumerate(axes[:, 0]):
        if k == 0 or label_sets[k] != label_sets[0]:
            _legend(ax)
    if title:
        axes[0, 0].set_title(title, fontsize=10)
    axes[-1, 0].set_xlabel(xlabel)
    return fig


def _signals(res: SimResult, plant, x, z, u, sigma) -> list[tuple[str, int]]:
    n, q, m = (np.shape(res.x)[-1], np.shape(res.z)[-1], np.shape(res.u)[-1])
    if x is None and z is None:
        x = range(min(n, 4))
    out = []
    for kind, sel, size in (("x", x, n), ("z", z, q)):
        for i in ([] if sel is None else list(sel)):
            if not 0 <= int(i) < size:
                raise ValueError(f"{kind}: index {i} out of range (the result has {size} {kind} entries)")
            out.append((kind, int(i)))
    if u:
        out += [("u", i) for i in range(m)]
    if sigma and np.any(np.asarray(res.sigma) != 0):
        out += [("sigma", i) for i in range(m)]
    return out


def _label(plant, kind: str, i: int, size: int) -> tuple[str, float | None]:
    if kind == "sigma":
        return (f"sigma_{i + 1}" if size > 1 else "sigma"), None
    return signal_info(plant, kind, size)[i]


def _series(res: SimResult, kind: str, i: int) -> np.ndarray:
    return as_np(getattr(res, kind))[..., i]


def trajectory(res: SimResult | Mapping[str, SimResult], plant=None, *, x: Sequence[int] | None = None,
               z: Sequence[int] | None = None, u: bool = True, sigma: bool = True, desired: bool = True,
               limits: bool = True, title: str = ""):
    """Time histories of one simulated case, or of several (a dict {label: SimResult}).

    x, z: indices of the states / outputs to draw (default: the first four states);
    u, sigma: add every input and sliding variable (sigma only where nonzero, i.e. not for
    PDC); desired: the desired state x_d beside each state when tracking; limits: the
    plant's constraint limits (half-car: stroke and force limits, every ratio output's
    +-1) as dotted red lines. Axis labels carry names and units from `plant` (HalfCar,
    MassSpring; a plant's `ts_model()` names otherwise). Returns the Figure.
    """
    runs = dict(res) if isinstance(res, Mapping) else {"": res}
    if not runs:
        raise ValueError("res: no result to draw")
    for k, r in runs.items():
        if not isinstance(r, SimResult):
            raise ValueError(f"res: expected SimResult, got {type(r).__name__} for {k!r}")
        if np.ndim(r.t) != 1:
            raise ValueError("res: a batch (leading case axis); draw it with plot.batch, or index one case "
                             "with jax.tree_util.tree_map(lambda a: a[i], res)")
    first = next(iter(runs.values()))
    sig = _signals(first, plant, x, z, u, sigma)
    sizes = {"x": np.shape(first.x)[-1], "z": np.shape(first.z)[-1], "u": np.shape(first.u)[-1],
             "sigma": np.shape(first.sigma)[-1]}
    panels, lims = [], []
    for kind, i in sig:
        ylabel, lim = _label(plant, kind, i, sizes[kind])
        curves = {lab: (r.t, _series(r, kind, i)) for lab, r in runs.items()}
        if kind == "x" and desired and np.any(np.asarray(first.x_d) != 0):
            if list(curves) == [""]:
                curves = {"simulated": curves[""]}
            curves["desired"] = (first.t, _series(first, "x_d", i))
        panels.append((ylabel, curves))
        lims.append(lim if limits else None)
    return time_panels(panels, title=title, limits=lims)


def _worst_index(y: np.ndarray, ok: np.ndarray, worst: str) -> int:
    """Index of the worst ok case of y "B T": largest peak |y| or largest RMS."""
    score = np.nanmax(np.abs(y), axis=1) if worst == "peak" else np.sqrt(np.nanmean(y**2, axis=1))
    score = np.where(ok & np.isfinite(score), score, -np.inf)
    return int(np.argmax(score))


def batch(res: SimResult, plant=None, *, signals: Sequence[tuple[str, int]] = (("z", 0),),
          band: tuple[float, float] = (5.0, 95.0), worst: str = "peak", limits: bool = True,
          title: str = ""):
    """A batch of cases (leading case axis) as the median over the cases that finished
    (status ok), a shaded percentile band, and the single worst case, per signal.

    signals: (kind, index) pairs, kind in x / z / u / sigma. band: lower and upper
    percentiles. worst: "peak" (largest max |y|) or "rms". The legend says how many cases
    are drawn and how many were left out (status not ok). Returns the Figure.
    """
    if not isinstance(res, SimResult) or np.ndim(res.t) != 2:
        raise ValueError("res: expected a batched SimResult (t of shape (cases, T))")
    if worst not in ("peak", "rms"):
        raise ValueError(f"worst: must be 'peak' or 'rms', got {worst!r}")
    lo, hi = float(band[0]), float(band[1])
    if not 0.0 <= lo < hi <= 100.0:
        raise ValueError(f"band: need 0 <= lower < upper <= 100, got {band}")
    ok = np.asarray(res.ok)
    if not ok.any():
        raise ValueError("res: no case finished with status ok; nothing to summarize")
    t = as_np(res.t)[int(np.argmax(ok))]
    panels, lims = [], []
    for kind, i in signals:
        if kind not in _KINDS:
            raise ValueError(f"signals: kind must be one of {_KINDS}, got {kind!r}")
        y = as_np(getattr(res, kind))[..., int(i)]
        yo = y[ok]
        med = np.median(yo, axis=0)
        w = _worst_index(y, ok, worst)
        ylabel, lim = _label(plant, kind, int(i), np.shape(getattr(res, kind))[-1])
        panels.append((ylabel, {f"median of {ok.sum()} ok cases"
                                + (f" ({(~ok).sum()} not ok, left out)" if (~ok).any() else ""): (t, med),
                                f"worst case (#{w}, by {worst})": (t, y[w])}))
        lims.append(lim if limits else None)
        panels[-1] = panels[-1] + ((np.percentile(yo, lo, axis=0), np.percentile(yo, hi, axis=0)),)
    fig = time_panels([p[:2] for p in panels], title=title, limits=lims)
    for ax, p in zip(fig.axes, panels, strict=True):
        ax.fill_between(t, p[2][0], p[2][1], color="C0", alpha=0.25, lw=0, label=f"{lo:g}-{hi:g} percentile band")
        _legend(ax)
    return fig
