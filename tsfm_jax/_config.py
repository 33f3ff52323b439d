"""The package's JAX configuration (float64, one CPU device per core: `tsfm_jax._cores`,
XLA's faster-compiling CPU emitters: `tsfm_jax._compiler`), applied whenever JAX is in
use, without importing JAX at `import tsfm_jax`.

`import tsfm_jax` stays free of JAX (and cvxpy), so that the `tsfm-jax` command parses its
arguments and prints `--help` in a fraction of a second. The configuration must still hold
before the first JAX array exists, whoever imports JAX first (a tsfm_jax module, the user's
own code, a notebook). So `install()`, called by `tsfm_jax/__init__.py`:

- configures JAX at once when it is already imported;
- otherwise puts a finder at the front of `sys.meta_path` that, for the top-level name
  "jax" only, finds JAX's own spec and runs `configure` right after JAX's `__init__` has
  executed (a post-import hook), then leaves `sys.meta_path`.

Either way `jax_enable_x64` is on before any tsfm_jax code or user code can make an array:
the LMI certificates and the comparisons against SciPy are meaningless in float32.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.util
import sys

from . import _compiler, _cores


def configure(jax=None) -> None:
    """float64 on, the CPU device count of `tsfm_jax._cores` (a no-op once JAX's backends
    run) and the compiler flag of `tsfm_jax._compiler` (once they run, it reaches only the
    processes started from this one)."""
    if jax is None:
        import jax
    jax.config.update("jax_enable_x64", True)
    _cores.configure()
    _compiler.configure()


class _ConfigureAfterJax(importlib.abc.MetaPathFinder):
    """Finds nothing itself: for "jax" it returns JAX's own spec with `configure` chained
    after the module's execution (module docstring)."""

    def find_spec(self, name, path=None, target=None):
        if name != "jax":
            return None
        with contextlib.suppress(ValueError):
            sys.meta_path.remove(self)  # once only, and no recursion into ourselves
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        execute = spec.loader.exec_module

        def exec_module(module):
            execute(module)
            configure(module)

        spec.loader.exec_module = exec_module  # this spec's own loader instance
        return spec


def install() -> None:
    """Configure JAX now if it is imported, else when it is (module docstring). The
    environment's device count and compile switch are checked here already (ValueError
    naming the variable)."""
    _cores.from_environment()
    _compiler.from_environment()
    if "jax" in sys.modules:
        configure(sys.modules["jax"])
    elif not any(isinstance(f, _ConfigureAfterJax) for f in sys.meta_path):
        sys.meta_path.insert(0, _ConfigureAfterJax())
