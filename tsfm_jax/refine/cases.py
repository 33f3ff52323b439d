"""Load cases for training and held-out evaluation: a batched plant plus initial states.

Half-car: masses ms, muf, mur uniform in the plant's boxes (where the 8-rule T-S model
is exact, docs/METHOD.md section 9). Mass-spring: the initial state X(0) scaled entrywise by
U(0.5, 1.5) (Example 1 has no uncertain parameter; its premises are states).
Deterministic for a seed (NumPy Generator); training and held-out sets use different seeds.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..plants import AbstractPlant, HalfCar, MassSpring, as_batch


class Cases(eqx.Module):
    """plant: the plant with every parameter leaf batched "B"; x0 "B n"."""

    plant: AbstractPlant
    x0: Float[Array, "B n"]

    @property
    def size(self) -> int:
        return int(self.x0.shape[0])


def sample_cases(plant: AbstractPlant, n: int, seed: int) -> Cases:
    """n load cases around `plant` (see the module docstring)."""
    n = int(n)
    if n < 1:
        raise ValueError(f"cases: must be >= 1, got {n}")
    rng = np.random.default_rng(int(seed))
    x0 = np.broadcast_to(np.asarray(plant.initial_state(), dtype=float), (n, len(plant.initial_state())))
    if isinstance(plant, HalfCar):
        draw = {k: rng.uniform(*getattr(plant, f"{k}_box"), size=n) for k in ("ms", "muf", "mur")}
        p = eqx.tree_at(lambda q: (q.ms, q.muf, q.mur), plant,
                        tuple(jnp.asarray(draw[k]) for k in ("ms", "muf", "mur")))
    elif isinstance(plant, MassSpring):
        p = plant
        x0 = x0 * rng.uniform(0.5, 1.5, size=x0.shape)
    else:
        raise ValueError(f"plant: no load-case sampler for {type(plant).__name__} "
                         f"(known: HalfCar, MassSpring)")
    return Cases(plant=as_batch(p, n), x0=jnp.asarray(np.array(x0)))
