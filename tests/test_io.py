"""Atomic writes (tsfm_jax._io): an exception (or KeyboardInterrupt) in the middle of a
write leaves the previous file byte for byte and no temporary file behind; a completed
write replaces the file. Exercised directly and through the public writers
(Design.to_json, sweep chunks via save_npz_atomic)."""

import json

import numpy as np
import pytest

from tsfm_jax._io import atomic_open, save_npz_atomic
from tsfm_jax.plants import MassSpring
from tsfm_jax.synthesis import Design, Specification, design


def _files(d):
    return sorted(p.name for p in d.iterdir())


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_interrupted_write_keeps_the_old_file(tmp_path, exc):
    path = tmp_path / "out.json"
    path.write_text("old content")
    with pytest.raises(exc):
        with atomic_open(path, "w") as f:
            f.write("new content, half writ")
            f.flush()
            raise exc("interrupted")
    assert path.read_text() == "old content"
    assert _files(tmp_path) == ["out.json"]
    # a file that did not exist stays absent
    with pytest.raises(exc):
        with atomic_open(tmp_path / "fresh.json", "w") as f:
            f.write("x")
            raise exc("interrupted")
    assert _files(tmp_path) == ["out.json"]
    with atomic_open(path, "w") as f:
        f.write("new content")
    assert path.read_text() == "new content" and _files(tmp_path) == ["out.json"]


def test_npz_write_interrupted_by_a_bad_array(tmp_path):
    path = tmp_path / "chunk_00000.npz"
    save_npz_atomic(path, {"a": np.arange(3.0)})
    stamp = path.read_bytes()

    class Boom:
        def __array__(self, *a, **k):
            raise RuntimeError("cannot convert")

    with pytest.raises(RuntimeError):
        save_npz_atomic(path, {"a": np.ones(1000), "b": Boom()})
    assert path.read_bytes() == stamp and _files(tmp_path) == ["chunk_00000.npz"]
    with np.load(path) as f:
        np.testing.assert_array_equal(f["a"], np.arange(3.0))


def test_design_to_json_interrupted_mid_write(tmp_path, monkeypatch):
    """The JSON encoder fails after writing part of the file: the old design file stays."""
    d = design(MassSpring(), -10.0, Specification(objective="z", lmi_surfaces=False))
    path = tmp_path / "design.json"
    d.to_json(path)
    stamp = path.read_text()

    def half_then_fail(obj, fp=None, *a, **k):
        if fp is not None:
            fp.write('{"lam": -10.0, "K": [[[1.0, ')
            fp.flush()
        raise OSError("disk full")

    monkeypatch.setattr(json, "dump", half_then_fail)
    monkeypatch.setattr(json, "dumps", half_then_fail)
    with pytest.raises(OSError):
        d.to_json(path)
    monkeypatch.undo()
    assert path.read_text() == stamp and _files(tmp_path) == ["design.json"]
    back = Design.from_json(path)
    np.testing.assert_array_equal(back.K, d.K)
    assert back.gamma == d.gamma and back.verified == d.verified
