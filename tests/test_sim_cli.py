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
    (["--width", "0"], "--width"), (["--cases", "0"], "--cases"), (["--horizon", "-1"], "--horizon"),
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


def test_sweep_two_designs_writes_metrics_and_resumes(tmp_path, capsys):
    """`sweep` with two designs (a lambda sweep) over 3 load cases in chunks of 2: the
    per-case metrics are those of a direct simulation of the same cases with each design;
    run again on the same --dir it loads the chunks and writes the same numbers."""
    from tsfm_jax.control import make_law
    from tsfm_jax.plants import HalfCar
    from tsfm_jax.sim import make_config, metrics, sample_load_cases, simulate

    files, designs = [], []
    for lam in (-10.0, -14.0):
        d = placement_design(HalfCar().ts_model(), lam)
        p = tmp_path / f"d{int(-lam)}.json"
        p.write_text(json.dumps({k: np.asarray(v).tolist() for k, v in d.items()}))
        files.append(p)
        designs.append(d)
    out, chunks = tmp_path / "sweep.json", tmp_path / "chunks"
    argv = ["sweep", "half-car", "--design", str(files[0]), "--design", str(files[1]), "--cases", "3", "--chunk", "2",
            "--seed", "4", "--horizon", "0.5", "--n-save", "26", "--dir", str(chunks), "--out", str(out)]
    assert main(argv) == 0
    first = json.loads(out.read_text())
    assert [r["lam"] for r in first["designs"]] == [-10.0, -14.0]
    cases = sample_load_cases(HalfCar(), 3, seed=4)
    for r, d in zip(first["designs"], designs, strict=True):
        assert r["status"] == ["ok"] * 3
        # the CLI runs eq. (24), the per-rule switch (mixing "rule")
        m = metrics(simulate(cases, make_law("smc", d), make_config(0.5, n_save=26)), cases)
        for k in ("rms_heave", "rms_pitch", "max_force_ratio"):
            np.testing.assert_allclose(r["metrics"][k], np.asarray(m[k]), rtol=1e-6, err_msg=k)
            assert r["summary"][k]["max"] == pytest.approx(float(np.max(m[k])), rel=1e-6)
    assert first["designs"][0]["metrics"]["rms_heave"] != first["designs"][1]["metrics"]["rms_heave"]
    assert sorted(p.name for p in (chunks / "design_000").glob("chunk_*.npz")) == ["chunk_00000.npz",
                                                                                   "chunk_00001.npz"]
    stamp = (chunks / "design_001" / "chunk_00001.npz").stat().st_mtime_ns
    assert main(argv) == 0  # resumes: every chunk is loaded, none rewritten
    assert (chunks / "design_001" / "chunk_00001.npz").stat().st_mtime_ns == stamp
    assert json.loads(out.read_text())["designs"] == first["designs"]
    capsys.readouterr()
