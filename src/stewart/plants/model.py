"""The analytic plant: the Newton–Euler model of :mod:`stewart.dynamics`, integrated.

:class:`ModelPlant` integrates ``twist_dot = forward_dynamics(...)`` with the
classical fixed-step Runge–Kutta scheme (RK4) at an internal step
(``internal_step``, default 2.5e-4 s; each ``step(forces, dt)`` takes
``ceil(dt / internal_step)`` equal sub-steps).  Design choices (docs/derivations.md,
Part A.8):

* **State**: platform origin ``x`` [m], orientation as a unit quaternion
  ``q = [w, x, y, z]`` (renormalised after every sub-step, so there is no
  gimbal lock; Euler angles only appear in the measurement), ``v`` [m/s] and
  ``ω`` [rad/s] in the base frame.  ``q̇ = ½ (0, ω) ⊗ q`` for a base-frame ω.
* **Actuators**: forces are held constant over ``dt`` (zero-order hold),
  clipped to ``±design.actuator.force``; the measurement reports the clipped
  forces (what was applied), not the command.
* **Stroke end-stops**: a one-sided spring–damper on each leg, acting along
  the leg like the actuator: beyond ``l_max`` by ``δ`` it adds
  ``−max(0, k δ + c l̇)``, below ``l_min`` by ``δ`` it adds
  ``+max(0, k δ − c l̇)`` (``k = stop_stiffness`` [N/m], ``c = stop_damping``
  [N s/m]).  The ``max(0, ·)`` keeps a stop from pulling the leg back in as
  it separates.  With the defaults (2e6 N/m, 2000 N s/m) a leg arriving at
  0.2 m/s under the full 300 N overruns its stop by well under 1.5 mm.
* **Measurement noise** (optional): Gaussian, ``σ`` on leg lengths [m] and
  leg rates [m/s], from a generator seeded at every :meth:`reset`, so a run
  from reset is a pure function of its inputs and the seed.
* **Divergence**: a non-finite state, a singular mass matrix or a leg at a
  universal-joint singularity raises :class:`PlantDivergenceError` with the
  time and the last good state; the plant keeps that state and time (time
  never goes backwards) and refuses to step until :meth:`reset`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .._jit import kernel
from .._types import Array
from ..design import PlatformDesign
from ..dynamics import dynamics_parameters, forward_one_kernel, scratch_arrays
from ..errors import InputError, PlantDivergenceError
from ..kernels import leg_vector
from ..kinematics import as_pose_array
from ..rotations import GIMBAL_LOCK_TOLERANCE, matrix_from_euler
from .base import Measurement, MeasurementNoise, Plant, SeededNoise, check_forces

# MeasurementNoise is re-exported: it lived here before it moved to .base
__all__ = ["ModelPlant", "MeasurementNoise"]


# ---------------------------------------------------------------- kernels

@kernel
def _quat_to_matrix(q: Array, R: Array) -> None:
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@kernel
def _leg_length_rate(R: Array, x: Array, v: Array, w: Array, pi: Array,
                     bi: Array) -> tuple[float, float]:
    """Length ``l = ‖L‖`` [m] of the leg ``L = x + R p_i − b_i`` and ``L · u``
    [m²/s], with ``u = v + ω × R p_i`` the platform joint's velocity: the leg
    rate is ``l̇ = L · u / l`` (the callers divide, each with its own guard)."""
    r0, r1, r2, L0, L1, L2 = leg_vector(R, x, pi, bi)
    length = math.sqrt(L0 * L0 + L1 * L1 + L2 * L2)
    u0 = v[0] + w[1] * r2 - w[2] * r1
    u1 = v[1] + w[2] * r0 - w[0] * r2
    u2 = v[2] + w[0] * r1 - w[1] * r0
    return length, L0 * u0 + L1 * u1 + L2 * u2


@kernel
def _derivative(s: Array, forces: Array, wrench: Array, b: Array, p: Array, F: Array,
                masses: Array, coms: Array, inertias: Array, grav: Array, fric: Array,
                lo: float, hi: float, k_stop: float, c_stop: float, out: Array, R: Array,
                legF: Array, acc: Array, M: Array, Jinv: Array, ws6: Array) -> bool:
    """ds/dt for s = [x(3), q(4), v(3), ω(3)]; False if the dynamics failed."""
    q = s[3:7]
    _quat_to_matrix(q, R)
    x = s[0:3]
    twist = s[7:13]
    v = s[7:10]
    w = s[10:13]
    for i in range(6):
        # leg length and rate for the end-stops
        length, dot = _leg_length_rate(R, x, v, w, p[i], b[i])
        ld = dot / length
        f = forces[i]
        if length > hi:
            f -= max(0.0, k_stop * (length - hi) + c_stop * ld)
        elif length < lo:
            f += max(0.0, k_stop * (lo - length) - c_stop * ld)
        legF[i] = f
    if not forward_one_kernel(x, R, twist, legF, wrench, b, p, F, masses, coms, inertias, grav,
                              fric, acc, M, Jinv, ws6):
        return False
    for k in range(3):
        out[k] = v[k]
    # q̇ = ½ (0, ω) ⊗ q, ω in the base frame
    out[3] = -0.5 * (w[0] * q[1] + w[1] * q[2] + w[2] * q[3])
    out[4] = 0.5 * (q[0] * w[0] + w[1] * q[3] - w[2] * q[2])
    out[5] = 0.5 * (q[0] * w[1] + w[2] * q[1] - w[0] * q[3])
    out[6] = 0.5 * (q[0] * w[2] + w[0] * q[2] - w[1] * q[1])
    for k in range(6):
        out[7 + k] = acc[k]
    return True


@kernel
def _rk4_run(state: Array, forces: Array, wrench: Array, h: float, nsub: int, b: Array,
             p: Array, F: Array, masses: Array, coms: Array, inertias: Array, grav: Array,
             fric: Array, lo: float, hi: float, k_stop: float, c_stop: float) -> int:
    """Advance ``state`` in place by ``nsub`` RK4 steps of ``h``.

    Returns −1 on success, else the index of the failing sub-step; ``state``
    then holds the last good sub-step's state.
    """
    R = np.empty((3, 3))
    legF = np.empty(6)
    acc = np.empty(6)
    M = np.empty((6, 6))
    Jinv = np.empty((6, 6))
    ws6 = scratch_arrays()
    k1 = np.empty(13)
    k2 = np.empty(13)
    k3 = np.empty(13)
    k4 = np.empty(13)
    tmp = np.empty(13)
    for step in range(nsub):
        ok = _derivative(state, forces, wrench, b, p, F, masses, coms, inertias, grav, fric,
                         lo, hi, k_stop, c_stop, k1, R, legF, acc, M, Jinv, ws6)
        for j in range(13):
            tmp[j] = state[j] + 0.5 * h * k1[j]
        ok = ok and _derivative(tmp, forces, wrench, b, p, F, masses, coms, inertias, grav,
                                fric, lo, hi, k_stop, c_stop, k2, R, legF, acc, M, Jinv,
                                ws6)
        for j in range(13):
            tmp[j] = state[j] + 0.5 * h * k2[j]
        ok = ok and _derivative(tmp, forces, wrench, b, p, F, masses, coms, inertias, grav,
                                fric, lo, hi, k_stop, c_stop, k3, R, legF, acc, M, Jinv,
                                ws6)
        for j in range(13):
            tmp[j] = state[j] + h * k3[j]
        ok = ok and _derivative(tmp, forces, wrench, b, p, F, masses, coms, inertias, grav,
                                fric, lo, hi, k_stop, c_stop, k4, R, legF, acc, M, Jinv,
                                ws6)
        if not ok:
            return step
        for j in range(13):
            tmp[j] = state[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        norm = math.sqrt(tmp[3] ** 2 + tmp[4] ** 2 + tmp[5] ** 2 + tmp[6] ** 2)
        finite = math.isfinite(norm) and norm > 0.0
        for j in range(13):
            if not math.isfinite(tmp[j]):
                finite = False
        if not finite:
            return step
        for j in range(13):
            state[j] = tmp[j]
        for j in range(3, 7):
            state[j] /= norm
    return -1


@kernel
def _measure_kernel(state: Array, b: Array, p: Array, pose: Array, lengths: Array,
                    rates: Array) -> None:
    """Pose (ZYX Euler, as :func:`stewart.rotations.euler_from_matrix`), leg
    lengths and leg rates of a state (numba: the per-tick cost stays small)."""
    R = np.empty((3, 3))
    _quat_to_matrix(state[3:7], R)
    x = state[0:3]
    v = state[7:10]
    w = state[10:13]
    cp = math.sqrt(R[2, 1] ** 2 + R[2, 2] ** 2)
    for k in range(3):
        pose[k] = x[k]
    if cp < GIMBAL_LOCK_TOLERANCE:
        pose[3] = math.atan2(-R[1, 2], R[1, 1])
        pose[5] = 0.0
    else:
        pose[3] = math.atan2(R[2, 1], R[2, 2])
        pose[5] = math.atan2(R[1, 0], R[0, 0])
    pose[4] = math.atan2(-R[2, 0], cp)
    for i in range(6):
        length, dot = _leg_length_rate(R, x, v, w, p[i], b[i])
        lengths[i] = length
        rates[i] = dot / length if length > 0.0 else 0.0


def _quaternion_from_matrix(R: Array) -> Array:
    """Unit quaternion [w, x, y, z] of a rotation matrix (Shepperd's method)."""
    tr = np.trace(R)
    diag = np.diag(R)
    k = int(np.argmax(np.concatenate([[tr], diag])))
    if k == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = [w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
             (R[1, 0] - R[0, 1]) / (4 * w)]
    elif k == 1:
        x = 0.5 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / (4 * x), x, (R[0, 1] + R[1, 0]) / (4 * x),
             (R[0, 2] + R[2, 0]) / (4 * x)]
    elif k == 2:
        y = 0.5 * math.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / (4 * y), (R[0, 1] + R[1, 0]) / (4 * y), y,
             (R[1, 2] + R[2, 1]) / (4 * y)]
    else:
        z = 0.5 * math.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q = [(R[1, 0] - R[0, 1]) / (4 * z), (R[0, 2] + R[2, 0]) / (4 * z),
             (R[1, 2] + R[2, 1]) / (4 * z), z]
    out = np.asarray(q, dtype=np.float64)
    return out / np.linalg.norm(out)


# ---------------------------------------------------------------- plant

class ModelPlant(Plant):
    """The Newton–Euler model of :mod:`stewart.dynamics` as a plant (RK4).

    Parameters
    ----------
    design:
        The platform.
    internal_step:
        Largest RK4 sub-step [s], > 0 (default 2.5e-4 s: see docs/performance.md
        "Dynamics" for the accuracy measured against a 1e-5 s reference).
    noise:
        Optional :class:`~stewart.plants.base.MeasurementNoise` on the
        measured leg lengths and rates.
    noise_seed:
        Seed of the noise generator, integer ≥ 0 (restarted at every reset).
    wrench:
        Constant external wrench on the platform ``[f; m]`` [N, N m], base
        frame, moment about the platform origin; default none.
    stop_stiffness:
        End-stop spring ``k`` [N/m], > 0.
    stop_damping:
        End-stop damper ``c`` [N s/m], ≥ 0.
    """

    name = "model"

    def __init__(self, design: PlatformDesign, *, internal_step: float = 2.5e-4,
                 noise: MeasurementNoise | None = None, noise_seed: int = 0,
                 wrench: ArrayLike | None = None,
                 stop_stiffness: float = 2e6, stop_damping: float = 2e3) -> None:
        if not isinstance(design, PlatformDesign):
            raise InputError(f"design must be a PlatformDesign, got {type(design).__name__}")
        h = float(internal_step)
        if not (math.isfinite(h) and h > 0.0):
            raise InputError(f"internal_step must be a finite step > 0 s, got {internal_step}")
        k, c = float(stop_stiffness), float(stop_damping)
        if not (math.isfinite(k) and k > 0.0):
            raise InputError(f"stop_stiffness must be finite and > 0 N/m, got {stop_stiffness}")
        if not (math.isfinite(c) and c >= 0.0):
            raise InputError(f"stop_damping must be finite and >= 0 N s/m, got {stop_damping}")
        self._noise = SeededNoise(noise, noise_seed)
        W = np.zeros(6) if wrench is None else np.asarray(wrench, dtype=np.float64)
        if W.shape != (6,) or not np.all(np.isfinite(W)):
            raise InputError(f"wrench must be a finite (6,) array [N, N m], got {W}")
        self.design = design
        self.internal_step = h
        self.stop_stiffness = k
        self.stop_damping = c
        self._wrench = np.ascontiguousarray(W)
        self._params = dynamics_parameters(design)
        self._state = np.zeros(13)
        self._time = 0.0
        self._forces: Array = np.zeros(6)
        self._diverged: str | None = None
        self.reset()

    # ------------------------------------------------------------ state

    @property
    def time(self) -> float:
        """Current simulation time [s]."""
        return self._time

    @property
    def noise(self) -> MeasurementNoise | None:
        """The measurement noise model (None: noise-free)."""
        return self._noise.noise

    @property
    def noise_seed(self) -> int:
        """Seed of the noise generator."""
        return self._noise.seed

    @property
    def pose(self) -> Array:
        """Platform pose ``[x, y, z, roll, pitch, yaw]`` [m, rad] (a copy)."""
        return self._pose_from_state(self._state)

    @property
    def twist(self) -> Array:
        """Platform twist ``[v; ω]`` in the base frame [m/s, rad/s] (a copy)."""
        return self._state[7:13].copy()

    @property
    def rotation(self) -> Array:
        """Platform orientation matrix (base ← platform), (3, 3)."""
        R = np.empty((3, 3))
        _quat_to_matrix(self._state[3:7], R)
        return R

    @staticmethod
    def _pose_from_state(state: Array) -> Array:
        pose = np.empty(6)
        _measure_kernel(state, np.zeros((6, 3)), np.zeros((6, 3)), pose, np.empty(6),
                        np.empty(6))
        return pose

    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        """Put the platform at ``pose`` [m, rad] (default home) with ``twist``
        [m/s, rad/s] (default rest), time 0, forces 0; restart the noise."""
        P = self.design.home_pose if pose is None else as_pose_array(pose)
        if P.shape != (6,):
            raise InputError(f"reset pose must have shape (6,), got {P.shape}")
        T = np.zeros(6) if twist is None else np.asarray(twist, dtype=np.float64)
        if T.shape != (6,) or not np.all(np.isfinite(T)):
            raise InputError(f"reset twist must be a finite (6,) array [m/s, rad/s], got {T}")
        state = np.empty(13)
        state[:3] = P[:3]
        state[3:7] = _quaternion_from_matrix(matrix_from_euler(P[3:]))
        state[7:] = T
        self._state = state
        self._time = 0.0
        self._forces = np.zeros(6)
        self._diverged = None
        self._noise.restart()
        return self._measure()

    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        """Hold the clipped ``forces`` [N] for ``dt`` [s] and return the measurement.

        Raises :class:`PlantDivergenceError` if the state becomes non-finite or
        the dynamics singular; state and time then stay at the last good
        sub-step, and every later ``step`` raises until :meth:`reset`.
        """
        if self._diverged is not None:
            raise PlantDivergenceError(f"the model plant diverged earlier ({self._diverged}); "
                                       "call reset() before stepping again")
        applied = check_forces(forces, self.design.actuator.force, self._time)
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise InputError(f"dt must be a finite step > 0 s, got {dt}")
        nsub = max(1, math.ceil(dt / self.internal_step - 1e-9))
        h = dt / nsub
        state = self._state.copy()
        lo, hi = self.design.stroke
        p = self._params
        bad = _rk4_run(state, applied, self._wrench, h, nsub, p.base_joints, p.platform_joints,
                       p.leg_frames, p.masses, p.coms, p.inertias, p.gravity, p.friction,
                       lo, hi, self.stop_stiffness, self.stop_damping)
        if bad >= 0:
            t_fail = self._time + bad * h
            self._state = state  # last good sub-step
            self._time = t_fail
            pose = self._pose_from_state(state)
            self._diverged = f"at t = {t_fail:.6f} s"
            raise PlantDivergenceError(
                f"model plant diverged at t = {t_fail:.6f} s (sub-step {bad} of {nsub}, "
                f"h = {h:.3g} s) under forces {np.round(applied, 3).tolist()} N: the next "
                f"state is non-finite or the dynamics singular; last good pose "
                f"{np.round(pose, 6).tolist()} [m, rad], twist "
                f"{np.round(state[7:], 6).tolist()} [m/s, rad/s]; reduce internal_step or "
                "the stop stiffness, or check the forces"
            )
        self._state = state
        self._time += dt
        self._forces = applied
        return self._measure()

    # ------------------------------------------------------------ measurement

    def _measure(self) -> Measurement:
        pose = np.empty(6)
        lengths = np.empty(6)
        rates = np.empty(6)
        _measure_kernel(self._state, self._params.base_joints, self._params.platform_joints,
                        pose, lengths, rates)
        self._noise.add(lengths, rates)
        return Measurement(time=self._time, leg_lengths=lengths, leg_rates=rates,
                           actuator_forces=self._forces.copy(), pose=pose,
                           twist=self._state[7:13].copy())
