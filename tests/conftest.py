import os
import shutil
import tempfile
import uuid
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
# the premise-bounds disk cache (plants/_bounds.py) off: every test computes what it checks
# (tests/test_premise_bounds.py turns it on in a temporary folder)
os.environ.setdefault("TSFM_JAX_NO_CACHE", "1")


def _child_compile_cache() -> Path | None:
    """A folder for JAX's persistent compilation cache, one per test run, shared by the
    processes the tests start that compile the same programs: the notebook kernels and
    `tsfm-jax reproduce --quick` (tests/_child.py's `child_cache_env`). What one of them
    compiled, the others load (only XLA's compile is saved; tracing and lowering are
    redone). It starts empty, so a run reuses nothing from an earlier one. Measured on
    tests/test_notebooks.py plus test_reproduce_quick (-n 2, two A/B pairs): 498 / 484
    CPU-s without, 447 / 441 with. The pytest processes themselves keep JAX's cache off:
    on a set of refine and CLI test files the in-process cache cost about 8% more CPU time
    than it saved, their compiles being mostly of different shapes. Off with
    TSFM_JAX_TEST_CHILD_CACHE=0. The first pytest process (the pytest-xdist controller, or
    a run without workers) names the folder in TSFM_JAX_TEST_CHILD_CACHE_DIR, which the
    workers inherit, and returns it, to remove it at the end; a worker returns None."""
    if os.environ.get("TSFM_JAX_TEST_CHILD_CACHE", "1") == "0" or os.environ.get("TSFM_JAX_TEST_CHILD_CACHE_DIR"):
        return None
    where = Path(tempfile.gettempdir()) / f"tsfm_jax_test_child_cache_{uuid.uuid4().hex}"
    os.environ["TSFM_JAX_TEST_CHILD_CACHE_DIR"] = str(where)
    return where


CHILD_COMPILE_CACHE = _child_compile_cache()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

import tsfm_jax  # noqa: E402,F401
from tsfm_jax import _gc  # noqa: E402

# the collector's thresholds of the package's commands (tsfm_jax/_gc.py: the tests trace
# thousands of programs; Python's defaults spent about a tenth of a test process's time in
# full collections); each pytest-xdist worker imports this file
_gc.configure()
from tsfm_jax.control import placement_design  # noqa: E402
from tsfm_jax.plants import HalfCar, MassSpring  # noqa: E402


@pytest.fixture(scope="session")
def ms_placement():
    """Example 1 gains with lam = -10 assigned by pole placement (no cvxpy; exact surfaces)."""
    return placement_design(MassSpring().ts_model(), -10.0)


@pytest.fixture(scope="session")
def hc_placement():
    """Example 2 gains with lam = -10 assigned by pole placement (no cvxpy; exact surfaces)."""
    return placement_design(HalfCar().ts_model(), -10.0)


class CompileCounter:
    """XLA compiles (jax's backend-compile monitoring event, one per executable built)
    while it is active: `with counter: ...`, then `counter.names` (the compiled functions'
    names, from the compile log) and `counter.n`."""

    def __init__(self):
        self.n, self.names, self._on = 0, [], False

    def _event(self, event, duration, **kw):
        from jax._src import dispatch

        if self._on and event == dispatch.BACKEND_COMPILE_EVENT:
            self.n += 1

    def _log(self, record):
        msg = record.getMessage()
        if self._on and msg.startswith("Finished XLA compilation of "):
            self.names.append(msg[len("Finished XLA compilation of "):].split(" in ")[0])
        return False  # the compile log stays out of the test's output

    def __enter__(self):
        import logging

        self.n, self.names, self._on = 0, [], True
        self._ctx = jax.log_compiles(True)
        self._ctx.__enter__()
        logging.getLogger("jax._src.dispatch").addFilter(self._log)
        return self

    def __exit__(self, *exc):
        import logging

        self._on = False
        logging.getLogger("jax._src.dispatch").removeFilter(self._log)
        self._ctx.__exit__(*exc)
        return False


@pytest.fixture
def compile_counter():
    """A `CompileCounter` (jax.monitoring listener registered for the test's duration)."""
    c = CompileCounter()
    jax.monitoring.register_event_duration_secs_listener(c._event)
    yield c
    jax.monitoring.unregister_event_duration_listener(c._event)


#: the longest files of the fast set (minutes on 2 cores: `reproduce --quick`, the notebooks),
#: run first: pytest-xdist hands tests out in collection order, so a long test collected
#: last becomes the suite's tail on one worker while the other idles (only these two: the
#: first chunk of tests goes to one worker, which must not get more than half of the work)
LONG_FIRST = ("test_reproduce.py", "test_notebooks.py")


def pytest_collection_modifyitems(config, items):
    """Slow tests (`-m slow`) get a longer hang timeout than the fast set's (pyproject.toml:
    timeout = 900 s) unless they set their own with @pytest.mark.timeout; the files of
    `LONG_FIRST` are moved to the front (stable: the order inside each group is kept)."""
    for item in items:
        if item.get_closest_marker("slow") is not None and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(3600))
    rank = {name: i for i, name in enumerate(LONG_FIRST)}
    items.sort(key=lambda it: rank.get(it.path.name, len(LONG_FIRST)))


def pytest_terminal_summary(terminalreporter):
    """The per-cell seconds of every notebook test (tests/test_notebooks.py records them as
    the test's `cell_seconds` property), passed or failed, in a section of the run's
    summary: a cell that stalled in a passing run shows in the CI log."""
    rows = [(rep.nodeid, rep.outcome, v) for key in ("passed", "failed")
            for rep in terminalreporter.stats.get(key, []) if rep.when == "call"
            for k, v in getattr(rep, "user_properties", ()) if k == "cell_seconds"]
    if rows:
        terminalreporter.section("notebook cell seconds")
        for nodeid, outcome, v in rows:
            terminalreporter.write_line(f"{nodeid.split('[')[-1].rstrip(']')} ({outcome}): {v}")


def pytest_unconfigure(config):
    """The run's shared compilation cache folder removed by the process that named it (the
    pytest-xdist controller, or a run without workers)."""
    if CHILD_COMPILE_CACHE is not None:
        shutil.rmtree(CHILD_COMPILE_CACHE, ignore_errors=True)
