"""`tsfm-jax reproduce`: both examples of the paper, the baselines, what the paper did not
do, the figures, summary.json and REPORT.md (see README "What reproduce writes")."""

from .run import reproduce as reproduce

__all__ = ["reproduce"]
