"""`plot.read_sweep`, `plot.sweep_heatmap` on a file and `tsfm-jax plot`, on a tiny sweep
written by `tsfm-jax sweep`: the panels are the per-case values of the sweep's JSON,
binned by hand."""

import json

import numpy as np
import pytest
from matplotlib.collections import QuadMesh

from tsfm_jax import plot
from tsfm_jax.cli import main
from tsfm_jax.control import placement_design
from tsfm_jax.plants import HalfCar


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    argv = ["sweep", "half-car", "--cases", "6", "--seed", "1", "--horizon", "0.3", "--n-save", "16",
            "--out", str(tmp / "sweep.json"), "--quiet"]
    for lam in (-10.0, -14.0):
        d = placement_design(HalfCar().ts_model(), lam)
        p = tmp / f"d{int(-lam)}.json"
        p.write_text(json.dumps({k: np.asarray(v).tolist() for k, v in d.items()}))
        argv += ["--design", str(p)]
    assert main(argv) == 0
    return tmp / "sweep.json"


def _cells(fig, k: int) -> np.ndarray:
    mesh = [c for c in fig.axes[k].collections if isinstance(c, QuadMesh)][0]
    return np.ma.filled(mesh.get_array(), np.nan)


def test_read_sweep_is_the_json(sweep_file):
    doc = json.loads(sweep_file.read_text())
    summaries, params = plot.read_sweep(sweep_file)
    assert list(summaries) == ["lam = -10", "lam = -14"]
    assert {"ms", "muf", "mur"} <= set(params) and all(v.shape == (6,) for v in params.values())
    for (_, s), r in zip(summaries.items(), doc["designs"], strict=True):
        for k, v in r["metrics"].items():
            np.testing.assert_allclose(s.metrics[k], np.asarray(v, dtype=float), rtol=0, atol=0, err_msg=k)
        assert s.status.tolist() == [0 if st == "ok" else -1 for st in r["status"]]
        assert s.saturated.tolist() == r["saturated"]
    npz_only, p2 = plot.read_sweep(sweep_file.with_suffix(".npz"))
    assert list(npz_only) == ["design 0", "design 1"] and set(p2) == set(params)


def test_heatmap_of_the_file_bins_the_json_values(sweep_file):
    doc = json.loads(sweep_file.read_text())
    _, params = plot.read_sweep(sweep_file)
    fig = plot.sweep_heatmap(sweep_file, metric="rms_heave", x="ms", y="mur", bins=2)
    px, py = params["ms"], params["mur"]
    ex, ey = np.linspace(px.min(), px.max(), 3), np.linspace(py.min(), py.max(), 3)
    ix = np.clip(np.searchsorted(ex, px, side="right") - 1, 0, 1)
    iy = np.clip(np.searchsorted(ey, py, side="right") - 1, 0, 1)
    for k, r in enumerate(doc["designs"]):
        v = np.asarray(r["metrics"]["rms_heave"], dtype=float)
        want = np.array([[v[(iy == a) & (ix == c)].max() if ((iy == a) & (ix == c)).any() else np.nan
                          for c in range(2)] for a in range(2)])
        np.testing.assert_allclose(_cells(fig, k).reshape(2, 2), want)
    with pytest.raises(ValueError, match="cases: give"):
        plot.sweep_heatmap(plot.read_sweep(sweep_file)[0], metric="rms_heave", x="ms", y="mur")


def test_cli_plot(sweep_file, tmp_path, capsys):
    out = tmp_path / "h.png"
    assert main(["plot", str(sweep_file), "--metric", "rms_heave", "--bins", "2", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "ms, muf" in capsys.readouterr().out  # the first two parameters by default
    for argv, name in ((["--metric", "nope"], "--metric"), (["--metric", "rms_heave", "--x", "k"], "--x"),
                       (["--metric", "rms_heave", "--bins", "0"], "--bins")):
        assert main(["plot", str(sweep_file), *argv, "--out", str(out)]) == 2
        assert name in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "none.json"), "--metric", "m"]) == 2
    assert "SWEEP" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("{}")
    assert main(["plot", str(tmp_path / "bad.json"), "--metric", "m"]) == 2
    assert "not a sweep summary" in capsys.readouterr().err
