"""tsfm_jax: T-S fuzzy output tracking by sliding mode control with H2 LMIs and
generalized partial eigenstructure assignment (Soltanian et al., IEEE Access 12, 2024).

float64 is enabled for JAX whenever tsfm_jax is imported: at once if JAX is already
imported, else the moment JAX is (`tsfm_jax._config`): the LMI certificates and the
closed-loop comparisons against SciPy are meaningless in float32.

JAX gets one CPU device per usable core at the same moment (`TSFM_JAX_CPU_DEVICES=N`
chooses N, 1 turns it off), so batched closed loops run on every core: see `tsfm_jax._cores`.

`import tsfm_jax` itself imports neither JAX nor cvxpy: the names below are loaded on first
access (PEP 562), so that the `tsfm-jax` command parses its arguments without them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from . import _config

_config.install()

__version__ = "0.1.0"

#: public name -> the module that defines it (loaded on first access)
_EXPORTS: dict[str, str] = {
    "Channel": ".fuzzy",
    "TSModel": ".fuzzy",
    "normalized_memberships": ".fuzzy",
    "sector_weights": ".fuzzy",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # the same names, for type checkers and editors
    from .fuzzy import (
        Channel as Channel,
        TSModel as TSModel,
        normalized_memberships as normalized_memberships,
        sector_weights as sector_weights,
    )


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # later accesses skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
