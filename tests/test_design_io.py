"""Design JSON round trip and the `design` subcommand."""

import json
from pathlib import Path

import _reference as ref
import numpy as np
import pytest

from tsfm_jax.cli import main
from tsfm_jax.plants import MassSpring
from tsfm_jax.synthesis import Design, Specification, design


@pytest.fixture(scope="module")
def ms_design():
    return design(MassSpring(), -10.0, Specification(objective="z"))


DATA = Path(__file__).parent / "data"


def test_json_round_trip(ms_design, tmp_path):
    d = ms_design
    p = tmp_path / "d.json"
    d.to_json(p)
    raw = json.loads(p.read_text(), parse_constant=_refuse)  # strict JSON (no NaN/Infinity tokens)
    assert raw["format"] == 2
    for key in ("spec", "gains", "certificate", "seconds", "lam", "K", "S", "gamma", "verified"):
        assert key in raw
    assert np.asarray(raw["K"]).shape == (4, 1, 4) and np.asarray(raw["S"]).shape == (4, 1, 4)
    assert raw["gamma"] == {"z": d.gamma["z"]}
    e = Design.from_json(p)
    for name in ("K", "S", "S_lmi", "G", "Y", "M", "N", "H", "L", "F"):
        np.testing.assert_array_equal(getattr(e, name), getattr(d, name))
    np.testing.assert_array_equal(e.X["z"], d.X["z"])
    assert e.gamma == d.gamma and e.lam == d.lam and e.verified == d.verified
    assert e.reasons == d.reasons and e.spec == d.spec
    np.testing.assert_array_equal(e.certificate.channels["z"].pair, d.certificate.channels["z"].pair)
    # the reloaded certificate derives its verdict from the reloaded numbers: a file whose
    # numbers were edited to break a clause no longer loads as verified
    raw["certificate"]["channels"]["z"]["lmi_margin"] = -1e-3
    raw["verified"] = True  # the flat flag is written for old readers, never read back
    p.write_text(json.dumps(raw))
    bad = Design.from_json(p)
    assert not bad.verified and any("LMI block is not definite" in r for r in bad.reasons)


def _refuse(token):
    raise ValueError(f"non-strict JSON token {token}")


def test_format1_file_is_refused_in_one_line(tmp_path):
    """A design.json of the older format 1 (no "format" key; tests/data keeps one written
    by that version) is not read: one ValueError line saying how to get the current format."""
    with pytest.raises(ValueError) as e:
        Design.from_json(DATA / "design_v1_mass_spring.json")
    msg = str(e.value)
    assert "\n" not in msg and "old design file (format 1" in msg and "re-run the design" in msg
    assert msg.startswith("design file ") and "tsfm-jax design PLANT --out FILE" in msg
    with pytest.raises(ValueError, match="format: unknown design file format 3"):
        Design.from_dict({"format": 3})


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
    assert d.spec.bounds == {"z2": 2.5891} and d.gamma["z2"] <= 2.5891 * (1 + 1e-6)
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


def test_cli_unstructured_is_the_plain_pdc_baseline(tmp_path, capsys):
    """--unstructured: no eigenstructure (no H, L, F; lambda is not placed), certified, and
    no worse than the structured design of the same specification (its feasible set
    contains the structured one)."""
    model = MassSpring().ts_model()
    un, st = tmp_path / "un.json", tmp_path / "st.json"
    assert main(["design", "mass-spring", "--lam", "-10", "--unstructured", "--out", str(un)]) == 0
    assert main(["design", "mass-spring", "--lam", "-10", "--out", str(st)]) == 0
    capsys.readouterr()
    du, ds = Design.from_json(un), Design.from_json(st)
    assert du.structured is False and du.H is None and du.L is None and du.F is None
    assert du.verified and du.gamma["effort"] <= 1.0 + 1e-6
    for c, g in du.gamma.items():
        assert ref.true_worst_h2(model, du.K, c) <= g * (1 + 1e-6)
    assert not ref.lemma3_holds(model, du.K, -10.0) and ref.lemma3_holds(model, ds.K, -10.0)
    assert du.gamma["z"] <= ds.gamma["z"] * (1 + 1e-6)
    # the surfaces are still normalized, S_j B1_j = I
    np.testing.assert_allclose(np.einsum("rmn,rnk->rmk", du.S, ref.arrays(model)["B1"]), np.ones((4, 1, 1)),
                               atol=1e-9)


def test_cli_solver_scs(tmp_path, capsys):
    """--solver scs on a small model file (SCS needs minutes on Example 1): the file records
    the solver; a verified SCS design is a true bound (SciPy), an unverified one says so."""
    from test_design_certify import _random_ts

    from tsfm_jax import TSModel

    s = _random_ts(0)
    f = tmp_path / "model.json"
    TSModel(**s).to_json(f)
    out = tmp_path / "scs.json"
    assert main(["design", str(f), "--lam", "-1", "--solver", "scs", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    d = Design.from_json(out)
    assert d.solver_name == "scs" and "solver scs" in text
    assert ref.lemma3_holds(s, d.K, -1.0, rtol=1e-6)
    if d.verified:
        assert ref.true_worst_h2(s, d.K, "z") <= d.gamma["z"] * (1 + 1e-6)
    else:
        assert "NOT VERIFIED" in text
    # the same specification with Clarabel reaches the same optimum (to SCS's accuracy)
    assert main(["design", str(f), "--lam", "-1", "--out", str(tmp_path / "c.json")]) == 0
    assert d.gamma["z"] == pytest.approx(Design.from_json(tmp_path / "c.json").gamma["z"], rel=1e-3)


def test_design_spec_is_a_specification_and_design_takes_one():
    """A plant's design_spec() is a Specification (objective = the minimized channels,
    channels = objective + bounded); design(), design_sweep() and pdc_h2() take it, and
    without one use it (the plant's default), giving the same design."""
    import dataclasses

    from tsfm_jax.synthesis import design_sweep, pdc_h2

    plant = MassSpring()
    spec = plant.design_spec()
    assert isinstance(spec, Specification)
    assert spec.objective == ("z",) and spec.bounds == {"effort": 1.0} and spec.channels == ("z", "effort")
    quick = dict(lmi_surfaces=False, blend_samples=8)
    mine = Specification(objective=("z",), bounds={"effort": 1.0}, **quick)
    ref = design(plant, -10.0, mine)
    assert ref.spec.lmi_surfaces is False and ref.spec.blend_samples == 8 and ref.S_lmi is None
    runs = {"plant's": design(plant, -10.0, dataclasses.replace(spec, **quick)),
            "sweep": design_sweep(plant, [-10.0], mine, progress=False)[0]}
    for name, d in runs.items():
        np.testing.assert_array_equal(d.K, ref.K, err_msg=name)
        assert d.gamma == ref.gamma and d.spec == ref.spec and d.verified == ref.verified, name
    # without a spec: the plant's design_spec() (the defaults: eq. (58) surfaces solved)
    d0 = design(plant, -10.0)
    np.testing.assert_array_equal(d0.K, ref.K)
    assert d0.S_lmi is not None and d0.spec.blend_samples == 32
    # the blended grid: 4 vertices, 6 pair midpoints, the centroid and blend_samples random memberships
    assert ref.certificate.channels["z"].n_grid == 11 + 8 and d0.certificate.channels["z"].n_grid == 11 + 32
    # pdc_h2: form "common" and structured=False forced, whatever the spec says
    p = pdc_h2(plant, -10.0, mine)
    assert p.spec.form == "common" and not p.structured
    u = design(plant, -10.0, dataclasses.replace(mine, form="common", structured=False))
    np.testing.assert_array_equal(p.K, u.K)
    np.testing.assert_array_equal(pdc_h2(plant, -10.0).K, u.K)  # the plant's spec
