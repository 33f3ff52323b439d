"""Closed-loop simulation in JAX + diffrax: rollouts, batches, sweeps and metrics."""

from .closed_loop import (
    batch_rollout as batch_rollout,
    batch_size as batch_size,
    law_axes as law_axes,
    plant_axes as plant_axes,
    rollout as rollout,
    simulate as simulate,
    validate as validate,
)
from .config import SimConfig as SimConfig, make_config as make_config
from .metrics import metrics as metrics
from .sweep import (
    SweepArrays as SweepArrays,
    SweepCasesResult as SweepCasesResult,
    SweepResult as SweepResult,
    chunk_cases as chunk_cases,
    parameter_boxes as parameter_boxes,
    sample_load_cases as sample_load_cases,
    sweep as sweep,
    sweep_cases as sweep_cases,
)
