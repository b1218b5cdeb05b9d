"""A compiled third-party model and the maps that read it as a Stewart platform.

:class:`ExternalKinematics` holds a ``mujoco.MjModel`` that the project did
not write, plus what :mod:`stewart.plants.importer` measured on it: for each
leg the slide joint, its sign and home offset, the actuator (or none) and the
two joint centres; the platform body and where the platform frame {P} sits
on it.  On that it builds what the plant and the import report need, for any
kinematic tree closed by equalities (docs/plants.md, "External models"):

* :meth:`~ExternalKinematics.solve_qpos`: generalized positions at a platform
  pose: Gauss–Newton on the closure residuals (MuJoCo's own equality rows,
  ``efc_pos``/``efc_J``) plus the pose error of {P}, minimum-norm steps, with
  continuation from the model's home so that it stays on the home assembly;
* :meth:`~ExternalKinematics.solve_qvel`: velocities at a platform twist, the
  minimum-norm solution (idle motions, such as a ball joint's spin about the
  leg, at rest);
* :meth:`~ExternalKinematics.rigid_leg_forces`: the leg forces that make the
  *rigid* model perform a platform motion, from
  ``[B  J_cᵀ  −M N] [F; λ; z] = M q̈_p + qfrc_bias − qfrc_passive`` (``N``
  spans the idle motions, ``z`` their accelerations; ``J̇ q̇`` by a central
  difference along ``q̇``): the oracle the report compares the measured
  design's Newton–Euler model with.

Leg lengths here are what a real actuator's encoder reads: the home
joint-centre distance plus the slide's travel from home
(``home_length + sign · (q − q_home)``).  Units: SI throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..errors import ConvergenceError, DependencyError, UnreachablePoseError
from ..rotations import (
    euler_from_matrix,
    matrix_from_euler,
    matrix_from_rotation_vector,
    rotation_vector_from_matrix,
)
from .mjcf import MUJOCO_REQUIREMENT

try:
    import mujoco
except ImportError as _exc:  # pragma: no cover - exercised only without mujoco
    raise DependencyError(MUJOCO_REQUIREMENT) from _exc

__all__ = ["ExternalKinematics", "LegMap"]

#: Residual [m, rad] at which the posing's Newton iteration stops.
POSING_TOLERANCE = 1e-12
#: Largest move of the target per continuation step [m] and [rad].
_STEP_M, _STEP_RAD = 0.01, 0.05


@dataclass(frozen=True, kw_only=True)
class LegMap:
    """Where leg i lives in the compiled model (indices are MuJoCo's).

    Attributes
    ----------
    slide_joint, slide_qadr, slide_dadr: the leg's slide joint and its qpos/dof addresses.
    sign: +1 if the slide's coordinate grows as the leg lengthens, −1 if it shrinks.
    q_home: the slide coordinate at home [m].
    home_length: the joint-centre distance at home [m] (the design's home length).
    actuator: the actuator on the slide, or −1 (forces applied as ``qfrc_applied``).
    force_per_actuator_force: leg force per unit of MuJoCo's ``actuator_force``
        (``sign · gear``) [N per actuator unit]; 1 for an unactuated slide.
    force_per_ctrl: leg force per unit of ``ctrl`` (``sign · gear · gain``) [N].
    base_point: the base joint centre in the world frame [m], (3,).
    platform_point: the platform joint centre in the platform body's frame [m], (3,).
    """

    slide_joint: int
    slide_qadr: int
    slide_dadr: int
    sign: float
    q_home: float
    home_length: float
    actuator: int
    force_per_actuator_force: float
    force_per_ctrl: float
    base_point: Array
    platform_point: Array


def _interpolate_rotation(R0: Array, R1: Array, s: float) -> Array:
    """``R0`` turned a fraction ``s`` of the way to ``R1`` (geodesic)."""
    return matrix_from_rotation_vector(s * rotation_vector_from_matrix(R1 @ R0.T)) @ R0


class ExternalKinematics:
    """A compiled model with its leg and platform maps (see the module docstring).

    Parameters
    ----------
    model: the ``mujoco.MjModel`` (auto-reset disabled by the caller).
    legs: the six :class:`LegMap`.
    platform_body: the platform body; its frame is the platform frame {P}.
    p_base, R_base: origin [m] and axes of the base frame {B} in the world
        (the frame of the body that carries the legs' first joints; fixed).
    home_qpos: the assembled home configuration, (nq,).

    Poses and twists in and out are of {P} in {B} (twist ``[v; ω]``, v of the
    {P} origin, both in {B} axes).  Holds one scratch ``MjData``; not thread-safe.
    """

    def __init__(self, model: Any, *, legs: tuple[LegMap, ...], platform_body: int,
                 p_base: Array, R_base: Array, home_qpos: Array) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.legs = legs
        self.platform_body = int(platform_body)
        self.p_base = np.asarray(p_base, dtype=np.float64)
        self.R_base = np.asarray(R_base, dtype=np.float64)
        self.home_qpos = np.array(home_qpos, dtype=np.float64)
        self.slide_qadr = np.array([leg.slide_qadr for leg in legs], dtype=np.int64)
        self.slide_dadr = np.array([leg.slide_dadr for leg in legs], dtype=np.int64)
        self.signs = np.array([leg.sign for leg in legs])
        self.q_home = np.array([leg.q_home for leg in legs])
        self.home_lengths = np.array([leg.home_length for leg in legs])
        eq_types = (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD))
        self._closures = [k for k in range(model.neq) if int(model.eq_type[k]) in eq_types]

    # ---------------------------------------------------------------- measurement

    def platform_frame(self, data: Any) -> tuple[Array, Array]:
        """Origin [m] and axes of {P} in the *world* from ``data``'s kinematics
        (``xpos``/``xmat`` must be current)."""
        b = self.platform_body
        return np.array(data.xpos[b]), data.xmat[b].reshape(3, 3).copy()

    def pose(self, data: Any) -> Array:
        """Platform pose ``[x, y, z, roll, pitch, yaw]`` of {P} in {B} [m, rad]."""
        x, R = self.platform_frame(data)
        return np.concatenate([self.R_base.T @ (x - self.p_base),
                               euler_from_matrix(self.R_base.T @ R)])

    def _world_target(self, pose: Array) -> tuple[Array, Array]:
        """The world position and axes of {P} at a pose in {B}."""
        return (self.p_base + self.R_base @ pose[:3],
                self.R_base @ matrix_from_euler(pose[3:]))

    def _world_twist(self, twist: Array) -> Array:
        return np.concatenate([self.R_base @ twist[:3], self.R_base @ twist[3:]])

    def encoder_lengths(self, qpos: Array) -> Array:
        """Leg lengths as the actuators' encoders read them [m], (6,)."""
        return self.home_lengths + self.signs * (np.asarray(qpos)[self.slide_qadr] - self.q_home)

    def centre_lengths(self, data: Any) -> Array:
        """Distances between each leg's two joint centres [m], (6,) (kinematics current)."""
        b = self.platform_body
        R_b = data.xmat[b].reshape(3, 3)
        out = np.empty(6)
        for i, leg in enumerate(self.legs):
            tip = data.xpos[b] + R_b @ leg.platform_point
            out[i] = float(np.linalg.norm(tip - leg.base_point))
        return out

    def closure_gaps(self, data: Any) -> tuple[float, float]:
        """Largest position gap [m] and rotation gap [rad] of the closing
        equalities (connect, weld) at ``data`` (after ``mj_fwdPosition``)."""
        rows = self._equality_rows(data)
        gap_m = gap_rad = 0.0
        for k, idx in rows.items():
            pos = np.asarray(data.efc_pos)[idx]
            gap_m = max(gap_m, float(np.linalg.norm(pos[:3])))
            if len(idx) == 6:
                scale = float(self.model.eq_data[k, 10]) or 1.0  # weld torquescale
                gap_rad = max(gap_rad, float(np.linalg.norm(pos[3:])) / scale)
        return gap_m, gap_rad

    # ---------------------------------------------------------------- Jacobians

    def _equality_rows(self, data: Any) -> dict[int, list[int]]:
        """Constraint rows of each active closing equality, by equality id."""
        nefc = int(data.nefc)
        types = np.asarray(data.efc_type[:nefc])
        ids = np.asarray(data.efc_id[:nefc])
        eq = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        rows: dict[int, list[int]] = {}
        for r in np.flatnonzero(types == eq).tolist():
            k = int(ids[r])
            if k in self._closures:
                rows.setdefault(k, []).append(r)
        return rows

    def _efc_dense(self, data: Any) -> Array:
        m = self.model
        nefc = int(data.nefc)
        if mujoco.mj_isSparse(m):
            J = np.zeros((nefc, m.nv))
            if nefc:
                mujoco.mju_sparse2dense(J, data.efc_J, data.efc_J_rownnz[:nefc],
                                        data.efc_J_rowadr[:nefc], data.efc_J_colind)
            return J
        return np.asarray(data.efc_J[: nefc * m.nv]).reshape(nefc, m.nv).copy()

    def closure_system(self, data: Any) -> tuple[Array, Array]:
        """Closure rows ``(J_c (nc, nv), residual (nc,))`` at ``data`` (after
        ``mj_fwdPosition``)."""
        rows = [r for idx in self._equality_rows(data).values() for r in idx]
        J = self._efc_dense(data)[rows]
        return J, np.asarray(data.efc_pos)[rows].copy()

    def platform_jacobian(self, data: Any) -> Array:
        """``[J_v; J_ω]`` (6, nv): velocity of the {P} origin and angular
        velocity of the platform, world axes."""
        m = self.model
        x, _ = self.platform_frame(data)
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        mujoco.mj_jac(m, data, jacp, jacr, np.ascontiguousarray(x), self.platform_body)
        return np.vstack([jacp, jacr])

    # ---------------------------------------------------------------- posing

    def solve_qpos(self, pose: ArrayLike | None = None, *, start: Array | None = None,
                   max_iterations: int = 40) -> Array:
        """Generalized positions (nq,) with the loops closed and {P} at ``pose``
        [m, rad] in {B} (None: only close the loops, from ``start``).

        Minimum-norm Gauss–Newton steps from ``start`` (default the home
        configuration), moving the target in steps of ≤ 10 mm / 0.05 rad so the
        solution stays on the start's assembly branch.  Raises
        ConvergenceError if the residual does not fall below 1e-12.
        """
        m, d = self.model, self.data
        q: Array = np.array(self.home_qpos if start is None else start, dtype=np.float64)
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q
        mujoco.mj_fwdPosition(m, d)
        if pose is None:
            return self._newton(q, None, None, max_iterations)
        x0, R0 = self.platform_frame(d)
        x1, R1 = self._world_target(np.asarray(pose, dtype=np.float64))
        dist = max(float(np.linalg.norm(x1 - x0)) / _STEP_M,
                   float(np.linalg.norm(rotation_vector_from_matrix(R1 @ R0.T))) / _STEP_RAD)
        n = max(1, math.ceil(dist))
        for k in range(1, n + 1):
            s = k / n
            q = self._newton(q, x0 + s * (x1 - x0), _interpolate_rotation(R0, R1, s),
                             max_iterations)
        return q

    def _newton(self, q: Array, x_target: Array | None, R_target: Array | None,
                max_iterations: int) -> Array:
        m, d = self.model, self.data
        dq = np.zeros(m.nv)
        for _ in range(max_iterations):
            d.qpos[:] = q
            mujoco.mj_fwdPosition(m, d)
            J, r = self.closure_system(d)
            if x_target is not None and R_target is not None:
                x, R = self.platform_frame(d)
                J = np.vstack([J, self.platform_jacobian(d)])
                r = np.concatenate([r, x - x_target,
                                    rotation_vector_from_matrix(R @ R_target.T)])
            if r.size == 0 or float(np.max(np.abs(r))) < POSING_TOLERANCE:
                return q
            dq[:] = -np.linalg.lstsq(J, r, rcond=None)[0]
            mujoco.mj_integratePos(m, q, dq, 1.0)
        raise ConvergenceError(
            f"could not pose the model: the loop-closure and pose residual is still "
            f"{float(np.max(np.abs(r))):.3g} after {max_iterations} iterations; the pose may "
            "be outside the mechanism's reach")

    def solve_qpos_from_lengths(self, lengths: ArrayLike, *, max_iterations: int = 40
                                ) -> Array:
        """Generalized positions (nq,) with the loops closed and the legs at
        ``lengths`` [m] (the encoder lengths, (6,)): the model's own forward
        kinematics, by the same minimum-norm Newton steps from home, the slide
        targets moved in steps of ≤ 10 mm."""
        m, d = self.model, self.data
        target = np.asarray(lengths, dtype=np.float64)
        q: Array = self.home_qpos.copy()
        start = self.encoder_lengths(q)
        n = max(1, math.ceil(float(np.max(np.abs(target - start))) / _STEP_M))
        rows = np.zeros((6, m.nv))
        for i, leg in enumerate(self.legs):
            rows[i, leg.slide_dadr] = leg.sign
        dq = np.zeros(m.nv)
        for k in range(1, n + 1):
            goal = start + (k / n) * (target - start)
            for _ in range(max_iterations):
                d.qpos[:] = q
                mujoco.mj_fwdPosition(m, d)
                J_c, r_c = self.closure_system(d)
                r = np.concatenate([r_c, self.encoder_lengths(q) - goal])
                if float(np.max(np.abs(r))) < POSING_TOLERANCE:
                    break
                dq[:] = -np.linalg.lstsq(np.vstack([J_c, rows]), r, rcond=None)[0]
                mujoco.mj_integratePos(m, q, dq, 1.0)
            else:
                raise ConvergenceError(
                    f"could not close the loops at leg lengths {np.round(goal, 6).tolist()} m "
                    f"(residual {float(np.max(np.abs(r))):.3g}); they may be outside the "
                    "mechanism's reach")
        return q

    def solve_qvel(self, qpos: Array, twist: ArrayLike | None) -> Array:
        """Velocities (nv,) at ``qpos`` with the loops' velocity constraints
        met and the platform moving with ``twist`` ``[v; ω]`` ({B} axes, v of
        the {P} origin) [m/s, rad/s]; minimum norm, so idle motions are at rest."""
        m, d = self.model, self.data
        if twist is None:
            return np.zeros(m.nv)
        d.qpos[:] = qpos
        mujoco.mj_fwdPosition(m, d)
        J_c, _ = self.closure_system(d)
        J = np.vstack([J_c, self.platform_jacobian(d)])
        rhs = np.concatenate([np.zeros(J_c.shape[0]),
                              self._world_twist(np.asarray(twist, dtype=np.float64))])
        return np.asarray(np.linalg.lstsq(J, rhs, rcond=None)[0])

    def check_stroke(self, qpos: Array, stroke: tuple[float, float]) -> None:
        """Raise UnreachablePoseError if an encoder length is outside ``stroke`` [m]."""
        lengths = self.encoder_lengths(qpos)
        lo, hi = stroke
        for i, ell in enumerate(lengths.tolist()):
            if not lo - 1e-12 <= ell <= hi + 1e-12:
                raise UnreachablePoseError(
                    f"leg {i} length {ell:.4f} m is outside the stroke [{lo:.4f}, {hi:.4f}] m "
                    "at the requested pose")

    # ---------------------------------------------------------------- rigid inverse dynamics

    def _motion_rows(self, q: Array) -> tuple[Array, Any]:
        m, d = self.model, self.data
        d.qpos[:] = q
        mujoco.mj_fwdPosition(m, d)
        J_c, _ = self.closure_system(d)
        return np.vstack([J_c, self.platform_jacobian(d)]), J_c.shape[0]

    def rigid_leg_forces(self, pose: ArrayLike, twist: ArrayLike | None = None,
                         twist_dot: ArrayLike | None = None, *, step: float = 1e-5
                         ) -> tuple[Array, float]:
        """Leg forces [N] (6,) that make the *rigid* model perform the platform
        motion, and the relative residual of the solve.

        Posed by :meth:`solve_qpos` and :meth:`solve_qvel` (idle motions at
        rest); ``q̈ = q̈_p + N z`` with ``q̈_p`` the minimum-norm solution of
        ``J q̈ = [0; twist_dot] − J̇ q̇`` (``J̇ q̇`` by a central difference of
        ``J q̇`` along ``q̇`` with a step of ``step`` seconds) and ``N`` the idle
        motions; then ``[B  J_cᵀ  −M N] [F; λ; z] = M q̈_p + bias − passive`` in
        least squares (unique for a mechanism whose legs drive the platform).
        """
        m, d = self.model, self.data
        tw = np.zeros(6) if twist is None else np.asarray(twist, dtype=np.float64)
        td = np.zeros(6) if twist_dot is None else np.asarray(twist_dot, dtype=np.float64)
        q = self.solve_qpos(pose)
        qd = self.solve_qvel(q, tw)
        jdqd = np.zeros(0)
        if np.any(qd != 0.0):
            qp, qm = q.copy(), q.copy()
            mujoco.mj_integratePos(m, qp, qd, step)
            mujoco.mj_integratePos(m, qm, qd, -step)
            Jp, _ = self._motion_rows(qp)
            Jm, _ = self._motion_rows(qm)
            jdqd = (Jp @ qd - Jm @ qd) / (2.0 * step)
        J, nc = self._motion_rows(q)
        J_c = J[:nc]
        rhs = np.concatenate([np.zeros(nc), self._world_twist(td)]) - \
            (jdqd if jdqd.size else 0.0)
        qdd = np.linalg.lstsq(J, rhs, rcond=None)[0]
        # idle motions: the null space of J
        _, sv, vt = np.linalg.svd(J)
        rank = int(np.sum(sv > 1e-10 * sv[0]))
        N = vt[rank:].T
        d.qvel[:] = qd
        mujoco.mj_fwdVelocity(m, d)
        Mqdd = np.zeros(m.nv)
        mujoco.mj_mulM(m, d, Mqdd, qdd)
        MN = np.zeros((m.nv, N.shape[1]))
        col = np.zeros(m.nv)
        for j in range(N.shape[1]):
            mujoco.mj_mulM(m, d, col, np.ascontiguousarray(N[:, j]))
            MN[:, j] = col
        B = np.zeros((m.nv, 6))
        for i, leg in enumerate(self.legs):
            B[leg.slide_dadr, i] = leg.sign
        A = np.hstack([B, J_c.T, -MN])
        b = Mqdd + d.qfrc_bias - d.qfrc_passive
        x = np.linalg.lstsq(A, b, rcond=None)[0]
        residual = float(np.linalg.norm(A @ x - b) / max(float(np.linalg.norm(b)), 1e-300))
        return x[:6].copy(), residual
