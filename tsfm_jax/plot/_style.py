"""Shared look of every figure: line styles per run label, signal names / units / limits
per plant, and the atomic PNG writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: line style per run label, so every figure of the package uses the same legend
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
LIMIT_STYLE = dict(color="r", lw=0.8, ls=":")


def style(label: str) -> dict:
    return dict(STYLES.get(label, {}))


def signal_info(plant, kind: str, size: int) -> list[tuple[str, float | None]]:
    """[(axis label with unit, |limit| or None)] for the `size` entries of x, z or u: the
    plant's own `signal_info(kind)`, or index labels (x1, x2, ...) where it gives none or a
    list of another length."""
    table = None
    if plant is not None:
        try:
            table = plant.signal_info(kind)
        except Exception:  # noqa: BLE001 - labels are cosmetic; fall back to indices
            table = None
    if not table or len(table) != size:
        table = [(f"{kind}{i + 1}", None) for i in range(size)]
    return table


def save(fig, path, *, dpi: int = 110) -> str:
    """Write `fig` as PNG atomically (temp file + os.replace), close it, return the file name."""
    import matplotlib.pyplot as plt

    from .._io import atomic_open

    path = Path(path)
    try:
        with atomic_open(path, "wb") as f:
            fig.savefig(f, format="png", dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path.name


def as_np(a) -> np.ndarray:
    return np.asarray(a, dtype=float)
