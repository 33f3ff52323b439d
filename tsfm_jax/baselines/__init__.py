"""Baselines the paper compares against: ref. [30]'s H-infinity T-S sliding mode design
(reconstructed) and the passive suspension."""

from .hinf import HinfDesign as HinfDesign, hinf_norm as hinf_norm, hinf_pdc as hinf_pdc
