"""tsfm_jax._progress: bars on a terminal only, silent in CI and when quiet; stage lines
with elapsed times."""

import io
import sys

import pytest

from tsfm_jax import _progress


@pytest.fixture
def tty(monkeypatch):
    def set_tty(flag: bool):
        monkeypatch.setattr(_progress, "_tty", lambda: flag)
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("TSFM_QUIET", raising=False)
    return set_tty


def test_enabled_decision(tty, monkeypatch):
    tty(True)
    assert _progress.enabled() and _progress.enabled(False) and not _progress.enabled(True)
    tty(False)
    assert not _progress.enabled() and _progress.enabled(False)  # explicit request wins off a terminal
    tty(True)
    for v, on in (("true", False), ("1", False), ("0", True), ("", True), ("false", True)):
        monkeypatch.setenv("CI", v)
        assert _progress.enabled() is on and _progress.enabled(False) is on
    monkeypatch.delenv("CI")
    monkeypatch.setenv("TSFM_QUIET", "1")
    assert not _progress.enabled(False)


def test_bar_is_disabled_off_a_terminal_and_counts_on_one(tty, monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    tty(False)
    b = _progress.bar(range(3), desc="x")
    assert b.disable and list(b) == [0, 1, 2]
    tty(True)
    b = _progress.bar(total=5, desc="lambda sweep", file=err)
    b.update(2)
    assert not b.disable and b.n == 2
    b.close()
    assert "lambda sweep" in err.getvalue()


def test_stages_report_elapsed_and_durations():
    lines = []
    st = _progress.stages(lines.append)
    with st("designs"):
        pass
    with pytest.raises(RuntimeError), st("broken"):
        raise RuntimeError("x")
    assert lines[0].endswith("designs") and lines[0].startswith("[") and " s] " in lines[0]
    assert "designs: done in" in lines[1] and "broken: failed in" in lines[3]
    assert set(st.seconds) == {"designs", "broken"} and all(v >= 0 for v in st.seconds.values())
    quiet = []
    st = _progress.stages(quiet.append, quiet=True)
    with st("a"):
        pass
    assert quiet == [] and "a" in st.seconds


def test_design_reports_its_stages_only_when_asked(tty, capsys):
    import numpy as np

    from tsfm_jax.synthesis import Specification, design

    # one rule, a double integrator: cheap to solve, certified
    model = {"A": np.array([[[0.0, 1.0], [0.0, 0.0]]]), "B1": np.array([[[0.0], [1.0]]]),
             "B2": np.array([[[0.0], [1.0]]]), "C": np.array([[[1.0, 0.0], [0.0, 0.0]]]),
             "D": np.array([[[0.0], [1.0]]])}
    tty(False)
    d = design(model, -2.0)  # the library default: silent
    assert d.verified and capsys.readouterr().out == ""
    design(model, -2.0, progress=None)  # terminal only: not a terminal here
    assert capsys.readouterr().out == ""
    tty(True)
    design(model, -2.0, Specification(lmi_surfaces=False), progress=None)
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("[")]
    assert any("design: build the LMIs" in ln for ln in lines)
    assert any("design: solve at lambda = -2 (clarabel" in ln for ln in lines)
    assert any("certificate done" in ln and ln.endswith("verified") for ln in lines)
    design(model, -2.0, progress=False)
    assert capsys.readouterr().out == ""
