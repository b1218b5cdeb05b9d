"""The operator's actions on the supervisor: arm, disarm, reset, the e-stop.

Each is a transition of the state machine (docs/safety.md's table) with its
preconditions: arming needs the platform at rest and the e-stop released,
and then a fresh reference; the e-stop is latched until released.  The
:class:`~stewart.safety.supervisor.Supervisor` calls these under its lock.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from ..errors import SafetyError
from .run import RunState
from .states import STOPPED, Reason, SafetyState, StateMachine, Trigger

if TYPE_CHECKING:
    from .supervisor import SupervisorParts

__all__ = ["OperatorActions"]


class OperatorActions:
    """Arm, disarm, reset, e-stop and its release (call under the supervisor's lock).

    ``moving()`` tells whether the platform still moves (RUNNING, HOLD or a
    deceleration under way).
    """

    def __init__(self, parts: SupervisorParts, moving: Callable[[], bool]) -> None:
        self._parts = parts
        self._machine: StateMachine = parts.machine
        self._run: RunState = parts.run
        self._moving = moving
        #: True while the software e-stop is latched
        self.estopped = False

    def arm(self) -> None:
        """Allow motion (explicit operator action).

        From DISARMED, or from SAFE_STOP/FAULT once at rest and with the e-stop
        released.  Motion then needs a fresh reference: a new :meth:`start` for
        a trajectory, or a stream sample newer than this call.
        """
        machine = self._machine
        if self.estopped:
            raise SafetyError("the e-stop is latched: release_estop() first, then arm()")
        if machine.state is SafetyState.ARMED:
            return
        if machine.state in STOPPED and self._moving():
            raise SafetyError(f"cannot arm while the {machine.state.value} deceleration "
                              "is still running; wait until the platform is at rest")
        if not machine.allows(Trigger.ARM):
            raise SafetyError(f"cannot arm in state {machine.state.value}")
        machine.fire(Trigger.ARM, Reason.ARMED, "armed by the operator; motion needs a "
                     "fresh reference")
        self._rearm()
        self._parts.rearm()

    def _rearm(self) -> None:
        """After arm()/reset(): faults are recorded anew; motion needs a fresh
        reference (a trajectory a new start(), a stream a sample newer than now)."""
        self._machine.active.clear()
        run = self._run
        run.need_start = run.mode != "live"
        run.armed_at = run.now()
        run.operator_hold = False

    def disarm(self) -> None:
        """ARMED → DISARMED."""
        self._machine.fire(Trigger.DISARM, Reason.DISARMED, "disarmed by the operator")

    def reset(self) -> None:
        """Return to DISARMED while not moving; nothing moves (the hold stays)."""
        if self._moving():
            raise SafetyError(f"cannot reset while moving (state {self._machine.state.value}); "
                              "stop first")
        self._machine.fire(Trigger.RESET, Reason.RESET, "reset by the operator; the "
                           "platform keeps its pose; arm() and a fresh reference are "
                           "needed to move")
        self._rearm()

    def hold(self, message: str) -> bool:
        """RUNNING → HOLD at the last valid pose because the operator's front end
        lost its page (docs/safety.md, "the operator's view"); no automatic
        resume until :meth:`resume_control` or a re-arm.  Returns True if it
        held (False: not running, nothing to hold)."""
        machine = self._machine
        if machine.state is not SafetyState.RUNNING:
            return False
        planner = self._parts.planner
        held = planner.last_valid_pose()
        if machine.fire(Trigger.STALE, Reason.CONTROL_LOST, message,
                        {"pose_m_rad": held}):
            planner.begin_hold(held)
            self._run.operator_hold = True
            return True
        return False

    def resume_control(self, message: str) -> None:
        """The operator is back: a HOLD of :meth:`hold` may resume on a fresh,
        continuous reference (as after a stale stream)."""
        if self._run.operator_hold:
            self._run.operator_hold = False
            self._machine.record(Reason.CONTROL_RESUMED, self._machine.state, message,
                                 force=True)

    def estop(self, message: str = "software e-stop") -> None:
        """Software e-stop: from every state to SAFE_STOP (FAULT stays FAULT), latched."""
        self.estopped = True
        machine = self._machine
        if machine.state in STOPPED:
            # already stopping or stopped: the deceleration under way is kept
            machine.record(Reason.ESTOP, machine.state, message + f" (already "
                           f"{machine.state.value})", force=True)
            return
        machine.fire(Trigger.ESTOP, Reason.ESTOP, message)

    def release_estop(self) -> None:
        """Unlatch the e-stop; nothing moves (arm() and a fresh reference are needed)."""
        if self.estopped:
            self.estopped = False
            self._machine.record(Reason.ESTOP_RELEASED, self._machine.state, "e-stop released; "
                                 "the platform stays stopped until arm() and a fresh "
                                 "reference", force=True)
