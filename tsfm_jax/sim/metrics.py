"""Metrics of a (batched) SimResult: `tsfm_jax.core.metrics.case_metrics` (the formulas)
per case, vmapped over the load cases of a batch."""

from __future__ import annotations

import jax

from ..core.metrics import case_metrics
from ..core.result import SimResult
from ..plants import AbstractPlant


def metrics(res: SimResult, plant: AbstractPlant, *, sigma_tol: float = 1e-2) -> dict:
    """`case_metrics` of one case, or vmapped over a batch (res with a leading case axis;
    `plant` batched as in the simulation or unbatched)."""
    if res.t.ndim == 1:
        return case_metrics(res, plant, sigma_tol=sigma_tol)
    from .closed_loop import plant_axes

    return jax.vmap(lambda r, p: case_metrics(r, p, sigma_tol=sigma_tol),
                    in_axes=(0, plant_axes(plant)))(res, plant)
