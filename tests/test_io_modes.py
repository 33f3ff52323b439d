"""File modes of the atomic writers (tsfm_jax._io): every writer leaves the permission bits
that plain `open(path, "w")` leaves under the same umask (the reference: a file written by
`open` beside it), for a new file and for one that exists; still atomically (one file, no
temp file left)."""

import contextlib
import os
import stat

import numpy as np
import pytest

from tsfm_jax import _io

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX permission bits")


@contextlib.contextmanager
def umask(mask):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def _mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


def _atomic_text(p):
    with _io.atomic_open(p, "w") as f:
        f.write("x")


def _atomic_bytes(p):
    with _io.atomic_open(p, "wb") as f:
        f.write(b"x")


#: every writer of tsfm_jax._io, writing something to a path
WRITERS = {
    "atomic_open_w": _atomic_text,
    "atomic_open_wb": _atomic_bytes,
    "save_npz_atomic": lambda p: _io.save_npz_atomic(p, {"a": np.arange(3.0)}),
    "write_json": lambda p: _io.write_json(p, {"a": [1.0, float("nan")]}),
    "write_text": lambda p: _io.write_text(p, "x\n"),
}


def test_the_writer_table_is_complete():
    public = {n for n, v in vars(_io).items() if callable(v) and not n.startswith("_")
              and getattr(v, "__module__", None) == _io.__name__}
    assert public - {"jsonable", "read_document"} == {"atomic_open", "save_npz_atomic", "write_json", "write_text"}


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664), (0o027, 0o640)])
@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_new_files_honour_the_umask(tmp_path, writer, mask, expected):
    with umask(mask):
        with open(tmp_path / "reference", "w") as f:
            f.write("x")
        WRITERS[writer](tmp_path / "sub" / "out.dat")
    assert _mode(tmp_path / "reference") == expected  # what open() gives: 0o666 & ~mask
    assert _mode(tmp_path / "sub" / "out.dat") == expected
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["out.dat"]


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_an_existing_file_keeps_its_mode_as_with_open(tmp_path, writer):
    ref, out = tmp_path / "reference", tmp_path / "out.dat"
    for p in (ref, out):
        p.write_text("old")
        os.chmod(p, 0o640)
    with umask(0o077):
        with open(ref, "w") as f:  # open() truncates in place: the mode stays
            f.write("new")
        WRITERS[writer](out)
    assert _mode(ref) == 0o640
    assert _mode(out) == 0o640
    assert out.read_bytes() != b"old"


def test_an_interrupted_write_leaves_the_old_file_and_its_mode(tmp_path):
    out = tmp_path / "out.json"
    out.write_text("old")
    os.chmod(out, 0o604)
    with umask(0o022), pytest.raises(RuntimeError):
        with _io.atomic_open(out, "w") as f:
            f.write("half")
            raise RuntimeError("interrupted")
    assert out.read_text() == "old" and _mode(out) == 0o604
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_temp_names_are_fresh_per_write(tmp_path, monkeypatch):
    """Two writers that draw the same random token do not share a temp file (O_EXCL)."""
    tokens = iter(["aaaa", "aaaa", "bbbb"])
    monkeypatch.setattr(_io.secrets, "token_hex", lambda n: next(tokens))
    (tmp_path / "out.json.aaaa.tmp").write_text("another writer's file")
    _io.write_text(tmp_path / "out.json", "mine")
    assert (tmp_path / "out.json").read_text() == "mine"
    assert (tmp_path / "out.json.aaaa.tmp").read_text() == "another writer's file"
