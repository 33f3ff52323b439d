"""`tsfm-jax reproduce --quick` end to end, and summary.json checked against its designs.

One test runs the command once and makes all the checks: a module fixture shared by
several tests would run once per pytest-xdist worker."""

import json
import subprocess
import sys

import numpy as np

from tsfm_jax.design import Design
from tsfm_jax.plants import HalfCar, MassSpring


def test_reproduce_quick(tmp_path):
    out = tmp_path
    proc = subprocess.run([sys.executable, "-m", "tsfm_jax", "reproduce", "--quick", "--out", str(out)],
                          capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    check_report_figures_and_summary(out, s)
    for example, plant in (("example1", MassSpring), ("example2", HalfCar)):
        check_summary_matches_the_design_it_came_from(out, s, example, plant)
    check_claims_are_decided_from_numbers(s)


def check_report_figures_and_summary(out, s):
    assert s["quick"] is True
    report = (out / "REPORT.md").read_text()
    for needle in ("13.47", "2.798", "7.71", "The paper's claims, tested", "lambda sweep", "Load sweep",
                   "Switching law: eq. (24): per rule (default) against blended"):
        assert needle in report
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


def check_summary_matches_the_design_it_came_from(out, s, example, plant):
    e = s[example]
    d = Design.from_json(out / e["design_file"])
    rec = e["designs"]["ours"]
    # the certified gamma reported is the design file's, and it is certified
    assert rec["gamma"] == d.gamma
    assert rec["verified"] is True and d.verified is True
    assert rec["lam"] == d.lam == e["lam"]
    # lambda is an eigenvalue of every rule's own loop, recomputed here from the file's K
    model = plant().ts_model()
    for j in range(model.r):
        Acl = np.asarray(model.A[j] + model.B1[j] @ d.K[j])
        sv = np.linalg.svd(Acl - d.lam * np.eye(model.n), compute_uv=False)
        assert sv[-model.m] <= 1e-6 * max(sv[0], 1.0), (j, sv[-model.m:])
    # every simulated case of the main runs finished
    for runs in e["simulations"].values():
        assert runs["ours"]["status"] == "ok"


def check_claims_are_decided_from_numbers(s):
    for ex in ("example1", "example2"):
        for name, c in s[ex]["claims"].items():
            assert c["holds"] in (True, False), name
            assert c["evidence"]
