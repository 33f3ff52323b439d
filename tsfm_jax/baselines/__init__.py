"""Baselines the paper compares against: ref. [30]'s H-infinity T-S sliding mode design
(reconstructed: `hinf_pdc` gains + `IntegralAdaptiveSMC` law) and the passive suspension
(`passive_law`: u = 0)."""

from .hinf import HinfDesign as HinfDesign, hinf_norm as hinf_norm, hinf_pdc as hinf_pdc
from .passive import passive_law as passive_law
from .ref30_smc import (
    IntegralAdaptiveSMC as IntegralAdaptiveSMC,
    IntegralAdaptiveTables as IntegralAdaptiveTables,
)
