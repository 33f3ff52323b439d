"""docs/OWN_PLANT.md works as written: its code blocks are extracted and run in order (plant
file written from the guide, Python blocks executed, `tsfm-jax` commands run through the
CLI), with smaller batch sizes (quick mode)."""

import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from tsfm_jax.cli import main

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "OWN_PLANT.md"
#: quick mode: the guide's batch sizes, scaled down for CI
QUICK = [(r"--cases 4096", "--cases 8"), (r"--steps 40", "--steps 2"), (r"--cases 16", "--cases 2"),
         (r"--heldout-cases 64", "--heldout-cases 2"), (r"steps=3, cases=4, heldout_cases=8", "steps=2, cases=2, heldout_cases=2"),
         (r"plant\.sample\(64", "plant.sample(4")]


def blocks():
    """(language, code) of every fenced block, in document order."""
    return re.findall(r"```(\w+)\n(.*?)```", GUIDE.read_text(), flags=re.S)


def quick(code: str) -> str:
    for pat, rep in QUICK:
        code = re.sub(pat, rep, code)
    return code


def run_guide(tmp_path, monkeypatch, skip=()):
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "guide"}
    ran = {"python": 0, "bash": 0, "file": 0}
    for lang, code in blocks():
        code = quick(code)
        if any(s in code for s in skip):
            continue
        first = code.splitlines()[0]
        if lang == "python" and first.startswith("# file: "):
            (tmp_path / first[len("# file: "):].strip()).write_text(code)
            ran["file"] += 1
        elif lang == "python":
            exec(compile(code, str(GUIDE), "exec"), ns)  # noqa: S102 - the guide's own code
            ran["python"] += 1
        elif lang == "bash":
            for line in code.strip().splitlines():
                argv = shlex.split(line)
                assert argv[0] == "tsfm-jax", line
                assert main(argv[1:]) == 0, line
            ran["bash"] += 1
    return ns, ran


def test_guide_blocks_are_well_formed():
    langs = [lang for lang, _ in blocks()]
    assert set(langs) <= {"python", "bash"} and langs.count("bash") >= 4
    assert any(code.startswith("# file: my_pendulum.py") for _, code in blocks())


def test_guide_runs_in_quick_mode_without_refinement(tmp_path, monkeypatch):
    ns, ran = run_guide(tmp_path, monkeypatch, skip=("refine",))
    assert ran["file"] == 1 and ran["bash"] >= 3 and ran["python"] >= 3
    # the guide's plant file is the shipped inverted pendulum: same T-S model, same physics
    from tsfm_jax.plants import InvertedPendulum

    mine, ref = ns["MyPendulum"](), InvertedPendulum()
    for k in ("A", "B1", "B2", "C", "D"):
        np.testing.assert_allclose(mine.ts_model().numpy()[k], ref.ts_model().numpy()[k], rtol=1e-12, atol=0)
    x, u = np.array([0.2, -0.4]), np.array([7.0])
    np.testing.assert_allclose(mine.vector_field(1.2, x, u), ref.vector_field(1.2, x, u), rtol=1e-14)
    assert (tmp_path / "design.json").exists() and (tmp_path / "sim.npz").exists()
    assert (tmp_path / "track.json").exists() and (tmp_path / "sweep.npz").exists()


@pytest.mark.slow
def test_guide_runs_in_quick_mode_with_refinement(tmp_path, monkeypatch):
    ns, ran = run_guide(tmp_path, monkeypatch)
    assert (tmp_path / "refined.json").exists()
    assert ns["r"].certificate.after is not None
