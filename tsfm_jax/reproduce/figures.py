"""Figures of the reproduction (matplotlib, Agg; PNG written atomically)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .._io import atomic_open  # noqa: E402

#: line style per run label, so every figure uses the same legend
STYLES = {
    "ours": dict(color="C0", lw=1.6),
    "ours (exact switch)": dict(color="C3", lw=0.9, ls="--"),
    "ours, PDC part only": dict(color="C0", lw=1.0, ls=":"),
    "PDC H2 (no eigenstructure)": dict(color="C2", lw=1.2),
    "[30] (reconstruction)": dict(color="C1", lw=1.2, ls="-."),
    "passive (u = 0)": dict(color="0.4", lw=1.0),
    "refined": dict(color="C4", lw=1.4),
    "desired": dict(color="k", lw=0.9, ls="--"),
}


def save(fig, path: Path) -> str:
    path = Path(path)
    try:
        with atomic_open(path, "wb") as f:
            fig.savefig(f, format="png", dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path.name


def time_plot(path: Path, title: str, panels: list[tuple[str, dict[str, tuple]]], *,
              hlines: tuple[float, ...] = (), xlabel: str = "t [s]") -> str:
    """One figure, one row per panel; a panel is (ylabel, {label: (t, y)})."""
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 2.6 * len(panels)), sharex=True, squeeze=False)
    for ax, (ylabel, curves) in zip(axes[:, 0], panels, strict=True):
        for label, (t, y) in curves.items():
            ax.plot(np.asarray(t), np.asarray(y), label=label, **STYLES.get(label, {}))
        for h in hlines:
            ax.axhline(h, color="r", lw=0.6, ls=":")
            ax.axhline(-h, color="r", lw=0.6, ls=":")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[0, 0].set_title(title, fontsize=10)
    axes[-1, 0].set_xlabel(xlabel)
    return save(fig, path)


def heatmap(path: Path, title: str, x: np.ndarray, y: np.ndarray, values: dict[str, np.ndarray], *,
            xlabel: str, ylabel: str, cbar: str) -> str:
    """Side-by-side heatmaps (one per entry of `values`, shape (len(y), len(x))), shared scale."""
    vals = [np.asarray(v, dtype=float) for v in values.values()]
    finite = np.concatenate([v[np.isfinite(v)] for v in vals]) if vals else np.array([0.0])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    fig, axes = plt.subplots(1, len(vals), figsize=(4.6 * len(vals), 3.6), squeeze=False)
    im = None
    for ax, (name, v) in zip(axes[0], values.items(), strict=True):
        im = ax.pcolormesh(x, y, np.asarray(v, dtype=float), shading="nearest", vmin=vmin, vmax=vmax)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
    fig.colorbar(im, ax=axes[0].tolist(), label=cbar)
    fig.suptitle(title, fontsize=10)
    return save(fig, path)


def xy_plot(path: Path, title: str, x, series: dict[str, np.ndarray], *, xlabel: str, ylabel: str,
            logy: bool = False, twin: dict[str, np.ndarray] | None = None, twin_label: str = "") -> str:
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    for label, y in series.items():
        ax.plot(x, y, marker="o", label=label)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if twin:
        ax2 = ax.twinx()
        for i, (label, y) in enumerate(twin.items()):
            ax2.plot(x, y, marker="s", ls="--", color=f"C{i + 4}", label=label)
        ax2.set_ylabel(twin_label)
        ax2.legend(fontsize=7, loc="lower right")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title, fontsize=10)
    return save(fig, path)
