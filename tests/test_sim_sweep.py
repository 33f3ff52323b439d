"""Load-case sampling, chunked sweeps that resume, sharding over two host devices."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from tsfm_jax.control import make_law, placement_design
from tsfm_jax.plants import HalfCar, MassSpring
from tsfm_jax.sim import SweepResult, make_config, metrics, sample_load_cases, simulate, sweep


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


def test_sample_load_cases_cover_the_box_independently():
    """Uniform draws: each mass fills its own box (eq. (84)), the three are drawn
    independently (not one draw reused), the same seed repeats, another seed does not; the
    grid holds every vertex combination once."""
    p = HalfCar()
    b = sample_load_cases(p, 400, seed=0)
    boxes = {"ms": (621.0, 759.0), "muf": (39.6, 40.4), "mur": (44.55, 45.45)}
    U = np.stack([(np.asarray(getattr(b, k)) - lo) / (hi - lo) for k, (lo, hi) in boxes.items()], axis=1)
    assert np.all((U >= 0) & (U <= 1))
    assert np.all(U.min(0) < 0.02) and np.all(U.max(0) > 0.98) and np.all(np.abs(U.mean(0) - 0.5) < 0.06)
    C = np.corrcoef(U.T)
    assert np.max(np.abs(C - np.eye(3))) < 0.2
    np.testing.assert_array_equal(np.asarray(sample_load_cases(p, 400, seed=0).muf), np.asarray(b.muf))
    assert not np.array_equal(np.asarray(sample_load_cases(p, 400, seed=1).ms), np.asarray(b.ms))
    g = sample_load_cases(p, 27, mode="grid")
    pts = {tuple(np.round([float(np.asarray(getattr(g, k))[i]) for k in boxes], 6)) for i in range(27)}
    want = {tuple(np.round(v, 6)) for v in np.stack(np.meshgrid(*[np.linspace(lo, hi, 3) for lo, hi in boxes.values()],
                                                                indexing="ij"), -1).reshape(-1, 3)}
    assert pts == want


def test_interrupted_sweep_resumes(tmp_path, hc_law):
    plant = sample_load_cases(HalfCar(), 5, seed=0)
    cfg = make_config(0.6, n_save=31)
    first = sweep(plant, hc_law, cfg, chunk=2, directory=tmp_path, progress=False, max_chunks=1)
    assert isinstance(first, SweepResult) and not first.complete and first.chunks_run == 1
    assert first.cases == 2 and first.status.shape == (2,)  # the finished chunk's cases only
    done = sweep(plant, hc_law, cfg, chunk=2, directory=tmp_path, progress=False)
    assert done.complete and done.chunks_loaded == 1 and done.chunks_run == 2 and done.cases == 5
    assert done.status.shape == (5,) and np.all(done.status == 0)
    direct = metrics(simulate(plant, hc_law, make_config(0.6, n_save=31)), plant)
    np.testing.assert_allclose(done.metrics["rms_heave"], np.asarray(direct["rms_heave"]), rtol=1e-9)
    again = sweep(plant, hc_law, cfg, chunk=2, directory=tmp_path, progress=False)
    assert again.chunks_run == 0 and again.chunks_loaded == 3
    with pytest.raises(ValueError, match="directory"):
        sweep(sample_load_cases(HalfCar(), 5, seed=1), hc_law, cfg, chunk=2, directory=tmp_path, progress=False)


CFG_ARGS = (0.6, 31)  # horizon, saved points of the resume tests


def _direct(plant, law):
    return metrics(simulate(plant, law, make_config(CFG_ARGS[0], n_save=CFG_ARGS[1])), plant)


def _assert_equals_direct(done, plant, law):
    assert done.complete and done.status.shape == (plant.ms.shape[0],)
    direct = _direct(plant, law)
    for k in ("rms_heave", "max_tire_load_ratio", "control_energy"):
        # same cases, solver tolerance rtol 1e-6 (another chunk width may take other steps)
        np.testing.assert_allclose(done.metrics[k], np.asarray(direct[k]), rtol=1e-6, err_msg=k)


def test_resume_ignores_leftover_temp_files(tmp_path, hc_law):
    """An interrupted atomic write leaves `<name>.<random>.tmp` beside the chunks (and beside
    the manifest); resuming must neither load them nor trip over them."""
    plant = sample_load_cases(HalfCar(), 5, seed=0)
    cfg = make_config(*CFG_ARGS[:1], n_save=CFG_ARGS[1])
    sweep(plant, hc_law, cfg, chunk=2, directory=tmp_path, progress=False, max_chunks=1)
    (tmp_path / "chunk_00001.npz.k3j2.tmp").write_bytes(b"PK\x03\x04 half a zip file")
    (tmp_path / "chunk_00002.npz.x9q1.tmp").write_bytes(b"")
    (tmp_path / "manifest.json.a1b2.tmp").write_text('{"fingerp')
    done = sweep(plant, hc_law, cfg, chunk=2, directory=tmp_path, progress=False)
    assert done.chunks_loaded == 1 and done.chunks_run == 2
    _assert_equals_direct(done, plant, hc_law)


def test_chunks_without_or_with_a_broken_manifest_are_never_mixed_in(tmp_path, hc_law):
    """A chunk folder whose manifest is missing (or unreadable) may hold another sweep's
    chunks: the sweep either refuses it with a ValueError naming the directory or returns
    exactly this sweep's numbers, never a mix."""
    cfg = make_config(*CFG_ARGS[:1], n_save=CFG_ARGS[1])
    mine = sample_load_cases(HalfCar(), 5, seed=0)
    other = sample_load_cases(HalfCar(), 5, seed=1)
    for case in ("foreign chunks", "own chunks", "broken manifest"):
        d = tmp_path / case.replace(" ", "_")
        sweep(mine if case != "foreign chunks" else other, hc_law, cfg, chunk=2, directory=d, progress=False,
              max_chunks=2)
        if case == "broken manifest":
            (d / "manifest.json").write_text('{"fingerprint": "ab')
        else:
            (d / "manifest.json").unlink()
        try:
            done = sweep(mine, hc_law, cfg, chunk=2, directory=d, progress=False)
        except ValueError as e:
            assert "directory" in str(e) and str(d) in str(e), (case, e)
            continue
        _assert_equals_direct(done, mine, hc_law)


def test_stale_manifest_is_refused(tmp_path, hc_law):
    """Same directory, other inputs (another horizon; other designs): refused, and the
    finished chunks of the first sweep are left as they were."""
    plant = sample_load_cases(HalfCar(), 4, seed=0)
    sweep(plant, hc_law, make_config(0.6, n_save=31), chunk=2, directory=tmp_path, progress=False, max_chunks=1)
    before = sorted(p.name for p in tmp_path.iterdir())
    stamp = (tmp_path / "chunk_00000.npz").read_bytes()
    with pytest.raises(ValueError, match="directory"):
        sweep(plant, hc_law, make_config(0.7, n_save=31), chunk=2, directory=tmp_path, progress=False)
    other = make_law("smc", placement_design(HalfCar().ts_model(), -12.0))
    with pytest.raises(ValueError, match="directory"):
        sweep(plant, other, make_config(0.6, n_save=31), chunk=2, directory=tmp_path, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "chunk_00000.npz").read_bytes() == stamp


_KILLED_SWEEP = textwrap.dedent("""
    import sys
    import tsfm_jax
    from tsfm_jax.control import make_law, placement_design
    from tsfm_jax.plants import HalfCar
    from tsfm_jax.sim import make_config, sample_load_cases, sweep
    law = make_law("smc", placement_design(HalfCar().ts_model(), -10.0))
    plant = sample_load_cases(HalfCar(), int(sys.argv[2]), seed=7)
    sweep(plant, law, make_config(0.6, n_save=31), chunk=1, directory=sys.argv[1], progress=False)
    print("FINISHED")
""")


def test_resume_after_the_process_is_killed(tmp_path, hc_law):
    """SIGKILL (no cleanup, no finally blocks) while chunks are being written; a new run with
    the same inputs loads what was finished, runs the rest and gives the uninterrupted
    numbers."""
    B = 12
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_SWEEP, str(tmp_path), str(B)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    try:
        while len(list(tmp_path.glob("chunk_*.npz"))) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.time() < deadline, "the sweep subprocess wrote no chunks in 300 s"
            time.sleep(0.002)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL  # it was killed, it did not finish
    n_done = len(list(tmp_path.glob("chunk_*.npz")))
    assert 2 <= n_done < B
    plant = sample_load_cases(HalfCar(), B, seed=7)
    done = sweep(plant, hc_law, make_config(0.6, n_save=31), chunk=1, directory=tmp_path, progress=False)
    assert done.chunks_loaded == n_done and done.chunks_run == B - n_done
    _assert_equals_direct(done, plant, hc_law)


@pytest.mark.slow
def test_sharded_over_two_host_devices():
    code = textwrap.dedent("""
        import numpy as np, jax
        import tsfm_jax
        from tsfm_jax.control import make_law, placement_design
        from tsfm_jax.plants import HalfCar
        from tsfm_jax.sim import make_config, sample_load_cases, simulate
        assert len(jax.devices()) == 2
        law = make_law("smc", placement_design(HalfCar().ts_model(), -10.0))
        p = sample_load_cases(HalfCar(), 3, seed=0)
        a = simulate(p, law, make_config(0.3, n_save=4), shard=True)
        b = simulate(p, law, make_config(0.3, n_save=4))
        assert a.x.shape == (3, 4, 8)
        np.testing.assert_allclose(np.asarray(a.x), np.asarray(b.x), rtol=1e-10, atol=1e-14)
        print("OK")
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "OK" in out.stdout


def test_streamed_sweep_never_mixes_in_chunks_without_a_manifest(tmp_path, hc_law):
    """The same guard for `sweep_cases` (one process): another seed's chunks left without a
    manifest, or a broken manifest, are refused (ValueError naming the directory) or
    recomputed, never loaded as this sweep's."""
    from tsfm_jax.sim import chunk_cases, sweep_cases

    cfg = make_config(*CFG_ARGS[:1], n_save=CFG_ARGS[1])
    for case in ("foreign chunks", "broken manifest"):
        d = tmp_path / case.replace(" ", "_")
        sweep_cases(HalfCar(), hc_law, cfg, 4, chunk=2, seed=1 if case == "foreign chunks" else 0, directory=d,
                    max_chunks=1)
        if case == "broken manifest":
            (d / "manifest.json").write_text('{"fingerp')
        else:
            (d / "manifest.json").unlink()
        try:
            done = sweep_cases(HalfCar(), hc_law, cfg, 4, chunk=2, seed=0, directory=d)
        except ValueError as e:
            assert "directory" in str(e) and str(d) in str(e), (case, e)
            continue
        want = np.concatenate([np.asarray(_direct(chunk_cases(HalfCar(), 4, 2, c, 0)[0], hc_law)["rms_heave"])[:2]
                               for c in range(2)])
        np.testing.assert_allclose(done.metrics["rms_heave"], want, rtol=1e-6)
