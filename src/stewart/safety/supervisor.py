"""The safety supervisor: the parts of :mod:`stewart.safety` composed behind
the hook protocol of :func:`stewart.loop.run_closed_loop` (docs/safety.md,
docs/architecture.md).

:class:`Supervisor` owns the lock, the operator actions and ``start``; the
state machine (:mod:`.states`) records into the event log (:mod:`.events`);
the per-tick hooks (:mod:`.ticks`) run the monitors (:mod:`.monitors`) and
fall back on the stop planner (:mod:`.stop`); ``start`` checks the whole
trajectory with the batch validator (:mod:`.validator`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..control.base import Controller, LegReference
from ..design import PlatformDesign
from ..errors import InputError, PlantDivergenceError, SafetyError
from ..kernels import all_finite
from ..trajectory import ReferenceSample
from ..workspace import WorkspaceLimits, check_pose
from .compiled import ActionGate, RunningPort, running_port
from .events import EventLog, SafetyEvent, print_fault
from .limits import SafetyLimits
from .monitors import (
    ControllerStateMonitor,
    DeadlineMonitor,
    DeadlineParams,
    ReferenceScreen,
    StreamWatch,
    TickCheck,
)
from .operator import OperatorActions
from .run import RunState
from .states import STOPPED, Reason, SafetyState, StateMachine, Trigger
from .stop import HoldController, StopPlanner
from .ticks import ForcePath, ReferencePath
from .tickstate import TickState
from .validator import BatchValidator

if TYPE_CHECKING:
    from ..plants.base import Measurement

__all__ = ["Supervisor", "SupervisorParts", "armed_supervisor"]

_RUNNING = SafetyState.RUNNING
_isfinite = math.isfinite


def exception_reason(exc: BaseException) -> Reason:
    """The event reason of an exception that ended a run: a plant divergence
    is PLANT_ERROR, anything else INTERNAL_ERROR (docs/safety.md)."""
    return Reason.PLANT_ERROR if isinstance(exc, PlantDivergenceError) \
        else Reason.INTERNAL_ERROR


class SupervisorParts:
    """The supervisor's parts, built for one design and reconfigured together
    when the limits change (their run state and timers stay)."""

    def __init__(self, design: PlatformDesign, clock: Callable[[], float] | None) -> None:
        self.design = design
        self.log = EventLog()
        self.run = run = RunState()
        self.machine = StateMachine(self.log, run.now, self._begin_stop)
        # the per-tick memory of every monitor, in one array (docs/performance.md)
        self.store = TickState()
        self.gains = ControllerStateMonitor(None, self.store)
        self.stream = StreamWatch(math.inf)
        self.clock = clock
        self.built = False

    def _begin_stop(self) -> None:
        self.planner.begin_stop()

    def change_limits(self, limits: SafetyLimits, old: SafetyLimits,
                      moving: bool) -> SafetyLimits:
        """Install ``limits`` instead of ``old`` while not moving, and only if
        a held pose still passes them (:class:`SafetyError` otherwise)."""
        state = self.machine.state
        if moving:
            raise SafetyError(
                f"limits can only change while the platform is not moving (state "
                f"{state.value}); stop (estop or wait for SAFE_STOP) first")
        installed = self.install(limits)
        plan = self.planner.plan
        if plan is not None:
            chk = check_pose(self.design, plan.final_pose, self.screen.workspace)
            if not chk.all_valid:
                self.install(old)
                raise SafetyError("the held pose would violate the new limits: "
                                  + chk.reason() + "; the limits were not changed")
        self.machine.record(Reason.LIMITS_CHANGED, state, "limits changed",
                            {"limits": limits.to_json_dict(self.design)}, force=True)
        return installed

    def finite_time(self, t: float) -> float:
        """``t`` [s], or (a FAULT, and) the last good time if it is not finite."""
        tf = float(t)
        if math.isfinite(tf):
            return tf
        if self.machine.state is not SafetyState.FAULT:
            self.machine.fire(Trigger.FAULT, Reason.NON_FINITE, f"the loop time {tf} is not "
                              "finite; the control loop is broken")
        return self.run.t if self.run.t is not None else 0.0

    def install(self, limits: SafetyLimits) -> SafetyLimits:
        """Check ``limits`` (within the design's) and give every part its own."""
        if not isinstance(limits, SafetyLimits):
            raise InputError(f"limits must be SafetyLimits, got {type(limits).__name__}")
        design = self.design
        limits.check_within(design)
        ws = limits.workspace if limits.workspace is not None \
            else WorkspaceLimits.from_design(design)
        self.gains.limit = limits.max_gain_norm
        self.stream.window = limits.stale_periods * limits.stream_period
        deadline = DeadlineParams(loop_period=limits.loop_period,
                                  deadline_periods=limits.deadline_periods,
                                  max_overruns=limits.max_overruns,
                                  wall_deadline=limits.wall_deadline,
                                  max_lateness=limits.max_lateness)
        if not self.built:
            self.built = True
            store = self.store
            self.screen = ReferenceScreen(design, limits, ws, store)
            self.planner = StopPlanner(design, self.run, self.machine, limits, ws)
            self.deadline = DeadlineMonitor(deadline, self.clock, store)
            self.validator = BatchValidator(design, self.screen)
            self.refs = ReferencePath(self.run, self.machine, self.planner, self.screen,
                                      self.deadline, self.stream, self.log, limits, store)
            self.forces = ForcePath(self.run, self.machine, self.planner, self.gains, limits,
                                    limits.force(design), store)
            return limits
        self.screen.configure(limits, ws)
        # the batch proved the screen under the old limits only (docs/safety.md)
        self.run.batch_lengths = None
        self.planner.configure(limits, ws)
        self.deadline.params = deadline
        self.refs.configure(limits)
        self.forces.configure(limits, limits.force(design))
        return limits

    def summary(self, estopped: bool, limits: SafetyLimits) -> dict[str, Any]:
        """State, counters and the first fault (JSON-friendly)."""
        first = self.log.first_fault()
        return {"state": self.machine.state.value, "estopped": estopped,
                "n_events": len(self.log.events), "counters": dict(self.log.counters),
                "first_fault": None if first is None else first.to_dict(),
                "limits": limits.to_json_dict(self.design)}

    def rearm(self) -> None:
        """arm(): the timed monitors and the missed deadlines start again."""
        self.refs.clear_timers()
        self.forces.clear_timers()
        self.deadline.rearm()

    def _refuse(self, msg: str, values: dict[str, Any] | None = None,
                prefix: str = "trajectory refused before motion: ") -> SafetyError:
        self.machine.record(Reason.TRAJECTORY_REFUSED, self.machine.state, msg, values,
                            force=True)
        return SafetyError(prefix + msg)

    def start(self, t0: float, measurement: Measurement, reference_batch: ReferenceSample,
              limits: SafetyLimits, estopped: bool, workspace: WorkspaceLimits,
              legs: tuple[Any, Any, Any] | None = None) -> None:
        """Supervisor.start's checks (validate before move); raises SafetyError."""
        run = self.run
        run.t = t0
        self.deadline.restart()
        if estopped:
            raise SafetyError("the e-stop is latched: release_estop() and arm() first")
        if self.machine.state is not SafetyState.ARMED:
            raise SafetyError(f"the supervisor is {self.machine.state.value}, not ARMED: call "
                              "arm() (an explicit operator action) before starting")
        run.meas = measurement
        meas_arrays = (measurement.pose, measurement.twist, measurement.leg_lengths,
                       measurement.leg_rates)
        if not all(all_finite(np.asarray(a, dtype=np.float64)) for a in meas_arrays):
            self.machine.fire(Trigger.FAULT, Reason.NON_FINITE, "the measurement before start "
                              "is not finite; the plant or its sensors are broken")
            raise SafetyError("refused to start: the measurement is not finite")
        run.last_finite_meas = measurement
        here = np.array(measurement.pose, dtype=np.float64)
        chk = check_pose(self.design, here, workspace)
        if not chk.all_valid:
            raise self._refuse("the platform is outside the limits before start: "
                               + chk.reason(), prefix="refused to start: ")
        here_ref = self.planner.rest_reference(here)
        rows = self.validator.rows(reference_batch)
        if isinstance(rows, str):
            raise self._refuse(rows)
        P, T, D, live = rows
        given = None
        if legs is not None and not live:
            leg_rows = self.validator.leg_rows(legs, P.shape[0])
            if isinstance(leg_rows, str):
                raise self._refuse(leg_rows)
            given = leg_rows
        checked = self.validator.check(t0, P, T, D, here_ref, limits, given)
        if isinstance(checked, tuple):
            raise self._refuse(*checked)
        self.begin(t0, here_ref, P, live, checked)

    def begin(self, t0: float, here: LegReference, P: Array, live: bool,
              lengths: Array | None = None) -> None:
        """The trajectory ``P`` (or a live sample) passed, checked with the leg
        lengths ``lengths``: hold ``here``, then start."""
        run = self.run
        run.last_ok = here
        run.out = here
        run.since_ok = 1
        run.sent = None
        self.refs.clear_timers()
        self.forces.clear_timers()
        self.planner.begin_hold(here.pose)
        if live:
            if self.stream.stream is None:
                raise SafetyError(
                    "a live reference needs a watchdog: give the supervisor the live "
                    "reference (Supervisor(..., stream=ref) or watch_stream(ref))")
            run.mode = "live"
            run.batch_pose = None
            run.batch_lengths = None
            run.need_start = False
            self.machine.record(Reason.WAITING, self.machine.state, "live reference checked; "
                                 "waiting for fresh stream samples", force=True)
            return
        run.mode = "batch"
        P.setflags(write=False)
        run.batch_pose = P
        if lengths is not None:
            lengths.setflags(write=False)
        run.batch_lengths = lengths
        run.batch_t0 = t0
        run.need_start = False
        self.machine.fire(Trigger.START, Reason.STARTED,
                           f"trajectory of {P.shape[0]} samples checked in full; motion "
                           "starts", {"n_samples": int(P.shape[0])})


class Supervisor:
    """The safety supervisor (docs/safety.md): implements the hook protocol of
    :func:`stewart.loop.run_closed_loop` (``start``, ``filter_reference``,
    ``filter_forces``, ``events``).

    Parameters
    ----------
    design:
        The platform.
    limits:
        :class:`SafetyLimits` (default: the defaults, within the design's).
    controller:
        Optional controller whose ``gain_bound`` bounds the gains when
        ``limits.max_gain_norm`` is None (also :meth:`watch_controller`).
    stream:
        Optional live reference whose sample freshness feeds the watchdog: an
        object with ``last_info`` (:class:`stewart.sensors.reference.SensorReference`),
        with ``reference.last_info`` (``StreamReference``), or a callable
        returning the time [s] of the newest real sample (also
        :meth:`watch_stream`).  A live run (``start`` with one sample) needs one.
    on_event:
        Called with every :class:`SafetyEvent` as it is recorded (e.g.
        :func:`print_fault`).
    clock:
        Wall clock [s] (e.g. ``time.perf_counter``) for ``limits.wall_deadline``.

    The state starts DISARMED; :meth:`arm` is the explicit operator action
    that allows motion.
    """

    def __init__(self, design: PlatformDesign, limits: SafetyLimits | None = None, *,
                 controller: Controller | None = None, stream: Any = None,
                 on_event: Callable[[SafetyEvent], Any] | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        if not isinstance(design, PlatformDesign):
            raise InputError(f"design must be a PlatformDesign, got {type(design).__name__}")
        self.design = design
        self._gate = ActionGate()  # the lock, and the interrupt of a compiled loop
        self._lock = self._gate.lock
        self._p = parts = SupervisorParts(design, clock)
        self._log = parts.log
        self._run = parts.run
        self._machine = parts.machine
        self._ops = OperatorActions(parts, lambda: self.moving)
        self._log.on_event = on_event
        if controller is not None:
            self.watch_controller(controller)
        if stream is not None:
            self.watch_stream(stream)
        self._limits = parts.install(limits if limits is not None else SafetyLimits())
        self.workspace = parts.screen.workspace
        self._refs = parts.refs
        self._forces = parts.forces

    # ------------------------------------------------------------ configuration

    @property
    def limits(self) -> SafetyLimits:
        """The limits in force."""
        return self._limits

    @property
    def state(self) -> SafetyState:
        """The current state."""
        return self._machine.state

    @property
    def estopped(self) -> bool:
        """True while the software e-stop is latched."""
        return self._ops.estopped

    @property
    def moving(self) -> bool:
        """True while RUNNING, holding a pausable HOLD, or decelerating in a stop."""
        state = self._machine.state
        if state in (SafetyState.RUNNING, SafetyState.HOLD):
            return True
        return state in STOPPED and self._p.planner.stopping(self._run.t)

    @property
    def gain_bound(self) -> float:
        """Effective bound on each leg's gain-row norm (inf = unchecked)."""
        return self._p.gains.bound

    @property
    def hold_controller(self) -> HoldController:
        """The supervisor's own leg controller (HOLD, SAFE_STOP, FAULT)."""
        return self._p.planner.hold_controller

    @property
    def events(self) -> list[SafetyEvent]:
        """Every event recorded, in order."""
        return self._log.events

    @property
    def counters(self) -> dict[str, int]:
        """How often each reason was recorded (and ``refused_ticks``)."""
        return self._log.counters

    @property
    def on_event(self) -> Callable[[SafetyEvent], Any] | None:
        """Called with every event as it is recorded."""
        return self._log.on_event

    @on_event.setter
    def on_event(self, callback: Callable[[SafetyEvent], Any] | None) -> None:
        self._log.on_event = callback

    def watch_controller(self, controller: Any) -> None:
        """Use ``controller.gain_bound`` as the gain bound (if the limits set none)."""
        self._p.gains.watch(controller)

    def watch_stream(self, stream: Any) -> None:
        """Feed the watchdog from a live reference (see the class parameters)."""
        self._p.stream.watch(stream)

    def set_limits(self, limits: SafetyLimits) -> None:
        """Change the limits; only while not moving (raises :class:`SafetyError`)."""
        with self._lock:
            self._limits = self._p.change_limits(limits, self._limits, self.moving)
            self.workspace = self._p.screen.workspace

    # ------------------------------------------------------------ events

    def events_to_json(self, path: str | Path) -> Path:
        """Write the event log as JSON to ``path``."""
        return self._log.to_json(path)

    def summary(self) -> dict[str, Any]:
        """State, counters and the first fault (JSON-friendly)."""
        return self._p.summary(self._ops.estopped, self._limits)

    # ------------------------------------------------------------ operator actions

    def arm(self) -> None:
        """Allow motion (explicit operator action): from DISARMED, or from
        SAFE_STOP/FAULT once at rest with the e-stop released; motion then needs
        a fresh reference (:meth:`OperatorActions.arm`)."""
        with self._gate.outside():
            self._ops.arm()

    def disarm(self) -> None:
        """ARMED → DISARMED."""
        with self._gate.outside():
            self._ops.disarm()

    def reset(self) -> None:
        """Return to DISARMED while not moving; nothing moves (the hold stays)."""
        with self._gate.outside():
            self._ops.reset()

    def estop(self, message: str = "software e-stop") -> None:
        """Software e-stop: from every state to SAFE_STOP (FAULT stays FAULT),
        latched; safe to call from any thread."""
        with self._gate.outside():
            self._ops.estop(message)

    def release_estop(self) -> None:
        """Unlatch the e-stop; nothing moves (arm() and a fresh reference are needed)."""
        with self._gate.outside():
            self._ops.release_estop()

    def hold(self, message: str) -> bool:
        """RUNNING → HOLD at the last valid pose (the operator's page went away,
        docs/safety.md); it stays held (then times out into SAFE_STOP) until
        :meth:`resume_control` or a re-arm.  True if it held.  Any thread."""
        with self._gate.outside():
            return self._ops.hold(message)

    def resume_control(self, message: str = "the operator's control is back") -> None:
        """Allow a :meth:`hold` to resume on a fresh, continuous reference."""
        with self._gate.outside():
            self._ops.resume_control(message)

    def fault(self, message: str, *, reason: Reason = Reason.INTERNAL_ERROR,
              values: dict[str, Any] | None = None) -> None:
        """Enter FAULT because of an internal error found outside the supervisor."""
        with self._gate.outside():
            self._machine.fire(Trigger.FAULT, reason, message, values)

    def record_exception(self, t: float, exc: BaseException) -> None:
        """Record an exception that ended a run (e.g. a plant divergence) as FAULT."""
        with self._lock:
            self._run.t = float(t) if math.isfinite(float(t)) else self._run.t
            self.fault(f"{type(exc).__name__}: {exc}", reason=exception_reason(exc),
                       values={"exception": type(exc).__name__})

    @property
    def controller_active(self) -> bool:
        """True while the controller is in charge (RUNNING); outside it the hold
        controller acts and the controller's state stays frozen (docs/safety.md,
        "The controller outside RUNNING")."""
        return self._machine.state is _RUNNING

    def controller_failed(self, t: float, exc: BaseException) -> None:
        """The controller raised at ``t`` [s]: FAULT (the hold controller takes
        over) instead of ending the run."""
        self.fault(f"the controller failed at t = {t:.4f} s: {exc}",
                   values={"exception": type(exc).__name__})

    # ------------------------------------------------------------ checks

    def validate_pose(self, pose: ArrayLike) -> bool:
        """Full check of one pose (the validator of a live stream's samples)."""
        p = np.asarray(pose, dtype=np.float64)
        if p.shape != (6,):
            return False
        return self._p.screen.validator(p)

    def check_reference(self, reference: LegReference,
                        previous: LegReference | None = None, *,
                        ticks: int = 1) -> TickCheck:
        """The screen a per-tick reference gets (without changing any state).

        ``previous`` is the reference of the tick before (default the last one
        accepted); ``ticks`` multiplies the step limits.  The pose is checked
        in full unless it is a row of the validated trajectory.
        """
        prev = previous if previous is not None else self._run.last_ok
        return self._p.screen.check(reference, prev, ticks, trusted=self._run.nan6)

    def screen_reference(self, t: ArrayLike, sample: ReferenceSample) -> ReferenceSample:
        """The desired poses where they enter the loop, before any kinematics.

        A trajectory (``t`` (N,), arrays (N, 6)) with a non-finite value is
        refused before motion (TRAJECTORY_REFUSED, :class:`SafetyError` naming
        the sample and its time); a non-finite live sample (``t`` scalar) puts
        the supervisor in FAULT and is replaced by the pose it holds.  A finite
        sample passes as it is (the same object).
        """
        return self._refs.screen_sample(t, sample, self._lock)

    # ------------------------------------------------------------ hook protocol

    def start(self, t0: float, measurement: Measurement,
              reference_batch: ReferenceSample, *,
              legs: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None) -> None:
        """Check the whole reference before motion (validate before move).

        ``reference_batch``: the precomputed trajectory, one row per control
        tick from ``t0`` (pose, twist, twist_dot (N, 6)), or one sample (6,)
        of a live reference.  ``legs``: optionally, the trajectory's leg
        lengths [m], rates [m/s] and accelerations [m/s²] (each (N, 6)) that
        the caller computed for its controller (:func:`stewart.loop.run_closed_loop`
        passes its own): they are screened — the lengths against the poses'
        inverse kinematics, every row — instead of being computed again
        (ignored for a live sample).  Raises :class:`SafetyError` (and records
        TRAJECTORY_REFUSED) if anything is invalid; nothing moves then.
        """
        with self._lock:
            self._p.start(float(t0), measurement, reference_batch, self._limits,
                          self._ops.estopped, self.workspace, legs)

    @contextlib.contextmanager
    def compiled_running(self) -> Iterator[RunningPort | None]:
        """For a compiled loop (:mod:`stewart.loop_ticks`): under the lock, the
        :class:`~stewart.safety.compiled.RunningPort` with which it runs RUNNING
        ticks through the fused passes itself, or None when the next tick needs
        the hooks (docs/safety.md, "Compiled ticks")."""
        with self._lock:
            yield running_port(self._run, self._machine.state, self._refs, self._forces,
                               self._gate.interrupt)

    def filter_reference(self, t: float, measurement: Measurement,
                         reference: LegReference) -> LegReference:
        """The reference the controller gets this tick (the hook of the loop).

        RUNNING: ``reference`` itself if it passes the screen, else the
        refused/clamped replacement; otherwise the hold/stop reference.
        """
        with self._lock:
            tf = float(t)
            # the common case in one compiled call (a non-finite time fails it)
            if self._machine.state is _RUNNING:
                out = self._refs.fast(tf, measurement, reference)
                if out is not None:
                    return out
            return self._refs.filter(self._p.finite_time(tf), measurement, reference)

    def filter_forces(self, t: float, measurement: Measurement, forces: Array,
                      controller_state: Mapping[str, Any]) -> Array:
        """The forces sent to the plant this tick [N], (6,) (the hook of the loop).

        RUNNING: the controller's forces, clipped to the force limit (the same
        array if nothing is clipped); every other state: the hold controller's.
        """
        with self._lock:
            tf = float(t)
            if self._machine.state is _RUNNING and _isfinite(tf):
                out = self._forces.fast(measurement, forces, controller_state)
                if out is not None:
                    return out
            return self._forces.filter(self._p.finite_time(tf), measurement, forces,
                                       controller_state)


def armed_supervisor(design: PlatformDesign, *, controller: Controller | None = None,
                     limits: SafetyLimits | None = None,
                     on_event: Callable[[SafetyEvent], Any] | None = print_fault,
                     stream: Any = None, clock: Callable[[], float] | None = None
                     ) -> Supervisor:
    """A supervisor that prints faults and is armed (for commands whose very
    invocation is the operator's explicit request to move, e.g. ``stewart run``)."""
    sup = Supervisor(design, limits, controller=controller, on_event=on_event, stream=stream,
                     clock=clock)
    sup.arm()
    return sup
