"""Computed-torque (inverse dynamics + PD) baseline in task space.

``a_cmd = ṫ_d + K_D (t_d − t) + K_P e_x (+ K_I ∫e_x)`` and
``F = ID_model(x, t, a_cmd)``: the model's inverse dynamics
(:func:`stewart.dynamics.inverse_dynamics`, the Newton–Euler form of the
paper's eq. 6) at the *measured* pose and twist with the commanded
acceleration.  ``e_x = [p_d − p; θ u]`` stacks the position error and the
rotation vector of ``R_d Rᵀ`` (base frame), so with a perfect model the
closed loop is ``ë + K_D ė + K_P e = 0`` on SE(3) (up to the zero-order hold).
``model_design`` lets the model differ from the plant (e.g. +20 % platform
mass, friction omitted) to show the baseline's sensitivity to model error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._jit import kernel
from .._types import Array
from ..checks import check_non_negative, check_positive
from ..errors import InputError
from ..kernels import rotation_into
from .base import Controller, ControllerParams, LegReference

if TYPE_CHECKING:
    from ..design import PlatformDesign
    from ..plants.base import Measurement

__all__ = ["ComputedTorqueParams", "ComputedTorque", "pose_error", "wrong_model"]


@kernel
def _pose_error_kernel(pose: Array, pose_d: Array, R: Array, Rd: Array, out: Array) -> None:
    """``out = [p_d − p; log(R_d Rᵀ)^∨]`` (rotation vector, base frame)."""
    rotation_into(pose[3], pose[4], pose[5], R)
    rotation_into(pose_d[3], pose_d[4], pose_d[5], Rd)
    # Q = R_d Rᵀ
    q = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for m in range(3):
                s += Rd[i, m] * R[j, m]
            q[i, j] = s
    vx = 0.5 * (q[2, 1] - q[1, 2])
    vy = 0.5 * (q[0, 2] - q[2, 0])
    vz = 0.5 * (q[1, 0] - q[0, 1])
    sin_a = math.sqrt(vx * vx + vy * vy + vz * vz)
    cos_a = 0.5 * (q[0, 0] + q[1, 1] + q[2, 2] - 1.0)
    angle = math.atan2(sin_a, cos_a)
    # θ / sin θ → 1 as θ → 0; beyond ≈ 1e-8 rad the ratio is exact to rounding.
    f = 1.0 if sin_a < 1e-12 else angle / sin_a
    for a in range(3):
        out[a] = pose_d[a] - pose[a]
    out[3] = f * vx
    out[4] = f * vy
    out[5] = f * vz


def pose_error(pose: Array, pose_d: Array) -> Array:
    """Task-space error ``[p_d − p; θ u]`` [m, rad] for single poses (6,).

    ``θ u`` is the rotation vector of ``R_d Rᵀ`` in the base frame (valid for
    angles below π).
    """
    p = np.ascontiguousarray(pose, dtype=np.float64)
    q = np.ascontiguousarray(pose_d, dtype=np.float64)
    if p.shape != (6,) or q.shape != (6,):
        raise InputError(f"pose_error takes two (6,) poses, got {p.shape} and {q.shape}")
    out = np.empty(6)
    _pose_error_kernel(p, q, np.empty((3, 3)), np.empty((3, 3)), out)
    return out


def wrong_model(design: PlatformDesign, *, platform_mass_factor: float = 1.2,
                omit_friction: bool = True) -> PlatformDesign:
    """A deliberately wrong model of ``design``: the platform ``platform_mass_factor``×
    heavier (mass and inertia, same shape) and, by default, no joint friction."""
    from ..design import Friction, RigidBody

    body = design.platform
    heavier = RigidBody(mass=body.mass * platform_mass_factor, com=body.com,
                        inertia=body.inertia * platform_mass_factor)
    changes: dict[str, Any] = {"platform": heavier,
                               "name": f"{design.name} (model: platform ×{platform_mass_factor:g}"
                                       f"{', no friction' if omit_friction else ''})"}
    if omit_friction:
        changes["friction"] = Friction(prismatic=0.0, base_joint=0.0, platform_joint=0.0)
    return design.replace(**changes)


@dataclass(frozen=True, kw_only=True)
class ComputedTorqueParams(ControllerParams):
    """Computed-torque gains (task space, SI).

    Attributes
    ----------
    omega: closed-loop natural frequency ω_n [rad/s] > 0: ``K_P = ω_n²``.
    zeta: damping ratio ζ > 0: ``K_D = 2 ζ ω_n``.
    ki: integral gain on the task error [1/s³] ≥ 0 (0: pure PD).
    integrator_limit: clamp on each component of ``∫e_x`` [m·s or rad·s].
    model_design: the model used for the inverse dynamics (default: the plant's).
    """

    name: ClassVar[str] = "computed-torque"

    omega: float = 50.0
    zeta: float = 1.0
    ki: float = 0.0
    integrator_limit: float = 0.01
    model_design: PlatformDesign | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        check_positive(self.omega, "omega", "rad/s")
        check_positive(self.zeta, "zeta", "-")
        check_non_negative(self.ki, "ki", "1/s^3")
        check_positive(self.integrator_limit, "integrator_limit", "m s", allow_inf=True)

    def build(self, design: PlatformDesign, *, dt: float) -> ComputedTorque:
        return ComputedTorque(self, design, dt=dt)


class ComputedTorque(Controller):
    """Task-space computed torque: ``F = ID_model(x, t, ṫ_d + K_D ė + K_P e)``."""

    name: ClassVar[str] = "computed-torque"
    adaptive: ClassVar[bool] = False

    def __init__(self, params: ComputedTorqueParams | None = None,
                 design: PlatformDesign | None = None, *, dt: float) -> None:
        from ..dynamics import inverse_dynamics

        self.params = params if params is not None else ComputedTorqueParams()
        model = self.params.model_design if self.params.model_design is not None else design
        if model is None:
            raise InputError("ComputedTorque needs a design (the plant's or params.model_design)")
        self.model = model
        self.dt = check_positive(dt, "dt", "s")
        self._inverse_dynamics = inverse_dynamics
        p = self.params
        self.kp = p.omega ** 2
        self.kd = 2.0 * p.zeta * p.omega
        self._integ = np.zeros(6)
        self._err = np.empty(6)
        self._acc = np.empty(6)
        self._R = np.empty((3, 3))
        self._Rd = np.empty((3, 3))

    def reset(self) -> None:
        self._integ[:] = 0.0

    def update(self, t: float, measurement: Measurement, reference: LegReference) -> Array:
        err = self._err
        _pose_error_kernel(measurement.pose, reference.pose, self._R, self._Rd, err)
        acc = self._acc
        np.subtract(reference.twist, measurement.twist, out=acc)
        acc *= self.kd
        acc += reference.twist_dot
        acc += self.kp * err
        if self.params.ki > 0.0:
            acc += self.params.ki * self._integ
            self._integ += self.dt * err
            np.clip(self._integ, -self.params.integrator_limit, self.params.integrator_limit,
                    out=self._integ)
        forces = self._inverse_dynamics(self.model, measurement.pose, measurement.twist, acc)
        return np.asarray(forces, dtype=np.float64)

    def state(self) -> dict[str, Array]:
        return {"integrators": self._integ.copy()}

    def state_labels(self) -> dict[str, list[str]]:
        names = ("x_m_s", "y_m_s", "z_m_s", "rx_rad_s", "ry_rad_s", "rz_rad_s")
        return {"integrators": [f"integral_error_{n}" for n in names]}

    def describe(self) -> dict[str, Any]:
        p = self.params
        return {"name": self.name, "omega_rad_s": p.omega, "zeta": p.zeta, "ki": p.ki,
                "kp_1_per_s2": self.kp, "kd_1_per_s": self.kd, "model_design": self.model.name}
