"""How the live view's processes give way to the control loop on the CPU
(docs/operator-view.md, "Scheduling").

Linux's fair scheduler (EEVDF since 6.6) lets a running task finish a
*protected slice* (0.7 ms × (1 + log2 CPUs), 1.4 ms on 2 CPUs) before a task
that wakes may take its CPU, unless the waking task's slice is shorter
(``PREEMPT_SHORT``, 6.12+).  The control loop sleeps between ticks and wakes
every millisecond: a neighbour inside its protected slice makes the tick up
to that slice late, niced or not — nice sets a share of the CPU, not who
goes first.  So the view's process (and the tests' browser) asks for

* ``SCHED_BATCH``: its wakeups never preempt a running task (the loop);
* a longer slice than the default (:data:`SLICE_S`; ``sched_setattr``'s
  ``sched_runtime`` for a fair task, Linux 6.12+): a loop that wakes, with
  the default slice, preempts it at once;
* its nice value (its share of the CPU; unchanged by the two above).

Its share is unchanged, so the e-stop it receives from the page is not
starved; a page's click waits at most for the running task's slice, then
the view's turn (measured in docs/operator-view.md).

Standard library only: the tests' browser wrapper runs this file as a
script, ``python sched.py NICE -- COMMAND...``, to start the browser so.
"""

from __future__ import annotations

import ctypes
import os
import platform
import struct
import sys

__all__ = ["SLICE_S", "give_way", "main"]

#: The slice the view's processes ask for [s]: above the default slice on up
#: to 8 CPUs (0.7 ms × 4 = 2.8 ms) and short enough that a click waiting for
#: its turn on a busy CPU is served within a few tens of ms.
SLICE_S = 0.010
# sched_setattr's number by architecture (asm/unistd.h)
_SYS_SCHED_SETATTR = {"x86_64": 314, "aarch64": 274}
_SCHED_BATCH = 3
# struct sched_attr, SCHED_ATTR_SIZE_VER1 (56 bytes): size, policy, flags,
# nice, priority, runtime, deadline, period, util_min, util_max
_ATTR = struct.Struct("IIQiIQQQII")


def _setattr(tid: int, nice: int, slice_ns: int) -> bool:
    number = _SYS_SCHED_SETATTR.get(platform.machine())
    if number is None or not sys.platform.startswith("linux"):
        return False
    attr = ctypes.create_string_buffer(
        _ATTR.pack(_ATTR.size, _SCHED_BATCH, 0, nice, 0, slice_ns, 0, 0, 0, 0), _ATTR.size)
    libc = ctypes.CDLL(None, use_errno=True)
    if int(libc.syscall(number, tid, attr, 0)) != 0:
        return False
    # a kernel without custom slices ignores sched_runtime: read it back
    # (sched_getattr is the next number on both architectures)
    back = ctypes.create_string_buffer(_ATTR.size)
    if int(libc.syscall(number + 1, tid, back, _ATTR.size, 0)) != 0:
        return False
    return bool(_ATTR.unpack(back.raw)[5] == slice_ns)


def _threads() -> list[int]:
    """The calling process's threads (Linux: ``/proc/self/task``; else itself)."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]


def give_way(nice: int, slice_s: float | None = SLICE_S) -> str:
    """Make every thread of the calling process (those started at import,
    e.g. a BLAS pool's, too), and every thread and process started
    afterwards, give way to the loop (see the module doc): nice ``nice``
    (never below the current value), ``SCHED_BATCH``, a slice of ``slice_s``
    [s] (None: the default slice).  Returns what was applied (e.g.
    ``"SCHED_BATCH, nice 5, slice 10 ms"``)."""
    current = os.getpriority(os.PRIO_PROCESS, 0)
    nice = max(int(nice), current)
    if slice_s is not None and all([_setattr(tid, nice, round(slice_s * 1e9))
                                    for tid in _threads()]):
        return f"SCHED_BATCH, nice {nice}, slice {slice_s * 1e3:g} ms"
    # a kernel without custom slices (before 6.12; the policy and nice may
    # be set already, which is harmless to repeat) or no sched_setattr: what
    # the standard library can do
    applied = {"SCHED_BATCH": True, f"nice {nice}": True}
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_BATCH, os.sched_param(0))
        except (AttributeError, OSError):
            applied["SCHED_BATCH"] = False
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)  # Linux: one thread's nice
        except OSError:
            applied[f"nice {nice}"] = False
    done = [what for what, ok in applied.items() if ok] or [f"nice {current}"]
    return ", ".join(done) + " (default slice)"


def main(argv: list[str]) -> int:
    """``sched.py NICE -- COMMAND...``: run COMMAND at nice NICE and
    ``SCHED_BATCH`` with the default slice (the tests' browser: a heavy
    neighbour in a scheduling group of its own, where a longer slice would
    let it run longer each time the loop's group has used its share;
    docs/operator-view.md, "Scheduling")."""
    if len(argv) < 3 or argv[1] != "--":
        print("usage: sched.py NICE -- COMMAND...", file=sys.stderr)
        return 2
    give_way(int(argv[0]), None)
    os.execvp(argv[2], argv[2:])
    return 127  # not reached


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
