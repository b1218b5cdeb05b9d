"""The safety supervisor: every reference passes through it (docs/architecture.md, §10).

A platform under gravity falls when its forces go to zero, so no state of
this supervisor means "forces off".  It sits between the reference source
and the controller (and between the controller and the plant) and is a small,
explicit state machine:

.. code-block:: text

                 arm()                start() / fresh reference
    DISARMED ──────────► ARMED ─────────────────────────────► RUNNING
       ▲  ▲  reset()       │ ▲                                 │   ▲
       │  └────────────────┘ │ arm() (at rest,                 │   │ fresh, continuous
       │                     │  e-stop released)   stream stale│   │ reference
       │ reset()             │                                 ▼   │ (auto_resume)
       │              ┌──────┴──────┐      hold timeout       HOLD ─┘
       └──────────────┤  SAFE_STOP  │◄──────────────────────── │
                      │  (decelerate│◄── trip (following error,│force/gain
                      │  then hold) │    limit, actuator force,│deadline) from
                      └─────────────┘    RUNNING/HOLD/ARMED/DISARMED; e-stop from any
                      ┌─────────────┐
                      │    FAULT    │◄── non-finite value anywhere, internal error
                      └─────────────┘    (from every state); arm() at rest leaves it

The table itself is :data:`TRANSITIONS`; a trigger that is not in it for the
current state is either recorded once (a further fault while already
stopping) or refused with :class:`~stewart.errors.SafetyError` (an operator
action that is not allowed now, e.g. ``arm()`` while RUNNING).

What the states mean physically (docs/safety.md):

* **DISARMED / ARMED**: not moving; the platform is held where it is.
* **RUNNING**: the controller tracks the screened reference.
* **HOLD**: the last valid reference pose is held at rest by the supervisor's
  own conservative fixed-gain leg controller with gravity compensation
  (:class:`HoldController`); the controller's forces are discarded.
* **SAFE_STOP**: starting from the *measured* state, the platform decelerates
  along its current direction of motion to rest in exactly
  ``stop_time`` (default 0.1 s, linear velocity ramp, stop distance ``v₀ T/2``;
  the path is checked valid in one batch before it is used, and shortened by
  bisection if it would leave the workspace), then is held there.  References
  are refused until an explicit :meth:`Supervisor.arm` *and* a fresh reference
  (a new ``start()``, or a stream sample newer than the arming).  Never automatic.
* **FAULT**: like SAFE_STOP, entered on internal errors and non-finite values.
  Without a finite measurement the hold controller can only apply the gravity
  compensation of the last valid pose (open loop).

A software :meth:`Supervisor.estop` overrides everything from every state: it
enters SAFE_STOP (FAULT stays FAULT) and latches; :meth:`Supervisor.arm` is
refused until :meth:`Supervisor.release_estop`, which itself moves nothing.
**Power removal is not simulated**: cutting the actuators' power would drop
the platform onto its mechanical stops, which is exactly what this supervisor
avoids; a real system needs brakes for that case.

Checks (defaults in :class:`SafetyLimits`, docs/safety.md):

* every *new* reference is checked in full with
  :func:`stewart.workspace.check_pose` against the user's
  :class:`~stewart.workspace.WorkspaceLimits` (design ⊇ user): a precomputed
  trajectory in one batch in :meth:`Supervisor.start` (validate before
  move, together with its leg speeds, accelerations, per-tick steps and the
  inverse-dynamics forces it needs); a live stream sample as it arrives
  (:meth:`Supervisor.validate_pose` is the validator of
  :class:`stewart.sensors.reference.SensorReference`) and every per-tick pose
  that is not a row of the validated batch;
* per tick only cheap checks (one numba kernel): finite, stroke, leg lengths
  consistent with the pose, leg speed and acceleration, per-tick step of leg
  lengths, translation and rotation; forces (finite, limit, saturation time),
  controller state (finite, gain norm), the actuators' applied force against
  the command, the following error, the reference stream's age and the tick
  interval (deadline);
* an invalid reference is refused (the last valid pose is held) or, with
  ``policy="clamp"``, replaced by the farthest valid pose on the segment from
  the last valid pose (bisection, :func:`stewart.workspace.bisect_to_valid`),
  shortened further to meet the step limits, and checked again.

Every transition and every fault is recorded once (:class:`SafetyEvent`,
``.to_dict()``); :func:`events_to_json` saves a log; ``on_event`` (e.g.
:func:`print_fault`) prints faults as they happen.

Units: SI ([m], [rad], [s], [N]) throughout.
"""

from __future__ import annotations

import enum
import json
import math
import sys
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TextIO

import numpy as np
from numpy.typing import ArrayLike

from ._jit import kernel
from ._types import Array
from .control.base import Controller, LegReference
from .design import PlatformDesign
from .errors import InputError, SafetyError, SingularityError, StewartError
from .kernels import all_finite, legs_into, rotation_into
from .kinematics import inverse_kinematics, leg_accelerations, leg_rates
from .rotations import euler_rates_from_omega
from .trajectory import ReferenceSample, twist_from_pose_derivatives
from .workspace import REASONS, PoseValidator, WorkspaceLimits, bisect_to_valid, check_pose

if TYPE_CHECKING:
    from .plants.base import Measurement

__all__ = [
    "SafetyState",
    "Trigger",
    "TRANSITIONS",
    "Reason",
    "FAULT_REASONS",
    "SafetyEvent",
    "SafetyLimits",
    "HoldController",
    "Supervisor",
    "TickCheck",
    "events_to_json",
    "print_fault",
    "event_printer",
    "armed_supervisor",
]


# ====================================================================== states


class SafetyState(enum.StrEnum):
    """States of the supervisor (module docstring for their physical meaning)."""

    DISARMED = "DISARMED"
    ARMED = "ARMED"
    RUNNING = "RUNNING"
    HOLD = "HOLD"
    SAFE_STOP = "SAFE_STOP"
    FAULT = "FAULT"


class Trigger(enum.Enum):
    """What can move the state machine."""

    ARM = "arm"                    #: operator: arm() (at rest, e-stop released)
    DISARM = "disarm"              #: operator: disarm() while ARMED
    RESET = "reset"                #: operator: reset() while not moving
    START = "start"                #: a validated trajectory (start) or a fresh stream sample
    STALE = "stale"                #: the reference stream went silent / stale
    RESUME = "resume"              #: a fresh, continuous reference while holding
    HOLD_TIMEOUT = "hold-timeout"  #: HOLD lasted longer than hold_timeout
    TRIP = "trip"                  #: a monitored limit was exceeded
    FAULT = "fault"                #: non-finite value or internal error
    ESTOP = "estop"                #: software e-stop


_S = SafetyState
_T = Trigger

#: The whole transition table: ``(state, trigger) → next state``.  Anything
#: else is not a transition (see :class:`Supervisor` for how it is handled).
TRANSITIONS: Mapping[tuple[SafetyState, Trigger], SafetyState] = {
    (_S.DISARMED, _T.ARM): _S.ARMED,
    (_S.SAFE_STOP, _T.ARM): _S.ARMED,     # only at rest and with the e-stop released
    (_S.FAULT, _T.ARM): _S.ARMED,         # only at rest and with the e-stop released
    (_S.ARMED, _T.DISARM): _S.DISARMED,
    (_S.DISARMED, _T.RESET): _S.DISARMED,
    (_S.ARMED, _T.RESET): _S.DISARMED,
    (_S.SAFE_STOP, _T.RESET): _S.DISARMED,  # only at rest
    (_S.FAULT, _T.RESET): _S.DISARMED,      # only at rest
    (_S.ARMED, _T.START): _S.RUNNING,
    (_S.RUNNING, _T.STALE): _S.HOLD,
    (_S.HOLD, _T.RESUME): _S.RUNNING,
    (_S.HOLD, _T.HOLD_TIMEOUT): _S.SAFE_STOP,
    (_S.DISARMED, _T.TRIP): _S.SAFE_STOP,
    (_S.ARMED, _T.TRIP): _S.SAFE_STOP,
    (_S.RUNNING, _T.TRIP): _S.SAFE_STOP,
    (_S.HOLD, _T.TRIP): _S.SAFE_STOP,
    **{(s, _T.FAULT): _S.FAULT for s in SafetyState if s is not _S.FAULT},
    **{(s, _T.ESTOP): _S.SAFE_STOP for s in SafetyState if s not in (_S.SAFE_STOP, _S.FAULT)},
}

#: States in which the platform is stopped until re-armed.
_STOPPED = (_S.SAFE_STOP, _S.FAULT)


class Reason(enum.StrEnum):
    """Reason code of a :class:`SafetyEvent` (stable strings for logs)."""

    ARMED = "armed"
    DISARMED = "disarmed"
    RESET = "reset"
    STARTED = "started"
    RESUMED = "resumed"
    TRAJECTORY_REFUSED = "trajectory-refused"
    REFERENCE_REFUSED = "reference-refused"
    REFERENCE_CLAMPED = "reference-clamped"
    WAITING = "waiting-for-reference"
    STREAM_STALE = "stream-stale"
    HOLD_TIMEOUT = "hold-timeout"
    FOLLOWING_ERROR = "following-error"
    RATE_FOLLOWING_ERROR = "rate-following-error"
    ACTUATOR_FORCE = "actuator-force-mismatch"
    FORCE_LIMIT = "force-limit"
    GAIN_LIMIT = "gain-limit"
    DEADLINE = "deadline-overrun"
    NON_FINITE = "non-finite"
    INTERNAL_ERROR = "internal-error"
    PLANT_ERROR = "plant-error"
    ESTOP = "e-stop"
    ESTOP_RELEASED = "e-stop-released"
    STOPPED = "stopped"
    LIMITS_CHANGED = "limits-changed"


#: Reasons that are faults (printed by :func:`print_fault`).
FAULT_REASONS = frozenset({
    Reason.TRAJECTORY_REFUSED, Reason.REFERENCE_REFUSED, Reason.REFERENCE_CLAMPED,
    Reason.STREAM_STALE, Reason.HOLD_TIMEOUT, Reason.FOLLOWING_ERROR, Reason.RATE_FOLLOWING_ERROR,
    Reason.ACTUATOR_FORCE,
    Reason.FORCE_LIMIT, Reason.GAIN_LIMIT, Reason.DEADLINE, Reason.NON_FINITE,
    Reason.INTERNAL_ERROR, Reason.PLANT_ERROR, Reason.ESTOP,
})


def _json_value(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return [_json_value(x) for x in v.tolist()] if v.ndim else _json_value(v.item())
    if isinstance(v, np.generic):
        return _json_value(v.item())
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v)  # JSON has no NaN/inf
    if isinstance(v, list | tuple):
        return [_json_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _json_value(x) for k, x in v.items()}
    if isinstance(v, enum.Enum):
        return v.value
    return v


@dataclass(frozen=True, kw_only=True)
class SafetyEvent:
    """One transition or fault, recorded once.

    Attributes
    ----------
    time: loop time of the event [s].
    from_state, to_state: the states before and after (equal if the event is
        not a transition, e.g. a further fault while already stopping).
    reason: the reason code.
    message: what happened, with the values, the limit and what to do.
    values: the values involved (SI units in the keys), JSON-friendly.
    """

    time: float
    from_state: SafetyState
    to_state: SafetyState
    reason: Reason
    message: str
    values: dict[str, Any] = field(default_factory=dict)

    @property
    def is_transition(self) -> bool:
        """True if the state changed."""
        return self.from_state is not self.to_state

    @property
    def is_fault(self) -> bool:
        """True for the reasons in :data:`FAULT_REASONS`."""
        return self.reason in FAULT_REASONS

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (non-finite floats as strings)."""
        return {"time_s": _json_value(float(self.time)), "from_state": self.from_state.value,
                "to_state": self.to_state.value, "reason": self.reason.value,
                "message": self.message, "values": _json_value(self.values)}

    def __str__(self) -> str:
        arrow = f"{self.from_state.value} -> {self.to_state.value}" if self.is_transition \
            else self.to_state.value
        return f"[safety t={self.time:.4f} s] {arrow} {self.reason.value}: {self.message}"


def events_to_json(events: Iterable[SafetyEvent | Mapping[str, Any]],
                   path: str | Path) -> Path:
    """Write events (objects or their ``to_dict()``) as a JSON list to ``path``."""
    out = Path(path)
    items = [e.to_dict() if isinstance(e, SafetyEvent) else dict(e) for e in events]
    out.write_text(json.dumps(items, indent=2) + "\n", encoding="utf-8")
    return out


def print_fault(event: SafetyEvent, file: TextIO | None = None) -> None:
    """Print ``event`` to stderr if it is a fault (the ``on_event`` of the CLI)."""
    if event.is_fault:
        print(str(event), file=file if file is not None else sys.stderr, flush=True)


def event_printer(file: TextIO | None = None, *, only_faults: bool = True
                  ) -> Callable[[SafetyEvent], None]:
    """An ``on_event`` callback printing events (faults only by default) to ``file``."""
    def _print(event: SafetyEvent) -> None:
        if event.is_fault or not only_faults:
            print(str(event), file=file if file is not None else sys.stderr, flush=True)
    return _print


# ====================================================================== limits


def _pos(value: Any, name: str, unit: str, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"SafetyLimits.{name} must be a number [{unit}], got {value!r}") \
            from exc
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        raise InputError(f"SafetyLimits.{name} must be finite and {'>=' if allow_zero else '>'}"
                         f" 0 [{unit}], got {value!r}")
    return v


@dataclass(frozen=True, kw_only=True)
class SafetyLimits:
    """Every limit the supervisor enforces (SI units; defaults in docs/safety.md).

    The limits are layered: the design's are the outer bound and these may
    only be tighter (design ⊇ user).  :meth:`check_within` enforces that; the
    supervisor calls it, and changes them only while the platform is not
    moving (:meth:`Supervisor.set_limits`).

    Attributes
    ----------
    workspace:
        Pose limits of every reference (:class:`~stewart.workspace.WorkspaceLimits`,
        within the design's); None = the design's own.
    max_leg_speed:
        |desired leg rate| [m/s]; None = the design's ``actuator.speed`` (0.5 m/s).
    max_leg_acceleration:
        |desired leg acceleration| [m/s²] (100: what the 300 N actuator limit
        gives a ≈ 3 kg share of the moving mass).
    max_force:
        |force| sent to the plant [N]; None = the design's ``actuator.force``.
        Larger commands are clipped; saturated longer than
        ``force_saturation_time`` trips SAFE_STOP.
    force_saturation_time:
        Continuous saturation of any leg that trips SAFE_STOP [s] (5 ms: at
        ±300 N a 3 kg platform moves ≈ 1 mm in that time).
    max_leg_step, max_translation_step, max_rotation_step:
        Largest change of a desired leg length [m], of the platform position
        [m] and of its orientation (geodesic angle) [rad] from one tick to the
        next (defaults 1 mm, 1 mm, 0.01 rad at 1 kHz; the paper's trajectory
        uses 0.3 mm, 0.1 mm and 0.001 rad).  After ``k`` refused ticks the
        allowed step is ``min(k + 1, 3)`` times these.
    consistency_tolerance:
        |l_d − IK(pose_d)| allowed between a reference's leg lengths and its
        pose [m].
    max_gain_norm:
        Bound on each leg's ‖gains row‖ in the controller's ``state()["gains"]``
        [the controller's gain units]; None = the controller's own
        ``gain_bound`` (:meth:`Supervisor.watch_controller`), else unchecked.
        Exceeding it trips SAFE_STOP.
    following_error:
        Trip level of a leg's following error [m] (8 mm: the paper-faithful
        controller peaks at 5.9 mm while it adapts, with noise).
    following_lookahead:
        ``τ`` of the monitored error ``max(|e|, |e + τ ė|)`` [s] (50 ms): a leg
        that stops while its reference moves at ``v`` is seen ``τ v`` early.
    following_time:
        How long the monitored error must exceed ``following_error`` [s] (5 ms).
    rate_following_error:
        Trip level of a leg's *rate lag* [m/s]: the part of the commanded leg
        speed the leg does not deliver, ``min(|l̇_d|, sgn(l̇_d)(l̇_d − l̇))``
        (a jammed leg: ``|l̇_d|``; a leg lagging by ``δ``: ``δ``; a leg that
        moves faster than, or while, commanded to rest: 0; that is left to
        ``following_error``).  0.03 m/s: normal tracking peaks at 16–21 mm/s
        sustained over 15 ms (paper law, robust law, the live sensor chain,
        with σ = 1 mm/s rate noise), so a leg that stops while its reference
        moves at ≥ 40 mm/s trips well within 50 ms.  None disables it.
    rate_following_time:
        How long the rate lag must exceed ``rate_following_error`` [s] (15 ms:
        the live stream's engagement and the paper law's start transient
        exceed 30 mm/s for up to 10 ms).
    force_tracking_tolerance, force_tracking_fraction, force_tracking_time:
        A leg whose reported applied force differs from the force sent in the
        previous tick by more than ``tolerance + fraction·|sent|`` [N] for
        ``time`` [s] trips SAFE_STOP (3 N, 10 %, 5 ms; 3 N covers a matched
        disturbance of that amplitude).
    stream_period:
        Nominal period of a live reference stream [s] (0.01 = 100 Hz).
    stale_periods:
        A live stream without a new sample for this many periods is stale →
        HOLD; in (1, 3], default 2.5, so HOLD comes within 3 periods.
    hold_timeout:
        HOLD longer than this → SAFE_STOP [s] (0.5).
    loop_period:
        The control period [s] (1 ms); a tick later than
        ``deadline_periods × loop_period`` after the previous one is a missed
        deadline.
    deadline_periods:
        See ``loop_period`` (1.5).
    wall_deadline:
        Wall-clock budget between two ticks [s] for real-time loops (checked
        only when the supervisor has a ``clock``); None = not checked.
    max_overruns:
        Consecutive missed deadlines that trip SAFE_STOP (3).
    max_lateness:
        How far a paced (real-time) loop may fall behind the wall clock [s]
        before it is stopped with a FAULT (``deadline-overrun``): a tick's
        lateness is the wall time since the first tick minus its loop time
        (checked only with a ``clock``); None = not checked.  Live
        teleoperation uses 0.1 s (the sensor reference's knot history covers
        0.135 s).
    stop_time:
        Duration of the SAFE_STOP deceleration [s] (0.1).
    hold_stiffness, hold_damping:
        Gains of the hold controller [N/m], [N s/m] (20 000, 400; below the
        ≈ 2 500 N s/m at which a 1 kHz leg loop goes unstable).
    policy:
        ``"refuse"`` (hold the last valid reference) or ``"clamp"`` (bisect
        back towards it) for an invalid reference.
    auto_resume:
        Leave HOLD by itself when the stream returns with a reference within
        one step of the held pose (before ``hold_timeout``); never from
        SAFE_STOP or FAULT.
    """

    workspace: WorkspaceLimits | None = None
    max_leg_speed: float | None = None
    max_leg_acceleration: float = 100.0
    max_force: float | None = None
    force_saturation_time: float = 5e-3
    max_leg_step: float = 1e-3
    max_translation_step: float = 1e-3
    max_rotation_step: float = 0.01
    consistency_tolerance: float = 1e-6
    max_gain_norm: float | None = None
    following_error: float = 8e-3
    following_lookahead: float = 0.05
    following_time: float = 5e-3
    rate_following_error: float | None = 0.03
    rate_following_time: float = 0.015
    force_tracking_tolerance: float = 3.0
    force_tracking_fraction: float = 0.1
    force_tracking_time: float = 5e-3
    stream_period: float = 0.01
    stale_periods: float = 2.5
    hold_timeout: float = 0.5
    loop_period: float = 1e-3
    deadline_periods: float = 1.5
    wall_deadline: float | None = None
    max_overruns: int = 3
    max_lateness: float | None = None
    stop_time: float = 0.1
    hold_stiffness: float = 20_000.0
    hold_damping: float = 400.0
    policy: Literal["refuse", "clamp"] = "refuse"
    auto_resume: bool = True

    def __post_init__(self) -> None:
        if self.workspace is not None and not isinstance(self.workspace, WorkspaceLimits):
            raise InputError(f"SafetyLimits.workspace must be a WorkspaceLimits or None, got "
                             f"{type(self.workspace).__name__}")
        for name, unit in (("max_leg_speed", "m/s"), ("max_force", "N"),
                           ("max_gain_norm", "gain units"), ("wall_deadline", "s"),
                           ("rate_following_error", "m/s"), ("max_lateness", "s")):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _pos(getattr(self, name), name, unit))
        for name, unit in (("max_leg_acceleration", "m/s^2"), ("force_saturation_time", "s"),
                           ("max_leg_step", "m"), ("max_translation_step", "m"),
                           ("max_rotation_step", "rad"), ("consistency_tolerance", "m"),
                           ("following_error", "m"), ("following_time", "s"),
                           ("rate_following_time", "s"),
                           ("force_tracking_tolerance", "N"), ("force_tracking_time", "s"),
                           ("stream_period", "s"), ("hold_timeout", "s"),
                           ("loop_period", "s"), ("stop_time", "s"),
                           ("hold_stiffness", "N/m")):
            object.__setattr__(self, name, _pos(getattr(self, name), name, unit))
        for name, unit in (("following_lookahead", "s"), ("force_tracking_fraction", "-"),
                           ("hold_damping", "N s/m")):
            object.__setattr__(self, name, _pos(getattr(self, name), name, unit,
                                                allow_zero=True))
        sp = float(self.stale_periods)
        if not (math.isfinite(sp) and 1.0 < sp <= 3.0):
            raise InputError(f"SafetyLimits.stale_periods must be in (1, 3] so that a silent "
                             f"stream is held within 3 periods, got {self.stale_periods}")
        object.__setattr__(self, "stale_periods", sp)
        dp = float(self.deadline_periods)
        if not (math.isfinite(dp) and dp > 1.0):
            raise InputError(f"SafetyLimits.deadline_periods must be > 1, got "
                             f"{self.deadline_periods}")
        object.__setattr__(self, "deadline_periods", dp)
        if isinstance(self.max_overruns, bool) or not isinstance(self.max_overruns,
                                                                 int | np.integer) \
                or self.max_overruns < 1:
            raise InputError(f"SafetyLimits.max_overruns must be an integer >= 1, got "
                             f"{self.max_overruns!r}")
        if self.policy not in ("refuse", "clamp"):
            raise InputError(f"SafetyLimits.policy must be 'refuse' or 'clamp', got "
                             f"{self.policy!r}")
        # The hold controller must be stable at the loop rate: K_D Δt / m < 2
        # with m ≳ 1.3 kg of leg-space effective mass (docs/derivations_control.md: ≈ 2.5 N s/mm
        # at 1 kHz for the legs of the default design).
        kd_max = 2.0 * 1.3 / self.loop_period
        if self.hold_damping >= kd_max:
            raise InputError(f"SafetyLimits.hold_damping {self.hold_damping} N s/m is at or "
                             f"above {kd_max:.0f} N s/m, where a leg loop at "
                             f"{1 / self.loop_period:.0f} Hz goes unstable; lower it")

    def check_within(self, design: PlatformDesign) -> None:
        """Raise :class:`InputError` if a limit is looser than the design's (design ⊇ user)."""
        if self.workspace is not None:
            self.workspace.check_within(design)
        if self.max_leg_speed is not None and self.max_leg_speed > design.actuator.speed:
            raise InputError(f"SafetyLimits.max_leg_speed {self.max_leg_speed} m/s exceeds the "
                             f"design's actuator speed {design.actuator.speed} m/s; a user "
                             "limit may only be tighter")
        if self.max_force is not None and self.max_force > design.actuator.force:
            raise InputError(f"SafetyLimits.max_force {self.max_force} N exceeds the design's "
                             f"actuator force {design.actuator.force} N; a user limit may only "
                             "be tighter")

    def replace(self, **changes: Any) -> SafetyLimits:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_json_dict(self, design: PlatformDesign | None = None) -> dict[str, Any]:
        """Plain-JSON form; with ``design`` the design's values fill the Nones."""
        d: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if name == "workspace":
                ws = v if v is not None else (WorkspaceLimits.from_design(design)
                                              if design is not None else None)
                d[name] = None if ws is None else ws.to_json_dict()
            else:
                d[name] = v
        if design is not None:
            d["max_leg_speed"] = self.leg_speed(design)
            d["max_force"] = self.force(design)
        out: dict[str, Any] = _json_value(d)
        return out

    def leg_speed(self, design: PlatformDesign) -> float:
        """The effective leg speed limit [m/s]."""
        return design.actuator.speed if self.max_leg_speed is None else self.max_leg_speed

    def force(self, design: PlatformDesign) -> float:
        """The effective force limit [N]."""
        return design.actuator.force if self.max_force is None else self.max_force


# ====================================================================== kernels

#: Per-tick check codes of :func:`_screen_kernel` (see :class:`TickCheck`).
_CHECK_NAMES = ("ok", "non_finite", "stroke_min", "stroke_max", "inconsistent", "speed",
                "acceleration", "leg_step", "translation_step", "rotation_step")


@kernel
def _screen_kernel(lengths: Array, rates: Array, accs: Array, pose: Array, twist: Array,
                   twist_dot: Array, last_pose: Array, last_lengths: Array, trusted: Array,
                   b: Array, p: Array, par: Array, out: Array) -> int:
    """The cheap per-tick checks of one reference; returns a code (``_CHECK_NAMES``).

    ``par = [l_min, l_max, v_max, a_max, leg_step, trans_step, rot_step, tol, n]``
    (steps are multiplied by ``n``).  ``out = [value, limit, leg, trusted]``;
    ``trusted`` is 1 if ``pose`` equals ``trusted`` bit for bit (a row of the
    validated batch).
    """
    out[0] = 0.0
    out[1] = 0.0
    out[2] = -1.0
    out[3] = 0.0
    for i in range(6):
        if not (math.isfinite(lengths[i]) and math.isfinite(rates[i])
                and math.isfinite(accs[i]) and math.isfinite(pose[i])
                and math.isfinite(twist[i]) and math.isfinite(twist_dot[i])):
            out[2] = i
            return 1
    n = par[8]
    for i in range(6):
        if lengths[i] < par[0]:
            out[0], out[1], out[2] = lengths[i], par[0], i
            return 2
        if lengths[i] > par[1]:
            out[0], out[1], out[2] = lengths[i], par[1], i
            return 3
    R = np.empty((3, 3))
    r = np.empty((6, 3))
    nn = np.empty((6, 3))
    ik = np.empty(6)
    legs_into(pose, b, p, R, r, nn, ik)
    for i in range(6):
        d = abs(ik[i] - lengths[i])
        if not d <= par[7]:
            out[0], out[1], out[2] = d, par[7], i
            return 4
    for i in range(6):
        if abs(rates[i]) > par[2]:
            out[0], out[1], out[2] = rates[i], par[2], i
            return 5
    for i in range(6):
        if abs(accs[i]) > par[3]:
            out[0], out[1], out[2] = accs[i], par[3], i
            return 6
    for i in range(6):
        d = abs(lengths[i] - last_lengths[i])
        if d > par[4] * n:
            out[0], out[1], out[2] = d, par[4] * n, i
            return 7
    dx = pose[0] - last_pose[0]
    dy = pose[1] - last_pose[1]
    dz = pose[2] - last_pose[2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > par[5] * n:
        out[0], out[1] = dist, par[5] * n
        return 8
    # geodesic angle of R_lastᵀ R: atan2 of the skew part, accurate near 0
    Rl = np.empty((3, 3))
    rotation_into(last_pose[3], last_pose[4], last_pose[5], Rl)
    Q = np.zeros((3, 3))
    for a in range(3):
        for c in range(3):
            s = 0.0
            for k in range(3):
                s += Rl[k, a] * R[k, c]
            Q[a, c] = s
    sx = Q[2, 1] - Q[1, 2]
    sy = Q[0, 2] - Q[2, 0]
    sz = Q[1, 0] - Q[0, 1]
    ang = math.atan2(0.5 * math.sqrt(sx * sx + sy * sy + sz * sz),
                     0.5 * (Q[0, 0] + Q[1, 1] + Q[2, 2] - 1.0))
    if ang > par[6] * n:
        out[0], out[1] = ang, par[6] * n
        return 9
    same = 1.0
    for i in range(6):
        if pose[i] != trusted[i]:
            same = 0.0
    out[3] = same
    return 0


@kernel
def _screen_batch(L: Array, Ld: Array, Ldd: Array, P: Array, T: Array, D: Array,
                  pose0: Array, len0: Array, b: Array, p: Array, par: Array,
                  out: Array) -> int:
    """:func:`_screen_kernel` along a trajectory (each row against the one before,
    row 0 against ``pose0``/``len0``); returns the first failing code, its row in
    ``out[4]`` (every row counts as trusted: it was checked in full before)."""
    last_pose = pose0
    last_len = len0
    for k in range(P.shape[0]):
        code = _screen_kernel(L[k], Ld[k], Ldd[k], P[k], T[k], D[k], last_pose, last_len,
                              P[k], b, p, par, out)
        if code != 0:
            out[4] = k
            return code
        last_pose = P[k]
        last_len = L[k]
    out[4] = -1.0
    return 0


@kernel
def _monitor_kernel(lengths: Array, rates: Array, pose: Array, twist: Array, applied: Array,
                    lengths_d: Array, rates_d: Array, tau: float, out: Array) -> int:
    """Measurement finiteness and the following error of one tick.

    Returns -2 if a measured value is not finite, else the worst leg of
    ``max(|e|, |e + τ ė|)`` (``out[0]``; ``out[1] = e`` of that leg) with
    ``e = l − l_d``, ``ė = l̇ − l̇_d``.  ``out[2]`` is the worst rate lag
    ``min(|l̇_d|, sgn(l̇_d)(l̇_d − l̇))`` (the commanded leg speed not delivered),
    ``out[3]`` its leg, ``out[4], out[5]`` that leg's ``l̇_d`` and ``l̇``.
    """
    for i in range(6):
        if not (math.isfinite(lengths[i]) and math.isfinite(rates[i])
                and math.isfinite(pose[i]) and math.isfinite(twist[i])
                and math.isfinite(applied[i])):
            return -2
    worst = -1.0
    leg = 0
    lag_worst = -math.inf
    for i in range(6):
        e = lengths[i] - lengths_d[i]
        ed = rates[i] - rates_d[i]
        m = max(abs(e), abs(e + tau * ed))
        if not m <= worst:
            worst, leg = m, i
            out[1] = e
        vd = rates_d[i]
        lag = min(abs(vd), -ed if vd > 0.0 else (ed if vd < 0.0 else 0.0))
        if lag > lag_worst:
            lag_worst = lag
            out[3] = i
            out[4] = vd
            out[5] = rates[i]
    out[0] = worst
    out[2] = lag_worst
    return leg


@kernel
def _force_kernel(forces: Array, limit: float, sent: Array, applied: Array, tol: float,
                  frac: float, have_sent: bool, out: Array) -> int:
    """Flags: bit 0 a force is non-finite, bit 1 a force exceeds ``limit``, bit 2 an
    applied force differs from the one sent.  ``out = [saturated leg, mismatch leg,
    mismatch N]``."""
    flags = 0
    out[0] = -1.0
    out[1] = -1.0
    out[2] = 0.0
    for i in range(6):
        f = forces[i]
        if not math.isfinite(f):
            flags |= 1
        elif abs(f) > limit:
            flags |= 2
            out[0] = i
    if have_sent:
        worst = 0.0
        for i in range(6):
            d = abs(applied[i] - sent[i])
            if not math.isfinite(d):
                d = math.inf
            if d > tol + frac * abs(sent[i]) and d > worst:
                worst = d
                out[1] = i
        if worst > 0.0:
            flags |= 4
            out[2] = worst
    return flags


@kernel
def _state_kernel(a: Array, check_norm: bool, bound: float, out: Array) -> int:
    """0 ok, 1 a value is not finite, 2 a row's norm exceeds ``bound``
    (``out = [row, norm]``)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return 1
    if check_norm:
        for i in range(a.shape[0]):
            sq = 0.0
            for j in range(a.shape[1]):
                sq += a[i, j] * a[i, j]
            nrm = math.sqrt(sq)
            if nrm > bound:
                out[0] = i
                out[1] = nrm
                return 2
    return 0


@kernel
def _reference_pass(lengths: Array, rates: Array, pose: Array, twist: Array, applied: Array,
                    ref_lengths: Array, ref_rates: Array, ref_accs: Array, ref_pose: Array,
                    ref_twist: Array, ref_twist_dot: Array, last_pose: Array,
                    last_lengths: Array, trusted: Array, b: Array, p: Array, par: Array,
                    tau: float, mout: Array, sout: Array) -> int:
    """The RUNNING tick's reference checks in one compiled pass: the measurement
    and following-error monitor (:func:`_monitor_kernel` into ``mout``) and the
    cheap screen of the reference (:func:`_screen_kernel` into ``sout``).

    Returns -2 if the measurement is not finite, else the screen's code (0 =
    the reference passes).  Pure: the supervisor applies the outcome.
    """
    leg = _monitor_kernel(lengths, rates, pose, twist, applied, ref_lengths, ref_rates, tau,
                          mout)
    if leg == -2:
        return -2
    sout[4] = leg
    return _screen_kernel(ref_lengths, ref_rates, ref_accs, ref_pose, ref_twist,
                          ref_twist_dot, last_pose, last_lengths, trusted, b, p, par, sout)


@kernel
def _forces_pass(forces: Array, limit: float, sent: Array, applied: Array, tol: float,
                 frac: float, gains: Array, bound: float, out: Array) -> int:
    """The RUNNING tick's force checks in one compiled pass: the controller's gains
    (:func:`_state_kernel`: finite, row norms ≤ ``bound``) and the forces
    (:func:`_force_kernel`).  Returns 0 when everything passes, else -1 (the
    caller takes the general path, which names what failed)."""
    if gains.shape[0] and _state_kernel(gains, True, bound, out) != 0:
        return -1
    if _force_kernel(forces, limit, sent, applied, tol, frac, True, out) != 0:
        return -1
    return 0


@kernel
def _hold_kernel(lengths_d: Array, rates_d: Array, ff: Array, lengths: Array, rates: Array,
                 kp: float, kd: float, limit: float, out: Array) -> bool:
    """``F = F_ff + K_P (l_d − l) + K_D (l̇_d − l̇)`` clipped to ±limit; without a
    finite measurement ``F = F_ff`` (returns False)."""
    finite = True
    for i in range(6):
        if not (math.isfinite(lengths[i]) and math.isfinite(rates[i])):
            finite = False
    for i in range(6):
        f = ff[i]
        if finite:
            f += kp * (lengths_d[i] - lengths[i]) + kd * (rates_d[i] - rates[i])
        if f > limit:
            f = limit
        elif f < -limit:
            f = -limit
        out[i] = f
    return finite


# ====================================================================== hold controller


class HoldController:
    """The supervisor's own conservative leg controller (HOLD, SAFE_STOP, FAULT).

    ``F = F_ff + K_P (l_d − l) + K_D (l̇_d − l̇)``, clipped to ±``force_limit``,
    with ``F_ff`` the inverse dynamics of the reference state
    (:func:`stewart.dynamics.inverse_dynamics`: gravity, inertia, friction of
    the two-part legs, paper eqs. 1–7 corrected).  Fixed gains, no integrator
    (nothing to wind up against a jammed leg).  Without a finite measurement
    only ``F_ff`` is applied (gravity compensation, open loop).

    Parameters
    ----------
    stiffness: ``K_P`` [N/m].
    damping: ``K_D`` [N s/m].
    force_limit: [N].
    """

    def __init__(self, *, stiffness: float, damping: float, force_limit: float) -> None:
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.force_limit = float(force_limit)
        self._nan = np.full(6, np.nan)

    def forces(self, measurement: Measurement | None, reference: LegReference,
               feedforward: Array) -> Array:
        """Leg forces [N], (6,), for ``reference`` with model ``feedforward`` [N]."""
        out = np.empty(6)
        nan = self._nan
        lengths = nan if measurement is None else measurement.leg_lengths
        rates = nan if measurement is None else measurement.leg_rates
        _hold_kernel(reference.lengths, reference.rates, feedforward, lengths, rates,
                     self.stiffness, self.damping, self.force_limit, out)
        return out


# ====================================================================== plans


@dataclass
class _Plan:
    """What the hold controller tracks: a table at the loop period from ``t0``."""

    t0: float
    period: float
    pose: Array
    twist: Array
    twist_dot: Array
    lengths: Array
    rates: Array
    accelerations: Array
    feedforward: Array

    @property
    def duration(self) -> float:
        return (self.pose.shape[0] - 1) * self.period

    def index(self, t: float) -> int:
        x = (t - self.t0) / self.period
        if not math.isfinite(x):
            return self.pose.shape[0] - 1
        k = int(round(x))
        return min(max(k, 0), self.pose.shape[0] - 1)

    def at_rest(self, t: float) -> bool:
        return t - self.t0 >= self.duration - 1e-12

    def reference(self, k: int) -> LegReference:
        return LegReference(lengths=self.lengths[k], rates=self.rates[k],
                            accelerations=self.accelerations[k], pose=self.pose[k],
                            twist=self.twist[k], twist_dot=self.twist_dot[k])

    @property
    def final_pose(self) -> Array:
        return self.pose[-1]


@dataclass(frozen=True)
class TickCheck:
    """Result of :meth:`Supervisor.check_reference` (the per-tick screen).

    ok: the reference may reach the controller unchanged; check: name of the
    first failed check (``"ok"``, a per-tick check, or ``"workspace:<constraint>"``);
    value, limit: the offending value and its limit (SI; for a workspace
    constraint the margin, negative outside, and 0); leg: the leg (−1 if
    none); :attr:`message`: human text (built only when asked for).
    """

    ok: bool
    check: str
    value: float
    limit: float
    leg: int
    text: str = ""
    detail: Any = None

    @property
    def message(self) -> str:
        """What failed, with the value, the limit and what to do."""
        return self.detail.reason() if self.detail is not None else self.text


_OK = TickCheck(ok=True, check="ok", value=0.0, limit=0.0, leg=-1, text="ok")


# ====================================================================== supervisor


class Supervisor:
    """The safety supervisor (module docstring): implements the hook protocol of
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
        self.on_event = on_event
        self._clock = clock
        self._lock = threading.RLock()
        self.events: list[SafetyEvent] = []
        self.counters: dict[str, int] = {}
        self._state = SafetyState.DISARMED
        self._estop = False
        self._controller_bound = math.inf
        if controller is not None:
            self.watch_controller(controller)
        self._stream: Any = None
        if stream is not None:
            self.watch_stream(stream)
        self._limits = SafetyLimits()
        self._install_limits(limits if limits is not None else SafetyLimits())
        # run state
        self._t: float | None = None
        self._wall: float | None = None
        self._lateness_anchor: float | None = None  # wall time of loop time 0 [s]
        self._late_reported = False
        self._overruns = 0
        self._wall_overruns = 0
        self._meas: Measurement | None = None
        self._last_finite_meas: Measurement | None = None
        self._mode: Literal["none", "batch", "live"] = "none"
        self._batch_pose: Array | None = None
        self._batch_t0 = 0.0
        self._need_start = True
        self._armed_at = -math.inf
        self._last_ok: LegReference | None = None
        self._since_ok = 1
        self._out: LegReference | None = None
        self._plan: _Plan | None = None
        self._plan_at_rest_logged = False
        self._hold_since = 0.0
        self._active: set[Reason] = set()
        self._fe_since: float | None = None
        self._re_since: float | None = None
        self._ft_since: float | None = None
        self._sat_since: float | None = None
        self._sent: Array | None = None
        self._checked_pose = np.full(6, np.nan)
        self._nan6 = np.full(6, np.nan)
        self._info = np.zeros(5)
        self._fout = np.zeros(3)
        self._mout = np.zeros(6)
        self._zero6 = np.zeros(6)
        self._no_gains = np.zeros((0, 3))

    # ------------------------------------------------------------ configuration

    def _install_limits(self, limits: SafetyLimits) -> None:
        if not isinstance(limits, SafetyLimits):
            raise InputError(f"limits must be SafetyLimits, got {type(limits).__name__}")
        limits.check_within(self.design)
        ws = limits.workspace if limits.workspace is not None \
            else WorkspaceLimits.from_design(self.design)
        self._limits = limits
        self.workspace = ws
        self._validator = PoseValidator(self.design, ws)
        self._speed = limits.leg_speed(self.design)
        self._force = limits.force(self.design)
        self._par = np.array([ws.stroke[0], ws.stroke[1], self._speed,
                              limits.max_leg_acceleration, limits.max_leg_step,
                              limits.max_translation_step, limits.max_rotation_step,
                              limits.consistency_tolerance, 1.0])
        self._checked_pose = np.full(6, np.nan)  # checked against the old limits
        self.hold_controller = HoldController(stiffness=limits.hold_stiffness,
                                              damping=limits.hold_damping,
                                              force_limit=self._force)

    @property
    def limits(self) -> SafetyLimits:
        """The limits in force."""
        return self._limits

    @property
    def state(self) -> SafetyState:
        """The current state."""
        return self._state

    @property
    def estopped(self) -> bool:
        """True while the software e-stop is latched."""
        return self._estop

    @property
    def moving(self) -> bool:
        """True while RUNNING, holding a pausable HOLD, or decelerating in a stop."""
        if self._state in (SafetyState.RUNNING, SafetyState.HOLD):
            return True
        if self._state in _STOPPED and self._plan is not None and self._t is not None:
            return not self._plan.at_rest(self._t)
        return False

    @property
    def gain_bound(self) -> float:
        """Effective bound on each leg's gain-row norm (inf = unchecked)."""
        lim = self._limits.max_gain_norm
        return lim if lim is not None else self._controller_bound

    def watch_controller(self, controller: Any) -> None:
        """Use ``controller.gain_bound`` as the gain bound (if the limits set none)."""
        bound = float(getattr(controller, "gain_bound", math.inf))
        self._controller_bound = bound if bound > 0 else math.inf

    def watch_stream(self, stream: Any) -> None:
        """Feed the watchdog from a live reference (see the class parameters)."""
        if not (callable(stream) or hasattr(stream, "last_info")
                or hasattr(getattr(stream, "reference", None), "last_info")):
            raise InputError("stream must have last_info (SensorReference), "
                             "reference.last_info (StreamReference) or be a callable "
                             "returning the time [s] of the newest real sample")
        self._stream = stream

    def screen_reference(self, t: ArrayLike, sample: ReferenceSample) -> ReferenceSample:
        """The desired poses where they enter the loop, before any kinematics.

        A trajectory (``t`` (N,), arrays (N, 6)) with a non-finite value is
        refused before motion (TRAJECTORY_REFUSED, :class:`SafetyError` naming
        the sample and its time); a non-finite live sample (``t`` scalar) puts
        the supervisor in FAULT and is replaced by the pose it holds.  A finite
        sample passes as it is (the same object).
        """
        parts: list[Array] = [np.asarray(a, dtype=np.float64)
                              for a in (sample.pose, sample.twist, sample.twist_dot)]
        if all_finite(parts[0]) and all_finite(parts[1]) and all_finite(parts[2]):
            return sample
        tt = np.asarray(t, dtype=np.float64)
        if tt.ndim == 0:
            return self._live_sample_fault(float(tt), parts)
        bad = ~np.all(np.isfinite(np.concatenate(parts, axis=-1)), axis=-1)
        k = int(np.argmax(bad.reshape(-1)))
        tk = float(tt.reshape(-1)[k])
        msg = (f"sample {k} (t = {tk:.3f} s): the reference is not finite "
               f"(pose {parts[0].reshape(-1, 6)[k].tolist()}); a non-finite reference is "
               "never executed")
        with self._lock:
            self._record(Reason.TRAJECTORY_REFUSED, self._state, msg,
                         {"sample": k, "t_s": tk, "check": "non_finite"}, force=True)
        raise SafetyError("trajectory refused before motion: " + msg)

    def _live_sample_fault(self, t: float, parts: list[Array]) -> ReferenceSample:
        """A live sample is not finite: FAULT, and the held pose instead."""
        with self._lock:
            bad = [n for n, a in zip(("pose", "twist", "twist_dot"), parts, strict=True)
                   if not all_finite(a)]
            if self._state is not SafetyState.FAULT:
                self._t = t if self._t is None or t >= self._t else self._t
                self._fault_now(Reason.NON_FINITE,
                                f"the live reference is not finite ({', '.join(bad)}) at "
                                f"t = {t:.4f} s; holding", {"fields": bad})
            ref = self._plan_reference(t)
            return ReferenceSample(pose=np.array(ref.pose), twist=np.zeros(6),
                                   twist_dot=np.zeros(6))

    @property
    def controller_active(self) -> bool:
        """True while the controller is in charge (RUNNING).

        Outside RUNNING the hold controller acts and the loop does not call the
        controller, so its state (adaptive gains, integrators) stays frozen: an
        adaptive law must not adapt against a hold reference it does not act
        on (it would, e.g., raise its D gain beyond the stability limit while
        the reference stops, and diverge when motion resumes)."""
        return self._state is SafetyState.RUNNING

    def controller_failed(self, t: float, exc: BaseException) -> None:
        """The controller raised at ``t`` [s]: FAULT (the hold controller takes
        over) instead of ending the run."""
        self.fault(f"the controller failed at t = {t:.4f} s: {exc}",
                   values={"exception": type(exc).__name__})

    def set_limits(self, limits: SafetyLimits) -> None:
        """Change the limits; only while not moving (raises :class:`SafetyError`)."""
        with self._lock:
            if self.moving:
                raise SafetyError(
                    f"limits can only change while the platform is not moving (state "
                    f"{self._state.value}); stop (estop or wait for SAFE_STOP) first")
            old = self._limits
            self._install_limits(limits)
            if self._plan is not None:
                chk = check_pose(self.design, self._plan.final_pose, self.workspace)
                if not chk.all_valid:
                    self._install_limits(old)
                    raise SafetyError("the held pose would violate the new limits: "
                                      + chk.reason() + "; the limits were not changed")
            self._record(Reason.LIMITS_CHANGED, self._state, "limits changed",
                         {"limits": limits.to_json_dict(self.design)}, force=True)

    # ------------------------------------------------------------ events

    def _now(self) -> float:
        return self._t if self._t is not None else 0.0

    def _record(self, reason: Reason, to_state: SafetyState, message: str,
                values: dict[str, Any] | None = None, *, force: bool = False,
                t: float | None = None) -> SafetyEvent | None:
        """Record an event; non-transition faults only once per reason until re-armed."""
        transition = to_state is not self._state
        if not transition and not force:
            if reason in self._active:
                return None
            self._active.add(reason)
        ev = SafetyEvent(time=self._now() if t is None else t, from_state=self._state,
                         to_state=to_state, reason=reason, message=message,
                         values=dict(values or {}))
        self.events.append(ev)
        self.counters[reason.value] = self.counters.get(reason.value, 0) + 1
        if self.on_event is not None:
            self.on_event(ev)
        return ev

    def _fire(self, trigger: Trigger, reason: Reason, message: str,
              values: dict[str, Any] | None = None) -> bool:
        """Apply ``trigger``: a transition of :data:`TRANSITIONS`, else record the
        fault once (trips and faults while stopped).  Returns True on a transition."""
        nxt = TRANSITIONS.get((self._state, trigger))
        if nxt is None:
            if trigger in (Trigger.TRIP, Trigger.FAULT, Trigger.ESTOP, Trigger.STALE,
                           Trigger.HOLD_TIMEOUT):
                self._record(reason, self._state, message, values)
                return False
            raise SafetyError(f"{trigger.value} is not allowed in state {self._state.value}")
        self._record(reason, nxt, message, values)
        if reason in self._active:
            self._active.discard(reason)
        if trigger in (Trigger.TRIP, Trigger.FAULT, Trigger.ESTOP, Trigger.HOLD_TIMEOUT):
            self._active.add(reason)
        self._state = nxt
        return True

    def events_to_json(self, path: str | Path) -> Path:
        """Write the event log as JSON to ``path``."""
        return events_to_json(self.events, path)

    def summary(self) -> dict[str, Any]:
        """State, counters and the first fault (JSON-friendly)."""
        first = next((e for e in self.events if e.is_fault), None)
        return {"state": self._state.value, "estopped": self._estop,
                "n_events": len(self.events), "counters": dict(self.counters),
                "first_fault": None if first is None else first.to_dict(),
                "limits": self._limits.to_json_dict(self.design)}

    # ------------------------------------------------------------ operator actions

    def arm(self) -> None:
        """Allow motion (explicit operator action).

        From DISARMED, or from SAFE_STOP/FAULT once at rest and with the e-stop
        released.  Motion then needs a fresh reference: a new :meth:`start` for
        a trajectory, or a stream sample newer than this call.
        """
        with self._lock:
            if self._estop:
                raise SafetyError("the e-stop is latched: release_estop() first, then arm()")
            if self._state is SafetyState.ARMED:
                return
            if self._state in _STOPPED and self.moving:
                raise SafetyError(f"cannot arm while the {self._state.value} deceleration is "
                                  "still running; wait until the platform is at rest")
            if (self._state, Trigger.ARM) not in TRANSITIONS:
                raise SafetyError(f"cannot arm in state {self._state.value}")
            self._fire(Trigger.ARM, Reason.ARMED, "armed by the operator; motion needs a "
                       "fresh reference")
            self._active.clear()
            # a trajectory needs a new start(); a stream a sample newer than now
            self._need_start = self._mode != "live"
            self._armed_at = self._now()
            self._fe_since = self._re_since = self._ft_since = self._sat_since = None
            self._overruns = self._wall_overruns = 0

    def disarm(self) -> None:
        """ARMED → DISARMED."""
        with self._lock:
            self._fire(Trigger.DISARM, Reason.DISARMED, "disarmed by the operator")

    def reset(self) -> None:
        """Return to DISARMED while not moving; nothing moves (the hold stays)."""
        with self._lock:
            if self.moving:
                raise SafetyError(f"cannot reset while moving (state {self._state.value}); "
                                  "stop first")
            self._fire(Trigger.RESET, Reason.RESET, "reset by the operator; the platform "
                       "keeps its pose; arm() and a fresh reference are needed to move")
            self._active.clear()
            self._need_start = self._mode != "live"
            self._armed_at = self._now()

    def estop(self, message: str = "software e-stop") -> None:
        """Software e-stop: from every state to SAFE_STOP (FAULT stays FAULT), latched."""
        with self._lock:
            self._estop = True
            if self._state in _STOPPED:
                # already stopping or stopped: the deceleration under way is kept
                self._record(Reason.ESTOP, self._state, message + f" (already "
                             f"{self._state.value})", force=True)
                return
            if self._fire(Trigger.ESTOP, Reason.ESTOP, message):
                self._begin_stop()

    def release_estop(self) -> None:
        """Unlatch the e-stop; nothing moves (arm() and a fresh reference are needed)."""
        with self._lock:
            if self._estop:
                self._estop = False
                self._record(Reason.ESTOP_RELEASED, self._state, "e-stop released; the "
                             "platform stays stopped until arm() and a fresh reference",
                             force=True)

    def fault(self, message: str, *, reason: Reason = Reason.INTERNAL_ERROR,
              values: dict[str, Any] | None = None) -> None:
        """Enter FAULT because of an internal error found outside the supervisor."""
        with self._lock:
            if self._fire(Trigger.FAULT, reason, message, values):
                self._begin_stop()

    def record_exception(self, t: float, exc: BaseException) -> None:
        """Record an exception that ended a run (e.g. a plant divergence) as FAULT."""
        with self._lock:
            self._t = float(t) if math.isfinite(float(t)) else self._t
            from .errors import PlantDivergenceError
            reason = Reason.PLANT_ERROR if isinstance(exc, PlantDivergenceError) \
                else Reason.INTERNAL_ERROR
            self.fault(f"{type(exc).__name__}: {exc}", reason=reason,
                       values={"exception": type(exc).__name__})

    # ------------------------------------------------------------ checks

    def validate_pose(self, pose: ArrayLike) -> bool:
        """Full check of one pose (the validator of a live stream's samples)."""
        p = np.asarray(pose, dtype=np.float64)
        if p.shape != (6,):
            return False
        return self._validator(p)

    def check_reference(self, reference: LegReference,
                        previous: LegReference | None = None, *,
                        ticks: int = 1) -> TickCheck:
        """The screen a per-tick reference gets (without changing any state).

        ``previous`` is the reference of the tick before (default the last one
        accepted); ``ticks`` multiplies the step limits.  The pose is checked
        in full unless it is a row of the validated trajectory.
        """
        prev = previous if previous is not None else self._last_ok
        return self._screen(reference, prev, ticks, trusted=self._nan6)

    def _screen(self, ref: LegReference, prev: LegReference | None, ticks: int,
                trusted: Array) -> TickCheck:
        par = self._par
        par[8] = float(min(max(ticks, 1), 3))
        if prev is None:
            last_pose, last_len = ref.pose, ref.lengths
        else:
            last_pose, last_len = prev.pose, prev.lengths
        info = self._info
        try:
            code = _screen_kernel(ref.lengths, ref.rates, ref.accelerations, ref.pose,
                                  ref.twist, ref.twist_dot, last_pose, last_len, trusted,
                                  self.design.base_joints, self.design.platform_joints, par,
                                  info)
        except Exception as exc:  # noqa: BLE001 - wrong shapes/types: not a valid reference
            return TickCheck(ok=False, check="malformed", value=math.nan, limit=math.nan,
                             leg=-1, text=f"malformed reference ({exc}); arrays of "
                             "shape (6,) float64 are required")
        if code != 0:
            return self._describe_check(code, float(info[0]), float(info[1]), int(info[2]))
        if info[3] == 1.0 or bool((ref.pose == self._checked_pose).all()):
            return _OK
        # the full check in one compiled call; the result object (margins, for
        # the message) only when it fails
        if self._validator.code(ref.pose) != 0:
            chk = check_pose(self.design, ref.pose, self.workspace)
            name = REASONS[int(chk.code)]
            return TickCheck(ok=False, check=f"workspace:{name}", value=math.nan, limit=0.0,
                             leg=int(chk.leg), detail=chk)
        self._checked_pose = np.array(ref.pose, dtype=np.float64)
        return _OK

    @staticmethod
    def _describe_check(code: int, value: float, limit: float, leg: int) -> TickCheck:
        name = _CHECK_NAMES[code]
        if name == "non_finite":
            msg = (f"leg {leg}: the reference has a non-finite value (length, rate, "
                   "acceleration, pose, twist or twist_dot); check the reference source")
        elif name == "stroke_min":
            msg = (f"leg {leg} desired length {value:.4f} m is below the stroke minimum "
                   f"{limit:.4f} m")
        elif name == "stroke_max":
            msg = (f"leg {leg} desired length {value:.4f} m exceeds the stroke maximum "
                   f"{limit:.4f} m")
        elif name == "inconsistent":
            msg = (f"leg {leg} desired length differs by {value * 1e3:.4f} mm from the inverse "
                   f"kinematics of the desired pose (tolerance {limit * 1e3:.4f} mm); the "
                   "reference is corrupt")
        elif name == "speed":
            msg = (f"leg {leg} desired rate {value:.4f} m/s exceeds the speed limit "
                   f"{limit:.4f} m/s; slow the reference down")
        elif name == "acceleration":
            msg = (f"leg {leg} desired acceleration {value:.4g} m/s^2 exceeds the limit "
                   f"{limit:.4g} m/s^2; smooth the reference")
        elif name == "leg_step":
            msg = (f"leg {leg} desired length jumps {value * 1e3:.4f} mm in one tick (limit "
                   f"{limit * 1e3:.4f} mm); the reference is not continuous")
        elif name == "translation_step":
            msg = (f"desired position jumps {value * 1e3:.4f} mm in one tick (limit "
                   f"{limit * 1e3:.4f} mm); the reference is not continuous")
        else:
            msg = (f"desired orientation turns {math.degrees(value):.4f} deg in one tick "
                   f"(limit {math.degrees(limit):.4f} deg); the reference is not continuous")
        return TickCheck(ok=False, check=name, value=value, limit=limit, leg=leg, text=msg)

    # ------------------------------------------------------------ helpers

    def _rest_plan(self, pose: Array, t: float) -> _Plan:
        """Hold ``pose`` [m, rad] at rest from ``t``."""
        from .dynamics import inverse_dynamics

        P = np.array(pose, dtype=np.float64).reshape(1, 6)
        z = np.zeros((1, 6))
        try:
            ff = inverse_dynamics(self.design, P, z, z)
        except StewartError:
            ff = np.zeros((1, 6))
        return _Plan(t0=t, period=self._limits.loop_period, pose=P, twist=z.copy(),
                     twist_dot=z.copy(), lengths=inverse_kinematics(self.design, P),
                     rates=z.copy(), accelerations=z.copy(), feedforward=ff)

    def _rest_reference(self, pose: Array) -> LegReference:
        z = np.zeros(6)
        P = np.array(pose, dtype=np.float64)
        return LegReference(lengths=inverse_kinematics(self.design, P), rates=z,
                            accelerations=z.copy(), pose=P, twist=z.copy(),
                            twist_dot=z.copy())

    def _last_valid_pose(self) -> Array:
        for ref in (self._last_ok, self._out):
            if ref is not None and np.all(np.isfinite(ref.pose)):
                return np.array(ref.pose, dtype=np.float64)
        if self._plan is not None:
            return np.array(self._plan.final_pose)
        m = self._last_finite_meas
        if m is not None:
            return np.array(m.pose, dtype=np.float64)
        return np.array(self.design.home_pose, dtype=np.float64)

    def _valid_start(self, pose: Array) -> Array:
        """``pose`` if valid, else the last valid pose on the way to it."""
        if np.all(np.isfinite(pose)) and check_pose(self.design, pose, self.workspace).all_valid:
            return np.array(pose, dtype=np.float64)
        anchor = self._last_valid_pose()
        if not check_pose(self.design, anchor, self.workspace).all_valid:
            return anchor  # nothing better is known; the hold controller still holds it
        return bisect_to_valid(self.design, anchor, pose, self.workspace)

    def _begin_stop(self) -> None:
        """Plan the SAFE_STOP/FAULT deceleration from the measured state."""
        t = self._now()
        lim = self._limits
        # without a finite measurement now, the last finite one (one tick old) is
        # the best estimate of the motion to stop; the hold controller then
        # applies the plan's inverse dynamics open loop
        meas = self._meas if self._meas is not None else self._last_finite_meas
        measured_ok = meas is not None and all_finite(meas.pose) and all_finite(meas.twist)
        if measured_ok:
            assert meas is not None
            start = self._valid_start(np.asarray(meas.pose, dtype=np.float64))
            try:
                rates = euler_rates_from_omega(start[3:], np.asarray(meas.twist[3:]))
                qdot = np.concatenate([np.asarray(meas.twist[:3]), rates])
            except (SingularityError, InputError):
                qdot = np.zeros(6)
            if not np.array_equal(start, meas.pose):
                qdot = np.zeros(6)  # the measured pose was invalid: stop where it was valid
        else:
            start = self._last_valid_pose()
            qdot = np.zeros(6)
        T = lim.stop_time
        delta = qdot * (0.5 * T)  # distance of a linear velocity ramp v0 → 0 over T
        if np.any(delta != 0.0) and check_pose(self.design, start, self.workspace).all_valid:
            end = bisect_to_valid(self.design, start, start + delta, self.workspace)
            delta = end - start
        n = int(math.ceil(T / lim.loop_period - 1e-9)) + 1
        u = np.minimum(np.arange(n) * lim.loop_period / T, 1.0)[:, None]
        # g(u) = 2u − u²: g(0) = 0, g'(0) = 2 (initial velocity = 2 δ / T), g(1) = 1, g'(1) = 0
        pose = start + delta * (2.0 * u - u * u)
        d1 = delta * (2.0 - 2.0 * u) / T
        d2 = np.where(u < 1.0, -2.0, 0.0) * delta / (T * T)
        try:
            twist, twist_dot = twist_from_pose_derivatives(pose, d1, d2)
            lengths = inverse_kinematics(self.design, pose)
            rates = leg_rates(self.design, pose, twist)
            accs = leg_accelerations(self.design, pose, twist, twist_dot)
        except StewartError:
            self._plan = self._rest_plan(start, t)
            return
        from .dynamics import inverse_dynamics
        try:
            ff = inverse_dynamics(self.design, pose, twist, twist_dot)
        except StewartError:
            ff = np.zeros_like(pose)
        self._plan = _Plan(t0=t, period=lim.loop_period, pose=pose, twist=twist,
                           twist_dot=twist_dot, lengths=lengths, rates=rates,
                           accelerations=accs, feedforward=ff)
        self._plan_at_rest_logged = False

    def _begin_hold(self, pose: Array) -> None:
        self._plan = self._rest_plan(pose, self._now())
        self._hold_since = self._now()

    def _plan_reference(self, t: float) -> LegReference:
        plan = self._plan
        if plan is None:
            plan = self._plan = self._rest_plan(self._last_valid_pose(), t)
        k = plan.index(t)
        if self._state in _STOPPED and not self._plan_at_rest_logged and plan.at_rest(t):
            self._plan_at_rest_logged = True
            self._record(Reason.STOPPED, self._state,
                         f"at rest after {t - plan.t0:.3f} s; holding pose "
                         f"{np.round(plan.final_pose, 5).tolist()} [m, rad]; arm() and a "
                         "fresh reference are needed to move",
                         {"pose_m_rad": plan.final_pose, "stop_duration_s": t - plan.t0},
                         force=True)
        return plan.reference(k)

    def _trip(self, reason: Reason, message: str, values: dict[str, Any] | None = None) -> None:
        if self._fire(Trigger.TRIP, reason, message, values):
            self._begin_stop()

    def _fault_now(self, reason: Reason, message: str,
                   values: dict[str, Any] | None = None) -> None:
        if self._fire(Trigger.FAULT, reason, message, values):
            self._begin_stop()

    def _stream_last(self) -> float | None:
        src = self._stream
        if src is None:
            return None
        if callable(src) and not hasattr(src, "last_info") and not hasattr(src, "reference"):
            v = src()
            return None if v is None else float(v)
        info = getattr(src, "last_info", None)
        if info is None:
            inner = getattr(src, "reference", None)
            info = getattr(inner, "last_info", None)
        if info is None:
            return None
        return float(info.tau_s - info.age_s)

    # ------------------------------------------------------------ hook protocol

    def start(self, t0: float, measurement: Measurement,
              reference_batch: ReferenceSample) -> None:
        """Check the whole reference before motion (validate before move).

        ``reference_batch``: the precomputed trajectory, one row per control
        tick from ``t0`` (pose, twist, twist_dot (N, 6)), or one sample (6,)
        of a live reference.  Raises :class:`SafetyError` (and records
        TRAJECTORY_REFUSED) if anything is invalid; nothing moves then.
        """
        with self._lock:
            self._t = float(t0)
            self._wall = None
            self._lateness_anchor = None
            self._late_reported = False
            if self._estop:
                raise SafetyError("the e-stop is latched: release_estop() and arm() first")
            if self._state is not SafetyState.ARMED:
                raise SafetyError(f"the supervisor is {self._state.value}, not ARMED: call "
                                  "arm() (an explicit operator action) before starting")
            self._meas = measurement
            meas_arrays = (measurement.pose, measurement.twist, measurement.leg_lengths,
                           measurement.leg_rates)
            if not all(all_finite(np.asarray(a, dtype=np.float64)) for a in meas_arrays):
                self._fault_now(Reason.NON_FINITE, "the measurement before start is not "
                                "finite; the plant or its sensors are broken")
                raise SafetyError("refused to start: the measurement is not finite")
            self._last_finite_meas = measurement
            here = np.array(measurement.pose, dtype=np.float64)
            chk = check_pose(self.design, here, self.workspace)
            if not chk.all_valid:
                msg = "the platform is outside the limits before start: " + chk.reason()
                self._record(Reason.TRAJECTORY_REFUSED, self._state, msg, force=True)
                raise SafetyError("refused to start: " + msg)
            here_ref = self._rest_reference(here)
            # copies: what was validated must be what is compared against later
            pose = np.array(reference_batch.pose, dtype=np.float64)
            twist = np.array(reference_batch.twist, dtype=np.float64)
            twist_dot = np.array(reference_batch.twist_dot, dtype=np.float64)
            shapes = (pose.shape, twist.shape, twist_dot.shape)
            if pose.ndim not in (1, 2) or any(sh != pose.shape or sh[-1:] != (6,)
                                               for sh in shapes):
                msg = (f"the reference must be pose, twist and twist_dot of one shape (6,) "
                       f"or (N, 6), got {shapes}")
                self._record(Reason.TRAJECTORY_REFUSED, self._state, msg, force=True)
                raise SafetyError("trajectory refused before motion: " + msg)
            live = pose.ndim == 1
            P = pose.reshape(-1, 6)
            T = twist.reshape(-1, 6)
            D = twist_dot.reshape(-1, 6)
            problem = self._validate_batch(float(t0), P, T, D, here_ref)
            if problem is not None:
                msg, values = problem
                self._record(Reason.TRAJECTORY_REFUSED, self._state, msg, values, force=True)
                raise SafetyError("trajectory refused before motion: " + msg)
            self._last_ok = here_ref
            self._out = here_ref
            self._since_ok = 1
            self._sent = None
            self._fe_since = self._re_since = self._ft_since = self._sat_since = None
            self._begin_hold(here)
            if live:
                if self._stream is None:
                    raise SafetyError(
                        "a live reference needs a watchdog: give the supervisor the live "
                        "reference (Supervisor(..., stream=ref) or watch_stream(ref))")
                self._mode = "live"
                self._batch_pose = None
                self._need_start = False
                self._record(Reason.WAITING, self._state, "live reference checked; waiting "
                             "for fresh stream samples", force=True)
                return
            self._mode = "batch"
            P.setflags(write=False)
            self._batch_pose = P
            self._batch_t0 = float(t0)
            self._need_start = False
            self._fire(Trigger.START, Reason.STARTED,
                       f"trajectory of {P.shape[0]} samples checked in full; motion starts",
                       {"n_samples": int(P.shape[0])})

    def _validate_batch(self, t0: float, P: Array, T: Array, D: Array,
                        here: LegReference) -> tuple[str, dict[str, Any]] | None:
        dt = self._limits.loop_period

        def when(k: int) -> str:
            return f"sample {k} (t = {t0 + k * dt:.3f} s)"

        if not (P.shape == T.shape == D.shape and P.shape[0] >= 1):
            return (f"pose, twist and twist_dot must have the same shape (N, 6), got "
                    f"{P.shape}, {T.shape}, {D.shape}", {})
        for name, arr in (("pose", P), ("twist", T), ("twist_dot", D)):
            if not all_finite(arr):
                k = int(np.argmax(~np.all(np.isfinite(arr), axis=1)))
                return (f"{when(k)}: {name} is not finite ({arr[k].tolist()}); a non-finite "
                        "reference is never executed",
                        {"sample": k, "t_s": t0 + k * dt, "check": "non_finite"})
        chk = check_pose(self.design, P, self.workspace)
        if not chk.all_valid:
            k = int(np.argmax(~chk.valid))
            return (f"{when(k)}: {chk.reason(k)}",
                    {"sample": k, "t_s": t0 + k * dt, "check": f"workspace:{chk.reasons[k]}"})
        lengths = inverse_kinematics(self.design, P)
        rates = leg_rates(self.design, P, T)
        accs = leg_accelerations(self.design, P, T, D)
        par = self._par
        par[8] = 1.0
        info = self._info
        code = _screen_batch(lengths, rates, accs, P, T, D, here.pose, here.lengths,
                             self.design.base_joints, self.design.platform_joints, par, info)
        if code != 0:
            k = int(info[4])
            res = self._describe_check(code, float(info[0]), float(info[1]), int(info[2]))
            return (f"{when(k)}: {res.message}",
                    {"sample": k, "t_s": t0 + k * dt, "check": res.check,
                     "value": res.value, "limit": res.limit, "leg": res.leg})
        from .dynamics import inverse_dynamics
        try:
            F = inverse_dynamics(self.design, P, T, D)
        except StewartError as exc:
            return (f"the inverse dynamics along the trajectory failed: {exc}", {})
        over = np.abs(F) > self._force
        if np.any(over):
            k, leg = (int(v) for v in np.argwhere(over)[0])
            return (f"{when(k)}: leg {leg} needs {F[k, leg]:.1f} N (inverse dynamics), beyond "
                    f"the force limit {self._force:.1f} N; slow the trajectory down",
                    {"sample": k, "t_s": t0 + k * dt, "check": "force", "leg": leg,
                     "value": float(F[k, leg]), "limit": self._force})
        return None

    def filter_reference(self, t: float, measurement: Measurement,
                         reference: LegReference) -> LegReference:
        """The reference the controller gets this tick (the hook of the loop).

        RUNNING: ``reference`` itself if it passes the screen, else the
        refused/clamped replacement; otherwise the hold/stop reference.
        """
        with self._lock:
            tf = self._finite_time(t)
            if self._state is SafetyState.RUNNING:
                out = self._running_fast(tf, measurement, reference)
                if out is not None:
                    return out
            return self._filter_reference(tf, measurement, reference)

    def _running_fast(self, t: float, meas: Measurement, ref: LegReference
                      ) -> LegReference | None:
        """RUNNING, and every check passes: the general path's outcome with one
        compiled pass (docs/performance.md, "safety supervisor").  Returns None —
        before any state changes — when something does not pass, and the general
        path then decides (and names it)."""
        lim = self._limits
        par = self._par
        par[8] = float(min(max(self._since_ok, 1), 3))
        last = self._last_ok
        last_pose, last_len = (ref.pose, ref.lengths) if last is None else \
            (last.pose, last.lengths)
        try:
            code = _reference_pass(meas.leg_lengths, meas.leg_rates, meas.pose, meas.twist,
                                   meas.actuator_forces, ref.lengths, ref.rates,
                                   ref.accelerations, ref.pose, ref.twist, ref.twist_dot,
                                   last_pose, last_len, self._trusted_row(t),
                                   self.design.base_joints, self.design.platform_joints, par,
                                   lim.following_lookahead, self._mout, self._info)
        except Exception:  # noqa: BLE001 - malformed arrays: the general path names them
            return None
        if code != 0:
            return None
        if self._mode == "live":
            last_t = self._stream_last()
            if last_t is None or t - last_t > lim.stale_periods * lim.stream_period:
                return None
        fresh_pose = self._info[3] != 1.0 and not bool((ref.pose == self._checked_pose).all())
        if fresh_pose and self._validator.code(ref.pose) != 0:
            return None
        # everything passed: the general path's side effects, in its order
        self._meas = meas
        self._last_finite_meas = meas
        self._tick_time(t)
        if self._state is not SafetyState.RUNNING:  # the tick interval tripped
            out = self._plan_reference(t)
            self._out = out
            return out
        if fresh_pose:
            self._checked_pose = np.array(ref.pose, dtype=np.float64)
        self._last_ok = ref
        self._since_ok = 1
        self._check_following(t, int(self._info[4]))
        out = self._plan_reference(t) if self._state in _STOPPED else ref
        self._out = out
        return out

    def _filter_reference(self, t: float, meas: Measurement, ref: LegReference) -> LegReference:
        fo = self._mout
        tau = self._limits.following_lookahead
        try:
            leg = _monitor_kernel(meas.leg_lengths, meas.leg_rates, meas.pose, meas.twist,
                                  meas.actuator_forces, ref.lengths, ref.rates, tau, fo)
        except Exception:  # noqa: BLE001 - malformed arrays: treat as not finite
            leg = -2
        finite = leg != -2
        self._meas = meas if finite else None  # no stop plan from a non-finite state
        if finite:
            self._last_finite_meas = meas
        self._tick_time(t)
        if not finite and self._state is not SafetyState.FAULT:
            bad = [name for name in ("leg_lengths", "leg_rates", "pose", "twist",
                                     "actuator_forces")
                   if not all_finite(np.asarray(getattr(meas, name), dtype=np.float64))]
            self._fault_now(Reason.NON_FINITE, f"the measurement is not finite ({', '.join(bad)});"
                            " holding the last valid pose with gravity compensation only",
                            {"fields": bad})
        state = self._state
        if state in _STOPPED:
            out = self._plan_reference(t)
        elif state is SafetyState.RUNNING:
            out = self._running_reference(t, ref)
        elif state is SafetyState.HOLD:
            out = self._holding_reference(t, ref)
        elif state is SafetyState.ARMED:
            out = self._armed_reference(t, ref)
        else:
            out = self._plan_reference(t)
        if self._state is not state and self._state in _STOPPED:
            out = self._plan_reference(t)
        if finite and self._state in (SafetyState.RUNNING, SafetyState.HOLD,
                                      SafetyState.ARMED):
            if out is not ref:
                leg = _monitor_kernel(meas.leg_lengths, meas.leg_rates, meas.pose, meas.twist,
                                      meas.actuator_forces, out.lengths, out.rates, tau, fo)
            self._check_following(t, leg)
            if self._state in _STOPPED:
                out = self._plan_reference(t)
        self._out = out
        return out

    def _tick_time(self, t: float) -> None:
        lim = self._limits
        if not math.isfinite(t):
            self._fault_now(Reason.NON_FINITE, f"the loop time {t} is not finite")
            return
        prev = self._t
        self._t = t
        if prev is not None and self._mode != "none":
            gap = t - prev
            if gap < 0.0:
                self._fault_now(Reason.INTERNAL_ERROR, f"the loop time went back from "
                                f"{prev:.6f} s to {t:.6f} s", {"t_prev_s": prev, "t_s": t})
            elif gap > lim.deadline_periods * lim.loop_period + 1e-12:
                self._overruns += 1
                if self._overruns >= lim.max_overruns or gap > 3.0 * lim.loop_period:
                    self._trip(Reason.DEADLINE, f"tick {gap * 1e3:.3f} ms after the previous "
                               f"one (deadline {lim.deadline_periods * lim.loop_period * 1e3:.3f}"
                               " ms); the control loop is late (or loop_period is wrong)",
                               {"interval_s": gap, "deadline_s":
                                lim.deadline_periods * lim.loop_period})
            else:
                self._overruns = 0
        if self._clock is not None and lim.max_lateness is not None:
            self._check_lateness(t, lim.max_lateness)
        if self._clock is not None and lim.wall_deadline is not None:
            now = self._clock()
            if self._wall is not None and now - self._wall > lim.wall_deadline:
                self._wall_overruns += 1
                if self._wall_overruns >= lim.max_overruns:
                    self._trip(Reason.DEADLINE, f"{self._wall_overruns} ticks in a row took "
                               f"longer than the wall-clock deadline "
                               f"{lim.wall_deadline * 1e3:.3f} ms (last "
                               f"{(now - self._wall) * 1e3:.3f} ms); the loop cannot keep "
                               "real time", {"interval_s": now - self._wall,
                                             "deadline_s": lim.wall_deadline})
            elif self._wall is not None:
                self._wall_overruns = 0
            self._wall = now

    def _check_lateness(self, t: float, limit: float) -> None:
        """FAULT once when the loop is more than ``limit`` [s] behind the wall
        clock; time 0 of the wall clock is the first tick (docs/safety.md)."""
        assert self._clock is not None
        now = self._clock()
        if self._lateness_anchor is None:
            self._lateness_anchor = now - t
            return
        late = now - self._lateness_anchor - t
        if late > limit and not self._late_reported:
            self._late_reported = True
            self._fault_now(Reason.DEADLINE,
                            f"the control loop is {late * 1e3:.1f} ms behind the wall clock "
                            f"at t = {t:.3f} s (limit {limit * 1e3:.0f} ms); the machine "
                            "cannot keep real time — stopping",
                            {"lateness_s": late, "limit_s": limit})

    def _trusted_row(self, t: float) -> Array:
        P = self._batch_pose
        if P is None:
            return self._nan6
        k = int(round((t - self._batch_t0) / self._limits.loop_period))
        return P[k] if 0 <= k < P.shape[0] else self._nan6

    def _running_reference(self, t: float, ref: LegReference) -> LegReference:
        lim = self._limits
        if self._mode == "live":
            last = self._stream_last()
            if last is None or t - last > lim.stale_periods * lim.stream_period:
                silence = math.inf if last is None else t - last
                held = self._last_valid_pose()
                if self._fire(Trigger.STALE, Reason.STREAM_STALE,
                              f"no new reference sample for {silence * 1e3:.1f} ms (limit "
                              f"{lim.stale_periods * lim.stream_period * 1e3:.1f} ms = "
                              f"{lim.stale_periods} periods); holding the last valid pose",
                              {"silence_s": silence, "last_sample_s": last,
                               "pose_m_rad": held}):
                    self._begin_hold(held)
                return self._plan_reference(t)
        res = self._screen(ref, self._last_ok, self._since_ok, self._trusted_row(t))
        if res.ok:
            self._last_ok = ref
            self._since_ok = 1
            return ref
        return self._replace(t, ref, res)

    def _replace(self, t: float, ref: LegReference, res: TickCheck) -> LegReference:
        """Refuse or clamp an invalid reference (RUNNING)."""
        if res.check in ("non_finite", "malformed"):
            self._fault_now(Reason.NON_FINITE, res.message, {"check": res.check, "leg": res.leg})
            return self._plan_reference(t)
        self.counters["refused_ticks"] = self.counters.get("refused_ticks", 0) + 1
        last = self._last_ok if self._last_ok is not None else self._rest_reference(
            self._last_valid_pose())

        def values() -> dict[str, Any]:
            value = res.value
            if res.detail is not None:  # the margin of the violated constraint
                value = float(res.detail.margins[res.check.split(":", 1)[1]])
            return {"check": res.check, "value": value, "limit": res.limit,
                    "leg": res.leg, "pose_requested_m_rad": np.array(ref.pose)}

        if self._limits.policy == "clamp":
            out = self._clamp(last, np.asarray(ref.pose, dtype=np.float64))
            if out is not None:
                if Reason.REFERENCE_CLAMPED not in self._active:  # logged once, counted always
                    self._record(Reason.REFERENCE_CLAMPED, self._state, f"{res.message}; "
                                 "replaced by the farthest valid pose towards it", values())
                self._last_ok = out
                self._since_ok = 1
                return out
        self._since_ok += 1  # the next reference may be this many ticks' steps away
        if Reason.REFERENCE_REFUSED not in self._active:
            self._record(Reason.REFERENCE_REFUSED, self._state,
                         f"{res.message}; holding the last valid reference", values())
        if np.any(last.rates != 0.0) or np.any(last.twist != 0.0):
            last = self._rest_reference(np.asarray(last.pose))
            self._last_ok = last
        return last

    def _clamp(self, last: LegReference, target: Array) -> LegReference | None:
        """The farthest pose on last → target that passes every check (itself checked)."""
        start = np.asarray(last.pose, dtype=np.float64)
        try:
            end = bisect_to_valid(self.design, start, target, self.workspace)
        except StewartError:
            return None
        delta = end - start
        alpha = 1.0
        for _ in range(40):
            cand = self._rest_reference(start + alpha * delta)
            if self._screen(cand, last, self._since_ok, self._nan6).ok:
                if check_pose(self.design, cand.pose, self.workspace).all_valid:
                    return cand
            alpha *= 0.5
        return None

    def _holding_reference(self, t: float, ref: LegReference) -> LegReference:
        lim = self._limits
        if t - self._hold_since > lim.hold_timeout:
            if self._fire(Trigger.HOLD_TIMEOUT, Reason.HOLD_TIMEOUT,
                          f"held for {t - self._hold_since:.3f} s without a usable reference "
                          f"(timeout {lim.hold_timeout:.3f} s); stopping until re-armed",
                          {"held_s": t - self._hold_since}):
                self._begin_stop()
            return self._plan_reference(t)
        hold = self._plan_reference(t)
        if lim.auto_resume and self._fresh(t):
            res = self._screen(ref, hold, 1, self._trusted_row(t))
            if res.ok:
                self._fire(Trigger.RESUME, Reason.RESUMED,
                           "the reference stream is back and continuous with the held pose; "
                           "resuming")
                self._last_ok = ref
                self._since_ok = 1
                return ref
        return hold

    def _fresh(self, t: float) -> bool:
        lim = self._limits
        if self._mode != "live":
            return self._mode == "batch" and not self._need_start
        last = self._stream_last()
        return last is not None and last > self._armed_at and \
            t - last <= lim.stale_periods * lim.stream_period

    def _armed_reference(self, t: float, ref: LegReference) -> LegReference:
        hold = self._plan_reference(t)
        if self._mode == "live" and not self._need_start and self._fresh(t):
            res = self._screen(ref, hold, 1, self._nan6)
            if res.ok:
                self._fire(Trigger.START, Reason.STARTED, "fresh stream sample continuous with "
                           "the held pose; motion starts")
                self._last_ok = ref
                self._since_ok = 1
                return ref
            self._record(Reason.WAITING, self._state, f"fresh reference not accepted yet: "
                         f"{res.message}; bring the reference to the held pose "
                         f"{np.round(hold.pose, 4).tolist()} [m, rad]", {"check": res.check})
        return hold

    def _check_following(self, t: float, leg: int) -> None:
        lim = self._limits
        fo = self._mout
        if fo[0] > lim.following_error:
            if self._fe_since is None:
                self._fe_since = t
            if t - self._fe_since >= lim.following_time - 1e-12:
                self._trip(Reason.FOLLOWING_ERROR,
                           f"leg {leg} does not follow: monitored error max(|e|, |e + τ ė|) = "
                           f"{fo[0] * 1e3:.2f} mm (e = {fo[1] * 1e3:.2f} mm) above "
                           f"{lim.following_error * 1e3:.2f} mm for "
                           f"{(t - self._fe_since) * 1e3:.1f} ms; stopping",
                           {"leg": leg, "monitored_error_m": float(fo[0]),
                            "error_m": float(fo[1]), "limit_m": lim.following_error,
                            "onset_s": self._fe_since})
        else:
            self._fe_since = None
        thr = lim.rate_following_error
        if thr is not None and self._state in (SafetyState.RUNNING, SafetyState.HOLD,
                                               SafetyState.ARMED) and fo[2] > thr:
            if self._re_since is None:
                self._re_since = t
            if t - self._re_since >= lim.rate_following_time - 1e-12:
                rl = int(fo[3])
                self._trip(Reason.RATE_FOLLOWING_ERROR,
                           f"leg {rl} does not move as commanded: it runs at "
                           f"{fo[5] * 1e3:.1f} mm/s against {fo[4] * 1e3:.1f} mm/s desired "
                           f"(lag {fo[2] * 1e3:.1f} mm/s above {thr * 1e3:.1f} mm/s for "
                           f"{(t - self._re_since) * 1e3:.1f} ms); jammed or weak? stopping",
                           {"leg": rl, "rate_error_m_s": float(fo[5] - fo[4]),
                            "rate_lag_m_s": float(fo[2]), "rate_m_s": float(fo[5]),
                            "rate_desired_m_s": float(fo[4]), "limit_m_s": thr,
                            "onset_s": self._re_since})
        else:
            self._re_since = None

    def filter_forces(self, t: float, measurement: Measurement, forces: Array,
                      controller_state: Mapping[str, Any]) -> Array:
        """The forces sent to the plant this tick [N], (6,) (the hook of the loop).

        RUNNING: the controller's forces, clipped to the force limit (the same
        array if nothing is clipped); every other state: the hold controller's.
        """
        with self._lock:
            tf = self._finite_time(t)
            if self._state is SafetyState.RUNNING:
                out = self._forces_fast(measurement, forces, controller_state)
                if out is not None:
                    return out
            return self._filter_forces(tf, measurement, forces, controller_state)

    def _forces_fast(self, meas: Measurement, forces: Array,
                     state: Mapping[str, Any]) -> Array | None:
        """RUNNING, and every force and controller-state check passes: the general
        path's outcome (the forces unchanged) with one compiled pass; None, with
        nothing changed, when something does not pass."""
        sent = self._sent
        applied = meas.actuator_forces
        if sent is None or type(forces) is not np.ndarray or forces.shape != (6,) \
                or forces.dtype != np.float64 or type(applied) is not np.ndarray \
                or applied.dtype != np.float64:
            return None
        gains = self._no_gains
        for key, value in state.items():
            if type(value) is not np.ndarray or value.dtype != np.float64:
                return None
            if key == "gains" and value.size:
                if value.ndim != 2 or value.shape[0] != 6 or not value.flags.c_contiguous:
                    return None
                gains = value
            elif not all_finite(value):
                return None
        lim = self._limits
        if _forces_pass(forces, self._force, sent, applied, lim.force_tracking_tolerance,
                        lim.force_tracking_fraction, gains, self.gain_bound, self._fout):
            return None
        self._sat_since = None
        self._ft_since = None
        self._sent = forces.copy()
        return forces

    def _finite_time(self, t: float) -> float:
        """``t`` [s], or (a FAULT, and) the last good time if it is not finite."""
        tf = float(t)
        if math.isfinite(tf):
            return tf
        if self._state is not SafetyState.FAULT:
            self._fault_now(Reason.NON_FINITE, f"the loop time {tf} is not finite; the "
                            "control loop is broken")
        return self._t if self._t is not None else 0.0

    def _filter_forces(self, t: float, meas: Measurement, forces: Array,
                       state: Mapping[str, Any]) -> Array:
        lim = self._limits
        F = np.asarray(forces, dtype=np.float64)
        if self._state is SafetyState.RUNNING:
            if F.shape != (6,):
                self._fault_now(Reason.INTERNAL_ERROR, f"the controller returned forces of "
                                f"shape {F.shape}, expected (6,)")
            else:
                self._check_controller_state(state)
        applied = np.asarray(meas.actuator_forces, dtype=np.float64)
        fo = self._fout
        have_sent = self._sent is not None
        sent = self._sent if self._sent is not None else self._zero6
        if F.shape == (6,):
            flags = _force_kernel(F, self._force, sent, applied,
                                  lim.force_tracking_tolerance, lim.force_tracking_fraction,
                                  have_sent, fo)
        else:
            flags = 1
        if self._state is SafetyState.RUNNING and flags & 1:
            self._fault_now(Reason.NON_FINITE, f"the controller's forces are not finite "
                            f"({F.tolist()}); they never reach the plant")
        if self._state is SafetyState.RUNNING and flags & 2:
            if self._sat_since is None:
                self._sat_since = t
            if t - self._sat_since >= lim.force_saturation_time - 1e-12:
                leg = int(fo[0])
                self._trip(Reason.FORCE_LIMIT,
                           f"leg {leg} force command {F[leg]:.1f} N beyond the limit "
                           f"{self._force:.1f} N for {(t - self._sat_since) * 1e3:.1f} ms; "
                           "the controller is saturating (diverging?); stopping",
                           {"leg": leg, "force_n": float(F[leg]), "limit_n": self._force,
                            "onset_s": self._sat_since})
        elif not flags & 2:
            self._sat_since = None
        if flags & 4 and self._state is not SafetyState.FAULT:
            if self._ft_since is None:
                self._ft_since = t
            if t - self._ft_since >= lim.force_tracking_time - 1e-12:
                leg = int(fo[1])
                self._trip(Reason.ACTUATOR_FORCE,
                           f"leg {leg} actuator applied {applied[leg]:.2f} N but was sent "
                           f"{sent[leg]:.2f} N (difference {fo[2]:.2f} N above "
                           f"{lim.force_tracking_tolerance:.1f} N + "
                           f"{lim.force_tracking_fraction * 100:.0f} %) for "
                           f"{(t - self._ft_since) * 1e3:.1f} ms; the actuator is weak or "
                           "failing; stopping",
                           {"leg": leg, "applied_n": float(applied[leg]),
                            "sent_n": float(sent[leg]), "onset_s": self._ft_since})
        elif not flags & 4:
            self._ft_since = None
        out: Array
        if self._state is SafetyState.RUNNING:
            out = F if not flags & 2 else np.clip(F, -self._force, self._force)
        else:
            ref = self._plan_reference(t)
            plan = self._plan
            assert plan is not None
            m = meas if all_finite(meas.leg_lengths) and all_finite(meas.leg_rates) else None
            out = self.hold_controller.forces(m, ref, plan.feedforward[plan.index(t)])
        self._sent = np.array(out, dtype=np.float64)
        return out

    def _check_controller_state(self, state: Mapping[str, Any]) -> None:
        bound = self.gain_bound
        fo = self._fout
        for key, value in state.items():
            arr = value if type(value) is np.ndarray and value.dtype == np.float64 \
                else np.asarray(value, dtype=np.float64)
            if key == "gains" and math.isfinite(bound) and arr.size:
                if arr.ndim != 2 or arr.shape[0] != 6:
                    arr = arr.reshape(6, -1) if arr.size % 6 == 0 else arr.reshape(1, -1)
                code = _state_kernel(np.ascontiguousarray(arr), True, bound, fo)
            else:
                code = 0 if all_finite(arr) else 1
            if code == 1:
                self._fault_now(Reason.NON_FINITE, f"controller state {key!r} is not finite; "
                                "the controller diverged", {"key": key})
                return
            if code == 2:
                leg = int(fo[0])
                self._trip(Reason.GAIN_LIMIT,
                           f"leg {leg} gain norm {fo[1]:.4g} exceeds the bound {bound:.4g} "
                           "(controller gain units); the adaptive law is drifting; stopping",
                           {"leg": leg, "gain_norm": float(fo[1]), "bound": bound,
                            "gains": arr[leg].copy()})
                return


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
