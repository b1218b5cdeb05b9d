"""The independent multibody plant: a MuJoCo model generated from any design.

This is the project's stand-in for the paper's ADAMS model (§II-D): a
multibody simulation that shares *no* dynamics code with
:mod:`stewart.dynamics`.  What it shares is only the geometry and the mass
properties of the :class:`~stewart.design.PlatformDesign`.

Model (docs/plants.md has the full story and the pitfalls of DESIGN §7):

* per leg a *lower* body at the base joint whose frame is built by MuJoCo's
  ``zaxis=`` from the home leg direction (so it equals ``design.leg_frames[i]``),
  a universal joint = hinge about leg-frame x, then a nested hinge about the
  rotated y (or a ball joint, ``base_joint="spherical"``), and an *upper* body on
  a slide along the leg's z axis, placed so that at the home pose its origin
  is the platform joint centre (slide ``qpos`` = leg length − home length);
* the platform on a free joint; each loop closed by an equality ``connect``
  between the leg tip site and the platform joint site;
* stiff closure and stroke-limit settings (``solref = 0.002 1``,
  ``solimp = 0.99 0.999 0.0001 0.5 2``), contacts off, joint damping ``Cp`` on
  the slides and ``Cu`` on the base joints, the platform-joint friction ``Cs``
  as a passive torque applied each step, motors on the slides limited to the
  actuator force, implicitfast integrator, Newton solver, 1 ms steps;
* the XML is generated *assembled* at ``design.home_pose``: a ``connect``
  snaps whatever gap it finds at t = 0.

:func:`rigid_inverse_dynamics` is the oracle for the Newton–Euler model: the
rigid inverse dynamics of this very model (DESIGN §7; not ``mj_inverse``,
whose constraint forces follow the soft constraint model).

Units: SI throughout ([m], [rad], [kg], [N], [s]).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import kernel
from .._types import Array
from ..design import PlatformDesign, RigidBody
from ..errors import (
    DependencyError,
    InputError,
    PlantDivergenceError,
    SingularityError,
    UnreachablePoseError,
)
from ..kinematics import as_pose_array
from ..rotations import matrix_from_euler
from .base import Measurement, MeasurementNoise, Plant, SeededNoise, check_forces

try:
    import mujoco
except ImportError as _exc:  # pragma: no cover - exercised only without mujoco
    raise DependencyError(
        "the MuJoCo plant needs the 'mujoco' package (4.0.x): "
        "pip install 'mujoco>=4.0,<4.1'  (or: pip install -e '.[mujoco]')"
    ) from _exc

__all__ = [
    "BaseJoint",
    "ConstraintSettings",
    "MujocoModel",
    "MujocoPlant",
    "JointState",
    "build_mjcf",
    "compile_model",
    "export_mjcf",
    "joint_state",
    "rigid_inverse_dynamics",
    "forward_twist_dot",
]

IntArray = NDArray[np.int64]

#: Base joint kinds: two hinges (the paper's universal joint) or a ball.
BaseJoint = Literal["universal", "spherical"]
_BASE_JOINTS = ("universal", "spherical")

#: The MuJoCo warning names, by index of ``mjData.warning``.
_WARNING_NAMES = tuple(
    name for name, _ in sorted(mujoco.mjtWarning.__members__.items(), key=lambda kv: kv[1].value)
    if name != "mjNWARNING"
)


# ----------------------------------------------------------------- settings


def _check_solref(value: tuple[float, ...], name: str) -> tuple[float, float]:
    try:
        tc, ratio = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be (timeconst [s], dampratio), got {value!r}") from exc
    if not (math.isfinite(tc) and math.isfinite(ratio) and tc > 0.0 and ratio > 0.0):
        raise InputError(f"{name} must be two positive finite numbers, got ({tc}, {ratio})")
    return tc, ratio


def _check_solimp(value: tuple[float, ...], name: str) -> tuple[float, float, float, float, float]:
    try:
        vals = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be 5 numbers (dmin dmax width mid power)") from exc
    if len(vals) != 5 or not all(math.isfinite(v) for v in vals):
        raise InputError(f"{name} must be 5 finite numbers (dmin dmax width mid power), "
                         f"got {value!r}")
    dmin, dmax, width, mid, power = vals
    # MuJoCo clamps impedance to [0.0001, 0.9999] silently; refuse instead.
    if not (0.0001 <= dmin <= 0.9999 and 0.0001 <= dmax <= 0.9999):
        raise InputError(f"{name}: dmin {dmin} and dmax {dmax} must lie in [0.0001, 0.9999]")
    if width <= 0.0 or not 0.0 < mid < 1.0 or power < 1.0:
        raise InputError(f"{name}: need width > 0 m, 0 < mid < 1, power >= 1; got {vals}")
    return dmin, dmax, width, mid, power


@dataclass(frozen=True, kw_only=True)
class ConstraintSettings:
    """Stiffness of the loop closures and stroke limits, and the solver settings.

    MuJoCo's constraints are soft; the defaults let a loop stretch ≈ 0.3 mm
    under 13 N and a stroke limit give way ≈ 20 mm (DESIGN §7).  These values
    hold the closure to ≈ 1 µm and the stops to a fraction of a millimetre.

    Attributes
    ----------
    closure_solref: ``(timeconst [s], dampratio)`` of the ``connect``
        equalities; timeconst must be ≥ 2 × timestep (MuJoCo clamps it
        silently otherwise, so :func:`build_mjcf` refuses).
    closure_solimp: ``(dmin, dmax, width [m], mid, power)`` impedance.
    limit_solref, limit_solimp: the same for the slide (stroke) limits.
    iterations: Newton solver iteration cap.
    tolerance: Newton solver tolerance (on the cost improvement).
    """

    closure_solref: tuple[float, float] = (0.002, 1.0)
    closure_solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 0.0001, 0.5, 2.0)
    limit_solref: tuple[float, float] = (0.002, 1.0)
    limit_solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 0.0001, 0.5, 2.0)
    iterations: int = 50
    tolerance: float = 1e-10

    def __post_init__(self) -> None:
        object.__setattr__(self, "closure_solref",
                           _check_solref(self.closure_solref, "closure_solref"))
        object.__setattr__(self, "limit_solref", _check_solref(self.limit_solref, "limit_solref"))
        object.__setattr__(self, "closure_solimp",
                           _check_solimp(self.closure_solimp, "closure_solimp"))
        object.__setattr__(self, "limit_solimp", _check_solimp(self.limit_solimp, "limit_solimp"))
        if int(self.iterations) != self.iterations or self.iterations < 1:
            raise InputError(f"iterations must be a positive integer, got {self.iterations}")
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0.0):
            raise InputError(f"tolerance must be >= 0, got {self.tolerance}")


# ----------------------------------------------------------------- MJCF


def _fmt(x: float) -> str:
    # repr is the shortest string that round-trips the double exactly, so the
    # XML reproduces the design bit for bit (the assembly must be exact).
    return repr(float(x))


def _vec(v: ArrayLike) -> str:
    return " ".join(_fmt(x) for x in np.asarray(v, dtype=float).ravel())


def _inertial(body: RigidBody) -> str:
    inertia = body.inertia
    full = (inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
            inertia[1, 2])
    return (f'<inertial pos="{_vec(body.com)}" mass="{_fmt(body.mass)}" '
            f'fullinertia="{_vec(full)}"/>')


def _quat_from_euler(euler: Array) -> Array:
    """Unit quaternion ``[w, x, y, z]`` of ``Rz(ψ) Ry(θ) Rx(φ)``, shape (..., 4)."""
    h = 0.5 * np.asarray(euler, dtype=float)
    cr, sr = np.cos(h[..., 0]), np.sin(h[..., 0])
    cp, sp = np.cos(h[..., 1]), np.sin(h[..., 1])
    cy, sy = np.cos(h[..., 2]), np.sin(h[..., 2])
    return np.stack([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy], axis=-1)


def _check_base_joint(base_joint: str) -> None:
    if base_joint not in _BASE_JOINTS:
        raise InputError(f"base_joint must be one of {_BASE_JOINTS}, got {base_joint!r}")


def _check_timestep(timestep: float) -> float:
    ts = float(timestep)
    if not (math.isfinite(ts) and 0.0 < ts <= 0.01):
        raise InputError(f"timestep must be in (0, 0.01] s, got {timestep!r} s")
    return ts


def build_mjcf(design: PlatformDesign, *, base_joint: BaseJoint = "universal",
               timestep: float = 1e-3, constraints: ConstraintSettings | None = None) -> str:
    """MJCF text of ``design``, assembled at ``design.home_pose``.

    Parameters
    ----------
    design:
        Any platform design (asymmetric layouts, offset COMs, full inertias).
    base_joint:
        ``"universal"`` (hinge about leg-frame x, then about the rotated y;
        nv = 24) or ``"spherical"`` (a ball joint; adds an idle spin of each
        leg about its axis, nv = 30).
    timestep:
        Integration step [s].
    constraints:
        Closure/limit stiffness and solver settings (defaults of
        :class:`ConstraintSettings`).

    Returns
    -------
    The XML as a string.  Names: bodies ``platform``, ``leg{i}_lower``,
    ``leg{i}_upper``; joints ``platform``, ``leg{i}_base_x``/``leg{i}_base_y``
    (or ``leg{i}_base``), ``leg{i}_slide``; sites ``leg{i}_base_joint``,
    ``leg{i}_tip``, ``platform_joint{i}``; actuators ``leg{i}``.

    Raises
    ------
    InputError: bad base joint, timestep, or a ``solref`` time constant below
        2 × timestep (MuJoCo would clamp it silently).
    """
    _check_base_joint(base_joint)
    ts = _check_timestep(timestep)
    cs = constraints if constraints is not None else ConstraintSettings()
    for name, ref in (("closure_solref", cs.closure_solref), ("limit_solref", cs.limit_solref)):
        if ref[0] < 2.0 * ts * (1.0 - 1e-12):
            raise InputError(
                f"{name} time constant {ref[0]} s is below 2 x timestep = {2 * ts} s; MuJoCo "
                "would silently clamp it. Raise the time constant or lower the timestep"
            )

    b = design.base_joints
    p = design.platform_joints
    home = design.home_pose
    u = design.home_directions
    lengths = design.home_lengths
    lo, hi = design.stroke
    radius = 0.5 * design.leg_diameter if design.leg_diameter > 0 else 0.005
    # Visual part lengths: overlap at full extension, never poke through a joint.
    part = max(min(0.96 * lo, 0.52 * hi), 1e-3)
    base_r = float(np.max(np.hypot(b[:, 0], b[:, 1]))) + 0.02
    plat_r = float(np.max(np.hypot(p[:, 0], p[:, 1]))) + 0.01
    fr = design.friction
    force = design.actuator.force
    quat = _quat_from_euler(home[3:])
    sref_c = _vec(cs.closure_solref)
    simp_c = _vec(cs.closure_solimp)
    sref_l = _vec(cs.limit_solref)
    simp_l = _vec(cs.limit_solimp)
    centre = 0.5 * (home[:3] + np.array([0.0, 0.0, float(np.mean(b[:, 2]))]))
    extent = max(float(np.max(lengths)), base_r) * 1.5

    out: list[str] = []
    w = out.append
    w(f'<mujoco model="stewart: {_xml_escape(design.name)} ({base_joint} base joints)">')
    w("  <!-- Generated by stewart.plants.mujoco.build_mjcf, assembled at the design's home")
    w("       pose. SI units. Masses from the explicit <inertial> elements, not geoms. -->")
    w('  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>')
    w(f'  <option timestep="{_fmt(ts)}" gravity="{_vec(design.gravity)}" '
      f'integrator="implicitfast" solver="Newton" iterations="{int(cs.iterations)}" '
      f'tolerance="{_fmt(cs.tolerance)}" jacobian="dense">')
    w('    <flag contact="disable" autoreset="disable"/>')
    w("  </option>")
    w(f'  <statistic center="{_vec(centre)}" extent="{_fmt(extent)}"/>')
    w("  <default>")
    w('    <geom contype="0" conaffinity="0"/>')
    w('    <site size="0.006" rgba="0.9 0.2 0.2 1"/>')
    w("  </default>")
    w("  <worldbody>")
    w('    <light name="top" pos="0 0 2" dir="0 0 -1" directional="true"/>')
    w(f'    <geom name="base_plate" type="cylinder" size="{_fmt(base_r)} 0.005" '
      f'pos="0 0 {_fmt(float(np.min(b[:, 2])) - 0.006)}" rgba="0.5 0.5 0.55 1"/>')
    w(f'    <body name="platform" pos="{_vec(home[:3])}" quat="{_vec(quat)}">')
    w('      <freejoint name="platform"/>')
    w(f"      {_inertial(design.platform)}")
    w(f'      <geom name="platform_disc" type="cylinder" size="{_fmt(plat_r)} 0.005" '
      f'pos="0 0 {_fmt(float(np.max(p[:, 2])) + 0.006)}" rgba="0.2 0.5 0.8 1"/>')
    for i in range(6):
        w(f'      <site name="platform_joint{i}" pos="{_vec(p[i])}"/>')
    w("    </body>")
    for i in range(6):
        w(f'    <body name="leg{i}_lower" pos="{_vec(b[i])}" zaxis="{_vec(u[i])}">')
        if base_joint == "universal":
            w(f'      <joint name="leg{i}_base_x" type="hinge" axis="1 0 0" '
              f'damping="{_fmt(fr.base_joint)}"/>')
            w(f'      <joint name="leg{i}_base_y" type="hinge" axis="0 1 0" '
              f'damping="{_fmt(fr.base_joint)}"/>')
        else:
            w(f'      <joint name="leg{i}_base" type="ball" damping="{_fmt(fr.base_joint)}"/>')
        w(f"      {_inertial(design.lower_leg)}")
        w(f'      <geom name="leg{i}_lower" type="capsule" fromto="0 0 0 0 0 {_fmt(part)}" '
          f'size="{_fmt(radius)}" rgba="0.8 0.6 0.2 1"/>')
        w(f'      <site name="leg{i}_base_joint"/>')
        w(f'      <body name="leg{i}_upper" pos="0 0 {_fmt(lengths[i])}">')
        w(f'        <joint name="leg{i}_slide" type="slide" axis="0 0 1" '
          f'range="{_fmt(lo - lengths[i])} {_fmt(hi - lengths[i])}" '
          f'damping="{_fmt(fr.prismatic)}" solreflimit="{sref_l}" solimplimit="{simp_l}"/>')
        w(f"        {_inertial(design.upper_leg)}")
        w(f'        <geom name="leg{i}_upper" type="capsule" fromto="0 0 0 0 0 {_fmt(-part)}" '
          f'size="{_fmt(0.7 * radius)}" rgba="0.85 0.85 0.85 1"/>')
        w(f'        <site name="leg{i}_tip"/>')
        w("      </body>")
        w("    </body>")
    w("  </worldbody>")
    w("  <equality>")
    for i in range(6):
        w(f'    <connect name="leg{i}_platform_joint" site1="leg{i}_tip" '
          f'site2="platform_joint{i}" solref="{sref_c}" solimp="{simp_c}"/>')
    w("  </equality>")
    w("  <actuator>")
    for i in range(6):
        w(f'    <motor name="leg{i}" joint="leg{i}_slide" gear="1" '
          f'ctrlrange="{_fmt(-force)} {_fmt(force)}" forcerange="{_fmt(-force)} {_fmt(force)}"/>')
    w("  </actuator>")
    w("</mujoco>")
    return "\n".join(out) + "\n"


def _xml_escape(text: str) -> str:
    return (text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;"))


def export_mjcf(design: PlatformDesign, path: str | Path, *,
                base_joint: BaseJoint = "universal", timestep: float = 1e-3) -> Path:
    """Write :func:`build_mjcf` of ``design`` to ``path`` (checked to compile) and return it.

    The file opens in MuJoCo's own viewer: ``python -m mujoco.viewer --mjcf FILE``.
    """
    xml = build_mjcf(design, base_joint=base_joint, timestep=timestep)
    mujoco.MjModel.from_xml_string(xml)  # refuse to write a file MuJoCo cannot load
    out = Path(path)
    out.write_text(xml, encoding="utf-8")
    return out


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
        self.timestep = _check_timestep(timestep)
        m = mujoco.MjModel.from_xml_string(self.xml)
        # Belt and braces: the XML already says autoreset="disable".
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self.model = m
        self.data = mujoco.MjData(m)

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
    qpos[:, fq + 3:fq + 7] = _quat_from_euler(P[:, 3:])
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
    dvd = np.einsum("iba,nib->nia", F, nd)
    dvdd = np.einsum("iba,nib->nia", F, ndd)
    if mm.base_joint == "universal":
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
    else:
        from ..rotations import rotation_z_to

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
    return _cached_model(design, base_joint).joint_state(pose, twist, twist_dot)


_MODEL_CACHE: dict[tuple[int, str], tuple[weakref.ref[PlatformDesign], MujocoModel]] = {}


def compile_model(design: PlatformDesign, *, base_joint: BaseJoint = "universal",
                  timestep: float = 1e-3, constraints: ConstraintSettings | None = None
                  ) -> MujocoModel:
    """Compile :func:`build_mjcf` of ``design`` into a :class:`MujocoModel`."""
    _check_base_joint(base_joint)
    return MujocoModel(design, base_joint=base_joint, timestep=timestep, constraints=constraints)


def _cached_model(design: PlatformDesign, base_joint: str) -> MujocoModel:
    _check_base_joint(base_joint)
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


# ----------------------------------------------------------------- rigid inverse dynamics


def _platform_joint_friction_qfrc(mm: MujocoModel, out: Array) -> None:
    """Generalized force of the platform-joint friction ``Cs`` at the state in
    ``mm.data`` (after ``mj_fwdVelocity``), added into ``out`` (nv,).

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


def rigid_inverse_dynamics(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike,
                           twist_dot: ArrayLike, wrench: ArrayLike | None = None, *,
                           model: MujocoModel | None = None,
                           base_joint: BaseJoint = "universal") -> Array:
    """Leg forces [N] that produce a platform motion in the *rigid* MuJoCo model.

    The oracle for :func:`stewart.dynamics.inverse_dynamics` (DESIGN §7).  At
    each sample the model is posed exactly (positions, velocities and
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
    mm = model if model is not None else _cached_model(design, base_joint)
    if mm.design is not design and mm.design != design:
        raise InputError("model was compiled for a different design than the one given")
    P, T, D, batch = _batch3(pose, twist, twist_dot)
    N = P.shape[0]
    if wrench is None:
        Wr = np.zeros((N, 6))
    else:
        w_arr = np.asarray(wrench, dtype=np.float64)
        try:
            Wr = np.ascontiguousarray(np.broadcast_to(w_arr, batch + (6,)).reshape(-1, 6))
        except ValueError as exc:
            raise InputError(f"wrench shape {w_arr.shape} does not broadcast to "
                             f"{batch + (6,)}") from exc
        if not np.all(np.isfinite(Wr)):
            raise InputError("wrench must be finite")
    js = _joint_state_flat(mm, P, T, D)
    m, d = mm.model, mm.data
    nv = m.nv
    n_unknown = nv
    A = np.empty((N, nv, n_unknown))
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
        _platform_joint_friction_qfrc(mm, q_extra)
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
    _platform_joint_friction_qfrc(model, q_extra)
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


# ----------------------------------------------------------------- the plant


#: Status codes of :func:`_measure_kernel`.
_OK, _WARNED, _NON_FINITE = 0, 1, 2


@kernel
def _measure_kernel(qpos: Array, qvel: Array, qacc: Array, warnings: Array,
                    actuator_force: Array, idx: IntArray, home: Array, out: Array) -> int:
    """Divergence checks and the measurement in one compiled call.

    ``idx`` = [free-joint qpos address, free-joint dof address, 6 slide qpos
    addresses, 6 slide dof addresses]; ``out`` (5, 6) receives the rows leg
    lengths (home length + slide offset = distance of the leg's two joint
    centres), leg rates, applied actuator forces, pose and twist (ω rotated
    from the free joint's body frame to the base frame).  Returns 1 if a
    MuJoCo warning counter is nonzero, 2 if qpos, qvel or qacc is non-finite,
    else 0.  One call with few arguments because the plant's whole overhead
    budget above a bare ``mj_step`` is a few µs and each numpy call costs ≈ 1 µs.
    """
    fq = idx[0]
    fd = idx[1]
    lengths = out[0]
    rates = out[1]
    applied = out[2]
    pose = out[3]
    twist = out[4]
    for k in range(warnings.shape[0]):
        if warnings[k] != 0:
            return 1
    for arr in (qpos, qvel, qacc):
        for v in arr:
            if not math.isfinite(v):
                return 2
    w, x, y, z = qpos[fq + 3], qpos[fq + 4], qpos[fq + 5], qpos[fq + 6]
    s = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * s, x * s, y * s, z * s
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r01 = 2.0 * (x * y - w * z)
    r02 = 2.0 * (x * z + w * y)
    r10 = 2.0 * (x * y + w * z)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    r12 = 2.0 * (y * z - w * x)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    for a in range(3):
        pose[a] = qpos[fq + a]
        twist[a] = qvel[fd + a]
    # ZYX Euler angles as rotations.euler_from_matrix (gimbal lock: yaw := 0).
    cp = math.sqrt(r21 * r21 + r22 * r22)
    if cp < 1e-9:
        pose[3] = math.atan2(-r12, r11)
        pose[5] = 0.0
    else:
        pose[3] = math.atan2(r21, r22)
        pose[5] = math.atan2(r10, r00)
    pose[4] = math.atan2(-r20, cp)
    wx, wy, wz = qvel[fd + 3], qvel[fd + 4], qvel[fd + 5]
    twist[3] = r00 * wx + r01 * wy + r02 * wz
    twist[4] = r10 * wx + r11 * wy + r12 * wz
    twist[5] = r20 * wx + r21 * wy + r22 * wz
    for i in range(6):
        lengths[i] = home[i] + qpos[idx[2 + i]]
        rates[i] = qvel[idx[8 + i]]
        applied[i] = actuator_force[i]
    return 0


@kernel
def _clip_into(forces: Array, limit: float, ctrl: Array) -> bool:
    """Fast path of :func:`~stewart.plants.base.check_forces` for a float64 (6,)
    array: if all finite, write the clipped forces into ``ctrl`` and return
    True; otherwise write nothing and return False (the caller then lets
    ``check_forces`` raise its error)."""
    for i in range(forces.shape[0]):
        if not math.isfinite(forces[i]):
            return False
    for i in range(forces.shape[0]):
        ctrl[i] = min(max(forces[i], -limit), limit)
    return True


@kernel
def _cs_torque_kernel(cvel: Array, upper: IntArray, platform: int, cs: float,
                      xfrc: Array) -> None:
    """Platform-joint friction as body torques (world axes) into xfrc_applied."""
    for c in range(3):
        xfrc[platform, 3 + c] = 0.0
    for i in range(upper.shape[0]):
        b = upper[i]
        for c in range(3):
            rel = cvel[b, c] - cvel[platform, c]
            xfrc[b, 3 + c] = -cs * rel
            xfrc[platform, 3 + c] += cs * rel


class MujocoPlant(Plant):
    """The MuJoCo multibody plant behind the :class:`~stewart.plants.base.Plant` API.

    Parameters
    ----------
    design: the platform.
    base_joint: ``"universal"`` (default) or ``"spherical"``.
    timestep: MuJoCo step [s]; ``step(forces, dt)`` needs ``dt`` a multiple.
    constraints: closure/limit stiffness (:class:`ConstraintSettings`).
    noise: optional :class:`~stewart.plants.base.MeasurementNoise` (the same
        type as the analytic plant's): Gaussian noise on the measured leg
        lengths and rates, from ``numpy.random.default_rng(noise_seed)``
        restarted at every :meth:`reset`, so equal seeds give equal runs (and
        the same draws as :class:`~stewart.plants.model.ModelPlant`).
    noise_seed: seed of that generator, integer ≥ 0.

    Each MuJoCo step applies the platform-joint friction ``Cs`` as passive
    torques computed from the velocities at the start of the step
    (``mj_step1`` → torques into ``xfrc_applied`` → ``mj_step2``); joint
    damping ``Cp``/``Cu`` is MuJoCo's own (implicit).  After every step the
    warning counters, the finiteness of ``qpos/qvel/qacc`` and the clock are
    checked; any failure raises :class:`~stewart.errors.PlantDivergenceError`
    with the time and the state, and the plant refuses to step until reset.
    """

    name = "mujoco"

    def __init__(self, design: PlatformDesign, *, base_joint: BaseJoint = "universal",
                 timestep: float = 1e-3, constraints: ConstraintSettings | None = None,
                 noise: MeasurementNoise | None = None, noise_seed: int = 0) -> None:
        self.design = design
        self.mj = compile_model(design, base_joint=base_joint, timestep=timestep,
                                constraints=constraints)
        self.model = self.mj.model
        # A data of its own: the MujocoModel's scratch data is for posing/oracles.
        self.data = mujoco.MjData(self.model)
        self._noise = SeededNoise(noise, noise_seed)
        self._limit = float(design.actuator.force)
        self._cs = float(design.friction.platform_joint)
        self._warn = self.data.warning.number  # live view of the counters
        self._diverged: str | None = None
        self._time = 0.0
        # Views and buffers used by every step (no allocation per step).
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._qacc = self.data.qacc
        self._ctrl = self.data.ctrl
        self._cvel = self.data.cvel
        self._xfrc = self.data.xfrc_applied
        self._actuator_force = self.data.actuator_force
        self._upper = self.mj.upper_bodies
        self._pbody = self.mj.platform_body
        self._home = np.ascontiguousarray(design.home_lengths, dtype=np.float64)
        idx = np.r_[self.mj.free_qadr, self.mj.free_dadr, self.mj.slide_qadr,
                    self.mj.slide_dadr].astype(np.int64)
        # Everything the measurement kernel reads, bound once (views into mjData).
        self._kernel_args = (self._qpos, self._qvel, self._qacc, self._warn,
                             self._actuator_force, idx, self._home)
        self._dt_cache: float | None = None
        self._n_cache = 1
        self.reset()

    # ---------------------------------------------------------------- API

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
    def base_joint(self) -> BaseJoint:
        """The base joint kind of the model."""
        return self.mj.base_joint

    @property
    def timestep(self) -> float:
        """MuJoCo step [s]."""
        return self.mj.timestep

    @property
    def closure_error(self) -> float:
        """Max distance [m] between each leg tip and its platform joint now."""
        return self.mj.closure_error(self.data)

    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        """Pose the model at ``pose`` [m, rad] (default home) with ``twist``
        [m/s, rad/s] (default rest), time 0, closure exact, and measure.

        Raises UnreachablePoseError if a leg length is outside the stroke.
        """
        p = self.design.home_pose if pose is None else pose
        js = self.mj.joint_state(p, twist, None)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)  # clears time, warnings, ctrl, xfrc_applied
        d.qpos[:] = js.qpos[0]
        d.qvel[:] = js.qvel[0]
        mujoco.mj_forward(m, d)
        self._noise.restart()
        self._diverged = None
        self._time = float(d.time)
        return self._measure(self._time)

    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        """Apply leg forces [N] (validated, clipped to ±actuator force) for
        ``dt`` [s] (a multiple of the timestep) and return the measurement.

        ``Measurement.actuator_forces`` are MuJoCo's ``actuator_force`` of the
        last substep: what was applied, not what was commanded.
        """
        if self._diverged is not None:
            raise PlantDivergenceError(f"the MuJoCo plant diverged earlier ({self._diverged}); "
                                       "call reset() before stepping again")
        t0 = self._time
        if dt == self._dt_cache:
            n = self._n_cache
        else:
            n = self._substeps(dt)
            self._dt_cache, self._n_cache = dt, n
        # Fast path for the usual float64 (6,) command; anything else (lists,
        # wrong shapes, non-finite values) goes through check_forces, which
        # owns the conversion and the error messages.
        if not (type(forces) is np.ndarray and forces.shape == (6,)
                and forces.dtype == np.float64 and _clip_into(forces, self._limit, self._ctrl)):
            self._ctrl[:] = check_forces(forces, self._limit, t0)
        m, d = self.model, self.data
        for k in range(n):
            if self._cs > 0.0:
                mujoco.mj_step1(m, d)
                _cs_torque_kernel(self._cvel, self._upper, self._pbody, self._cs, self._xfrc)
                mujoco.mj_step2(m, d)
            else:
                mujoco.mj_step(m, d)
            if k < n - 1 and self._warn.any():  # the last substep is checked by _measure
                self._fail_warning(t0)
        t1 = d.time
        if not t1 > t0:
            self._fail(f"the clock went from t = {t0:.6f} s to t = {t1:.6f} s (MuJoCo reset "
                       "the state?)", t0)
        self._time = t1
        return self._measure(t0)

    # ---------------------------------------------------------------- internals

    def _substeps(self, dt: float) -> int:
        try:
            dtf = float(dt)
        except (TypeError, ValueError) as exc:
            raise InputError(f"dt must be a number of seconds, got {dt!r}") from exc
        ts = self.mj.timestep
        n = round(dtf / ts) if math.isfinite(dtf) else 0
        if n < 1 or abs(n * ts - dtf) > 1e-9 * max(dtf, ts):
            raise InputError(
                f"dt = {dt!r} s must be a positive multiple of the MuJoCo timestep {ts} s"
            )
        return int(n)

    def _measure(self, t0: float) -> Measurement:
        out = np.empty((5, 6))
        status = _measure_kernel(*self._kernel_args, out)
        if status:
            if status == _WARNED:
                self._fail_warning(t0)
            self._fail("non-finite state (qpos, qvel or qacc)", t0)
        if self._noise.active:  # skip the call on the (usual) noise-free hot path
            self._noise.add(out[0], out[1])
        return Measurement(time=self._time, leg_lengths=out[0], leg_rates=out[1],
                           actuator_forces=out[2], pose=out[3], twist=out[4])

    def _state_text(self) -> str:
        d = self.data
        q = np.asarray(d.qpos)
        fq = self.mj.free_qadr
        lengths = self._home + q[self.mj.slide_qadr]
        with np.errstate(all="ignore"):
            pos_mm = np.round(q[fq:fq + 3] * 1e3, 3).tolist()
            len_mm = np.round(lengths * 1e3, 3).tolist()
            speed = float(np.max(np.abs(d.qvel))) if np.all(np.isfinite(d.qvel)) else math.nan
        quat = np.round(q[fq + 3:fq + 7], 6).tolist()
        return (f"platform position {pos_mm} mm, quaternion {quat}, leg lengths {len_mm} mm, "
                f"max |qvel| {speed:.3g}, commanded forces "
                f"{np.round(np.asarray(d.ctrl), 3).tolist()} N")

    def _fail_warning(self, t0: float) -> None:
        d = self.data
        parts = []
        for k, count in enumerate(self._warn.tolist()):
            if count:
                name = _WARNING_NAMES[k] if k < len(_WARNING_NAMES) else f"warning {k}"
                parts.append(f"{name} x{count} (info {int(d.warning[k].lastinfo)})")
        self._fail("MuJoCo warning " + ", ".join(parts), t0)

    def _fail(self, what: str, t0: float) -> None:
        msg = (f"MuJoCo plant diverged in the step from t = {t0:.6f} s (MuJoCo time "
               f"{float(self.data.time):.6f} s): {what}; state: {self._state_text()}. "
               "Lower the forces or the gains, or check the design")
        self._diverged = f"at t = {t0:.6f} s: {what}"
        raise PlantDivergenceError(msg)
