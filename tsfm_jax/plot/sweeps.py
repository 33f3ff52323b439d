"""Sweep figures: heatmaps over two parameters (a grid or scattered load cases) and the
lambda trade-off (certified gamma and simulated metrics against lambda)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from ._style import as_np
from .sweep_files import read_sweep


def heatmap(x, y, values: Mapping[str, np.ndarray], *, xlabel: str, ylabel: str, cbar: str,
            title: str = "", mark: tuple[float, float] | None = None, fmt: str | None = None,
            hatch: Mapping[str, np.ndarray] | None = None, hatch_label: str = "marked"):
    """Side-by-side heatmaps on one shared colour scale: one per entry of `values`, each
    "len(y) len(x)" (NaN cells, e.g. failed cases, stay blank). mark: one (x, y) point
    drawn on every panel (e.g. the nominal parameters). fmt: also print each cell's value
    (e.g. "{:.2f}"; only sensible on coarse grids). hatch: {panel name: "len(y) len(x)"
    bool} cells drawn hatched on that panel (legend entry `hatch_label`). Returns the Figure."""
    vals = {k: as_np(v) for k, v in values.items()}
    if not vals:
        raise ValueError("values: need at least one heatmap")
    x, y = as_np(x), as_np(y)
    for k, v in vals.items():
        if v.shape != (len(y), len(x)):
            raise ValueError(f"values[{k!r}]: shape {v.shape}, expected (len(y), len(x)) = {(len(y), len(x))}")
    hatch = {k: np.asarray(v, dtype=bool) for k, v in (hatch or {}).items()}
    for k, v in hatch.items():
        if k not in vals or v.shape != (len(y), len(x)):
            raise ValueError(f"hatch[{k!r}]: must name a panel of values and have shape {(len(y), len(x))}")
    finite = np.concatenate([v[np.isfinite(v)] for v in vals.values()])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    fig, axes = plt.subplots(1, len(vals), figsize=(4.2 * len(vals) + 1.2, 3.8), squeeze=False,
                             layout="constrained", sharey=True)
    im = None
    for k, (ax, (name, v)) in enumerate(zip(axes[0], vals.items(), strict=True)):
        im = ax.pcolormesh(x, y, v, shading="nearest", vmin=vmin, vmax=vmax, cmap="viridis")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(xlabel)
        if k == 0:
            ax.set_ylabel(ylabel)
        if mark is not None:
            ax.plot([mark[0]], [mark[1]], marker="+", color="w", ms=10, mew=2, ls="none", label="nominal")
            if k == 0:
                ax.legend(fontsize=7, loc="upper right", facecolor="0.5", labelcolor="w", framealpha=0.6)
        if name in hatch and hatch[name].any():
            _hatch(ax, x, y, hatch[name], hatch_label if k == 0 else "_hatch")
            if k == 0:
                ax.legend(fontsize=7, loc="lower right", facecolor="0.5", labelcolor="w", framealpha=0.6)
        if fmt is not None:
            for iy, yy in enumerate(y):
                for ix, xx in enumerate(x):
                    if np.isfinite(v[iy, ix]):
                        ax.text(xx, yy, fmt.format(v[iy, ix]), ha="center", va="center", fontsize=6, color="w")
    fig.colorbar(im, ax=axes[0].tolist(), label=cbar)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges of centres c (midpoints; the end cells as wide as their neighbours)."""
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _hatch(ax, x, y, mask: np.ndarray, label: str) -> None:
    """Hatch the cells of `mask` ("len(y) len(x)") of a pcolormesh with shading="nearest"."""
    from matplotlib.patches import Rectangle

    ex, ey = _edges(x), _edges(y)
    first = True
    for iy, ix in zip(*np.nonzero(mask), strict=True):
        ax.add_patch(Rectangle((ex[ix], ey[iy]), ex[ix + 1] - ex[ix], ey[iy + 1] - ey[iy], fill=False,
                               hatch="///", edgecolor="w", lw=0.0, label=label if first else "_hatch"))
        first = False


def _params(cases, names: Sequence[str]) -> dict[str, np.ndarray]:
    if isinstance(cases, Mapping):
        return {k: as_np(cases[k]) for k in names}
    return {k: as_np(getattr(cases, k)) for k in names}


def binned(px: np.ndarray, py: np.ndarray, v: np.ndarray, bins: int | None = None, agg: str = "max"):
    """Cell centres (xc, yc) and the `agg` ("max", "mean", "median") of v in each cell of a
    bins x bins grid over (px, py); an exact grid (few distinct values) keeps its points."""
    fns = {"max": np.nanmax, "mean": np.nanmean, "median": np.nanmedian}
    if agg not in fns:
        raise ValueError(f"agg: must be one of {tuple(fns)}, got {agg!r}")
    ux, uy = np.unique(px), np.unique(py)
    if bins is None and len(ux) * len(uy) <= len(v) and len(ux) <= 50 and len(uy) <= 50:
        xc, yc = ux, uy
        ix, iy = np.searchsorted(ux, px), np.searchsorted(uy, py)
    else:
        b = int(bins or max(2, min(12, int(np.sqrt(len(v) / 4)))))
        ex, ey = np.linspace(px.min(), px.max(), b + 1), np.linspace(py.min(), py.max(), b + 1)
        xc, yc = 0.5 * (ex[1:] + ex[:-1]), 0.5 * (ey[1:] + ey[:-1])
        ix = np.clip(np.searchsorted(ex, px, side="right") - 1, 0, b - 1)
        iy = np.clip(np.searchsorted(ey, py, side="right") - 1, 0, b - 1)
    out = np.full((len(yc), len(xc)), np.nan)
    for a in range(len(yc)):
        for c in range(len(xc)):
            sel = (iy == a) & (ix == c) & np.isfinite(v)
            if sel.any():
                out[a, c] = fns[agg](v[sel])
    return xc, yc, out


def sweep_heatmap(summaries, cases=None, *, metric: str, x: str, y: str,
                  bins: int | None = None, agg: str = "max", xlabel: str | None = None,
                  ylabel: str | None = None, cbar: str | None = None, title: str = "",
                  mark: tuple[float, float] | None = None, fmt: str | None = None,
                  hatch_saturated: bool = False):
    """A metric of a load sweep over two plant parameters.

    summaries: what `tsfm_jax.sim.sweep` or `sweep_cases` returns (a `SweepArrays`: its
    per-case metrics, status and saturated flags), or {label: such a record} for
    side-by-side panels on one colour scale (a derived metric: `dataclasses.replace(s,
    metrics={...})`); or the path of the sweep.json (or .npz) that `tsfm-jax sweep` wrote,
    one panel per design (`read_sweep`). cases: the batched plant the sweep ran (e.g.
    `sample_load_cases`) or a dict {parameter: "B"}; for a file, default: its parameters. Cases whose status is not OK are left out. Scattered cases are
    binned (bins x bins cells, `agg` per cell); a full grid is drawn as it is. Returns the
    Figure.

    Actuator limits: metric="saturated_fraction" draws the fraction of the horizon some
    input spends at a limit (`core.metrics`); hatch_saturated=True hatches, on any metric's
    panels, the cells holding a case that reached a limit (the sweep's "saturated" flags).
    """
    from ..sim import SweepArrays

    if isinstance(summaries, (str, os.PathLike)):
        summaries, params = read_sweep(summaries)
        cases = params if cases is None else cases
    if cases is None:
        raise ValueError("cases: give the cases the sweep ran (a batched plant or {parameter: values})")
    if isinstance(summaries, SweepArrays):
        summaries = {"": summaries}
    if not (isinstance(summaries, Mapping) and summaries
            and all(isinstance(s, SweepArrays) for s in summaries.values())):
        raise ValueError(f"summaries: expected a sweep result (sim.SweepArrays, as sweep returns) or a "
                         f"non-empty {{label: sweep result}}, got {type(summaries).__name__}")
    p = _params(cases, (x, y))
    vals, hatch = {}, {}
    xc = yc = None
    for name, s in summaries.items():
        if s.metrics is None or metric not in s.metrics:
            raise ValueError(f"metric: {metric!r} not in the sweep's metrics {sorted(s.metrics or ())}")
        v = as_np(s.metrics[metric]).copy()
        if v.shape != p[x].shape:
            raise ValueError(f"cases: {p[x].shape[0]} cases, the sweep {name!r} has {v.shape[0]}")
        if s.status is not None:
            v[np.asarray(s.status) != 0] = np.nan
        xc, yc, vals[name or metric] = binned(p[x], p[y], v, bins, agg)
        if hatch_saturated:
            if s.saturated is None:
                raise ValueError(f"hatch_saturated: the sweep {name!r} has no 'saturated' flags")
            sat = np.asarray(s.saturated, dtype=float)
            _, _, cells = binned(p[x], p[y], sat, bins, "max")
            hatch[name or metric] = cells > 0
    default_cbar = (f"{agg} fraction of the horizon at an actuator limit" if metric == "saturated_fraction"
                    else f"{agg} {metric}")
    return heatmap(xc, yc, vals, xlabel=xlabel or x, ylabel=ylabel or y, cbar=cbar or default_cbar,
                   title=title, mark=mark, fmt=fmt, hatch=hatch, hatch_label="a case saturates")


def lambda_tradeoff(designs: Sequence, metrics: Mapping[str, Sequence[float]] | None = None, *,
                    channels: Sequence[str] | None = None, metric_label: str = "", title: str = "",
                    logy: bool = True, slopes=None):
    """Certified gamma per channel against lambda (log scale), and optionally simulated
    metrics on a twin axis (metrics: {name: one value per design}).

    designs: a `design_sweep` list (Design or FailedDesign entries). Verified designs are
    filled markers, unverified ones hollow, failed lambdas a grey x on the lambda axis.
    slopes: the design SDP's d gamma*/d lambda from its duals, drawn as a tangent segment
    at each lambda: a `design.sensitivity.sensitivity_sweep` list (DesignSensitivity
    entries, each anchored at its own (lam, value); failed entries are skipped), or a
    mapping {lam: slope} anchored at the designs' gamma* there (sum of gamma over the
    objective channels, `Design.spec.objective`). With one objective channel the segments
    lie on its curve; with several, a dotted "gamma* (objective sum)" curve is drawn for them.
    Returns the Figure.
    """
    from ..synthesis import Design

    designs = list(designs)
    if not designs:
        raise ValueError("designs: empty")
    good = [d for d in designs if isinstance(d, Design)]
    failed = [d for d in designs if not any(d is g for g in good)]
    if channels is None:
        channels = list(good[0].gamma) if good else []
    fig, ax = plt.subplots(figsize=(6.8, 3.8), layout="constrained")
    lam = np.array([d.lam for d in good])
    order = np.argsort(lam)
    for k, c in enumerate(channels):
        g = np.array([d.gamma[c] for d in good])[order]
        ver = np.array([bool(d.verified) for d in good])[order]
        ax.plot(lam[order], g, color=f"C{k}", lw=1.2, label=f"gamma_{c} (certified squared H2)")
        ax.plot(lam[order][ver], g[ver], "o", color=f"C{k}", ls="none")
        if (~ver).any():
            ax.plot(lam[order][~ver], g[~ver], "o", mfc="none", color=f"C{k}", ls="none",
                    label=f"gamma_{c}: not verified")
    if slopes is not None:
        _draw_slopes(ax, slopes, good, lam)
    if failed:
        for d in failed:
            ax.axvline(d.lam, color="0.6", lw=0.8, ls="--")
        ax.plot([], [], color="0.6", ls="--", label="no design (failed)")
    if logy:
        from matplotlib.ticker import FuncFormatter

        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        # label the 2x and 5x minor ticks too: a range under a decade still gets numbers
        ax.yaxis.set_minor_formatter(FuncFormatter(
            lambda v, _: f"{v:g}" if v > 0 and round(v / 10 ** np.floor(np.log10(v))) in (2, 5) else ""))
        ax.tick_params(axis="y", which="minor", labelsize=7)
    ax.set_xlabel("lambda (assigned sliding pole) [1/s]")
    ax.set_ylabel("certified squared H2 bound")
    ax.grid(alpha=0.3, which="both")
    h1, l1 = ax.get_legend_handles_labels()
    if metrics:
        ax2 = ax.twinx()
        for k, (name, vals) in enumerate(metrics.items()):
            v = as_np(vals)
            if len(v) != len(good):
                raise ValueError(f"metrics[{name!r}]: {len(v)} values for {len(good)} designs")
            ax2.plot(lam[order], v[order], marker="s", ls="--", color=f"C{k + len(channels) + 2}", label=name)
        ax2.set_ylabel(metric_label or "simulated metric")
        h2, l2 = ax2.get_legend_handles_labels()
        h1, l1 = h1 + h2, l1 + l2
    ax.legend(h1, l1, fontsize=7, loc="best", framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def _tangents(slopes, good) -> list[tuple[float, float, float, tuple[str, ...]]]:
    """(lam, value, slope, objective channels) per drawable slope."""
    from ..synthesis import DesignSensitivity

    out = []
    if isinstance(slopes, Mapping):
        for lam, sl in slopes.items():
            match = [d for d in good if np.isclose(d.lam, float(lam), rtol=0, atol=1e-12)]
            if not match:
                raise ValueError(f"slopes: no design at lambda = {lam}")
            d = match[0]
            obj = tuple(d.spec.objective or tuple(d.gamma)[:1])
            out.append((float(lam), float(sum(d.gamma[c] for c in obj)), float(sl), obj))
        return out
    for s in slopes:
        if not isinstance(s, DesignSensitivity):
            continue  # a failed lambda of sensitivity_sweep
        out.append((float(s.lam), float(s.value), float(s.d_lam), tuple(s.objective)))
    return out


def _draw_slopes(ax, slopes, good, lam):
    """Tangent segments lam +- w of gamma* + slope (lambda - lam), w = 0.3 x the smallest
    lambda spacing (or 5% of |lam| for a single lambda), cut where they fall below gamma*/5."""
    tang = _tangents(slopes, good)
    if not tang:
        return
    pts = np.unique(np.concatenate([lam, [t[0] for t in tang]]))
    w = 0.3 * float(np.min(np.diff(pts))) if len(pts) > 1 else 0.05 * abs(float(pts[0]))
    objs = {t[3] for t in tang}
    if any(len(o) > 1 for o in objs) and good:
        for o in sorted(o for o in objs if len(o) > 1):
            ds = sorted((d for d in good if all(c in d.gamma for c in o)), key=lambda d: d.lam)
            ax.plot([d.lam for d in ds], [sum(d.gamma[c] for c in o) for d in ds], color="0.3", ls=":", lw=1.0,
                    label=f"gamma* = {' + '.join(f'gamma_{c}' for c in o)} (objective sum)")
    for k, (l0, v0, sl, _) in enumerate(tang):
        x = np.array([l0 - w, l0 + w])
        y = v0 + sl * (x - l0)
        # keep the segment positive (a log axis drops what is not): end it where it reaches v0 / 5
        low = y < 0.2 * v0
        if low.any() and sl != 0:
            x[low] = l0 + (0.2 * v0 - v0) / sl
            y = v0 + sl * (x - l0)
        ax.plot(x, y, color="k", lw=1.6, solid_capstyle="round",
                label="d gamma*/d lambda (design SDP duals)" if k == 0 else "_slope")
