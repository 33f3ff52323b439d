"""Python's cyclic garbage collector, tuned for the package's own processes (the `tsfm-jax`
commands, reproduce's second process, the test processes).

Tracing and lowering JAX programs allocate millions of small objects (jaxpr equations,
tracers, MLIR handles) that live as long as the process in JAX's caches. With CPython's
default thresholds (700, 10, 10) the collector's full passes walk all of them again and
again: on three test files (tests/test_compile_once.py, test_sim_closed_loop.py,
test_region_cli.py, one process, 2-core machine) 13.2 and 15.6 s of 156 and 173 s went to
collections, 11-13 s of it in 21 full passes. With `THRESHOLDS` the same files spent 2.3
and 2.6 s there and took 148 and 149 s (interleaved pairs; the peak resident memory of two
of the files was 1.60 GB either way: what these processes free, reference counting frees).
`tsfm-jax reproduce --quick` (two processes, interleaved pairs): 104 and 109 s wall, 150
and 174 CPU-s with Python's thresholds; 86.5 and 86.7 s, 143 and 140 CPU-s with these;
peak resident memory 1.36 GB in all four (the 104 s run overlapped a 21 s test run).

`configure()` sets them; TSFM_JAX_GC=0 keeps Python's own. Importing the package changes
nothing: a program of your own that traces a lot can call `gc.set_threshold(*THRESHOLDS)`
itself (docs/usage.md, compile time).
"""

from __future__ import annotations

import gc
import os

#: (generation 0 allocations, generation 0 passes per generation 1 pass, generation 1
#: passes per full pass): a full pass about every 10^8 allocations instead of 7 * 10^4
THRESHOLDS = (50_000, 20, 100)
#: "0": Python's default thresholds; "1" (default): `THRESHOLDS`
ENV = "TSFM_JAX_GC"


def configure() -> tuple[int, int, int] | None:
    """Set `THRESHOLDS` unless TSFM_JAX_GC=0; returns the thresholds set (None: unchanged).
    Any other value of TSFM_JAX_GC is a ValueError naming it."""
    value = os.environ.get(ENV, "1").strip()
    if value not in ("0", "1"):
        raise ValueError(f"{ENV}: must be 0 (Python's collector thresholds) or 1 (the package's), got {value!r}")
    if value == "0":
        return None
    gc.set_threshold(*THRESHOLDS)
    return THRESHOLDS
