"""`tsfm-jax reproduce --quick` end to end, and summary.json checked against its design files.

One test runs the command once and makes all the checks: a module fixture shared by
several tests would run once per pytest-xdist worker. The references are independent of
the package's certificate code (tests/_reference.py: Lyapunov H2 norms with SciPy, Lemma 3
by singular values, the analysis LMI re-derived), plus relations that follow from the
specifications (a bounded channel stays under its bound, dropping a constraint can only
lower the optimum, the lambda sweep's lambda = -30 row is the main design)."""

import json
import os
import shutil
import subprocess
import sys

import _gallery
import _reference as ref
import numpy as np
import pytest
from _child import child_cache_env

from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.synthesis import Design

REL = 1e-6  # the certificate's own relative H2 tolerance, and solver-level slack on bounds


def test_reproduce_quick(tmp_path, monkeypatch):
    out = tmp_path / "run"
    # the user's compiler settings (XLA's earlier CPU emitters, tsfm_jax/_compiler.py), not
    # JAX_DISABLE_MOST_OPTIMIZATIONS=1: measured on this command (2 cores, interleaved A/B
    # pairs) 190 / 202 CPU-s with that cheap compile, 183 / 179 without it
    env = dict(os.environ, **child_cache_env())  # + the run's shared XLA cache
    proc = subprocess.run([sys.executable, "-m", "tsfm_jax", "reproduce", "--quick", "--out", str(out)],
                          capture_output=True, text=True, timeout=1200, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    check_report_figures_and_summary(out, s)
    _gallery.check_gallery(out, s["figures"])  # docs/gallery.md shows what the run draws
    check_no_item_failed(s)
    for example, plant in (("example1", MassSpring), ("example2", HalfCar)):
        check_summary_matches_the_design_it_came_from(out, s, example, plant)
    check_example1_specifications(s["example1"])
    check_example2_lambda_sweep_and_baselines(s["example2"])
    check_refined_file(out, s)
    check_claims_are_decided_from_numbers(s)
    check_two_processes(s, (out / "REPORT.md").read_text())
    check_no_refine(tmp_path, s, out, monkeypatch)


def check_report_figures_and_summary(out, s):
    assert s["quick"] is True
    report = (out / "REPORT.md").read_text()
    from tsfm_jax.reproduce.example2_peak import BUMP_CLAIM

    for needle in ("13.47", "2.798", "7.71", "The paper's claims, tested", "lambda sweep", "Load sweep",
                   "Switching law: eq. (24): per rule (default) against blended", BUMP_CLAIM):
        assert needle in report
    # the report shows the certified gamma of the design files (4 significant digits)
    for ex in ("example1", "example2"):
        g = s[ex]["designs"]["ours"]["gamma"]
        first = next(iter(g.values()))
        assert f"{first:.4g}" in report, (ex, first)
    for ex, main in (("example1", "regulation"), ("example2", "bump")):
        # the default law of the run is eq. (24): its row is the main run's own numbers
        sw = s[ex]["switch_forms"]
        assert sw["eq. (24): per rule (default)"]["control_energy"] == s[ex]["simulations"][main]["ours"]["control_energy"]
        assert set(sw) == {"eq. (24): per rule (default)", "blended: -rho S(h)x / ||S(h)x||"}
    figs = s["figures"]
    for n in list(range(2, 9)) + list(range(10, 21)):
        assert any(f"fig{n:02d}_" in f for f in figs), n
    for f in figs:
        assert (out / f).stat().st_size > 5000, f


def check_no_item_failed(s):
    """Every item of the reproduction ran: a failure is recorded per item in `errors` (and
    as `refined.error`) instead of stopping the run, so it must be looked for here."""
    for ex in ("example1", "example2"):
        assert s[ex]["errors"] == {}, s[ex]["errors"]
        for group, runs in s[ex]["simulations"].items():
            for name, m in runs.items():
                assert m["status"] == "ok", (ex, group, name)
    assert "error" not in s["refined"], s["refined"]["error"]
    assert "error" not in s["refined"]["uncapped"], s["refined"]["uncapped"]["error"]
    assert "example2_peak" in s and "error" not in s["example2_peak"], s.get("example2_peak")


def refined_record(s) -> dict:
    """The certified refinement's record (its caps checked)."""
    rs = s["refined"]
    # every accepted step of the certified run kept each capped channel at or below its cap
    for c, g in rs["gamma_after"].items():
        assert g <= rs["caps"][c] * (1 + 1e-6), (c, g, rs["caps"][c])
    return rs


def check_summary_matches_the_design_it_came_from(out, s, example, plant):
    e = s[example]
    d = Design.from_json(out / e["design_file"])
    rec = e["designs"]["ours"]
    model = plant().ts_model()
    assert rec["gamma"] == d.gamma
    assert rec["verified"] is True and d.verified is True
    assert rec["lam"] == d.lam == e["lam"]
    # lambda is an eigenvalue of multiplicity m of every rule's own loop, and the surfaces
    # are the exact ones, recomputed here from the file's K and S
    assert ref.lemma3_holds(model, d.K, d.lam)
    assert ref.surfaces_ok(model, d.K, d.S, d.lam)
    for c, g in d.gamma.items():
        # the summary's "true worst" is the worst frozen pair, recomputed with SciPy
        pairs = ref.true_worst_h2(model, d.K, c, n_random=0)
        assert rec["true_worst_h2sq"][c] == pytest.approx(pairs, rel=1e-6)
        assert ref.true_worst_h2(model, d.K, c) <= g * (1 + REL)
    for c, b in d.spec.bounds.items():
        assert d.gamma[c] <= b * (1 + REL)


def check_example1_specifications(e):
    ds = e["designs"]
    z2 = 2.5891
    for name in ("paper_spec", "two_channel", "two_channel_paper_spec", "pdc_h2", "ours"):
        rec = ds[name]
        assert rec["verified"] is True, name
        for c, g in rec["gamma"].items():
            assert rec["true_worst_h2sq"][c] <= g * (1 + REL), (name, c)
    assert ds["pdc_h2"]["structured"] is False and ds["ours"]["structured"] is True
    assert ds["ours"]["gamma"]["effort"] <= 1.0 * (1 + REL)
    assert ds["pdc_h2"]["gamma"]["effort"] <= 1.0 * (1 + REL)
    assert ds["two_channel"]["gamma"]["z2"] <= z2 * (1 + REL)
    assert ds["two_channel"]["gamma"]["effort"] <= 4.0 * (1 + REL)
    assert ds["two_channel_paper_spec"]["gamma"]["z2"] <= z2 * (1 + REL)
    # one constraint fewer can only lower the optimum (solver slack allowed)
    assert ds["two_channel_paper_spec"]["gamma"]["z1"] <= ds["two_channel"]["gamma"]["z1"] * (1 + 1e-4)
    assert ds["paper_spec"]["gamma"]["z"] <= ds["ours"]["gamma"]["z"] * (1 + 1e-4)
    # cheap control: without the effort bound the gains are huge
    assert ds["paper_spec"]["max_abs_K"] > 100 * ds["ours"]["max_abs_K"]
    r30 = ds["ref30"]
    assert r30["verified"] is True
    for c, g in r30["hinf_bound"].items():
        assert r30["hinf_worst_checked"][c] <= g * (1 + REL), c
    assert r30["hinf_bound"]["effort"] <= 1.0 * (1 + REL)


def check_example2_lambda_sweep_and_baselines(e):
    rows = e["lambda_sweep"]
    assert [r["lam"] for r in rows] == [-5.0, -30.0]
    for r in rows:
        assert "error" not in r and r["verified"] is True and r["status"] == "ok", r
    main = next(r for r in rows if r["lam"] == e["lam"])
    # the lambda = -30 row is the main design, simulated the same way as the bump response
    assert main["gamma"] == e["designs"]["ours"]["gamma"]
    bump = e["simulations"]["bump"]["ours"]
    for k in ("rms_heave", "rms_pitch", "worst_constraint_ratio"):
        assert main[k] == pytest.approx(bump[k], rel=1e-6), k
    other = next(r for r in rows if r["lam"] != e["lam"])
    assert other["gamma"] != main["gamma"]
    for name, m in e["simulations"]["bump"].items():
        assert m["worst_constraint_ratio"] == max(m["max_stroke_ratio"], m["max_tire_load_ratio"],
                                                  m["max_force_ratio"]), name
    # the plain PDC H2 design is unstructured, and its certificate bounds its true norms
    pd = e["designs"]["pdc_h2"]
    assert pd["verified"] is True and pd["structured"] is False
    for c, g in pd["gamma"].items():
        assert pd["true_worst_h2sq"][c] <= g * (1 + REL)
    r30 = e["designs"]["ref30"]
    assert r30["verified"] is True and r30["hinf_bound"]["constraint"] <= 3.0 * (1 + REL)
    for c, g in r30["hinf_bound"].items():
        assert r30["hinf_worst_checked"][c] <= g * (1 + REL)
    # the passive car has no force: the force ratio is exactly 0
    assert e["simulations"]["bump"]["passive (u = 0)"]["max_force_ratio"] == 0.0
    assert e["load_uniform"]["ok_cases"] == e["load_uniform"]["cases"]
    for name, row in e["load_grid"]["summary"].items():
        assert row["failed_cases"] == 0 and row["left_region_cases"] == 0, name


def check_refined_file(out, s):
    rs = refined_record(s)
    path = out / rs["file"]
    d = Design.from_json(path)
    raw = json.loads(path.read_text())
    model = HalfCar().ts_model()
    initial = Design.from_json(out / s["example2"]["design_file"])
    assert d.lam == initial.lam
    assert not np.allclose(d.K, initial.K)  # the gains moved
    assert ref.lemma3_holds(model, d.K, d.lam)  # Lemma 3 holds for the refined free entries
    assert ref.surfaces_ok(model, d.K, d.S, d.lam)
    assert rs["verified_after"] is d.verified is True
    assert rs["gamma_after"] == d.gamma
    for c, g in d.gamma.items():
        assert ref.true_worst_h2(model, d.K, c) <= g * (1 + REL), c
        # the file's X proves its gamma (analysis LMI re-derived here)
        assert ref.analysis_lmi_certifies(model, d.K, d.X[c], g, c), c
    hist = raw["history"]
    assert len(hist) == s["refined"]["steps"] and hist[0] is not None and np.isfinite(hist[0])
    assert raw["heldout"]["seed"] != raw["refine"]["config"]["cases"]["seed"]
    assert raw["heldout"]["n"] == s["refined"]["heldout_cases"]
    assert rs["heldout_after"] == raw["heldout"]["after"]["cost"]
    assert rs["heldout_before"] == raw["heldout"]["before"]["cost"]


def check_claims_are_decided_from_numbers(s):
    """Each claim's verdict is the comparison its evidence states, on the summary's numbers."""
    e1, e2 = s["example1"], s["example2"]
    reg, tr, bump = e1["simulations"]["regulation"], e1["simulations"]["tracking"], e2["simulations"]["bump"]
    expect = {
        ("example1", "finite_time_reaching"): float(tr["ours"]["reaching_time"]) < e1["horizon_s"],
        ("example1", "no_chattering"): reg["ours"]["chattering"] <= 1.25 * reg["ours, PDC part only"]["chattering"],
        ("example1", "less_effort_than_30"):
            reg["ours"]["control_energy"] < reg["[30] (reconstruction)"]["control_energy"],
        ("example2", "finite_time_reaching"): float(bump["ours"]["reaching_time"]) < e2["horizon_s"],
        ("example2", "better_ride_than_30"):
            bump["ours"]["rms_heave"] < bump["[30] (reconstruction)"]["rms_heave"]
            and bump["ours"]["rms_pitch"] < bump["[30] (reconstruction)"]["rms_pitch"],
        ("example2", "less_effort_than_30"):
            bump["ours"]["control_energy"] < bump["[30] (reconstruction)"]["control_energy"],
        ("example2", "no_chattering"): bump["ours"]["chattering"] <= 1.25 * bump["ours, PDC part only"]["chattering"],
        ("example2", "constraints_hold"): bump["ours"]["worst_constraint_ratio"] <= 1.0,
    }
    # the peak stage's claim: the certificate along the bump (measured in quick mode: verified, 0.978)
    pk = s["example2_peak"]
    b, pdc = pk["bump"], pk["simulations"]["peak design, PDC"]
    assert b["verified"], b["reasons"]
    assert np.isfinite(b["bound"]) and b["bound"] == max(b["by_metric"].values())
    for k, v in b["by_metric"].items():  # the bound covers every simulated PDC ratio on the mass box
        assert np.isfinite(pdc[k]) and pdc[k] <= v, (k, pdc[k], v)
    assert pdc["worst_constraint_ratio"] <= b["bound"]
    expect[("example2_peak", "constraints_certified_along_bump")] = b["verified"] and b["bound"] <= 1.0
    assert pk["bump_bound_holds"] is bool(b["verified"] and b["bound"] <= 1.0)
    got = {(ex, k): c["holds"] for ex in ("example1", "example2", "example2_peak") for k, c in s[ex]["claims"].items()}
    assert set(got) == set(expect)
    for key, v in expect.items():
        assert got[key] is bool(v), key


def check_two_processes(s, report):
    """The default on two cores: example 1 and the peak stage ran in a second process, which
    took Example 2's H2 design from example 2 (its seconds are example 2's own, not those of
    a second design); the report says the stage times overlap."""
    from tsfm_jax._cores import usable_cores

    assert s["jobs"] == (2 if usable_cores() >= 2 else 1)
    assert s["example2_peak"]["design_seconds"]["h2"] == s["example2"]["design_seconds"]
    assert ("Two processes" in report) is (s["jobs"] == 2)
    stages = [v for k, v in s["timings"].items() if k != "total"]
    assert (sum(stages) > s["timings"]["total"]) is (s["jobs"] == 2)


def check_no_refine(tmp_path, s, out, monkeypatch):
    """`reproduce --no-refine` writes no refined.json and no refined section. The two
    examples are replayed from the run above (a second full run would cost ~2 CPU-minutes);
    what is tested is the command and the summary/report writing around them."""
    from tsfm_jax.cli import main
    from tsfm_jax.reproduce import example1, example2, example2_peak

    out2 = tmp_path / "no_refine"
    for ex in ("example1", "example2"):
        shutil.copytree(out / ex, out2 / ex)
    for f in ("refined.json", "refined_uncapped.json"):
        if (out2 / "example2" / f).exists():
            (out2 / "example2" / f).unlink()
    monkeypatch.setattr(example1, "run", lambda *a, **k: s["example1"])
    monkeypatch.setattr(example2, "run", lambda *a, **k: s["example2"])
    monkeypatch.setattr(example2_peak, "run", lambda *a, **k: s["example2_peak"])
    # one process: the replayed stages are this process's monkeypatched functions
    assert main(["reproduce", "--quick", "--no-refine", "--jobs", "1", "--out", str(out2)]) == 0
    s2 = json.loads((out2 / "summary.json").read_text())
    assert "refined" not in s2
    assert not (out2 / "example2" / "refined.json").exists()
    assert "Refined gains" not in (out2 / "REPORT.md").read_text()
    assert "Refined gains" in (out / "REPORT.md").read_text()
