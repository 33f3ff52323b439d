"""The second process of `reproduce` (jobs=2): Example 1 and the peak stage of Example 2 run
beside Example 2 and the refinement.

The two groups share nothing but Example 2's H2 design, which the peak stage simulates and
times itself against: the parent sends that design's seconds through a queue once
example2/design.json is written (None when example 2 failed before it: the peak stage then
designs it itself). Each stage is mostly one thread (XLA compiles, the package's IPM), so
on two cores the groups run side by side with little contention (measured: the full run's
wall time 319 s in one process, 165 s in two, with the same numbers).

The process is started with "spawn" (a fork of a process running JAX's threads is
unsafe); its progress lines come back through a queue and are reported by the parent's
`progress` callable, with the elapsed time since the parent's start.
"""

from __future__ import annotations

import os
import queue
import threading
import time
import traceback
from pathlib import Path

from .._progress import Stages

#: how long the second process waits for Example 2's H2 design before designing it itself
H2_WAIT_S = 3600.0


def _h2(out: Path, h2q, ppid: int):
    """`example2.h2_design` once the parent sends the design's seconds; None when it sends
    None, when the parent is gone, or after H2_WAIT_S."""
    from .example2 import h2_design

    t0 = time.monotonic()
    while time.monotonic() - t0 < H2_WAIT_S:
        try:
            return h2_design(out, h2q.get(timeout=1.0))
        except queue.Empty:
            if os.getppid() != ppid:
                return None
    return None


def locked(report):
    """`report` called under one lock (the lines of two threads do not interleave)."""
    lock = threading.Lock()

    def call(text):
        with lock:
            report(text)

    return call


def side_stages(out: str, quick: bool, wall0: float, lines, h2q, ppid: int) -> None:
    """Example 1, then the peak stage (the second process's target): every progress line is
    put on `lines` as ("say", text); at the end ("result", {"example1", "example2_peak",
    "seconds", "cpu_seconds"}) or, when Example 1 raises, ("error", traceback text, partial
    result). A failure of the peak stage is recorded in its dict, as in one process."""
    from .. import _gc
    from . import example1, example2_peak

    _gc.configure()  # as the command's own process (a spawned process starts with Python's)
    out = Path(out)
    st = Stages(lambda text: lines.put(("say", text)))
    st.t0 -= time.time() - wall0  # the parent's clock (wall0: its start, time.time()): elapsed since ITS start
    c0 = time.process_time()
    res: dict = {}
    try:
        with st("example 1"):
            res["example1"] = example1.run(out, quick, st.say)
        h2 = _h2(out, h2q, ppid)
        with st("example 2 (peak)"):
            try:
                res["example2_peak"] = example2_peak.run(out, quick, st.say, h2=h2)
            except Exception as e:  # noqa: BLE001 - recorded in summary.json and REPORT.md
                res["example2_peak"] = {"error": f"{type(e).__name__}: {e}", "holds": False}
        res["seconds"], res["cpu_seconds"] = dict(st.seconds), time.process_time() - c0
        lines.put(("result", res))
    except BaseException:  # noqa: BLE001 - sent to the parent, which raises it
        lines.put(("error", traceback.format_exc(), res))


class SideProcessLost(RuntimeError):
    """The second process ended without a result and without an error message: it was
    killed or crashed (its exit code is in the message). Its stages did not fail, so the
    caller may run them again itself (`reproduce` does)."""


class SideProcess:
    """`side_stages` in a spawned process, its progress lines (already "[ elapsed s] ...")
    passed to `report` by a thread of this process (so `report` must be safe beside the
    caller's own lines: `locked`); report None: dropped. `start()`,
    `design_ready(seconds | None)`, then `result()`: the child's result dict; RuntimeError
    (with the child's traceback) when Example 1 failed there, `SideProcessLost` when the
    process ended without a result (killed, crashed). `stop()` ends it early."""

    def __init__(self, out: Path, quick: bool, wall0: float, report):
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        self._lines, self._h2q = ctx.Queue(), ctx.Queue()
        self._proc = ctx.Process(target=side_stages, name="tsfm-jax reproduce: example 1 and the peak stage",
                                 args=(str(out), bool(quick), float(wall0), self._lines, self._h2q, os.getpid()),
                                 daemon=True)
        self._report = report
        self._msg = None
        self._thread = threading.Thread(target=self._drain, daemon=True)

    def start(self) -> SideProcess:
        self._proc.start()
        self._thread.start()
        return self

    def stop(self) -> None:
        """End the process (the parent failed: nothing will collect its result)."""
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join(timeout=10)

    def design_ready(self, seconds) -> None:
        self._h2q.put(seconds)

    def _drain(self) -> None:
        while True:
            try:
                msg = self._lines.get(timeout=1.0)
            except queue.Empty:
                if not self._proc.is_alive():
                    try:  # a last message may still be in the pipe
                        msg = self._lines.get(timeout=1.0)
                    except queue.Empty:
                        return
                else:
                    continue
            if msg[0] == "say":
                if self._report is not None:
                    self._report(msg[1])
                continue
            self._msg = msg
            return

    def result(self) -> dict:
        self._thread.join()
        self._proc.join(timeout=60)
        if self._msg is None:
            raise SideProcessLost(f"reproduce: the second process (example 1 and the peak stage) ended without a "
                                  f"result (exit code {self._proc.exitcode})")
        if self._msg[0] == "error":
            raise RuntimeError("reproduce: example 1 failed in the second process:\n" + self._msg[1])
        return self._msg[1]
