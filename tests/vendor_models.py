"""Stewart platforms written the way another lab or a CAD export writes them.

The importer's test inputs.  On purpose nothing here uses
:mod:`stewart.plants.mjcf` or its conventions: its own names, angles in
degrees, ``xyaxes`` leg frames twisted about each leg (not the shortest-arc
frame), a cardan body with mass between the two hinges of each universal
joint, optional hinge offsets (the two axes do not meet), slide axes that
point either way, ``general`` actuators with a gain, masses from geoms for
the cardans, the plate's body frame away from the joint centroid and turned,
closures by weld (a ball-jointed rod end welded to the plate) or by connect,
and either a free plate or a plate hung on leg 0's branch of the tree.

:func:`vendor_model` returns the XML and the ground truth the importer must
measure (joint centres, masses, signs, gains), computed here from the
construction, not from MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from stewart import PlatformDesign
from stewart.rotations import matrix_from_euler

CARDAN_SIZE = (0.012, 0.012, 0.008)  # half sizes of the cardan block [m]
END_MASS = 0.05                      # rod-end body (weld closure) [kg]
END_RADIUS = 0.01


@dataclass(frozen=True, kw_only=True)
class VendorOptions:
    """What makes a model unlike the project's own (all SI, angles in degrees)."""

    twist_deg: float = 30.0
    cardan_mass: float = 0.05
    hinge_offset: float = 0.0
    slide_tilt_deg: float = 0.0
    closure: Literal["weld", "connect"] = "weld"
    topology: Literal["free", "leg0"] = "free"
    flip_slides: tuple[int, ...] = (1, 4)
    gain: float = 100.0
    stiff: bool = True
    leg_mass_scale: tuple[float, ...] = (1.0,) * 6
    plate_offset: tuple[float, float, float] = (0.01, -0.005, 0.02)
    plate_yaw_deg: float = 90.0
    damping: tuple[float, float, float] = (20.0, 0.05, 0.05)  # slide, base hinges, rod-end ball
    armature: float = 0.0
    contacts: bool = False
    timestep: float = 0.001
    force_limit: float = 300.0
    platform_joint: Literal["ball", "3hinges"] = "ball"   # weld closure only
    spring: tuple[float, float] = (0.0, 0.0)  # slide stiffness [N/m], rest offset from home [m]
    actuator: Literal["general", "motor"] = "general"  # motor: gear = gain, ctrl in N/gear


@dataclass
class VendorTruth:
    """What the construction put where (world frame = the importer's base frame)."""

    base_centres: np.ndarray            # (6, 3) least-squares centre of the two hinge axes
    platform_centres: np.ndarray        # (6, 3) rod-end centre, at home
    hinge_offset: float                 # distance between the two base hinge axes [m]
    slide_signs: np.ndarray             # +1: slide axis along base -> platform
    newton_per_ctrl: float
    lower_mass: np.ndarray              # (6,) cardan + lower tube [kg]
    upper_mass: np.ndarray              # (6,) rod [kg]
    platform_mass: float                # plate (+ rod ends for the weld closure) [kg]
    lower_com_world: np.ndarray         # (6, 3)
    platform_com_world: np.ndarray      # (3,)
    names: dict[str, list[str]] = field(default_factory=dict)


def _vec(v: np.ndarray | tuple[float, ...] | list[float]) -> str:
    return " ".join(repr(float(x)) for x in np.asarray(v, dtype=float).ravel())


def _twisted_frame(direction: np.ndarray, twist_deg: float) -> np.ndarray:
    """Columns x, y, z: z along ``direction``, x from a fixed helper axis, turned
    by ``twist_deg`` about z (a vendor's own choice, not the shortest arc)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = math.radians(twist_deg)
    x, y = math.cos(t) * x + math.sin(t) * y, -math.sin(t) * x + math.cos(t) * y
    return np.column_stack([x, y, z])


def vendor_model(design: PlatformDesign, options: VendorOptions | None = None
                 ) -> tuple[str, VendorTruth]:
    """The MJCF text of ``design`` in a third party's style, and its ground truth."""
    o = options if options is not None else VendorOptions()
    home = design.home_pose
    R_home = matrix_from_euler(home[3:])
    b_w = design.base_joints
    p_w = home[:3] + design.platform_joints @ R_home.T
    plate_yaw = matrix_from_euler(np.array([0.0, 0.0, math.radians(o.plate_yaw_deg)]))
    centroid = p_w.mean(axis=0)
    plate_pos = centroid + np.asarray(o.plate_offset)
    R_plate = R_home @ plate_yaw
    lo, hi = design.stroke
    sref = ' solref="0.002 1" solimp="0.99 0.999 0.0001 0.5 2"' if o.stiff else ""
    lref = ' solreflimit="0.002 1" solimplimit="0.99 0.999 0.0001 0.5 2"' if o.stiff else ""
    cp, cu, cs = o.damping
    contact = "" if o.contacts else ' contype="0" conaffinity="0"'
    lines = [
        '<mujoco model="acme hexapod H-6 (vendor export)">',
        '  <compiler angle="degree" autolimits="true"/>',
        f'  <option timestep="{o.timestep!r}" integrator="implicitfast"/>',
        "  <default>",
        f'    <geom{contact} rgba="0.7 0.7 0.75 1"/>',
        '    <default class="ujoint">',
        f'      <joint type="hinge" damping="{cu!r}" range="-40 40"/>',
        "    </default>",
        '    <default class="actuated">',
        f'      <joint type="slide" damping="{cp!r}" armature="{o.armature!r}"{lref}/>',
        "    </default>",
        "  </default>",
        "  <worldbody>",
        '    <body name="ground_plate">',
        '      <geom type="cylinder" size="0.17 0.006" pos="0 0 -0.06" mass="6.5"/>',
        "    </body>",
    ]
    signs = np.ones(6)
    lower_mass = np.zeros(6)
    upper_mass = np.zeros(6)
    lower_com = np.zeros((6, 3))
    base_centres = np.zeros((6, 3))
    ends: list[str] = []
    leg_lines: list[list[str]] = []
    for i in range(6):
        L = p_w[i] - b_w[i]
        ell = float(np.linalg.norm(L))
        n = L / ell
        F = _twisted_frame(n, o.twist_deg)
        scale = o.leg_mass_scale[i]
        m_cardan = o.cardan_mass * scale
        m_lower = 1.0 * scale
        m_upper = 0.75 * scale
        h = o.hinge_offset
        flip = i in o.flip_slides
        signs[i] = -1.0 if flip else 1.0
        tilt = math.radians(o.slide_tilt_deg)
        axis = np.array([math.sin(tilt), 0.0, math.cos(tilt)]) * signs[i]
        q_lo, q_hi = lo - ell, hi - ell
        rng = (q_lo, q_hi) if not flip else (-q_hi, -q_lo)
        # rod: origin 0.125 m below the tip (its COM), the tip 0.125 m above
        rod_pos = ell - h - 0.125
        k_spring, rest = o.spring
        spring = (f' stiffness="{k_spring!r}" springref="{float(signs[i] * rest)!r}"'
                  if k_spring > 0.0 else "")
        leg = [
            f'    <body name="strut{i + 1}_yoke" pos="{_vec(b_w[i])}" '
            f'xyaxes="{_vec(F[:, 0])} {_vec(F[:, 1])}">',
            f'      <joint name="strut{i + 1}_u1" class="ujoint" axis="1 0 0"/>',
            f'      <geom type="box" size="{_vec(CARDAN_SIZE)}" mass="{m_cardan!r}"/>',
            f'      <body name="strut{i + 1}_tube" pos="0 0 {h!r}">',
            f'        <joint name="strut{i + 1}_u2" class="ujoint" axis="0 1 0"/>',
            f'        <inertial pos="0 0 {0.125 - h!r}" mass="{m_lower!r}" '
            f'diaginertia="{_vec(np.array([0.003, 0.003, 0.00012]) * scale)}"/>',
            f'        <geom type="cylinder" size="0.016 0.11" pos="0 0 {0.12 - h!r}"/>',
            f'        <body name="strut{i + 1}_rod" pos="0 0 {rod_pos!r}">',
            f'          <joint name="strut{i + 1}_slide" class="actuated" axis="{_vec(axis)}" '
            f'range="{rng[0]!r} {rng[1]!r}"{spring}/>',
            f'          <inertial pos="0 0 0" mass="{m_upper!r}" '
            f'diaginertia="{_vec(np.array([0.002, 0.002, 0.0001]) * scale)}"/>',
            '          <geom type="cylinder" size="0.01 0.12"/>',
        ]
        if o.topology == "leg0" and i == 0:
            leg.append("          %PLATE%")
        elif o.closure == "weld" and o.platform_joint == "3hinges":
            # a spherical joint made of three hinges in a chain of two small cardans
            leg += [f'          <body name="strut{i + 1}_s1" pos="0 0 0.125">',
                    f'            <joint name="strut{i + 1}_sx" type="hinge" axis="1 0 0" '
                    f'damping="{cs!r}"/>',
                    f'            <geom type="sphere" size="0.008" mass="{0.5 * END_MASS!r}"/>',
                    f'            <body name="strut{i + 1}_s2">',
                    f'              <joint name="strut{i + 1}_sy" type="hinge" axis="0 1 0" '
                    f'damping="{cs!r}"/>',
                    f'              <geom type="sphere" size="0.008" mass="{0.5 * END_MASS!r}"/>',
                    f'              <body name="strut{i + 1}_end">',
                    f'                <joint name="strut{i + 1}_sz" type="hinge" axis="0 0 1" '
                    f'damping="{cs!r}"/>',
                    f'                <geom type="sphere" size="{END_RADIUS!r}" '
                    f'mass="{END_MASS!r}"/>',
                    "              </body>", "            </body>", "          </body>"]
        elif o.closure == "weld":
            leg += [f'          <body name="strut{i + 1}_end" pos="0 0 0.125">',
                    f'            <joint name="strut{i + 1}_s" type="ball" damping="{cs!r}"/>',
                    f'            <geom type="sphere" size="{END_RADIUS!r}" mass="{END_MASS!r}"/>',
                    "          </body>"]
        if o.topology == "leg0" and i == 0:
            pass
        elif o.closure == "weld":
            # the weld's anchor is on body2: the rod end, so it holds the joint centre
            ends.append(f'    <weld name="strut{i + 1}_mount" body1="top_plate" '
                        f'body2="strut{i + 1}_end"{sref}/>')
        else:
            ends.append(f'    <connect name="strut{i + 1}_mount" body1="strut{i + 1}_rod" '
                        f'body2="top_plate" anchor="0 0 0.125"{sref}/>')
        leg += ["        </body>", "      </body>", "    </body>"]
        leg_lines.append(leg)
        lower_mass[i] = m_cardan + m_lower
        upper_mass[i] = m_upper + (END_MASS if o.closure == "weld" and o.platform_joint ==
                                   "3hinges" and not (o.topology == "leg0" and i == 0) else 0.0)
        lower_com[i] = (m_cardan * b_w[i] + m_lower * (b_w[i] + 0.125 * n)) / lower_mass[i]
        base_centres[i] = b_w[i] + 0.5 * h * n
    plate_inertia = R_plate.T @ design.platform.inertia @ R_plate
    plate_com_world = home[:3] + R_home @ design.platform.com
    plate_com_local = R_plate.T @ (plate_com_world - plate_pos)
    quat = _quat(R_plate)
    full = (plate_inertia[0, 0], plate_inertia[1, 1], plate_inertia[2, 2], plate_inertia[0, 1],
            plate_inertia[0, 2], plate_inertia[1, 2])
    plate_body = [
        f'<body name="top_plate" pos="{_vec(plate_pos)}" quat="{_vec(quat)}">',
        "  <freejoint/>" if o.topology == "free" else "",
        f'  <inertial pos="{_vec(plate_com_local)}" mass="{design.platform.mass!r}" '
        f'fullinertia="{_vec(full)}"/>',
        '  <geom type="cylinder" size="0.11 0.004" pos="0 0 -0.01" mass="0" rgba="0.2 0.4 0.8 1"/>',
        "</body>",
    ]
    if o.topology == "leg0":
        # the plate hangs on leg 0's rod: a ball joint at the rod tip, placed in
        # the rod's frame; the plate's pose in the rod frame from the home state
        n0 = (p_w[0] - b_w[0]) / np.linalg.norm(p_w[0] - b_w[0])
        F0 = _twisted_frame(n0, o.twist_deg)
        rod_origin = p_w[0] - 0.125 * n0
        rel_pos = F0.T @ (plate_pos - rod_origin)
        rel_R = F0.T @ R_plate
        ball_local = R_plate.T @ (p_w[0] - plate_pos)
        plate_body = [
            f'<body name="top_plate" pos="{_vec(rel_pos)}" quat="{_vec(_quat(rel_R))}">',
            f'  <joint name="strut1_s" type="ball" pos="{_vec(ball_local)}" damping="{cs!r}"/>',
            f'  <inertial pos="{_vec(plate_com_local)}" mass="{design.platform.mass!r}" '
            f'fullinertia="{_vec(full)}"/>',
            '  <geom type="cylinder" size="0.11 0.004" pos="0 0 -0.01" mass="0"/>',
            "</body>",
        ]
        pad = " " * 10
        leg_lines[0] = [ln if ln.strip() != "%PLATE%" else "\n".join(pad + p for p in plate_body)
                        for ln in leg_lines[0]]
    else:
        lines += ["    " + p for p in plate_body if p]
    for leg in leg_lines:
        lines += leg
    lines += ["  </worldbody>", "  <equality>", *ends, "  </equality>", "  <actuator>"]
    g = o.gain
    c = o.force_limit / g
    if o.actuator == "motor":
        lines += [f'    <motor name="drive_{i + 1}" joint="strut{i + 1}_slide" gear="{g!r}" '
                  f'ctrlrange="{-c!r} {c!r}"/>' for i in range(6)]
    else:
        lines += [f'    <general name="drive_{i + 1}" joint="strut{i + 1}_slide" '
                  f'gainprm="{g!r}" ctrlrange="{-c!r} {c!r}"/>' for i in range(6)]
    lines += ["  </actuator>", "</mujoco>"]
    xml = "\n".join(ln for ln in lines if ln != "") + "\n"
    with_end = [] if o.closure != "weld" else list(range(6) if o.topology == "free"
                                                 else range(1, 6))
    plate_mass = design.platform.mass + END_MASS * len(with_end)
    plate_com = (design.platform.mass * plate_com_world
                 + END_MASS * sum((p_w[i] for i in with_end), np.zeros(3))) / plate_mass
    truth = VendorTruth(
        base_centres=base_centres, platform_centres=p_w, hinge_offset=o.hinge_offset,
        slide_signs=signs, newton_per_ctrl=g, lower_mass=lower_mass, upper_mass=upper_mass,
        platform_mass=plate_mass, lower_com_world=lower_com,
        platform_com_world=plate_com,
        names={"slides": [f"strut{i + 1}_slide" for i in range(6)],
               "actuators": [f"drive_{i + 1}" for i in range(6)]})
    return xml, truth


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] of a rotation matrix (Shepperd)."""
    t = np.trace(R)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        k = int(np.argmax(np.diag(R)))
        if k == 0:
            s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
            q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s,
                 (R[0, 2] + R[2, 0]) / s]
        elif k == 1:
            s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
            q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s,
                 (R[1, 2] + R[2, 1]) / s]
        else:
            s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
            q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s,
                 0.25 * s]
    qa = np.asarray(q)
    return qa / np.linalg.norm(qa)
