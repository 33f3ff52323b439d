"""JAX's persistent compilation cache for the commands (`design`, `refine`, `simulate`,
`tune`, `reproduce`): a user's second run of the same command loads the compiled
executables from disk instead of compiling them again (docs/benchmarks/compile.json,
cli_cache, and latency.json have the measured walls; a second full `reproduce` took about a
sixth less wall time than the first, whose cache writes cost nothing measurable). The
settings also go into the environment, so the processes a command starts (reproduce's
second one) use the same cache.

The folder is <cache>/jax, <cache> the package's cache folder (the one of the premise
bounds' records, plants/_bounds.py: $TSFM_JAX_CACHE_DIR, else $XDG_CACHE_HOME/tsfm_jax or
~/.cache/tsfm_jax). Every executable is kept, however short its compile (the commands'
many small ones add up). Off with TSFM_JAX_NO_CACHE=1 (every on-disk cache of the
package), the command's --no-compile-cache flag, or JAX's own
JAX_ENABLE_COMPILATION_CACHE=false; a cache folder the user configured for JAX
(JAX_COMPILATION_CACHE_DIR or jax.config's jax_compilation_cache_dir) is kept as it is.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: JAX's options, as environment variables (read when JAX is imported) and config names
_OPTIONS = {"JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": ("jax_persistent_cache_min_compile_time_secs", 0.0),
            "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": ("jax_persistent_cache_min_entry_size_bytes", 0)}


def add_argument(parser) -> None:
    """The --no-compile-cache flag of a command."""
    parser.add_argument("--no-compile-cache", action="store_true",
                        help="do not use JAX's persistent compilation cache (<cache>/jax; also off with "
                             "TSFM_JAX_NO_CACHE=1)")


def folder() -> Path:
    """<cache>/jax (see the module docstring)."""
    return Path(os.environ.get("TSFM_JAX_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "tsfm_jax")) / "jax"


def enable(args=None) -> Path | None:
    """Turn the cache on, before anything is compiled; returns its folder, or None when it
    is off or the user's own JAX setting is kept. Before JAX is imported it is set through
    JAX's environment variables (so `import jax` itself reads them, and the design command
    need not import JAX earlier than it would); after, through jax.config."""
    if args is not None and getattr(args, "no_compile_cache", False):
        return None
    if os.environ.get("TSFM_JAX_NO_CACHE", "") not in ("", "0") or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    where = folder()
    if "jax" in sys.modules:
        import jax

        if jax.config.jax_compilation_cache_dir:
            return None
        jax.config.update("jax_compilation_cache_dir", str(where))
        for name, v in _OPTIONS.values():
            jax.config.update(name, v)
    # JAX's environment variables: read by `import jax` in this process when it comes later,
    # and by every process the command starts (reproduce's second one) in any case
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(where)
    for k, (_, v) in _OPTIONS.items():
        os.environ.setdefault(k, str(int(v)))
    return where
