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

Where the parts live:

* :mod:`stewart.sensors.sources` — the sources (``port``): ``"emulated"`` (the
  pure-Python firmware model on a pty, the default), ``"hil"`` (the real
  firmware ELF on simavr, paced to the wall clock), a device path
  (``/dev/ttyACM0``) or a pyserial URL.  Serial faults (``sensor-dropout``,
  ``stuck-counter``, ``corrupt-frames``) are injected into the byte stream the
  link reads, so the real link and the real watchdog see them.
* :mod:`stewart.sensors.live` — the live reference
  (:class:`~stewart.sensors.live.TeleopReference`, also importable from here),
  the session clock and the link reader.
* this module — the session (:class:`TeleopSession`, set up complete by
  :func:`run_teleop`), the operator's commands, the status tap, the warm-up
  and the result (:meth:`TeleopResult.save` writes the files);
  :mod:`stewart.teleop_report` builds the reports.
* :mod:`stewart.commands.teleop` — the console: status line, event lines,
  operator commands from stdin, Ctrl-C; it follows and steers a session only
  through :class:`TeleopHooks`.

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
  RUNNING).  Every event goes to the hooks' ``on_event`` as it happens and
  is saved.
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

import contextlib
import gc
import json
import math
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ._jit import kernel
from ._types import Array
from .control.adaptive import RobustAdaptivePIDParams
from .control.base import Controller, ControllerParams
from .design import PlatformDesign, paper_design
from .errors import InputError, LinkError, SafetyError
from .faults import FaultSpec, Injected, apply_injections, fault_kind, parse_fault
from .plants.base import Plant
from .rt_priority import DEFAULT_RT_PRIORITY
from .safety import SafetyEvent, SafetyLimits, SafetyState, Supervisor, events_to_json
from .sensors.calibration import Calibration, nominal_calibration
from .sensors.emulator import cone_tilt
from .sensors.link import LinkConfig, LinkEvent, LinkStatus, SensorLink
from .sensors.live import (
    LinkReader,
    Reader,
    SampleRow,
    SessionClock,
    SimulatedSessionClock,
    TeleopReference,
)
from .sensors.reference import ReferenceConfig, SensorReference
from .sensors.sources import (
    MOTION_FORMULAS,
    MOTIONS,
    SensorSource,
    SensorTruth,
    open_source,
    serial_opener,
)
from .sensors.tilt import PoseMapConfig, TiltConfig, TiltToPose
from .teleop_report import teleop_report, write_sensor_csv
from .trajectory import ReferenceSample

if TYPE_CHECKING:
    from .loop import LoopConfig, SimulationResult, TickSnapshot
    from .sensors.link import SerialPort

__all__ = [
    "MOTIONS",
    "MOTION_FORMULAS",
    "TeleopConfig",
    "TeleopHooks",
    "TeleopSession",
    "SessionPlan",
    "SessionOutcome",
    "LinkLog",
    "TeleopResult",
    "TeleopReference",
    "StatusObserver",
    "StatusSnapshot",
    "Operator",
    "run_teleop",
    "cone_tilt",
    "OPERATOR_HELP",
]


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
    plant: ``"mujoco"``, ``"model"`` or ``"external"`` (a third-party model,
        ``plant_options={"model": ExternalModel(...)}``, see
        :class:`~stewart.loop.LoopConfig`).
    plant_options: keyword arguments of the plant's constructor.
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
    clock: ``"wall"`` (real time: the loop is paced to the wall clock and the
        supervisor watches its deadline) or ``"simulated"`` (the loop's ticks
        drive the session's clock; the emulator writes the frames due at each
        tick, the link is polled, operator scripts run on the control thread:
        the same session logic, never late, whatever the machine and its load;
        docs/teleop.md, "Simulated clock").  ``"simulated"`` needs
        ``port="emulated"``.
    rt_priority: run the paced loop's thread at this SCHED_FIFO priority
        (1–49; by default 10 where the system allows it, else the normal
        scheduler and a warning; None: the normal scheduler;
        :mod:`stewart.rt_priority`, docs/teleop.md "Real-time priority").
    """

    port: str = "emulated"
    seconds: float | None = None
    max_seconds: float = 3600.0
    calibration: Calibration | None = None
    calibration_source: str | None = None
    controller: ControllerParams = field(default_factory=RobustAdaptivePIDParams)
    plant: Literal["mujoco", "model", "external"] = "mujoco"
    plant_options: Mapping[str, Any] = field(default_factory=dict)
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
    clock: Literal["wall", "simulated"] = "wall"
    rt_priority: int | None = DEFAULT_RT_PRIORITY

    def __post_init__(self) -> None:
        from .rt_priority import check_rt_priority

        check_rt_priority(self.rt_priority)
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
        if self.clock not in ("wall", "simulated"):
            raise InputError(f"clock {self.clock!r} must be 'wall' or 'simulated'")
        if self.clock == "simulated" and self.port != "emulated":
            raise InputError(f"a simulated clock needs the emulated sensor, not port "
                             f"{self.port!r} (a device has its own time); use "
                             "port='emulated' or clock='wall'")
        if self.plant not in ("mujoco", "model", "external"):
            raise InputError(f"plant must be 'mujoco', 'model' or 'external', got "
                             f"{self.plant!r}")
        object.__setattr__(self, "plant_options", dict(self.plant_options))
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


# ====================================================================== hooks


def _discard(text: str) -> None:
    """The default ``on_event``: a session without a front end prints nothing."""


@dataclass(frozen=True, kw_only=True)
class TeleopHooks:
    """How a front end (the CLI's console, a test, a GUI) follows and steers a
    session; the library itself writes to no terminal (docs/architecture.md).

    Attributes
    ----------
    on_event: every line worth showing as it happens — the injected faults,
        link and supervisor events, the operator's replies.  Called from any
        thread (the control thread too): hand off, never block.
    commands: operator commands (``"e"``, ``"a"``, ``"q"``, see
        :data:`OPERATOR_HELP`) put by any thread; served by the session's
        operator thread while it runs.
    running: entered (``with running(session):``) around arming and the
        real-time loop, with the session set up: a front end reads its status
        (:attr:`TeleopSession.status`, :attr:`TeleopSession.link_status`) and
        may stop it (:meth:`TeleopSession.request_stop`, e.g. on Ctrl-C).
    observers: more loop observers (:class:`stewart.loop.Observer`, e.g. the
        live web view's tap, stewart.view.live) besides the status tap.
    """

    on_event: Callable[[str], None] = _discard
    commands: queue.SimpleQueue[str] | None = None
    running: Callable[[TeleopSession], AbstractContextManager[None]] | None = None
    observers: tuple[Any, ...] = ()


# ====================================================================== operator


OPERATOR_HELP = ("operator commands (type a letter, then Enter): e = e-stop, a = arm (releases "
                 "the e-stop; the platform re-engages from the pose it holds), q = quit")


class Operator:
    """The operator's commands during a session (a queue, or a script at loop times).

    ``e``: software e-stop (SAFE_STOP, latched).  ``a``: release the e-stop and
    re-arm — allowed only at rest in SAFE_STOP/FAULT (or DISARMED); the
    reference restarts at the held pose and blends to the sensor, so motion
    resumes only through a fresh reference continuous with the held pose.
    ``q``: end the session at the next tick.  :meth:`start` serves ``commands``
    and ``script`` (``[(t [s], "e"), ...]``, run within ≈ 50 ms of ``t``) in a
    daemon thread; replies go to ``say``.
    """

    def __init__(self, sup: Supervisor, tele: TeleopReference, tap: StatusObserver,
                 say: Callable[[str], None], *, commands: queue.SimpleQueue[str] | None = None,
                 script: Sequence[tuple[float, str]] = (),
                 on_control_thread: bool = False) -> None:
        self.sup = sup
        self.tele = tele
        self.tap = tap
        self.say = say
        self.log: list[tuple[float, str]] = []
        self._commands = commands
        self._script = sorted((float(t), str(c)) for t, c in script)
        #: the script runs in :meth:`on_tick` (a loop observer) at the first tick
        #: at or after each time, instead of in the thread (a simulated clock)
        self.on_control_thread = bool(on_control_thread)
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def command(self, text: str) -> None:
        c = text.strip().lower()[:1]
        self.log.append((self.tele.session_time(), c))
        if c == "e":
            self.estop("console")
        elif c == "a":
            self.arm()
        elif c == "q":
            self.tele.stop_requested = True
        else:
            self.say(OPERATOR_HELP)

    def estop(self, source: str) -> None:
        """The operator's e-stop from ``source`` (``"console"``, a browser page):
        the supervisor's own stop path, named in its event."""
        self.sup.estop(f"operator e-stop ({source})")

    def arm(self, source: str = "console") -> None:
        """Release the e-stop and re-arm at rest (``a``; see the class doc)."""
        del source  # the supervisor's ARMED event says "armed by the operator"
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

    def on_tick(self, snapshot: Any) -> None:
        """The script's commands due by this tick (a simulated clock's session)."""
        script = self._script
        while script and snapshot.t_s >= script[0][0]:
            self.command(script.pop(0)[1])

    def start(self) -> None:
        """Serve the commands and the script (no thread if there are neither)."""
        if self._commands is None and (not self._script or self.on_control_thread):
            return
        self._thread = threading.Thread(target=self._serve, name="stewart-teleop-operator",
                                        daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        script = [] if self.on_control_thread else list(self._script)
        while not self._done.is_set():
            now = self.tele.session_time()
            while script and now >= script[0][0]:
                self.command(script.pop(0)[1])
            if self._commands is None:
                if not script:
                    return
                self._done.wait(0.05)
                continue
            try:
                text = self._commands.get(timeout=0.05 if script else 0.1)
            except queue.Empty:
                continue
            self.command(text)

    def stop(self) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None


# ====================================================================== status tap


@dataclass(frozen=True, slots=True)
class StatusSnapshot:
    """What a status line shows (published by the control thread)."""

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
    tick than the numpy expression, which the status tap pays twice a tick."""
    m = 0.0
    for i in range(a.shape[0]):
        d = abs(a[i] - b[i])
        if not d <= m:
            m = d
    return m


class StatusObserver:
    """The session's loop observer (:class:`stewart.loop.Observer`): keeps the
    largest leg error and force since the last snapshot, the last desired pose
    (where a re-arm re-engages from) and publishes a :class:`StatusSnapshot`
    every ``every`` ticks (a few µs a tick)."""

    def __init__(self, reference: TeleopReference | _WarmUpTicks, *, every: int = 50) -> None:
        self.ref = reference
        self.every = int(every)
        self._k = 0
        self._err = 0.0
        self._force = 0.0
        self._zeros = np.zeros(6)
        #: the last desired pose the controller was given [m, rad] (6,)
        self.pose_out: Array = np.asarray(reference.home, dtype=np.float64)
        self.snapshot: StatusSnapshot | None = None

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
            self.snapshot = StatusSnapshot(t_s=snap.t_s, state=snap.state,
                                           desired=(float(snap.pose_desired[3]),
                                                    float(snap.pose_desired[4])),
                                           actual=(float(snap.pose[3]), float(snap.pose[4])),
                                           max_error_m=self._err, max_force_n=self._force,
                                           lateness_s=late)
            self._k = 0
            self._err = 0.0
            self._force = 0.0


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
    status = StatusObserver(_WarmUpTicks(np.asarray(design.home_pose)))
    run_closed_loop(cfg, progress=False, supervisor=sup, live_reference=still, plant=plant,
                    controller=controller, observers=[status])
    return sup


# ====================================================================== the session


@dataclass(frozen=True, kw_only=True, eq=False)
class SessionPlan:
    """A session before any device is opened: the loop, plant and controller
    (with the faults that wrap them), the sensor chain's settings."""

    config: TeleopConfig
    loop: LoopConfig
    plant: Plant              # to run (faults applied)
    controller: Controller    # to run (faults applied)
    opener: Callable[[LinkConfig], SerialPort]
    reference_faults: tuple[FaultSpec, ...]  # wrap the live reference, once it exists
    calibration: Calibration
    calibrated: bool
    tilt_to_pose: TiltToPose


def _plan(config: TeleopConfig, clock: SessionClock,
          on_event: Callable[[str], None]) -> SessionPlan:
    """Plant, controller and faults first: the warm-up needs them, and a fault
    that does not apply fails before any port is opened.  Then the warm-up."""
    from .loop import LoopConfig, make_plant

    design = config.design
    duration = config.duration_s
    log_every = config.log_every if config.log_every is not None else \
        (1 if duration <= 300.0 else 10)
    loop_cfg = LoopConfig(design=design, controller=config.controller, plant=config.plant,
                          plant_options=config.plant_options, duration=duration,
                          rate_hz=config.rate_hz, log_every=log_every)
    calibrated = config.calibration is not None
    tilt_cfg = config.tilt if config.tilt is not None else \
        TiltConfig(magnitude_tolerance_g=0.15 if calibrated else 0.5)
    mapping = PoseMapConfig(home_pose=tuple(float(v) for v in design.home_pose),
                            roll_limit_rad=config.roll_limit_rad,
                            pitch_limit_rad=config.pitch_limit_rad)
    plant = make_plant(loop_cfg)
    controller = config.controller.build(design, dt=loop_cfg.dt)
    run_plant: Plant = plant
    run_controller: Controller = controller
    opener: Callable[[LinkConfig], SerialPort] = serial_opener
    specs = tuple(s if isinstance(s, FaultSpec) else parse_fault(s) for s in config.injections)
    for k, spec in enumerate(specs):  # the seeds apply_injections gives them
        if fault_kind(spec.name) == "reference":
            continue
        step = apply_injections([spec], dt=loop_cfg.dt, plant=run_plant,
                                controller=run_controller, opener=opener,
                                clock=clock.session_time, seed=k)
        run_plant = step.plant if step.plant is not None else run_plant
        run_controller = step.controller if step.controller is not None else run_controller
        opener = step.opener if step.opener is not None else opener
    for line in Injected(specs=specs, plant=None, controller=None, reference=None,
                         opener=None).describe():
        on_event(f"stewart teleop: {line}")
    _warm_up(design, config.controller, plant, controller, config.rate_hz)
    return SessionPlan(config=config, loop=loop_cfg, plant=run_plant, controller=run_controller,
                 opener=opener,
                 reference_faults=tuple(s for s in specs if fault_kind(s.name) == "reference"),
                 calibration=(config.calibration if config.calibration is not None
                              else nominal_calibration()),
                 calibrated=calibrated, tilt_to_pose=TiltToPose(tilt=tilt_cfg, mapping=mapping))


class LinkLog:
    """Keeps the link's events and passes each on as a line (loop time once known)."""

    def __init__(self, clock: SessionClock, on_event: Callable[[str], None]) -> None:
        self.clock = clock
        self.on_event = on_event
        self.events: list[LinkEvent] = []

    def add(self, ev: LinkEvent) -> None:
        self.events.append(ev)
        a = self.clock.anchor
        when = ev.t_s - a if a is not None else math.nan
        text = f"[link t={when:.4f} s] {ev.kind}: {ev.message}" if math.isfinite(when) \
            else f"[link] {ev.kind}: {ev.message}"
        self.on_event(text)


@dataclass(frozen=True)
class _ReferenceFactory:
    """A :class:`SensorReference` at rest at a pose, every knot validated by the
    supervisor (the live reference's first and every re-engaged one)."""

    input_rate_hz: float
    latency_margin_s: float
    validate: Callable[[Array], Any]

    def __call__(self, pose: Array) -> SensorReference:
        return SensorReference(ReferenceConfig(input_rate_hz=self.input_rate_hz,
                                               latency_margin_s=self.latency_margin_s,
                                               initial_pose=tuple(float(v) for v in pose)),
                               validate=self.validate)


@dataclass(frozen=True, slots=True)
class SessionOutcome:
    """How :meth:`TeleopSession.run` ended."""

    result: SimulationResult | None
    refused: str | None
    cpu_start_s: float  # process CPU time when the loop started [s]


class TeleopSession:
    """One live session, set up: the source started, the link trusted and read by
    its reader, the supervisor, the live reference it validates, the status tap
    and the operator — everything given to the constructor, nothing wired
    afterwards (:func:`run_teleop` builds them in dependency order).

    :meth:`run` once, then :meth:`close` (or use it as a context manager) and
    :meth:`result`.  A front end reads :attr:`status`, :attr:`link_status`
    and :attr:`samples_received` from any thread.
    """

    def __init__(self, plan: SessionPlan, *, hooks: TeleopHooks, source: SensorSource,
                 link: SensorLink, reader: LinkReader, link_log: LinkLog,
                 stream_rate_hz: float, supervisor: Supervisor, reference: TeleopReference,
                 live_reference: Any, status: StatusObserver, operator: Operator) -> None:
        self.plan = plan
        self.config = plan.config
        self.hooks = hooks
        self.source = source
        self.link = link
        self.reader = reader
        self.link_log = link_log
        self.stream_rate_hz = float(stream_rate_hz)
        self.supervisor = supervisor
        self.reference = reference
        self.live_reference = live_reference  # the reference, or the faults wrapping it
        self.tap = status
        self.operator = operator
        #: a simulated clock's operator script runs on the control thread
        self.extra_observers: tuple[Any, ...] = (operator,) if operator.on_control_thread \
            else ()

    # ---- what a front end reads (any thread)

    @property
    def status(self) -> StatusSnapshot | None:
        """The last snapshot of the control loop (None before the first)."""
        return self.tap.snapshot

    @property
    def link_status(self) -> LinkStatus:
        """The link's counters and state (refreshed every 0.1 s)."""
        return self.reader.status

    @property
    def samples_received(self) -> int:
        """Trusted samples the live reference took in so far (gated ones too)."""
        return self.reference.samples_in + self.reference.gated

    @property
    def started(self) -> bool:
        """True once the loop's clock runs (its first tick fixed the anchor)."""
        return self.reference.anchor is not None

    @property
    def stop_requested(self) -> bool:
        return self.reference.stop_requested

    def request_stop(self) -> None:
        """End the loop at the next tick boundary (any thread)."""
        self.reference.stop_requested = True

    # ---- running

    def run(self) -> SessionOutcome:
        """Arm the supervisor and run the real-time loop until ``seconds``, a stop
        request (``q``, Ctrl-C) or divergence."""
        from .loop import run_closed_loop

        running = self.hooks.running
        self.operator.start()
        result: SimulationResult | None = None
        refused: str | None = None
        with running(self) if running is not None else contextlib.nullcontext():
            self.supervisor.arm()
            cpu0 = time.process_time()
            try:
                result = run_closed_loop(
                    self.plan.loop, progress=False, supervisor=self.supervisor,
                    live_reference=self.live_reference,
                    realtime=self.config.clock == "wall", plant=self.plan.plant,
                    controller=self.plan.controller, rt_priority=self.config.rt_priority,
                    observers=[self.tap, *self.extra_observers, *self.hooks.observers])
            except SafetyError as exc:
                refused = str(exc)
            except KeyboardInterrupt:
                result = None
        return SessionOutcome(result=result, refused=refused, cpu_start_s=cpu0)

    def close(self) -> None:
        """Stop the reader, close the link, stop the source and the operator."""
        self.reader.stop()
        self.link.close()
        self.source.close()
        self.operator.stop()

    def __enter__(self) -> TeleopSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def result(self, outcome: SessionOutcome, *, wall_session_s: float) -> TeleopResult:
        """What the session produced (after :meth:`close`)."""
        cpu_s = time.process_time() - outcome.cpu_start_s
        sup = self.supervisor
        report = teleop_report(self, outcome.result, wall_session_s=wall_session_s,
                               cpu_s=cpu_s)
        return TeleopResult(result=outcome.result, final_state=sup.state,
                            events=list(sup.events), link_events=list(self.link_log.events),
                            report=report, paths={}, refused=outcome.refused,
                            port=self.config.port, sensor_rows=tuple(self.reference.rows),
                            truth=self.source.truth(self.reference.anchor))


def _trusted_stream(link: SensorLink, config: TeleopConfig) -> float:
    """Open the link, wait for a trusted sample, set or query the rate [Hz]."""
    link.open()
    link.read_samples(1, timeout_s=config.trust_timeout_s)
    if config.sensor_rate_hz is not None:
        link.set_rate(int(config.sensor_rate_hz))
    else:
        with contextlib.suppress(LinkError):
            link.query(timeout_s=1.0)
    return float(link.rate_hz)


def _open_session(plan: SessionPlan, clock: SessionClock, hooks: TeleopHooks,
                  operator_script: Sequence[tuple[float, str]]) -> TeleopSession:
    """Open the devices and build the session in dependency order (what was
    opened is closed again if a step fails)."""
    config = plan.config
    design = config.design
    with contextlib.ExitStack() as undo:
        simulated = clock.simulated
        source = open_source(config.port, config.motion, stepped=simulated)
        undo.callback(source.close)
        link = SensorLink(LinkConfig(port=source.device), opener=plan.opener, clock=clock.now)
        undo.callback(link.close)
        stream_rate = _trusted_stream(link, config)
        # From here on one reader owns the link; keep reading while the rest is
        # set up (a pause here would look like a silent sensor).  Samples older
        # than the loop's first tick are discarded by TeleopReference.
        link_log = LinkLog(clock, hooks.on_event)
        # a simulated clock polls on the control thread (deterministic)
        reader = LinkReader(link, "poll" if simulated else config.reader, link_log.add,
                            clock=clock.now)
        for ev in list(link.events):
            link_log.add(ev)
        link.poll(0.0)  # events so far are in the history just passed on
        reader.start()
        undo.callback(reader.stop)
        base_limits = config.limits if config.limits is not None else SafetyLimits(
            wall_deadline=0.02)
        limits = base_limits.replace(stream_period=1.0 / stream_rate,
                                     loop_period=plan.loop.dt,
                                     max_lateness=config.max_lateness_s)
        sup = Supervisor(design, limits, on_event=lambda ev: hooks.on_event(str(ev)),
                         clock=clock.now if simulated else time.perf_counter)
        tele = TeleopReference(
            calibration=plan.calibration, tilt_to_pose=plan.tilt_to_pose,
            home_pose=np.asarray(design.home_pose), engage_time_s=config.engage_time_s,
            n_ticks=plan.loop.ticks, fetch=reader.fetch, clock=clock,
            pump=source.advance if simulated else None,
            make_reference=_ReferenceFactory(min(max(stream_rate, 1.0), 500.0),
                                             config.latency_margin_s, sup.validate_pose))
        live = apply_injections(plan.reference_faults, dt=plan.loop.dt,
                                reference=tele).reference
        sup.watch_stream(tele)
        tap = StatusObserver(tele)
        operator = Operator(sup, tele, tap, hooks.on_event, commands=hooks.commands,
                            script=operator_script, on_control_thread=simulated)
        session = TeleopSession(plan, hooks=hooks, source=source, link=link, reader=reader,
                                link_log=link_log, stream_rate_hz=stream_rate,
                                supervisor=sup, reference=tele, live_reference=live,
                                status=tap, operator=operator)
        undo.pop_all()
    return session


def run_teleop(config: TeleopConfig, *, out_dir: str | Path | None = None,
               operator_script: Sequence[tuple[float, str]] = (),
               hooks: TeleopHooks | None = None) -> TeleopResult:
    """Run one live session (see the module doc) and save it to ``out_dir``.

    Parameters
    ----------
    config: the session.
    out_dir: where to write figure7.png, timeseries.csv, summary.json,
        events.json and sensor.csv (None: nothing is written).
    operator_script: operator commands at loop times, ``[(t [s], "e"), ...]``
        (demos and tests; run within ≈ 50 ms of ``t``).
    hooks: how a front end follows and steers the session
        (:class:`TeleopHooks`); None = none: the library writes to no
        terminal, the events are in the result.  ``stewart teleop``'s console
        (status line, event lines, operator commands from stdin, Ctrl-C) is
        :class:`stewart.commands.teleop.TeleopConsole`, whose ``hooks()`` go here.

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
    if hooks is None:
        hooks = TeleopHooks()
    clock = SimulatedSessionClock() if config.clock == "simulated" else SessionClock()
    plan = _plan(config, clock, hooks.on_event)
    # collections then skip the (large) set-up heap: no millisecond pauses in the loop
    gc.collect()
    gc.freeze()
    wall_session = time.perf_counter()
    try:
        with _open_session(plan, clock, hooks, operator_script) as session:
            outcome = session.run()
    finally:
        gc.unfreeze()
    res = session.result(outcome, wall_session_s=time.perf_counter() - wall_session)
    if out_dir is not None:
        res = replace(res, paths=res.save(out_dir))
    return res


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
    port: the session's ``port`` (for the figure's title).
    sensor_rows: every trusted sample as it went through the chain (sensor.csv).
    truth: a simulated sensor's true tilt, or None.
    """

    result: SimulationResult | None
    final_state: SafetyState
    events: list[SafetyEvent]
    link_events: list[LinkEvent]
    report: dict[str, Any]
    paths: dict[str, Path]
    refused: str | None = None
    port: str = ""
    sensor_rows: tuple[SampleRow, ...] = ()
    truth: SensorTruth | None = None

    @property
    def stopped(self) -> bool:
        """True if the supervisor ended in SAFE_STOP or FAULT (or refused)."""
        return self.refused is not None or self.final_state in (SafetyState.SAFE_STOP,
                                                                 SafetyState.FAULT)

    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write figure7.png, timeseries.csv and summary.json (with the
        ``"teleop"`` section; without a loop result only summary.json),
        events.json and sensor.csv to ``out_dir``; returns name -> path."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths: dict[str, Path] = {}
        result = self.result
        if result is not None:
            from .plots.figure7 import plot_figure7

            paths.update(result.save(out))
            summary_path = paths["summary"]
            doc = json.loads(summary_path.read_text(encoding="utf-8"))
            doc["teleop"] = self.report
            summary_path.write_text(json.dumps(doc, indent=2, default=str) + "\n",
                                    encoding="utf-8")
            title = (f"stewart teleop --port {self.port}: {result.metadata.get('controller')} "
                     f"on {result.metadata.get('plant')}, final state "
                     f"{self.final_state.value}")
            plot_figure7(result, out / "figure7.png", title=title)
            paths["figure"] = out / "figure7.png"
        else:
            summary_path = out / "summary.json"
            summary_path.write_text(json.dumps({"teleop": self.report}, indent=2,
                                               default=str) + "\n", encoding="utf-8")
            paths["summary"] = summary_path
        paths["events"] = events_to_json(self.events, out / "events.json")
        paths["sensor"] = write_sensor_csv(out / "sensor.csv", self.sensor_rows, self.truth)
        return paths
