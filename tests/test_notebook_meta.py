"""The stored notebooks are not stale: each one's metadata names the package version and the
hash of the defaults its outputs were computed with (notebooks/execute.py writes both when it
executes a notebook), and both equal the current ones. A notebook whose record differs shows
outputs of other defaults: re-execute it with `python notebooks/execute.py NN`."""

import copy
import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))


def _execute():
    spec = importlib.util.spec_from_file_location("_tsfm_nb_execute", ROOT / "notebooks" / "execute.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


EXE = _execute()


def stale(stored: dict, name: str) -> list[str]:
    """What differs between a notebook's stored record and the current one ([] if current)."""
    now = EXE.stamp(name, quick=False)
    return [f"{k}: stored {stored.get(k)!r}, now {now[k]!r}" for k in ("version", "defaults_hash")
            if stored.get(k) != now[k]]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_stored_notebook_was_executed_with_the_current_defaults(path):
    meta = json.loads(path.read_text())["metadata"].get("tsfm_jax", {})
    assert meta.get("quick") is False, f"{path.name}: stored outputs must be a full run"
    found = stale(meta, path.stem)
    assert not found, f"{path.name} is stale ({'; '.join(found)}): run python notebooks/execute.py {path.stem[:2]}"


def test_every_notebook_names_its_plants():
    assert {p.stem[:2] for p in NOTEBOOKS} <= set(EXE.PLANTS)


def test_the_hash_changes_with_a_default_and_not_with_the_order_of_keys():
    rec = EXE.defaults("04_own_plant")
    h = EXE.defaults_hash(rec)
    assert h == EXE.defaults_hash(dict(reversed(list(rec.items()))))  # canonical JSON: key order is irrelevant
    assert h == EXE.defaults_hash(json.loads(json.dumps(rec)))
    # outputs computed before certified refinement was refine's default: another hash
    old = copy.deepcopy(rec)
    from tsfm_jax.refinement import Uncapped

    old["refinement.refine"]["certification"] = EXE.canonical(Uncapped())
    assert EXE.defaults_hash(old) != h
    # a plant's default specification is part of the notebooks that design for it
    assert "plant.HalfCar" in EXE.defaults("02") and "plant.HalfCar" not in EXE.defaults("04")
    # only the notebooks that refine depend on the refinement's defaults
    assert "refine_records" in EXE.defaults("03") and "refinement.refine" in EXE.defaults("04")
    assert "refine_records" not in EXE.defaults("01") and "refinement.refine" not in EXE.defaults("02")
    assert EXE.defaults("02")["plant.HalfCar"]["design_spec"]["objective"] == ["ride", "constraint"]


def test_a_notebook_without_the_record_or_with_an_old_one_is_stale():
    assert stale({"quick": False}, "04_own_plant")  # notebook 04 as stored before the record existed
    now = EXE.stamp("04_own_plant", quick=False)
    assert stale({**now, "defaults_hash": "0" * 64}, "04_own_plant") == [
        f"defaults_hash: stored {'0' * 64!r}, now {now['defaults_hash']!r}"]
    assert stale({**now, "version": "0.0.0"}, "04_own_plant")
    assert stale(now, "04_own_plant") == []


def test_canonical_values_are_plain_and_machine_independent():
    import numpy as np

    from tsfm_jax.synthesis import Specification

    assert EXE.canonical(0.1 + 0.2) == EXE.canonical(0.3) == "0.3"  # no last-digit noise
    assert EXE.canonical(np.array([[1.0, 2.5]])) == [["1", "2.5"]]
    assert EXE.canonical((1, {"b": 2, "a": None})) == [1, {"a": None, "b": 2}]
    spec = EXE.canonical(Specification())
    assert spec["type"] == "Specification" and " at 0x" not in json.dumps(spec)
    assert EXE.canonical(object()) == {"type": "object"}
