"""The collector thresholds of the package's processes (tsfm_jax/_gc.py): set by
`configure`, kept with TSFM_JAX_GC=0, a bad value a clear error, and set by the command
line before a command runs."""

import gc
from pathlib import Path

import pytest

from tsfm_jax import _gc
from tsfm_jax.cli import main


@pytest.fixture
def thresholds():
    before = gc.get_threshold()
    gc.set_threshold(700, 10, 10)  # Python's defaults, whatever conftest set
    yield
    gc.set_threshold(*before)


def test_configure_sets_the_thresholds_unless_turned_off(thresholds, monkeypatch):
    monkeypatch.delenv(_gc.ENV, raising=False)
    assert _gc.configure() == _gc.THRESHOLDS and gc.get_threshold() == _gc.THRESHOLDS
    gc.set_threshold(700, 10, 10)
    monkeypatch.setenv(_gc.ENV, "0")
    assert _gc.configure() is None and gc.get_threshold() == (700, 10, 10)
    monkeypatch.setenv(_gc.ENV, "1")
    assert _gc.configure() == _gc.THRESHOLDS


@pytest.mark.parametrize("bad", ["yes", "2", "-1"])
def test_a_bad_value_names_the_variable(thresholds, monkeypatch, bad):
    monkeypatch.setenv(_gc.ENV, bad)
    with pytest.raises(ValueError, match=f"TSFM_JAX_GC.*{bad!r}"):
        _gc.configure()
    assert gc.get_threshold() == (700, 10, 10)


def test_the_command_line_sets_them_before_the_command(thresholds, monkeypatch, capsys, tmp_path):
    monkeypatch.delenv(_gc.ENV, raising=False)
    # a command that fails at once (a missing file) after the thresholds are set
    assert main(["plot", str(tmp_path / "missing.npz"), "--metric", "x", "--out", str(tmp_path / "f.png")]) == 2
    assert gc.get_threshold() == _gc.THRESHOLDS
    capsys.readouterr()
    gc.set_threshold(700, 10, 10)
    monkeypatch.setenv(_gc.ENV, "maybe")
    assert main(["plot", str(tmp_path / "missing.npz"), "--metric", "x", "--out", str(tmp_path / "f.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tsfm-jax plot: error: TSFM_JAX_GC") and len(err.splitlines()) == 1, err
    assert gc.get_threshold() == (700, 10, 10)


def test_the_usage_page_quotes_the_thresholds():
    """docs/usage.md gives the one line a user's own process can run: the same numbers."""
    usage = (Path(__file__).resolve().parents[1] / "docs" / "usage.md").read_text()
    assert f"gc.set_threshold({', '.join(f'{v:_}' for v in _gc.THRESHOLDS)})" in usage
