"""MJCF text of a :class:`~stewart.design.PlatformDesign`: the generator of the
MuJoCo plant's model (docs/plants.md, "The generated MJCF").

Only text is built here; nothing imports MuJoCo.  Compiling the text, posing
the compiled model and the rigid inverse dynamics live in
:mod:`stewart.plants.mujoco_model`; the plant in :mod:`stewart.plants.mujoco`.

Model:

* per leg a *lower* body at the base joint whose frame is built by MuJoCo's
  ``zaxis=`` from the home leg direction (so it equals ``design.leg_frames[i]``),
  a universal joint = hinge about leg-frame x, then a nested hinge about the
  rotated y (or a ball joint, ``base_joint="spherical"``), and an *upper* body on
  a slide along the leg's z axis, placed so that at the home pose its origin
  is the platform joint centre (slide ``qpos`` = leg length − home length);
* the platform on a free joint; each loop closed by an equality ``connect``
  between the leg tip site and the platform joint site;
* stiff closure and stroke-limit settings (:class:`ConstraintSettings`),
  contacts off, joint damping ``Cp`` on the slides and ``Cu`` on the base
  joints, the design's slide springs (``stiffness``/``springref``), motors on
  the slides limited to the actuator force, implicitfast integrator, Newton
  solver, 1 ms steps;
* the XML is generated *assembled* at ``design.home_pose``: a ``connect``
  snaps whatever gap it finds at t = 0.

Units: SI throughout ([m], [rad], [kg], [N], [s]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..checks import check_int
from ..design import PlatformDesign, RigidBody
from ..errors import InputError

__all__ = [
    "BASE_JOINTS",
    "BaseJoint",
    "ConstraintSettings",
    "MUJOCO_REQUIREMENT",
    "build_mjcf",
    "check_base_joint",
    "check_timestep",
    "quat_from_euler",
]

#: Base joint kinds: two hinges (the paper's universal joint) or a ball.
BaseJoint = Literal["universal", "spherical"]
BASE_JOINTS = ("universal", "spherical")

#: What the MuJoCo modules say when the ``mujoco`` package is missing.
MUJOCO_REQUIREMENT = ("the MuJoCo plant needs the 'mujoco' package (4.0.x): "
                      "pip install 'mujoco>=4.0,<4.1'  (or: pip install -e '.[mujoco]')")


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
    under 13 N and a stroke limit give way ≈ 20 mm (docs/plants.md).  These
    values hold the closure to ≈ 1 µm and the stops to a fraction of a millimetre.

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
        check_int(self.iterations, "iterations", minimum=1, integral_float=True)
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0.0):
            raise InputError(f"tolerance must be >= 0, got {self.tolerance}")


def check_base_joint(base_joint: str) -> None:
    """Raise :class:`~stewart.errors.InputError` unless ``base_joint`` is one of
    :data:`BASE_JOINTS`."""
    if base_joint not in BASE_JOINTS:
        raise InputError(f"base_joint must be one of {BASE_JOINTS}, got {base_joint!r}")


def check_timestep(timestep: float) -> float:
    """The MuJoCo step [s] as a float in (0, 0.01], else :class:`~stewart.errors.InputError`."""
    ts = float(timestep)
    if not (math.isfinite(ts) and 0.0 < ts <= 0.01):
        raise InputError(f"timestep must be in (0, 0.01] s, got {timestep!r} s")
    return ts


def _check_solref_timestep(cs: ConstraintSettings, ts: float) -> None:
    for name, ref in (("closure_solref", cs.closure_solref), ("limit_solref", cs.limit_solref)):
        if ref[0] < 2.0 * ts * (1.0 - 1e-12):
            raise InputError(
                f"{name} time constant {ref[0]} s is below 2 x timestep = {2 * ts} s; MuJoCo "
                "would silently clamp it. Raise the time constant or lower the timestep"
            )


# ----------------------------------------------------------------- text helpers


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


def _xml_escape(text: str) -> str:
    return (text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;"))


def quat_from_euler(euler: Array) -> Array:
    """Unit quaternion ``[w, x, y, z]`` (MuJoCo's order) of ``Rz(ψ) Ry(θ) Rx(φ)``
    from ZYX Euler angles ``[φ, θ, ψ]`` [rad], shape (..., 3) -> (..., 4)."""
    h = 0.5 * np.asarray(euler, dtype=float)
    cr, sr = np.cos(h[..., 0]), np.sin(h[..., 0])
    cp, sp = np.cos(h[..., 1]), np.sin(h[..., 1])
    cy, sy = np.cos(h[..., 2]), np.sin(h[..., 2])
    return np.stack([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy], axis=-1)


# ----------------------------------------------------------------- the generator


def _header(design: PlatformDesign, base_joint: str, ts: float, cs: ConstraintSettings
            ) -> list[str]:
    """From ``<mujoco>`` to the base plate: compiler, options, statistic, defaults."""
    b = design.base_joints
    home = design.home_pose
    base_r = float(np.max(np.hypot(b[:, 0], b[:, 1]))) + 0.02
    centre = 0.5 * (home[:3] + np.array([0.0, 0.0, float(np.mean(b[:, 2]))]))
    extent = max(float(np.max(design.home_lengths)), base_r) * 1.5
    return [
        f'<mujoco model="stewart: {_xml_escape(design.name)} ({base_joint} base joints)">',
        "  <!-- Generated by stewart.plants.mujoco.build_mjcf, assembled at the design's home",
        "       pose. SI units. Masses from the explicit <inertial> elements, not geoms. -->",
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{_fmt(ts)}" gravity="{_vec(design.gravity)}" '
        f'integrator="implicitfast" solver="Newton" iterations="{int(cs.iterations)}" '
        f'tolerance="{_fmt(cs.tolerance)}" jacobian="dense">',
        '    <flag contact="disable" autoreset="disable"/>',
        "  </option>",
        f'  <statistic center="{_vec(centre)}" extent="{_fmt(extent)}"/>',
        "  <default>",
        '    <geom contype="0" conaffinity="0"/>',
        '    <site size="0.006" rgba="0.9 0.2 0.2 1"/>',
        "  </default>",
        "  <worldbody>",
        '    <light name="top" pos="0 0 2" dir="0 0 -1" directional="true"/>',
        f'    <geom name="base_plate" type="cylinder" size="{_fmt(base_r)} 0.005" '
        f'pos="0 0 {_fmt(float(np.min(b[:, 2])) - 0.006)}" rgba="0.5 0.5 0.55 1"/>',
    ]


def _platform(design: PlatformDesign) -> list[str]:
    """The platform body on its free joint at the home pose, with the joint sites."""
    p = design.platform_joints
    home = design.home_pose
    plat_r = float(np.max(np.hypot(p[:, 0], p[:, 1]))) + 0.01
    quat = quat_from_euler(home[3:])
    out = [
        f'    <body name="platform" pos="{_vec(home[:3])}" quat="{_vec(quat)}">',
        '      <freejoint name="platform"/>',
        f"      {_inertial(design.platform)}",
        f'      <geom name="platform_disc" type="cylinder" size="{_fmt(plat_r)} 0.005" '
        f'pos="0 0 {_fmt(float(np.max(p[:, 2])) + 0.006)}" rgba="0.2 0.5 0.8 1"/>',
    ]
    out += [f'      <site name="platform_joint{i}" pos="{_vec(p[i])}"/>' for i in range(6)]
    out.append("    </body>")
    return out


def _leg(design: PlatformDesign, i: int, base_joint: str, cs: ConstraintSettings) -> list[str]:
    """Leg i: the lower body on its base joint(s), the upper body on the slide."""
    lo, hi = design.stroke
    length = design.home_lengths[i]
    radius = 0.5 * design.leg_diameter if design.leg_diameter > 0 else 0.005
    # Visual part lengths: overlap at full extension, never poke through a joint.
    part = max(min(0.96 * lo, 0.52 * hi), 1e-3)
    damping = _fmt(design.friction.base_joint)
    k = float(design.spring.stiffness[i])
    # slide qpos = leg length − home length, so the spring's reference is its rest
    # length less the home length (MuJoCo's passive force −k (q − springref))
    spring = (f' stiffness="{_fmt(k)}" '
              f'springref="{_fmt(float(design.spring.rest_length[i]) - length)}"'
              if k > 0.0 else "")
    out = [f'    <body name="leg{i}_lower" pos="{_vec(design.base_joints[i])}" '
           f'zaxis="{_vec(design.home_directions[i])}">']
    if base_joint == "universal":
        out += [f'      <joint name="leg{i}_base_x" type="hinge" axis="1 0 0" '
                f'damping="{damping}"/>',
                f'      <joint name="leg{i}_base_y" type="hinge" axis="0 1 0" '
                f'damping="{damping}"/>']
    else:
        out.append(f'      <joint name="leg{i}_base" type="ball" damping="{damping}"/>')
    out += [
        f"      {_inertial(design.lower_leg)}",
        f'      <geom name="leg{i}_lower" type="capsule" fromto="0 0 0 0 0 {_fmt(part)}" '
        f'size="{_fmt(radius)}" rgba="0.8 0.6 0.2 1"/>',
        f'      <site name="leg{i}_base_joint"/>',
        f'      <body name="leg{i}_upper" pos="0 0 {_fmt(length)}">',
        f'        <joint name="leg{i}_slide" type="slide" axis="0 0 1" '
        f'range="{_fmt(lo - length)} {_fmt(hi - length)}" '
        f'damping="{_fmt(design.friction.prismatic)}"{spring} '
        f'solreflimit="{_vec(cs.limit_solref)}" '
        f'solimplimit="{_vec(cs.limit_solimp)}"/>',
        f"        {_inertial(design.upper_leg)}",
        f'        <geom name="leg{i}_upper" type="capsule" fromto="0 0 0 0 0 {_fmt(-part)}" '
        f'size="{_fmt(0.7 * radius)}" rgba="0.85 0.85 0.85 1"/>',
        f'        <site name="leg{i}_tip"/>',
        "      </body>",
        "    </body>",
    ]
    return out


def _closures_and_motors(design: PlatformDesign, cs: ConstraintSettings) -> list[str]:
    """The six ``connect`` loop closures and the six slide motors."""
    force = design.actuator.force
    sref, simp = _vec(cs.closure_solref), _vec(cs.closure_solimp)
    out = ["  <equality>"]
    out += [f'    <connect name="leg{i}_platform_joint" site1="leg{i}_tip" '
            f'site2="platform_joint{i}" solref="{sref}" solimp="{simp}"/>' for i in range(6)]
    out += ["  </equality>", "  <actuator>"]
    out += [f'    <motor name="leg{i}" joint="leg{i}_slide" gear="1" '
            f'ctrlrange="{_fmt(-force)} {_fmt(force)}" '
            f'forcerange="{_fmt(-force)} {_fmt(force)}"/>' for i in range(6)]
    out.append("  </actuator>")
    return out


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
    check_base_joint(base_joint)
    ts = check_timestep(timestep)
    cs = constraints if constraints is not None else ConstraintSettings()
    _check_solref_timestep(cs, ts)
    out = _header(design, base_joint, ts, cs) + _platform(design)
    for i in range(6):
        out += _leg(design, i, base_joint, cs)
    out.append("  </worldbody>")
    out += _closures_and_motors(design, cs)
    out.append("</mujoco>")
    return "\n".join(out) + "\n"
