"""Reading what `tsfm-jax sweep` writes (sweep.json and the .npz beside it, docs/formats.md
#sweep-json) back into the records `sweep_heatmap` draws."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

#: the per-case arrays of design i in the .npz that are not metrics
_FLAGS = ("status", "left_region", "saturated")


def read_sweep(path) -> tuple[dict, dict[str, np.ndarray]]:
    """({label: SweepArrays}, {parameter: "B"}) of a sweep file: `path` is the sweep.json
    (its .npz is read beside it, as its "arrays" key names it) or the .npz itself. One entry
    per --design, in order, labelled "lam = L" from the JSON (or "design i" from the .npz
    alone); the parameters are the .npz's `param_<name>` arrays. The result goes to
    `sweep_heatmap(summaries, cases, ...)` as it is."""
    from ..sim import SweepArrays

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: sweep file {str(path)!r} does not exist")
    meta = None
    if path.suffix == ".json":
        try:
            meta = json.loads(path.read_text())
            npz = path.with_name(meta["arrays"])
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise ValueError(f"path: {str(path)!r} is not a sweep summary of `tsfm-jax sweep` "
                             f"({type(e).__name__}: {e})") from None
    else:
        npz = path
    if not npz.is_file():
        raise FileNotFoundError(f"path: the sweep's arrays {str(npz)!r} do not exist")
    with np.load(npz) as f:
        arrays = {k: f[k] for k in f.files}
    count = sorted({int(m.group(1)) for k in arrays if (m := re.match(r"d(\d+)_status$", k))})
    if not count or count != list(range(len(count))):
        raise ValueError(f"path: {str(npz)!r} holds no per-design arrays d0_status, d1_status, ... of a sweep")
    if meta is not None and len(meta.get("designs", ())) != len(count):
        raise ValueError(f"path: {str(path)!r} names {len(meta.get('designs', ()))} designs, its arrays hold "
                         f"{len(count)}")
    out = {}
    for i in count:
        pre = f"d{i}_"
        metrics = {k[len(pre):]: v for k, v in arrays.items() if k.startswith(pre) and k[len(pre):] not in _FLAGS}
        label = f"lam = {meta['designs'][i]['lam']:g}" if meta is not None else f"design {i}"
        if label in out:  # two designs at one lambda: keep both apart
            label = f"{label} ({meta['designs'][i]['design']})"
        out[label] = SweepArrays(metrics=metrics, status=arrays[pre + "status"],
                                 left_region=arrays.get(pre + "left_region"), saturated=arrays.get(pre + "saturated"))
    params = {k[len("param_"):]: v for k, v in arrays.items() if k.startswith("param_")}
    return out, params
