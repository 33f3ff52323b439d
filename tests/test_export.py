"""`synthesis.export` and `tsfm-jax export`: every format reads back (np.load, scipy.io.loadmat,
np.loadtxt, the python-control script) to the design file's and the plant's own arrays; the
reference memberships and commands are those of the plant and of the package's PDC law."""

import importlib.util
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.io import loadmat

from tsfm_jax.cli import main
from tsfm_jax.control import PDC
from tsfm_jax.plants import MassSpring
from tsfm_jax.synthesis import Design, export_arrays, export_design

DESIGN = Path(__file__).parent / "data" / "design_v2_mass_spring.json"


@pytest.fixture(scope="module")
def setup():
    d, plant = Design.from_json(DESIGN), MassSpring()
    return d, plant, export_arrays(d, plant)


def _import(path: Path):
    spec = importlib.util.spec_from_file_location("exported_design", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_arrays_are_the_design_file_and_the_plant(setup):
    d, plant, a = setup
    raw = json.loads(DESIGN.read_text())
    np.testing.assert_array_equal(a["K"], np.asarray(raw["gains"]["K"]))
    np.testing.assert_array_equal(a["S"], np.asarray(raw["gains"]["S"]))
    assert float(a["lam"]) == raw["gains"]["lam"] == -10.0
    ts = plant.ts_model()
    for k in ("A", "B1", "B2", "C", "D"):
        np.testing.assert_array_equal(a[k], np.asarray(getattr(ts, k)), err_msg=k)
    assert list(a["premise_names"]) == ["X1^2", "X3^2"]
    np.testing.assert_allclose(a["premise_hi"], [plant.X1_bound ** 2, plant.X3_bound ** 2])
    # the memberships and the law: the plant's own h(x) and the package's PDC at the same states
    x = a["check_x"]
    np.testing.assert_allclose(a["check_z"], np.stack([x[:, 0] ** 2, x[:, 2] ** 2], axis=1), rtol=1e-14)
    bound = PDC.from_design(d).bind(plant)
    for b in range(x.shape[0]):
        np.testing.assert_allclose(a["check_h"][b], np.asarray(plant.memberships(jnp.asarray(x[b]))), rtol=1e-12)
        u = bound(0.0, jnp.asarray(x[b]), bound.init_aux(0.0, jnp.asarray(x[b]))).u
        np.testing.assert_allclose(a["check_u"][b], np.asarray(u), rtol=1e-12)
    assert np.ptp(a["check_h"], axis=0).max() > 0.1  # the states spread over the rules
    assert set(export_arrays(d)) == {"lam", "K", "S"}


def test_npz_mat_csv_round_trip(setup, tmp_path):
    d, plant, a = setup
    export_design(d, tmp_path / "d.npz", to="npz", model=plant)
    with np.load(tmp_path / "d.npz") as f:
        assert set(f) == set(a)
        for k in a:
            np.testing.assert_array_equal(f[k], a[k], err_msg=k)
    export_design(d, tmp_path / "d.mat", to="mat", model=plant)
    m = loadmat(tmp_path / "d.mat")
    for j in range(a["K"].shape[0]):  # MATLAB's K(:,:,j) is rule j
        np.testing.assert_array_equal(m["K"][:, :, j], a["K"][j])
        np.testing.assert_array_equal(m["A"][:, :, j], a["A"][j])
    np.testing.assert_array_equal(m["rules"], a["rules"])
    np.testing.assert_array_equal(m["premise_lo"].ravel(), a["premise_lo"])
    assert [str(c[0]) for c in m["premise_names"].ravel()] == list(a["premise_names"])
    assert float(m["lam"].squeeze()) == float(a["lam"])
    files = export_design(d, tmp_path / "csv", to="csv", model=plant)
    assert {p.stem for p in files} == set(a)
    for k, v in a.items():
        if v.dtype.kind == "U":
            assert (tmp_path / "csv" / f"{k}.csv").read_text().split("\n")[:-1] == list(v)
        else:
            back = np.loadtxt(tmp_path / "csv" / f"{k}.csv", delimiter=",", ndmin=2)
            np.testing.assert_array_equal(back.reshape(v.shape), v, err_msg=k)


def test_python_control_script(setup, tmp_path):
    d, plant, a = setup
    export_design(d, tmp_path / "d_control.py", to="python-control", model=plant)
    mod = _import(tmp_path / "d_control.py")
    np.testing.assert_array_equal(mod.K, a["K"])
    for b in range(a["check_x"].shape[0]):
        np.testing.assert_allclose(mod.memberships(a["check_z"][b]), a["check_h"][b], rtol=1e-12)
        np.testing.assert_allclose(mod.pdc(a["check_x"][b], a["check_z"][b]), a["check_u"][b], rtol=1e-12)
    pytest.importorskip("control")
    ts = plant.ts_model()
    A, B1 = np.asarray(ts.A), np.asarray(ts.B1)
    B2z, Cz, Dz = (np.asarray(v) for v in ts.channel("z"))  # the model's own channel selection
    loops = mod.closed_loops("z")
    for i in range(4):
        for j in range(4):
            s = loops[i][j]
            np.testing.assert_allclose(s.A, A[i] + B1[i] @ a["K"][j], rtol=1e-14)
            np.testing.assert_allclose(s.B, B2z[i], rtol=1e-14)
            np.testing.assert_allclose(s.C, Cz[i] + Dz[i] @ a["K"][j], rtol=1e-14)


def test_cli_export(tmp_path, capsys):
    out = tmp_path / "x.mat"
    assert main(["export", str(DESIGN), "mass-spring", "--to", "mat", "--out", str(out)]) == 0
    assert loadmat(out)["K"].shape == (1, 4, 4)
    assert main(["export", str(DESIGN), "--to", "npz", "--out", str(tmp_path / "g.npz")]) == 0
    with np.load(tmp_path / "g.npz") as f:
        assert set(f) == {"lam", "K", "S"}
    capsys.readouterr()
    assert main(["export", str(DESIGN), "--to", "python-control"]) == 2
    assert "PLANT" in capsys.readouterr().err
    assert main(["export", str(DESIGN), "half-car", "--to", "npz", "--out", str(tmp_path / "h.npz")]) == 2
    assert "design" in capsys.readouterr().err  # K of a 4-rule, 4-state plant is not the half-car's
    assert main(["export", str(tmp_path / "none.json"), "--to", "npz"]) == 2
    assert "DESIGN" in capsys.readouterr().err


def test_bad_arguments(setup, tmp_path):
    d, plant, _ = setup
    with pytest.raises(ValueError, match="to: must be one of"):
        export_design(d, tmp_path / "x", to="xlsx")
    with pytest.raises(ValueError, match="model: "):
        export_design(d, tmp_path / "x.py", to="python-control")
    with pytest.raises(ValueError, match="design: expected a Design"):
        export_arrays({"K": 1})
    with pytest.raises(ValueError, match="n_check"):
        export_arrays(d, plant, n_check=0)
