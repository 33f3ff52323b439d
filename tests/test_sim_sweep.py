"""Load-case sampling, chunked sweeps that resume, sharding over two host devices."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tsfm_jax.control import make_law, placement_design
from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.sim import make_config, metrics, sample_load_cases, simulate, sweep


@pytest.fixture(scope="module")
def hc_law():
    return make_law("smc", placement_design(HalfCar().ts_model(), -10.0))


def test_sample_load_cases():
    p = HalfCar()
    b = sample_load_cases(p, 16, seed=3)
    ms = np.asarray(b.ms)
    assert ms.shape == (16,) and np.all((ms >= 621) & (ms <= 759)) and np.asarray(b.ksf).shape == (16,)
    assert np.all(np.asarray(b.muf) >= 39.6) and np.all(np.asarray(b.mur) <= 45.45)
    g = sample_load_cases(p, 8, mode="grid")
    assert sorted(set(np.asarray(g.ms).tolist())) == [621.0, 759.0]
    assert np.asarray(sample_load_cases(p, 1, mode="grid").ms)[0] == pytest.approx(690.0)
    with pytest.raises(ValueError, match="n"):
        sample_load_cases(p, 10, mode="grid")
    with pytest.raises(ValueError, match="plant"):
        sample_load_cases(MassSpring(), 4)


def test_interrupted_sweep_resumes(tmp_path, hc_law):
    plant = sample_load_cases(HalfCar(), 5, seed=0)
    cfg = make_config(0.6, n_save=31)
    first = sweep(plant, hc_law, cfg, chunk=2, directory=tmp_path, progress=False, max_chunks=1)
    assert not first["complete"] and first["chunks_run"] == 1
    done = sweep(plant, hc_law, cfg, chunk=2, directory=tmp_path, progress=False)
    assert done["complete"] and done["chunks_loaded"] == 1 and done["chunks_run"] == 2
    assert done["status"].shape == (5,) and np.all(done["status"] == 0)
    direct = metrics(simulate(plant, hc_law, t1=0.6, n_save=31), plant)
    np.testing.assert_allclose(done["metrics"]["rms_heave"], np.asarray(direct["rms_heave"]), rtol=1e-9)
    again = sweep(plant, hc_law, cfg, chunk=2, directory=tmp_path, progress=False)
    assert again["chunks_run"] == 0 and again["chunks_loaded"] == 3
    with pytest.raises(ValueError, match="directory"):
        sweep(sample_load_cases(HalfCar(), 5, seed=1), hc_law, cfg, chunk=2, directory=tmp_path, progress=False)


@pytest.mark.slow
def test_sharded_over_two_host_devices():
    code = textwrap.dedent("""
        import numpy as np, jax
        import tsfm_jax
        from tsfm_jax.control import make_law, placement_design
        from tsfm_jax.plants import HalfCar
        from tsfm_jax.sim import sample_load_cases, simulate
        assert len(jax.devices()) == 2
        law = make_law("smc", placement_design(HalfCar().ts_model(), -10.0))
        p = sample_load_cases(HalfCar(), 3, seed=0)
        a = simulate(p, law, t1=0.3, n_save=4, shard=True)
        b = simulate(p, law, t1=0.3, n_save=4)
        assert a.x.shape == (3, 4, 8)
        np.testing.assert_allclose(np.asarray(a.x), np.asarray(b.x), rtol=1e-10, atol=1e-14)
        print("OK")
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "OK" in out.stdout
