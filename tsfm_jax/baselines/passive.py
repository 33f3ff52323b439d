"""The passive system (u = 0): the classic baseline of Example 2."""

from __future__ import annotations

import jax.numpy as jnp

from ..control import PDC
from ..plants import AbstractPlant


def passive_law(plant: AbstractPlant) -> PDC:
    """u = 0, as a PDC law with zero gains (so it runs through the same closed loop)."""
    model = plant.ts_model()
    r, n, m = model.B1.shape
    return PDC(K=jnp.zeros((r, m, n)), lam=jnp.asarray(-1.0))
