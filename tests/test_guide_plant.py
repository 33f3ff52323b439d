"""A second plant file, written from docs/OWN_PLANT.md alone (tests/data/guide_plant.py:
a torque-driven pendulum whose second premise depends on a parameter only), through the
command line: design, simulate, tracking, sweep (fast) and refine (slow)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tsfm_jax.cli import main

FILE = Path(__file__).parent / "data" / "guide_plant.py"
SPEC = f"{FILE}:TorquePendulum"


def _plant():
    from tsfm_jax.cli._common import make_plant

    return make_plant(SPEC)


def test_guide_plant_model_is_exact_and_matches_hand_algebra():
    p = _plant()
    rep = p.check_model(n_points=10_000)
    assert rep["matrices_max_rel_error"] < 1e-12 and rep["vector_field_max_rel_error"] < 1e-10
    b1, b2 = p.sector_model().bounds
    # sinc on |theta| <= 0.8: [sin(0.8)/0.8, 1]; 1/m on [0.8, 1.2]: [1/1.2, 1/0.8]
    assert b1.lo <= math.sin(0.8) / 0.8 < b1.lo + 1e-8 and 1.0 <= b1.hi < 1.0 + 1e-8
    assert b2.lo <= 1 / 1.2 < b2.lo + 1e-8 and 1 / 0.8 <= b2.hi < 1 / 0.8 + 1e-8


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    d = tmp_path_factory.mktemp("gp")
    assert main(["design", SPEC, "--out", str(d / "design.json")]) == 0
    return d


def test_design_simulate_track_sweep_from_the_command_line(designed):
    d = designed
    des = json.loads((d / "design.json").read_text())
    assert des["verified"] and des["lam"] == -3.0 and des["gamma"]["effort"] <= 1.0 + 1e-6
    assert main(["simulate", SPEC, "--design", str(d / "design.json"), "--cases", "3", "--quiet",
                 "--out", str(d / "s.json")]) == 0
    s = json.loads((d / "s.json").read_text())
    assert s["status"] == ["ok"] * 3 and not any(s["left_region"]) and s["horizon"] == 4.0
    with np.load(d / "s.npz") as f:
        assert f["x"].shape[0] == 3 and abs(f["x"][0, -1, 0]) < 1e-2  # regulated to 0
    assert main(["simulate", SPEC, "--design", str(d / "design.json"), "--law", "tracking", "--param", "m=1.1",
                 "--quiet", "--out", str(d / "t.json")]) == 0
    with np.load(d / "t.npz") as f:
        t, th = f["t"], f["x"][0, :, 0]
        assert np.max(np.abs(th - 0.2 * np.sin(t))[t >= 2.0]) < 1e-2
    assert main(["sweep", SPEC, "--design", str(d / "design.json"), "--cases", "4", "--quiet",
                 "--out", str(d / "w.json")]) == 0
    w = json.loads((d / "w.json").read_text())["designs"][0]
    assert w["status_counts"] == {"ok": 4} and w["left_region_cases"] == 0


@pytest.mark.slow
def test_refine_from_the_command_line(designed):
    d = designed
    assert main(["refine", SPEC, "--design", str(d / "design.json"), "--steps", "2", "--cases", "2",
                 "--heldout-cases", "2", "--quiet", "--out", str(d / "r.json")]) == 0
    r = json.loads((d / "r.json").read_text())
    assert r["heldout"]["n"] == 2 and r["refine"]["certificate"]["after"] is not None
