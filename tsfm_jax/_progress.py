"""Progress reporting: a tqdm bar on a terminal, silence in CI logs and when asked.

`enabled(quiet)` decides once for every long-running call (design stages, the lambda
sweep, `sweep`, `reproduce`):

- quiet=True (the CLI's `--quiet`, `progress=False` in the Python API): nothing;
- the environment variable ``CI`` (any value but "", "0", "false") or ``TSFM_QUIET=1``:
  nothing, so CI logs hold no carriage-return bars;
- stderr is not a terminal (a pipe, a file, a notebook kernel): nothing, unless
  quiet=False was passed explicitly (then a bar is drawn anyway: tqdm.auto renders a
  widget bar in Jupyter when ipywidgets is installed, a text bar otherwise).

`bar(...)` is `tqdm.auto.tqdm` with that decision applied. `stages(...)` reports named
stages with their elapsed time through a callable (print by default): one line per stage
start and end, which reads well in a CI log too, so only quiet=True silences it.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterable

_FALSE = ("", "0", "false", "no")


def _ci() -> bool:
    return (os.environ.get("CI", "").strip().lower() not in _FALSE
            or os.environ.get("TSFM_QUIET", "").strip().lower() not in _FALSE)


def _tty() -> bool:
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


def enabled(quiet: bool | None = None) -> bool:
    """Whether to show progress. quiet: True silences; False forces it on (still silent in
    CI); None (the default) shows it only on a terminal outside CI."""
    if quiet is True or _ci():
        return False
    if quiet is False:
        return True
    return _tty()


def bar(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
        unit: str = "it", quiet: bool | None = None, leave: bool = False, **kwargs):
    """A tqdm bar (tqdm.auto: a widget in Jupyter) or a disabled one, per `enabled(quiet)`."""
    from tqdm.auto import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, leave=leave,
                disable=not enabled(quiet), **kwargs)


class Stages:
    """Named stages with elapsed times: `with st("designs"): ...` reports
    "[ 12.3 s] designs" when the stage starts and "... done in 4.5 s" when it ends,
    through `report` (a callable taking one string; None or quiet: silent). The elapsed
    times stay in `.seconds` {stage: seconds} whatever the reporting."""

    def __init__(self, report: Callable[[str], object] | None = print, *, quiet: bool | None = None,
                 prefix: str = ""):
        # one line per stage start / end: fit for CI logs too, so only quiet=True silences it
        self.report = report if (report is not None and quiet is not True) else None
        self.prefix = prefix
        self.t0 = time.perf_counter()
        self.seconds: dict[str, float] = {}

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def say(self, text: str) -> None:
        if self.report is not None:
            self.report(f"[{self.elapsed():7.1f} s] {self.prefix}{text}")

    def __call__(self, name: str):
        return _Stage(self, name)


class _Stage:
    def __init__(self, owner: Stages, name: str):
        self.owner, self.name = owner, name

    def __enter__(self):
        self.t = time.perf_counter()
        self.owner.say(self.name)
        return self

    def __exit__(self, exc_type, exc, tb):
        dt = time.perf_counter() - self.t
        self.owner.seconds[self.name] = round(dt, 2)
        self.owner.say(f"{self.name}: {'failed' if exc_type else 'done'} in {dt:.1f} s")
        return False


def stages(report: Callable[[str], object] | None = print, *, quiet: bool | None = None,
           prefix: str = "") -> Stages:
    """A `Stages` reporter (see there)."""
    return Stages(report, quiet=quiet, prefix=prefix)
