"""The safety supervisor: every reference passes through it (docs/safety.md,
docs/architecture.md).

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

The parts, one job each (docs/safety.md, "Structure"): :mod:`.states`,
:mod:`.events`, :mod:`.limits`, :mod:`.monitors`, :mod:`.tickstate`,
:mod:`.fused`, :mod:`.stop`, :mod:`.validator`, :mod:`.run`, :mod:`.ticks`,
:mod:`.supervisor`.

Units: SI ([m], [rad], [s], [N]) throughout.
"""

from __future__ import annotations

from .events import SafetyEvent, event_printer, events_to_json, print_fault
from .limits import SafetyLimits
from .monitors import TickCheck
from .states import FAULT_REASONS, TRANSITIONS, Reason, SafetyState, Trigger
from .stop import HoldController
from .supervisor import Supervisor, armed_supervisor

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
