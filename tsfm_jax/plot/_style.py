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


def _plant_kind(plant) -> str:
    return type(plant).__name__ if plant is not None else ""


def signal_info(plant, kind: str, size: int) -> list[tuple[str, float | None]]:
    """[(axis label with unit, |limit| or None)] for the `size` entries of x, z or u."""
    name = _plant_kind(plant)
    if name == "HalfCar":
        table = {
            "x": [("x1 front stroke [m]", getattr(plant, "stroke_max", None)),
                  ("x2 rear stroke [m]", getattr(plant, "stroke_max", None)),
                  ("x3 front tire defl. [m]", None), ("x4 rear tire defl. [m]", None),
                  ("x5 front body vel. [m/s]", None), ("x6 rear body vel. [m/s]", None),
                  ("x7 front wheel vel. [m/s]", None), ("x8 rear wheel vel. [m/s]", None)],
            "z": [("heave acc. [m/s²]", None), ("pitch acc. [rad/s²]", None),
                  ("front stroke / 0.1 m", 1.0), ("rear stroke / 0.1 m", 1.0),
                  ("front tire load / static", 1.0), ("rear tire load / static", 1.0),
                  ("uf / 2000 N", 1.0), ("ur / 2000 N", 1.0)],
            "u": [("uf [N]", getattr(plant, "force_max", None)), ("ur [N]", getattr(plant, "force_max", None))],
        }[kind]
    elif name == "MassSpring":
        table = {
            "x": [("X1 = x1 - x2 [m]", None), ("X2 = X1' [m/s]", None), ("X3 = x2 [m]", None),
                  ("X4 = X3' [m/s]", None)],
            "z": [("z1 = X1 [m]", None), ("z2 = X3 [m]", None), ("z3 = u / u_max", None)],
            "u": [("u [N]", None)],
        }[kind]
    else:
        names = None
        if plant is not None and hasattr(plant, "ts_model"):
            try:
                model = plant.ts_model()
                names = {"x": getattr(model, "state_names", None), "z": getattr(model, "output_names", None)}.get(kind)
            except Exception:  # noqa: BLE001 - names are cosmetic; fall back to indices
                names = None
        table = [(str(names[i]) if names and i < len(names) else f"{kind}{i + 1}", None) for i in range(size)]
    if len(table) != size:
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
