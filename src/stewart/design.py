"""Parametric platform design: geometry, rigid bodies, limits and friction.

Everything is SI: metres, kilograms, seconds, radians, newtons.  Every
parameter object is a frozen, keyword-only dataclass validated on construction;
a bad value raises :class:`~stewart.errors.DesignError` naming the field, the
value and the rule it breaks.

Frames (docs/conventions.md):

* base frame {B}: fixed, z up, origin at the centre of the base plate;
* platform frame {P}: origin at the platform centre;
* leg frame of leg i: origin at the base joint ``b_i`` (lower part) or at the
  platform joint ``p_i`` (upper part), z axis along the leg from base to
  platform joint.  Its x/y axes are fixed by the shortest-arc rotation from the
  base z axis to the *home* leg direction (what MuJoCo's ``zaxis=`` builds);
  the universal joint's first hinge is about that x axis, the second about y.

:func:`paper_design` returns the paper's Table I with a joint layout that
reaches the paper's trajectory (docs/conventions.md).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._types import Array
from .checks import check_finite, check_value_kind, kind_name
from .errors import DesignError
from .rotations import matrix_from_euler, rotation_z_to

__all__ = [
    "RigidBody",
    "Friction",
    "SlideSprings",
    "ActuatorLimits",
    "JointLimits",
    "PlatformDesign",
    "paper_design",
    "load_design",
    "save_design",
    "design_to_toml",
    "STANDARD_GRAVITY",
    "PAPER_HOME_POSE",
]

#: Gravitational acceleration used by the default design [m/s^2] (the value the
#: static-force checks of docs/conventions.md assume).
STANDARD_GRAVITY = 9.81

#: The paper's home pose [x, y, z, roll, pitch, yaw] in [m] and [rad].
PAPER_HOME_POSE = (0.0, 0.0, 0.3, 0.0, 0.0, 0.0)



def _frozen_array(value: ArrayLike, name: str, shape: tuple[int, ...]) -> Array:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DesignError(f"{name} must be numeric with shape {shape}, got {value!r}") from exc
    if arr.shape != shape:
        raise DesignError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _fields_equal(a: Any, b: Any) -> bool:
    if type(a) is not type(b):
        return NotImplemented
    for f in dataclasses.fields(a):
        if not f.compare:
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not np.array_equal(np.asarray(x), np.asarray(y)):
                return False
        elif x != y:
            return False
    return True


@dataclass(frozen=True, kw_only=True, eq=False)
class RigidBody:
    """Mass properties of one rigid body, in that body's own frame.

    Attributes
    ----------
    mass:
        Mass [kg], > 0 (1e-9 kg is accepted to model a massless part).
    com:
        Centre of mass in the body frame [m], shape (3,).
    inertia:
        Inertia tensor about the COM in body-frame axes [kg m^2], (3, 3),
        symmetric positive definite and satisfying the triangle inequality
        (each principal moment ≤ the sum of the other two), as any real body does.
    """

    mass: float
    com: Array = field(default_factory=lambda: np.zeros(3))
    inertia: Array = field(default_factory=lambda: np.eye(3) * 1e-6)

    def __post_init__(self) -> None:
        mass = check_finite(self.mass, "mass", "kg", error=DesignError)
        if mass <= 0.0:
            raise DesignError(f"mass must be > 0 kg, got {mass} kg (use 1e-9 for 'massless')")
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "com", _frozen_array(self.com, "com [m]", (3,)))
        raw = np.array(self.inertia, dtype=np.float64)
        if raw.shape == (3,):
            raw = np.diag(raw)
        inertia = _frozen_array(raw, "inertia [kg m^2]", (3, 3))
        scale = max(float(np.max(np.abs(inertia))), 1e-300)
        if np.max(np.abs(inertia - inertia.T)) > 1e-9 * scale:
            raise DesignError(f"inertia must be symmetric, got {inertia.tolist()} kg m^2")
        principal = np.linalg.eigvalsh(inertia)
        if principal[0] <= 0.0:
            raise DesignError(
                f"inertia must be positive definite, got principal moments "
                f"{principal.tolist()} kg m^2"
            )
        total = principal.sum()
        if np.any(principal > total - principal + 1e-9 * total):
            raise DesignError(
                f"inertia principal moments {principal.tolist()} kg m^2 break the triangle "
                "inequality (each must be <= the sum of the other two); no rigid body has them"
            )
        object.__setattr__(self, "inertia", inertia)

    __eq__ = _fields_equal
    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, kw_only=True, eq=False)
class Friction:
    """Viscous joint friction (the paper's eqs. 1–2 name these, Table I gives none).

    Attributes
    ----------
    prismatic:
        ``Cp``, prismatic (actuator slide) damping [N s/m], ≥ 0.
    base_joint:
        ``Cu``, base (universal) joint damping on the leg's angular velocity
        [N m s/rad], ≥ 0.
    platform_joint:
        ``Cs``, platform (spherical) joint damping on the relative angular
        velocity of leg and platform [N m s/rad], ≥ 0.
    """

    prismatic: float = 20.0
    base_joint: float = 0.05
    platform_joint: float = 0.05

    def __post_init__(self) -> None:
        for name, unit in (("prismatic", "N s/m"), ("base_joint", "N m s/rad"),
                           ("platform_joint", "N m s/rad")):
            value = check_finite(getattr(self, name), f"friction.{name}", unit, error=DesignError)
            if value < 0.0:
                raise DesignError(f"friction.{name} must be >= 0 {unit}, got {value}")
            object.__setattr__(self, name, value)

    __eq__ = _fields_equal
    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, kw_only=True, eq=False)
class SlideSprings:
    """Linear springs in the legs' slides (none in the paper; CAD models of
    gas-spring or gravity-balanced legs carry them, docs/external-models.md).

    Leg i's spring pushes its leg back towards ``rest_length[i]`` with the
    force ``−stiffness[i] · (l_i − rest_length[i])`` along the leg, so the
    actuator must add ``+stiffness[i] · (l_i − rest_length[i])``; lengths are
    joint-to-joint leg lengths (what the inverse kinematics gives).

    Attributes
    ----------
    stiffness:
        ``k_i`` [N/m], (6,), each ≥ 0 (a number is used for all six legs).
        Zero (the default) is no spring.
    rest_length:
        ``l_rest,i`` [m], (6,), each ≥ 0: the leg length at which the spring
        is relaxed (a number is used for all six legs).
    """

    stiffness: Array = field(default_factory=lambda: np.zeros(6))
    rest_length: Array = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        for name, unit in (("stiffness", "N/m"), ("rest_length", "m")):
            raw = getattr(self, name)
            value = np.full(6, raw, dtype=np.float64) if np.ndim(raw) == 0 else raw
            arr = _frozen_array(value, f"spring.{name} [{unit}]", (6,))
            if np.any(arr < 0.0):
                leg = int(np.flatnonzero(arr < 0.0)[0])
                raise DesignError(f"spring.{name} of leg {leg} must be >= 0 {unit}, got "
                                  f"{arr[leg]}; give six values >= 0")
            object.__setattr__(self, name, arr)

    @property
    def active(self) -> bool:
        """True if any leg has a spring."""
        return bool(np.any(self.stiffness > 0.0))

    __eq__ = _fields_equal
    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, kw_only=True, eq=False)
class ActuatorLimits:
    """Limits of each linear actuator.

    Attributes
    ----------
    force:
        Maximum |force| [N], > 0 (docs/conventions.md default: 300 N).
    speed:
        Maximum |leg rate| [m/s], > 0 (default 0.5 m/s).
    """

    force: float = 300.0
    speed: float = 0.5

    def __post_init__(self) -> None:
        for name, unit in (("force", "N"), ("speed", "m/s")):
            value = check_finite(getattr(self, name), f"actuator.{name}", unit, error=DesignError)
            if value <= 0.0:
                raise DesignError(f"actuator.{name} must be > 0 {unit}, got {value}")
            object.__setattr__(self, name, value)

    __eq__ = _fields_equal
    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, kw_only=True, eq=False)
class JointLimits:
    """Joint cone limits, measured from each joint's home leg direction.

    Attributes
    ----------
    base_cone:
        Maximum angle between the leg and its home direction at the base
        (universal) joint [rad], in (0, π/2] (default 25°).
    platform_cone:
        Maximum angle at the platform (spherical) joint, measured in the
        platform frame [rad], in (0, π/2] (default 40°).
    """

    base_cone: float = math.radians(25.0)
    platform_cone: float = math.radians(40.0)

    def __post_init__(self) -> None:
        for name in ("base_cone", "platform_cone"):
            value = check_finite(getattr(self, name), f"joint_limits.{name}", "rad",
                                 error=DesignError)
            if not 0.0 < value <= math.pi / 2:
                raise DesignError(
                    f"joint_limits.{name} must be in (0, pi/2] rad, got {value} rad "
                    f"({math.degrees(value):.3f} deg)"
                )
            object.__setattr__(self, name, value)

    __eq__ = _fields_equal
    __hash__ = None  # type: ignore[assignment]


def _default_lower_leg() -> RigidBody:
    # Table I "lower parts of links": 1 kg, 25 cm, Ix = Iy = 0.003, Iz = 0.00012;
    # COM assumed at the middle of the part (origin at the base joint).
    return RigidBody(mass=1.0, com=np.array([0.0, 0.0, 0.125]),
                     inertia=np.diag([0.003, 0.003, 0.00012]))


def _default_upper_leg() -> RigidBody:
    # Table I "upper parts of links": 0.75 kg, 25 cm; origin at the platform
    # joint, so the COM (middle of the part) lies at negative z.
    return RigidBody(mass=0.75, com=np.array([0.0, 0.0, -0.125]),
                     inertia=np.diag([0.002, 0.002, 0.0001]))


def _default_platform() -> RigidBody:
    # Table I gives the disc with x as its symmetry axis (Ix = 0.012,
    # Iy = Iz = 0.062); in the z-up platform frame that is diag(0.062, 0.062, 0.012).
    return RigidBody(mass=3.0, com=np.zeros(3), inertia=np.diag([0.062, 0.062, 0.012]))


def _default_base() -> RigidBody:
    # Table I base: 6.5 kg, Ix = 0.054 (symmetry axis), Iy = Iz = 0.027 → z-up.
    # Fixed to the ground: only drawn and reported, never simulated as moving.
    return RigidBody(mass=6.5, com=np.zeros(3), inertia=np.diag([0.027, 0.027, 0.054]))


@dataclass(frozen=True, kw_only=True, eq=False)
class PlatformDesign:
    """A complete 6-UPS Stewart platform design (SI units).

    Attributes
    ----------
    base_joints:
        Base (universal) joint centres ``b_i`` in the base frame [m], (6, 3).
    platform_joints:
        Platform (spherical) joint centres ``p_i`` in the platform frame [m], (6, 3).
    stroke:
        ``(l_min, l_max)``: allowed leg length, the distance between the two
        joint centres [m].
    lower_leg, upper_leg:
        Mass properties of the two leg parts in the leg frame (see module doc);
        the same for all six legs.
    platform:
        Mass properties of the moving platform in the platform frame.
    base:
        Mass properties of the fixed base (reported, not simulated).
    friction:
        Viscous joint friction.
    spring:
        Springs in the slides (default: none).
    actuator:
        Actuator force and speed limits.
    joint_limits:
        Base and platform joint cone limits.
    leg_diameter:
        Outer diameter of a leg [m], ≥ 0, for the leg-to-leg clearance check.
    home_pose:
        ``[x, y, z, roll, pitch, yaw]`` [m, rad] at which the legs' home
        directions (cone limits, leg frames) are defined.
    gravity:
        Gravitational acceleration in the base frame [m/s^2], (3,).
    name:
        Free text label.
    """

    base_joints: Array
    platform_joints: Array
    stroke: tuple[float, float] = (0.26, 0.48)
    lower_leg: RigidBody = field(default_factory=_default_lower_leg)
    upper_leg: RigidBody = field(default_factory=_default_upper_leg)
    platform: RigidBody = field(default_factory=_default_platform)
    base: RigidBody = field(default_factory=_default_base)
    friction: Friction = field(default_factory=Friction)
    spring: SlideSprings = field(default_factory=SlideSprings)
    actuator: ActuatorLimits = field(default_factory=ActuatorLimits)
    joint_limits: JointLimits = field(default_factory=JointLimits)
    leg_diameter: float = 0.03
    home_pose: Array = field(default_factory=lambda: np.array(PAPER_HOME_POSE))
    gravity: Array = field(default_factory=lambda: np.array([0.0, 0.0, -STANDARD_GRAVITY]))
    name: str = "custom"

    # Derived at construction (not init arguments, not compared).
    home_lengths: Array = field(init=False, repr=False, compare=False)
    home_directions: Array = field(init=False, repr=False, compare=False)
    home_directions_platform: Array = field(init=False, repr=False, compare=False)
    leg_frames: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        b = _frozen_array(self.base_joints, "base_joints [m]", (6, 3))
        p = _frozen_array(self.platform_joints, "platform_joints [m]", (6, 3))
        for label, pts in (("base_joints", b), ("platform_joints", p)):
            d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
            d[np.diag_indices(6)] = np.inf
            i, j = np.unravel_index(int(np.argmin(d)), d.shape)
            if d[i, j] < 1e-6:
                raise DesignError(
                    f"{label} must be six distinct points: joints {i} and {j} are "
                    f"{d[i, j]:.3g} m apart (need >= 1e-6 m)"
                )
        object.__setattr__(self, "base_joints", b)
        object.__setattr__(self, "platform_joints", p)

        try:
            lo, hi = (float(v) for v in self.stroke)
        except (TypeError, ValueError) as exc:
            raise DesignError(f"stroke must be (l_min, l_max) in m, got {self.stroke!r}") from exc
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
            raise DesignError(
                f"stroke must satisfy 0 < l_min < l_max (finite, m), got ({lo}, {hi})"
            )
        object.__setattr__(self, "stroke", (lo, hi))

        for name, cls in (("lower_leg", RigidBody), ("upper_leg", RigidBody),
                          ("platform", RigidBody), ("base", RigidBody),
                          ("friction", Friction), ("spring", SlideSprings),
                          ("actuator", ActuatorLimits),
                          ("joint_limits", JointLimits)):
            if not isinstance(getattr(self, name), cls):
                raise DesignError(
                    f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}"
                )

        dia = check_finite(self.leg_diameter, "leg_diameter", "m", error=DesignError)
        if dia < 0.0:
            raise DesignError(f"leg_diameter must be >= 0 m, got {dia}")
        object.__setattr__(self, "leg_diameter", dia)
        home = _frozen_array(self.home_pose, "home_pose [m, rad]", (6,))
        if abs(math.cos(home[4])) < 1e-6:
            raise DesignError(
                f"home_pose pitch {math.degrees(home[4]):.3f} deg is at the Euler singularity"
            )
        object.__setattr__(self, "home_pose", home)
        object.__setattr__(self, "gravity", _frozen_array(self.gravity, "gravity [m/s^2]", (3,)))
        object.__setattr__(self, "name", str(self.name))

        R = matrix_from_euler(home[3:])
        legs = home[:3] + p @ R.T - b
        lengths = np.linalg.norm(legs, axis=1)
        for leg, length in enumerate(lengths.tolist()):
            if not lo <= length <= hi:
                raise DesignError(
                    f"leg {leg} length at the home pose is {length:.4f} m, outside the stroke "
                    f"[{lo:.4f}, {hi:.4f}] m; move the joints, the home pose or the stroke"
                )
        u = legs / lengths[:, None]
        for name, arr in (("home_lengths", lengths), ("home_directions", u),
                          ("home_directions_platform", u @ R),
                          ("leg_frames", rotation_z_to(u))):
            arr = np.ascontiguousarray(arr)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        self._check_home_is_valid(legs)

    def _check_home_is_valid(self, legs: Array) -> None:
        # Every run starts and ends at home, so home must itself be a valid pose
        # (docs/workspace.md).  The cone limits are measured from the home leg
        # directions, so a platform mirrored below the base plate would pass
        # them trivially: its legs pointing down is refused first, by name.
        down = np.flatnonzero(legs[:, 2] <= 0.0)
        if down.size:
            leg = int(down[0])
            raise DesignError(
                f"leg {leg} points downwards at the home pose: its platform joint is "
                f"{-legs[leg, 2] * 1e3:.1f} mm below its base joint (home z = "
                f"{self.home_pose[2] * 1e3:.1f} mm); the platform must be above the base plate "
                "— raise the home z or move the joints")
        # here: stewart.workspace imports this module
        from .workspace import SINGULARITY_FLOOR, WorkspaceLimits, check_pose

        # At construction the singularity measure is held to the hard floor only:
        # analytic limit cases (a nearly vertical leg set in the dynamics tests)
        # are designs too.  A design read from a file is held to the full default
        # limits by design_from_dict, and every run checks its whole trajectory.
        floor = WorkspaceLimits.from_design(self, singularity_threshold=SINGULARITY_FLOOR)
        check = check_pose(self, self.home_pose, floor)
        if not check.all_valid:
            raise DesignError(f"the home pose is not a valid pose: {check.reason()}; move the "
                              "home pose or the joints")

    def check_home(self) -> None:
        """Raise :class:`DesignError` unless the home pose passes the full default
        pose-validity check (stroke, joint cones, leg clearance, singularity at the
        default threshold; docs/workspace.md)."""
        from .workspace import check_pose

        check = check_pose(self, self.home_pose)
        if not check.all_valid:
            raise DesignError(f"the home pose is not a valid pose: {check.reason()}; move the "
                              "home pose or the joints")

    __eq__ = _fields_equal
    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def from_points(cls, base_joints: ArrayLike, platform_joints: ArrayLike,
                    **overrides: Any) -> PlatformDesign:
        """Design from joint centres: base joints (6, 3) in {B}, platform joints
        (6, 3) in {P} [m]; ``overrides`` sets any other field (stroke, lower_leg, ...)."""
        unknown = set(overrides) - {f.name for f in dataclasses.fields(cls) if f.init}
        if unknown:
            raise DesignError(f"unknown design field(s): {sorted(unknown)}")
        return cls(base_joints=np.asarray(base_joints, dtype=float),
                   platform_joints=np.asarray(platform_joints, dtype=float), **overrides)

    def replace(self, **changes: Any) -> PlatformDesign:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def total_leg_mass(self) -> float:
        """Mass of one leg, lower plus upper part [kg]."""
        return self.lower_leg.mass + self.upper_leg.mass

    def summary(self) -> str:
        """Human-readable multi-line summary (mm and degrees, labelled)."""
        lo, hi = self.stroke
        lines = [
            f"design: {self.name}",
            f"  stroke               {lo * 1e3:.1f} … {hi * 1e3:.1f} mm",
            f"  home pose            x y z = {np.round(self.home_pose[:3] * 1e3, 3).tolist()} mm,"
            f" roll pitch yaw = {np.round(np.rad2deg(self.home_pose[3:]), 3).tolist()} deg",
            f"  home leg lengths     {np.round(self.home_lengths * 1e3, 2).tolist()} mm",
            f"  platform             {self.platform.mass:g} kg, inertia diag "
            f"{np.round(np.diag(self.platform.inertia), 6).tolist()} kg m^2",
            f"  leg (lower + upper)  {self.lower_leg.mass:g} + {self.upper_leg.mass:g} kg",
            f"  friction             Cp {self.friction.prismatic:g} N s/m, "
            f"Cu {self.friction.base_joint:g} N m s/rad, Cs {self.friction.platform_joint:g} "
            "N m s/rad",
            f"  slide springs        k {np.round(self.spring.stiffness, 3).tolist()} N/m, rest "
            f"{np.round(self.spring.rest_length * 1e3, 2).tolist()} mm",
            f"  actuator limits      ±{self.actuator.force:g} N, ±{self.actuator.speed:g} m/s",
            f"  joint cone limits    base {math.degrees(self.joint_limits.base_cone):.1f} deg, "
            f"platform {math.degrees(self.joint_limits.platform_cone):.1f} deg",
            f"  leg diameter         {self.leg_diameter * 1e3:.1f} mm",
            f"  gravity              {self.gravity.tolist()} m/s^2",
            "  leg  base joint [mm]                platform joint [mm]",
        ]
        for i in range(6):
            bj = np.round(self.base_joints[i] * 1e3, 2).tolist()
            pj = np.round(self.platform_joints[i] * 1e3, 2).tolist()
            lines.append(f"  {i}    {str(bj):32s}  {pj}")
        return "\n".join(lines)


# Joint layout that reaches the paper's trajectory (docs/conventions.md): angles in degrees.
_PAPER_BASE_ANGLES_DEG = (-12.5, 12.5, 107.5, 132.5, 227.5, 252.5)
_PAPER_PLATFORM_ANGLES_DEG = (-47.5, 47.5, 72.5, 167.5, 192.5, 287.5)
_PAPER_BASE_RADIUS = 0.15
_PAPER_PLATFORM_RADIUS = 0.10
_PAPER_BASE_JOINT_Z = -0.05  # joints mounted 50 mm under the base datum


def _circle_points(radius: float, angles_deg: tuple[float, ...], z: float) -> Array:
    a = np.deg2rad(np.asarray(angles_deg))
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(6, z)])


def paper_design() -> PlatformDesign:
    """The paper's Table I platform with a joint layout that reaches its trajectory.

    Base joints on a 0.15 m circle at 120°k ∓ 12.5°, 50 mm below the base
    datum; platform joints on a 0.10 m circle at 60° + 120°k ∓ 12.5°; stroke
    0.26–0.48 m (two 25 cm parts).  See docs/conventions.md for why.
    """
    return PlatformDesign(
        base_joints=_circle_points(_PAPER_BASE_RADIUS, _PAPER_BASE_ANGLES_DEG,
                                   _PAPER_BASE_JOINT_Z),
        platform_joints=_circle_points(_PAPER_PLATFORM_RADIUS, _PAPER_PLATFORM_ANGLES_DEG, 0.0),
        name="paper (Table I, default joint layout)",
    )


# ---------------------------------------------------------------- TOML I/O

def _body_to_dict(body: RigidBody) -> dict[str, Any]:
    return {"mass_kg": body.mass, "com_m": body.com.tolist(),
            "inertia_kg_m2": body.inertia.tolist()}


def _body_from_dict(d: dict[str, Any], name: str) -> RigidBody:
    try:
        return RigidBody(mass=d["mass_kg"], com=d.get("com_m", [0.0, 0.0, 0.0]),
                         inertia=d["inertia_kg_m2"])
    except KeyError as exc:
        raise DesignError(f"[{name}] needs key {exc.args[0]!r}") from exc
    except DesignError as exc:
        raise DesignError(f"[{name}] {exc}") from exc


def design_to_toml(design: PlatformDesign) -> str:
    """The design as TOML text; units are part of every key."""
    import tomli_w

    home = design.home_pose
    doc: dict[str, Any] = {
        "name": design.name,
        "geometry": {
            "base_joints_m": design.base_joints.tolist(),
            "platform_joints_m": design.platform_joints.tolist(),
            "stroke_m": list(design.stroke),
            "leg_diameter_m": design.leg_diameter,
            "home_position_m": home[:3].tolist(),
            "home_orientation_deg": np.rad2deg(home[3:]).tolist(),
            "gravity_m_s2": design.gravity.tolist(),
        },
        "limits": {
            "actuator_force_n": design.actuator.force,
            "actuator_speed_m_s": design.actuator.speed,
            "base_cone_deg": math.degrees(design.joint_limits.base_cone),
            "platform_cone_deg": math.degrees(design.joint_limits.platform_cone),
        },
        "friction": {
            "prismatic_n_s_per_m": design.friction.prismatic,
            "base_joint_n_m_s_per_rad": design.friction.base_joint,
            "platform_joint_n_m_s_per_rad": design.friction.platform_joint,
        },
        **({"spring": {"stiffness_n_per_m": design.spring.stiffness.tolist(),
                       "rest_length_m": design.spring.rest_length.tolist()}}
           if design.spring.active else {}),
        "platform": _body_to_dict(design.platform),
        "lower_leg": _body_to_dict(design.lower_leg),
        "upper_leg": _body_to_dict(design.upper_leg),
        "base": _body_to_dict(design.base),
    }
    header = (
        "# stewart platform design. SI units unless the key says otherwise.\n"
        f"# written {_dt.date.today().isoformat()}\n"
        "# geometry: base joints in the base frame (z up, origin at the base plate centre),\n"
        "#   platform joints in the platform frame; orientation = [roll, pitch, yaw] deg,\n"
        "#   R = Rz(yaw) Ry(pitch) Rx(roll).\n"
        "# rigid bodies: com and inertia (about the COM) in the body's frame; legs: z along\n"
        "#   the leg, lower part's origin at the base joint, upper part's at the platform joint.\n"
    )
    return header + tomli_w.dumps(doc)


def save_design(design: PlatformDesign, path: str | Path) -> Path:
    """Write ``design`` as TOML to ``path`` and return the path."""
    out = Path(path)
    out.write_text(design_to_toml(design), encoding="utf-8")
    return out


def load_design(path: str | Path) -> PlatformDesign:
    """Read a design TOML written by :func:`save_design` (or by hand).

    Missing sections take the defaults of :func:`paper_design`; unknown keys
    are an error (a typo must not silently fall back to a default).
    """
    src = Path(path)
    try:
        doc = tomllib.loads(src.read_bytes().decode("utf-8"))
    except FileNotFoundError as exc:
        raise DesignError(f"design file {src} does not exist") from exc
    except IsADirectoryError as exc:
        raise DesignError(f"design file {src} is a directory; give a .toml file") from exc
    except UnicodeDecodeError as exc:
        raise DesignError(f"design file {src} is not UTF-8 text (byte {exc.start}); give a "
                          "TOML file such as `stewart design export` writes") from exc
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(f"design file {src} is not valid TOML: {exc}") from exc
    return design_from_dict(doc, source=str(src))


#: What each key of a design file holds: "num" a number, "str" a string,
#: ("vec", n) n numbers, ("mat", r, c) r rows of c numbers.
_VALUE_KINDS: dict[str, Any] = {
    "name": "str",
    "geometry.base_joints_m": ("mat", 6, 3), "geometry.platform_joints_m": ("mat", 6, 3),
    "geometry.stroke_m": ("vec", 2), "geometry.leg_diameter_m": "num",
    "geometry.home_position_m": ("vec", 3), "geometry.home_orientation_deg": ("vec", 3),
    "geometry.gravity_m_s2": ("vec", 3),
    "limits.actuator_force_n": "num", "limits.actuator_speed_m_s": "num",
    "limits.base_cone_deg": "num", "limits.platform_cone_deg": "num",
    "friction.prismatic_n_s_per_m": "num", "friction.base_joint_n_m_s_per_rad": "num",
    "friction.platform_joint_n_m_s_per_rad": "num",
    "spring.stiffness_n_per_m": ("vec", 6), "spring.rest_length_m": ("vec", 6),
    "body.mass_kg": "num", "body.com_m": ("vec", 3),
    # the diagonal (3 numbers) or the full matrix (3 rows of 3)
    "body.inertia_kg_m2": ("vec", 3, "or", ("mat", 3, 3)),
}


def _check_document(doc: dict[str, Any], source: str) -> None:
    """Every section a table and every value of its kind, named by key path."""
    for section in ("geometry", "limits", "friction", "spring", "platform", "lower_leg",
                    "upper_leg", "base"):
        if section in doc and not isinstance(doc[section], dict):
            raise DesignError(f"{source}: [{section}] must be a table, got "
                              f"{doc[section]!r} ({kind_name(doc[section])})")
    for key, value in doc.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                path = f"{key}.{sub}"
                kind = _VALUE_KINDS.get(path) or _VALUE_KINDS.get(f"body.{sub}")
                if kind is not None:
                    check_value_kind(v, kind, f"{source}: {path}", error=DesignError)
        elif key in _VALUE_KINDS:
            check_value_kind(value, _VALUE_KINDS[key], f"{source}: {key}", error=DesignError)


_KNOWN_KEYS = {
    "": {"name", "geometry", "limits", "friction", "spring", "platform", "lower_leg",
         "upper_leg", "base"},
    "geometry": {"base_joints_m", "platform_joints_m", "stroke_m", "leg_diameter_m",
                 "home_position_m", "home_orientation_deg", "gravity_m_s2"},
    "limits": {"actuator_force_n", "actuator_speed_m_s", "base_cone_deg", "platform_cone_deg"},
    "friction": {"prismatic_n_s_per_m", "base_joint_n_m_s_per_rad",
                 "platform_joint_n_m_s_per_rad"},
    "spring": {"stiffness_n_per_m", "rest_length_m"},
    "body": {"mass_kg", "com_m", "inertia_kg_m2"},
}


def design_from_dict(doc: dict[str, Any], source: str = "<dict>") -> PlatformDesign:
    """Build a design from the TOML document structure of :func:`design_to_toml`."""
    def check_keys(section: dict[str, Any], kind: str, label: str) -> None:
        unknown = set(section) - _KNOWN_KEYS[kind]
        if unknown:
            raise DesignError(
                f"{source}: unknown key(s) {sorted(unknown)} in [{label or 'top level'}]; "
                f"allowed: {sorted(_KNOWN_KEYS[kind])}"
            )

    check_keys(doc, "", "")
    _check_document(doc, source)
    default = paper_design()
    geo = doc.get("geometry", {})
    check_keys(geo, "geometry", "geometry")
    lim = doc.get("limits", {})
    check_keys(lim, "limits", "limits")
    fr = doc.get("friction", {})
    check_keys(fr, "friction", "friction")
    sp = doc.get("spring", {})
    check_keys(sp, "spring", "spring")
    bodies = {}
    for name in ("platform", "lower_leg", "upper_leg", "base"):
        if name in doc:
            check_keys(doc[name], "body", name)
            bodies[name] = _body_from_dict(doc[name], name)
        else:
            bodies[name] = getattr(default, name)
    home_pos = geo.get("home_position_m", default.home_pose[:3].tolist())
    home_ori = geo.get("home_orientation_deg", np.rad2deg(default.home_pose[3:]).tolist())
    try:
        home = np.concatenate([np.asarray(home_pos, float), np.deg2rad(np.asarray(home_ori,
                                                                                  float))])
        design = PlatformDesign(
            base_joints=np.asarray(geo.get("base_joints_m", default.base_joints), float),
            platform_joints=np.asarray(geo.get("platform_joints_m", default.platform_joints),
                                       float),
            stroke=tuple(geo.get("stroke_m", default.stroke)),
            leg_diameter=geo.get("leg_diameter_m", default.leg_diameter),
            home_pose=home,
            gravity=np.asarray(geo.get("gravity_m_s2", default.gravity), float),
            actuator=ActuatorLimits(
                force=lim.get("actuator_force_n", default.actuator.force),
                speed=lim.get("actuator_speed_m_s", default.actuator.speed)),
            joint_limits=JointLimits(
                base_cone=math.radians(lim.get("base_cone_deg",
                                               math.degrees(default.joint_limits.base_cone))),
                platform_cone=math.radians(lim.get(
                    "platform_cone_deg", math.degrees(default.joint_limits.platform_cone)))),
            friction=Friction(
                prismatic=fr.get("prismatic_n_s_per_m", default.friction.prismatic),
                base_joint=fr.get("base_joint_n_m_s_per_rad", default.friction.base_joint),
                platform_joint=fr.get("platform_joint_n_m_s_per_rad",
                                      default.friction.platform_joint)),
            spring=SlideSprings(
                stiffness=np.asarray(sp.get("stiffness_n_per_m", default.spring.stiffness),
                                     float),
                rest_length=np.asarray(sp.get("rest_length_m", default.spring.rest_length),
                                       float)),
            name=str(doc.get("name", Path(source).stem)),
            **bodies,
        )
        design.check_home()  # a user's design is held to the full default limits
        return design
    except (TypeError, ValueError) as exc:  # DesignError is a ValueError too
        raise DesignError(f"{source}: {exc}") from exc
