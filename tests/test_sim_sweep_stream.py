"""Streaming sweeps (sim.sweep_cases): chunks drawn on the fly, resumable on disk, shared by
processes (jax.distributed). References: `simulate` + `metrics` run directly on the same
cases; the single-process sweep for the multi-process one."""

import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from tsfm_jax.control import make_law, placement_design
from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.sim import SweepCasesResult, chunk_cases, make_config, metrics, simulate, sweep_cases

T1, NSAVE = 0.3, 7


@pytest.fixture(scope="module")
def hc_law():
    return make_law("smc", placement_design(HalfCar().ts_model(), -10.0))


def _direct(plant, law, n, chunk, seed):
    """The same cases through simulate + metrics, one chunk at a time (no sweep code)."""
    out = []
    for c in range(-(-n // chunk)):
        p, k = chunk_cases(plant, n, chunk, c, seed)
        m = metrics(simulate(p, law, make_config(T1, n_save=NSAVE)), p)
        out.append(np.asarray(m["rms_heave"])[:k])
    return np.concatenate(out)


def test_chunk_cases_are_in_the_boxes_and_independent_of_order():
    p = HalfCar()
    a, k = chunk_cases(p, 10, 4, 2, seed=5)  # the last chunk: 2 real cases, padded to 4
    assert k == 2 and np.asarray(a.ms).shape == (4,)
    ms = np.asarray(a.ms)
    assert np.all((ms >= 621) & (ms <= 759)) and ms[2] == ms[1] == ms[3]
    b, _ = chunk_cases(p, 10, 4, 2, seed=5)
    np.testing.assert_array_equal(np.asarray(b.mur), np.asarray(a.mur))
    c, _ = chunk_cases(p, 10, 4, 1, seed=5)
    assert not np.allclose(np.asarray(c.ms), ms)
    with pytest.raises(ValueError, match="index"):
        chunk_cases(p, 10, 4, 3)
    with pytest.raises(ValueError, match="plant"):
        chunk_cases(MassSpring(), 10, 4, 0)


def test_sweep_cases_resumes_and_matches_direct(tmp_path, hc_law):
    cfg = make_config(T1, n_save=NSAVE)
    plant = HalfCar()
    first = sweep_cases(plant, hc_law, cfg, 5, chunk=2, directory=tmp_path, max_chunks=1)
    assert not first.complete and first.chunks_run == 1
    done = sweep_cases(plant, hc_law, cfg, 5, chunk=2, directory=tmp_path)
    assert isinstance(done, SweepCasesResult) and done.cases == 5 and done.chunks == 3
    assert done.complete and done.chunks_loaded == 1 and done.chunks_run == 2 and done.cases_run == 3
    assert done.status.shape == (5,) and done.status_counts == {0: 5}
    np.testing.assert_allclose(done.metrics["rms_heave"], _direct(plant, hc_law, 5, 2, 0), rtol=1e-9)
    lean = sweep_cases(plant, hc_law, cfg, 5, chunk=2, directory=tmp_path, collect=False)
    assert lean.chunks_run == 0 and lean.metrics is None and lean.status is None and lean.status_counts == {0: 5}
    with pytest.raises(ValueError, match="directory"):
        sweep_cases(plant, hc_law, cfg, 5, chunk=2, seed=1, directory=tmp_path)
    with pytest.raises(ValueError, match="process_index"):
        sweep_cases(plant, hc_law, cfg, 5, process_index=2, process_count=2, directory=tmp_path)


def test_processes_split_chunks_and_together_equal_one(tmp_path, hc_law):
    """The chunk assignment of a 2-process sweep, played in one process: each 'process'
    runs its chunks into one directory; the union equals the single-process sweep."""
    cfg = make_config(T1, n_save=NSAVE)
    plant = HalfCar()
    shared, alone = tmp_path / "shared", tmp_path / "alone"
    p1 = sweep_cases(plant, hc_law, cfg, 5, chunk=2, directory=shared, process_index=1, process_count=2,
                     collect=False)
    assert p1.chunks_run == 1  # chunk 1 only
    ref = sweep_cases(plant, hc_law, cfg, 5, chunk=2, directory=alone)
    both = sweep_cases(plant, hc_law, cfg, 5, chunk=2, directory=shared)  # runs 0 and 2, loads 1
    assert both.chunks_run == 2 and both.chunks_loaded == 1
    for k, v in ref.metrics.items():
        np.testing.assert_array_equal(both.metrics[k], v)
    np.testing.assert_array_equal(both.status, ref.status)


@pytest.mark.slow
def test_two_jax_distributed_processes_equal_single_process(tmp_path):
    """Two local CPU processes joined by jax.distributed share one sweep; process 0's
    collected result equals a single-process sweep of the same cases."""
    code = textwrap.dedent("""
        import sys, numpy as np, jax
        pid, port, d = int(sys.argv[1]), sys.argv[2], sys.argv[3]
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(coordinator_address="127.0.0.1:" + port, num_processes=2,
                                   process_id=pid, initialization_timeout=120)
        import tsfm_jax
        from tsfm_jax.control import make_law, placement_design
        from tsfm_jax.plants import HalfCar
        from tsfm_jax.sim import make_config, sweep_cases
        law = make_law("smc", placement_design(HalfCar().ts_model(), -10.0))
        out = sweep_cases(HalfCar(), law, make_config(0.3, n_save=7), 6, chunk=2, directory=d)
        assert jax.process_count() == 2 and out.chunks_run in (1, 2) and out.complete
        if pid == 0:
            np.savez(d + "/collected.npz", status=out.status, **out.metrics)
        jax.distributed.shutdown()
        print("OK", pid, out.chunks_run)
    """)
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = str(s.getsockname()[1])
    d = str(tmp_path / "dist")
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(i), port, d], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (so, se) in zip(procs, outs, strict=True):
        assert p.returncode == 0, se[-2000:]
        assert "OK" in so
    law = make_law("smc", placement_design(HalfCar().ts_model(), -10.0))
    ref = sweep_cases(HalfCar(), law, make_config(0.3, n_save=7), 6, chunk=2, directory=tmp_path / "one")
    with np.load(d + "/collected.npz") as f:
        np.testing.assert_array_equal(f["status"], ref.status)
        for k, v in ref.metrics.items():
            np.testing.assert_allclose(f[k], v, rtol=1e-12, atol=0)
    assert jax.process_count() == 1
