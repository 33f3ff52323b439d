"""The environment of a process a test starts (a notebook kernel, a `tsfm-jax` command)."""

import os


def child_env(env=None) -> dict:
    """`env` (default: this process's environment) with JAX's persistent compilation cache
    in the test run's shared folder (conftest's `_child_compile_cache`); a
    JAX_COMPILATION_CACHE_DIR already there (the user's) is kept, and nothing is added when
    the shared cache is off (TSFM_JAX_TEST_CHILD_CACHE=0)."""
    env = dict(os.environ if env is None else env)
    where = os.environ.get("TSFM_JAX_TEST_CHILD_CACHE_DIR")
    if where and os.environ.get("TSFM_JAX_TEST_CHILD_CACHE", "1") != "0" and not env.get("JAX_COMPILATION_CACHE_DIR"):
        env["JAX_COMPILATION_CACHE_DIR"] = where
        # every executable but the tiniest (their write would cost about what it saves)
        env.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.1")
    return env
