"""The CLI's persistent compilation cache (cli/_compile_cache.py): on in <cache>/jax for
refine, simulate and tune; off with --no-compile-cache or TSFM_JAX_NO_CACHE=1; a folder the
user set for JAX is kept. (Whether it pays: experiments/benchmarks/compile.py, cli_cache.)"""

import jax
import pytest

from tsfm_jax.cli import _compile_cache as cc, build_parser


@pytest.fixture
def jax_cache_config():
    before = (jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs)
    jax.config.update("jax_compilation_cache_dir", None)
    yield
    jax.config.update("jax_compilation_cache_dir", before[0])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", before[1])


@pytest.mark.parametrize("command", ["refine", "simulate", "tune"])
def test_on_by_default_in_the_package_cache_folder(command, tmp_path, monkeypatch, jax_cache_config):
    monkeypatch.delenv("TSFM_JAX_NO_CACHE", raising=False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("TSFM_JAX_CACHE_DIR", str(tmp_path))
    extra = ["--design", "d.json"] if command != "tune" else []
    args = build_parser().parse_args([command, "inverted-pendulum", *extra])
    assert args.no_compile_cache is False
    assert cc.enable(args) == tmp_path / "jax"
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "jax")
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 0.0


def test_off_switches_and_the_users_own_folder(tmp_path, monkeypatch, jax_cache_config):
    monkeypatch.setenv("TSFM_JAX_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    args = build_parser().parse_args(["refine", "inverted-pendulum", "--design", "d.json", "--no-compile-cache"])
    monkeypatch.delenv("TSFM_JAX_NO_CACHE", raising=False)
    assert cc.enable(args) is None and jax.config.jax_compilation_cache_dir is None
    monkeypatch.setenv("TSFM_JAX_NO_CACHE", "1")
    assert cc.enable() is None and jax.config.jax_compilation_cache_dir is None
    monkeypatch.setenv("TSFM_JAX_NO_CACHE", "0")  # "0" is not an off switch
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "mine"))
    assert cc.enable() is None and jax.config.jax_compilation_cache_dir is None
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
    jax.config.update("jax_compilation_cache_dir", str(tmp_path / "mine"))
    assert cc.enable() is None and jax.config.jax_compilation_cache_dir == str(tmp_path / "mine")
