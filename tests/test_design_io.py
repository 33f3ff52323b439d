"""Design JSON round trip and the `design` subcommand."""

import json

import numpy as np
import pytest

from tsfm_jax.cli import main
from tsfm_jax.design import Design, design
from tsfm_jax.plants import MassSpring


@pytest.fixture(scope="module")
def ms_design():
    return design(MassSpring(), -10.0, "z")


def test_json_round_trip(ms_design, tmp_path):
    d = ms_design
    p = tmp_path / "d.json"
    d.to_json(p)
    raw = json.loads(p.read_text())  # strict JSON (no NaN/Infinity tokens)
    for key in ("lam", "K", "S", "gamma", "verified", "checks", "solver", "seconds"):
        assert key in raw
    assert np.asarray(raw["K"]).shape == (4, 1, 4) and np.asarray(raw["S"]).shape == (4, 1, 4)
    assert raw["gamma"] == {"z": d.gamma["z"]}
    e = Design.from_json(p)
    for name in ("K", "S", "S_lmi", "G", "Y", "M", "N", "H", "L", "F"):
        np.testing.assert_array_equal(getattr(e, name), getattr(d, name))
    np.testing.assert_array_equal(e.X["z"], d.X["z"])
    assert e.gamma == d.gamma and e.lam == d.lam and e.verified == d.verified
    assert e.checks == json.loads(json.dumps(raw["checks"]))


def test_design_fields(ms_design):
    d = ms_design
    B1 = MassSpring().ts_model().numpy()["B1"]
    np.testing.assert_allclose(np.einsum("rmn,rnk->rmk", d.S, B1), np.ones((4, 1, 1)), atol=1e-10)
    np.testing.assert_allclose(np.einsum("rmn,rnk->rmk", d.S_lmi, B1), np.ones((4, 1, 1)), atol=1e-6)
    # G_j = [M_j H_j, L_j], Y_j = [N_j H_j, F_j] (eqs. (49)-(50)) on the unscaled point
    np.testing.assert_allclose(d.G[:, :, :1], d.M @ d.H, rtol=1e-9, atol=1e-12 * np.abs(d.G).max())
    np.testing.assert_allclose(d.Y[:, :, :1], d.N @ d.H, rtol=1e-6, atol=1e-9 * np.abs(d.Y).max())
    assert set(d.seconds) >= {"compile", "solve", "certify", "total"}
    assert d.verified and d.status == "optimal"


def test_cli_mass_spring(tmp_path, capsys):
    out = tmp_path / "ms.json"
    assert main(["design", "mass-spring", "--lam", "-10", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "gamma[z]" in text and "verified: True" in text
    d = Design.from_json(out)
    # the default spec of mass-spring (plant.design_spec()): z with the effort channel bounded by 1
    assert d.verified and d.lam == -10.0 and set(d.gamma) == {"z", "effort"}
    assert d.gamma["effort"] <= 1.0 + 1e-6


def test_cli_bound_and_errors(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["design", "mass-spring", "--lam", "-10", "--channel", "z1", "--bound", "z2=2.5891",
                 "--out", str(out)]) == 0
    d = Design.from_json(out)
    assert d.spec["bounds"] == {"z2": 2.5891} and d.gamma["z2"] <= 2.5891 * (1 + 1e-6)
    capsys.readouterr()
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["design", str(bad), "--lam", "-1"]) == 2
    assert "MODEL" in capsys.readouterr().err
    bad.write_text(json.dumps({"A": [[[0.0]]]}))
    assert main(["design", str(bad), "--lam", "-1"]) == 2
    assert "lacks key" in capsys.readouterr().err
    assert main(["design", "mass-spring", "--lam", "-1", "--bound", "z2"]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err
    assert main(["design", "mass-spring", "--lam", "-10", "--channel", "z1", "--bound", "z2=1e-3",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err  # one line naming the specification, no traceback
    assert "z2 bounded by 0.001" in err and "Traceback" not in err and err.count("\n") == 1


def test_cli_model_file(tmp_path):
    m = MassSpring().ts_model()
    f = tmp_path / "model.json"
    m.to_json(f)
    out = tmp_path / "f.json"
    # the file carries the four channels of Example 1, so the bounded-effort spec is possible
    assert main(["design", str(f), "--lam", "-10", "--channel", "z", "--bound", "effort=1", "--out", str(out)]) == 0
    d = Design.from_json(out)
    assert d.verified and d.gamma["effort"] <= 1.0 + 1e-6
