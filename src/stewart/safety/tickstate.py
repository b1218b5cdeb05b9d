"""The supervisor's per-tick memory in one preallocated array (docs/performance.md,
"Supervisor per tick (helper round 3)").

Everything a monitor must remember from one tick to the next (its
persistence timer, the deadline's counters, the last fully checked pose) and
the parameters its compiled check reads live in named slots of one float64
array, :class:`TickState`.  The monitors' Python side reads and writes the
same slots (through views), and the fused RUNNING passes
(:mod:`stewart.safety.fused`) update them in compiled code, so the general
path and the fast path share one state and one implementation of each rule:
:func:`timer_step` (the persistence timer every timed monitor uses) and
:func:`deadline_step` (the tick timing, in one place).

A NaN slot means "none" (a timer whose condition does not hold, no previous
wall-clock tick, a limit that is off).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import inline_kernel
from .._types import Array

__all__ = [
    "TickState",
    "timer_step",
    "deadline_step",
    "DEADLINE_BACKWARDS",
    "DEADLINE_INTERVAL",
    "DEADLINE_LATENESS",
    "DEADLINE_WALL",
]

# ------------------------------------------------------------------ the layout
# arrays the kernels read as views
BASE = 0          #: design.base_joints (6, 3) [m]
PLAT = 18         #: design.platform_joints (6, 3) [m]
PAR = 36          #: the screen's parameter vector (monitors.SCREEN_SIZE = 9 slots)
SOUT = 45         #: the screen's output (ReferenceScreen.info, 5 slots)
MOUT = 50         #: monitor_kernel's output (6 slots)
FOUT = 56         #: force_kernel's / state_kernel's output (3 slots)
NAN6 = 59         #: six NaN: "no validated row for this tick"
SENT = 65         #: the forces sent last by the fast path [N] (6 slots)
# the state a failed fused pass restores (contiguous: MUT .. MUT_END)
MUT = 71
CHECKED = 71      #: the last pose that passed the full check_pose (6 slots)
T_FOLLOW = 77     #: persistence timers: onset [s] of each timed condition, NaN = not holding
T_RATE = 78
T_SATURATION = 79
T_TRACKING = 80
OVERRUNS = 81     #: consecutive loop-time deadline overruns
WALL_OVERRUNS = 82  #: consecutive wall-clock deadline overruns
WALL_PREV = 83    #: wall time of the previous tick [s] (NaN: none yet)
ANCHOR = 84       #: wall time of loop time 0 [s] (NaN: not yet anchored)
LATE_REPORTED = 85  #: 1 once the lateness fault was reported
MUT_END = 86
#: what one tick's fused passes change that a later tick reads: the screen's
#: step count (in PAR), SENT and MUT .. MUT_END (between them only outputs and
#: constants).  The compiled ticks save this range before a supervised tick
#: and put it back when they hand the tick to the Python hooks
#: (stewart.loop_ticks); the other slots are constants, or scratch and
#: outputs that a pass writes before it reads them.
TICK, TICK_END = PAR, MUT_END
SAVE = 86         #: scratch: the mutable slots saved by a fused pass (15 slots)
# parameters (written when the limits are installed)
TAU = 101             #: following lookahead [s]
FOLLOW_LIMIT = 102    #: [m]
FOLLOW_TIME = 103     #: [s]
RATE_LIMIT = 104      #: [m/s], NaN: off
RATE_TIME = 105       #: [s]
PERIOD = 106          #: loop period [s]
DEADLINE_PERIODS = 107
MAX_OVERRUNS = 108
WALL_DEADLINE = 109   #: [s], NaN: off
MAX_LATENESS = 110    #: [s], NaN: off
FORCE_LIMIT = 111     #: [N]
TRACK_TOL = 112       #: [N]
TRACK_FRAC = 113
SATURATION_TIME = 114  #: [s]
TRACKING_TIME = 115    #: [s]
GAIN_BOUND = 116       #: gain-row norm bound, inf: unchecked
DOUT = 117             #: deadline_step's values (interval, lateness, wall interval) [s]
TRUSTED = 120          #: scratch: the validated row of this tick (NaN: none)
WORK = 126             #: scratch of screen_kernel (monitors.SCREEN_WORK = 69 slots)
SIZE = 195

#: Flags of :func:`deadline_step`.
DEADLINE_BACKWARDS = 1  #: the loop time went back (FAULT)
DEADLINE_INTERVAL = 2   #: the tick came too late too often (SAFE_STOP)
DEADLINE_LATENESS = 4   #: the loop is too far behind the wall clock (FAULT)
DEADLINE_WALL = 8       #: ticks took longer than the wall-clock deadline (SAFE_STOP)


class TickState:
    """One float64 array with the supervisor's per-tick memory and parameters
    (slots above); the parts hold views of it."""

    __slots__ = ("v",)

    def __init__(self) -> None:
        self.v = np.zeros(SIZE)
        self.v[NAN6:NAN6 + 6] = math.nan
        self.v[CHECKED:CHECKED + 6] = math.nan
        self.v[T_FOLLOW:T_TRACKING + 1] = math.nan
        self.v[WALL_PREV] = self.v[ANCHOR] = math.nan

    def view(self, start: int, size: int, shape: tuple[int, ...] | None = None) -> Array:
        """Slots ``start .. start + size`` as a writable view (reshaped to ``shape``)."""
        out = self.v[start:start + size]
        return out.reshape(shape) if shape is not None else out

    def get(self, slot: int) -> float | None:
        """The slot's value, None if it is NaN."""
        x = float(self.v[slot])
        return None if math.isnan(x) else x

    def put(self, slot: int, value: float | None) -> None:
        """Write ``value`` (None: NaN) into the slot."""
        self.v[slot] = math.nan if value is None else value


@inline_kernel
def timer_step(st: Array, slot: int, t: float, holds: bool, duration: float,
               active: bool) -> bool:
    """The one persistence timer (``st[slot]``: its onset [s], NaN = not holding).

    The condition's value at tick ``t`` [s]: cleared when it does not hold;
    timed only while ``active`` (the onset is the first active tick it
    holds); True once it has held ``duration`` [s] (1e-12 s tolerance)."""
    if not holds:
        st[slot] = math.nan
        return False
    if not active:
        return False
    if math.isnan(st[slot]):
        st[slot] = t
    return t - st[slot] >= duration - 1e-12


@inline_kernel
def deadline_step(st: Array, t: float, prev: float, running: bool, now: float) -> int:
    """The tick timing at loop time ``t`` [s] after ``prev`` (NaN: first tick),
    ``now`` the wall clock [s] (NaN: no clock); updates the counters and returns
    the ``DEADLINE_*`` flags of what trips (values in ``st[DOUT:DOUT+3]``).

    Loop time (while ``running``): a tick more than ``deadline_periods``
    periods after the previous one is an overrun; ``max_overruns`` in a row,
    or one beyond 3 periods, trips.  Wall clock: the first tick anchors loop
    time 0; more than ``max_lateness`` behind trips once; ``max_overruns``
    ticks in a row longer than ``wall_deadline`` trip."""
    flags = 0
    period = st[PERIOD]
    if running and not math.isnan(prev):
        gap = t - prev
        st[DOUT] = gap
        if gap < 0.0:
            flags |= DEADLINE_BACKWARDS
        elif gap > st[DEADLINE_PERIODS] * period + 1e-12:
            st[OVERRUNS] += 1.0
            if st[OVERRUNS] >= st[MAX_OVERRUNS] or gap > 3.0 * period:
                flags |= DEADLINE_INTERVAL
        else:
            st[OVERRUNS] = 0.0
    if math.isnan(now):
        return flags
    limit = st[MAX_LATENESS]
    if not math.isnan(limit):
        if math.isnan(st[ANCHOR]):
            st[ANCHOR] = now - t
        else:
            late = now - st[ANCHOR] - t
            if late > limit and st[LATE_REPORTED] == 0.0:
                st[LATE_REPORTED] = 1.0
                st[DOUT + 1] = late
                flags |= DEADLINE_LATENESS
    deadline = st[WALL_DEADLINE]
    if not math.isnan(deadline):
        wall = st[WALL_PREV]
        if not math.isnan(wall) and now - wall > deadline:
            st[WALL_OVERRUNS] += 1.0
            st[DOUT + 2] = now - wall
            if st[WALL_OVERRUNS] >= st[MAX_OVERRUNS]:
                flags |= DEADLINE_WALL
        elif not math.isnan(wall):
            st[WALL_OVERRUNS] = 0.0
        st[WALL_PREV] = now
    return flags
