"""The exception raised when a solver returns no usable point."""

from __future__ import annotations


class DesignError(RuntimeError):
    """A design or analysis SDP ended infeasible, unbounded or without a solution.

    Attributes: `status` (the cvxpy status string), `spec` (a human-readable statement of
    the specification that was being solved, e.g. "channel z2 bounded by 2.5891").
    """

    def __init__(self, message: str, status: str = "", spec: str = ""):
        super().__init__(message)
        self.status = status
        self.spec = spec
