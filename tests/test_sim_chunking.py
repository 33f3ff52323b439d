"""Large batches run as equal chunks (sim.closed_loop.CHUNK); the chunked result is the
unchunked one, with padding cut off, for batched plants, law stacks and x0 together."""

import jax.numpy as jnp
import numpy as np

import tsfm_jax.sim.closed_loop as cl
from tsfm_jax.control import make_law
from tsfm_jax.plants import HalfCar
from tsfm_jax.sim import make_config, sample_load_cases


def test_chunked_batch_equals_unchunked(monkeypatch, hc_placement):
    plant = HalfCar()
    B = 7  # with CHUNK = 3: 3 chunks of 3, two padded cases cut off
    cases = sample_load_cases(plant, B, seed=1)
    law = make_law("smc", [hc_placement] * B)
    x0 = jnp.asarray(np.random.default_rng(0).normal(scale=1e-3, size=(B, 8)))
    cfg = make_config(0.5, n_save=21)
    ref = cl._unchunked(cases, law, cfg, x0)
    monkeypatch.setattr(cl, "CHUNK", 3)
    got = cl.batch_rollout(cases, law, cfg, x0)
    assert got.x.shape == ref.x.shape == (B, 21, 8)
    np.testing.assert_array_equal(np.asarray(got.status_code), np.asarray(ref.status_code))
    np.testing.assert_allclose(np.asarray(got.x), np.asarray(ref.x), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.asarray(got.u), np.asarray(ref.u), rtol=1e-6, atol=1e-6)
