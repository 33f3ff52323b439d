"""`tune`'s multi-start and the dense route's certified points.

Fast: `within` and `pick_run` on hand-made numbers (a run picked by training cost, never by
held-out cost), the second run's certification (caps: the first run's, i.e. the start
design's certified gammas) and the table's rows. Slow: one quick `tune` on Example 1's
mass-spring with 5 swept lambdas, where a swept design (lambda ~ -3.54) is certified within
the start's gammas, so the second gradient run starts there. Checked against independent
recomputations: the dense rows' `within_start` from their recorded gammas, the two runs'
training costs by an eager per-case rollout (no vmap, no batch compile) under the start's
normalization, and the second run's caps against the start's and the feasible design's
own certified gammas."""

from __future__ import annotations

import types

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.refinement import Certified, Optimizer, Sampling, Uncapped, default_simulation
from tsfm_jax.refinement.tuning import QUICK, TuneResult, _second_caps, pick_run, within


def test_within_is_every_start_channel_at_or_below():
    g0 = {"a": 1.0, "b": 2.0}
    assert within({"a": 1.0, "b": 2.0}, g0) and within({"a": 0.5, "b": 1.0 + 1.0 * (1 + 1e-10)}, g0)
    assert not within({"a": 1.0 + 1e-6, "b": 1.0}, g0)
    assert not within({"a": 0.5}, g0)  # a start channel without a certificate
    assert not within(None, g0) and not within({}, g0)


def _run(verified=True):
    return types.SimpleNamespace(design=types.SimpleNamespace(verified=verified))


def test_pick_run_is_by_training_cost_not_heldout():
    runs = {"from_start": _run(), "from_feasible": _run()}
    assert pick_run(runs, {"gradient_from_start": 0.9, "gradient_from_feasible": 0.8}) == "from_feasible"
    assert pick_run(runs, {"gradient_from_start": 0.8, "gradient_from_feasible": 0.9}) == "from_start"
    assert pick_run(runs, {"gradient_from_start": 0.8, "gradient_from_feasible": 0.8}) == "from_start"  # a tie
    assert pick_run(runs, {"gradient_from_start": float("inf"), "gradient_from_feasible": 2.0}) == "from_feasible"
    unver = {"from_start": _run(), "from_feasible": _run(verified=False)}
    assert pick_run(unver, {"gradient_from_start": 0.9, "gradient_from_feasible": 0.1}) == "from_start"


def test_second_run_keeps_the_first_runs_caps():
    g = types.SimpleNamespace(certified=types.SimpleNamespace(caps={"z": 3.8, "effort": 0.39}))
    c = _second_caps(Certified(mu=1e-4), g)
    assert c.caps == {"z": 3.8, "effort": 0.39} and c.mu == 1e-4
    assert _second_caps(Uncapped(), types.SimpleNamespace(certified=None)) == Uncapped()


def test_table_names_the_winner_and_both_runs():
    ns = types.SimpleNamespace
    runs = {"from_start": ns(design=ns(lam=-4.0, verified=True), initial=ns(lam=-4.0), certified=None,
                            rejected={}, notes=()),
            "from_feasible": ns(design=ns(lam=-3.0, verified=True), initial=ns(lam=-3.1), certified=None,
                                rejected={}, notes=())}
    gam = {k: {"a": 1.0} for k in ("start", "tuned", "gradient_from_start", "gradient_from_feasible",
                                   "dense_best", "dense_feasible", "dense_refined")}
    gam["dense_best"] = {"a": 1.5}
    cost = {k: 1.0 for k in gam}
    res = TuneResult(design=runs["from_feasible"].design, gradient=runs["from_feasible"], start=ns(lam=-4.1, gamma={}),
                     dense=[{}, {}], dense_refined=ns(initial=ns(lam=-2.0), design=ns(lam=-2.0, verified=True)),
                     heldout=cost, gamma=gam, sdp_solves={"tuned": 20, "gradient_from_start": 5, "dense_sweep": 8,
                                                          "gradient_from_feasible": 4, "dense": 12},
                     box=(-8.0, -2.0), seconds={}, runs=runs, won="from_feasible", train=cost,
                     dense_feasible={"lam": -3.1, "train_cost": 1.0, "from": "sweep", "heldout": 1.0,
                                     "gamma": {"a": 1.0}})
    rows = {line.split(" | ")[0].lstrip("| "): line for line in res.table_md().splitlines()[2:]}
    assert rows["gradient: certified refinement, lambda trained (the better by training cost: from feasible)"] \
        .endswith("| yes | 20 |")
    assert rows["gradient run from the dense feasible point (caps: the start's)"].endswith("| yes | 4 |")
    assert rows["dense: best within the start's gammas"].endswith("| yes | 8 |")
    assert rows["dense: best of 2 designs"].endswith("| no | 8 |")
    d = res.to_dict()
    assert d["won"] == "from_feasible" and d["selected_by"] == "training cost"
    assert d["gradient_runs"]["from_feasible"]["lam_start"] == -3.1


# ------------------------------------------------------------------ one quick tune (slow)
@pytest.fixture(scope="module")
def ms_tune():
    from tsfm_jax.plants import MassSpring
    from tsfm_jax.refinement import tune

    plant = MassSpring()
    sim = default_simulation(plant, n_save=QUICK["n_save"])
    res = tune(plant, optimizer=Optimizer.adam(QUICK["steps"]),
               cases=Sampling(train=QUICK["cases"], heldout=QUICK["heldout_cases"]), simulation=sim, n_dense=5)
    return plant, sim, res


def _eager_train_costs(plant, sim, res, designs: dict) -> dict:
    """Mean training cost of each design, normalized by the start's training means: one
    eager rollout per case (sim.rollout under a per-case jit, no vmap)."""
    from tsfm_jax.refinement.law import law_kind, training_law, with_gains
    from tsfm_jax.sim import rollout

    law = training_law(plant, res.start, None)
    cost = plant.default_cost(law_kind(law))
    cases = plant.sample(QUICK["cases"], 0)
    one = eqx.filter_jit(lambda p, lw, x0: cost.metrics(rollout(p, lw, sim, x0), p))

    def metrics(d):
        lw = with_gains(law, jnp.asarray(d.K), jnp.asarray(d.S), jnp.asarray(float(d.lam)))
        per = [one(jax.tree_util.tree_map(lambda v, i=i: v[i], cases.plant), lw, cases.x0[i])
               for i in range(QUICK["cases"])]
        return {k: jnp.stack([m[k] for m in per]) for k in per[0]}

    norm = cost.normalized(metrics(res.start))
    return {k: float(np.mean([norm.from_metrics({n: v[i] for n, v in mt.items()}) for i in range(QUICK["cases"])]))
            for k, mt in ((k, metrics(d)) for k, d in designs.items())}


@pytest.mark.slow
def test_dense_rows_within_start_from_their_gammas(ms_tune):
    _, _, res = ms_tune
    g0 = res.gamma["start"]
    rows = [r for r in res.dense if "error" not in r]
    assert rows and any(r["within_start"] for r in rows)
    for r in rows:
        ga = r["gamma_analysis"]
        assert r["within_start"] == (set(ga) >= set(g0) and all(ga[c] <= g0[c] * (1 + 1e-9) for c in g0))
    fe = res.dense_feasible
    cands = [r for r in rows if r["within_start"] and r["verified"]]
    best = min(cands, key=lambda r: r["train_cost"])
    assert fe["from"] == "sweep" and fe["lam"] == best["lam"] and fe["train_cost"] == best["train_cost"]
    assert fe["train_cost"] < res.train["start"]


@pytest.mark.slow
def test_second_run_is_capped_at_the_start_gammas(ms_tune):
    _, _, res = ms_tune
    assert set(res.runs) == {"from_start", "from_feasible"}
    g0, own = res.gamma["start"], res.dense_feasible["gamma"]
    caps = res.runs["from_feasible"].certified.caps
    assert caps == pytest.approx(res.runs["from_start"].certified.caps, rel=0, abs=0)
    assert caps == pytest.approx(g0, rel=1e-12)
    # the feasible design certifies strictly less on some channel: its own gammas are other caps
    assert any(own[c] < g0[c] * (1 - 1e-3) for c in g0)
    assert res.runs["from_feasible"].initial.lam == pytest.approx(res.dense_feasible["lam"])
    assert all(res.within_start()[k] for k in ("tuned", "gradient_from_start", "gradient_from_feasible"))


@pytest.mark.slow
def test_multistart_picks_the_lower_training_cost(ms_tune):
    plant, sim, res = ms_tune
    designs = {"start": res.start, **{f"gradient_{k}": r.design for k, r in res.runs.items()}}
    eager = _eager_train_costs(plant, sim, res, designs)
    for k, v in eager.items():
        assert v == pytest.approx(res.train[k], rel=1e-4), k
    better = min(res.runs, key=lambda k: eager[f"gradient_{k}"])
    assert res.won == better and res.design is res.runs[better].design
    assert res.heldout["tuned"] == res.heldout[f"gradient_{better}"]
