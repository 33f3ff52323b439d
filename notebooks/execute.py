"""Re-execute the notebooks and store their outputs (figures, tables) in place.

    python notebooks/execute.py                 # every notebook, full mode
    python notebooks/execute.py 01 03           # the notebooks whose names start so
    python notebooks/execute.py --quick --out /tmp/nb   # quick mode (TSFM_QUICK=1), copies elsewhere

Each notebook runs top to bottom on a fresh kernel from the notebooks/ directory, with the
inline backend (figures become PNG outputs); the timing metadata nbclient adds is dropped so a re-run only changes what
the notebook shows. A failing cell stops that notebook with its error (the file is not
overwritten) and the script exits 1 after trying the others.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

HERE = Path(__file__).resolve().parent


def notebooks(prefixes=()) -> list[Path]:
    paths = sorted(HERE.glob("[0-9][0-9]_*.ipynb"))
    if prefixes:
        paths = [p for p in paths if any(p.name.startswith(s) for s in prefixes)]
    return paths


def _clean(nb) -> None:
    for c in nb.cells:
        c.metadata.pop("execution", None)


def execute(path: Path, *, quick: bool = False, timeout: int = 1800, kernel: str = "python3"):
    """Execute one notebook (in a fresh kernel, cwd = notebooks/) and return it."""
    nb = nbformat.read(path, as_version=4)
    env_before = {k: os.environ.get(k) for k in ("TSFM_QUICK", "MPLBACKEND", "PYTHONPATH")}
    os.environ["TSFM_QUICK"] = "1" if quick else "0"
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"  # figures become outputs
    # the kernel imports this checkout's tsfm_jax, whatever is installed
    os.environ["PYTHONPATH"] = os.pathsep.join([str(HERE.parent)] + ([env_before["PYTHONPATH"]]
                                                                      if env_before["PYTHONPATH"] else []))
    try:
        NotebookClient(nb, timeout=timeout, kernel_name=kernel, store_widget_state=True,
                       resources={"metadata": {"path": str(HERE)}}).execute()
    finally:
        for k, v in env_before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    _clean(nb)
    nb.metadata["tsfm_jax"] = {"quick": bool(quick)}
    return nb


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", help="name prefixes (default: every notebook), e.g. 01 02")
    ap.add_argument("--quick", action="store_true", help="TSFM_QUICK=1: short horizons, few cases")
    ap.add_argument("--out", default=None, help="write the executed copies here (default: in place)")
    ap.add_argument("--timeout", type=int, default=1800, help="seconds per cell (default 1800)")
    args = ap.parse_args(argv)
    paths = notebooks(args.names)
    if not paths:
        print(f"no notebook matches {args.names}", file=sys.stderr)
        return 2
    failed = []
    for p in paths:
        t0 = time.perf_counter()
        try:
            nb = execute(p, quick=args.quick, timeout=args.timeout)
        except CellExecutionError as e:
            print(f"{p.name}: FAILED\n{e}", file=sys.stderr)
            failed.append(p.name)
            continue
        dest = Path(args.out) / p.name if args.out else p
        dest.parent.mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, dest)
        print(f"{p.name}: executed in {time.perf_counter() - t0:.0f} s -> {dest}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
