"""Live teleoperation: the accelerometer drives the simulated robot in real time.

:func:`run_teleop` is the paper's semi-real set-up (§IV): an ADXL335 on an
Arduino Mega streams its tilt over a serial port and the platform follows it.
The chain, one way (docs/architecture.md):

.. code-block:: text

    sensor source ──bytes──► SensorLink ──samples──► calibration → TiltToPose
    (emulated | hil |        (trust, CRC,            (eqs. 31–32, filter, clip,
     device | URL)            silence, reconnect)     rate limit) → engage ramp
                                                              │ knots (~100 Hz)
                                                              ▼
    plant (MuJoCo, 1 kHz) ◄── controller ◄── Supervisor ◄── SensorReference
     paced to the wall clock   (robust adaptive) (watchdog,   (validated, C¹)
                                                  limits, stop)

* **Sources** (``port``): ``"emulated"`` (the pure-Python firmware model on a
  pty, the default), ``"hil"`` (the real firmware ELF on simavr, paced to the
  wall clock), a device path (``/dev/ttyACM0``) or a pyserial URL.  Serial
  faults (``sensor-dropout``, ``stuck-counter``, ``corrupt-frames``) are
  injected into the byte stream the link reads, so the real link and the real
  watchdog see them.
* **Clock.** The loop runs on simulated time ``t`` [s] from 0, paced to the
  wall clock by :func:`stewart.loop.run_closed_loop` (``realtime=True``).  The
  link stamps samples on ``time.monotonic``; the *anchor* ``A`` is the
  monotonic time of the first loop tick, and a sample stamped ``t_s`` becomes
  a knot at loop time ``t_s − A``.  The anchor is fixed, so knot times never
  shift; a tick's *lateness* ``monotonic() − A − t`` is what the real-time
  figures report (the loop may start a tick up to 0.5 ms early, see
  ``run_closed_loop``).  A loop that falls more than ``max_lateness_s`` behind
  the wall clock cannot keep the stream's knots (16 in history) and is
  stopped: a supervisor FAULT (reason ``deadline-overrun``).
* **Reading the link** happens in a reader thread by default (``reader=
  "thread"``): it owns the port, so blocking reads, a reconnect after an
  unplug or an OS hiccup never stall the control loop; the loop drains a
  deque each tick.  ``reader="poll"`` polls the link without waiting
  (``poll(timeout_s=0)``) once per tick instead; docs/teleop.md compares
  both.
* **Engaging.** The first knots are blended from the home pose to the sensor
  with a smoothstep over ``engage_time_s`` (C¹), so a sensor held at 30° does
  not ask for a step; the :class:`~stewart.sensors.reference.SensorReference`
  then rate-limits, validates (the supervisor's full pose check) and
  interpolates.
* **Safety.** A :class:`stewart.safety.Supervisor` sits between reference and
  controller: a silent or stale stream → HOLD within 3 periods → SAFE_STOP
  after ``hold_timeout`` (0.5 s); following error, forces, gains, non-finite
  values → SAFE_STOP/FAULT.  The controller is guarded (it acts only while
  RUNNING).  Every event is printed as it happens and saved.
* **Output** (``out_dir``): ``figure7.png`` (:mod:`stewart.plots.figure7`),
  ``timeseries.csv``, ``summary.json`` (the loop's summary plus a
  ``"teleop"`` section: real-time factor, tick jitter, sensor statistics,
  supervisor state, tracking), ``events.json`` (the supervisor's log) and
  ``sensor.csv`` (every sample: counts, tilt, the knot it became; for
  simulated sources also the true tilt).

Units: SI in the core ([m], [rad], [s], [N]); the status line shows degrees,
millimetres and newtons, labelled.
"""

from __future__ import annotations

import collections
import contextlib
import csv
import gc
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, Literal, TextIO

import numpy as np

from ._jit import kernel
from ._types import Array
from .control.adaptive import RobustAdaptivePIDParams
from .control.base import Controller, ControllerParams
from .design import PlatformDesign, paper_design
from .errors import InputError, LinkError, SafetyError, SensorError
from .faults import FaultSpec, apply_injections, parse_fault
from .plants.base import Plant
from .safety import Reason, SafetyEvent, SafetyLimits, SafetyState, Supervisor, events_to_json
from .sensors.calibration import Calibration, nominal_calibration
from .sensors.emulator import TiltFunction, cone_tilt, paper_tilt, still_tilt
from .sensors.link import (
    LinkConfig,
    LinkEvent,
    LinkStatus,
    PollResult,
    Sample,
    SensorLink,
    open_serial,
)
from .sensors.reference import PushResult, ReferenceConfig, SensorReference
from .sensors.tilt import PoseMapConfig, TiltConfig, TiltToPose
from .trajectory import ReferenceSample

if TYPE_CHECKING:
    from .loop import SimulationResult, TickSnapshot
    from .sensors.link import SerialPort

__all__ = [
    "MOTIONS",
    "TeleopConfig",
    "TeleopResult",
    "TeleopReference",
    "run_teleop",
    "cone_tilt",
    "OPERATOR_HELP",
]


#: Motions of a simulated sensor (``--motion``): tilt(t [s]) -> (roll, pitch) [rad].
MOTIONS: dict[str, TiltFunction] = {"paper": paper_tilt, "cone": cone_tilt,
                                    "still": still_tilt}

#: What each motion is, for the summary and the docs.
MOTION_FORMULAS = {"paper": "roll = pi/6 sin(2 t), pitch = 0 (the paper's eq. 33)",
                   "cone": "roll = 15 deg sin(2 t), pitch = 15 deg cos(2 t)",
                   "still": "roll = 0, pitch = 0"}

Reader = Literal["thread", "poll"]


# ====================================================================== configuration


@dataclass(frozen=True, kw_only=True)
class TeleopConfig:
    """One teleoperation session (frozen).

    Attributes
    ----------
    port: ``"emulated"``, ``"hil"``, a device path or a pyserial URL.
    seconds: session length [s]; None = until Ctrl-C (at most ``max_seconds``).
    max_seconds: upper bound of an open-ended session [s] (the loop's logs are
        sized for it; pages are only touched as they fill).
    calibration: accelerometer calibration; None = the datasheet values
        (errors of several degrees).
    calibration_source: where the calibration came from (for the summary).
    controller: the controller's parameters (default: the robust adaptive PID,
        docs/derivations_control.md — the bare law's gains drift under sensor noise).
    plant: ``"mujoco"`` or ``"model"``.
    design: the platform.
    rate_hz: control rate [Hz].
    sensor_rate_hz: set the firmware's sample rate [Hz] (1–500); None = keep it.
    motion: what a simulated sensor does (``"paper"``, ``"cone"``, ``"still"``,
        see :data:`MOTION_FORMULAS`); ignored for real hardware.
    tilt: tilt estimation; None = a 0.15 g magnitude gate with a calibration,
        0.5 g without one (uncalibrated offsets reach ≈ 0.5 g).
    roll_limit_rad, pitch_limit_rad: clip of the desired roll/pitch [rad].
    engage_time_s: smoothstep blend from the home pose to the sensor [s].
    latency_margin_s: the reference's allowance for late samples [s]: it is
        drawn ``2 / rate + latency_margin_s`` behind the stream; a sample later
        than the margin makes it append a hold knot (a kink).  10 ms here (the
        sensor chain's default is 5 ms): the reader thread, USB and a shared
        machine deliver samples up to ≈ 5 ms late (docs/teleop.md).
    limits: the supervisor's limits; None = :class:`~stewart.safety.SafetyLimits`
        defaults with ``stream_period`` from the link's rate and a 20 ms
        wall-clock deadline.
    injections: faults to inject (``NAME[:LEG][@START[+DURATION]]`` or
        :class:`~stewart.faults.FaultSpec`), times on the loop's clock [s].
    reader: ``"thread"`` (a reader thread owns the link) or ``"poll"``
        (non-blocking poll once per tick).
    log_every: keep every n-th tick; None = 1 up to 300 s, else 10.
    status_interval_s: period of the status line on a terminal [s] (1 s when
        stderr is not a terminal).
    max_lateness_s: the loop may fall this far behind the wall clock before
        it is stopped [s] (< the 135 ms the reference's knot history covers).
    trust_timeout_s: wait this long for a trusted stream after opening [s].
    """

    port: str = "emulated"
    seconds: float | None = None
    max_seconds: float = 3600.0
    calibration: Calibration | None = None
    calibration_source: str | None = None
    controller: ControllerParams = field(default_factory=RobustAdaptivePIDParams)
    plant: Literal["mujoco", "model"] = "mujoco"
    design: PlatformDesign = field(default_factory=paper_design)
    rate_hz: float = 1000.0
    sensor_rate_hz: int | None = None
    motion: str = "paper"
    tilt: TiltConfig | None = None
    roll_limit_rad: float = math.radians(30.0)
    pitch_limit_rad: float = math.radians(30.0)
    engage_time_s: float = 1.0
    latency_margin_s: float = 0.010
    limits: SafetyLimits | None = None
    injections: tuple[FaultSpec | str, ...] = ()
    reader: Reader = "thread"
    log_every: int | None = None
    status_interval_s: float = 0.25
    max_lateness_s: float = 0.1
    trust_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if not isinstance(self.port, str) or not self.port:
            raise InputError(f"port {self.port!r} must be 'emulated', 'hil', a device path or "
                             "a pyserial URL")
        if self.seconds is not None:
            s = float(self.seconds)
            if not (math.isfinite(s) and s > 0.0):
                raise InputError(f"seconds must be a positive number of seconds, got "
                                 f"{self.seconds}")
            object.__setattr__(self, "seconds", s)
        lm = float(self.latency_margin_s)
        if not (math.isfinite(lm) and 0.0 <= lm <= 0.1):
            raise InputError(f"latency_margin_s {self.latency_margin_s} must be within 0-0.1 s")
        object.__setattr__(self, "latency_margin_s", lm)
        for name, unit in (("max_seconds", "s"), ("rate_hz", "Hz"),
                           ("status_interval_s", "s"), ("max_lateness_s", "s"),
                           ("trust_timeout_s", "s"), ("engage_time_s", "s")):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"{name} must be a positive finite number [{unit}], got {v}")
            object.__setattr__(self, name, v)
        if self.max_lateness_s > 0.13:
            raise InputError(f"max_lateness_s {self.max_lateness_s} s exceeds the 0.13 s the "
                             "sensor reference's knot history covers; lower it")
        if self.motion not in MOTIONS:
            raise InputError(f"motion {self.motion!r} must be one of {', '.join(MOTIONS)}")
        if self.reader not in ("thread", "poll"):
            raise InputError(f"reader {self.reader!r} must be 'thread' or 'poll'")
        if self.plant not in ("mujoco", "model"):
            raise InputError(f"plant must be 'mujoco' or 'model', got {self.plant!r}")
        if not isinstance(self.controller, ControllerParams):
            raise InputError("controller must be a controller parameter object, got "
                             f"{type(self.controller).__name__}")
        if self.sensor_rate_hz is not None and not 1 <= int(self.sensor_rate_hz) <= 500:
            raise InputError(f"sensor_rate_hz {self.sensor_rate_hz} must be within 1-500 Hz")
        for name in ("roll_limit_rad", "pitch_limit_rad"):
            v = float(getattr(self, name))
            if not 0.0 < v <= math.radians(80.0):
                raise InputError(f"{name} {v} rad must be within (0, 80 deg]")
        if self.log_every is not None and (isinstance(self.log_every, bool)
                                           or int(self.log_every) < 1):
            raise InputError(f"log_every must be an integer >= 1, got {self.log_every!r}")
        object.__setattr__(self, "injections",
                           tuple(s if isinstance(s, FaultSpec) else parse_fault(s)
                                 for s in self.injections))

    @property
    def duration_s(self) -> float:
        """Simulated time the loop is prepared for [s]."""
        return self.seconds if self.seconds is not None else self.max_seconds


# ====================================================================== sources


class _Source:
    """An open sensor source: the device to open and, if simulated, its truth."""

    kind: str = "serial"
    device: str = ""
    motion: str | None = None

    def truth_offset(self) -> float | None:
        """Monotonic time [s] at which the simulated sensor's motion time is 0."""
        return None

    def refine(self) -> None:
        """Improve the truth clock estimate (called now and then from a thread)."""

    def close(self) -> None:
        """Stop the emulator / harness."""


class _SerialSource(_Source):
    def __init__(self, port: str) -> None:
        self.kind = "serial"
        self.device = port


class _EmulatedSource(_Source):
    def __init__(self, motion: str) -> None:
        from .sensors.emulator import EMULATED_PART, EmulatorConfig, SensorEmulator

        self.kind = "emulated"
        self.motion = motion
        # a child process, like the HIL's simavr: an emulator thread here would
        # compete with the control loop for the interpreter lock
        self._emu = SensorEmulator(EmulatorConfig(model=EMULATED_PART, tilt=MOTIONS[motion]),
                                   isolation="process")
        self._emu.start()
        self._t0 = self._emu.start_time_monotonic
        self.device = self._emu.port

    def truth_offset(self) -> float | None:
        return self._t0

    def close(self) -> None:
        self._emu.stop()


class _HilSource(_Source):
    def __init__(self, motion: str) -> None:
        from .sensors.device import DeviceProcess
        from .sensors.emulator import EMULATED_PART
        from .sensors.hil import HilConfig

        self.kind = "hil"
        self.motion = motion
        # The harness's feeder (ADC voltages every 10 ms of emulated time) runs
        # in a child process with it: not a thread beside the control loop.
        self._h = DeviceProcess("hil", HilConfig(model=EMULATED_PART, tilt=MOTIONS[motion],
                                                 realtime=True, trace_uart=False))
        self._h.start()
        self.device = self._h.get("pty_path")
        self._offset = math.inf
        self._lock = threading.Lock()
        self.refine()

    def truth_offset(self) -> float | None:
        with self._lock:
            return None if not math.isfinite(self._offset) else self._offset

    def refine(self) -> None:
        # The harness reports the emulated time it reached (an "AT" line, read by
        # its feeder thread); reading it later can only make monotonic − emulated
        # larger than the true offset, so the minimum converges to it.
        try:
            t_emu = float(self._h.get("emulated_time_s"))
        except SensorError:  # stopped (the session is ending): the estimate stands
            return
        now = time.monotonic()
        if t_emu > 0.0:
            with self._lock:
                self._offset = min(self._offset, now - t_emu)

    def close(self) -> None:
        self._h.stop()


def _open_source(port: str, motion: str) -> _Source:
    if port == "emulated":
        return _EmulatedSource(motion)
    if port == "hil":
        return _HilSource(motion)
    return _SerialSource(port)


def _base_opener(config: LinkConfig) -> SerialPort:
    return open_serial(config.port, baudrate=config.baudrate, timeout_s=0.01)


# ====================================================================== the live reference


def _smoothstep(u: float) -> float:
    """3u² − 2u³ on [0, 1] (C¹), 0 below, 1 above."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * (3.0 - 2.0 * u)


@dataclass(frozen=True, slots=True)
class _SampleRow:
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
    runs) only returns the initial pose; the second fixes the anchor (see the
    module doc).  Samples stamped before the anchor are discarded.

    :meth:`request_reengage` (any thread) makes the next tick start a fresh
    :class:`SensorReference` (from ``make_reference``) at rest at a given pose
    and blend from there to the sensor again: after a SAFE_STOP the re-armed
    supervisor then gets a reference continuous with the pose it holds.
    """

    def __init__(self, *, calibration: Calibration, tilt_to_pose: TiltToPose,
                 home_pose: Array, engage_time_s: float, n_ticks: int,
                 fetch: Callable[[], Sequence[Sample]] | None = None) -> None:
        self.calibration = calibration
        self.tilt_to_pose = tilt_to_pose
        self.home: Array = np.array(home_pose, dtype=np.float64)
        self.engage_time_s = float(engage_time_s)
        self.fetch: Callable[[], Sequence[Sample]] = fetch or (lambda: ())
        self.reference: SensorReference | None = None
        self.anchor: float | None = None
        self.stop_requested = False
        self._calls = 0
        self._engage_t0: float | None = None
        self.lateness = np.zeros(n_ticks + 2)
        self.ticks = 0
        self.rows: list[_SampleRow] = []
        self.samples_in = 0
        self.discarded_before_start = 0
        self.gated = 0
        self.counts = {"accepted": 0, "rate-limited": 0, "clamped": 0, "held": 0}
        self.make_reference: Callable[[Array], SensorReference] | None = None
        self._reengage: Array | None = None
        self.reengagements: list[float] = []
        self.hold_knots_before = 0  # hold knots of the references replaced so far

    def attach(self, reference: SensorReference) -> None:
        """Use ``reference`` (made once the supervisor exists: it validates)."""
        self.reference = reference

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
        a = self.anchor
        return -1.0 if a is None else time.monotonic() - a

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
                self.rows.append(_SampleRow(t_knot, float(s.t_arrival_s) - a, t, int(s.seq),
                                            counts, acc, math.nan, math.nan, math.nan,
                                            math.nan, "gated"))
                continue
            if self._engage_t0 is None:
                self._engage_t0 = t_knot
            w = _smoothstep((t_knot - self._engage_t0) / self.engage_time_s)
            pose = self.home + w * (desired.pose - self.home)
            res: PushResult = ref.push(t_knot, pose)
            self.counts[res.action] += 1
            self.rows.append(_SampleRow(t_knot, float(s.t_arrival_s) - a, t, int(s.seq), counts,
                                        acc, desired.tilt.roll_rad, desired.tilt.pitch_rad,
                                        float(res.pose[3]), float(res.pose[4]), res.action))

    def sample(self, t: Any) -> ReferenceSample:
        """The reference at loop time ``t`` [s] (scalar)."""
        ref = self.reference
        if ref is None:
            raise InputError("TeleopReference.sample before attach(); give it the "
                             "SensorReference first")
        tt = float(t)
        self._calls += 1
        if self._calls == 1:
            # supervisor.start(): the loop's clock is not running yet
            return ref.sample(tt)
        now = time.monotonic()
        if self.anchor is None:
            self.anchor = now - tt
        if self.stop_requested:
            # Ctrl-C: end the run at a tick boundary (run_closed_loop catches it)
            raise KeyboardInterrupt
        # measured for the report; the supervisor checks it (SafetyLimits.max_lateness)
        if self.ticks < self.lateness.size:
            self.lateness[self.ticks] = now - self.anchor - tt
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
        samples = self.fetch()
        if samples:
            self._ingest(ref, self.anchor, samples, tt)
        return ref.sample(tt)


# ====================================================================== supervisor tap


@dataclass(frozen=True, slots=True)
class _Snapshot:
    """What the status line shows (published by the control thread)."""

    t_s: float
    state: str
    desired: tuple[float, float]   # roll, pitch [rad]
    actual: tuple[float, float]    # roll, pitch [rad]
    max_error_m: float             # max |l − l_d| since the last snapshot [m]
    max_force_n: float             # max |F sent| since the last snapshot [N]
    lateness_s: float


@kernel
def _max_abs_difference(a: Array, b: Array) -> float:
    """max |a − b| over two (6,) arrays (NaN if any is NaN): a few µs less per
    tick than the numpy expression, which the status line pays twice a tick."""
    m = 0.0
    for i in range(a.shape[0]):
        d = abs(a[i] - b[i])
        if not d <= m:
            m = d
    return m


class _StatusObserver:
    """The status line's loop observer (:class:`stewart.loop.Observer`): keeps the
    largest leg error and force since the last line and publishes a
    :class:`_Snapshot` every ``every`` ticks (a few µs a tick)."""

    def __init__(self, reference: TeleopReference | _WarmUpTicks, *, every: int = 50) -> None:
        self.ref = reference
        self.every = int(every)
        self._k = 0
        self._err = 0.0
        self._force = 0.0
        self._zeros = np.zeros(6)
        #: the last desired pose the controller was given [m, rad] (6,)
        self.pose_out: Array = np.asarray(reference.home, dtype=np.float64)
        self.snapshot: _Snapshot | None = None

    def on_tick(self, snap: TickSnapshot) -> None:
        e = _max_abs_difference(snap.leg_lengths, snap.leg_lengths_desired)
        if e > self._err or not math.isfinite(e):
            self._err = e
        f = _max_abs_difference(snap.forces_commanded, self._zeros)
        if f > self._force or not math.isfinite(f):
            self._force = f
        self.pose_out = snap.pose_desired
        self._k += 1
        if self._k >= self.every:
            n = self.ref.ticks
            late = float(self.ref.lateness[n - 1]) if 0 < n <= self.ref.lateness.size else 0.0
            self.snapshot = _Snapshot(t_s=snap.t_s, state=snap.state,
                                      desired=(float(snap.pose_desired[3]),
                                               float(snap.pose_desired[4])),
                                      actual=(float(snap.pose[3]), float(snap.pose[4])),
                                      max_error_m=self._err, max_force_n=self._force,
                                      lateness_s=late)
            self._k = 0
            self._err = 0.0
            self._force = 0.0


# ====================================================================== link reader


class _LinkReader:
    """Reads the link: in its own thread (``thread``) or per tick (``poll``).

    ``thread``: the reader thread only does the I/O (:meth:`SensorLink.read_chunk`,
    blocking on the port with one fixed timeout) and queues the raw chunks;
    the control thread decodes them in :meth:`fetch` (:meth:`SensorLink.ingest`,
    ~14 bytes per sample).  The reader then holds the interpreter lock only for
    a read: the control loop releases it in every ``mj_step`` and would
    otherwise wait for a whole decode to get it back — on the slower machines
    of our kind that cost ticks of 2–5 ms (docs/performance.md).  ``poll``
    polls the link without waiting (``poll(timeout_s=0)``) once per tick.
    Link events and a periodic :class:`LinkStatus` go to the printer.
    """

    def __init__(self, link: SensorLink, mode: Reader,
                 on_event: Callable[[LinkEvent], None]) -> None:
        self.link = link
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
        now = time.monotonic()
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
            self.on_event(LinkEvent(t_s=time.monotonic(), kind="reader-failed",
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
            self.on_event(LinkEvent(t_s=time.monotonic(), kind="reader-failed",
                                    message=f"the link failed: {exc}; the stream is silent"))
            return []

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None


# ====================================================================== status line


def _deg(x: float) -> str:
    return f"{math.degrees(x):+6.1f}"


class _Printer:
    """Prints events as they happen and the status line (stderr).

    On a terminal the status line is redrawn in place every
    ``interval_s``; otherwise a plain line is printed every second.  Events
    (supervisor and link) are printed on their own lines as they arrive.
    """

    def __init__(self, stream: TextIO, *, interval_s: float, enabled: bool,
                 status: Callable[[], str | None], tick: Callable[[], None]) -> None:
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.interval_s = interval_s if self.tty else 1.0
        self.enabled = enabled
        self._status = status
        self._tick = tick
        self._events: collections.deque[str] = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._drawn = False
        self.lines = 0

    def event(self, text: str) -> None:
        self._events.append(text)
        self._wake.set()

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):
            pass

    def _flush_events(self) -> None:
        while self._events:
            text = self._events.popleft()
            if self.enabled:
                prefix = "\r\x1b[K" if self.tty and self._drawn else ""
                self._write(prefix + text + "\n")
                self._drawn = False
                self.lines += 1

    def _draw(self) -> None:
        line = self._status()
        if line is None or not self.enabled:
            return
        if self.tty:
            self._write("\r\x1b[K" + line)
            self._drawn = True
        else:
            self._write(line + "\n")
        self.lines += 1

    def _run(self) -> None:
        next_draw = time.monotonic() + self.interval_s
        while not self._stop.is_set():
            self._wake.wait(timeout=max(0.0, min(0.05, next_draw - time.monotonic())))
            self._wake.clear()
            self._tick()
            self._flush_events()
            if time.monotonic() >= next_draw:
                self._draw()
                next_draw += self.interval_s
                if next_draw < time.monotonic():
                    next_draw = time.monotonic() + self.interval_s
        self._flush_events()
        if self.tty and self._drawn and self.enabled:
            self._write("\n")

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="stewart-teleop-status",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        else:
            self._flush_events()


def _status_line(snap: _Snapshot | None, link: LinkStatus, rate_hz: float) -> str | None:
    if snap is None:
        return None
    seq = link.sequence
    return (f"t {snap.t_s:7.2f} s | link {link.state.value} {rate_hz:5.1f} Hz lost {seq.lost} "
            f"bad {link.decoder.rejected} | roll {_deg(snap.desired[0])}/{_deg(snap.actual[0])}"
            f" pitch {_deg(snap.desired[1])}/{_deg(snap.actual[1])} deg (desired/actual) | "
            f"max|e| {snap.max_error_m * 1e3:5.2f} mm | max|F| {snap.max_force_n:5.1f} N | "
            f"{snap.state} | late {snap.lateness_s * 1e3:4.1f} ms")


# ====================================================================== operator


OPERATOR_HELP = ("operator commands (type a letter, then Enter): e = e-stop, a = arm (releases "
                 "the e-stop; the platform re-engages from the pose it holds), q = quit")


class _Operator:
    """The operator's commands during a session (stdin lines or a script).

    ``e``: software e-stop (SAFE_STOP, latched).  ``a``: release the e-stop and
    re-arm — allowed only at rest in SAFE_STOP/FAULT (or DISARMED); the
    reference restarts at the held pose and blends to the sensor, so motion
    resumes only through a fresh reference continuous with the held pose.
    ``q``: end the session at the next tick.
    """

    def __init__(self, sup: Supervisor, tele: TeleopReference, tap: _StatusObserver,
                 say: Callable[[str], None]) -> None:
        self.sup = sup
        self.tele = tele
        self.tap = tap
        self.say = say
        self.log: list[tuple[float, str]] = []

    def command(self, text: str) -> None:
        c = text.strip().lower()[:1]
        self.log.append((self.tele.session_time(), c))
        if c == "e":
            self.sup.estop("operator e-stop")
        elif c == "a":
            state = self.sup.state
            if state in (SafetyState.RUNNING, SafetyState.ARMED, SafetyState.HOLD):
                self.say(f"stewart teleop: already {state.value}; nothing to arm")
                return
            if self.sup.moving:
                self.say("stewart teleop: cannot arm while the platform decelerates; wait "
                         "until it is at rest")
                return
            if self.sup.estopped:
                self.sup.release_estop()
            self.tele.request_reengage(np.array(self.tap.pose_out, dtype=np.float64))
            try:
                self.sup.arm()
            except SafetyError as exc:
                self.say(f"stewart teleop: cannot arm: {exc}")
        elif c == "q":
            self.tele.stop_requested = True
        else:
            self.say(OPERATOR_HELP)


def _stdin_commands(op: _Operator) -> None:
    """Feed stdin lines to the operator (a daemon thread; ends with stdin)."""
    try:
        for line in sys.stdin:
            op.command(line)
    except (OSError, ValueError):
        pass


# ====================================================================== result


@dataclass(frozen=True, kw_only=True, eq=False)
class TeleopResult:
    """What a session produced.

    Attributes
    ----------
    result: the loop's :class:`~stewart.loop.SimulationResult` (None if the
        session was refused or interrupted before the loop started).
    final_state: the supervisor's state at the end.
    events: the supervisor's events.
    link_events: what the link reported (opened, trusted, silent, ...).
    report: the ``"teleop"`` section of summary.json (real time, sensor,
        supervisor, tracking).
    paths: files written (name -> path).
    refused: why the supervisor refused to start, or None.
    """

    result: SimulationResult | None
    final_state: SafetyState
    events: list[SafetyEvent]
    link_events: list[LinkEvent]
    report: dict[str, Any]
    paths: dict[str, Path]
    refused: str | None = None

    @property
    def stopped(self) -> bool:
        """True if the supervisor ended in SAFE_STOP or FAULT (or refused)."""
        return self.refused is not None or self.final_state in (SafetyState.SAFE_STOP,
                                                                 SafetyState.FAULT)


def _stats_ms(x: Array) -> dict[str, float | None]:
    if x.size == 0:
        return {"median": None, "p99": None, "max": None, "min": None, "std": None}
    return {"median": float(np.median(x)) * 1e3, "p99": float(np.percentile(x, 99)) * 1e3,
            "max": float(np.max(x)) * 1e3, "min": float(np.min(x)) * 1e3,
            "std": float(np.std(x)) * 1e3}


def _estimate_lag(t: Array, actual: Array, t_ref: Array, ref: Array,
                  max_lag_s: float = 0.2) -> tuple[float, float]:
    """Delay [s] ≥ 0 and RMS residual [rad] of ``actual(t) ≈ ref(t − lag)``
    (grid search at 1 ms, refined by a parabola)."""
    lags = np.arange(0.0, max_lag_s + 1e-9, 1e-3)
    rms = np.array([np.sqrt(np.mean((actual - np.interp(t - lag, t_ref, ref)) ** 2))
                    for lag in lags])
    k = int(np.argmin(rms))
    lag = float(lags[k])
    if 0 < k < len(lags) - 1:
        a, b, c = rms[k - 1], rms[k], rms[k + 1]
        den = a - 2 * b + c
        if den > 0:
            lag += 0.5 * (a - c) / den * 1e-3
    res = float(np.sqrt(np.mean((actual - np.interp(t - lag, t_ref, ref)) ** 2)))
    return lag, res


# ====================================================================== warm-up


class _WarmUpTicks:
    """What the status observer reads of a reference, for the warm-up run."""

    def __init__(self, home: Array) -> None:
        self.home = home
        self.ticks = 0
        self.lateness = np.zeros(1)


class _StillReference:
    """A live stream that holds the home pose (for the warm-up run): a fresh knot
    every 10 ms, so the supervisor starts, the controller runs, then the
    e-stop exercises the stop planner."""

    def __init__(self, pose: Array) -> None:
        self.pose = np.array(pose, dtype=np.float64)
        self.ref = SensorReference(ReferenceConfig(initial_pose=tuple(float(v)
                                                                      for v in self.pose)))
        self._next = 0.0
        self.estop: Callable[[], None] | None = None
        self.estop_at = 0.04

    def sample(self, t: Any) -> ReferenceSample:
        tt = float(t)
        while self._next <= tt:
            self._next += 0.01
            self.ref.push(self._next, self.pose)
        if self.estop is not None and tt >= self.estop_at:
            self.estop()
            self.estop = None
        return self.ref.sample(tt)

    @property
    def last_info(self) -> Any:
        return self.ref.last_info


def _warm_up(design: PlatformDesign, controller_params: ControllerParams, plant: Plant,
             controller: Controller, rate_hz: float) -> Supervisor:
    """Run 70 ms flat out through the same plant and controller, a throwaway
    supervisor and reference: RUNNING (the controller and every per-tick check),
    then an e-stop (the stop planner and the hold controller).  Every numba
    kernel, MuJoCo and the lazily imported modules are then loaded (or
    compiled, after a source change) before the real-time clock starts —
    first calls cost from tens of ms to seconds.  Plant and controller are
    reset by the real run.  Returns the throwaway supervisor (for tests)."""
    from .loop import LoopConfig, run_closed_loop

    still = _StillReference(np.asarray(design.home_pose))
    sup = Supervisor(design, stream=still)
    still.estop = sup.estop
    sup.arm()
    cfg = LoopConfig(design=design, controller=controller_params, duration=0.07,
                     rate_hz=rate_hz)
    # cast: loop.Supervisor declares ``events`` as a settable Sequence, which a
    # list[SafetyEvent] attribute does not satisfy under mypy (invariance)
    status = _StatusObserver(_WarmUpTicks(np.asarray(design.home_pose)))
    run_closed_loop(cfg, progress=False, supervisor=sup, live_reference=still, plant=plant,
                    controller=controller, observers=[status])
    return sup


# ====================================================================== the session


@contextlib.contextmanager
def _sigint_stops(ref: TeleopReference, printer: _Printer) -> Iterator[None]:
    """First Ctrl-C: stop at the next tick boundary; a second one interrupts."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: FrameType | None) -> None:
        if ref.stop_requested or ref.anchor is None:
            raise KeyboardInterrupt
        ref.stop_requested = True
        printer.event("stewart teleop: stopping at the next tick (Ctrl-C again to abort)")

    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _truth(motion: str | None, offset: float | None, anchor: float | None,
           t_loop: Array) -> tuple[Array, Array] | None:
    """True roll, pitch [rad] of a simulated sensor at loop times ``t_loop`` [s]."""
    if motion is None or offset is None or anchor is None:
        return None
    fn = MOTIONS[motion]
    tm = np.asarray(t_loop, dtype=np.float64) + (anchor - offset)
    rp = np.array([fn(float(x)) for x in tm]).reshape(-1, 2)
    return rp[:, 0], rp[:, 1]


def run_teleop(config: TeleopConfig, *, out_dir: str | Path | None = None,
               stream: TextIO | None = None, quiet: bool = False,
               console: bool | None = None,
               operator_script: Sequence[tuple[float, str]] = ()) -> TeleopResult:
    """Run one live session (see the module doc) and save it to ``out_dir``.

    Parameters
    ----------
    config: the session.
    out_dir: where to write figure7.png, timeseries.csv, summary.json,
        events.json and sensor.csv (None: nothing is written).
    stream: where the status line and the events go (default stderr).
    quiet: no status line and no event lines.
    console: read operator commands from stdin (``e`` e-stop, ``a`` arm, ``q``
        quit, see :data:`OPERATOR_HELP`); None = when stdin is a terminal.
    operator_script: operator commands at loop times, ``[(t [s], "e"), ...]``
        (demos and tests; run within ≈ 50 ms of ``t``).

    Returns
    -------
    TeleopResult.  A session ends after ``config.seconds``, on Ctrl-C (at a
    tick boundary), or when the loop diverges.  The supervisor decides what the
    platform does on faults; a SAFE_STOP does not end the session (the platform
    is held until the end).

    Raises
    ------
    LinkError: the source cannot be opened or sends no trusted stream within
        ``trust_timeout_s``.
    DependencyError: pyserial, MuJoCo or (for ``hil``) the AVR toolchain is missing.
    InputError: a fault that does not apply, or a bad setting.
    """
    from .loop import LoopConfig, make_plant, run_closed_loop

    out_stream = stream if stream is not None else sys.stderr
    design = config.design
    duration = config.duration_s
    log_every = config.log_every if config.log_every is not None else \
        (1 if duration <= 300.0 else 10)
    loop_cfg = LoopConfig(design=design, controller=config.controller, plant=config.plant,
                          duration=duration, rate_hz=config.rate_hz, log_every=log_every)
    calibration = config.calibration if config.calibration is not None else nominal_calibration()
    calibrated = config.calibration is not None
    tilt_cfg = config.tilt if config.tilt is not None else \
        TiltConfig(magnitude_tolerance_g=0.15 if calibrated else 0.5)
    mapping = PoseMapConfig(home_pose=tuple(float(v) for v in design.home_pose),
                            roll_limit_rad=config.roll_limit_rad,
                            pitch_limit_rad=config.pitch_limit_rad)

    # Plant and controller first: the warm-up needs them, and a fault that does
    # not apply should fail before any port is opened.
    plant = make_plant(loop_cfg)
    controller = config.controller.build(design, dt=loop_cfg.dt)
    tele = TeleopReference(calibration=calibration,
                           tilt_to_pose=TiltToPose(tilt=tilt_cfg, mapping=mapping),
                           home_pose=np.asarray(design.home_pose),
                           engage_time_s=config.engage_time_s, n_ticks=loop_cfg.ticks)
    injected = apply_injections(config.injections, dt=loop_cfg.dt, plant=plant,
                                controller=controller, reference=tele, opener=_base_opener,
                                clock=tele.session_time)
    _warm_up(design, config.controller, plant, controller, config.rate_hz)

    link_events: list[LinkEvent] = []
    holder: dict[str, Any] = {}

    def status() -> str | None:
        tap = holder.get("tap")
        reader = holder.get("reader")
        if tap is None or reader is None:
            return None
        return _status_line(tap.snapshot, reader.status,
                            holder.get("frame_rate", reader.status.rate_hz))

    src_ref: dict[str, _Source] = {}

    script = sorted((float(t), str(c)) for t, c in operator_script)

    def tick() -> None:
        op = holder.get("operator")
        if op is not None:
            now = tele.session_time()
            while script and now >= script[0][0]:
                op.command(script.pop(0)[1])
        src = src_ref.get("source")
        if src is not None:
            src.refine()
        reader = holder.get("reader")
        if reader is not None:
            n, t = tele.samples_in + tele.gated, time.monotonic()
            n0, t0 = holder.get("rate_mark", (n, t))
            if t - t0 >= 1.0:
                holder["frame_rate"] = (n - n0) / (t - t0)
                holder["rate_mark"] = (n, t)
            elif "rate_mark" not in holder:
                holder["rate_mark"] = (n, t)

    printer = _Printer(out_stream, interval_s=config.status_interval_s, enabled=not quiet,
                       status=status, tick=tick)

    def on_link_event(ev: LinkEvent) -> None:
        link_events.append(ev)
        when = ev.t_s - tele.anchor if tele.anchor is not None else math.nan
        text = f"[link t={when:.4f} s] {ev.kind}: {ev.message}" if math.isfinite(when) \
            else f"[link] {ev.kind}: {ev.message}"
        printer.event(text)

    def on_safety_event(ev: SafetyEvent) -> None:
        printer.event(str(ev))

    for line in injected.describe():
        printer.event(f"stewart teleop: {line}")
    printer.start()
    source = None
    link: SensorLink | None = None
    reader: _LinkReader | None = None
    result: SimulationResult | None = None
    refused: str | None = None
    sup: Supervisor | None = None
    stream_rate = math.nan
    # collections then skip the (large) set-up heap: no millisecond pauses in the loop
    gc.collect()
    gc.freeze()
    wall_session = time.perf_counter()
    try:
        source = _open_source(config.port, config.motion)
        src_ref["source"] = source
        link = SensorLink(LinkConfig(port=source.device), opener=injected.opener)
        link.open()
        link.read_samples(1, timeout_s=config.trust_timeout_s)
        if config.sensor_rate_hz is not None:
            link.set_rate(int(config.sensor_rate_hz))
        else:
            with contextlib.suppress(LinkError):
                link.query(timeout_s=1.0)
        stream_rate = float(link.rate_hz)
        # From here on one reader owns the link; keep reading while the rest is
        # set up (a pause here would look like a silent sensor).  Samples older
        # than the loop's first tick are discarded by TeleopReference.
        reader = _LinkReader(link, config.reader, on_link_event)
        holder["reader"] = reader
        tele.fetch = reader.fetch
        for ev in list(link.events):
            on_link_event(ev)
        link.poll(0.0)  # events so far are in the history just printed
        reader.start()
        base_limits = config.limits if config.limits is not None else SafetyLimits(
            wall_deadline=0.02)
        limits = base_limits.replace(stream_period=1.0 / stream_rate,
                                     loop_period=loop_cfg.dt,
                                     max_lateness=config.max_lateness_s)
        sup = Supervisor(design, limits, on_event=on_safety_event, clock=time.perf_counter)
        input_rate = min(max(stream_rate, 1.0), 500.0)
        validator = sup.validate_pose

        def make_reference(pose: Array) -> SensorReference:
            return SensorReference(ReferenceConfig(input_rate_hz=input_rate,
                                                   latency_margin_s=config.latency_margin_s,
                                                   initial_pose=tuple(float(v) for v in pose)),
                                   validate=validator)

        tele.make_reference = make_reference
        tele.attach(make_reference(np.asarray(design.home_pose)))
        sup.watch_stream(tele)
        tap = _StatusObserver(tele)
        holder["tap"] = tap
        operator = _Operator(sup, tele, tap, printer.event)
        holder["operator"] = operator
        use_console = console if console is not None else \
            (not quiet and bool(getattr(sys.stdin, "isatty", lambda: False)()))
        if use_console:
            printer.event(OPERATOR_HELP)
            threading.Thread(target=_stdin_commands, args=(operator,), daemon=True,
                             name="stewart-teleop-console").start()
        sup.arm()
        holder["cpu0"] = time.process_time()
        try:
            with _sigint_stops(tele, printer):
                result = run_closed_loop(
                    loop_cfg, progress=False, supervisor=sup,
                    live_reference=injected.reference if injected.reference is not None
                    else tele, realtime=True, plant=injected.plant,
                    controller=injected.controller if injected.controller is not None
                    else controller, observers=[tap])
        except SafetyError as exc:
            refused = str(exc)
        except KeyboardInterrupt:
            refused = None
            result = None
    finally:
        gc.unfreeze()
        if reader is not None:
            reader.stop()
        if link is not None:
            link.close()
        if source is not None:
            source.close()
        printer.stop()
    wall_session = time.perf_counter() - wall_session
    cpu_s = time.process_time() - holder["cpu0"] if "cpu0" in holder else math.nan

    if sup is None or link is None or source is None or reader is None:
        raise SensorError("the session ended before the sensor and the supervisor were set up")
    report = _report(config, tele, link, reader, source, sup, result, link_events,
                     calibrated, stream_rate, wall_session, cpu_s,
                     holder["operator"].log if "operator" in holder else [])
    paths: dict[str, Path] = {}
    if out_dir is not None:
        paths = _save(Path(out_dir), config, tele, source, sup, result, report)
    return TeleopResult(result=result, final_state=sup.state, events=list(sup.events),
                        link_events=link_events, report=report, paths=paths, refused=refused)


def _report(config: TeleopConfig, tele: TeleopReference, link: SensorLink, reader: _LinkReader,
            source: _Source, sup: Supervisor, result: SimulationResult | None,
            link_events: list[LinkEvent], calibrated: bool, stream_rate: float,
            wall_session: float, cpu_s: float,
            operator_log: Sequence[tuple[float, str]]) -> dict[str, Any]:
    """The ``"teleop"`` section of summary.json."""
    n = min(tele.ticks, tele.lateness.size)
    late = tele.lateness[:n]
    # the first ticks run while the loop is still catching up with its own start
    steady = late[min(n, 100):]
    rows = tele.rows
    delivery = np.array([r.t_ingest_s - r.t_s for r in rows if math.isfinite(r.t_s)])
    st = link.status
    kinds = collections.Counter(ev.kind for ev in link_events)
    rep: dict[str, Any] = {
        "source": {"port": config.port, "kind": source.kind, "device": source.device,
                   "sensor_rate_hz": stream_rate,
                   "calibration": config.calibration_source if calibrated else "nominal "
                   "(datasheet values)", "reader": config.reader},
        "realtime": {
            "wall_session_s": wall_session,
            "loop_wall_s": None if result is None else result.wall_time_s,
            "simulated_s": None if result is None else result.summary()["simulated_s"],
            "realtime_factor": None if result is None else result.summary()["realtime_factor"],
            "ticks": int(n),
            # CPU of the whole process (loop, reader, printer, an in-process
            # emulator) per tick: the headroom left in the 1 ms period
            "cpu_per_tick_ms": cpu_s / n * 1e3 if n else None,
            # the control thread's own work per tick (the pacing's sleeps
            # excluded), against the control period
            "loop_busy_per_tick_ms": None if result is None or
            result.metadata.get("busy_per_tick_s") is None
            else result.metadata["busy_per_tick_s"] * 1e3,
            "tick_lateness_ms": _stats_ms(late),
            "tick_lateness_after_100_ticks_ms": _stats_ms(steady),
            "max_lateness_limit_ms": config.max_lateness_s * 1e3,
            "knot_delivery_delay_ms": _stats_ms(delivery),
        },
        "sensor": {"samples": len(rows), "gated": tele.gated,
                   "hold_knots": tele.hold_knots,
                   "latency_margin_s": config.latency_margin_s,
                   "discarded_before_start": tele.discarded_before_start,
                   "knots": dict(tele.counts), "frames_lost": st.sequence.lost,
                   "frames_rejected_crc": st.decoder.rejected,
                   "duplicates": st.sequence.duplicates, "silences": st.silences,
                   "reconnects": st.reconnects, "link_events": dict(kinds)},
        "supervisor": sup.summary(),
        "injections": [str(s) for s in config.injections],
        "operator": [{"t_s": t, "command": c} for t, c in operator_log],
        "reengaged_at_s": list(tele.reengagements),
        "anchor_monotonic_s": tele.anchor,
        "engage_time_s": config.engage_time_s,
    }
    truth_offset = source.truth_offset()
    if source.motion is not None:
        rep["truth"] = {"motion": source.motion, "formula": MOTION_FORMULAS[source.motion],
                        "motion_time_minus_loop_time_s":
                            None if tele.anchor is None or truth_offset is None
                            else tele.anchor - truth_offset}
    if result is not None and result.time.size:
        rep["tracking"] = _tracking(config, tele, source, sup, result)
    return rep


def _tracking(config: TeleopConfig, tele: TeleopReference, source: _Source, sup: Supervisor,
              result: SimulationResult) -> dict[str, Any]:
    """Actual vs desired roll/pitch, and (simulated sources) desired vs the true tilt,
    over the RUNNING part after the engage ramp."""
    t = result.time
    run_from = config.engage_time_s + 0.1
    starts = [e.time for e in sup.events if e.reason is Reason.STARTED]
    if starts:
        run_from += float(starts[0])
    stops = [e.time for e in sup.events if e.to_state is not SafetyState.RUNNING
             and e.from_state is SafetyState.RUNNING]
    run_to = float(stops[0]) if stops else float(t[-1])
    sel = (t >= run_from) & (t <= run_to)
    out: dict[str, Any] = {"window_s": [run_from, run_to]}
    if np.count_nonzero(sel) < 10:
        return out
    d = result.pose_desired[sel]
    a = result.pose[sel]
    out["actual_minus_desired_deg"] = {
        "roll_rms": float(np.degrees(np.sqrt(np.mean((a[:, 3] - d[:, 3]) ** 2)))),
        "roll_max": float(np.degrees(np.max(np.abs(a[:, 3] - d[:, 3])))),
        "pitch_rms": float(np.degrees(np.sqrt(np.mean((a[:, 4] - d[:, 4]) ** 2)))),
        "pitch_max": float(np.degrees(np.max(np.abs(a[:, 4] - d[:, 4])))),
    }
    truth = _truth(source.motion, source.truth_offset(), tele.anchor, t)
    if truth is not None:
        ts = t[sel]
        lag_r, res_r = _estimate_lag(ts, d[:, 3], t, truth[0])
        lag_p, res_p = _estimate_lag(ts, d[:, 4], t, truth[1])
        out["desired_vs_truth"] = {"roll_lag_ms": lag_r * 1e3, "roll_residual_deg":
                                   math.degrees(res_r), "pitch_lag_ms": lag_p * 1e3,
                                   "pitch_residual_deg": math.degrees(res_p)}
    return out


def _save(out: Path, config: TeleopConfig, tele: TeleopReference, source: _Source,
          sup: Supervisor, result: SimulationResult | None, report: dict[str, Any]
          ) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    if result is not None:
        from .plots.figure7 import plot_figure7

        paths.update(result.save(out))
        summary_path = paths["summary"]
        doc = json.loads(summary_path.read_text(encoding="utf-8"))
        doc["teleop"] = report
        summary_path.write_text(json.dumps(doc, indent=2, default=str) + "\n",
                                encoding="utf-8")
        title = (f"stewart teleop --port {config.port}: {result.metadata.get('controller')} on "
                 f"{result.metadata.get('plant')}, final state {sup.state.value}")
        plot_figure7(result, out / "figure7.png", title=title)
        paths["figure"] = out / "figure7.png"
    else:
        summary_path = out / "summary.json"
        summary_path.write_text(json.dumps({"teleop": report}, indent=2, default=str) + "\n",
                                encoding="utf-8")
        paths["summary"] = summary_path
    paths["events"] = events_to_json(sup.events, out / "events.json")
    paths["sensor"] = _save_sensor_csv(out / "sensor.csv", tele, source)
    return paths


SENSOR_COLUMNS = ("t_s", "t_arrival_s", "t_ingest_s", "seq", "counts_x", "counts_y",
                  "counts_z", "accel_x_g", "accel_y_g", "accel_z_g", "sensor_roll_rad",
                  "sensor_pitch_rad", "knot_roll_rad", "knot_pitch_rad", "action",
                  "truth_roll_rad", "truth_pitch_rad")


def _save_sensor_csv(path: Path, tele: TeleopReference, source: _Source) -> Path:
    rows = tele.rows
    t = np.array([r.t_s for r in rows])
    truth = _truth(source.motion, source.truth_offset(), tele.anchor, t) if rows else None
    with path.open("w", newline="", encoding="utf-8") as fh:
        fh.write("# stewart teleop sensor log: one row per trusted sample\n"
                 "# t_s: sample time on the loop clock [s] (the knot time); t_arrival_s: when "
                 "its bytes were read; t_ingest_s: the tick that used it\n"
                 "# counts [ADC counts]; accel [g]; sensor_roll/pitch: eqs. 31-32, unfiltered "
                 "[rad]; knot_roll/pitch: what the reference got [rad] (action: accepted, "
                 "rate-limited, clamped, held, gated)\n"
                 "# truth_roll/pitch: the simulated sensor's true tilt [rad] (empty for real "
                 "hardware)\n")
        w = csv.writer(fh)
        w.writerow(SENSOR_COLUMNS)
        for k, r in enumerate(rows):
            tr = ("", "") if truth is None else (f"{truth[0][k]:.7f}", f"{truth[1][k]:.7f}")
            w.writerow([f"{r.t_s:.6f}", f"{r.t_arrival_s:.6f}", f"{r.t_ingest_s:.6f}", r.seq,
                        *(f"{c:.4f}" for c in r.counts), *(f"{a:.5f}" for a in r.accel_g),
                        f"{r.roll_rad:.7f}", f"{r.pitch_rad:.7f}", f"{r.knot_roll_rad:.7f}",
                        f"{r.knot_pitch_rad:.7f}", r.action, *tr])
    return path
