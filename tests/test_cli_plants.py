"""CLI: plants by name / module:Class / file.py:Class, --param, help texts, .npz outputs,
model files with channels."""

import argparse
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax import Channel, TSModel
from tsfm_jax.cli import build_parser, main
from tsfm_jax.cli._common import HelpFormatter, make_plant
from tsfm_jax.control import make_law, placement_design
from tsfm_jax.plants import InvertedPendulum, MassSpring
from tsfm_jax.sim import make_config, simulate


@pytest.fixture(scope="module")
def ms_design(tmp_path_factory):
    d = placement_design(MassSpring().ts_model(), -10.0)
    p = tmp_path_factory.mktemp("d") / "design.json"
    p.write_text(json.dumps({k: np.asarray(v).tolist() for k, v in d.items()}))
    return p


def _subparsers():
    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_every_option_has_help_text_and_shows_its_default():
    """Every option that takes a value shows its default (or says it is required); an on/off
    flag (no value) shows none: its default is its absence."""
    for name, sp in _subparsers().items():
        fmt = HelpFormatter(prog=name)
        for a in sp._actions:
            if isinstance(a, argparse._HelpAction):
                continue
            assert a.help and a.help.strip(), f"{name} {a.option_strings or a.dest}: no help text"
            if a.option_strings:
                text = fmt._get_help_string(a)
                if a.nargs == 0:
                    assert "(default:" not in text, f"{name} {a.option_strings}: {text!r}"
                else:
                    assert "default" in text or "required" in text, f"{name} {a.option_strings}: {text!r}"
        if name in ("simulate", "sweep", "refine"):
            assert any("--quiet" in a.option_strings for a in sp._actions), name


def test_sweep_cases_help_matches_its_default():
    sw = _subparsers()["sweep"]
    a = next(a for a in sw._actions if a.dest == "cases")
    assert a.default == 64
    text = HelpFormatter(prog="sweep")._get_help_string(a) % {"default": a.default}
    assert "(default: 64)" in text and "1: nominal" not in text


def test_plant_specs():
    assert type(make_plant("inverted-pendulum")) is InvertedPendulum
    assert type(make_plant("tsfm_jax.plants:InvertedPendulum")) is InvertedPendulum
    p = make_plant("inverted-pendulum", ["m=2.2", "gust=0.5"])
    assert float(p.m) == 2.2 and float(p.gust) == 0.5


def test_param_sets_a_static_setting_through_the_constructor():
    """--param force_limit=80 (a static setting, not a parameter): the plant declares the limit,
    the parameters still apply, and a setting the premise bounds depend on gets fresh bounds."""
    p = make_plant("inverted-pendulum", ["force_limit=80", "m=2.2"])
    assert p.force_limit == 80.0 and float(p.m) == 2.2
    lo, hi = (np.asarray(v) for v in p.actuator_limits())
    np.testing.assert_array_equal(lo, [-80.0])
    np.testing.assert_array_equal(hi, [80.0])
    assert isinstance(p.force_limit, float)
    wide = make_plant("inverted-pendulum", ["theta_max=0.8"])
    assert wide.theta_max == 0.8
    assert wide.sector_model().report() != InvertedPendulum().sector_model().report()


@pytest.mark.parametrize("spec,params,match", [
    ("nope/plant.py:Foo", None, "plant file 'nope/plant.py' does not exist"),
    ("tsfm_jax.plants:Nope", None, "has no class 'Nope'"),
    ("tsfm_jax.fuzzy:Channel", None, "is not a plant"),
    ("no_such_module_xyz:Foo", None, "cannot import module"),
    ("tsfm_jax.plants:AbstractPlant", None, "does not implement"),
    ("inverted-pendulum", ["mass=2"], "--param: .*no parameter or setting 'mass'"),
    ("inverted-pendulum", ["m=9"], r"--param: .*m=9.0 is outside its box \[1.5, 2.5\]"),
    ("inverted-pendulum", ["m"], "--param: expected NAME=VALUE"),
    ("inverted-pendulum", ["m=abc"], "--param: value of 'm' is not a number"),
    ("inverted-pendulum", ["force_limit=-5"], "--param: InvertedPendulum: force_limit must be > 0"),
    ("inverted-pendulum", ["premise_bounds=1"], "--param: .*no parameter or setting 'premise_bounds'.*settings "
                                                r"\['force_limit'"),
])
def test_bad_plants_and_params_give_one_line(tmp_path, capsys, spec, params, match):
    argv = ["design", spec, "--out", str(tmp_path / "d.json")]
    for it in params or ():
        argv += ["--param", it]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    import re

    assert re.search(match, err), err


def test_file_that_is_not_a_plant(tmp_path, capsys):
    f = tmp_path / "thing.py"
    f.write_text("class Thing:\n    pass\n")
    assert main(["design", f"{f}:Thing"]) == 2
    assert "is not a plant" in capsys.readouterr().err
    assert main(["design", f"{f}:Other"]) == 2
    assert "has no class 'Other'" in capsys.readouterr().err
    f.write_text("raise RuntimeError('boom')\n")
    assert main(["design", f"{f}:Thing"]) == 2
    assert "importing" in capsys.readouterr().err


def test_simulate_npz_round_trip(tmp_path, ms_design):
    """The .npz beside the JSON holds exactly the trajectories sim.simulate returns."""
    out = tmp_path / "s.json"
    assert main(["simulate", "mass-spring", "--design", str(ms_design), "--law", "smc", "--horizon", "1",
                 "--n-save", "21", "--cases", "3", "--seed", "4", "--quiet", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["trajectories"] == "s.npz" and len(d["metrics"]) == 3 and "summary" in d
    c = MassSpring().sample(3, 4)
    law = make_law("smc", json.loads(ms_design.read_text()))  # the CLI runs eq. (24), the default
    res = simulate(c.plant, law, make_config(1.0, n_save=21), x0=c.x0)
    with np.load(tmp_path / "s.npz") as f:
        for k in ("x", "u", "sigma", "z", "x_d", "left_region"):
            np.testing.assert_array_equal(f[k], np.asarray(getattr(res, k)), err_msg=k)
        np.testing.assert_array_equal(f["status"], np.asarray(res.status_code))  # codes into STATUS_NAMES
        np.testing.assert_array_equal(f["t"], np.asarray(res.t[0]))
    assert d["summary"]["u_peak"]["max"] == pytest.approx(float(np.max(np.abs(np.asarray(res.u)))))


def test_sweep_writes_per_case_arrays(tmp_path, ms_design):
    out = tmp_path / "w.json"
    assert main(["sweep", "mass-spring", "--design", str(ms_design), "--law", "smc", "--horizon", "0.5",
                 "--n-save", "11", "--cases", "3", "--chunk", "2", "--quiet", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    with np.load(tmp_path / "w.npz") as f:
        assert f["d0_status"].shape == (3,)
        np.testing.assert_allclose(f["d0_u_peak"], d["designs"][0]["metrics"]["u_peak"])
        assert d["designs"][0]["summary"]["u_peak"]["max"] == pytest.approx(float(np.max(f["d0_u_peak"])))


def test_model_file_round_trips_channels_and_names(tmp_path):
    rng = np.random.default_rng(0)
    mats = dict(A=rng.normal(size=(2, 3, 3)), B1=rng.normal(size=(2, 3, 1)), B2=rng.normal(size=(2, 3, 2)),
                C=rng.normal(size=(2, 2, 3)), D=rng.normal(size=(2, 2, 1)))
    m = TSModel(**{k: jnp.asarray(v) for k, v in mats.items()},
                channels=(Channel("a", (0,), (0, 1), "first"), Channel("b", (1,), (1,))),
                state_names=("p", "q", "r"), input_names=("u",), output_names=("za", "zb"))
    f = tmp_path / "m.json"
    m.to_json(f)
    back = TSModel.from_json(f)
    assert back.channels == m.channels
    assert (back.state_names, back.input_names, back.output_names) == (("p", "q", "r"), ("u",), ("za", "zb"))
    for k in mats:
        np.testing.assert_array_equal(np.asarray(getattr(back, k)), mats[k])
    data = json.loads(f.read_text())
    data["channels"][0]["z_rows"] = [7]
    f.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="channel 'a' z_rows"):
        TSModel.from_json(f)


def test_pendulum_model_file_designs_the_bounded_spec(tmp_path):
    f = tmp_path / "pend.json"
    InvertedPendulum().ts_model().to_json(f)
    out = tmp_path / "d.json"
    assert main(["design", str(f), "--lam", "-4", "--channel", "angle", "--bound", "effort=1",
                 "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["verified"] and d["gamma"]["effort"] <= 1.0 + 1e-6


def test_plant_file_may_import_its_sibling_module(tmp_path):
    """A plant file is imported with its folder on sys.path (for helpers beside it), and an
    edited file is re-imported."""
    src = (Path(__file__).parent / "data" / "guide_plant.py").read_text()
    (tmp_path / "helpers.py").write_text("THETA_MAX = 0.6\n")
    f = tmp_path / "with_helper.py"
    f.write_text("from helpers import THETA_MAX\n" + src.replace("default=0.8)", "default=THETA_MAX)"))
    p = make_plant(f"{f}:TorquePendulum")
    assert p.theta_max == 0.6


def test_param_keeps_an_integer_setting_an_integer(tmp_path):
    """A plant file's integer setting (static field with an int default) gets an int from
    --param, and a fractional value for it is refused in one line naming --param."""
    f = tmp_path / "gridplant.py"
    src = (Path(__file__).parent / "data" / "guide_plant.py").read_text()
    setting = "    u_max: float = eqx.field(static=True, default=30.0)\n"
    f.write_text(src.replace(setting, setting + "    n_grid: int = eqx.field(static=True, default=3)\n"))
    p = make_plant(f"{f}:TorquePendulum", ["n_grid=5"])
    assert p.n_grid == 5 and isinstance(p.n_grid, int)
    from tsfm_jax.cli._common import UserError

    with pytest.raises(UserError, match=r"--param: setting 'n_grid' is an integer \(default 3\), got 2.5"):
        make_plant(f"{f}:TorquePendulum", ["n_grid=2.5"])
