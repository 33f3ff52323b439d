"""refine() end to end on the half-car (slow) and the CLI's argument errors (fast)."""

import json

import numpy as np
import pytest
import scipy.linalg

from tsfm_jax.cli import main
from tsfm_jax.design import Design, design
from tsfm_jax.plants import HalfCar
from tsfm_jax.refine import lam_residuals, refine


def test_cli_errors(tmp_path, capsys):
    assert main(["refine", "half-car", "--design", str(tmp_path / "missing.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"lam": -1.0}))
    assert main(["refine", "half-car", "--design", str(bad), "--steps", "-1"]) == 2


def test_typed_configuration_and_legacy_keywords():
    """refine() is configured by typed records (checked when built); the earlier flat
    keywords fill the same records; mixing a record with its keywords, or an unknown
    keyword, is refused before anything is compiled."""
    from tsfm_jax.refine import Adam, Guards, Law, Objective, Sampling, Simulation
    from tsfm_jax.refine.config import resolve

    got = resolve({}, {"steps": 3, "lr": 0.1, "cases": 4, "heldout_cases": 5, "t1": 1.5, "eps": 0.05,
                       "law": "smc", "agg": "cvar", "cond_max": 1e5})
    assert got["optimiser"] == Adam(steps=3, lr=0.1)
    assert got["sampling"] == Sampling(cases=4, heldout_cases=5)
    assert got["simulation"] == Simulation(t1=1.5) and got["law"] == Law(kind="smc", eps=0.05)
    assert got["objective"] == Objective(agg="cvar") and got["guards"] == Guards(cond_max=1e5)
    assert Law().form == "rule"  # eq. (24) by default
    for bad, match in ((lambda: Adam(lr=-1.0), "lr: must be a positive"),
                       (lambda: Adam(schedule="step"), "schedule: expected one of"),
                       (lambda: Sampling(seed=3, heldout_seed=3), "heldout_seed: must differ"),
                       (lambda: Law(form="mixed"), "form: expected one of"),
                       (lambda: Objective(agg="median"), "agg: expected one of"),
                       (lambda: resolve({"optimiser": Adam()}, {"steps": 3}), "steps= sets a field of `optimiser`"),
                       (lambda: resolve({}, {"stepz": 3}), r"unknown keyword argument\(s\) \['stepz'\]")):
        with pytest.raises(ValueError, match=match):
            bad()
    with pytest.raises(ValueError, match="design: expected a Design"):
        refine(HalfCar(), {"K": np.zeros((8, 2, 8))}, Adam(steps=1))


@pytest.mark.slow
def test_refine_half_car_end_to_end(tmp_path):
    plant = HalfCar()
    d = design(plant.ts_model(), -30.0, ("ride", "constraint"), with_sliding_lmi=False)
    r = refine(plant, d, steps=3, cases=2, heldout_cases=2, seed=0, lr=0.02, progress=False)
    assert r.heldout["seed"] != r.config["seed"]
    assert np.isfinite(r.history[0]) and r.heldout["after"]["n"] == 2
    m = plant.ts_model()
    res, gap = lam_residuals(m.A, m.B1, r.design.K, d.lam, m.m)
    assert np.all(np.asarray(res) <= 1e-8) and np.all(np.asarray(gap) > 1e-6)
    # verified is the certificate's verdict (derived), Lemma 3 and the bounds are clauses
    cert = r.design.certificate
    assert r.design.verified == (cert.reasons == [])
    assert cert.lemma3_required
    assert {c: ch.bound for c, ch in cert.channels.items()} == {"ride": None, "constraint": None}
    if r.design.verified:  # an independent Lyapunov solve of every frozen pair loop
        for c, g in r.design.gamma.items():
            B2, C, D = (np.asarray(a) for a in m.channel(c))
            for i in range(m.r):
                for j in range(m.r):
                    Acl = np.asarray(m.A[i] + m.B1[i] @ r.design.K[j])
                    W = scipy.linalg.solve_continuous_lyapunov(Acl, -B2[i] @ B2[i].T)
                    Ccl = C[i] + D[i] @ r.design.K[j]
                    assert np.trace(Ccl @ W @ Ccl.T) <= g * (1 + 1e-6)
    path = tmp_path / "refined.json"
    r.to_json(path)
    back = Design.from_json(path)
    np.testing.assert_array_equal(back.K, r.design.K)
    raw = json.loads(path.read_text())
    assert set(raw["heldout"]) >= {"before", "after"} and len(raw["history"]) == 3
    assert np.max(np.abs(np.asarray(back.S) @ np.asarray(m.B1) - np.eye(2))) < 1e-8
