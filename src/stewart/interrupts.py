"""Ctrl-C that never lands inside numba's compiler (docs/architecture.md,
"Ctrl-C and the compiler").

Python runs a signal's handler at the next bytecode boundary of the main
thread.  While numba compiles or loads a kernel from its on-disk cache, some
of that Python code runs inside C callbacks of LLVM (llvmlite's object
cache); a ``KeyboardInterrupt`` raised there is swallowed by ctypes ("Exception
ignored on calling ctypes callback function") and LLVM is left half-way: the
process then died of a segmentation fault (seen: ``stewart run`` given
Ctrl-C 0.5 s after "motion starts" on a loaded machine, exit -11 instead of
the interrupted run's 130).  :func:`sigint_outside_compiler` therefore
installs a SIGINT handler that raises as Python's default one does, except
while this thread holds numba's compiler lock: the interrupt is then handed
to a small thread that waits for the lock to be released and delivers it
again (:func:`_thread.interrupt_main`), so the run stops a moment later, at
a safe point, and is saved as interrupted.
"""

from __future__ import annotations

import _thread
import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType

__all__ = ["sigint_outside_compiler"]

_pending = threading.Event()


def _compiler_lock() -> object | None:
    """numba's global compiler lock, if numba is imported (else no kernel is
    being compiled)."""
    module = sys.modules.get("numba.core.compiler_lock")
    return None if module is None else module.global_compiler_lock


def _redeliver(lock: object) -> None:
    """Wait until the main thread has released the compiler lock, then
    interrupt it again (the handler decides anew: the lock may be held for the
    next kernel by then)."""
    with lock:  # type: ignore[attr-defined]  # numba's _CompilerLock is a context manager
        pass
    _pending.clear()
    _thread.interrupt_main(signal.SIGINT)


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    lock = _compiler_lock()
    if lock is not None and lock.is_locked():  # type: ignore[attr-defined]  # held by this thread
        if not _pending.is_set():
            _pending.set()
            threading.Thread(target=_redeliver, args=(lock,), daemon=True,
                             name="stewart-sigint-after-compile").start()
        return
    signal.default_int_handler(signum, frame)  # raises KeyboardInterrupt


@contextlib.contextmanager
def sigint_outside_compiler() -> Iterator[bool]:
    """Run the block with SIGINT delivered outside numba's compiler (see the
    module doc); yields whether the handler was installed: only on the main
    thread and over Python's default handler (a caller's own handler, e.g.
    the teleop console's, is left alone)."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield False
        return
    signal.signal(signal.SIGINT, _on_sigint)
    try:
        yield True
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
