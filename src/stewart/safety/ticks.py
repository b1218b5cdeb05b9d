"""The supervisor's two per-tick hooks (docs/safety.md, "What is checked, and when").

:class:`ReferencePath` decides the reference the controller gets and
:class:`ForcePath` the forces the plant gets.  Each has a RUNNING fast path
(every check in one compiled call, :mod:`.fused`; nothing changed unless all
passed; docs/performance.md, "Supervisor per tick (helper round 3)") and the
general path, which decides, per state, whatever the fast path does not pass
and names it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..control.base import LegReference
from ..errors import SafetyError, StewartError
from ..kernels import all_finite
from ..trajectory import ReferenceSample
from ..workspace import bisect_to_valid, check_pose
from . import tickstate as ts
from .events import EventLog
from .fused import NEEDS_FULL_CHECK, PASSED, running_batch_reference, running_forces
from .limits import SafetyLimits
from .monitors import (
    ControllerStateMonitor,
    DeadlineMonitor,
    FollowingMonitor,
    FollowingParams,
    ForceLimitMonitor,
    ForceLimitParams,
    ForceTrackingMonitor,
    ForceTrackingParams,
    RateFollowingMonitor,
    RateFollowingParams,
    ReferenceScreen,
    StreamWatch,
    TickCheck,
    Trip,
    force_kernel,
    monitor_kernel,
)
from .run import RunState
from .states import MOVING, STOPPED, Reason, SafetyState, StateMachine, Trigger
from .stop import StopPlanner
from .tickstate import TickState
from .validator import BatchValidator

if TYPE_CHECKING:
    from ..plants.base import Measurement

__all__ = ["react", "ReferencePath", "RefusePolicy", "ForcePath"]

_RUNNING = SafetyState.RUNNING
_F64 = np.dtype(np.float64)


def react(machine: StateMachine, trip: Trip) -> None:
    """Apply a monitor's :class:`Trip`: FAULT or SAFE_STOP (recorded once)."""
    machine.fire(Trigger.FAULT if trip.fault else Trigger.TRIP, trip.reason, trip.message,
                 trip.values)


class ReferencePath:
    """``filter_reference``: the screened reference while RUNNING, the plan's otherwise."""

    def __init__(self, run: RunState, machine: StateMachine, planner: StopPlanner,
                 screen: ReferenceScreen, deadline: DeadlineMonitor, stream: StreamWatch,
                 log: EventLog, limits: SafetyLimits, store: TickState) -> None:
        self.run = run
        self.machine = machine
        self.planner = planner
        self.screen = screen
        self.deadline = deadline
        self.stream = stream
        self.log = log
        self.store = store
        self.mout = store.view(ts.MOUT, 6)  # monitor_kernel's output
        self.no_batch = np.zeros((0, 6))
        self.limits = limits
        self.policy = RefusePolicy(run, machine, planner, screen, log, limits)
        self.following = FollowingMonitor(self._following(limits), store)
        self.rate = RateFollowingMonitor(self._rate(limits), store)

    @staticmethod
    def _following(limits: SafetyLimits) -> FollowingParams:
        return FollowingParams(limit=limits.following_error,
                               lookahead=limits.following_lookahead, time=limits.following_time)

    @staticmethod
    def _rate(limits: SafetyLimits) -> RateFollowingParams:
        return RateFollowingParams(limit=limits.rate_following_error,
                                   time=limits.rate_following_time)

    def configure(self, limits: SafetyLimits) -> None:
        """New limits for the following monitors (their timers keep running)."""
        self.limits = limits
        self.policy.limits = limits
        self.following.params = self._following(limits)
        self.rate.params = self._rate(limits)

    def react(self, trip: Trip) -> None:
        react(self.machine, trip)

    def clear_timers(self) -> None:
        """Forget how long the following monitors' conditions have held."""
        self.following.timer.clear()
        self.rate.timer.clear()

    def refuse_sample(self, t: Array, parts: list[Array]) -> SafetyError:
        """A trajectory (times ``t``) with a non-finite sample: recorded
        (TRAJECTORY_REFUSED); the error to raise."""
        msg, values = BatchValidator.non_finite_sample(t, parts)
        self.machine.record(Reason.TRAJECTORY_REFUSED, self.machine.state, msg, values,
                            force=True)
        return SafetyError("trajectory refused before motion: " + msg)

    def live_sample_fault(self, t: float, parts: list[Array]) -> ReferenceSample:
        """A live sample at ``t`` [s] is not finite: FAULT, and the held pose instead."""
        bad = [n for n, a in zip(("pose", "twist", "twist_dot"), parts, strict=True)
               if not all_finite(a)]
        machine = self.machine
        if machine.state is not SafetyState.FAULT:
            run = self.run
            run.t = t if run.t is None or t >= run.t else run.t
            machine.fire(Trigger.FAULT, Reason.NON_FINITE,
                         f"the live reference is not finite ({', '.join(bad)}) at "
                         f"t = {t:.4f} s; holding", {"fields": bad})
        ref = self.planner.reference(t)
        return ReferenceSample(pose=np.array(ref.pose), twist=np.zeros(6),
                               twist_dot=np.zeros(6))

    def screen_sample(self, t: ArrayLike, sample: ReferenceSample,
               lock: AbstractContextManager[Any]) -> ReferenceSample:
        """``Supervisor.screen_reference``: a finite sample passes as it is; a
        non-finite trajectory is refused, a non-finite live sample faults
        (under ``lock``, the supervisor's)."""
        parts: list[Array] = [np.asarray(a, dtype=np.float64)
                              for a in (sample.pose, sample.twist, sample.twist_dot)]
        if all_finite(parts[0]) and all_finite(parts[1]) and all_finite(parts[2]):
            return sample
        tt = np.asarray(t, dtype=np.float64)
        with lock:
            if tt.ndim == 0:
                return self.live_sample_fault(float(tt), parts)
            raise self.refuse_sample(tt, parts)

    def fast(self, t: float, meas: Measurement, ref: LegReference) -> LegReference | None:
        """RUNNING, and every check passes: the general path's outcome with one
        compiled call (:func:`~stewart.safety.fused.running_batch_reference`).
        Returns None — with nothing changed — when something does not pass,
        and the general path then decides (and names it)."""
        run = self.run
        mode = run.mode
        batch: Array | None
        if mode == "batch":
            full = -1  # computed only for a pose that is new (NEEDS_FULL_CHECK)
            batch = run.batch_pose
            if batch is None:
                return None
            proof = run.batch_lengths if run.batch_lengths is not None else self.no_batch
        elif mode == "live":
            last_t = self.stream.last()
            if last_t is None or t - last_t > self.stream.window:
                return None
            batch = proof = self.no_batch
            try:
                full = self.screen.validator.code(ref.pose)
            except Exception:  # noqa: BLE001 - malformed pose: the general path names it
                return None
        else:
            return None
        last = run.last_ok
        prev = run.t
        clock = self.deadline.clock
        args = (t, math.nan if prev is None else prev, run.since_ok,
                math.nan if clock is None else self.deadline.now(), run.batch_t0,
                meas.leg_lengths, meas.leg_rates, meas.pose, meas.twist, meas.actuator_forces,
                ref.lengths, ref.rates, ref.accelerations, ref.pose, ref.twist, ref.twist_dot,
                ref.pose if last is None else last.pose,
                ref.lengths if last is None else last.lengths, batch, proof)
        try:
            code = running_batch_reference(self.store.v, *args, full)
            if code == NEEDS_FULL_CHECK:  # a new pose: the full check, in one compiled call
                code = running_batch_reference(self.store.v, *args,
                                               self.screen.validator.code(ref.pose))
        except Exception:  # noqa: BLE001 - malformed arrays: the general path names them
            return None
        if code != PASSED:
            return None
        # everything passed: the general path's bookkeeping
        run.meas = meas
        run.last_finite_meas = meas
        run.t = t
        run.last_ok = ref
        run.since_ok = 1
        run.out = ref
        return ref

    def filter(self, t: float, meas: Measurement, ref: LegReference) -> LegReference:
        """The general path (every state)."""
        fo = self.mout
        tau = self.limits.following_lookahead
        try:
            leg = monitor_kernel(meas.leg_lengths, meas.leg_rates, meas.pose, meas.twist,
                                 meas.actuator_forces, ref.lengths, ref.rates, tau, fo)
        except Exception:  # noqa: BLE001 - malformed arrays: treat as not finite
            leg = -2
        finite = leg != -2
        run = self.run
        run.meas = meas if finite else None  # no stop plan from a non-finite state
        if finite:
            run.last_finite_meas = meas
        self.tick_time(t)
        machine = self.machine
        if not finite and machine.state is not SafetyState.FAULT:
            bad = [name for name in ("leg_lengths", "leg_rates", "pose", "twist",
                                     "actuator_forces")
                   if not all_finite(np.asarray(getattr(meas, name), dtype=np.float64))]
            machine.fire(Trigger.FAULT, Reason.NON_FINITE, f"the measurement is not finite "
                         f"({', '.join(bad)}); holding the last valid pose with gravity "
                         "compensation only", {"fields": bad})
        state = machine.state
        if state is _RUNNING:
            out = self._running_reference(t, ref)
        elif state is SafetyState.HOLD:
            out = self._holding_reference(t, ref)
        elif state is SafetyState.ARMED:
            out = self._armed_reference(t, ref)
        else:
            out = self.planner.reference(t)
        if machine.state is not state and machine.state in STOPPED:
            out = self.planner.reference(t)
        if finite and machine.state in MOVING:
            if out is not ref:
                leg = monitor_kernel(meas.leg_lengths, meas.leg_rates, meas.pose, meas.twist,
                                     meas.actuator_forces, out.lengths, out.rates, tau, fo)
            self.check_following(t, leg)
            if machine.state in STOPPED:
                out = self.planner.reference(t)
        run.out = out
        return out

    def tick_time(self, t: float) -> None:
        """The tick at ``t`` [s]: its time and interval (the deadline, in one place)."""
        if not math.isfinite(t):
            self.machine.fire(Trigger.FAULT, Reason.NON_FINITE,
                              f"the loop time {t} is not finite")
            return
        run = self.run
        prev = run.t
        run.t = t
        self.deadline.check(t, prev, run.mode != "none", self.react)

    def check_following(self, t: float, leg: int) -> None:
        """The following error and the rate lag of this tick (``mout``)."""
        trip = self.following.check(t, self.mout, leg)
        if trip is not None:
            self.react(trip)
        trip = self.rate.check(t, self.mout, self.machine.state in MOVING)
        if trip is not None:
            self.react(trip)

    def _running_reference(self, t: float, ref: LegReference) -> LegReference:
        lim = self.limits
        run = self.run
        if run.mode == "live":
            last = self.stream.last()
            if last is None or t - last > self.stream.window:
                silence = math.inf if last is None else t - last
                held = self.planner.last_valid_pose()
                if self.machine.fire(
                        Trigger.STALE, Reason.STREAM_STALE,
                        f"no new reference sample for {silence * 1e3:.1f} ms (limit "
                        f"{lim.stale_periods * lim.stream_period * 1e3:.1f} ms = "
                        f"{lim.stale_periods} periods); holding the last valid pose",
                        {"silence_s": silence, "last_sample_s": last, "pose_m_rad": held}):
                    self.planner.begin_hold(held)
                return self.planner.reference(t)
        res = self.screen.check(ref, run.last_ok, run.since_ok,
                                run.trusted_row(t, lim.loop_period))
        if res.ok:
            run.accept(ref)
            return ref
        return self.policy.replace(t, ref, res)

    def _holding_reference(self, t: float, ref: LegReference) -> LegReference:
        lim = self.limits
        planner = self.planner
        held = t - planner.hold_since
        if held > lim.hold_timeout:
            self.machine.fire(Trigger.HOLD_TIMEOUT, Reason.HOLD_TIMEOUT,
                              f"held for {held:.3f} s without a usable reference "
                              f"(timeout {lim.hold_timeout:.3f} s); stopping until re-armed",
                              {"held_s": held})
            return planner.reference(t)
        hold = planner.reference(t)
        if lim.auto_resume and not self.run.operator_hold and self._fresh(t):
            res = self.screen.check(ref, hold, 1, self.run.trusted_row(t, lim.loop_period))
            if res.ok:
                self.machine.fire(Trigger.RESUME, Reason.RESUMED,
                                  "the reference stream is back and continuous with the "
                                  "held pose; resuming")
                self.run.accept(ref)
                return ref
        return hold

    def _fresh(self, t: float) -> bool:
        run = self.run
        if run.mode != "live":
            return run.mode == "batch" and not run.need_start
        last = self.stream.last()
        return last is not None and last > run.armed_at and t - last <= self.stream.window

    def _armed_reference(self, t: float, ref: LegReference) -> LegReference:
        hold = self.planner.reference(t)
        run = self.run
        if run.mode == "live" and not run.need_start and self._fresh(t):
            res = self.screen.check(ref, hold, 1, run.nan6)
            machine = self.machine
            if res.ok:
                machine.fire(Trigger.START, Reason.STARTED, "fresh stream sample continuous "
                             "with the held pose; motion starts")
                run.accept(ref)
                return ref
            machine.record(Reason.WAITING, machine.state, f"fresh reference not accepted yet: "
                           f"{res.message}; bring the reference to the held pose "
                           f"{np.round(hold.pose, 4).tolist()} [m, rad]", {"check": res.check})
        return hold

class RefusePolicy:
    """What replaces an invalid reference while RUNNING (``SafetyLimits.policy``):
    the last valid reference held at rest (``"refuse"``), or the farthest valid
    pose towards it (``"clamp"``); a non-finite one is a FAULT."""

    def __init__(self, run: RunState, machine: StateMachine, planner: StopPlanner,
                 screen: ReferenceScreen, log: EventLog, limits: SafetyLimits) -> None:
        self.run = run
        self.machine = machine
        self.planner = planner
        self.screen = screen
        self.log = log
        self.limits = limits

    def replace(self, t: float, ref: LegReference, res: TickCheck) -> LegReference:
        """Refuse or clamp the invalid reference ``ref`` (RUNNING; ``res``: why)."""
        machine = self.machine
        if res.check in ("non_finite", "malformed"):
            machine.fire(Trigger.FAULT, Reason.NON_FINITE, res.message,
                         {"check": res.check, "leg": res.leg})
            return self.planner.reference(t)
        self.log.count("refused_ticks")
        run = self.run
        last = run.last_ok if run.last_ok is not None else self.planner.rest_reference(
            self.planner.last_valid_pose())

        def values() -> dict[str, Any]:
            value = res.value
            if res.detail is not None:  # the margin of the violated constraint
                value = float(res.detail.margins[res.check.split(":", 1)[1]])
            return {"check": res.check, "value": value, "limit": res.limit,
                    "leg": res.leg, "pose_requested_m_rad": np.array(ref.pose)}

        if self.limits.policy == "clamp":
            out = self._clamp(last, np.asarray(ref.pose, dtype=np.float64))
            if out is not None:
                if Reason.REFERENCE_CLAMPED not in machine.active:  # logged once, counted
                    machine.record(Reason.REFERENCE_CLAMPED, machine.state, f"{res.message}; "
                                   "replaced by the farthest valid pose towards it", values())
                run.accept(out)
                return out
        run.since_ok += 1  # the next reference may be this many ticks' steps away
        if Reason.REFERENCE_REFUSED not in machine.active:
            machine.record(Reason.REFERENCE_REFUSED, machine.state,
                           f"{res.message}; holding the last valid reference", values())
        if np.any(last.rates != 0.0) or np.any(last.twist != 0.0):
            last = self.planner.rest_reference(np.asarray(last.pose))
            run.last_ok = last
        return last

    def _clamp(self, last: LegReference, target: Array) -> LegReference | None:
        """The farthest pose on last → target that passes every check (itself checked)."""
        scr = self.screen
        start = np.asarray(last.pose, dtype=np.float64)
        try:
            end = bisect_to_valid(scr.design, start, target, scr.workspace)
        except StewartError:
            return None
        delta = end - start
        alpha = 1.0
        for _ in range(40):
            cand = self.planner.rest_reference(start + alpha * delta)
            if scr.check(cand, last, self.run.since_ok, scr.nan6).ok:
                if check_pose(scr.design, cand.pose, scr.workspace).all_valid:
                    return cand
            alpha *= 0.5
        return None


class ForcePath:
    """``filter_forces``: the controller's forces, clipped, while RUNNING; the
    hold controller's otherwise."""

    def __init__(self, run: RunState, machine: StateMachine, planner: StopPlanner,
                 gains: ControllerStateMonitor, limits: SafetyLimits, force: float,
                 store: TickState) -> None:
        self.run = run
        self.machine = machine
        self.planner = planner
        self.gains = gains
        self.store = store
        self.fout = store.view(ts.FOUT, 3)
        self.sent = store.view(ts.SENT, 6)  # the forces the fast path sent last
        self.zero6 = np.zeros(6)
        self.no_gains = np.zeros((0, 3))
        self.no_values = np.zeros(0)
        self.limits = limits
        self.force = force
        self.saturation = ForceLimitMonitor(ForceLimitParams(limit=force, time=0.0), store)
        self.tracking = ForceTrackingMonitor(ForceTrackingParams(0.0, 0.0, 0.0), store)
        self.configure(limits, force)

    def configure(self, limits: SafetyLimits, force: float) -> None:
        """New limits (``force``: the effective force limit [N]); timers keep running."""
        self.limits = limits
        self.force = force
        self.saturation.params = ForceLimitParams(limit=force,
                                                  time=limits.force_saturation_time)
        self.tracking.params = ForceTrackingParams(tolerance=limits.force_tracking_tolerance,
                                                   fraction=limits.force_tracking_fraction,
                                                   time=limits.force_tracking_time)

    def clear_timers(self) -> None:
        """Forget how long the force monitors' conditions have held."""
        self.saturation.timer.clear()
        self.tracking.timer.clear()

    def fast(self, meas: Measurement, forces: Array,
             state: Mapping[str, Any]) -> Array | None:
        """RUNNING, and every force and controller-state check passes: the general
        path's outcome (the forces unchanged) with one compiled call
        (:func:`~stewart.safety.fused.running_forces`); None, with nothing
        changed, when something does not pass."""
        run = self.run
        sent = run.sent
        applied = meas.actuator_forces
        if sent is None or type(forces) is not np.ndarray or forces.shape != (6,) \
                or forces.dtype is not _F64 or type(applied) is not np.ndarray \
                or applied.dtype is not _F64:
            return None
        gains = self.no_gains
        other = self.no_values
        for key, value in state.items():
            if type(value) is not np.ndarray or value.dtype is not _F64:
                return None
            if key == "gains" and value.size:
                if value.ndim != 2 or value.shape[0] != 6 or not value.flags.c_contiguous:
                    return None
                gains = value
            elif other is self.no_values and value.ndim == 1:
                other = value  # checked in the compiled call
            elif not all_finite(value):
                return None
        if running_forces(self.store.v, forces, applied, sent, gains, other) != PASSED:
            return None
        run.sent = self.sent
        return forces

    def filter(self, t: float, meas: Measurement, forces: Array,
               state: Mapping[str, Any]) -> Array:
        """The general path (every state)."""
        lim = self.limits
        machine = self.machine
        F = np.asarray(forces, dtype=np.float64)
        if machine.state is _RUNNING:
            if F.shape != (6,):
                machine.fire(Trigger.FAULT, Reason.INTERNAL_ERROR, f"the controller returned "
                             f"forces of shape {F.shape}, expected (6,)")
            else:
                trip = self.gains.check(state)
                if trip is not None:
                    react(machine, trip)
        applied = np.asarray(meas.actuator_forces, dtype=np.float64)
        fo = self.fout
        run = self.run
        have_sent = run.sent is not None
        sent = run.sent if run.sent is not None else self.zero6
        if F.shape == (6,):
            flags = force_kernel(F, self.force, sent, applied, lim.force_tracking_tolerance,
                                 lim.force_tracking_fraction, have_sent, fo)
        else:
            flags = 1
        if machine.state is _RUNNING and flags & 1:
            machine.fire(Trigger.FAULT, Reason.NON_FINITE, f"the controller's forces are not "
                         f"finite ({F.tolist()}); they never reach the plant")
        self._check_forces(t, flags, F, applied, sent)
        out: Array
        if machine.state is _RUNNING:
            out = F if not flags & 2 else np.clip(F, -self.force, self.force)
        else:
            out = self.planner.hold_forces(t, meas)
        run.sent = np.array(out, dtype=np.float64)
        return out

    def _check_forces(self, t: float, flags: int, F: Array, applied: Array,
                      sent: Array) -> None:
        """The timed force monitors (``flags`` and ``fout`` of :func:`force_kernel`)."""
        machine = self.machine
        fo = self.fout
        saturated = bool(flags & 2)
        leg = int(fo[0])
        trip = self.saturation.check(t, saturated, machine.state is _RUNNING, leg,
                                     float(F[leg]) if saturated else 0.0)
        if trip is not None:
            react(machine, trip)
        mismatch = bool(flags & 4)
        leg = int(fo[1])
        trip = self.tracking.check(
            t, mismatch, machine.state is not SafetyState.FAULT, leg,
            float(applied[leg]) if mismatch else 0.0, float(sent[leg]) if mismatch else 0.0,
            float(fo[2]))
        if trip is not None:
            react(machine, trip)
