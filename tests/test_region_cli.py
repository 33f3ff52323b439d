"""`tsfm-jax design` and the region of validity: --initial-box certifies it by default for a
plant with state premises, --disturbance sizes it, --no-region opts out; the design file's
certificate carries the certified set and size; bad input is one line, exit 2, before any
solve."""

from __future__ import annotations

import json

import pytest

from tsfm_jax.cli import main
from tsfm_jax.synthesis import Design


@pytest.fixture(scope="module")
def region_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("region") / "d.json"
    assert main(["design", "inverted-pendulum", "--initial-box=-0.1:0.1,-0.1:0.1", "--disturbance", "peak=1",
                 "--out", str(out), "--quiet"]) == 0
    return out


def test_design_certifies_the_region(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert main(["design", "inverted-pendulum", "--initial-box=-0.1:0.1,-0.1:0.1", "--disturbance", "peak=1",
                 "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "region of validity: certified: from the initial box [-0.1, 0.1] x [-0.1, 0.1] with |w(t)| <= 1" in text
    assert "largest certified initial box:" in text and "largest certified disturbance from the declared box" in text
    d = Design.from_json(out)
    rc = d.certificate.region
    assert d.verified and rc.verified
    assert rc.disturbance.kind == "peak" and rc.disturbance.size == 1.0
    assert rc.initial_set.box_lo == (-0.1, -0.1) and rc.largest_scale > 1.0 and rc.largest_disturbance > 1.0
    doc = json.loads(out.read_text())
    assert doc["certificate"]["region"]["verified"] is True
    assert doc["spec"]["region"]["disturbance"] == {"size": 1.0, "kind": "peak", "alpha": None}


def test_no_region_opts_out(tmp_path, capsys):
    assert main(["design", "inverted-pendulum", "--initial-box=-0.1:0.1,-0.1:0.1", "--input-bound", "100",
                 "--no-region", "--out", str(tmp_path / "d.json"), "--quiet"]) == 0
    assert "region of validity" not in capsys.readouterr().out
    assert Design.from_json(tmp_path / "d.json").certificate.region is None


@pytest.mark.parametrize("argv,msg", [
    (["--initial-box=-0.6:0.6,-0.1:0.1"], "--initial-box: not inside the region: vertex 0 (x0 = [-0.6, -0.1]) is "
                                          "outside the region face 'theta >= -0.5'"),
    (["--disturbance", "peak=-1"], "--disturbance: the disturbance size must be positive and finite, got -1.0"),
    (["--disturbance", "energy=inf"], "--disturbance: the disturbance size must be positive and finite, got inf"),
    (["--disturbance", "gust=1"], "--disturbance: expected energy=W, peak=W or a number, got 'gust=1'"),
    (["--initial-box=-0.1:0.1,-0.1:0.1", "--no-region"],
     "--initial-box: the initial set is only used with --input-bound, or by the region certificate"),
])
def test_bad_input_one_line(argv, msg, capsys, monkeypatch):
    import cvxpy as cp

    monkeypatch.setattr(cp.Problem, "solve", lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved")))
    assert main(["design", "inverted-pendulum", *argv, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1


def test_parameter_premises_need_no_region(capsys, monkeypatch):
    import cvxpy as cp

    monkeypatch.setattr(cp.Problem, "solve", lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved")))
    assert main(["design", "half-car", "--disturbance", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--disturbance: the premises of HalfCar are all constant parameters" in err and "needs no region" in err


def test_simulate_and_sweep_say_which_cases_start_inside(region_file, tmp_path, capsys):
    import numpy as np

    d = Design.from_json(region_file)
    Xi = np.linalg.inv(d.certificate.region.X)
    out = tmp_path / "sim.json"
    assert main(["simulate", "inverted-pendulum", "--design", str(region_file), "--law", "pdc", "--cases", "6",
                 "--horizon", "0.5", "--out", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    x0 = np.load(out.with_suffix(".npz"))["x"][:, 0, :]
    expect = [bool(v @ Xi @ v <= 1 + 1e-6) for v in x0]
    assert doc["inside_certified_set"] == expect
    assert f"{sum(expect)} of 6 start inside the certified set" in capsys.readouterr().out
    sw = tmp_path / "sweep.json"
    assert main(["sweep", "inverted-pendulum", "--design", str(region_file), "--law", "pdc", "--cases", "6",
                 "--horizon", "0.5", "--out", str(sw), "--quiet"]) == 0
    assert json.loads(sw.read_text())["designs"][0]["inside_certified_set"] == expect
