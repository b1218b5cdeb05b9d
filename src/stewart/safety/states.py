"""The supervisor's states, triggers, reasons and the transition table
(docs/safety.md, "The state machine").

:class:`StateMachine` applies :data:`TRANSITIONS`: a trigger in the table
moves the state and is recorded; a trip or fault that is not (a further fault
while already stopping) is recorded once per reason until re-armed; an
operator action that is not is refused with :class:`~stewart.errors.SafetyError`.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from ..errors import SafetyError

if TYPE_CHECKING:
    from .events import EventLog, SafetyEvent

__all__ = [
    "SafetyState",
    "Trigger",
    "TRANSITIONS",
    "STOPPED",
    "MOVING",
    "Reason",
    "FAULT_REASONS",
    "StateMachine",
]


class SafetyState(enum.StrEnum):
    """States of the supervisor (docs/safety.md for their physical meaning)."""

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
#: else is not a transition (see :class:`StateMachine` for how it is handled).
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
STOPPED = (_S.SAFE_STOP, _S.FAULT)

#: States in which the monitors of the measured motion are live.
MOVING = (_S.RUNNING, _S.HOLD, _S.ARMED)

#: Triggers recorded (once) when they are not a transition, instead of refused.
_RECORDED = (_T.TRIP, _T.FAULT, _T.ESTOP, _T.STALE, _T.HOLD_TIMEOUT)

#: Triggers whose reason stays active (recorded once) after the transition.
_LATCHING = (_T.TRIP, _T.FAULT, _T.ESTOP, _T.HOLD_TIMEOUT)


class Reason(enum.StrEnum):
    """Reason code of a :class:`~stewart.safety.SafetyEvent` (stable strings for logs)."""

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
    CONTROL_LOST = "control-lost"
    CONTROL_RESUMED = "control-resumed"
    STOPPED = "stopped"
    LIMITS_CHANGED = "limits-changed"


#: Reasons that are faults (printed by :func:`~stewart.safety.print_fault`).
FAULT_REASONS = frozenset({
    Reason.TRAJECTORY_REFUSED, Reason.REFERENCE_REFUSED, Reason.REFERENCE_CLAMPED,
    Reason.STREAM_STALE, Reason.HOLD_TIMEOUT, Reason.FOLLOWING_ERROR, Reason.RATE_FOLLOWING_ERROR,
    Reason.ACTUATOR_FORCE,
    Reason.FORCE_LIMIT, Reason.GAIN_LIMIT, Reason.DEADLINE, Reason.NON_FINITE,
    Reason.INTERNAL_ERROR, Reason.PLANT_ERROR, Reason.ESTOP, Reason.CONTROL_LOST,
})


class StateMachine:
    """The current state, moved only by :data:`TRANSITIONS`, and the events it records.

    Parameters
    ----------
    log: where the events go (:class:`~stewart.safety.events.EventLog`).
    now: the loop time [s] an event is stamped with.
    on_stop: called after every transition into SAFE_STOP or FAULT (the
        supervisor plans the deceleration there).
    """

    __slots__ = ("state", "active", "log", "now", "on_stop")

    def __init__(self, log: EventLog, now: Callable[[], float],
                 on_stop: Callable[[], None]) -> None:
        self.state = SafetyState.DISARMED
        #: reasons recorded since the last arm()/reset() (recorded once)
        self.active: set[Reason] = set()
        self.log = log
        self.now = now
        self.on_stop = on_stop

    def allows(self, trigger: Trigger) -> bool:
        """True if ``trigger`` is a transition from the current state."""
        return (self.state, trigger) in TRANSITIONS

    def record(self, reason: Reason, to_state: SafetyState, message: str,
               values: dict[str, Any] | None = None, *, force: bool = False,
               t: float | None = None) -> SafetyEvent | None:
        """Record an event; non-transition faults only once per reason until re-armed
        (``force``: always)."""
        if to_state is self.state and not force:
            if reason in self.active:
                return None
            self.active.add(reason)
        return self.log.record(self.now() if t is None else t, self.state, to_state, reason,
                               message, values)

    def fire(self, trigger: Trigger, reason: Reason, message: str,
             values: dict[str, Any] | None = None) -> bool:
        """Apply ``trigger``: a transition of :data:`TRANSITIONS`, else record the
        fault once (trips and faults while stopped) or raise :class:`SafetyError`
        (an operator action not allowed now).  Returns True on a transition."""
        nxt = TRANSITIONS.get((self.state, trigger))
        if nxt is None:
            if trigger in _RECORDED:
                self.record(reason, self.state, message, values)
                return False
            raise SafetyError(f"{trigger.value} is not allowed in state {self.state.value}")
        self.record(reason, nxt, message, values)
        self.active.discard(reason)
        if trigger in _LATCHING:
            self.active.add(reason)
        self.state = nxt
        if nxt in STOPPED:
            self.on_stop()
        return True
