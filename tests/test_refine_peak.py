"""Refinement of a design with peak limits (issue 17 item 6): the fixed-gain certificate
(refine.certify_fixed, design.certify_gains(input_bound=...)) re-derives the peak channels by
their energy-to-peak gain and the peak input bound for the moved gains, against independent
numbers (Gramian peak gains of every pair, simulated peaks from the initial set); the barrier
caps H2 channels only and refuses a cap on a peak channel."""

import dataclasses
import importlib

import numpy as np
import pytest

from tsfm_jax.control import PDC
from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.plants import InvertedPendulum
from tsfm_jax.refinement.capped import resolve_caps
from tsfm_jax.sim import make_config, simulate
from tsfm_jax.synthesis import Clarabel, design
from tsfm_jax.synthesis.peak import peak_gain

recertify = importlib.import_module("tsfm_jax.refinement.recertify")
BOX = InitialSet.box([-0.3, -0.5], [0.3, 0.5])


@pytest.fixture(scope="module")
def peak_design():
    plant = InvertedPendulum()
    spec = dataclasses.replace(plant.design_spec(), peak=("effort",), input_bound=100.0, initial_set=BOX)
    d = design(plant, plant.default_lam(), spec, solver=Clarabel())
    assert d.verified, d.reasons
    return plant, d


def _pair_peak(model, K, c):
    B2, C, D = (np.asarray(a) for a in model.channel(c))
    return max(peak_gain(np.asarray(model.A[i] + model.B1[i] @ K[j]), B2[i], C[i] + D[i] @ K[j])
               for i in range(model.r) for j in range(model.r))


def test_fixed_gain_certificate_keeps_peak_channels_and_the_input_bound(peak_design):
    plant, d = peak_design
    model = plant.ts_model()
    # gains moved away from the design's (a refinement's output, here by hand)
    K = np.asarray(d.K) * 1.05
    c = recertify.certify_fixed(model, K, d, solver=Clarabel())
    ch = c.channels["effort"]
    assert ch.norm == "peak" and ch.Z is None  # the peak gain, not an H2 bound
    assert _pair_peak(model, K, "effort") <= c.gamma["effort"] * (1 + 1e-6)
    assert c.channels["angle"].norm != "peak"
    ib = c.input_bound
    assert ib is not None and ib.u_max == (100.0,)
    # the bound for these gains, against the nonlinear plant started from the set (no gust)
    calm = plant.__class__(gust=0.0)
    x0 = BOX.sample(np.random.default_rng(1), 64)
    res = simulate(calm, PDC(K=K, lam=d.lam), make_config(5.0), x0=x0)
    assert float(np.max(np.abs(np.asarray(res.u)))) <= ib.mu[0]
    # a gain set whose bound exceeds the limit is not verified, and the reason names the input
    c_big = recertify.certify_fixed(model, np.asarray(d.K) * 3.0, d, solver=Clarabel())
    assert c_big.input_bound.mu[0] > 100.0
    assert not c_big.verified and any("input" in r for r in c_big.reasons), c_big.reasons


def test_caps_leave_peak_channels_out(peak_design):
    plant, d = peak_design
    start = recertify.certify_fixed(plant.ts_model(), d.K, d, solver=Clarabel())
    assert set(resolve_caps(None, start, d.spec)) == {"angle"}
    with pytest.raises(ValueError, match="caps: channel 'effort' is a peak"):
        resolve_caps({"effort": 1.0}, start, d.spec)
