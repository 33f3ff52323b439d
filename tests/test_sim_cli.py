"""`tsfm-jax simulate` / `tsfm-jax sweep`: argument validation and the output files."""

import json

import numpy as np
import pytest

from tsfm_jax.cli import main
from tsfm_jax.control import placement_design
from tsfm_jax.plants import MassSpring


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    d = placement_design(MassSpring().ts_model(), -10.0)
    p = tmp_path_factory.mktemp("d") / "design.json"
    p.write_text(json.dumps({k: np.asarray(v).tolist() for k, v in d.items()}))
    return p


def test_simulate_writes_json(tmp_path, design_file):
    out = tmp_path / "sim.json"
    rc = main(["simulate", "mass-spring", "--design", str(design_file), "--law", "tracking", "--horizon", "2",
               "--n-save", "11", "--out", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["status"] == ["ok"] and "tracking_ise" in d["metrics"][0]
    assert d["trajectories"] == "sim.npz" and "x" not in d  # trajectories live in the .npz
    with np.load(tmp_path / "sim.npz") as f:
        assert f["x"].shape == (1, 11, 4) and f["u"].shape == (1, 11, 1) and f["t"].shape == (11,)
        assert f["status"].tolist() == [0]


@pytest.mark.parametrize("argv,name", [
    (["--eps", "0"], "--eps"), (["--cases", "0"], "--cases"), (["--horizon", "-1"], "--horizon"),
    (["--n-save", "1"], "--n-save"), (["--param", "k"], "--param"), (["--param", "nope=1"], "--param"),
])
def test_simulate_validates(tmp_path, design_file, capsys, argv, name):
    rc = main(["simulate", "mass-spring", "--design", str(design_file), "--out", str(tmp_path / "s.json"), *argv])
    assert rc == 2
    assert name in capsys.readouterr().err


def test_simulate_missing_design(tmp_path, capsys):
    rc = main(["simulate", "half-car", "--design", str(tmp_path / "nope.json")])
    assert rc == 2 and "--design" in capsys.readouterr().err


def test_sweep_wrong_design_for_model(tmp_path, design_file, capsys):
    rc = main(["sweep", "half-car", "--design", str(design_file), "--cases", "2", "--out", str(tmp_path / "w.json")])
    assert rc == 2 and "--design" in capsys.readouterr().err
