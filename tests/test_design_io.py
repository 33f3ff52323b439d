"""Design JSON round trip and the `design` subcommand."""

import json
from pathlib import Path

import _reference as ref
import numpy as np
import pytest

from tsfm_jax.cli import main
from tsfm_jax.design import Design, design
from tsfm_jax.plants import MassSpring


@pytest.fixture(scope="module")
def ms_design():
    return design(MassSpring(), -10.0, "z")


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


@pytest.mark.parametrize("name", ["design_v1_mass_spring_cheap", "design_v1_mass_spring", "design_v1_pdc_h2",
                                  "design_v1_refined", "design_v1_uncertified"])
def test_format1_files_still_load(name):
    """design.json files written by the format-1 writer (tests/data, kept from that version)."""
    raw = json.loads((DATA / f"{name}.json").read_text())
    d = Design.from_json(DATA / f"{name}.json")
    np.testing.assert_array_equal(d.K, np.asarray(raw["K"]))
    np.testing.assert_array_equal(d.S, np.asarray(raw["S"]))
    assert d.lam == raw["lam"] and d.verified == raw["verified"]
    if raw["verified"]:
        # format 1 kept the LMI-proved gamma in checks; format 2 reports it as gamma
        for c, v in raw["checks"]["lmi"].items():
            assert d.gamma[c] == v["lmi_gamma"] >= raw["gamma"][c]
        assert d.reasons == []
    else:
        assert d.reasons and d.reasons[0].startswith("not certified")
    assert d.spec.bounds == {k: float(v) for k, v in (raw["spec"].get("bounds") or {}).items()}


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
    assert d.solver == "scs" and "solver scs" in text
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
    channels = objective + bounded); design() takes it positionally or as spec=, and the old
    spellings (channels= for the objective, a {"channels", "bounds"} dict) are aliases that
    warn with the removal release and give the same design."""
    from tsfm_jax._aliases import REMOVAL
    from tsfm_jax.design import Specification, design_sweep, pdc_h2

    plant = MassSpring()
    spec = plant.design_spec()
    assert isinstance(spec, Specification)
    assert spec.objective == ("z",) and spec.bounds == {"effort": 1.0} and spec.channels == ("z", "effort")
    kw = dict(with_sliding_lmi=False, n_random=8)
    ref = design(plant, -10.0, ("z",), {"effort": 1.0}, **kw)
    runs = {"positional": design(plant, -10.0, spec, **kw), "spec=": design(plant, -10.0, spec=spec, **kw)}
    with pytest.warns(DeprecationWarning, match=rf"design: 'channels' is deprecated, use 'objective' "
                                                rf"\(removed in {REMOVAL}\)"):
        runs["channels="] = design(plant, -10.0, channels=("z",), bounds={"effort": 1.0}, **kw)
    with pytest.warns(DeprecationWarning, match=r"specification: 'dict' is deprecated, use "
                                                rf"'Specification\(objective=..., bounds=...\)' \(removed in {REMOVAL}\)"):
        runs["dict"] = design(plant, -10.0, {"channels": ("z",), "bounds": {"effort": 1.0}}, **kw)
    for name, d in runs.items():
        np.testing.assert_array_equal(d.K, ref.K, err_msg=name)
        assert d.gamma == ref.gamma and d.spec == ref.spec and d.verified == ref.verified, name
    # design_sweep and pdc_h2: the same alias, the same designs
    with pytest.warns(DeprecationWarning, match="design_sweep: 'channels' is deprecated"):
        (sw,) = design_sweep(plant, [-10.0], channels=("z",), bounds={"effort": 1.0}, progress=False, **kw)
    np.testing.assert_array_equal(sw.K, design_sweep(plant, [-10.0], spec, progress=False, **kw)[0].K)
    p_new = pdc_h2(plant, -10.0, ("z",), {"effort": 1.0}, **kw)
    with pytest.warns(DeprecationWarning, match="pdc_h2: 'channels' is deprecated"):
        p_old = pdc_h2(plant, -10.0, channels=("z",), bounds={"effort": 1.0}, **kw)
    np.testing.assert_array_equal(p_old.K, p_new.K)
    assert p_new.gamma == pdc_h2(plant, -10.0, spec=spec, **kw).gamma
