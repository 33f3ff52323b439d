"""nbclient's Output-widget frontend and a cell-timeout stall -> results/benchmarks/nbclient_stall.json
(issue 27 item 3: the notebook-02 wait).

nbclient acts as the frontend of ipywidgets' Output widget: for each output written into
an Output it sends the widget's new state back to the kernel on the shell channel, from
the task that reads IOPub, while another task polls the same shell socket for the cell's
execute_reply. After such a send the poll may not wake when the reply arrives; it then
sleeps the whole cell timeout, and pyzmq's final non-blocking poll finds the reply, so the
run goes on as if nothing happened. Notebook 02's Explorer cell (an Output redrawn with
clear_output(wait=True)) met it: one cell timeout between two cells, 1 run in 13.

This script runs one notebook of `--pairs` pairs of cells (20 writes into a fresh Output;
then `x = 1`) on one kernel with a cell timeout of `--timeout` s, once with nbclient's
default handlers and once without the "jupyter.widget" comm handler (what
tests/test_notebooks.py does), and records per mode the wall time and the gaps between one
cell's execute_reply and the next cell's execute_input (both the kernel's timestamps): a
gap of about the timeout is a stall.

Run: python experiments/benchmarks/nbclient_stall.py [--pairs 150] [--timeout 12] [--out ...]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from datetime import datetime
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from tsfm_jax._io import write_json

WRITES = ("out = W.Output(); display(out)\n"
          "for i in range(20):\n"
          "    with out:\n"
          "        out.clear_output(wait=True)\n"
          "        print(i)\n")


def _stamp(s: str) -> datetime:
    return datetime.fromisoformat(s.replace("Z", "+00:00"))


def run(mode: str, pairs: int, timeout: int) -> dict:
    """Execute the notebook in `mode` ("default" or "without_output_widget"); its gaps."""
    cells = [nbformat.v4.new_code_cell("import ipywidgets as W\nfrom IPython.display import display")]
    for _ in range(pairs):
        cells += [nbformat.v4.new_code_cell(WRITES), nbformat.v4.new_code_cell("x = 1")]
    nb = nbformat.v4.new_notebook(cells=cells)
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3")
    if mode == "without_output_widget":
        client.comm_open_handlers = {k: v for k, v in client.comm_open_handlers.items() if k != "jupyter.widget"}
    t0 = time.perf_counter()
    client.execute()
    wall = time.perf_counter() - t0
    gaps = [(_stamp(b.metadata.execution["iopub.execute_input"])
             - _stamp(a.metadata.execution["shell.execute_reply"])).total_seconds()
            for a, b in zip(nb.cells, nb.cells[1:], strict=False)]
    return {"wall_seconds": wall, "cells": len(cells), "max_gap_seconds": max(gaps),
            "stalls": sum(g > 0.5 * timeout for g in gaps),
            "stall_gaps_seconds": [g for g in gaps if g > 0.5 * timeout]}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=150)
    ap.add_argument("--timeout", type=int, default=12)
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/nbclient_stall.json"))
    a = ap.parse_args(argv)
    if a.pairs < 1:
        ap.error(f"--pairs: expected at least 1, got {a.pairs}")
    if a.timeout < 2:
        ap.error(f"--timeout: expected at least 2 seconds, got {a.timeout}")
    import nbclient
    import zmq

    out = {"when": datetime.now().isoformat(timespec="seconds"), "machine": platform.machine(),
           "cpus": os.cpu_count(), "nbclient": nbclient.__version__, "pyzmq": zmq.__version__,
           "pairs": a.pairs, "timeout_seconds": a.timeout,
           "modes": {m: run(m, a.pairs, a.timeout) for m in ("default", "without_output_widget")}}
    write_json(a.out, out)
    for m, r in out["modes"].items():
        print(f"{m}: {r['cells']} cells, wall {r['wall_seconds']:.1f} s, stalls {r['stalls']}, "
              f"largest gap {r['max_gap_seconds']:.2f} s")
    return out


if __name__ == "__main__":
    main()
