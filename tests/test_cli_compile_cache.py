"""The CLI's persistent compilation cache (cli/_compile_cache.py): on in <cache>/jax for
refine, simulate, tune and reproduce (and for the processes they start); off with
--no-compile-cache or TSFM_JAX_NO_CACHE=1; a folder the user set for JAX is kept. (Whether
it pays: experiments/benchmarks/compile.py, cli_cache.)"""

import os

import jax
import pytest

from tsfm_jax.cli import _compile_cache as cc, build_parser


@pytest.fixture
def jax_cache_config(monkeypatch):
    for k in ("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"):
        monkeypatch.delenv(k, raising=False)  # enable() sets them for the processes a command starts
    before = (jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs)
    jax.config.update("jax_compilation_cache_dir", None)
    yield
    jax.config.update("jax_compilation_cache_dir", before[0])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", before[1])


@pytest.mark.parametrize("command", ["refine", "simulate", "tune", "reproduce"])
def test_on_by_default_in_the_package_cache_folder(command, tmp_path, monkeypatch, jax_cache_config):
    monkeypatch.delenv("TSFM_JAX_NO_CACHE", raising=False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("TSFM_JAX_CACHE_DIR", str(tmp_path))
    extra = {"tune": ["inverted-pendulum"], "reproduce": []}.get(command, ["inverted-pendulum", "--design", "d.json"])
    args = build_parser().parse_args([command, *extra])
    assert args.no_compile_cache is False
    assert cc.enable(args) == tmp_path / "jax"
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "jax")
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 0.0
    # and in the environment, for the processes the command starts (reproduce's second one)
    assert os.environ["JAX_COMPILATION_CACHE_DIR"] == str(tmp_path / "jax")
    assert os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "0"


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
