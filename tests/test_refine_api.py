"""refine() end to end on the half-car (slow) and the CLI's argument errors (fast)."""

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from tsfm_jax.cli import main
from tsfm_jax.plants import HalfCar
from tsfm_jax.refinement import Optimizer, Sampling, lam_residuals_jax, refine
from tsfm_jax.synthesis import Design, Specification, design


def test_cli_errors(tmp_path, capsys):
    assert main(["refine", "half-car", "--design", str(tmp_path / "missing.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"lam": -1.0}))
    assert main(["refine", "half-car", "--design", str(bad), "--steps", "-1"]) == 2


def test_typed_configuration():
    """refine() is configured by typed records, each checked when built (ValueError naming
    the field); a record of the wrong type, an unknown keyword or a positional record is
    refused before anything is compiled."""
    import optax

    from tsfm_jax.control import SlidingMode
    from tsfm_jax.refinement import (
        Certified,
        Checkpoint,
        Objective,
        Optimizer,
        Sampling,
        TrainLam,
        Uncapped,
        default_simulation,
    )

    adam = Optimizer.adam()
    assert (adam.steps, dict(adam.settings)) == (100, {"name": "adam", "lr": 0.02, "schedule": "cosine", "warmup": 0})
    assert adam.describe() == {"steps": 100, "name": "adam", "lr": 0.02, "schedule": "cosine", "warmup": 0}
    own = Optimizer(optax.sgd(0.1), 5, {"name": "sgd", "lr": 0.1})
    assert own.describe() == {"steps": 5, "name": "sgd", "lr": 0.1}
    sim = default_simulation(HalfCar())
    assert (sim.t1, sim.ts.shape, sim.rtol, sim.atol, sim.max_steps, sim.saturate) == \
        (HalfCar().default_horizon(), (401,), 1e-5, 1e-8, 16384, True)
    assert Certified().caps is None and Certified().mu == 1e-5 and Uncapped() == Uncapped()
    for bad, match in ((lambda: Optimizer.adam(lr=-1.0), "lr: must be a positive"),
                       (lambda: Optimizer.adam(schedule="step"), "schedule: expected one of"),
                       (lambda: Optimizer("adam", 3), "transform: expected an optax GradientTransformation"),
                       (lambda: Optimizer(optax.sgd(0.1), 3, checkpoint=Checkpoint("ck.npz")),
                        "settings: a checkpointed run needs settings"),
                       (lambda: Checkpoint("ck.npz", every=0), "every: must be a positive integer"),
                       (lambda: Sampling(seed=3, heldout_seed=3), "heldout_seed: must differ"),
                       (lambda: Sampling(train=0), "train: must be a positive integer"),
                       (lambda: Objective(agg="median"), "agg: expected one of"),
                       (lambda: Objective(stab_margin=0.0), "stab_margin: must be a positive"),
                       (lambda: Objective(train_steps=0), "train_steps: must be a positive integer"),
                       (lambda: Certified(caps="all"), "caps: expected None, 'spec'"),
                       (lambda: Certified(caps={"ride": -1.0}), "caps: channel 'ride': must be a positive"),
                       (lambda: Certified(mu=0.0), "mu: must be a positive"),
                       (lambda: TrainLam(box=(-1.0, -2.0)), "box: need finite lo < hi < 0")):
        with pytest.raises(ValueError, match=match):
            bad()
    from tsfm_jax.plants import MassSpring

    plant = MassSpring()
    d = Design.from_dict(json.loads((Path(__file__).parent / "data" / "refine_v2_mass_spring.json").read_text()))
    with pytest.raises(ValueError, match="design: expected a Design"):
        refine(plant, {"K": np.zeros((8, 2, 8))})
    with pytest.raises(ValueError, match="cases: expected a Sampling"):
        refine(plant, d, cases=16)
    with pytest.raises(ValueError, match="certification: expected an AbstractCertification"):
        refine(plant, d, certification=True)
    with pytest.raises(ValueError, match="law: expected an AbstractSlidingLaw template"):
        refine(plant, d, law="smc")
    with pytest.raises(ValueError, match="law: the template's gains"):
        refine(plant, d, law=SlidingMode.from_design({"K": d.K[:1], "S": d.S[:1], "lam": d.lam}))
    with pytest.raises(ValueError, match="caps: no channel named 'heave'"):
        refine(plant, d, certification=Certified(caps={"heave": 1.0}))
    with pytest.raises(ValueError, match=r"objective: train_steps 1001: the simulation's n_save - 1 = 400"):
        refine(plant, d, objective=Objective(train_steps=1001))
    with pytest.raises(ValueError, match="box: .* does not contain the design's lambda"):
        refine(plant, d, lam=TrainLam(box=(-5.0, -4.0)))
    with pytest.raises(TypeError):
        refine(plant, d, Optimizer.adam())  # the records are keywords
    with pytest.raises(TypeError):
        refine(plant, d, steps=3)


def test_refined_file_round_trips_with_the_keys_of_before():
    """A refined design file written before the typed summaries (tests/data, from the CLI:
    mass-spring, lambda = -10, 2 steps, 2 + 2 cases) reads into the records and writes back
    the same keys and numbers (heldout, refine.train / certificate); its config, of the
    earlier flat format, is refused with the reason."""
    from tsfm_jax.refinement import CertificateComparison, Comparison, RefineConfig

    raw = json.loads((Path(__file__).parent / "data" / "refine_v2_mass_spring.json").read_text())
    held = Comparison.from_dict(raw["heldout"])
    assert held.to_dict() == raw["heldout"] and list(held.to_dict()) == list(raw["heldout"])
    assert held.n == 2 and held.seed == 1000003 and held.before.metrics["tracking_ise"] > 0
    assert held.change == pytest.approx(raw["heldout"]["after"]["cost"] / raw["heldout"]["before"]["cost"] - 1)
    ref = raw["refine"]
    for cls, key in ((Comparison, "train"), (CertificateComparison, "certificate")):
        back = cls.from_dict(ref[key]).to_dict()
        assert back == ref[key] and list(back) == list(ref[key]), key
        assert json.loads(json.dumps(back)) == ref[key]
    with pytest.raises(ValueError, match=r"config: missing \['optimizer', .*not a refined file of this format"):
        RefineConfig.from_dict(ref["config"])
    cert = CertificateComparison.from_dict(ref["certificate"])
    assert cert.after.verified and cert.after.within_bounds == {"effort": True}
    assert Design.from_dict(raw).verified


@pytest.mark.slow
def test_refine_half_car_end_to_end(tmp_path):
    plant = HalfCar()
    d = design(plant.ts_model(), -30.0, Specification(objective=("ride", "constraint"), lmi_surfaces=False))
    r = refine(plant, d, optimizer=Optimizer.adam(steps=3, lr=0.02), cases=Sampling(train=2, heldout=2, seed=0),
               progress=False)  # certified (the default): every accepted step within the start's gammas
    assert r.certified is not None
    assert r.certified.max_over_caps() <= 1.0
    assert r.heldout.seed != r.config.cases.seed
    assert np.isfinite(r.history[0]) and r.heldout.after.n == 2
    m = plant.ts_model()
    res, gap = lam_residuals_jax(m.A, m.B1, r.design.K, d.lam, m.m)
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


def test_cli_refine_recertifies_and_resumes_from_its_checkpoint(tmp_path, capsys):
    """The fast path through refinement (CI), uncapped as before: `design` then `refine --uncapped` (2 Adam steps through
    the simulated tracking loop of Example 1, 2 training and 2 held-out cases) with a
    checkpoint. The refined file is checked independently (Lemma 3 and the surfaces by NumPy,
    squared H2 norms by SciPy, the analysis LMI re-derived on its X, the effort bound); the
    same command again restores the finished run from the checkpoint (same gains), and a
    run with other settings refuses that checkpoint."""
    import _reference as ref

    from tsfm_jax.plants import MassSpring
    from tsfm_jax.refinement import RefineConfig, Uncapped
    from tsfm_jax.refinement.result import CONFIG_KEYS

    model = MassSpring().ts_model()
    d0 = tmp_path / "design.json"
    assert main(["design", "mass-spring", "--lam", "-10", "--out", str(d0)]) == 0
    ck, out = tmp_path / "ck.npz", tmp_path / "refined.json"
    argv = ["refine", "mass-spring", "--design", str(d0), "--steps", "2", "--cases", "2", "--heldout-cases", "2",
            "--checkpoint", str(ck), "--checkpoint-every", "1", "--no-progress", "--uncapped", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "verified: before True, after True" in text
    r, initial = Design.from_json(out), Design.from_json(d0)
    raw = json.loads(out.read_text())
    assert ck.exists()
    assert r.lam == initial.lam and not np.allclose(r.K, initial.K)
    assert ref.lemma3_holds(model, r.K, r.lam) and ref.surfaces_ok(model, r.K, r.S, r.lam)
    assert r.verified and set(r.gamma) == {"z", "effort"} and r.gamma["effort"] <= 1.0
    for c, g in r.gamma.items():
        assert ref.true_worst_h2(model, r.K, c) <= g * (1 + 1e-6), c
        assert ref.analysis_lmi_certifies(model, r.K, r.X[c], g, c), c
    assert len(raw["history"]) == 2 and np.isfinite(raw["history"][0])
    assert raw["heldout"]["seed"] != raw["refine"]["config"]["cases"]["seed"] and raw["heldout"]["n"] == 2
    # the same run as the stored file written before the typed summaries: same keys, in the
    # same order, everywhere but the config (now the records); the same held-out and
    # training figures (seconds aside)
    before = json.loads((Path(__file__).parent / "data" / "refine_v2_mass_spring.json").read_text())
    # (the keys added since: the run's mode, its rejected steps, notes and labels)
    new_keys = {"mode", "rejected", "improved", "notes", "gamma_sources", "reasons", "scales", "sdp_solves"}
    assert new_keys <= set(raw["refine"]) and raw["refine"]["mode"] == "uncapped"
    # (and the peak-limit fields, issue 17: the specification's peak, input_bound, initial_set and
    # each certificate channel's norm)
    peak_keys = {"peak", "input_bound", "initial_set", "norm"}
    # (and the specification's design options, issue 28: the peak tangents and the certificate's)
    peak_keys |= {"peak_beta", "peak_dilation", "peak_steps", "blend_samples", "lmi_surfaces"}
    # (and the region of validity, issue 26: the specification's region, the certificate's region)
    peak_keys |= {"region"}
    # (and the certificate classes, issue 25: `relaxed` became the specification's and the
    # certificate's relaxation and lyapunov records)
    peak_keys |= {"relaxed", "relaxation", "lyapunov"}
    # (and the specification's alternating gain and Lyapunov steps)
    peak_keys |= {"alternations"}

    def prune(d):
        if isinstance(d, dict):
            return {k: prune(v) for k, v in d.items() if k not in peak_keys and k != "config"}
        return [prune(v) for v in d] if isinstance(d, list) else d

    assert {"peak", "input_bound", "initial_set"} <= set(raw["spec"])
    assert key_tree(prune({**raw, "refine": {k: v for k, v in raw["refine"].items() if k not in new_keys}})) \
        == key_tree(prune(before))
    # (to the integrator's tolerance: refine's simulation runs at rtol 1e-5, and its adaptive
    # steps move with the last digits of the design's gains, which differ between machines
    # and library builds: measured 1.8e-6 on control_energy in a fresh environment)
    for part in (raw["heldout"], raw["refine"]["train"]):
        other = before["heldout"] if part is raw["heldout"] else before["refine"]["train"]
        for tag in ("before", "after"):
            for k, v in part[tag].items():
                assert v == pytest.approx(other[tag][k], rel=1e-5), (tag, k)
    cfg = RefineConfig.from_dict(raw["refine"]["config"])
    assert cfg.to_dict() == raw["refine"]["config"] and list(cfg.to_dict()) == list(CONFIG_KEYS)
    assert cfg.optimizer == {"steps": 2, "name": "adam", "lr": 0.02, "schedule": "cosine", "warmup": 0}
    assert cfg.cases == Sampling(train=2, heldout=2, seed=0, heldout_seed=raw["heldout"]["seed"])
    assert cfg.certification == Uncapped() and cfg.lam is None and cfg.law["type"] == "Tracking"
    assert cfg.law["switch"] == {"type": "BoundaryLayer", "width": 0.01}
    assert cfg.simulation["t1"] == 10.0 and cfg.simulation["n_save"] == 401
    assert {k: cfg.cost[k] for k in ("ref_ise", "ref_energy")} == \
        {k: pytest.approx(before["refine"]["config"]["cost"][k], rel=1e-5) for k in ("ref_ise", "ref_energy")}
    out2 = tmp_path / "again.json"
    assert main([*argv[:-1], str(out2)]) == 0
    capsys.readouterr()
    np.testing.assert_array_equal(Design.from_json(out2).K, r.K)
    assert json.loads(out2.read_text())["history"] == raw["history"]
    assert main([*argv[:-1], str(tmp_path / "other.json"), "--lr", "0.05"]) == 2
    assert "another run" in capsys.readouterr().err


def key_tree(d):
    """The nested keys of a JSON object, in order (lists and numbers as leaves)."""
    return [(k, key_tree(v)) for k, v in d.items()] if isinstance(d, dict) else None


def test_fixed_step_training_keeps_the_reported_figures_adaptive(ms_placement):
    """Objective(train_steps=N): the training cost goes through N fixed RK4 steps (close to,
    but not the same number as, the adaptive one), while the held-out "before" summary is
    the adaptive solve's, identical with and without the option."""
    from tsfm_jax.plants import MassSpring
    from tsfm_jax.refinement import Objective, Uncapped, default_simulation
    from tsfm_jax.synthesis import design as make_design

    plant = MassSpring()
    d = make_design(plant, -10.0, plant.design_spec())
    # the CLI test's settings (default simulation, 2 steps, 2 + 2 cases): in one process the
    # adaptive run reuses that test's compiled refinement (compile once per structure)
    runs = {ts: refine(plant, d, optimizer=Optimizer.adam(steps=2), cases=Sampling(train=2, heldout=2),
                       simulation=default_simulation(plant), objective=Objective(train_steps=ts),
                       certification=Uncapped(), progress=False)
            for ts in (None, 1200)}
    a, f = runs[None], runs[1200]
    assert f.config.objective.train_steps == 1200 and a.config.objective.train_steps is None
    assert f.heldout.before == a.heldout.before
    h_a, h_f = float(a.history[0]), float(f.history[0])
    assert h_a != h_f and abs(h_f - h_a) <= 1e-3 * abs(h_a)
    with pytest.raises(ValueError, match="train_steps 1001: the simulation's n_save - 1 = 400 must divide it"):
        refine(plant, d, simulation=default_simulation(plant), objective=Objective(train_steps=1001))
