"""The optimizer of a refinement: an optax `GradientTransformation` and its step count (in
the manner of optimistix's `OptaxMinimiser(optim, ...)`: the transform is optax's, the
record says how long to run it and where to checkpoint it).

    Optimizer.adam()                                  # optax Adam, lr 0.02, cosine, 100 steps
    Optimizer.adam(steps=40, lr=0.05, schedule="constant")
    Optimizer(optax.sgd(0.1), steps=50, settings={"name": "sgd", "lr": 0.1})

Every field is checked when the record is built (ValueError naming the field).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import numpy as np
import optax

SCHEDULES = ("cosine", "constant", "exponential")
_SCALARS = (bool, int, float, str, type(None))


def _count(name, v, *, allow_zero):
    if isinstance(v, bool) or not isinstance(v, int) or (v < 0 if allow_zero else v <= 0):
        raise ValueError(f"{name}: must be a {'non-negative' if allow_zero else 'positive'} integer, got {v!r}")


def make_schedule(lr: float, steps: int, schedule: str = "cosine", warmup: int = 0) -> optax.Schedule:
    """`cosine`: linear warmup then cosine decay to lr/10; `constant`; `exponential`: decay to
    lr/10 over `steps`."""
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule: expected one of {SCHEDULES}, got {schedule!r}")
    if not (np.isfinite(lr) and lr > 0):
        raise ValueError(f"lr: must be finite and > 0, got {lr}")
    steps = max(int(steps), 1)
    if schedule == "constant":
        return optax.constant_schedule(lr)
    if schedule == "exponential":
        return optax.exponential_decay(lr, transition_steps=steps, decay_rate=0.1)
    warmup = min(int(warmup), steps - 1)
    return optax.warmup_cosine_decay_schedule(0.0 if warmup else lr, lr, max(warmup, 0),
                                              steps, end_value=lr / 10)


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """An exact checkpoint of the loop (docs/formats.md): the .npz file `path`, written every
    `every` steps and at the end; `resume`: continue from an existing file whose fingerprint
    matches (a file of another run is refused)."""

    path: str | Path
    every: int = 10
    resume: bool = True

    def __post_init__(self):
        if not isinstance(self.path, (str, Path)) or not str(self.path):
            raise ValueError(f"path: expected a file path, got {self.path!r}")
        _count("every", self.every, allow_zero=False)
        if not isinstance(self.resume, bool):
            raise ValueError(f"resume: must be True or False, got {self.resume!r}")


@dataclasses.dataclass(frozen=True)
class Optimizer:
    """`steps` steps of the optax `transform` (loop.adam_loop: guarded steps, the certified
    line search, exact checkpoints).

    settings: what the transform is, as a flat mapping of JSON scalars. The checkpoint's
    fingerprint and the refined file's `config` record it together with `steps`: a transform
    is a pair of functions, which no file can describe, so two transforms of your own must get
    settings that tell them apart (e.g. {"name": "sgd", "lr": 0.1}); a checkpointed run
    needs non-empty settings. `Optimizer.adam` fills them in.
    checkpoint: a `Checkpoint` (None: none). stop_after: stop after this global step (an
    interruption, e.g. in tests; None: run every step)."""

    transform: optax.GradientTransformation
    steps: int
    settings: Mapping[str, bool | int | float | str | None] = dataclasses.field(default_factory=dict)
    checkpoint: Checkpoint | None = None
    stop_after: int | None = None

    def __post_init__(self):
        if not isinstance(self.transform, optax.GradientTransformation):
            raise ValueError(f"transform: expected an optax GradientTransformation (e.g. optax.adam(0.02)), "
                             f"got {type(self.transform).__name__}")
        _count("steps", self.steps, allow_zero=True)
        if not isinstance(self.settings, Mapping) or not all(
                isinstance(k, str) and isinstance(v, _SCALARS) for k, v in self.settings.items()):
            raise ValueError(f"settings: expected a mapping of names to JSON scalars, got {self.settings!r}")
        if "steps" in self.settings:
            raise ValueError("settings: 'steps' is the record's own field")
        if self.checkpoint is not None:
            if not isinstance(self.checkpoint, Checkpoint):
                raise ValueError(f"checkpoint: expected a Checkpoint(path, every, resume), got {self.checkpoint!r}")
            if not self.settings:
                raise ValueError("settings: a checkpointed run needs settings that describe the transform (the "
                                 "checkpoint's fingerprint records them, so that another run's file is refused)")
        if self.stop_after is not None:
            _count("stop_after", self.stop_after, allow_zero=True)

    @classmethod
    def adam(cls, steps: int = 100, lr: float = 0.02, schedule: str = "cosine", warmup: int = 0, *,
             checkpoint: Checkpoint | None = None, stop_after: int | None = None) -> Optimizer:
        """optax Adam on the learning-rate schedule `make_schedule(lr, steps, schedule,
        warmup)`: "cosine" (linear `warmup`, cosine decay to lr/10), "constant" or
        "exponential" (decay to lr/10 over `steps`). The defaults are refine's."""
        _count("steps", steps, allow_zero=True)
        if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not (math.isfinite(lr) and lr > 0):
            raise ValueError(f"lr: must be a positive finite number, got {lr!r}")
        if schedule not in SCHEDULES:
            raise ValueError(f"schedule: expected one of {SCHEDULES}, got {schedule!r}")
        _count("warmup", warmup, allow_zero=True)
        transform = _adam(float(lr), int(steps), schedule, int(warmup))
        settings = MappingProxyType({"name": "adam", "lr": float(lr), "schedule": schedule, "warmup": int(warmup)})
        return cls(transform, steps, settings, checkpoint=checkpoint, stop_after=stop_after)

    def describe(self) -> dict:
        """{"steps": steps, **settings}: what the fingerprint and the refined file record."""
        return {"steps": int(self.steps), **self.settings}


@functools.lru_cache(maxsize=64)
def _adam(lr: float, steps: int, schedule: str, warmup: int) -> optax.GradientTransformation:
    """One optax Adam per setting: its functions are static arguments of the loop's compiled
    update (loop.py), so the same object for the same settings keeps that compile."""
    return optax.adam(make_schedule(lr, steps, schedule, warmup))


__all__ = ["SCHEDULES", "Checkpoint", "Optimizer", "make_schedule"]
