"""The compiled MuJoCo model of a design: compiling the MJCF, the index maps,
posing the model at platform states, and the rigid inverse dynamics oracle.

:func:`rigid_inverse_dynamics` is the oracle for the Newton–Euler model: the
rigid inverse dynamics of this very model (the ``[B J_cᵀ]`` solve, see
docs/plants.md; not ``mj_inverse``, whose constraint forces follow the soft
constraint model).  The MJCF text comes from :mod:`stewart.plants.mjcf`; the
plant that steps the model is :class:`stewart.plants.mujoco.MujocoPlant`.

Units: SI throughout ([m], [rad], [kg], [N], [s]).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..design import PlatformDesign
from ..errors import DependencyError, InputError, SingularityError, UnreachablePoseError
from ..kinematics import as_pose_array
from ..rotations import matrix_from_euler, rotation_z_to
from .mjcf import (
    MUJOCO_REQUIREMENT,
    BaseJoint,
    ConstraintSettings,
    build_mjcf,
    check_base_joint,
    check_timestep,
    quat_from_euler,
)

try:
    import mujoco
except ImportError as _exc:  # pragma: no cover - exercised only without mujoco
    raise DependencyError(MUJOCO_REQUIREMENT) from _exc

__all__ = [
    "JointState",
    "MujocoModel",
    "WARNING_NAMES",
    "cached_model",
    "compile_model",
    "export_mjcf",
    "forward_twist_dot",
    "joint_state",
    "platform_joint_friction_qfrc",
    "rigid_inverse_dynamics",
]

#: The MuJoCo warning names, by index of ``mjData.warning``.
WARNING_NAMES = tuple(
    name for name, _ in sorted(mujoco.mjtWarning.__members__.items(), key=lambda kv: kv[1].value)
    if name != "mjNWARNING"
)


# ----------------------------------------------------------------- joint state


@dataclass(frozen=True)
class JointState:
    """Generalized coordinates of the MuJoCo model at platform states (batched).

    Attributes
    ----------
    qpos: (N, nq) positions (free joint: position [m] and quaternion; hinges
        [rad] or ball quaternions; slides: length − home length [m]).
    qvel: (N, nv) velocities (free joint: v in the base frame [m/s], ω in the
        *body* frame [rad/s]; hinges [rad/s]; ball: local ω [rad/s]; slides [m/s]).
    qacc: (N, nv) the time derivatives of ``qvel``.
    """

    qpos: Array
    qvel: Array
    qacc: Array


def _cross(a: Array, b: Array) -> Array:
    return np.cross(a, b)


def _leg_state(design: PlatformDesign, pose: Array, twist: Array, twist_dot: Array
               ) -> tuple[Array, ...]:
    """Exact leg kinematics: l, l̇, l̈ and unit leg direction n, ṅ, n̈ (base frame).

    With ``r_i = R p_i``, ``L_i = x + r_i − b_i = l_i n_i``, platform joint
    velocity ``u_i = v + ω × r_i`` and acceleration
    ``a_i = v̇ + ω̇ × r_i + ω × (ω × r_i)``:
    ``l̇ = n·u``, ``ṅ = (u − l̇ n)/l``, ``l̈ = n·a + (|u|² − l̇²)/l``,
    ``n̈ = (a − l̈ n − 2 l̇ ṅ)/l``.
    """
    R = matrix_from_euler(pose[:, 3:])
    r = np.einsum("nab,ib->nia", R, design.platform_joints)
    L = pose[:, None, :3] + r - design.base_joints
    ell = np.linalg.norm(L, axis=-1)
    n = L / ell[..., None]
    v = twist[:, None, :3]
    w = np.broadcast_to(twist[:, None, 3:], r.shape)
    u = v + _cross(w, r)
    a = (twist_dot[:, None, :3] + _cross(np.broadcast_to(twist_dot[:, None, 3:], r.shape), r)
         + _cross(w, _cross(w, r)))
    ld = np.einsum("nia,nia->ni", n, u)
    nd = (u - ld[..., None] * n) / ell[..., None]
    ldd = np.einsum("nia,nia->ni", n, a) + (np.einsum("nia,nia->ni", u, u) - ld ** 2) / ell
    ndd = (a - ldd[..., None] * n - 2.0 * ld[..., None] * nd) / ell[..., None]
    return R, ell, ld, ldd, n, nd, ndd


def _batch3(pose: ArrayLike, twist: ArrayLike | None,
            twist_dot: ArrayLike | None) -> tuple[Array, Array, Array, tuple[int, ...]]:
    P = as_pose_array(pose)
    T = np.zeros_like(P) if twist is None else np.asarray(twist, dtype=np.float64)
    D = np.zeros_like(P) if twist_dot is None else np.asarray(twist_dot, dtype=np.float64)
    try:
        shape = np.broadcast_shapes(P.shape, T.shape, D.shape)
    except ValueError as exc:
        raise InputError(f"pose {P.shape}, twist {T.shape} and twist_dot {D.shape} do not "
                         "broadcast") from exc
    if shape[-1:] != (6,):
        raise InputError(f"pose, twist and twist_dot must have shape (..., 6), got {shape}")
    batch = shape[:-1]
    out = []
    for arr, name in ((P, "pose"), (T, "twist"), (D, "twist_dot")):
        flat = np.ascontiguousarray(np.broadcast_to(arr, shape).reshape(-1, 6))
        if not np.all(np.isfinite(flat)):
            k, j = (int(x) for x in np.argwhere(~np.isfinite(flat))[0])
            raise InputError(f"{name} must be finite: sample {k}, component {j} is {flat[k, j]}")
        out.append(flat)
    return out[0], out[1], out[2], batch


# ----------------------------------------------------------------- the compiled model


class MujocoModel:
    """A compiled MJCF of a design plus the index maps to pose it.

    Build with :func:`compile_model`.  Holds one ``MjModel`` and one scratch
    ``MjData``; not thread-safe (use one per thread).

    Attributes
    ----------
    design, base_joint, timestep, xml, model (``mujoco.MjModel``), data
    (``mujoco.MjData``), and the body/joint/site/dof indices used below.
    """

    def __init__(self, design: PlatformDesign, *, base_joint: BaseJoint = "universal",
                 timestep: float = 1e-3, constraints: ConstraintSettings | None = None) -> None:
        self.design = design
        self.base_joint: BaseJoint = base_joint
        self.constraints = constraints if constraints is not None else ConstraintSettings()
        self.xml = build_mjcf(design, base_joint=base_joint, timestep=timestep,
                              constraints=self.constraints)
        self.timestep = check_timestep(timestep)
        m = mujoco.MjModel.from_xml_string(self.xml)
        # Belt and braces: the XML already says autoreset="disable".
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self.model = m
        self.data = mujoco.MjData(m)
        self._index(m, base_joint)

    def _index(self, m: Any, base_joint: BaseJoint) -> None:
        """Body, site, qpos and dof addresses of the named elements of the MJCF."""

        def jid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name))

        def bid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name))

        def sid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name))

        free = jid("platform")
        self.platform_body = bid("platform")
        self.lower_bodies = np.array([bid(f"leg{i}_lower") for i in range(6)], dtype=np.int64)
        self.upper_bodies = np.array([bid(f"leg{i}_upper") for i in range(6)], dtype=np.int64)
        self.free_qadr = int(m.jnt_qposadr[free])
        self.free_dadr = int(m.jnt_dofadr[free])
        slides = [jid(f"leg{i}_slide") for i in range(6)]
        self.slide_qadr = np.array([m.jnt_qposadr[j] for j in slides], dtype=np.int64)
        self.slide_dadr = np.array([m.jnt_dofadr[j] for j in slides], dtype=np.int64)
        if base_joint == "universal":
            hx = [jid(f"leg{i}_base_x") for i in range(6)]
            hy = [jid(f"leg{i}_base_y") for i in range(6)]
            self.hinge_qadr = np.array([[m.jnt_qposadr[a], m.jnt_qposadr[c]]
                                        for a, c in zip(hx, hy, strict=True)], dtype=np.int64)
            self.hinge_dadr = np.array([[m.jnt_dofadr[a], m.jnt_dofadr[c]]
                                        for a, c in zip(hx, hy, strict=True)], dtype=np.int64)
            self.spin_dadr = np.zeros(0, dtype=np.int64)
        else:
            balls = [jid(f"leg{i}_base") for i in range(6)]
            self.ball_qadr = np.array([m.jnt_qposadr[j] for j in balls], dtype=np.int64)
            self.ball_dadr = np.array([m.jnt_dofadr[j] for j in balls], dtype=np.int64)
            # The ball's third local dof is the spin about the leg's own axis.
            self.spin_dadr = self.ball_dadr + 2
        self.tip_sites = np.array([sid(f"leg{i}_tip") for i in range(6)], dtype=np.int64)
        self.base_sites = np.array([sid(f"leg{i}_base_joint") for i in range(6)], dtype=np.int64)
        self.joint_sites = np.array([sid(f"platform_joint{i}") for i in range(6)],
                                    dtype=np.int64)
        self.actuator_dadr = np.array([m.jnt_dofadr[m.actuator_trnid[k, 0]] for k in range(6)],
                                      dtype=np.int64)
        if not np.array_equal(self.actuator_dadr, self.slide_dadr):
            raise AssertionError("actuator order does not match the legs")  # pragma: no cover

    @property
    def nv(self) -> int:
        """Number of degrees of freedom (24 universal, 30 spherical)."""
        return int(self.model.nv)

    def joint_state(self, pose: ArrayLike, twist: ArrayLike | None = None,
                    twist_dot: ArrayLike | None = None) -> JointState:
        """Generalized positions, velocities and accelerations at platform states.

        Computed from exact leg kinematics (no finite differences), so that
        the loop closure holds to round-off at position, velocity and
        acceleration level: hinge angles from each leg's direction ``d`` in its
        leg frame (``d = Rx(α) Ry(β) e_z = (sin β, −sin α cos β, cos α cos β)``),
        slide offsets from the lengths, the free joint from the pose with the
        angular velocity rotated into the platform (body) frame.  With ball
        base joints the idle spin rate and its acceleration are set to zero.

        Parameters: pose [m, rad], twist [m/s, rad/s], twist_dot [m/s^2,
        rad/s^2], base frame, broadcast to (..., 6).  Returns flattened (N, ·)
        arrays.
        """
        P, T, D, _ = _batch3(pose, twist, twist_dot)
        return _joint_state_flat(self, P, T, D)

    def pose_data(self, data: Any, pose: ArrayLike, twist: ArrayLike | None = None) -> None:
        """Reset ``data`` (time 0, warnings, controls and applied forces cleared)
        and put it at one platform state, ``pose`` [m, rad] and ``twist``
        [m/s, rad/s] (default rest), with the loop closure exact.  The caller
        runs ``mj_forward`` (or the part of it it needs).

        Raises InputError on a bad state and UnreachablePoseError if a leg
        length is outside the stroke, before ``data`` is touched.
        """
        js = self.joint_state(pose, twist, None)
        mujoco.mj_resetData(self.model, data)
        data.qpos[:] = js.qpos[0]
        data.qvel[:] = js.qvel[0]

    def closure_error(self, data: Any = None) -> float:
        """Max distance [m] between the connected sites (leg tip vs platform
        joint) of ``data`` (default :attr:`data`); refreshes kinematics first
        because after ``mj_step`` the site positions are those of the previous state."""
        dd = self.data if data is None else data
        mujoco.mj_kinematics(self.model, dd)
        x = dd.site_xpos
        gap = x[self.tip_sites] - x[self.joint_sites]
        return float(np.max(np.linalg.norm(gap, axis=1)))

    def equality_jacobian(self, data: Any = None) -> Array:
        """The equality (closure) rows of ``efc_J``, (18, nv), of the current
        constraint set (after ``mj_fwdPosition``/``mj_forward``)."""
        dd = self.data if data is None else data
        nefc = int(dd.nefc)
        J = np.asarray(dd.efc_J[: nefc * self.nv]).reshape(nefc, self.nv)
        rows = np.asarray(dd.efc_type[:nefc]) == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        out = J[rows].copy()
        if out.shape[0] != 18:
            raise AssertionError(  # pragma: no cover
                f"expected 18 closure rows, got {out.shape[0]}")
        return out


def _universal_angles(mm: MujocoModel, dv: Array, dvd: Array, dvdd: Array, qpos: Array,
                      qvel: Array, qacc: Array) -> None:
    """Hinge angles α, β and their rates from the leg direction ``dv`` (and its
    derivatives) in each leg frame, written into the joint-state arrays."""
    s, c = -dv[..., 1], dv[..., 2]
    sd, cd = -dvd[..., 1], dvd[..., 2]
    sdd, cdd = -dvdd[..., 1], dvdd[..., 2]
    rho2 = s * s + c * c  # = cos²β
    if np.any(rho2 < 1e-12):
        k, i = (int(x) for x in np.argwhere(rho2 < 1e-12)[0])
        raise SingularityError(
            f"leg {i} (sample {k}) is at 90 deg from its home direction about the second "
            "base hinge: the universal joint is singular there"
        )
    cb = np.sqrt(rho2)
    alpha = np.arctan2(s, c)
    beta = np.arctan2(dv[..., 0], cb)
    sb = dv[..., 0]
    beta_d = dvd[..., 0] / cb
    beta_dd = (dvdd[..., 0] + sb * beta_d ** 2) / cb
    alpha_d = (sd * c - s * cd) / rho2
    alpha_dd = (sdd * c - s * cdd) / rho2 - 2.0 * alpha_d * (s * sd + c * cd) / rho2
    qpos[:, mm.hinge_qadr[:, 0]] = alpha
    qpos[:, mm.hinge_qadr[:, 1]] = beta
    qvel[:, mm.hinge_dadr[:, 0]] = alpha_d
    qvel[:, mm.hinge_dadr[:, 1]] = beta_d
    qacc[:, mm.hinge_dadr[:, 0]] = alpha_dd
    qacc[:, mm.hinge_dadr[:, 1]] = beta_dd


def _ball_angles(mm: MujocoModel, dv: Array, n: Array, nd: Array, ndd: Array, qpos: Array,
                 qvel: Array, qacc: Array) -> None:
    """Ball quaternions (swing only, no spin) and local angular velocities and
    accelerations of the lower legs, written into the joint-state arrays."""
    F = mm.design.leg_frames
    N = dv.shape[0]
    Q = rotation_z_to(dv.reshape(-1, 3)).reshape(N, 6, 3, 3)  # swing only, no spin
    quat = np.empty((N, 6, 4))
    tmp = np.empty(4)
    for k in range(N):
        for i in range(6):
            mujoco.mju_mat2Quat(tmp, np.ascontiguousarray(Q[k, i]).ravel())
            quat[k, i] = tmp
    Qw = np.einsum("iab,nibc->niac", F, Q)  # lower body orientation in the base frame
    omega = _cross(n, nd)                   # leg angular velocity with zero spin
    omega_dot = _cross(n, ndd)              # its derivative (spin acceleration zero)
    for j in range(4):
        qpos[:, mm.ball_qadr + j] = quat[..., j]
    for j in range(3):
        qvel[:, mm.ball_dadr + j] = np.einsum("niba,nib->nia", Qw, omega)[..., j]
        qacc[:, mm.ball_dadr + j] = np.einsum("niba,nib->nia", Qw, omega_dot)[..., j]


def _joint_state_flat(mm: MujocoModel, P: Array, T: Array, D: Array) -> JointState:
    design = mm.design
    m = mm.model
    N = P.shape[0]
    R, ell, ld, ldd, n, nd, ndd = _leg_state(design, P, T, D)
    lo, hi = design.stroke
    qpos = np.zeros((N, m.nq))
    qvel = np.zeros((N, m.nv))
    qacc = np.zeros((N, m.nv))
    fq, fd = mm.free_qadr, mm.free_dadr
    qpos[:, fq:fq + 3] = P[:, :3]
    qpos[:, fq + 3:fq + 7] = quat_from_euler(P[:, 3:])
    qvel[:, fd:fd + 3] = T[:, :3]
    # Free-joint angular velocity is in the BODY frame: ω_body = Rᵀ ω; and
    # d/dt(Rᵀ ω) = Rᵀ ω̇ because Ṙᵀ ω = −Rᵀ [ω]× ω = 0.
    qvel[:, fd + 3:fd + 6] = np.einsum("nba,nb->na", R, T[:, 3:])
    qacc[:, fd:fd + 3] = D[:, :3]
    qacc[:, fd + 3:fd + 6] = np.einsum("nba,nb->na", R, D[:, 3:])
    qpos[:, mm.slide_qadr] = ell - design.home_lengths
    qvel[:, mm.slide_dadr] = ld
    qacc[:, mm.slide_dadr] = ldd
    F = design.leg_frames  # (6, 3, 3): columns = leg-frame axes in the base frame
    dv = np.einsum("iba,nib->nia", F, n)     # leg direction in its leg frame
    if mm.base_joint == "universal":
        dvd = np.einsum("iba,nib->nia", F, nd)
        dvdd = np.einsum("iba,nib->nia", F, ndd)
        _universal_angles(mm, dv, dvd, dvdd, qpos, qvel, qacc)
    else:
        _ball_angles(mm, dv, n, nd, ndd, qpos, qvel, qacc)
    bad = (ell < lo - 1e-9) | (ell > hi + 1e-9)
    if np.any(bad):
        k, i = (int(x) for x in np.argwhere(bad)[0])
        raise UnreachablePoseError(
            f"leg {i} length {ell[k, i]:.6f} m (sample {k}) is outside the stroke "
            f"[{lo:.4f}, {hi:.4f}] m; the MuJoCo model cannot be posed there"
        )
    return JointState(qpos=qpos, qvel=qvel, qacc=qacc)


def joint_state(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike | None = None,
                twist_dot: ArrayLike | None = None, *, base_joint: BaseJoint = "universal"
                ) -> JointState:
    """:meth:`MujocoModel.joint_state` for the (cached) model of ``design``."""
    return cached_model(design, base_joint).joint_state(pose, twist, twist_dot)


_MODEL_CACHE: dict[tuple[int, str], tuple[weakref.ref[PlatformDesign], MujocoModel]] = {}


def compile_model(design: PlatformDesign, *, base_joint: BaseJoint = "universal",
                  timestep: float = 1e-3, constraints: ConstraintSettings | None = None
                  ) -> MujocoModel:
    """Compile :func:`~stewart.plants.mjcf.build_mjcf` of ``design`` into a
    :class:`MujocoModel`."""
    check_base_joint(base_joint)
    return MujocoModel(design, base_joint=base_joint, timestep=timestep, constraints=constraints)


def cached_model(design: PlatformDesign, base_joint: str) -> MujocoModel:
    """The default-settings :class:`MujocoModel` of ``design`` (1 ms step),
    compiled once per design object and base joint (the cache holds the design
    weakly); what the module-level helpers use when not given a model."""
    check_base_joint(base_joint)
    key = (id(design), base_joint)
    hit = _MODEL_CACHE.get(key)
    if hit is not None and hit[0]() is design:
        return hit[1]
    if len(_MODEL_CACHE) > 16:
        for k in [k for k, (ref, _) in _MODEL_CACHE.items() if ref() is None]:
            del _MODEL_CACHE[k]
    mm = compile_model(design, base_joint=base_joint)  # type: ignore[arg-type]
    _MODEL_CACHE[key] = (weakref.ref(design), mm)
    return mm


def export_mjcf(design: PlatformDesign, path: str | Path, *,
                base_joint: BaseJoint = "universal", timestep: float = 1e-3) -> Path:
    """Write :func:`~stewart.plants.mjcf.build_mjcf` of ``design`` to ``path``
    (checked to compile) and return it.

    The file opens in MuJoCo's own viewer: ``python -m mujoco.viewer --mjcf FILE``.
    """
    xml = build_mjcf(design, base_joint=base_joint, timestep=timestep)
    mujoco.MjModel.from_xml_string(xml)  # refuse to write a file MuJoCo cannot load
    out = Path(path)
    out.write_text(xml, encoding="utf-8")
    return out


# ----------------------------------------------------------------- rigid inverse dynamics


def platform_joint_friction_qfrc(mm: MujocoModel, out: Array) -> None:
    """Generalized force [N, N m] of the platform-joint friction ``Cs`` at the
    state in ``mm.data`` (after ``mj_fwdVelocity``), added into ``out`` (nv,).

    Torque ``−Cs (ω_upper,i − ω_platform)`` on each upper leg part and the
    opposite on the platform (base-frame vectors; ``cvel[:, :3]`` is each
    body's angular velocity in world axes)."""
    cs = mm.design.friction.platform_joint
    if cs == 0.0:
        return
    m, d = mm.model, mm.data
    wp = d.cvel[mm.platform_body, :3]
    zero = np.zeros(3)
    total = np.zeros(3)
    for b in mm.upper_bodies:
        tau = -cs * (d.cvel[b, :3] - wp)
        total -= tau
        mujoco.mj_applyFT(m, d, zero, tau, d.xipos[b], int(b), out)
    mujoco.mj_applyFT(m, d, zero, total, d.xipos[mm.platform_body], mm.platform_body, out)


def _actuator_map(mm: MujocoModel) -> Array:
    """Dense actuator moment map B (nv, 6) from MuJoCo's sparse ``actuator_moment``."""
    m, d = mm.model, mm.data
    dense = np.zeros((m.nu, m.nv))
    mujoco.mju_sparse2dense(dense, d.actuator_moment, d.moment_rownnz, d.moment_rowadr,
                            d.moment_colind)
    return dense.T.copy()


def _wrench_batch(wrench: ArrayLike | None, batch: tuple[int, ...], N: int) -> Array:
    """The external wrench broadcast to the (N, 6) samples, checked finite."""
    if wrench is None:
        return np.zeros((N, 6))
    w_arr = np.asarray(wrench, dtype=np.float64)
    try:
        Wr = np.ascontiguousarray(np.broadcast_to(w_arr, batch + (6,)).reshape(-1, 6))
    except ValueError as exc:
        raise InputError(f"wrench shape {w_arr.shape} does not broadcast to "
                         f"{batch + (6,)}") from exc
    if not np.all(np.isfinite(Wr)):
        raise InputError("wrench must be finite")
    return Wr


def _closed_chain_system(mm: MujocoModel, js: JointState, Wr: Array) -> tuple[Array, Array]:
    """Per sample the square system ``A [F; λ; s̈] = rhs`` of
    :func:`rigid_inverse_dynamics`: A (N, nv, nv), rhs (N, nv)."""
    m, d = mm.model, mm.data
    nv = m.nv
    N = js.qpos.shape[0]
    A = np.empty((N, nv, nv))
    rhs = np.empty((N, nv))
    Mqdd = np.empty(nv)
    q_extra = np.empty(nv)
    unit = np.zeros(nv)
    for k in range(N):
        d.qpos[:] = js.qpos[k]
        d.qvel[:] = js.qvel[k]
        mujoco.mj_fwdPosition(m, d)   # kinematics, mass matrix, closure Jacobian
        mujoco.mj_fwdVelocity(m, d)   # cvel, qfrc_bias, qfrc_passive
        mujoco.mj_mulM(m, d, Mqdd, js.qacc[k])
        q_extra[:] = 0.0
        platform_joint_friction_qfrc(mm, q_extra)
        if np.any(Wr[k] != 0.0):
            mujoco.mj_applyFT(m, d, np.ascontiguousarray(Wr[k, :3]),
                              np.ascontiguousarray(Wr[k, 3:]), d.xpos[mm.platform_body],
                              mm.platform_body, q_extra)
        rhs[k] = Mqdd + d.qfrc_bias - d.qfrc_passive - q_extra
        if k == 0:
            B = _actuator_map(mm)  # motors with gear 1: constant
        A[k, :, :6] = B
        A[k, :, 6:24] = mm.equality_jacobian().T
        for j, dof in enumerate(mm.spin_dadr):
            unit[:] = 0.0
            unit[dof] = 1.0
            mujoco.mj_mulM(m, d, Mqdd, unit)
            A[k, :, 24 + j] = -Mqdd
    return A, rhs


def rigid_inverse_dynamics(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike,
                           twist_dot: ArrayLike, wrench: ArrayLike | None = None, *,
                           model: MujocoModel | None = None,
                           base_joint: BaseJoint = "universal") -> Array:
    """Leg forces [N] that produce a platform motion in the *rigid* MuJoCo model.

    The oracle for :func:`stewart.dynamics.inverse_dynamics` (docs/plants.md).
    At each sample the model is posed exactly (positions, velocities and
    accelerations of every joint consistent with the loop closure, from
    :meth:`MujocoModel.joint_state`) and the rigid equations of motion of the
    tree with closure forces are solved::

        [B  J_cᵀ] [F; λ] = M q̈ + qfrc_bias − qfrc_passive − Q_Cs − J_Wᵀ W

    with ``B`` the actuator moment map, ``J_c`` the 18 closure rows of
    ``efc_J``, ``M q̈`` from ``mj_mulM``, ``qfrc_bias`` gravity and velocity
    products, ``qfrc_passive`` the joint damping ``Cp``/``Cu``, ``Q_Cs`` the
    platform-joint friction and ``W`` the external wrench.  ``mj_inverse`` is
    not used: its constraint forces follow MuJoCo's soft constraint model.
    The system is square for universal base joints (nv = 24).  With ball
    base joints the six idle spin accelerations ``s̈`` are extra unknowns
    (columns ``−M e_spin``; spin moves no closure point, so ``J_c e_spin = 0``)
    and the system is again square (30 × 30).

    Parameters
    ----------
    design: the platform.
    pose: ``[x, y, z, roll, pitch, yaw]`` [m, rad], (..., 6).
    twist: ``[v; ω]`` base frame [m/s, rad/s], (..., 6).
    twist_dot: ``[v̇; ω̇]`` base frame [m/s^2, rad/s^2], (..., 6).
    wrench: external ``[f; m]`` on the platform [N, N m], base frame, moment
        about the platform origin, (..., 6) or None.
    model: a :class:`MujocoModel` to reuse (must be of this design); default a
        cached model of ``design``.
    base_joint: used when ``model`` is None.

    Returns
    -------
    forces (..., 6) [N], positive extends the leg (not clipped to the limit).
    """
    mm = model if model is not None else cached_model(design, base_joint)
    if mm.design is not design and mm.design != design:
        raise InputError("model was compiled for a different design than the one given")
    P, T, D, batch = _batch3(pose, twist, twist_dot)
    Wr = _wrench_batch(wrench, batch, P.shape[0])
    js = _joint_state_flat(mm, P, T, D)
    A, rhs = _closed_chain_system(mm, js, Wr)
    try:
        x = np.linalg.solve(A, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError as exc:
        raise SingularityError(
            "the closed-chain equations are singular at one of the poses (a kinematic "
            "singularity of the platform); move away from it"
        ) from exc
    return x[:, :6].reshape(batch + (6,))


def forward_twist_dot(model: MujocoModel, pose: ArrayLike, twist: ArrayLike,
                      forces: ArrayLike, wrench: ArrayLike | None = None) -> Array:
    """Platform acceleration ``[v̇; ω̇]`` (base frame) [m/s^2, rad/s^2] that
    MuJoCo's own forward dynamics (soft constraints) gives at one state.

    The model is posed at ``pose``/``twist`` (closure exact to round-off, so
    the soft constraints' position and velocity terms vanish), the actuators
    are set to ``forces`` [N] (clipped by MuJoCo's ctrlrange), ``Cs`` and the
    external wrench are applied as in :class:`MujocoPlant`, and ``mj_forward``
    is run.  Used to check :func:`rigid_inverse_dynamics` the other way round;
    the soft constraints leave an error ∝ (1 − dmin)/dmin of the impedance.
    """
    P, T, _, _ = _batch3(pose, twist, None)
    if P.shape[0] != 1:
        raise InputError("forward_twist_dot takes one state")
    js = _joint_state_flat(model, P, T, np.zeros_like(P))
    m, d = model.model, model.data
    mujoco.mj_resetData(m, d)
    d.qpos[:] = js.qpos[0]
    d.qvel[:] = js.qvel[0]
    mujoco.mj_fwdPosition(m, d)
    mujoco.mj_fwdVelocity(m, d)
    q_extra = np.zeros(m.nv)
    platform_joint_friction_qfrc(model, q_extra)
    if wrench is not None:
        W = np.asarray(wrench, dtype=float).reshape(6)
        mujoco.mj_applyFT(m, d, np.ascontiguousarray(W[:3]), np.ascontiguousarray(W[3:]),
                          d.xpos[model.platform_body], model.platform_body, q_extra)
    d.qfrc_applied[:] = q_extra
    d.ctrl[:] = np.asarray(forces, dtype=float).reshape(6)
    mujoco.mj_forward(m, d)
    fd = model.free_dadr
    R = d.xmat[model.platform_body].reshape(3, 3)
    out = np.concatenate([d.qacc[fd:fd + 3], R @ d.qacc[fd + 3:fd + 6]])
    d.qfrc_applied[:] = 0.0
    return out
