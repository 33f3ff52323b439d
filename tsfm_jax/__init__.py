"""tsfm_jax: T-S fuzzy output tracking by sliding mode control with H2 LMIs and
generalized partial eigenstructure assignment (Soltanian et al., IEEE Access 12, 2024).

float64 is enabled at import: the LMI certificates and the closed-loop comparisons
against SciPy are meaningless in float32.

JAX gets one CPU device per usable core at import (`TSFM_JAX_CPU_DEVICES=N` chooses N, 1
turns it off), so batched closed loops run on every core: see `tsfm_jax._cores`.
"""

import jax as _jax

from . import _cores

_jax.config.update("jax_enable_x64", True)
_cores.configure()

from .fuzzy import (  # noqa: E402
    Channel as Channel,
    TSModel as TSModel,
    normalized_memberships as normalized_memberships,
    sector_weights as sector_weights,
)

__version__ = "0.1.0"
