"""JAX's persistent compilation cache for the commands that compile closed loops (`refine`,
`simulate`, `tune`): a user's second run of the same command loads the compiled
executables from disk instead of compiling them again (docs/benchmarks/compile.json,
cli_cache, has the measured walls).

The folder is <cache>/jax, <cache> the package's cache folder (the one of the premise
bounds' records, plants/_bounds.py: $TSFM_JAX_CACHE_DIR, else $XDG_CACHE_HOME/tsfm_jax or
~/.cache/tsfm_jax). Off with
TSFM_JAX_NO_CACHE=1 (every on-disk cache of the package) or the command's
--no-compile-cache flag; a cache folder the user configured for JAX
(JAX_COMPILATION_CACHE_DIR or jax.config's jax_compilation_cache_dir) is kept as it is.
"""

from __future__ import annotations

import os
from pathlib import Path


def add_argument(parser) -> None:
    """The --no-compile-cache flag of a command."""
    parser.add_argument("--no-compile-cache", action="store_true",
                        help="do not use JAX's persistent compilation cache (<cache>/jax; also off with "
                             "TSFM_JAX_NO_CACHE=1)")


def enable(args=None) -> Path | None:
    """Turn the cache on (before anything is compiled); returns its folder, or None when it
    is off or the user's own JAX setting is kept."""
    if args is not None and getattr(args, "no_compile_cache", False):
        return None
    if os.environ.get("TSFM_JAX_NO_CACHE", "") not in ("", "0") or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    import jax

    if jax.config.jax_compilation_cache_dir:
        return None
    folder = Path(os.environ.get("TSFM_JAX_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "tsfm_jax")) / "jax"
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # every executable: the refinement's many small ones add up (its big ones are minutes)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return folder
