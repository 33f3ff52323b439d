"""One JAX CPU device per usable core, so that batched closed loops use every core.

XLA runs a vmapped diffrax solve on one core of its CPU device: the per-step work of a few
hundred cases is too small for its intra-op thread pool. With one CPU device per core,
`sim.batch_rollout` splits the case axis over the devices (`sim.closed_loop`), one solve
per core. This module sets `jax_num_cpu_devices` once, when JAX is imported after
`import tsfm_jax` (or at `import tsfm_jax` if JAX was imported first; `tsfm_jax._config`),
before JAX starts its backends:

- `TSFM_JAX_CPU_DEVICES=N` in the environment: N devices (1 turns the splitting off);
- unset: the number of cores this process may run on (`os.sched_getaffinity`);
- left alone when the user chose already (`jax_num_cpu_devices` set, or
  `--xla_force_host_platform_device_count` in XLA_FLAGS), or when JAX's backends are
  already running (the config can no longer change; the batches then use the devices
  there are).

GPU and TPU backends are not touched: the option only concerns the CPU platform.
"""

from __future__ import annotations

import os

ENV = "TSFM_JAX_CPU_DEVICES"


def usable_cores() -> int:
    """Cores this process may run on (the affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def from_environment() -> int | None:
    """$TSFM_JAX_CPU_DEVICES as a count (None when unset); ValueError naming the variable
    when it is not a whole number >= 1. Needs no JAX: checked at `import tsfm_jax`."""
    env = os.environ.get(ENV, "").strip()
    if not env:
        return None
    try:
        n = int(env)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{ENV}: must be a whole number >= 1, got {env!r}")
    return n


def requested() -> int | None:
    """The device count to set: $TSFM_JAX_CPU_DEVICES, else the usable cores; None when the
    user already chose (config or XLA_FLAGS). ValueError naming the variable when bad."""
    import jax

    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return None
    if int(jax.config.jax_num_cpu_devices) != -1:
        return None
    n = from_environment()
    return usable_cores() if n is None else n


def configure() -> None:
    """Set `jax_num_cpu_devices` (see the module docstring); a no-op once backends run."""
    import jax

    n = requested()
    if n is None:
        return
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # backends already initialized by the user's own JAX code
        pass
