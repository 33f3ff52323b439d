"""The notebooks: their stored outputs show figures (a reader on the web sees them without
running anything), and each runs top to bottom in quick mode (TSFM_QUICK=1) on a fresh
kernel, with its numbers checked against independent computations (SciPy Lyapunov solves
for the H2 norms, singular values for Lemma 3, a trapezoid RMS)."""

import gc
import json
import os
from pathlib import Path

import nbformat
import numpy as np
import pytest
import scipy.linalg
from _child import child_cache_env
from nbclient import NotebookClient

ROOT = Path(__file__).parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
TAUGHT = ("01_quickstart", "02_half_car_sweeps", "03_gain_refinement")


def test_the_teaching_notebooks_and_the_execute_script_exist():
    assert set(TAUGHT + ("04_own_plant",)) <= {p.stem for p in NOTEBOOKS}
    assert (ROOT / "notebooks" / "execute.py").exists()


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_stored_outputs_show_figures_and_no_error(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    outs = [o for c in code for o in c.get("outputs", [])]
    images = [o for o in outs if "image/png" in o.get("data", {})]
    assert len(images) >= 1, f"{path.name}: no stored figure; run python notebooks/execute.py"
    assert not [o for o in outs if o["output_type"] == "error"], f"{path.name}: stored an error"
    counts = [c.get("execution_count") for c in code]
    assert all(isinstance(k, int) for k in counts) and counts == sorted(counts), \
        f"{path.name}: not executed top to bottom in one run"
    if path.stem in TAUGHT:
        assert len(images) >= 4  # one picture per idea
        assert nb["metadata"].get("tsfm_jax", {}).get("quick") is False, "stored outputs must be a full run"
        prose = sum(len("".join(c["source"])) for c in nb["cells"] if c["cell_type"] == "markdown")
        assert prose > 3000


def run_quick(path: Path, tmp_path, monkeypatch, record_property) -> dict:
    """Execute a copy in quick mode; return its `summary` dict (written by an added cell).
    The per-cell seconds (and each cell's start, UTC) are the test's `cell_seconds`
    property, passed or failed: tests/conftest.py prints them in the run's summary."""
    monkeypatch.setenv("TSFM_QUICK", "1")
    # the kernel compiles as a user's does (XLA's earlier CPU emitters at full optimization,
    # tsfm_jax/_compiler.py), not with JAX_DISABLE_MOST_OPTIMIZATIONS=1: on the quick
    # reproduction and tests/test_sim_split.py that cheap compile cost 4-13% more CPU time
    # (interleaved pairs, tests/test_reproduce.py and test_sim_split.py say the figures)
    # the kernel (started with this environment) shares the run's XLA cache with the other
    # notebooks and reproduce --quick (tests/conftest.py)
    for k, v in child_cache_env().items():
        monkeypatch.setenv(k, v)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # the kernel's collector thresholds are those of the package's commands (tsfm_jax/_gc.py,
    # TSFM_JAX_GC=0 keeps Python's), set by an IPython startup file of a profile of its own,
    # so that the notebook's cells run as they are (notebooks 02 and 03 together, interleaved
    # pairs: 93 / 79 s with it, 101 / 95 s with TSFM_JAX_GC=0)
    startup = tmp_path / "ipython" / "profile_default" / "startup"
    startup.mkdir(parents=True)
    (startup / "00_tsfm_jax_gc.py").write_text("from tsfm_jax import _gc\n_gc.configure()\n")
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    nb = nbformat.read(path, as_version=4)
    out = tmp_path / "summary.json"
    nb.cells.append(nbformat.v4.new_code_cell(
        "import gc, json, pathlib\n"
        f"pathlib.Path({str(out)!r}).write_text(json.dumps({{'summary': summary if 'summary' in globals() else {{}}, "
        "'gc': list(gc.get_threshold())}))"))
    client = NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    without_output_widget_frontend(client)
    try:
        client.execute()
    finally:  # the per-cell times, printed on success and failure (pytest shows them for a failure)
        times = cell_seconds(nb)
        line = ", ".join(f"[{i}] {t:.1f} s at {start}" for i, (t, start) in times.items())
        print(f"{path.stem}: per-cell seconds {line}")
        record_property("cell_seconds", line)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    got = json.loads(out.read_text())
    from tsfm_jax import _gc

    # the startup file ran in the kernel
    assert tuple(got["gc"]) == (_gc.THRESHOLDS if os.environ.get(_gc.ENV, "1") != "0" else gc.get_threshold()), got["gc"]
    return got["summary"]


def without_output_widget_frontend(client: NotebookClient) -> NotebookClient:
    """Stop `client` from acting as the frontend of ipywidgets' Output widget (it does by
    default: for each output written into an Output it sends the widget's new state back
    on the shell channel, from its IOPub task, while its reply task polls the same socket).
    That send can leave the reply poll asleep after the cell's execute_reply has arrived:
    the client then waits out the whole cell timeout and goes on as if nothing happened
    (the reply is found by the final non-blocking poll). Notebook 02's Explorer cell hit
    it: one cell timeout between two cells, 1 run in 13.
    experiments/benchmarks/nbclient_stall.py measures it (300 cells of Output writes:
    6 stalls of the full 12 s timeout with the handler, none without). Without the
    handler the Output's writes land in the cell's own outputs, where the error check
    below sees them."""
    client.comm_open_handlers = {k: v for k, v in client.comm_open_handlers.items() if k != "jupyter.widget"}
    return client


#: one cell of a quick run may take this long (seconds) before nbclient stops it with a
#: CellTimeoutError naming the cell: a hang fails here, not at CI's limit
CELL_TIMEOUT = 420


def cell_seconds(nb) -> dict[int, tuple[float, str]]:
    """Seconds each executed code cell took and its start (UTC, hh:mm:ss) from nbclient's
    execution timestamps, by cell index."""
    from datetime import datetime

    out = {}
    for i, c in enumerate(nb.cells):
        ex = c.get("metadata", {}).get("execution", {})
        a, b = ex.get("iopub.execute_input"), ex.get("shell.execute_reply")
        if c.cell_type == "code" and a and b:
            t0 = datetime.fromisoformat(a.replace("Z", "+00:00"))
            out[i] = ((datetime.fromisoformat(b.replace("Z", "+00:00")) - t0).total_seconds(),
                      t0.strftime("%H:%M:%S"))
    return out


def h2sq(A, B, C) -> float:
    """Squared H2 norm of (A, B, C) from the controllability Gramian (SciPy)."""
    assert np.max(np.linalg.eigvals(A).real) < 0
    W = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.trace(C @ W @ C.T))


def worst_pair(model, K, channel) -> float:
    A, B1 = np.asarray(model.A), np.asarray(model.B1)
    B2c, Cc, Dc = (np.asarray(a) for a in model.channel(channel))
    return max(h2sq(A[i] + B1[i] @ K[j], B2c[i], Cc[i] + Dc[i] @ K[j])
               for i in range(model.r) for j in range(model.r))


def lemma3(model, K, lam) -> float:
    """Largest of the m smallest singular values of A_j + B1_j K_j - lam I, relative."""
    A, B1 = np.asarray(model.A), np.asarray(model.B1)
    worst = 0.0
    for j in range(model.r):
        s = np.linalg.svd(A[j] + B1[j] @ K[j] - lam * np.eye(model.n), compute_uv=False)
        worst = max(worst, s[-model.m:].max() / max(s[0], 1.0))
    return worst


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_in_quick_mode_and_its_numbers_hold(path, tmp_path, monkeypatch, record_property):
    from tsfm_jax.plants import HalfCar, MassSpring

    s = run_quick(path, tmp_path, monkeypatch, record_property)
    if path.stem == "01_quickstart":
        model = MassSpring().ts_model()
        K = np.asarray(s["K"])
        assert K.shape == (model.r, model.m, model.n) and s["verified"]
        assert lemma3(model, K, s["lam"]) <= 1e-7
        for c in ("z", "effort"):
            assert worst_pair(model, K, c) <= s["gamma"][c] * (1 + 1e-6)
        assert s["exact_err"] < 1e-10
        assert 0 < s["reaching_time"] < 5.0 and 0 < s["ise_X1"] < 1.0
        assert s["batch_all_ok"]
    elif path.stem == "02_half_car_sweeps":
        model = HalfCar().ts_model()
        assert s["compiles"] == 1 and s["lams"] == [-5.0, -30.0] and all(s["verified"])
        for lam, K, g in zip(s["lams"], s["K"], s["gamma"], strict=True):
            K = np.asarray(K)
            assert lemma3(model, K, lam) <= 1e-7
            for c in ("ride", "constraint"):
                assert worst_pair(model, K, c) <= g[c] * (1 + 1e-6)
        t, z = np.asarray(s["t"]), np.asarray(s["heave0"])
        rms = np.sqrt(np.sum(np.diff(t) * 0.5 * (z[1:] ** 2 + z[:-1] ** 2)) / (t[-1] - t[0]))
        assert rms == pytest.approx(s["rms_heave"][0], rel=1e-9)
        assert set(s["sweep_cases"].values()) == {8}
        m = s["sweep_mean_rms"]
        assert m["passive (u = 0)"] > 2 * m["true premises"]  # lambda = -5 rides far better than passive
        assert s["explorer_solves"] == 0  # the explorer reused the sweep's designs
    elif path.stem == "03_gain_refinement":
        model = HalfCar().ts_model()
        lam = s["lam"]
        assert lemma3(model, np.asarray(s["K_random"]), lam) <= 1e-7  # any free entries keep lambda
        Kr = np.asarray(s["K_refined"])
        assert lemma3(model, Kr, lam) <= 1e-7
        assert len(s["history"]) == s["steps"]
        assert np.isfinite(s["heldout_before"]) and np.isfinite(s["heldout_after"])
        if s["verified_after"]:
            for c, g in s["gamma_after"].items():
                assert worst_pair(model, Kr, c) <= g * (1 + 1e-6)
        # the certified run (the default): every accepted step's carried gamma at or below its cap
        assert s["max_over_caps"] <= 1.0
        for c, g in s["carried_gamma"].items():
            g = np.asarray(g, float)
            assert np.all(g[np.isfinite(g)] <= s["caps"][c])
        assert s["verified_after"] and all(s["gamma_after"][c] <= s["caps"][c] * (1 + 1e-6) for c in s["caps"])
        # lambda trained: Lemma 3 at the trained value, the certificate's bound against Lyapunov solves
        Kl = np.asarray(s["K_lam"])
        assert lemma3(model, Kl, s["lam_trained"]) <= 1e-7
        if s["lam_verified"]:
            for c, g in s["lam_gamma"].items():
                assert worst_pair(model, Kl, c) <= g * (1 + 1e-6)
