"""`tsfm-jax refine` certified (the default) and `tsfm-jax tune`: the written design is
verified with every certified gamma at or below its cap, every accepted step's carried
gamma below its cap (from the file's history), an independent SciPy Lyapunov check of every
rule pair; the printed lines label every gamma and count rejected steps; bad --cap values
and boxes exit 2 with one line; tune's quick mode on the pendulum."""

import json

import _reference as ref
import numpy as np
import pytest

from tsfm_jax.cli import main
from tsfm_jax.synthesis import Design


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    d = tmp_path_factory.mktemp("ms") / "design.json"
    assert main(["design", "mass-spring", "--lam", "-10", "--out", str(d)]) == 0
    return d


def test_certified_refine_from_the_command_line(designed, tmp_path, capsys):
    from tsfm_jax.plants import MassSpring

    out = tmp_path / "refined.json"
    assert main(["refine", "mass-spring", "--design", str(designed), "--steps", "3", "--cases", "2",
                 "--heldout-cases", "2", "--no-progress", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "mode: certified" in text and "rejected steps:" in text
    assert "(analysis LMI (gains fixed))" in text and "(design LMI (structured slack))" in text
    raw = json.loads(out.read_text())
    r = Design.from_json(out)
    cr = raw["refine"]["certified"]
    caps = cr["caps"]
    assert raw["refine"]["mode"] == "certified" and set(caps) == {"z", "effort"}
    assert r.verified
    for c, g in r.gamma.items():
        assert g <= caps[c], c
        hist = np.asarray(cr["gamma"][c], float)
        acc = np.asarray(raw["refine"]["accepted"], bool)
        assert np.all(hist[acc] < caps[c]) and np.all(np.isnan(hist[~acc]))
    model = MassSpring().ts_model()
    assert ref.lemma3_holds(model, r.K, r.lam)
    for c, g in r.gamma.items():
        assert ref.true_worst_h2(model, r.K, c) <= g * (1 + 1e-6), c
        assert ref.analysis_lmi_certifies(model, r.K, r.X[c], g, c), c


@pytest.mark.parametrize("argv, message", [
    (["--cap", "z=1e-12"], "cap 1e-12 is below what the starting design certifies"),
    (["--cap", "nope=1"], "--cap: no channel named 'nope'"),
    (["--cap", "z"], "--cap: expected NAME=VALUE or 'spec'"),
    (["--cap", "z=-1"], "--cap: z: must be finite and > 0"),
    (["--uncapped", "--cap", "z=1"], "--uncapped: --cap and --mu belong to the certified refinement"),
])
def test_bad_caps_exit_2_with_one_line(designed, tmp_path, capsys, argv, message):
    code = main(["refine", "mass-spring", "--design", str(designed), "--steps", "1", "--cases", "1",
                 "--heldout-cases", "1", "--no-progress", "--out", str(tmp_path / "r.json"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    if "below" in message:
        assert "channel 'z'" in err


def test_tune_bad_box_exits_2(tmp_path, capsys):
    assert main(["tune", "inverted-pendulum", "--lam-box", "-10", "-1", "--quick", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--lam-box" in err and "open-loop eigenvalue" in err
    assert main(["tune", "inverted-pendulum", "--lam-box", "-5", "1", "--quick", "--out", str(tmp_path)]) == 2
    assert "lo < hi < 0" in capsys.readouterr().err


@pytest.mark.slow
def test_tune_quick_on_the_pendulum(tmp_path, capsys):
    from tsfm_jax.plants import InvertedPendulum

    assert main(["tune", "inverted-pendulum", "--quick", "--quiet", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "gradient: certified refinement, lambda trained" in text and "dense: best point refined" in text
    for f in ("tuned.json", "table.json", "table.md", "learning_curve.png"):
        assert (tmp_path / f).exists(), f
    t = json.loads((tmp_path / "table.json").read_text())
    lo, hi = t["box"]
    assert lo < t["lam_start"] < hi and lo <= t["lam_tuned"] <= hi and len(t["dense"]) == 3
    assert t["verified"]["tuned"] and t["sdp_solves"]["tuned"] < t["sdp_solves"]["dense"]
    d = Design.from_json(tmp_path / "tuned.json")
    assert d.verified and d.lam == pytest.approx(t["lam_tuned"])
    model = InvertedPendulum().ts_model()
    assert ref.lemma3_holds(model, d.K, d.lam)
    for c, g in d.gamma.items():
        assert g <= t["gamma"]["start"][c] * (1 + 1e-12)
        assert ref.true_worst_h2(model, d.K, c) <= g * (1 + 1e-6), c


def test_tune_table_says_which_route_kept_the_start_gammas():
    """TuneResult.within_start / table_md: a route whose certified gamma exceeds the start's on
    any channel is marked "no" (the dense route's points have their own certificates), the
    gradient route's gammas at or below the start's "yes"; table.json carries the flags."""
    import types

    from tsfm_jax.refinement.tuning import TuneResult

    gam = {"start": {"a": 1.0, "b": 2.0}, "tuned": {"a": 1.0, "b": 1.5},
           "dense_best": {"a": 1.04, "b": 1.0}, "dense_refined": {"a": 0.9, "b": 2.1}}
    res = TuneResult(design=types.SimpleNamespace(lam=-3.0, verified=True),
                     gradient=types.SimpleNamespace(rejected={}, notes=()), start=types.SimpleNamespace(lam=-4.0, gamma={}),
                     dense=[{}, {}, {}], dense_refined=types.SimpleNamespace(initial=types.SimpleNamespace(lam=-2.0),
                                                                               design=types.SimpleNamespace(lam=-2.0, verified=True)),
                     heldout={"start": 1.0, "tuned": 0.9, "dense_best": 0.8, "dense_refined": 0.7}, gamma=gam,
                     sdp_solves={"tuned": 5, "dense": 16}, box=(-8.0, -2.0), seconds={})
    assert res.within_start() == {"start": True, "tuned": True, "dense_best": False, "dense_refined": False}
    rows = {line.split(" | ")[0].lstrip("| "): line for line in res.table_md().splitlines()[2:]}
    assert rows["gradient: certified refinement, lambda trained"].endswith("| yes | 5 |")
    assert rows["dense: best of 3 designs"].endswith("| no | 3 |")
    assert rows["dense: best point refined (certified)"].endswith("| no | 16 |")
    assert res.to_dict()["within_start_gammas"]["dense_refined"] is False
