"""tsfm_jax: T-S fuzzy output tracking by sliding mode control with H2 LMIs and
generalized partial eigenstructure assignment (Soltanian et al., IEEE Access 12, 2024).

`import tsfm_jax as tj` gives the user's vocabulary (the names of `__all__`, listed in
docs/api.md): tj.design, tj.simulate, tj.sweep, tj.refine; the records tj.Design,
tj.Specification, tj.SimConfig, tj.SimResult, tj.Status; the solver and law objects; the
plant contract and the plants. The layers below (docs/ARCHITECTURE.md) stay importable by
their paths (`from tsfm_jax.synthesis import certify_gains`); no layer shares a name with a
function here (`tj.design` is the function of the package `tsfm_jax.synthesis`, `tj.refine`
that of `tsfm_jax.refinement`).

float64 is enabled for JAX whenever tsfm_jax is imported: at once if JAX is already
imported, else the moment JAX is (`tsfm_jax._config`): the LMI certificates and the
closed-loop comparisons against SciPy are meaningless in float32. JAX gets one CPU device
per usable core at the same moment (`TSFM_JAX_CPU_DEVICES=N` chooses N, 1 turns it off),
so batched closed loops run on every core: see `tsfm_jax._cores`.

`import tsfm_jax` itself imports neither JAX nor cvxpy: every name below is loaded on first
access (PEP 562), so that the `tsfm-jax` command parses its arguments without them.
"""

from __future__ import annotations

import importlib as _importlib
from typing import TYPE_CHECKING

from . import _config

_config.install()

__version__ = "0.1.0"


#: public name -> the module that defines it (loaded on first access)
_EXPORTS: dict[str, str] = {
    # functions
    "design": "tsfm_jax.synthesis",
    "simulate": "tsfm_jax.sim",
    "sweep": "tsfm_jax.sim",
    "make_config": "tsfm_jax.sim",
    "metrics": "tsfm_jax.sim",
    "sample_load_cases": "tsfm_jax.sim",
    "refine": "tsfm_jax.refinement",
    "tune": "tsfm_jax.refinement",
    # records
    "Design": "tsfm_jax.synthesis",
    "Specification": "tsfm_jax.synthesis",
    "SimConfig": "tsfm_jax.sim",
    "SimResult": "tsfm_jax.core",
    "Status": "tsfm_jax.core",
    # solver objects (synthesis/solver.py)
    "AbstractSDPSolver": "tsfm_jax.synthesis",
    "Auto": "tsfm_jax.synthesis",
    "Clarabel": "tsfm_jax.synthesis",
    "SCS": "tsfm_jax.synthesis",
    "IPM": "tsfm_jax.synthesis",
    # law objects (control/)
    "AbstractLaw": "tsfm_jax.control",
    "PDC": "tsfm_jax.control",
    "SlidingMode": "tsfm_jax.control",
    "Tracking": "tsfm_jax.control",
    "AbstractSwitch": "tsfm_jax.control",
    "BoundaryLayer": "tsfm_jax.control",
    "ExactSwitch": "tsfm_jax.control",
    "AbstractGain": "tsfm_jax.control",
    "LemmaOneGain": "tsfm_jax.control",
    "AbstractMixing": "tsfm_jax.control",
    "PerRule": "tsfm_jax.control",
    "Blended": "tsfm_jax.control",
    # the plant contract (docs/OWN_PLANT.md) and the plants
    "AbstractPlant": "tsfm_jax.plants",
    "Parameter": "tsfm_jax.plants",
    "param": "tsfm_jax.plants",
    "Premise": "tsfm_jax.fuzzy",
    "SectorSpec": "tsfm_jax.fuzzy",
    "Channel": "tsfm_jax.fuzzy",
    "TSModel": "tsfm_jax.fuzzy",
    "ChainGenerator": "tsfm_jax.core",
    "Sinusoid": "tsfm_jax.core",
    "InitialSet": "tsfm_jax.core",
    "HalfCar": "tsfm_jax.plants",
    "MassSpring": "tsfm_jax.plants",
    "InvertedPendulum": "tsfm_jax.plants",
}

__all__ = list(_EXPORTS)

if TYPE_CHECKING:  # the same names, for type checkers and editors
    from .control import (
        PDC as PDC,
        AbstractGain as AbstractGain,
        AbstractLaw as AbstractLaw,
        AbstractMixing as AbstractMixing,
        AbstractSwitch as AbstractSwitch,
        Blended as Blended,
        BoundaryLayer as BoundaryLayer,
        ExactSwitch as ExactSwitch,
        LemmaOneGain as LemmaOneGain,
        PerRule as PerRule,
        SlidingMode as SlidingMode,
        Tracking as Tracking,
    )
    from .core import (
        ChainGenerator as ChainGenerator,
        InitialSet as InitialSet,
        SimResult as SimResult,
        Sinusoid as Sinusoid,
        Status as Status,
    )
    from .fuzzy import Channel as Channel, Premise as Premise, SectorSpec as SectorSpec, TSModel as TSModel
    from .plants import (
        AbstractPlant as AbstractPlant,
        HalfCar as HalfCar,
        InvertedPendulum as InvertedPendulum,
        MassSpring as MassSpring,
        Parameter as Parameter,
        param as param,
    )
    from .refinement import refine as refine, tune as tune
    from .sim import (
        SimConfig as SimConfig,
        make_config as make_config,
        metrics as metrics,
        sample_load_cases as sample_load_cases,
        simulate as simulate,
        sweep as sweep,
    )
    from .synthesis import (
        IPM as IPM,
        SCS as SCS,
        AbstractSDPSolver as AbstractSDPSolver,
        Auto as Auto,
        Clarabel as Clarabel,
        Design as Design,
        Specification as Specification,
        design as design,
    )


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value  # later accesses skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
