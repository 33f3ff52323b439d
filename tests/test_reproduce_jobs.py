"""`reproduce`'s second process (tsfm_jax/reproduce/_side.py): a bad `jobs` is refused before
anything runs, and a failure in the second process reaches the caller with its traceback
and its progress lines (the full two-process run is tests/test_reproduce.py's)."""

import time

import pytest

from tsfm_jax.cli import main
from tsfm_jax.reproduce import reproduce
from tsfm_jax.reproduce._side import SideProcess


@pytest.mark.parametrize("bad", [0, -1, 1.5, "two", True])
def test_bad_jobs_is_refused_before_any_stage(tmp_path, bad):
    with pytest.raises(ValueError, match="jobs"):
        reproduce(tmp_path / "run", quick=True, jobs=bad, quiet=True)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("bad", ["0", "two"])
def test_bad_jobs_on_the_command_line(tmp_path, capsys, bad):
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "--quick", "--jobs", bad, "--out", str(tmp_path / "r")])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--jobs" in err and repr(bad) in err
    assert not (tmp_path / "r").exists()


def test_a_failure_in_the_second_process_reaches_the_caller(tmp_path):
    # example 1 cannot make its folder (a file is in the way): it raises in the second process
    (tmp_path / "example1").write_text("in the way")
    lines = []
    side = SideProcess(tmp_path, True, time.time(), lines.append).start()
    side.design_ready(None)
    with pytest.raises(RuntimeError, match="example 1 failed in the second process") as e:
        side.result()
    assert "FileExistsError" in str(e.value) or "NotADirectoryError" in str(e.value)
    # its progress lines came through, counted from the caller's clock
    assert any(line.endswith("] example 1") for line in lines), lines
    assert any("example 1: failed in" in line for line in lines), lines
    assert not side._proc.is_alive()
