"""Shared checks of the bad-input contract: an error is one line naming the argument, raised
before any SDP is built or solved."""

from __future__ import annotations

import cvxpy as cp
import pytest

from tsfm_jax.synthesis import DesignProblem


def no_solve(monkeypatch) -> None:
    """Make building or solving any SDP fail the test."""
    monkeypatch.setattr(cp.Problem, "solve", lambda *a, **k: pytest.fail("solved an SDP"))
    monkeypatch.setattr(DesignProblem, "_build", lambda self, *a: pytest.fail("built an SDP"))


def one_line_error_before_any_solve(make, match: str, monkeypatch) -> None:
    """make() raises ValueError matching `match`, in one line, with no SDP built or solved."""
    no_solve(monkeypatch)
    with pytest.raises(ValueError, match=match) as e:
        make()
    assert "\n" not in str(e.value)
