"""Figures of the reproduction: thin wrappers that draw through `tsfm_jax.plot` (the one
figure code path of the package) and write the PNG atomically (Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402

from .. import plot  # noqa: E402
from ..plot import STYLES as STYLES, save as save  # noqa: E402


def time_plot(path: Path, title: str, panels: list[tuple[str, dict[str, tuple]]], *,
              hlines: tuple[float, ...] = (), xlabel: str = "t [s]") -> str:
    """One figure, one row per panel; a panel is (ylabel, {label: (t, y)})."""
    return save(plot.time_panels(panels, title=title, hlines=hlines, xlabel=xlabel), path)


def heatmap(path: Path, title: str, x: np.ndarray, y: np.ndarray, values: dict[str, np.ndarray], *,
            xlabel: str, ylabel: str, cbar: str, mark=None) -> str:
    """Side-by-side heatmaps (one per entry of `values`, shape (len(y), len(x))), shared scale."""
    return save(plot.heatmap(x, y, values, xlabel=xlabel, ylabel=ylabel, cbar=cbar, title=title, mark=mark), path)


def lambda_plot(path: Path, title: str, designs, metrics: dict | None = None, *, metric_label: str = "") -> str:
    """Certified gamma per channel (and simulated metrics) against lambda."""
    return save(plot.lambda_tradeoff(designs, metrics, metric_label=metric_label, title=title), path)


def certificate_plot(path: Path, design, title: str = "") -> str:
    """gamma beside the true worst squared H2 norms per channel."""
    return save(plot.certificate(design, title=title), path)


def eigen_plot(path: Path, designs, model, title: str = "") -> str:
    """Every rule's closed-loop eigenvalues against each design's lambda."""
    return save(plot.eigenvalues_vs_lambda(designs, model, title=title), path)


def learning_plot(path: Path, result, title: str = "") -> str:
    return save(plot.learning_curve(result, title=title), path)
