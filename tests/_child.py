"""The environment of a process a test starts (a notebook kernel, a `tsfm-jax` command)."""

import os


def child_cache_env() -> dict:
    """The variables that put a started process's JAX persistent compilation cache in the
    test run's shared folder (conftest's `_child_compile_cache`, which names it in
    TSFM_JAX_TEST_CHILD_CACHE_DIR): none when the shared cache is off, or when this
    process's environment already has a JAX_COMPILATION_CACHE_DIR (the user's, kept)."""
    where = os.environ.get("TSFM_JAX_TEST_CHILD_CACHE_DIR")
    if not where or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return {}
    # every executable but the tiniest (their write would cost about what it saves)
    return {"JAX_COMPILATION_CACHE_DIR": where,
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": os.environ.get("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS",
                                                                         "0.1")}
