"""tsfm_jax: T-S fuzzy output tracking by sliding mode control with H2 LMIs and
generalized partial eigenstructure assignment (Soltanian et al., IEEE Access 12, 2024).

float64 is enabled at import: the LMI certificates and the closed-loop comparisons
against SciPy are meaningless in float32.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from .fuzzy import (  # noqa: E402
    Channel as Channel,
    TSModel as TSModel,
    normalized_memberships as normalized_memberships,
    sector_weights as sector_weights,
)

__version__ = "0.1.0"
