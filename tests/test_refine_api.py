"""refine() end to end on the half-car (slow) and the CLI's argument errors (fast)."""

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from tsfm_jax.cli import main
from tsfm_jax.design import Design, Specification, design
from tsfm_jax.plants import HalfCar
from tsfm_jax.refine import Adam, Sampling, lam_residuals_jax, refine


def test_cli_errors(tmp_path, capsys):
    assert main(["refine", "half-car", "--design", str(tmp_path / "missing.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"lam": -1.0}))
    assert main(["refine", "half-car", "--design", str(bad), "--steps", "-1"]) == 2


def test_typed_configuration_and_deprecated_flat_keywords():
    """refine() is configured by typed records (checked when built); the earlier flat
    keywords are aliases (one DeprecationWarning each, naming the record field and the
    removal release) that fill the same records; mixing a record with its keywords, or an
    unknown keyword, is refused before anything is compiled."""
    from tsfm_jax._aliases import REMOVAL
    from tsfm_jax.refine import Adam, Guards, Law, Objective, Sampling, Simulation
    from tsfm_jax.refine.config import resolve

    names = ("optimiser", "sampling", "objective", "guards", "simulation", "law")
    flat = {"steps": 3, "lr": 0.1, "cases": 4, "heldout_cases": 5, "t1": 1.5, "eps": 0.05, "law": "smc",
            "agg": "cvar", "cond_max": 1e5}
    with pytest.warns(DeprecationWarning) as rec:
        got = resolve("refine", dict.fromkeys(names), flat)
    msgs = [str(w.message) for w in rec]
    assert len(msgs) == len(flat) and all(f"removed in {REMOVAL}" in m for m in msgs)
    assert "refine: 'steps' is deprecated, use 'optimiser=Adam(steps=...)'" in msgs[0]
    assert any("'law' is deprecated, use 'law=Law(kind=...)'" in m for m in msgs)
    assert got["optimiser"] == Adam(steps=3, lr=0.1)
    assert got["sampling"] == Sampling(cases=4, heldout_cases=5)
    assert got["simulation"] == Simulation(t1=1.5) and got["law"] == Law(kind="smc", eps=0.05)
    assert got["objective"] == Objective(agg="cvar") and got["guards"] == Guards(cond_max=1e5)
    assert Law().form == "rule"  # eq. (24) by default
    for bad, match in ((lambda: Adam(lr=-1.0), "lr: must be a positive"),
                       (lambda: Adam(schedule="step"), "schedule: expected one of"),
                       (lambda: Sampling(seed=3, heldout_seed=3), "heldout_seed: must differ"),
                       (lambda: Law(form="mixed"), "form: expected one of"),
                       (lambda: Objective(agg="median"), "agg: expected one of")):
        with pytest.raises(ValueError, match=match):
            bad()
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="steps= sets a field of `optimiser`"):
        resolve("refine", {**dict.fromkeys(names), "optimiser": Adam()}, {"steps": 3})
    with pytest.raises(TypeError, match=r"unexpected keyword argument\(s\) \['stepz'\]"):
        resolve("refine", dict.fromkeys(names), {"stepz": 3})
    with pytest.raises(ValueError, match="design: expected a Design"):
        refine(HalfCar(), {"K": np.zeros((8, 2, 8))}, Adam(steps=1))


#: a valid value for each flat keyword of the earlier refine()
FLAT_VALUES = {"steps": 7, "lr": 0.05, "schedule": "constant", "warmup": 2, "checkpoint": "ck.npz",
               "checkpoint_every": 3, "resume": False, "stop_after": 4, "cases": 5, "heldout_cases": 6, "seed": 2,
               "heldout_seed": 9, "cost": "a cost", "agg": "max", "cvar_alpha": 0.5, "batch_size": 2,
               "h2_weight": 0.5, "cond_max": 1e4, "stab_margin": 0.2, "bound_weight": 3.0, "t1": 2.0,
               "n_save": 51, "rtol": 1e-6, "atol": 1e-9, "max_steps": 999, "train_steps": 800, "law": "tracking",
               "form": "blended", "eps": 0.02, "margin": 0.3}


@pytest.mark.parametrize("old", sorted(FLAT_VALUES))
def test_each_flat_keyword_of_refine_is_an_alias(old):
    """Every row of the alias table for refine: a DeprecationWarning naming the record field
    and the removal release, and the same record as the one built with the field."""
    from tsfm_jax._aliases import ALIASES, REMOVAL
    from tsfm_jax.refine.config import _FLAT, RECORDS, resolve

    rec, field = _FLAT[old]
    assert ("refine", old) in ALIASES
    names = dict.fromkeys(RECORDS)
    with pytest.warns(DeprecationWarning, match=rf"refine: '{old}' is deprecated, use "
                                                rf"'{rec}={RECORDS[rec].__name__}\({field}=...\)' "
                                                rf"\(removed in {REMOVAL}\)"):
        got = resolve("refine", names, {old: FLAT_VALUES[old]})
    assert got[rec] == RECORDS[rec](**{field: FLAT_VALUES[old]})
    assert all(got[r] == cls() for r, cls in RECORDS.items() if r != rec)


def test_flat_values_cover_the_alias_table():
    from tsfm_jax._aliases import ALIASES

    assert {old for (where, old) in ALIASES if where == "refine"} == set(FLAT_VALUES)


def test_adam_loop_and_make_objective_flat_keywords_are_aliases():
    """adam_loop(loss, theta0, Adam(...)) and make_objective(param, model, Objective(...),
    Guards(...)): the earlier flat keywords warn (removal release named) and give the same
    run and the same objective value."""
    import jax.numpy as jnp
    from test_refine_params import LAM, small_model

    from tsfm_jax._aliases import REMOVAL
    from tsfm_jax.refine import Adam, Guards, Objective, Parametrization, adam_loop, make_objective

    def loss(x, key):
        return jnp.sum((x - 2.0) ** 2), {"feasible": jnp.asarray(True)}

    new = adam_loop(loss, jnp.zeros(2), Adam(steps=5, lr=0.1, schedule="constant"), progress=False)
    with pytest.warns(DeprecationWarning, match=rf"adam_loop: 'lr' is deprecated, use 'optimiser=Adam\(lr=...\)' "
                                                rf"\(removed in {REMOVAL}\)"):
        old = adam_loop(loss, jnp.zeros(2), steps=5, lr=0.1, schedule="constant", progress=False)
    np.testing.assert_array_equal(old.history, new.history)
    with pytest.raises(TypeError, match="unexpected keyword"):
        adam_loop(loss, jnp.zeros(2), cases=3)

    model = small_model()
    d = design(model, LAM, Specification(objective="z", lmi_surfaces=False))
    p = Parametrization.from_design(d, *[np.asarray(v) for v in d.spec.scaling])
    f_new = make_objective(p, model, Objective(h2_weight=1.0), Guards(stab_margin=0.05), h2_channels=("z",))
    with pytest.warns(DeprecationWarning, match="make_objective: 'stab_margin' is deprecated, use "
                                                r"'guards=Guards\(stab_margin=...\)'"):
        f_old = make_objective(p, model, h2_weight=1.0, stab_margin=0.05, h2_channels=("z",))
    th = p.init()
    assert float(f_old(th, None)[0]) == float(f_new(th, None)[0])


def test_refined_file_round_trips_with_the_keys_of_before():
    """A refined design file written before the typed summaries (tests/data, from the CLI:
    mass-spring, lambda = -10, 2 steps, 2 + 2 cases) reads into the records and writes back
    the same keys and numbers (heldout, refine.train / certificate / config)."""
    from tsfm_jax.refine import CertificateComparison, Comparison, RefineConfig

    raw = json.loads((Path(__file__).parent / "data" / "refine_v2_mass_spring.json").read_text())
    held = Comparison.from_dict(raw["heldout"])
    assert held.to_dict() == raw["heldout"] and list(held.to_dict()) == list(raw["heldout"])
    assert held.n == 2 and held.seed == 1000003 and held.before.metrics["tracking_ise"] > 0
    assert held.change == pytest.approx(raw["heldout"]["after"]["cost"] / raw["heldout"]["before"]["cost"] - 1)
    ref = raw["refine"]
    for cls, key in ((Comparison, "train"), (CertificateComparison, "certificate"), (RefineConfig, "config")):
        back = cls.from_dict(ref[key]).to_dict()
        assert back == ref[key] and list(back) == list(ref[key]), key
        assert json.loads(json.dumps(back)) == ref[key]
    cfg = RefineConfig.from_dict(ref["config"])
    assert cfg.optimiser.steps == 2 and cfg.law.kind == "tracking" and cfg.simulation.t1 == 10.0
    cert = CertificateComparison.from_dict(ref["certificate"])
    assert cert.after.verified and cert.after.within_bounds == {"effort": True}
    assert Design.from_dict(raw).verified


@pytest.mark.slow
def test_refine_half_car_end_to_end(tmp_path):
    plant = HalfCar()
    d = design(plant.ts_model(), -30.0, Specification(objective=("ride", "constraint"), lmi_surfaces=False))
    r = refine(plant, d, Adam(steps=3, lr=0.02), sampling=Sampling(cases=2, heldout_cases=2, seed=0),
               progress=False)  # certified (the default): every accepted step within the start's gammas
    assert r.certified is not None
    assert r.certified.max_over_caps() <= 1.0
    assert r.heldout.seed != r.config.sampling.seed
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
    assert raw["heldout"]["seed"] != raw["refine"]["config"]["seed"] and raw["heldout"]["n"] == 2
    # the same run as the stored file written before the typed summaries: same keys, in the
    # same order, everywhere; the same held-out and training figures (seconds aside)
    before = json.loads((Path(__file__).parent / "data" / "refine_v2_mass_spring.json").read_text())
    # (the keys added since: the run's mode, its rejected steps, notes and labels)
    new_keys = {"mode", "rejected", "improved", "notes", "gamma_sources", "reasons", "scales", "sdp_solves"}
    assert new_keys <= set(raw["refine"]) and raw["refine"]["mode"] == "uncapped"
    # (and the peak-limit fields, issue 17: the specification's peak, input_bound, initial_set and
    # each certificate channel's norm)
    peak_keys = {"peak", "input_bound", "initial_set", "norm"}
    # (and the specification's design options, issue 28: the peak tangents and the certificate's)
    peak_keys |= {"peak_beta", "peak_dilation", "peak_steps", "blend_samples", "lmi_surfaces"}

    def prune(d):
        if isinstance(d, dict):
            return {k: prune(v) for k, v in d.items() if k not in peak_keys}
        return [prune(v) for v in d] if isinstance(d, list) else d

    assert {"peak", "input_bound", "initial_set"} <= set(raw["spec"])
    assert key_tree(prune({**raw, "refine": {k: v for k, v in raw["refine"].items() if k not in new_keys}})) \
        == key_tree(prune(before))
    for part in (raw["heldout"], raw["refine"]["train"]):
        other = before["heldout"] if part is raw["heldout"] else before["refine"]["train"]
        for tag in ("before", "after"):
            for k, v in part[tag].items():
                assert v == pytest.approx(other[tag][k], rel=1e-6), (tag, k)
    assert raw["refine"]["config"] == before["refine"]["config"]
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
    """Simulation(train_steps=N): the training cost goes through N fixed RK4 steps (close to,
    but not the same number as, the adaptive one), while the held-out "before" summary is
    the adaptive solve's, identical with and without the option."""
    from tsfm_jax.design import design as make_design
    from tsfm_jax.plants import MassSpring
    from tsfm_jax.refine import Adam, Sampling, Simulation

    plant = MassSpring()
    d = make_design(plant, -10.0, plant.design_spec())
    runs = {ts: refine(plant, d, Adam(steps=1), sampling=Sampling(cases=2, heldout_cases=2),
                       simulation=Simulation(n_save=101, train_steps=ts), certify=False, progress=False)
            for ts in (None, 1000)}
    a, f = runs[None], runs[1000]
    assert f.config.simulation.train_steps == 1000 and a.config.simulation.train_steps is None
    assert f.heldout.before == a.heldout.before
    h_a, h_f = float(a.history[0]), float(f.history[0])
    assert h_a != h_f and abs(h_f - h_a) <= 1e-3 * abs(h_a)
    with pytest.raises(ValueError, match="train_steps: n_save - 1 = 100 must divide it"):
        Simulation(n_save=101, train_steps=1001)
