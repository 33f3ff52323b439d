"""reproduce/example2_peak.py: the road energy of the bump that turns the certified
energy-to-peak gain into a bound on every constraint ratio (closed form of the cosine bump)."""

import dataclasses

import numpy as np
import pytest

from tsfm_jax.plants import HalfCar
from tsfm_jax.reproduce.example2_peak import road_energy


def test_road_energy_is_the_cosine_bumps_closed_form():
    p = HalfCar()
    h, L, V = float(p.bump_height), float(p.bump_length), float(p.speed)
    # each wheel: w = (h/2)(2 pi V / L) sin(2 pi V t / L) for L / V seconds; energy (h pi V / L)^2 L / (2 V)
    per_wheel = (h * np.pi * V / L) ** 2 * L / (2 * V)
    assert road_energy(p) == pytest.approx(np.sqrt(2 * per_wheel), rel=1e-6)
    # a slower car meets the same bump with less road-velocity energy (V^(1/2))
    slow = dataclasses.replace(p, speed=V / 4)
    assert road_energy(slow, t1=6.0) == pytest.approx(np.sqrt(2 * per_wheel) / 2, rel=1e-5)


def test_lambda_scan_keeps_every_row_and_the_pick_is_the_smallest_true_gain(monkeypatch):
    """lambda_scan: one row per lambda with the certified gain and the true worst gain (max of
    the pairs' and the blended grid's), a failed design a row with its error, the others kept;
    PEAK_LAM is among the scanned lambdas. The design is replaced by a stand-in (the scan's
    bookkeeping is tested here; the real designs run in reproduce's full mode)."""
    import types

    from tsfm_jax.reproduce import example2_peak as ep
    from tsfm_jax.synthesis import DesignError

    gains = {-5.0: (40.0, 20.0, 21.0), -15.0: (15.0, 8.0, 8.5), -30.0: (13.0, 9.5, 9.2)}

    def fake_design(plant, lam, spec):
        assert spec.objective == ("constraint",) and spec.peak == ("constraint",)
        if lam == -10.0:
            raise DesignError("infeasible at -10")
        g, pair, blend = gains[lam]
        ch = types.SimpleNamespace(gamma=g, worst_pair=pair, worst_blend=blend)
        return types.SimpleNamespace(certificate=types.SimpleNamespace(channels={"constraint": ch}), verified=True)

    monkeypatch.setattr(ep, "design", fake_design)
    rows = ep.lambda_scan(HalfCar(), lams=(-5.0, -10.0, -15.0, -30.0))
    assert [r["lam"] for r in rows] == [-5.0, -10.0, -15.0, -30.0]
    assert "infeasible at -10" in rows[1]["error"] and "certified_gain" not in rows[1]
    assert [r["true_worst_gain"] for r in rows if "error" not in r] == [21.0, 8.5, 9.5]
    assert rows[2]["certified_gain"] == 15.0 and rows[2]["verified"] is True
    # a lambda already designed is not designed again (fake_design would give (40, 20, 21))
    again = ep.lambda_scan(HalfCar(), lams=(-5.0,), done={-5.0: (fake_design(None, -15.0, ep.PEAK_SPEC), 1.5)})
    assert again == [{"lam": -5.0, "certified_gain": 15.0, "true_worst_gain": 8.5, "verified": True, "seconds": 1.5}]
    assert ep.scan_pick(rows) == -15.0
    assert ep.scan_pick([rows[1]]) is None
    assert ep.PEAK_LAM in ep.LAM_SCAN


def test_report_says_no_certificate_can_reach_the_bound_only_when_the_true_gain_is_above_it():
    from tsfm_jax.reproduce import report

    base = {"quick": True, "date": "d", "seconds": 1.0, "platform": "p", "versions": {}}
    pk = {"lam": -15.0, "h2_lam": -30.0, "road_energy": 0.468, "bound": 2.135, "certified_gain": 15.1,
          "bound_on_bump": 7.07, "bound_holds": False, "simulations": {}}
    above = report.render({**base, "example2_peak": {**pk, "true_worst_gain": 8.46}})
    below = report.render({**base, "example2_peak": {**pk, "true_worst_gain": 1.9}})
    assert "no certificate of this kind can reach it" in above
    assert "no certificate of this kind can reach it" not in below and "does not reach 1" in below
