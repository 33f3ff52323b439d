"""Load cases for training and held-out evaluation: a batched plant plus initial states.

Drawn by the plant's own sampler (`AbstractPlant.sample`: numpy.random.default_rng(seed),
the uncertain parameters uniform in their boxes, then the plant's initial-state draw), so
sim, refine and reproduce share one RNG convention. Training and held-out sets use
different seeds (`heldout_seed`).
"""

from __future__ import annotations

from ..plants import AbstractPlant, Cases

#: offset between the training and the default held-out seed
HELDOUT_SEED_OFFSET = 1_000_003


def sample_cases(plant: AbstractPlant, n: int, seed: int) -> Cases:
    """n cases from `plant.sample(n, seed)` (ValueError naming `cases` if n < 1)."""
    n = int(n)
    if n < 1:
        raise ValueError(f"cases: must be >= 1, got {n}")
    return plant.sample(n, int(seed))


def heldout_seed_of(seed: int, heldout_seed: int | None) -> int:
    """The held-out seed: `heldout_seed`, or seed + HELDOUT_SEED_OFFSET; never `seed`."""
    h = int(seed) + HELDOUT_SEED_OFFSET if heldout_seed is None else int(heldout_seed)
    if h == int(seed):
        raise ValueError("heldout_seed: must differ from seed (held-out cases are not used in training)")
    return h


def train_and_heldout(plant: AbstractPlant, cases: int, seed: int, heldout_cases: int,
                      heldout_seed: int | None) -> tuple[Cases, Cases, int]:
    """(training cases, held-out cases, held-out seed), both from the plant's sampler."""
    h = heldout_seed_of(seed, heldout_seed)
    return sample_cases(plant, cases, seed), sample_cases(plant, heldout_cases, h), h
