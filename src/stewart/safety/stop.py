"""HOLD and SAFE_STOP: the supervisor's own leg controller and the
trajectories it tracks (docs/safety.md, "What the states mean physically").

:class:`StopPlanner` plans them: a rest at a pose (HOLD, and where a stop
ends) and the SAFE_STOP/FAULT deceleration from the measured state (a linear
velocity ramp to rest in ``stop_time``, checked in one batch and shortened by
bisection if it would leave the workspace).  :class:`HoldController` tracks
them with fixed gains and the plan's inverse dynamics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._jit import kernel
from .._types import Array
from ..control.base import LegReference
from ..design import PlatformDesign
from ..errors import InputError, SingularityError, StewartError
from ..kernels import all_finite
from ..kinematics import inverse_kinematics, leg_accelerations, leg_rates
from ..rotations import euler_rates_from_omega
from ..trajectory import twist_from_pose_derivatives
from ..workspace import WorkspaceLimits, bisect_to_valid, check_pose
from .limits import SafetyLimits
from .run import RunState
from .states import STOPPED, Reason, StateMachine

if TYPE_CHECKING:
    from ..plants.base import Measurement

__all__ = ["HoldController", "Plan", "StopPlanner"]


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
class Plan:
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



class StopPlanner:
    """The plan the hold controller tracks outside RUNNING (:attr:`plan`), and
    the hold controller itself (:attr:`hold_controller`).

    ``run`` gives the measured state and the last valid references; ``machine``
    is told when a stop comes to rest (a STOPPED event).
    """

    def __init__(self, design: PlatformDesign, run: RunState, machine: StateMachine,
                 limits: SafetyLimits, workspace: WorkspaceLimits) -> None:
        self.design = design
        self.run = run
        self.machine = machine
        self.plan: Plan | None = None
        self.at_rest_logged = False
        self.hold_since = 0.0
        self.configure(limits, workspace)

    def configure(self, limits: SafetyLimits, workspace: WorkspaceLimits) -> None:
        """New limits (and a hold controller with their gains)."""
        self.limits = limits
        self.workspace = workspace
        self.hold_controller = HoldController(stiffness=limits.hold_stiffness,
                                              damping=limits.hold_damping,
                                              force_limit=limits.force(self.design))

    def stopping(self, t: float | None) -> bool:
        """True while a SAFE_STOP/FAULT deceleration is still under way at ``t``."""
        return self.plan is not None and t is not None and not self.plan.at_rest(t)

    def rest_plan(self, pose: Array, t: float) -> Plan:
        """Hold ``pose`` [m, rad] at rest from ``t``."""
        from ..dynamics import inverse_dynamics

        P = np.array(pose, dtype=np.float64).reshape(1, 6)
        z = np.zeros((1, 6))
        try:
            ff = inverse_dynamics(self.design, P, z, z)
        except StewartError:
            ff = np.zeros((1, 6))
        return Plan(t0=t, period=self.limits.loop_period, pose=P, twist=z.copy(),
                    twist_dot=z.copy(), lengths=inverse_kinematics(self.design, P),
                    rates=z.copy(), accelerations=z.copy(), feedforward=ff)

    def rest_reference(self, pose: Array) -> LegReference:
        """``pose`` [m, rad] at rest as a leg reference."""
        z = np.zeros(6)
        P = np.array(pose, dtype=np.float64)
        return LegReference(lengths=inverse_kinematics(self.design, P), rates=z,
                            accelerations=z.copy(), pose=P, twist=z.copy(),
                            twist_dot=z.copy())

    def last_valid_pose(self) -> Array:
        """The last finite reference pose (accepted, then given), the plan's end,
        the last finite measured pose, or home."""
        run = self.run
        for ref in (run.last_ok, run.out):
            if ref is not None and np.all(np.isfinite(ref.pose)):
                return np.array(ref.pose, dtype=np.float64)
        if self.plan is not None:
            return np.array(self.plan.final_pose)
        m = run.last_finite_meas
        if m is not None:
            return np.array(m.pose, dtype=np.float64)
        return np.array(self.design.home_pose, dtype=np.float64)

    def valid_start(self, pose: Array) -> Array:
        """``pose`` if valid, else the last valid pose on the way to it."""
        if np.all(np.isfinite(pose)) and check_pose(self.design, pose, self.workspace).all_valid:
            return np.array(pose, dtype=np.float64)
        anchor = self.last_valid_pose()
        if not check_pose(self.design, anchor, self.workspace).all_valid:
            return anchor  # nothing better is known; the hold controller still holds it
        return bisect_to_valid(self.design, anchor, pose, self.workspace)

    def _stop_start(self) -> tuple[Array, Array]:
        """Where the stop starts [m, rad] and the pose rates there (measured)."""
        run = self.run
        # without a finite measurement now, the last finite one (one tick old) is
        # the best estimate of the motion to stop; the hold controller then
        # applies the plan's inverse dynamics open loop
        meas = run.meas if run.meas is not None else run.last_finite_meas
        if meas is None or not (all_finite(meas.pose) and all_finite(meas.twist)):
            return self.last_valid_pose(), np.zeros(6)
        start = self.valid_start(np.asarray(meas.pose, dtype=np.float64))
        try:
            rates = euler_rates_from_omega(start[3:], np.asarray(meas.twist[3:]))
            qdot = np.concatenate([np.asarray(meas.twist[:3]), rates])
        except (SingularityError, InputError):
            qdot = np.zeros(6)
        if not np.array_equal(start, meas.pose):
            qdot = np.zeros(6)  # the measured pose was invalid: stop where it was valid
        return start, qdot

    def begin_stop(self) -> None:
        """Plan the SAFE_STOP/FAULT deceleration from the measured state."""
        t = self.run.now()
        lim = self.limits
        start, qdot = self._stop_start()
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
            self.plan = self.rest_plan(start, t)
            return
        from ..dynamics import inverse_dynamics
        try:
            ff = inverse_dynamics(self.design, pose, twist, twist_dot)
        except StewartError:
            ff = np.zeros_like(pose)
        self.plan = Plan(t0=t, period=lim.loop_period, pose=pose, twist=twist,
                         twist_dot=twist_dot, lengths=lengths, rates=rates,
                         accelerations=accs, feedforward=ff)
        self.at_rest_logged = False

    def begin_hold(self, pose: Array) -> None:
        """HOLD ``pose`` [m, rad] at rest from now."""
        now = self.run.now()
        self.plan = self.rest_plan(pose, now)
        self.hold_since = now

    def reference(self, t: float) -> LegReference:
        """The plan's reference at ``t`` [s] (a rest at the last valid pose if none);
        a stop that comes to rest is recorded once (STOPPED)."""
        plan = self.plan
        if plan is None:
            plan = self.plan = self.rest_plan(self.last_valid_pose(), t)
        k = plan.index(t)
        sm = self.machine
        if sm.state in STOPPED and not self.at_rest_logged and plan.at_rest(t):
            self.at_rest_logged = True
            sm.record(Reason.STOPPED, sm.state,
                      f"at rest after {t - plan.t0:.3f} s; holding pose "
                      f"{np.round(plan.final_pose, 5).tolist()} [m, rad]; arm() and a "
                      "fresh reference are needed to move",
                      {"pose_m_rad": plan.final_pose, "stop_duration_s": t - plan.t0},
                      force=True)
        return plan.reference(k)

    def hold_forces(self, t: float, meas: Measurement) -> Array:
        """The hold controller's forces [N] at ``t`` [s] (open loop without a
        finite measurement)."""
        ref = self.reference(t)
        plan = self.plan
        assert plan is not None
        m = meas if all_finite(meas.leg_lengths) and all_finite(meas.leg_rates) else None
        return self.hold_controller.forces(m, ref, plan.feedforward[plan.index(t)])
