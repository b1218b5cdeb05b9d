"""The live reference of a teleoperation session, and the reader of its link.

:class:`TeleopReference` turns link samples into the C¹ reference the loop
samples once per tick (calibration, :class:`~stewart.sensors.tilt.TiltToPose`,
the engage blend, :class:`~stewart.sensors.reference.SensorReference`);
:class:`LinkReader` brings it the samples, read in its own thread or polled
per tick; :class:`SessionClock` holds the loop's time 0 on ``time.monotonic``
(the *anchor*).  The timing model is in docs/teleop.md ("Clock", "Reading the
link"); the threads of a session in docs/architecture.md.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._types import Array
from ..errors import InputError, LinkError
from ..trajectory import ReferenceSample
from .calibration import Calibration
from .link import LinkEvent, LinkStatus, PollResult, Sample, SensorLink
from .reference import PushResult, SensorReference
from .tilt import TiltToPose

__all__ = [
    "Reader",
    "SampleRow",
    "SessionClock",
    "SimulatedSessionClock",
    "TeleopReference",
    "LinkReader",
    "smoothstep",
]

#: How a session reads its link: a reader thread, or a poll once per tick.
Reader = Literal["thread", "poll"]


class SessionClock:
    """The loop's time 0 on ``time.monotonic`` (the *anchor* [s]), fixed by the
    loop's first tick and never moved; None until then."""

    #: True for a clock that the loop's ticks drive (:class:`SimulatedSessionClock`).
    simulated = False

    def __init__(self) -> None:
        self.anchor: float | None = None

    def now(self) -> float:
        """The session's monotonic time [s] (the link stamps samples on it)."""
        return time.monotonic()

    def tick(self, t: float) -> float:
        """The loop's tick at loop time ``t`` [s]: fixes the anchor at the first
        one; returns :meth:`now`."""
        now = self.now()
        if self.anchor is None:
            self.anchor = now - t
        return now

    def session_time(self) -> float:
        """Loop time now [s] (−1 before the loop's first tick)."""
        a = self.anchor
        return -1.0 if a is None else self.now() - a


class SimulatedSessionClock(SessionClock):
    """A session clock that the loop's ticks drive (docs/teleop.md, "Simulated
    clock"): ``time.monotonic`` until the first tick, then the anchor plus the
    last tick's loop time.  The loop then runs unpaced, a stepped source writes
    the frames due at each tick, and nothing in the session can be late: its
    logic (watchdogs, holds, stops, re-arming) runs the same on any machine
    under any load."""

    simulated = True

    def __init__(self) -> None:
        super().__init__()
        self._t: float | None = None

    def now(self) -> float:
        a, t = self.anchor, self._t
        return time.monotonic() if a is None or t is None else a + t

    def tick(self, t: float) -> float:
        if self.anchor is None:
            self.anchor = time.monotonic() - t
        self._t = float(t)
        return self.anchor + self._t


def smoothstep(u: float) -> float:
    """3u² − 2u³ on [0, 1] (C¹), 0 below, 1 above."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * (3.0 - 2.0 * u)


@dataclass(frozen=True, slots=True)
class SampleRow:
    """One sensor sample as it went through the chain (for sensor.csv)."""

    t_s: float            # knot time, loop clock [s]
    t_arrival_s: float    # arrival, loop clock [s]
    t_ingest_s: float     # loop time of the tick that ingested it [s]
    seq: int
    counts: tuple[float, float, float]
    accel_g: tuple[float, float, float]
    roll_rad: float       # unfiltered tilt, eqs. 31-32 (NaN if gated out)
    pitch_rad: float
    knot_roll_rad: float  # the knot stored in the reference (NaN if gated out)
    knot_pitch_rad: float
    action: str           # PushResult.action, or "gated"


class TeleopReference:
    """The live reference of a session: link samples in, a C¹ reference out.

    ``fetch()`` returns the samples that arrived since the last call (a drained
    deque filled by the reader thread, or a non-blocking link poll).  Each
    :meth:`sample` (once per control tick, loop time ``t`` [s]) ingests them —
    calibration, :class:`~stewart.sensors.tilt.TiltToPose`, the engage blend,
    :class:`~stewart.sensors.reference.SensorReference` (validation, rate
    limit, interpolation) — and samples the reference at ``t``.  Its
    ``last_info`` feeds the supervisor's stream watchdog.

    The first call (from the supervisor's ``start``, before the loop's clock
    runs) only returns the initial pose; the second fixes the anchor of its
    :class:`SessionClock` (docs/teleop.md, "Clock").  Samples stamped before
    the anchor are discarded.

    :meth:`request_reengage` (any thread) makes the next tick start a fresh
    :class:`SensorReference` (from ``make_reference``) at rest at a given pose
    and blend from there to the sensor again: after a SAFE_STOP the re-armed
    supervisor then gets a reference continuous with the pose it holds.
    """

    def __init__(self, *, calibration: Calibration, tilt_to_pose: TiltToPose,
                 home_pose: Array, engage_time_s: float, n_ticks: int,
                 fetch: Callable[[], Sequence[Sample]] | None = None,
                 make_reference: Callable[[Array], SensorReference] | None = None,
                 reference: SensorReference | None = None,
                 clock: SessionClock | None = None,
                 pump: Callable[[float], None] | None = None) -> None:
        self.calibration = calibration
        self.tilt_to_pose = tilt_to_pose
        self.home: Array = np.array(home_pose, dtype=np.float64)
        self.engage_time_s = float(engage_time_s)
        self.fetch: Callable[[], Sequence[Sample]] = fetch or (lambda: ())
        #: makes a SensorReference at rest at a pose (a session's validates every knot)
        self.make_reference = make_reference
        if reference is None and make_reference is not None:
            reference = make_reference(self.home)
        self.reference: SensorReference | None = reference
        self.clock = clock if clock is not None else SessionClock()
        #: called with the session's monotonic time before each fetch: a stepped
        #: source (a simulated clock) writes the frames due by then
        self.pump = pump
        self.stop_requested = False
        self._calls = 0
        self._engage_t0: float | None = None
        self.lateness = np.zeros(n_ticks + 2)
        self.ticks = 0
        self.rows: list[SampleRow] = []
        self.samples_in = 0
        self.discarded_before_start = 0
        self.gated = 0
        self.counts = {"accepted": 0, "rate-limited": 0, "clamped": 0, "held": 0}
        self._reengage: Array | None = None
        self.reengagements: list[float] = []
        self.hold_knots_before = 0  # hold knots of the references replaced so far

    def attach(self, reference: SensorReference) -> None:
        """Use ``reference`` from now on (one made elsewhere, e.g. in a test; a
        session gives ``make_reference`` to the constructor instead)."""
        self.reference = reference

    @property
    def anchor(self) -> float | None:
        """Monotonic time [s] of the loop's time 0 (None before its first tick)."""
        return self.clock.anchor

    def request_reengage(self, pose: Array) -> None:
        """From the next tick on: a new reference at rest at ``pose`` [m, rad] (6,),
        blending to the sensor over ``engage_time_s`` (needs ``make_reference``)."""
        if self.make_reference is None:
            raise InputError("request_reengage needs make_reference (a SensorReference "
                             "factory)")
        self._reengage = np.array(pose, dtype=np.float64)

    @property
    def last_info(self) -> Any:
        """The reference's freshness (``ReferenceInfo``), for the watchdog."""
        return None if self.reference is None else self.reference.last_info

    @property
    def hold_knots_current(self) -> int:
        """Hold knots the current reference appended (a sample came too late)."""
        info = self.last_info
        return 0 if info is None else int(info.hold_knots)

    @property
    def hold_knots(self) -> int:
        """Hold knots appended over the session (late samples, and silences)."""
        return self.hold_knots_before + self.hold_knots_current

    def session_time(self) -> float:
        """Loop time now [s] (−1 before the loop's first tick)."""
        return self.clock.session_time()

    def _ingest(self, ref: SensorReference, a: float, samples: Sequence[Sample],
                t: float) -> None:
        """Push ``samples`` into ``ref``; ``a`` is the anchor [s], ``t`` the tick [s]."""
        for s in samples:
            t_knot = float(s.t_s) - a
            if t_knot < -0.01:
                self.discarded_before_start += 1
                continue
            self.samples_in += 1
            accel = self.calibration.accel_from_counts(s.counts)
            desired = self.tilt_to_pose.update(t_knot, accel)
            counts = (float(s.counts[0]), float(s.counts[1]), float(s.counts[2]))
            acc = (float(accel[0]), float(accel[1]), float(accel[2]))
            if desired is None:
                self.gated += 1
                self.rows.append(SampleRow(t_knot, float(s.t_arrival_s) - a, t, int(s.seq),
                                           counts, acc, math.nan, math.nan, math.nan,
                                           math.nan, "gated"))
                continue
            if self._engage_t0 is None:
                self._engage_t0 = t_knot
            w = smoothstep((t_knot - self._engage_t0) / self.engage_time_s)
            pose = self.home + w * (desired.pose - self.home)
            res: PushResult = ref.push(t_knot, pose)
            self.counts[res.action] += 1
            self.rows.append(SampleRow(t_knot, float(s.t_arrival_s) - a, t, int(s.seq),
                                       counts, acc, desired.tilt.roll_rad,
                                       desired.tilt.pitch_rad, float(res.pose[3]),
                                       float(res.pose[4]), res.action))

    def sample(self, t: Any) -> ReferenceSample:
        """The reference at loop time ``t`` [s] (scalar)."""
        ref = self.reference
        if ref is None:
            raise InputError("TeleopReference.sample without a SensorReference; give it "
                             "make_reference (or reference)")
        tt = float(t)
        self._calls += 1
        if self._calls == 1:
            # supervisor.start(): the loop's clock is not running yet
            return ref.sample(tt)
        clock = self.clock
        now = clock.tick(tt)
        a = clock.anchor
        assert a is not None  # tick() fixed it
        if self.stop_requested:
            # Ctrl-C: end the run at a tick boundary (run_closed_loop catches it)
            raise KeyboardInterrupt
        # measured for the report; the supervisor checks it (SafetyLimits.max_lateness)
        if self.ticks < self.lateness.size:
            self.lateness[self.ticks] = now - a - tt
        self.ticks += 1
        pose = self._reengage
        if pose is not None and self.make_reference is not None:
            # swapped here, on the control thread, between two samples
            self._reengage = None
            try:
                new = self.make_reference(pose)
            except InputError:
                new = None  # the pose fails the validator: keep holding, nothing moves
            if new is not None:
                self.hold_knots_before += self.hold_knots_current
                ref = self.reference = new
                self.home = np.asarray(pose, dtype=np.float64)
                self._engage_t0 = None
                self.reengagements.append(tt)
        if self.pump is not None:
            self.pump(now)
        samples = self.fetch()
        if samples:
            self._ingest(ref, a, samples, tt)
        return ref.sample(tt)


class LinkReader:
    """Reads the link: in its own thread (``thread``) or per tick (``poll``).

    ``thread``: the reader thread only does the I/O (:meth:`SensorLink.read_chunk`,
    blocking on the port with one fixed timeout) and queues the raw chunks;
    the control thread decodes them in :meth:`fetch` (:meth:`SensorLink.ingest`,
    ~14 bytes per sample).  The reader then holds the interpreter lock only for
    a read: the control loop releases it in every ``mj_step`` and would
    otherwise wait for a whole decode to get it back — on the slower machines
    of our kind that cost ticks of 2–5 ms (docs/performance.md).  ``poll``
    polls the link without waiting (``poll(timeout_s=0)``) once per tick.
    Link events go to ``on_event`` as they happen; :attr:`status` is the
    link's :class:`LinkStatus`, refreshed every 0.1 s (for a status line).
    """

    def __init__(self, link: SensorLink, mode: Reader,
                 on_event: Callable[[LinkEvent], None], *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.link = link
        self.clock = clock
        self.mode = mode
        self.on_event = on_event
        self._chunks: collections.deque[tuple[float, bytes]] = collections.deque()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.status: LinkStatus = link.status
        self._status_at = 0.0
        self.error: BaseException | None = None
        self.polls = 0

    def _publish(self, res: PollResult) -> list[Sample]:
        self.polls += 1
        for ev in res.events:
            self.on_event(ev)
        now = self.clock()
        if now - self._status_at > 0.1:
            self.status = self.link.status
            self._status_at = now
        return res.samples

    def _run(self) -> None:
        # Block on the port for up to one frame period (2–20 ms), with one fixed
        # timeout (pyserial reconfigures the port on each change): the thread
        # wakes when bytes arrive, not to poll.
        timeout = min(max(self.link.period_s, 0.002), 0.02)
        try:
            while not self._stop.is_set():
                chunk = self.link.read_chunk(timeout)
                if chunk[1]:
                    self._chunks.append(chunk)
        except BaseException as exc:  # noqa: BLE001 - reported; the watchdog sees the silence
            self.error = exc
            self.on_event(LinkEvent(t_s=self.clock(), kind="reader-failed",
                                    message=f"the link reader stopped: {type(exc).__name__}: "
                                            f"{exc}; the stream is silent"))

    def start(self) -> None:
        if self.mode == "thread":
            self._thread = threading.Thread(target=self._run, name="stewart-teleop-link",
                                            daemon=True)
            self._thread.start()

    def fetch(self) -> list[Sample]:
        """Samples since the last call (never blocks on the port)."""
        if self.error is not None and self.mode == "poll":
            return []
        try:
            if self.mode == "poll":
                return self._publish(self.link.poll(0.0))
            chunks = self._chunks
            got: list[tuple[float, bytes]] = []
            while chunks:
                got.append(chunks.popleft())
            return self._publish(self.link.ingest(got))
        except (LinkError, InputError) as exc:
            self.error = exc
            self.on_event(LinkEvent(t_s=self.clock(), kind="reader-failed",
                                    message=f"the link failed: {exc}; the stream is silent"))
            return []

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
