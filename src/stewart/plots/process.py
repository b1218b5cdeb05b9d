"""Fig. 7 drawn in a child process, beside the simulation (docs/performance.md).

Importing matplotlib and drawing Fig. 7 take about as long as the default
run's loop, and the machines have two cores or more.  Where a second core is
free (:func:`second_core_free`), ``stewart run`` starts a
:class:`FigureProcess` first: the child (:func:`main`, also
``python -m stewart.plots.process``) imports matplotlib, builds Fig. 7's
empty frame and draws it once at the PNG's resolution
(:func:`~stewart.plots.figure7.warm_frame`: fonts, renderer and the fixed
texts ready) while the parent imports MuJoCo, builds the plant and runs the
loop (docs/performance.md "Start-up, round 4").  After the loop the parent
writes the figure's arrays (:class:`~stewart.plots.figure7.Figure7Data`) to a
file in the run's temporary folder and sends the child one request line; the
child draws the figure into that frame and folder while the parent writes
``timeseries.csv`` and ``summary.json``; :meth:`FigureProcess.wait` then
reaps the child and removes the hand-over file before the run folder's
manifest is written.  The child ends with ``os._exit`` once it has reported
(its interpreter's shutdown took ≈ 0.2 s, which the parent waited for).  The PNG is
byte for byte the one :func:`~stewart.plots.figure7.plot_figure7` writes in
the parent.

Failure is never silent: a child that fails to import matplotlib, to read
the data or to draw makes :meth:`~FigureProcess.wait` raise (a
:class:`FigureProcessError` with the child's message for a stewart error such
as a missing matplotlib; a ``RuntimeError`` with the child's traceback for a
bug), so the run folder is discarded exactly as when the figure fails in the
parent.  The child is always reaped: :meth:`~FigureProcess.close` (also on
leaving the ``with`` block, on any exception or Ctrl-C) kills and waits for a
child that is still running; a parent killed outright closes the child's
stdin, and the child exits on end of file.  The child runs in its own process
group, so a Ctrl-C at the terminal reaches only the parent, which saves the
partial run — figure included — marked interrupted.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path
from typing import IO, Any

from ..errors import StewartError

__all__ = ["FigureProcess", "FigureProcessError", "HAND_OVER", "LOADAVG", "main",
           "second_core_free"]

#: The hand-over file's name in the run's temporary folder (removed by
#: :meth:`FigureProcess.wait`).
HAND_OVER = ".figure7-data.npz"
#: Longest wait [s] for the child to draw once asked (it takes well under 1 s).
WAIT_TIMEOUT_S = 300.0


#: The child's command: this stewart's folder first on its path unless it is on
#: it already (a site-packages folder is never moved ahead of the standard library).
#: It ends with ``os._exit`` once its report is flushed: the PNG is closed by
#: then, and the interpreter's own shutdown with matplotlib loaded (≈ 0.2 s,
#: docs/performance.md "Start-up, round 4") is what the parent would wait for.
_CHILD = ("import os, sys; root = sys.argv[1]; "
          "root in sys.path or sys.path.insert(0, root); "
          "from stewart.plots.process import main; code = main(); "
          "sys.stdout.flush(); sys.stderr.flush(); os._exit(code)")


#: Linux's load figures; its fourth field is "runnable tasks now/all tasks".
LOADAVG = Path("/proc/loadavg")


def second_core_free() -> bool:
    """True if this process may use two CPUs or more and, right now, the other
    runnable tasks leave one of them free.

    Without a free core the child only adds its own start-up (≈ 0.3 s of CPU)
    and takes CPU from the parent while it starts: measured at load 1–5 on 2
    cores, the run took 0.1–0.7 s longer with the child (docs/performance.md).
    The count of runnable tasks is read at this instant (``/proc/loadavg``),
    not the 1-minute average, which also counts this user's previous runs;
    elsewhere the 1-minute average is used.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        cores = os.cpu_count() or 1
    if cores < 2:
        return False
    try:
        runnable = int(LOADAVG.read_text().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        try:
            return os.getloadavg()[0] < cores - 0.5
        except (AttributeError, OSError):
            return True
    return runnable - 1 < cores - 1  # this process is one of the runnable


class FigureProcessError(StewartError, RuntimeError):
    """The figure process could not draw the figure (says why: the child's message)."""


class FigureProcess:
    """A child process that draws Fig. 7 of one run (see the module doc).

    ``with FigureProcess() as figure:`` starts it; ``figure.submit(data,
    png)`` hands the figure over (returns at once), ``figure.wait()`` waits
    for the PNG and raises if the child failed.  Where no child can be
    started (no ``sys.executable``, an ``OSError``) or would not help
    (``child=None``, the default, asks :func:`second_core_free`; ``child``
    True or False decides), :meth:`submit` draws in this process instead —
    the same PNG either way.
    """

    def __init__(self, *, child: bool | None = None) -> None:
        self._proc: subprocess.Popen[bytes] | None = None
        self._result: IO[bytes] | None = None
        self._hand_over: Path | None = None
        self._png: Path | None = None
        if child is None:
            child = second_core_free()
        if not sys.executable or not child:
            return
        self._result = tempfile.TemporaryFile()
        # the child imports the same stewart as this process, wherever it came from
        root = str(Path(__file__).resolve().parents[2])
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", _CHILD, root], stdin=subprocess.PIPE,
                stdout=self._result, close_fds=True, process_group=0)
        except OSError:
            self._result.close()
            self._result = None

    def __enter__(self) -> FigureProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def pid(self) -> int | None:
        """The child's process id (None: drawing in this process)."""
        return None if self._proc is None else self._proc.pid

    def submit(self, data: Any, png: str | Path) -> None:
        """Hand ``data`` (a :class:`~stewart.plots.figure7.Figure7Data`) over to be
        drawn into ``png``; the hand-over file goes next to ``png``."""
        png = Path(png)
        if self._proc is None or self._proc.stdin is None:
            from .figure7 import draw_figure7

            draw_figure7(data, png)
            return
        self._png = png
        self._hand_over = data.save(png.parent / HAND_OVER)
        request = json.dumps({"data": str(self._hand_over), "png": str(png)}) + "\n"
        with contextlib.suppress(BrokenPipeError):  # a child that died: wait() says why
            self._proc.stdin.write(request.encode())
            self._proc.stdin.flush()
        with contextlib.suppress(BrokenPipeError):
            self._proc.stdin.close()

    def wait(self, timeout: float = WAIT_TIMEOUT_S) -> None:
        """Wait for the figure asked by :meth:`submit`; raise if the child failed.

        Removes the hand-over file either way; the child is reaped on return.
        """
        proc = self._proc
        if proc is None:
            return
        if self._png is None:  # nothing was asked: the child is not needed
            self.close()
            return
        try:
            try:
                code = proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.close()
                raise RuntimeError(f"the figure process (pid {proc.pid}) drew nothing in "
                                   f"{timeout:g} s; it was stopped") from None
            self._check(code)
        finally:
            if self._hand_over is not None:
                self._hand_over.unlink(missing_ok=True)
            self.close()

    def _check(self, code: int) -> None:
        """Raise unless the child reported the figure written."""
        doc: dict[str, Any] = {}
        if self._result is not None:
            self._result.seek(0)
            text = self._result.read().decode("utf-8", "replace").strip()
            with contextlib.suppress(ValueError):
                doc = json.loads(text.splitlines()[-1]) if text else {}
        if code == 0 and doc.get("ok") and self._png is not None and self._png.is_file():
            return
        if doc.get("stewart_error"):
            raise FigureProcessError(f"Fig. 7 was not drawn: {doc.get('message')}")
        if doc.get("error"):
            raise RuntimeError(f"the figure process failed drawing Fig. 7 ({doc['error']}: "
                               f"{doc.get('message')}); its traceback:\n"
                               f"{doc.get('traceback', '')}")
        raise RuntimeError(f"the figure process exited with code {code} without drawing "
                           "Fig. 7")

    def close(self) -> None:
        """Stop (if still running) and reap the child; idempotent."""
        proc = self._proc
        if proc is not None:
            if proc.stdin is not None:
                with contextlib.suppress(OSError):
                    proc.stdin.close()
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            self._proc = None
        if self._result is not None:
            self._result.close()
            self._result = None


def _serve(request: str, frame: tuple[Any, Any]) -> None:
    from .figure7 import Figure7Data, draw_figure7

    req = json.loads(request)
    draw_figure7(Figure7Data.load(req["data"]), req["png"], frame=frame)


def main() -> int:
    """The child: import matplotlib and draw Fig. 7's empty frame once, then draw
    the one figure asked on stdin into it (see the module doc); reports one JSON
    line on stdout."""
    # the terminal's Ctrl-C is the parent's to handle (it still needs the figure)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from .figure7 import figure7_frame, warm_frame

        # matplotlib loaded and the fixed part drawn now, while the parent simulates
        frame = figure7_frame()
        warm_frame(frame)
        request = sys.stdin.readline()
        if not request:
            return 0  # the parent went away or needs no figure
        _serve(request, frame)
    except StewartError as exc:
        print(json.dumps({"stewart_error": type(exc).__name__, "message": str(exc)}))
        return 1
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises
        print(json.dumps({"error": type(exc).__name__, "message": str(exc),
                          "traceback": traceback.format_exc()}))
        return 1
    print(json.dumps({"ok": True}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
