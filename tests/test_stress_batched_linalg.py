"""Stress: every compiled loop that calls a batched linear-algebra routine, at a large
vmapped batch, under the hang timeout (XLA's CPU thread pools have had re-entrancy hangs
on vmapped graphs; a hang must fail here within minutes, not run into CI's limit).

- the tracking law's per-step solve of eq. (73) and the sliding forms' (S_i B1_i)^-1
  (Example 1, mass-spring, tracking; Example 2, half-car, blended and per-rule mixing),
  simulated from thousands of initial states / load cases with the fixed-step integrator;
- the certified refinement's barrier (Cholesky log-dets of the analysis LMI blocks,
  refinement/smallchol.py) vmapped over as many gain perturbations.

Each batched result is compared case by case with the same cases run alone (the cases
of a vmapped solve do not interact), so a batched routine that returns garbage fails too.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.control import Blended, PerRule, make_law
from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.sim import make_config, sample_load_cases, simulate

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

BATCH = 4096
PICK = (0, 1, 1234, BATCH - 1)


def _case(batch, k):
    return jax.tree_util.tree_map(lambda a: a[k] if getattr(a, "ndim", 0) >= 1 and a.shape[0] == BATCH else a,
                                  batch)


def _check_batched_against_single(plant, law, t1, steps, x0=None):
    """Load cases of `plant` (x0 None) or initial states x0 "BATCH n" of the one plant."""
    cfg = make_config(t1, n_save=11, steps=steps)
    cases = sample_load_cases(plant, BATCH, seed=3) if x0 is None else plant
    r = simulate(cases, law, cfg, x0=x0)
    assert np.asarray(r.ok).all()
    x = np.asarray(r.x)
    assert x.shape[0] == BATCH and np.isfinite(x).all()
    for k in PICK:
        one = simulate(_case(cases, k) if x0 is None else plant, law, cfg, x0=None if x0 is None else x0[k])
        np.testing.assert_allclose(x[k], np.asarray(one.x), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(np.asarray(r.u)[k], np.asarray(one.u), rtol=1e-9, atol=1e-12)


def test_tracking_law_eq73_solve_at_a_large_batch(ms_placement):
    x0 = 0.2 * np.random.default_rng(1).uniform(-1.0, 1.0, (BATCH, 4))
    _check_batched_against_single(MassSpring(), make_law("tracking", ms_placement), 0.5, 200, x0=x0)


@pytest.mark.parametrize("mixing", [PerRule(), Blended()], ids=["per-rule", "blended"])
def test_sliding_mode_inverse_at_a_large_batch(hc_placement, mixing):
    _check_batched_against_single(HalfCar(), make_law("smc", hc_placement, mixing=mixing), 0.2, 200)


def test_barrier_cholesky_at_a_large_batch():
    """The smallchol log-det of many SPD blocks at once equals NumPy's slogdet, one by one."""
    from tsfm_jax.refinement.smallchol import logdet

    rng = np.random.default_rng(0)
    k = 12
    M = rng.standard_normal((BATCH, k, k))
    S = np.einsum("bij,bkj->bik", M, M) + k * np.eye(k)
    got = np.asarray(jax.jit(jax.vmap(logdet))(jnp.asarray(S)))
    want = np.linalg.slogdet(S)[1]
    np.testing.assert_allclose(got, want, rtol=1e-12)
