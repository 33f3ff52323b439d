"""Batches split over devices (one CPU device per core, `tsfm_jax._cores`): the split
result and its gradients equal the one-device ones; the device count follows
TSFM_JAX_CPU_DEVICES, respects a user's own choice, and a bad value is a clear error.

Each case runs in a fresh interpreter: the device count is fixed when JAX starts."""

import os
import subprocess
import sys
import textwrap

import pytest

SPLIT_SCRIPT = textwrap.dedent("""
    import jax, jax.numpy as jnp, numpy as np
    import tsfm_jax
    import tsfm_jax.sim.closed_loop as cl
    from tsfm_jax import _gc
    _gc.configure()  # the commands' collector thresholds (tsfm_jax/_gc.py): 58.5 s against 63.8 s, one pair
    from jax.sharding import Mesh, PartitionSpec as P
    from tsfm_jax.control import Blended, BoundaryLayer, LemmaOneGain, make_law, placement_design
    from tsfm_jax.plants import MassSpring
    from tsfm_jax.sim import batch_rollout, make_config

    assert jax.local_device_count() == 3, jax.local_devices()
    plant = MassSpring(w_amplitude=0.0)
    # the blended mixing applies K itself (eq. (24) reads the gains only through S and lambda,
    # so its u has no gradient with respect to K)
    law = make_law("smc", placement_design(plant.ts_model(), -10.0), switch=BoundaryLayer(0.05),
                   gain=LemmaOneGain(floor=0.05), mixing=Blended())
    B = 7
    x0 = jnp.asarray(np.random.default_rng(0).normal(scale=0.1, size=(B, 4)))
    cfg = make_config(0.5, n_save=11, rtol=1e-9, atol=1e-12)
    cl.CHUNK = 2  # 7 cases -> 3 per device (padded to 9) -> 2 chunks of 2 on each device
    assert len(cl.split_devices(B)) == 3 and cl.split_devices(2) is not None and cl.split_devices(1) is None

    a = batch_rollout(plant, law, cfg, x0)
    b = batch_rollout(plant, law, cfg, x0, split=False)
    assert a.x.shape == b.x.shape == (B, 11, 4), a.x.shape
    assert len(a.x.sharding.device_set) == 3 and len(b.x.sharding.device_set) == 1
    for name in ("x", "u", "sigma", "status_code", "n_steps"):
        np.testing.assert_allclose(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), rtol=1e-12, atol=0)
    assert float(np.max(np.abs(np.asarray(a.x)))) > 1e-3  # a real trajectory, not zeros

    def cost(K, x, split, c):
        lw = law.__class__(**{**law.__dict__, "K": K})
        if split and c.steps is None:
            # batch_rollout sees the gradient's tracers and does not split the adaptive solve
            # (cl._differentiated); _split itself is what runs when that detection misses
            # (e.g. grad of a vmap): its custom VJP is the path checked here
            r = cl._split(plant, lw, c, x, cl.case_axes(plant, lw, x), B, cl.split_devices(B))
        else:
            r = batch_rollout(plant, lw, c, x, split=split)
        return jnp.mean(r.x[:, :, 0] ** 2 + 0.1 * r.u[..., 0] ** 2)

    # adaptive (_split's custom VJP) and fixed-step (shard_map differentiated directly)
    for c in (cfg, make_config(0.5, n_save=11, steps=50)):
        gs = jax.jit(jax.grad(lambda K, x: cost(K, x, True, c), argnums=(0, 1)))(law.K, x0)
        gu = jax.jit(jax.grad(lambda K, x: cost(K, x, False, c), argnums=(0, 1)))(law.K, x0)
        for s, u in zip(gs, gu):
            assert float(np.max(np.abs(np.asarray(u)))) > 0
            np.testing.assert_allclose(np.asarray(s), np.asarray(u), rtol=1e-10, atol=1e-14)

    # inside the caller's own shard_map the batch is not split again
    mesh = Mesh(np.asarray(jax.devices()), ("c",))
    inner = jax.jit(jax.shard_map(lambda x: batch_rollout(plant, law, cfg, x).x, mesh=mesh,
                                  in_specs=P("c"), out_specs=P("c"), check_vma=False))
    np.testing.assert_allclose(np.asarray(inner(x0[:6])), np.asarray(b.x[:6]), rtol=1e-12, atol=0)
    print("SPLIT-OK")
""")


def _run(code, **env):
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "TSFM_JAX_CPU_DEVICES")}
    base.update(JAX_PLATFORMS="cpu", **env)
    return subprocess.run([sys.executable, "-c", code], env=base, capture_output=True, text=True, timeout=600)


def test_split_batch_and_gradients_equal_one_device():
    # compiled as a user's process compiles (no JAX_DISABLE_MOST_OPTIMIZATIONS: with it, 75-79
    # CPU-s for this script, 68-71 without, interleaved pairs)
    r = _run(SPLIT_SCRIPT, TSFM_JAX_CPU_DEVICES="3")
    assert r.returncode == 0 and "SPLIT-OK" in r.stdout, r.stderr[-4000:]


COUNT = "import tsfm_jax, jax; print('DEVICES', jax.local_device_count())"


def _devices(r):
    assert r.returncode == 0, r.stderr[-2000:]
    return int(r.stdout.split("DEVICES")[1])


def test_device_count_follows_the_environment():
    assert _devices(_run(COUNT, TSFM_JAX_CPU_DEVICES="3")) == 3
    assert _devices(_run(COUNT, TSFM_JAX_CPU_DEVICES="1")) == 1
    assert _devices(_run(COUNT)) == len(os.sched_getaffinity(0))


def test_a_users_own_choice_is_kept():
    # XLA_FLAGS' device count wins over ours
    r = _run(COUNT, TSFM_JAX_CPU_DEVICES="3", XLA_FLAGS="--xla_force_host_platform_device_count=2")
    assert _devices(r) == 2
    # JAX already running before tsfm_jax is imported: nothing changes, no error
    r = _run("import jax; jax.devices(); " + COUNT, TSFM_JAX_CPU_DEVICES="3")
    assert _devices(r) == 1
    # the user's jax_num_cpu_devices is kept
    r = _run("import jax; jax.config.update('jax_num_cpu_devices', 2); " + COUNT, TSFM_JAX_CPU_DEVICES="3")
    assert _devices(r) == 2


@pytest.mark.parametrize("bad", ["0", "two", "-1"])
def test_bad_device_count_is_a_clear_error(bad):
    r = _run(COUNT, TSFM_JAX_CPU_DEVICES=bad)
    assert r.returncode != 0
    assert "TSFM_JAX_CPU_DEVICES" in r.stderr and repr(bad) in r.stderr


def test_differentiation_is_detected_for_the_adaptive_path():
    """Under differentiation the adaptive solve is not split (cheaper: see _split); the
    check sees JAX's differentiation tracers and nothing else."""
    import jax
    import jax.numpy as jnp

    from tsfm_jax.sim.closed_loop import _differentiated

    seen = []

    def f(x):
        seen.append(_differentiated({"a": x, "b": None}))
        return jnp.sum(x ** 2)

    x = jnp.ones(3)
    f(x)
    jax.jit(f)(x)
    jax.grad(f)(x)
    jax.jit(jax.grad(f))(x)
    jax.jvp(f, (x,), (x,))
    assert seen == [False, False, True, True, True]
