"""Real-time scheduling for a paced control loop (docs/teleop.md, "Real-time
priority").

A control loop paced to the wall clock competes for the CPU with everything
else on the machine — on two cores, a browser rendering the live view in
software takes most of one.  The Linux scheduler's fair share then lets the
loop wait several milliseconds for a core now and then, which is a late
tick; ``SCHED_FIFO`` lets the control thread run the moment it wakes.  A
paced loop asks for it by default (:data:`DEFAULT_RT_PRIORITY`), as robot
control frameworks do (ros2_control's controller manager asks for
``SCHED_FIFO`` and warns when it may not have it): whether it gets it is the
operator's decision, made where the system grants it (root, ``CAP_SYS_NICE``
or an ``RLIMIT_RTPRIO``, e.g. a ``limits.conf`` line); ``None`` turns it off.
It is applied to the calling thread only for the duration of the loop (a
process it starts meanwhile does not inherit it), and restored afterwards;
where the process may not use it, the loop runs at its normal priority and
says so (docs/teleop.md, "Real-time priority").  The
kernel's own throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, by default 95 % of each second)
keeps even a runaway loop from freezing the machine; the loop sleeps between
ticks anyway.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
from collections.abc import Iterator

from .errors import InputError

__all__ = ["DEFAULT_RT_PRIORITY", "RT_PRIORITY_RANGE", "add_rt_priority_argument",
           "check_rt_priority", "real_time_priority"]

_log = logging.getLogger(__name__)

#: The SCHED_FIFO priorities accepted (Linux: 1–99; the kernel's own threads
#: and IRQ handlers run at 50 and above, so stay below).
RT_PRIORITY_RANGE = (1, 49)

#: The SCHED_FIFO priority a paced loop asks for unless told otherwise: above
#: every normal task, below the kernel's threaded interrupts (50).
DEFAULT_RT_PRIORITY = 10

_RESET_ON_FORK = getattr(os, "SCHED_RESET_ON_FORK", 0)


def check_rt_priority(value: object) -> int | None:
    """``value`` as a SCHED_FIFO priority (None: off); InputError if out of range."""
    if value is None:
        return None
    lo, hi = RT_PRIORITY_RANGE
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise InputError(f"rt_priority must be an integer in {lo}..{hi} (SCHED_FIFO; "
                         f"None for the normal scheduler), got {value!r}")
    return value


def _cli_priority(text: str) -> int | None:
    """``--rt-priority``'s value: 0 is off (None), else a SCHED_FIFO priority."""
    try:
        value = int(text)
        return None if value == 0 else check_rt_priority(value)
    except (ValueError, InputError):
        lo, hi = RT_PRIORITY_RANGE
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a SCHED_FIFO priority: give {lo}..{hi}, or 0 for the normal "
            "scheduler") from None


def add_rt_priority_argument(parser: argparse.ArgumentParser) -> None:
    """``--rt-priority N`` of the commands whose loop is paced to the wall clock
    (``stewart teleop``, ``stewart run --web``)."""
    parser.add_argument(
        "--rt-priority", type=_cli_priority, default=DEFAULT_RT_PRIORITY, metavar="N",
        help=f"SCHED_FIFO priority of the control loop while it is paced to the wall clock "
             f"(1-49, default {DEFAULT_RT_PRIORITY}; 0: the normal scheduler): no late ticks "
             "beside a busy browser or other jobs; where the system does not grant it (root, "
             "CAP_SYS_NICE or an RLIMIT_RTPRIO) a warning and the normal scheduler "
             "(docs/teleop.md, 'Real-time priority')")


@contextlib.contextmanager
def real_time_priority(priority: int | None) -> Iterator[str]:
    """Run the block with the calling thread at SCHED_FIFO ``priority``;
    yields what was done (for the run's metadata): ``"off"``, ``"SCHED_FIFO
    <n>"`` or ``"refused: <why>"``."""
    prio = check_rt_priority(priority)
    if prio is None:
        yield "off"
        return
    if not hasattr(os, "sched_setscheduler"):  # pragma: no cover - not Linux
        yield "refused: this system has no SCHED_FIFO"
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        # SCHED_RESET_ON_FORK: a process started from the loop's thread (the
        # live view's, a figure's) starts at the normal policy, not real time
        os.sched_setscheduler(0, os.SCHED_FIFO | _RESET_ON_FORK, os.sched_param(prio))
    except OSError as exc:
        why = f"refused: {exc.strerror or exc} (needs CAP_SYS_NICE or RLIMIT_RTPRIO)"
        _log.warning("the control loop runs at normal priority, so a busy machine can make "
                     "its ticks late: SCHED_FIFO %d %s; grant it (root, CAP_SYS_NICE, or "
                     "an RLIMIT_RTPRIO of at least %d, e.g. 'rtprio' in limits.conf) or "
                     "turn the request off (--rt-priority 0; docs/teleop.md, 'Real-time "
                     "priority')", prio, why, prio)
        yield why
        return
    try:
        yield f"SCHED_FIFO {prio}"
    finally:
        os.sched_setscheduler(0, policy, param)
