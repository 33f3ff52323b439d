"""Example 2's certificate along the bump (reproduce/example2_peak.py): the matched term and
the tire rows' true-load scale against the plant's own functions, the simulation cross-check,
the report's lines; slow: the shipped peak design's certified ratios against dense DOP853
solves of the frozen loop at the corners of the mass box."""

from __future__ import annotations

import dataclasses
import itertools

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

from tsfm_jax.plants import HalfCar
from tsfm_jax.reproduce import example2_peak as ep, report


def test_matched_gain_and_row_scale_match_the_plant():
    p = HalfCar()
    x = np.random.default_rng(1).normal(size=8)
    np.testing.assert_allclose(ep.matched_gain(p) @ x, np.asarray(p.actuator_term(jnp.asarray(x))), rtol=1e-14)
    theta = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.3, 0.8, 0.5]])
    scale = ep._row_scale(p)(theta)
    nominal = p.outputs(jnp.eye(8)[2] + jnp.eye(8)[3], jnp.zeros(2))
    for th, sc in zip(theta, scale, strict=True):
        ms, muf, mur = ep._masses(p, th)
        q = dataclasses.replace(p, ms=ms, muf=muf, mur=mur)
        z = q.outputs(jnp.eye(8)[2] + jnp.eye(8)[3], jnp.zeros(2))  # the metrics' tire-load rows
        np.testing.assert_allclose(sc[2:4], np.asarray(z[4:6] / nominal[4:6]), rtol=1e-12)
        np.testing.assert_array_equal(sc[[0, 1, 4, 5]], 1.0)
    assert scale[0, 2] < 1.0 < scale[1, 2]  # theta = 0: the heavy masses, larger static loads, smaller ratios


def test_simulation_above_the_bound_makes_it_unverified():
    b = {"bound": 0.9, "by_metric": {"max_stroke_ratio": 0.6, "max_tire_load_ratio": 0.7, "max_force_ratio": 0.9},
         "verified": True, "holds": True, "reasons": []}
    ok = ep.check_against_simulation(b, {"max_stroke_ratio": 0.5, "max_tire_load_ratio": 0.7,
                                         "max_force_ratio": 0.85}, "PDC")
    assert ok["verified"] and ok["holds"]
    bad = ep.check_against_simulation(b, {"max_stroke_ratio": 0.61, "max_tire_load_ratio": 0.7,
                                          "max_force_ratio": 0.85}, "PDC")
    assert not bad["verified"] and not bad["holds"] and "max_stroke_ratio" in bad["reasons"][0]


def test_report_says_hold_certified_only_when_certified_and_simulated_below_one():
    base = {"quick": True, "date": "d", "seconds": 1.0, "platform": "p", "versions": {}}
    bump = {"bound": 0.97, "by_metric": {"max_stroke_ratio": 0.65, "max_tire_load_ratio": 0.79,
                                         "max_force_ratio": 0.97}, "verified": True, "holds": True, "reasons": [],
            "centre_worst": 0.93, "first_order_worst": 0.958, "remainder": 0.02, "cells": [2, 1, 1], "dt": 5e-4,
            "seconds": 10.0}
    sims = {"peak design, sliding mode": {"worst_constraint_ratio": 0.952},
            "peak design, PDC": {"worst_constraint_ratio": 0.951}}
    pk = {"lam": -15.0, "h2_lam": -30.0, "road_energy": 0.468, "bound": 2.135, "certified_gain": 15.1,
          "bound_on_bump": 7.07, "bound_holds": False, "true_worst_gain": 8.46, "simulations": sims,
          "bump": bump, "bump_bound_holds": True}
    text = report.render({**base, "example2_peak": pk})
    assert "hold, certified" in text and "every constraint ratio <= 0.97" in text
    assert "does not have this limit" in text
    worse = {**sims, "peak design, sliding mode": {"worst_constraint_ratio": 1.02}}
    assert "hold, certified" not in report.render({**base, "example2_peak": {**pk, "simulations": worse}})
    unver = {**bump, "verified": False, "holds": False, "reasons": ["PDC simulation: x above"]}
    text = report.render({**base, "example2_peak": {**pk, "bump": unver, "bump_bound_holds": False}})
    assert "hold, certified" not in text and "unverified (PDC simulation: x above)" in text


def test_bump_claim_row_is_decided_by_the_certificate_and_rendered_beside_the_papers():
    """The peak stage's claim: holds exactly when the (simulation-checked) bump certificate
    holds; REPORT.md's claims table has it as its own labelled row after Example 2's."""
    base = {"quick": True, "date": "d", "seconds": 1.0, "platform": "p", "versions": {}}
    bump = {"bound": 0.97, "by_metric": {"max_stroke_ratio": 0.65, "max_tire_load_ratio": 0.79,
                                         "max_force_ratio": 0.97}, "verified": True, "holds": True, "reasons": []}
    sims = {"peak design, PDC": {"cases": 64, "worst_constraint_ratio": 0.951}}
    pk = {"lam": -15.0, "simulations": sims, "bump": bump}
    c = ep.bump_claim(pk)
    assert c["holds"] is True and c["claim"] == ep.BUMP_CLAIM and "0.97" in c["evidence"] and "64" in c["evidence"]
    over = ep.bump_claim({**pk, "bump": {**bump, "bound": 1.03, "holds": False}})
    assert over["holds"] is False and "1.03" in over["evidence"]
    checked = ep.check_against_simulation(bump, {"max_force_ratio": 0.99}, "PDC")  # simulated above the bound
    bad = ep.bump_claim({**pk, "bump": checked})
    assert bad["holds"] is False and "UNVERIFIED" in bad["evidence"]
    assert ep.bump_claim({"lam": -15.0, "error": "infeasible"})["holds"] is False
    assert ep.bump_claim({**pk, "bump": {"error": "LinAlgError: x", "verified": False}})["holds"] is False
    e2 = {"claims": {"constraints_hold": {"holds": True, "evidence": "H2 design, nominal masses, simulated"}}}
    text = report.render({**base, "example2": e2,
                          "example2_peak": {**pk, "claims": {"constraints_certified_along_bump": c}}})
    table = text[text.index("The paper's claims, tested"):]
    i, j = table.index("constraints hold |"), table.index(ep.BUMP_CLAIM)
    assert i < j and "| Example 2, peak design |" in table[table.rfind("\n", 0, j):j]


@pytest.mark.slow
def test_shipped_peak_design_bound_covers_dense_corner_solves():
    from tsfm_jax.synthesis import as_system, design
    from tsfm_jax.synthesis.bump import memberships

    p = HalfCar()
    d = design(p, ep.PEAK_LAM, ep.PEAK_SPEC)
    K = np.asarray(d.K)
    b = ep.bump_certificate(p, K, quick=True)
    assert b["verified"], b["reasons"]
    sysm, sec, road, G, scale = as_system(p), p.sector(), ep.bump_road(p), ep.matched_gain(p), ep._row_scale(p)
    ev = sorted({0.0, 4.0, *road.delays, *(t + road.duration for t in road.delays)})
    worst = np.zeros(6)
    for th in itertools.product((0.0, 1.0), repeat=3):
        h = memberships(sec.rules, th)
        Kh = np.tensordot(h, K, 1)
        Acl = np.tensordot(h, sysm.A, 1) + np.tensordot(h, sysm.B1, 1) @ (Kh + G)
        rows = (sysm.C[0] + sysm.D[0] @ Kh)[list(ep.BUMP_ROWS)]
        x = np.zeros(8)
        for a, c in itertools.pairwise(ev):
            s = scipy.integrate.solve_ivp(lambda t, x, Acl=Acl: Acl @ x + sysm.B2[0] @ road(t), (a, c), x, method="DOP853",
                                          rtol=1e-10, atol=1e-12, t_eval=np.linspace(a, c, 8001))
            worst = np.maximum(worst, np.abs(rows @ s.y).max(axis=1) * scale(np.asarray(th)[None])[0])
            x = s.y[:, -1]
    bound = np.array(list(b["rows"].values()))
    assert np.all(bound >= worst), (bound, worst)
    assert np.all(bound <= worst + 0.05), (bound, worst)


def test_lambda_scan_carries_the_bump_bound_and_picks_by_it(monkeypatch):
    """lambda_scan with a bump callable: each row's verified bump bound (None when unverified),
    and scan_pick by it (the stand-in designs and bounds test the bookkeeping only)."""
    import types

    gains = {-10.0: 9.0, -15.0: 8.5, -20.0: 8.6}
    bounds = {-10.0: (0.99, True), -15.0: (0.97, True), -20.0: (0.5, False)}

    def fake_design(plant, lam, spec):
        ch = types.SimpleNamespace(gamma=2 * gains[lam], worst_pair=gains[lam], worst_blend=gains[lam])
        return types.SimpleNamespace(certificate=types.SimpleNamespace(channels={"constraint": ch}), verified=True,
                                     lam=lam)

    monkeypatch.setattr(ep, "design", fake_design)
    rows = ep.lambda_scan(HalfCar(), lams=(-10.0, -15.0, -20.0),
                          bump=lambda d: {"bound": bounds[d.lam][0], "verified": bounds[d.lam][1]})
    assert [r["bump_bound"] for r in rows] == [0.99, 0.97, None]
    assert [r["bump_verified"] for r in rows] == [True, True, False]
    assert ep.scan_pick(rows, "bump_bound") == -15.0 and ep.scan_pick(rows) == -15.0
    assert "bump_bound" not in ep.lambda_scan(HalfCar(), lams=(-10.0,))[0]
