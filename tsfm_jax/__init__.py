"""tsfm_jax: T-S fuzzy output tracking by sliding mode control with H2 LMIs and
generalized partial eigenstructure assignment (Soltanian et al., IEEE Access 12, 2024).

`import tsfm_jax as tj` gives the user's vocabulary (the names of `__all__`, listed in
docs/API.md): tj.design, tj.simulate, tj.sweep, tj.refine; the records tj.Design,
tj.Specification, tj.SimConfig, tj.SimResult, tj.Status; the plant contract and the plants.
The layers below (docs/ARCHITECTURE.md) stay importable by their paths
(`from tsfm_jax.design import certify_gains`).

float64 is enabled at import: the LMI certificates and the closed-loop comparisons
against SciPy are meaningless in float32.

JAX gets one CPU device per usable core at import (`TSFM_JAX_CPU_DEVICES=N` chooses N, 1
turns it off), so batched closed loops run on every core: see `tsfm_jax._cores`.

`import tsfm_jax` loads JAX and equinox only; the names that need cvxpy, diffrax or optax
(design, simulate, sweep, refine and their records) are imported on first use.
"""

import sys as _sys
import types as _types

import jax as _jax

from . import _cores

_jax.config.update("jax_enable_x64", True)
_cores.configure()


class _FlatFace(_types.ModuleType):
    """The top-level module: `tj.design` and `tj.refine` are the functions, although
    `tsfm_jax.design` and `tsfm_jax.refine` are also packages. Python binds a subpackage
    on its parent when it is first imported; that binding is skipped for these two names,
    so the function stays (reach the packages by `from tsfm_jax.design import ...`)."""

    def __setattr__(self, name, value):
        if name in _SHADOWED and isinstance(value, _types.ModuleType):
            return
        super().__setattr__(name, value)


#: top-level names that are a function here and a subpackage below
_SHADOWED = frozenset({"design", "refine"})
_sys.modules[__name__].__class__ = _FlatFace

# ---- light names (JAX + equinox): explicit re-exports -------------------------------------
from .core import (  # noqa: E402
    ChainGenerator as ChainGenerator,
    SimResult as SimResult,
    Sinusoid as Sinusoid,
    Status as Status,
)
from .fuzzy import (  # noqa: E402
    Channel as Channel,
    Premise as Premise,
    SectorSpec as SectorSpec,
    TSModel as TSModel,
)
from .plants import (  # noqa: E402
    AbstractPlant as AbstractPlant,
    HalfCar as HalfCar,
    InvertedPendulum as InvertedPendulum,
    MassSpring as MassSpring,
    Parameter as Parameter,
)

# ---- heavy names (cvxpy, diffrax, optax): imported on first use --------------------------
#: name -> (module, attribute)
_LAZY = {
    "design": ("tsfm_jax.design", "design"),
    "Design": ("tsfm_jax.design", "Design"),
    "Specification": ("tsfm_jax.design", "Specification"),
    "simulate": ("tsfm_jax.sim", "simulate"),
    "sweep": ("tsfm_jax.sim", "sweep"),
    "SimConfig": ("tsfm_jax.sim", "SimConfig"),
    "refine": ("tsfm_jax.refine", "refine"),
    # ---- solver and law classes: the solver objects (design/solver.py) and the law objects
    # (control/) join here, as "Name": ("tsfm_jax.design", "Name") rows, and in __all__ and
    # docs/API.md ------------------------------------------------------------------------
}

__all__ = [
    # functions
    "design",
    "simulate",
    "sweep",
    "refine",
    # records
    "Design",
    "Specification",
    "SimConfig",
    "SimResult",
    "Status",
    # the plant contract (docs/OWN_PLANT.md) and the plants
    "AbstractPlant",
    "Parameter",
    "Premise",
    "SectorSpec",
    "Channel",
    "TSModel",
    "ChainGenerator",
    "Sinusoid",
    "HalfCar",
    "MassSpring",
    "InvertedPendulum",
    # ---- solver and law classes (added with their lazy rows above) ----
]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value  # later look-ups skip this function
        return value
    raise AttributeError(f"module 'tsfm_jax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.1.0"
