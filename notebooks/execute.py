"""Re-execute the notebooks and store their outputs (figures, tables) in place.

    python notebooks/execute.py                 # every notebook, full mode
    python notebooks/execute.py 01 03           # the notebooks whose names start so
    python notebooks/execute.py --quick --out /tmp/nb   # quick mode (TSFM_QUICK=1), copies elsewhere

Each notebook runs top to bottom on a fresh kernel from the notebooks/ directory, with the
inline backend (figures become PNG outputs); the timing metadata nbclient adds is dropped so a re-run only changes what
the notebook shows. A failing cell stops that notebook with its error (the file is not
overwritten) and the script exits 1 after trying the others.

Each executed notebook's metadata records what its outputs were computed with,
`metadata.tsfm_jax = {"quick": ..., "version": ..., "defaults_hash": ...}`: the package's
version and a SHA-256 of the defaults the notebook's outputs depend on (`defaults(name)`:
the plants' default design specifications and parameters, the default Specification, the
defaults of design, design_sweep, make_config, simulate and sweep, and for the notebooks
that refine (`REFINES`) those of refine: solver, optimizer, sampling, objective,
certification). tests/test_notebook_meta.py fails when a
stored notebook's record differs from the current one: re-execute that notebook.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import inspect
import json
import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

HERE = Path(__file__).resolve().parent

#: the package's plants each notebook designs for (04 writes its own plant)
PLANTS = {"01": ("MassSpring",), "02": ("HalfCar",), "03": ("HalfCar",), "04": ()}
#: the notebooks that call `refine` (only their outputs depend on the refinement's defaults)
REFINES = {"03", "04"}


def canonical(x):
    """`x` as plain JSON values, the same on every machine: records (dataclasses, equinox
    modules) as their type name and fields, mappings with sorted string keys, arrays as
    lists, floats written with 10 significant digits, functions by qualified name, any
    other object by its type name (never a repr, which may hold an address)."""
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, int):
        return int(x)
    if isinstance(x, float):
        return format(x, ".10g")
    if hasattr(x, "shape") and hasattr(x, "tolist"):  # NumPy / JAX arrays and scalars
        return canonical(x.tolist())
    if isinstance(x, (list, tuple)):
        return [canonical(v) for v in x]
    if hasattr(x, "keys") and hasattr(x, "__getitem__"):
        return {str(k): canonical(x[k]) for k in sorted(x.keys(), key=str)}
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {"type": type(x).__qualname__,
                **{f.name: canonical(getattr(x, f.name)) for f in dataclasses.fields(x) if f.name != "transform"}}
    if inspect.isfunction(x) or inspect.isclass(x):
        return f"{x.__module__}.{x.__qualname__}"
    return {"type": type(x).__qualname__}


def _signature_defaults(fn) -> dict:
    return {k: canonical(p.default) for k, p in inspect.signature(fn).parameters.items()
            if p.default is not inspect.Parameter.empty}


def defaults(name: str) -> dict:
    """The defaults notebook `name` ("04_own_plant", or its prefix "04") depends on, as
    canonical JSON values."""
    import tsfm_jax.plants as plants
    from tsfm_jax import refinement, sim, synthesis

    fns = [(synthesis, "design"), (synthesis, "design_sweep"), (sim, "make_config"), (sim, "simulate"), (sim, "sweep")]
    out = {"specification": canonical(synthesis.Specification())}
    if name[:2] in REFINES:
        out["refine_records"] = {n: canonical(getattr(refinement, n)()) for n in ("Sampling", "Objective", "Certified")}
        fns.append((refinement, "refine"))
    out.update({f"{mod.__name__.rpartition('.')[2]}.{fn}": _signature_defaults(getattr(mod, fn)) for mod, fn in fns})
    for p in PLANTS[name[:2]]:
        plant = getattr(plants, p)()
        out[f"plant.{p}"] = {"parameters": canonical(plant), "design_spec": canonical(plant.design_spec())}
    return out


def defaults_hash(record: dict) -> str:
    """SHA-256 of a canonical JSON text of `record` (sorted keys, no spaces)."""
    text = json.dumps(record, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def stamp(name: str, quick: bool) -> dict:
    """The metadata an execution of notebook `name` stores: quick mode, the package version,
    the hash of its defaults."""
    import importlib.metadata

    return {"quick": bool(quick), "version": importlib.metadata.version("tsfm_jax"),
            "defaults_hash": defaults_hash(defaults(name))}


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
    nb.metadata["tsfm_jax"] = stamp(path.stem, quick)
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
