"""Startup of the `tsfm-jax` command and of the package: building the parser, parsing every
subcommand's arguments and printing every --help import neither JAX nor cvxpy nor the
package's heavy subpackages (fresh interpreters, sys.modules read afterwards); float64 and
the CPU device count still hold whenever JAX is used, whoever imports it first; the values
the parser spells out (the auto threshold, refinement's saved intervals) equal the design and
refinement layers' own, and its names are the registry's."""

import importlib
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import tsfm_jax

ROOT = str(Path(tsfm_jax.__file__).resolve().parents[1])

#: modules that parsing must not import (what made `tsfm-jax --help` take seconds)
HEAVY = ("jax", "jaxlib", "cvxpy", "scipy", "equinox", "diffrax", "optax", "matplotlib", "control",
         "tsfm_jax.fuzzy", "tsfm_jax.plants", "tsfm_jax.synthesis", "tsfm_jax.sim", "tsfm_jax.control",
         "tsfm_jax.refinement", "tsfm_jax.reproduce", "tsfm_jax.plot", "tsfm_jax.baselines")


def _python(code: str, **env) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "TSFM_JAX_CPU_DEVICES")}
    e.update(PYTHONPATH=os.pathsep.join([ROOT, e.get("PYTHONPATH", "")]), JAX_PLATFORMS="cpu", **env)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=e, capture_output=True, text=True,
                          timeout=300)


PARSE_EVERYTHING = """
    import contextlib, io, sys
    import tsfm_jax.cli as cli

    p = cli.build_parser()
    for argv in (["design", "mass-spring", "--solver", "ipm", "--bound", "u=1", "--lam", "-3"],
                 ["design", "model.json", "--channel", "z", "--unstructured"],
                 ["simulate", "half-car", "--design", "d.json", "--cases", "4", "--law", "smc"],
                 ["sweep", "pkg.mod:Plant", "--design", "a.json", "--design", "b.json", "--chunk", "8"],
                 ["refine", "inverted-pendulum", "--design", "d.json", "--train-steps", "800"],
                 ["reproduce", "--quick", "--out", "r"]):
        assert p.parse_args(argv).command == argv[0]
    for argv in ([], ["design"], ["simulate"], ["sweep"], ["refine"], ["reproduce"]):
        out = io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
            cli.main([*argv, "--help"])
        assert "usage: tsfm-jax" in out.getvalue(), argv
    with contextlib.redirect_stderr(io.StringIO()), contextlib.suppress(SystemExit):
        p.parse_args(["design", "mass-spring", "--solver", "nope"])
    print("LOADED", sorted(m for m in sys.modules if m.split(".")[0] in {HEAVY_TOP}
                           or m in {HEAVY}))
"""


def test_parsing_and_help_import_no_jax_cvxpy_or_heavy_subpackages():
    code = PARSE_EVERYTHING.replace("{HEAVY_TOP}", repr({m for m in HEAVY if "." not in m})).replace(
        "{HEAVY}", repr(set(HEAVY)))
    r = _python(code)
    assert r.returncode == 0, r.stderr[-3000:]
    loaded = r.stdout.split("LOADED", 1)[1].strip()
    assert loaded == "[]", f"parsing imported {loaded}"


def test_python_m_help_is_the_parsers_help_without_jax():
    r = _python("""
        import runpy, sys
        sys.argv = ["tsfm-jax", "--help"]
        try:
            runpy.run_module("tsfm_jax", run_name="__main__")
        except SystemExit as e:
            assert e.code == 0
        print("JAX" if "jax" in sys.modules else "NOJAX", "CVXPY" if "cvxpy" in sys.modules else "NOCVXPY")
    """)
    assert r.returncode == 0, r.stderr[-3000:]
    for cmd in ("design", "simulate", "sweep", "refine", "reproduce"):
        assert cmd in r.stdout
    assert r.stdout.split()[-2:] == ["NOJAX", "NOCVXPY"]


@pytest.mark.parametrize("first", [
    "import jax; import tsfm_jax",                       # JAX first (already imported)
    "import tsfm_jax.cli; import jax.numpy",             # the package, then a JAX submodule
    "from tsfm_jax.cli._common import plant_class; plant_class('mass-spring')",  # a subpackage imports JAX
])
def test_float64_and_device_count_hold_whenever_jax_is_used(first):
    r = _python(first + """
import jax, jax.numpy as jnp
print("RESULT", jnp.ones(2).dtype, jnp.asarray(0.1).dtype, jax.local_device_count())
""", TSFM_JAX_CPU_DEVICES="3")
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split("RESULT")[1].split() == ["float64", "float64", "3"]


def test_lazy_names_resolve_to_their_modules_objects():
    from tsfm_jax.fuzzy import Channel, TSModel
    from tsfm_jax.plants import HalfCar

    assert tsfm_jax.TSModel is TSModel and tsfm_jax.Channel is Channel and tsfm_jax.HalfCar is HalfCar
    assert set(tsfm_jax.__all__) <= set(dir(tsfm_jax))
    with pytest.raises(AttributeError, match="no_such_name"):
        tsfm_jax.no_such_name  # noqa: B018


def test_a_bad_device_count_fails_at_import_before_jax():
    r = _python("import sys\ntry:\n    import tsfm_jax\nexcept ValueError as e:\n    print('ERR', e, 'jax' in sys.modules)",
                TSFM_JAX_CPU_DEVICES="two")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "TSFM_JAX_CPU_DEVICES" in r.stdout and "'two'" in r.stdout and r.stdout.split()[-1] == "False"


def test_spelled_out_parser_values_equal_the_layers_own():
    from tsfm_jax.cli import design as cli_design, refine as cli_refine
    from tsfm_jax.refinement.config import SIMULATION
    from tsfm_jax.synthesis.solver import AUTO_IPM_MIN_CONIC_DIM

    assert cli_design.AUTO_IPM_MIN_CONIC_DIM == AUTO_IPM_MIN_CONIC_DIM
    assert cli_refine._INTERVALS == SIMULATION["n_save"] - 1


def test_the_parsers_names_are_the_registrys():
    """--law, --switch, --mixing, --solver and the built-in PLANT names are the registry's
    (`tsfm_jax.registry`), and each name loads the object the Python side uses."""
    from tsfm_jax import control, registry
    from tsfm_jax.cli import _common, build_parser
    from tsfm_jax.plants import HalfCar, InvertedPendulum, MassSpring
    from tsfm_jax.synthesis import solver

    def choices(command, dest):
        sub = next(a for a in build_parser()._actions if a.dest == "command").choices[command]
        return tuple(next(a for a in sub._actions if a.dest == dest).choices)

    assert choices("simulate", "law") == choices("sweep", "law") == tuple(control.LAWS) == ("pdc", "smc", "tracking")
    assert choices("refine", "law") == tuple(control.SLIDING_LAWS) == ("smc", "tracking")
    assert choices("simulate", "switch") == tuple(control.SWITCH_NAMES) == ("boundary", "exact")
    assert choices("sweep", "mixing") == tuple(control.MIXING_NAMES) == ("rule", "blended")
    assert choices("design", "solver") == registry.names("solver") == ("auto", "clarabel", "scs", "ipm")
    assert [type(solver.from_name(n)) for n in registry.names("solver")] == [solver.Auto, solver.Clarabel,
                                                                             solver.SCS, solver.IPM]
    assert control.LAWS["smc"] is control.SlidingMode and control.MIXING_NAMES["blended"] is control.Blended
    assert [_common.plant_class(n) for n in registry.names("plant")] == [MassSpring, HalfCar, InvertedPendulum]


def test_a_design_error_is_still_one_line(monkeypatch, capsys, tmp_path):
    """main() prints a DesignError (raised by the design layer, imported by then) as one line."""
    import json

    design_pkg = importlib.import_module("tsfm_jax.synthesis")
    from tsfm_jax.cli import main
    from tsfm_jax.synthesis import DesignError

    def infeasible(*a, **k):
        raise DesignError("design SDP infeasible (channel z bounded by 0.001)", status="infeasible")

    model = tmp_path / "model.json"
    model.write_text(json.dumps({"A": [[[0.0, 1.0], [-1.0, -1.0]]], "B1": [[[0.0], [1.0]]], "B2": [[[0.0], [1.0]]],
                                 "C": [[[1.0, 0.0]]], "D": [[[0.0]]]}))
    monkeypatch.setattr(design_pkg, "design", infeasible)
    assert main(["design", str(model), "--lam", "-3", "--out", str(tmp_path / "d.json"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["tsfm-jax design: error: design SDP infeasible (channel z bounded by 0.001)"]



COMPILE_CACHE = """
    import os, sys
    from tsfm_jax.cli._compile_cache import enable
    print("RESULT", enable(), os.environ.get("JAX_COMPILATION_CACHE_DIR"),
          os.environ.get("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"), "jax" in sys.modules)
"""


@pytest.mark.parametrize("env, expect", [
    ({"TSFM_JAX_CACHE_DIR": "/tmp/tsfm_c"}, ["/tmp/tsfm_c/jax", "/tmp/tsfm_c/jax", "0"]),
    ({"TSFM_JAX_CACHE_DIR": "/tmp/tsfm_c", "TSFM_JAX_NO_CACHE": "1"}, ["None", "None", "None"]),
    ({"TSFM_JAX_CACHE_DIR": "/tmp/tsfm_c", "JAX_COMPILATION_CACHE_DIR": "/mine"}, ["None", "/mine", "None"]),
    ({"XDG_CACHE_HOME": "/tmp/xdg"}, ["/tmp/xdg/tsfm_jax/jax", "/tmp/xdg/tsfm_jax/jax", "0"]),
])
def test_compile_cache_folder_and_its_off_switches(env, expect):
    """The CLI's JAX compilation cache: beside the other disk caches, off with
    TSFM_JAX_NO_CACHE=1, a JAX_COMPILATION_CACHE_DIR of the user's own kept, JAX not imported."""
    base = {k: None for k in ("TSFM_JAX_NO_CACHE", "TSFM_JAX_CACHE_DIR", "JAX_COMPILATION_CACHE_DIR",
                              "XDG_CACHE_HOME", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS")}
    r = _python_env(COMPILE_CACHE, {**base, **env})
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split("RESULT", 1)[1].split() == [*expect, "False"]


def _python_env(code: str, env: dict, *args: str) -> subprocess.CompletedProcess:
    """`_python` with variables set (a value None: removed) and command-line arguments."""
    e = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "TSFM_JAX_CPU_DEVICES")}
    e.update(PYTHONPATH=os.pathsep.join([ROOT, e.get("PYTHONPATH", "")]), JAX_PLATFORMS="cpu")
    for k, v in env.items():
        if v is None:
            e.pop(k, None)
        else:
            e[k] = v
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], env=e, capture_output=True,
                          text=True, timeout=600)


def test_design_command_fills_the_compile_cache_and_reads_it_back(tmp_path):
    """`tsfm-jax design` with the caches on writes JAX's compiled executables under
    TSFM_JAX_CACHE_DIR/jax; a second process finds them (JAX's own cache-hit
    log line) and designs the same gains as a process with every cache off."""
    code = """
        import logging, sys
        logging.basicConfig(level=logging.WARNING, format="%(name)s %(message)s", stream=sys.stderr)
        logging.getLogger("jax._src.compiler").setLevel(logging.DEBUG)  # its cache-hit lines
        from tsfm_jax.cli import main
        sys.exit(main(["design", "inverted-pendulum", "--quiet", "--out", sys.argv[1]]))
    """
    env = {"TSFM_JAX_CACHE_DIR": str(tmp_path / "cache"), "TSFM_JAX_NO_CACHE": None,
           "JAX_COMPILATION_CACHE_DIR": None}

    def run(out, **more):
        r = _python_env(code, {**env, **more}, str(out))
        assert r.returncode == 0, r.stderr[-3000:]
        return r.stderr

    import json

    run(tmp_path / "a.json")
    entries = sorted(p.name for p in (tmp_path / "cache" / "jax").iterdir())
    assert entries, "the first design wrote no compiled executable"
    log = run(tmp_path / "b.json")
    assert "Persistent compilation cache hit" in log, log[-3000:]
    assert sorted(p.name for p in (tmp_path / "cache" / "jax").iterdir()) == entries  # nothing new
    run(tmp_path / "c.json", TSFM_JAX_NO_CACHE="1")
    K = [np.asarray(json.loads((tmp_path / f"{n}.json").read_text())["K"]) for n in "abc"]
    np.testing.assert_array_equal(K[0], K[1])
    np.testing.assert_array_equal(K[0], K[2])
