"""XLA's earlier CPU fusion emitters (`tsfm_jax._compiler`): `import tsfm_jax` puts the flag
into XLA_FLAGS before JAX's backends start, and XLA accepts it (an unknown flag aborts the
process); the user's own choice, the off switch, XLA's cheap compile and an unmeasured
jaxlib leave XLA_FLAGS alone; a bad switch value is a clear error.

The flag itself is read by XLA once per process, so each case runs in a fresh interpreter."""

import os
import subprocess
import sys

import pytest

from tsfm_jax import _compiler

FLAG = _compiler.FLAG
SHOW = ("import os, jax.numpy as jnp; float(jnp.ones(3).sum()); "
        "print('FLAGS', repr(os.environ.get('XLA_FLAGS', '')))")


def _run(code, **env):
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", _compiler.ENV, "JAX_DISABLE_MOST_OPTIMIZATIONS")}
    base.update(JAX_PLATFORMS="cpu", **env)
    return subprocess.run([sys.executable, "-c", code], env=base, capture_output=True, text=True, timeout=300)


def _flags(r) -> str:
    assert r.returncode == 0, r.stderr[-2000:]
    return eval(r.stdout.split("FLAGS", 1)[1].strip())  # noqa: S307 - our own repr()


def test_import_sets_the_flag_before_jax_starts_and_xla_accepts_it():
    # tsfm_jax first (JAX configured when it is imported), and JAX imported first but idle
    assert _flags(_run("import tsfm_jax; " + SHOW)).split() == [FLAG]
    assert _flags(_run("import jax; import tsfm_jax; " + SHOW)).split() == [FLAG]
    # the user's other flags are kept, the package's appended
    got = _flags(_run("import tsfm_jax; " + SHOW, XLA_FLAGS="--xla_cpu_enable_fast_math=false"))
    assert got.split() == ["--xla_cpu_enable_fast_math=false", FLAG]


def test_the_users_choice_and_the_off_switch_are_kept():
    own = "--xla_cpu_use_fusion_emitters=true"
    assert _flags(_run("import tsfm_jax; " + SHOW, XLA_FLAGS=own)) == own
    assert _flags(_run("import tsfm_jax; " + SHOW, TSFM_JAX_FAST_COMPILE="0")) == ""
    assert _flags(_run("import tsfm_jax; " + SHOW, TSFM_JAX_FAST_COMPILE="1")).split() == [FLAG]
    # XLA's cheap compile: not combined with the earlier emitters (tsfm_jax._compiler says why)
    assert _flags(_run("import tsfm_jax; " + SHOW, JAX_DISABLE_MOST_OPTIMIZATIONS="1")) == ""
    assert _flags(_run("import jax; jax.config.update('jax_disable_most_optimizations', True); import tsfm_jax; "
                       + SHOW)) == ""


def test_a_bad_switch_value_is_a_clear_error():
    r = _run("import tsfm_jax", TSFM_JAX_FAST_COMPILE="yes")
    assert r.returncode != 0
    assert "TSFM_JAX_FAST_COMPILE: must be 0" in r.stderr and "'yes'" in r.stderr


@pytest.mark.parametrize("version, wanted", [((0, 10), True), ((0, 11), False), ((0, 9), False), (None, False)])
def test_the_flag_is_wanted_only_on_the_measured_jaxlib(monkeypatch, version, wanted):
    """XLA aborts on a flag it does not know: outside the jaxlib releases where it was
    measured, the package leaves XLA_FLAGS alone."""
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv(_compiler.ENV, raising=False)
    monkeypatch.setattr(_compiler, "_cheap_compile", lambda: False)
    monkeypatch.setattr(_compiler, "_jaxlib_version", lambda: version)
    assert _compiler.wanted() is wanted
