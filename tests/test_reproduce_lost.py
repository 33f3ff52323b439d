"""`reproduce` in two processes when the second one dies without a result (killed,
crashed): the first process's results are kept, the lost stages (example 1, the peak stage)
run again in the first process, and summary.json and REPORT.md say so. The stages are
stand-ins here (the real run is tests/test_reproduce.py's); the real `SideProcess` is killed
to check what it raises."""

import json
import time

import pytest

from tsfm_jax.reproduce import _side, example1, example2, example2_peak, run
from tsfm_jax.reproduce._side import SideProcess, SideProcessLost


def test_a_killed_second_process_raises_side_process_lost(tmp_path):
    side = SideProcess(tmp_path, True, time.time(), None).start()
    side._proc.kill()
    with pytest.raises(SideProcessLost, match="ended without a result"):
        side.result()
    assert not side._proc.is_alive()


class _Lost:
    """A second process that ends without a result."""

    def __init__(self, *a, **k):
        self.ready = []

    def start(self):
        return self

    def design_ready(self, seconds):
        self.ready.append(seconds)

    def result(self):
        raise SideProcessLost("reproduce: the second process (example 1 and the peak stage) ended without a "
                              "result (exit code -9)")

    def stop(self):
        raise AssertionError("stop() is for a failure of the first process")


def test_the_lost_stages_run_again_in_the_first_process(tmp_path, monkeypatch):
    ran = []

    def ex1(out, quick, say):
        ran.append("example1")
        return {"figures": ["example1/a.png"], "seconds": 1.0}

    def ex2(out, quick, say, on_design=None):
        ran.append("example2")
        if on_design is not None:
            on_design(2.0)
        return {"figures": ["example2/b.png"], "seconds": 2.0, "design_seconds": 2.0}

    def peak(out, quick, say, h2=None):
        ran.append("peak")
        return {"holds": True, "h2": h2}

    monkeypatch.setattr(_side, "SideProcess", _Lost)
    monkeypatch.setattr(example1, "run", ex1)
    monkeypatch.setattr(example2, "run", ex2)
    monkeypatch.setattr(example2, "h2_design", lambda out, seconds: {"seconds": seconds})
    monkeypatch.setattr(example2_peak, "run", peak)
    monkeypatch.setattr(run.report, "render", lambda s: "REPORT " + " ".join(run.report.processes_note(s)))
    lines = []
    s = run.reproduce(tmp_path / "r", quick=True, refine=False, jobs=2, progress=lines.append)
    assert ran == ["example2", "example1", "peak"]  # this process's stage first, then the lost ones
    assert s["jobs"] == 2 and "exit code -9" in s["second_process"] and "run again" in s["second_process"]
    assert s["example1"]["figures"] == ["example1/a.png"] and s["example2_peak"] == {"holds": True,
                                                                                     "h2": {"seconds": 2.0}}
    assert s["figures"] == ["example1/a.png", "example2/b.png"]
    assert set(s["timings"]) >= {"example1", "example2", "example2_peak", "total"}
    saved = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert saved["second_process"] == s["second_process"]
    assert "exit code -9" in (tmp_path / "r" / "REPORT.md").read_text()
    assert any("run again in the first process" in line for line in lines), lines


def test_the_report_says_the_second_process_did_not_finish():
    from tsfm_jax.reproduce.report import processes_note

    lost = "reproduce: the second process ... ended without a result (exit code -9); its stages ... run again"
    both = " ".join(processes_note({"jobs": 2, "cpu_seconds": 3.0}))
    assert "ran beside example 2" in both and "both processes: 3.0 s" in both
    text = " ".join(processes_note({"jobs": 2, "cpu_seconds": 3.0, "second_process": lost}))
    assert "did not finish" in text and "exit code -9" in text and "ran beside" not in text
    assert processes_note({"jobs": 1, "second_process": lost}) == []
