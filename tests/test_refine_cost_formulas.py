"""The refinement's per-case costs (core/costs.py) against their formulas by hand:
Example 2, J = (rms_heave / ref_heave + rms_pitch / ref_pitch) / 2
+ w sum_k relu(ratio_k - target)^2; Example 1, J = ise / ref_ise + w_e energy / ref_energy;
a case that did not finish costs NaN; `normalized` sets the references to batch means."""

import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.core import HalfCarCost, TrackingCost


def test_half_car_cost_by_hand():
    mt = {"rms_heave": jnp.array([1.2, 0.4, 2.0]), "rms_pitch": jnp.array([0.5, 0.3, 0.1]),
          "stroke_ratio": jnp.array([0.5, 1.1, 0.2]), "tire_load_ratio": jnp.array([0.99, 0.2, 0.3]),
          "force_ratio": jnp.array([1.5, 0.96, 0.1]), "ok": jnp.array([True, True, False])}
    c = HalfCarCost().normalized(mt)
    ref_h, ref_p = np.mean([1.2, 0.4, 2.0]), np.mean([0.5, 0.3, 0.1])  # every case, as passed
    assert c.ref_heave == pytest.approx(ref_h) and c.ref_pitch == pytest.approx(ref_p)
    J = np.asarray(c.from_metrics(mt))
    target, w = 0.97, 100.0
    want0 = 0.5 * (1.2 / ref_h + 0.5 / ref_p) + w * ((0.99 - target) ** 2 + (1.5 - target) ** 2)
    want1 = 0.5 * (0.4 / ref_h + 0.3 / ref_p) + w * (1.1 - target) ** 2  # 0.96 < target: no penalty
    np.testing.assert_allclose(J[:2], [want0, want1], rtol=1e-12)
    assert np.isnan(J[2])


def test_tracking_cost_by_hand():
    mt = {"tracking_ise": jnp.array([0.2, 0.6]), "control_energy": jnp.array([3.0, 1.0]),
          "ok": jnp.array([True, False])}
    c = TrackingCost().normalized(mt)
    assert c.ref_ise == pytest.approx(0.4) and c.ref_energy == pytest.approx(2.0)
    J = np.asarray(c.from_metrics(mt))
    assert J[0] == pytest.approx(0.2 / 0.4 + 0.1 * 3.0 / 2.0, rel=1e-12)
    assert np.isnan(J[1])
