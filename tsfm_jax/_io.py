"""Atomic file writes (a temp file in the target directory, then `os.replace`), so a result,
checkpoint or sweep chunk on disk is always complete: an interrupted run leaves either the
old file or the new one, never half of one.

File modes are those `open(path, "w")` gives: a new file gets 0o666 less the umask (and a
directory's default ACL, where it has one), as the kernel applies them to `os.open(...,
0o666)`; a file that already exists keeps its permission bits. (`tempfile.mkstemp` would
create 0o600 files, unreadable to the group of a shared results folder.)"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import stat
from pathlib import Path

#: the temp file beside `path`: "<name>.<random>.tmp" (sweep resumption skips these)
_TMP = "{name}.{token}.tmp"


def _create_temp(path: Path) -> tuple[int, str]:
    """A new, empty temp file beside `path`, opened for writing: (fd, its path). Created by
    `os.open(..., 0o666)` with O_EXCL, so the umask applies exactly as for `open()`."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    while True:
        tmp = str(path.parent / _TMP.format(name=path.name, token=secrets.token_hex(4)))
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:  # another writer drew the same token: draw again
            continue


@contextlib.contextmanager
def atomic_open(path, mode: str = "w"):
    """Open a temp file beside `path` for writing; on success it replaces `path`. The new
    file's mode is what `open(path, "w")` would leave (module docstring)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temp(path)
    try:
        try:
            f = os.fdopen(fd, mode)
        except BaseException:
            os.close(fd)
            raise
        with f:
            with contextlib.suppress(FileNotFoundError):
                old = os.stat(path)
                if stat.S_ISREG(old.st_mode):  # open() keeps an existing file's permissions
                    os.chmod(tmp, stat.S_IMODE(old.st_mode))
            yield f
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_npz_atomic(path, arrays: dict) -> None:
    """np.savez of `arrays` to `path`, atomically."""
    import numpy as np

    with atomic_open(path, "wb") as f:
        np.savez(f, **arrays)


def jsonable(x):
    """`x` with NumPy / JAX arrays and scalars as lists and Python numbers, and the
    non-finite floats as the strings "inf", "-inf", "nan" (strict JSON has no such numbers;
    `float()` and `np.asarray(..., dtype=float)` read the strings back). The one encoding of
    non-finite numbers in every file tsfm_jax writes."""
    import numpy as np

    if hasattr(x, "__array__") and not isinstance(x, (str, bytes)) and not np.isscalar(x):
        x = np.asarray(x)
        return jsonable(x.tolist()) if x.ndim else jsonable(x.item())
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        x = x.item()
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return str(x)
    return x


def write_json(path, data, indent: int | None = 1) -> None:
    """`jsonable(data)` as strict JSON to `path`, atomically."""
    import json

    with atomic_open(path, "w") as f:
        json.dump(jsonable(data), f, indent=indent, allow_nan=False)


def write_text(path, text: str) -> None:
    """`text` to `path`, atomically."""
    with atomic_open(path, "w") as f:
        f.write(text)


# ---- reading JSON documents -----------------------------------------------------------------
#: what a parser of an ill-formed document raises, besides its own ValueErrors
_READ_ERRORS = (ValueError, KeyError, TypeError, AttributeError, IndexError)
#: a message that already names what is wrong ("form: expected ...", "design: unknown ...")
_NAMED = re.compile(r"^[A-Za-z_][\w.\[\]']*: ")


class _Traced(dict):
    """A JSON object that records, in a shared trail, the key path of every key read."""

    __slots__ = ("_path", "_trail")

    def __getitem__(self, key):
        self._trail[0] = self._path + (key,)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self._trail[0] = self._path + (key,)
        return super().get(key, default)

    def items(self):  # each (key, value) pair read in turn
        for key in dict.keys(self):
            self._trail[0] = self._path + (key,)
            yield key, dict.__getitem__(self, key)


def _traced(x, path: tuple, trail: list):
    if isinstance(x, dict):
        d = _Traced({k: _traced(v, path + (k,), trail) for k, v in x.items()})
        d._path, d._trail = path, trail
        return d
    if isinstance(x, list):
        return [_traced(v, path + (i,), trail) for i, v in enumerate(x)]
    return x


def _key_text(path: tuple) -> str:
    return "".join(f"[{k}]" if isinstance(k, int) else (f".{k}" if i else str(k)) for i, k in enumerate(path))


def read_document(parse, data, where: str):
    """`parse(data)` for a parsed JSON document `data`; whatever `parse` raises on an
    ill-formed one (KeyError, TypeError, AttributeError, IndexError, ValueError) becomes ONE
    ValueError line "{where}: key {path}: ..." naming the key path it was reading.

    The path is found by parsing once more, on a copy whose objects record each key read
    (only after a failure: a good document is parsed once, as plain dicts). A message that
    already names its subject ("form: expected ...") is prefixed by the object it was in;
    one that starts with `where` is the parser's own and is kept as it is."""
    try:
        return parse(data)
    except _READ_ERRORS as first:
        err, trail = first, [()]
        try:
            parse(_traced(data, (), trail))
        except _READ_ERRORS as again:
            err = again
        path = trail[0]
        if isinstance(err, KeyError):
            msg = "missing" if path and path[-1] == err.args[0] else f"no entry {err.args[0]!r}"
        else:
            msg = " ".join(str(err).split()) or type(err).__name__
        if isinstance(err, ValueError) and msg.startswith(where):
            raise ValueError(msg) from None  # the parser's own message, naming the key already
        if isinstance(err, ValueError) and _NAMED.match(msg):
            path = path[:-1]  # the validator named the field; say which object it is in
            while path and isinstance(path[-1], int):
                path = path[:-1]
        at = f"key {_key_text(path)}: " if path else ""
        raise ValueError(f"{where}: {at}{msg}") from None
