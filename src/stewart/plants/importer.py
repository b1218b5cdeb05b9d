"""Import a Stewart platform from an MJCF file the project did not write.

:func:`import_mjcf` reads a third-party model (a CAD export, another lab's
hand-written file: the paper's CAD → ADAMS path) and returns an
:class:`ImportedModel`: the :class:`~stewart.design.PlatformDesign` the
controllers and the supervisor need, the maps the
:class:`~stewart.plants.external.ExternalPlant` uses to run the model *as it
is*, and an :class:`ImportReport` of how far the model is from the ideal
U–P–S chain the analytic model assumes.

Nothing is taken from names.  The design is **measured** on the compiled
model (docs/plants.md, "External models"):

* **topology**: bodies joined without a joint or by a ``weld`` are one rigid
  group; the groups and their joints and ``connect`` equalities form a graph;
  chains that end nowhere (a tool on the platform, a loose object) are set
  aside and reported; the platform is the group six chains meet (or the body
  named by ``platform_body``), and each chain from the ground to it is a leg
  with exactly one slide joint;
* **joint centres**: at each leg end, the least-squares point nearest all
  rotation axes (hinges) and points (balls, connects) between the ground (or
  the platform) and the slide, after ``mj_forward`` at home; the distance of
  each axis from that point is reported, never hidden;
* **mass properties**: the bodies on each side of the slide combined into one
  rigid body in the design's leg frame, the platform group in the platform
  frame; the design holds one leg for all six, so the mean is used and the
  spread reported;
* **friction, limits**: joint damping (Cp, Cu, Cs), slide ranges (stroke),
  hinge and ball ranges (joint cones), the actuators' gear, gain and ranges
  (force limit), the slides' springs (``jnt_stiffness``/``qpos_spring`` →
  ``design.spring``); what the analytic model cannot hold (armature, dry
  friction, springs on rotations, a spin joint, contacts) is listed in the report.

Frames: the base frame {B} is the model's world frame; the platform frame {P}
has its origin at the centroid of the six platform joint centres and the
world's axes at home (so the design's home pose is level).  Units: SI, as a
MuJoCo model is assumed to be (the report flags a gravity that is not).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._types import Array
from ..design import (
    ActuatorLimits,
    Friction,
    JointLimits,
    PlatformDesign,
    RigidBody,
    SlideSprings,
)
from ..errors import ConvergenceError, DependencyError, InputError, StewartError
from ..rotations import rotation_z_to
from .external_model import ExternalKinematics, LegMap
from .mjcf import MUJOCO_REQUIREMENT

try:
    import mujoco
except ImportError as _exc:  # pragma: no cover - exercised only without mujoco
    raise DependencyError(MUJOCO_REQUIREMENT) from _exc

__all__ = ["ExternalModel", "ImportReport", "ImportedModel", "LegReport", "import_mjcf"]

_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_BALL = int(mujoco.mjtJoint.mjJNT_BALL)
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
_WELD = int(mujoco.mjtEq.mjEQ_WELD)
_CONNECT = int(mujoco.mjtEq.mjEQ_CONNECT)
_SITE = int(mujoco.mjtObj.mjOBJ_SITE)
_BODY = int(mujoco.mjtObj.mjOBJ_BODY)

#: A hinge in the slide's own body within this angle of its axis (a cylindrical
#: joint) turns the leg about itself: a spin, not part of either end's joint.
SPIN_AXIS_DEG = 10.0
#: Smallest eigenvalue of the joint-centre normal matrix that still locates a point.
_LOCATE_EIGENVALUE = 1e-6
#: Deviations below these count as an ideal joint [m], [rad].
IDEAL_OFFSET_M, IDEAL_ANGLE_RAD = 1e-9, 1e-9


# ----------------------------------------------------------------- the source


@dataclass(frozen=True, kw_only=True)
class ExternalModel:
    """Where a third-party MJCF model is and what it does not say (frozen, picklable).

    Attributes
    ----------
    path: the MJCF file (stored absolute, so a run in another directory finds it).
    platform_body: name of a body of the moving platform, when the topology
        alone does not tell (None: found from the topology).
    keyframe: name of the model's keyframe that is its home (None: ``qpos0``).
    actuator_force_n: leg force limit [N] for a model whose actuators give
        none (or that has none); None: from the actuators' ranges.
    actuator_speed_m_s: leg speed limit [m/s] (MuJoCo models carry none;
        None: the project's default 0.5 m/s, said in the report).
    stroke_m: ``(l_min, l_max)`` [m] for slides without a range; None: from
        the slide ranges.
    timestep: replaces the model's own ``opt.timestep`` [s] (None: the model's;
        the run's summary records either).
    name: the design's name (None: from the file name).
    """

    path: str
    platform_body: str | None = None
    keyframe: str | None = None
    actuator_force_n: float | None = None
    actuator_speed_m_s: float | None = None
    stroke_m: tuple[float, float] | None = None
    timestep: float | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.path, str | Path):
            raise InputError(f"ExternalModel.path must be a file path, got {self.path!r}")
        object.__setattr__(self, "path", str(Path(self.path).expanduser().resolve()))
        for label, value in (("actuator_force_n", self.actuator_force_n),
                             ("actuator_speed_m_s", self.actuator_speed_m_s),
                             ("timestep", self.timestep)):
            if value is not None and not (math.isfinite(float(value)) and float(value) > 0.0):
                raise InputError(f"ExternalModel.{label} must be a positive number, got {value}")
        if self.stroke_m is not None:
            lo, hi = (float(v) for v in self.stroke_m)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
                raise InputError(f"ExternalModel.stroke_m must be 0 < l_min < l_max [m], got "
                                 f"{self.stroke_m}")
            object.__setattr__(self, "stroke_m", (lo, hi))


# ----------------------------------------------------------------- the report


@dataclass(frozen=True, kw_only=True)
class LegReport:
    """How leg i of the model differs from an ideal U–P–S leg (SI units).

    Attributes
    ----------
    bodies: the bodies of the leg, ground side first.
    slide: the slide joint's name; actuator: the actuator's name.
    base_end, platform_end: what makes each joint (e.g. ``"2 hinges"``).
    base_nonconcurrency_m, platform_nonconcurrency_m: how far the joint's axes
        (and ball or connect points) are from meeting in one point: the largest
        distance between any two of them [m] (0 for an ideal joint; two hinges
        offset by h: h).  The joint centre is their least-squares nearest point.
    slide_misalignment_rad: angle between the slide axis and the line
        through the two joint centres [rad].
    sign: +1 if the slide coordinate grows as the leg lengthens.
    newton_per_ctrl: leg force per unit of ``ctrl`` [N].
    force_limit_n: the model's own leg force limit [N] (None: unlimited).
    stroke_m: the slide's range as leg lengths [m] (None: unlimited).
    first_hinge_vs_leg_frame_rad: angle between the first base hinge and the
        design's leg-frame x axis (the analytic universal joint turns about
        that axis first; a different axis changes the leg's spin) [rad].
    lower_mass_kg, upper_mass_kg: the leg's two parts as combined [kg].
    cardan_mass_kg: of that, the bodies between two joints (cardan crosses,
        rod ends) lumped into the part they move with [kg].
    slide_stiffness_n_per_m: the slide's spring [N/m] (0: none; in the design
        as ``design.spring``); slide_spring_rest_length_m: its rest length as a
        leg length [m].
    spin_joints: hinges about the leg's own axis (not in the analytic model).
    """

    bodies: tuple[str, ...]
    slide: str
    actuator: str
    base_end: str
    platform_end: str
    base_nonconcurrency_m: float
    platform_nonconcurrency_m: float
    slide_misalignment_rad: float
    sign: float
    newton_per_ctrl: float
    force_limit_n: float | None
    stroke_m: tuple[float, float] | None
    first_hinge_vs_leg_frame_rad: float | None
    lower_mass_kg: float
    upper_mass_kg: float
    cardan_mass_kg: float
    slide_stiffness_n_per_m: float
    slide_spring_rest_length_m: float | None
    spin_joints: tuple[str, ...] = ()


@dataclass(frozen=True, kw_only=True)
class ImportReport:
    """What the importer found, and how far the model is from the ideal chain.

    ``to_dict()`` is the JSON of ``import_report.json``; ``format()`` the text
    ``stewart import-mjcf`` prints.  Every figure is SI.
    """

    path: str
    sha256: str
    model: dict[str, Any]
    base_body: str
    platform_body: str
    other_actuators: tuple[str, ...]
    platform_bodies: tuple[str, ...]
    ground_bodies: tuple[str, ...]
    unmodelled_bodies: dict[str, float]
    legs: tuple[LegReport, ...]
    mass_spread: dict[str, float]
    home_closure_gap_m: float
    static_forces_model_n: tuple[float, ...]
    static_forces_design_n: tuple[float, ...]
    static_solve_residual: float
    encoder_vs_design_lengths_m: float | None
    posed_samples: int
    loaded_closure_stretch_m: float | None
    loaded_platform_sag_m: float | None
    contacts_at_home: tuple[str, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def static_force_difference_n(self) -> float:
        """max |F_model − F_design| at home, at rest [N]."""
        return float(np.max(np.abs(np.subtract(self.static_forces_model_n,
                                               self.static_forces_design_n))))

    @property
    def ideal(self) -> bool:
        """True if every leg is an ideal U–P–S leg (axes meet, slide on the centre line)."""
        return all(leg.base_nonconcurrency_m <= IDEAL_OFFSET_M
                   and leg.platform_nonconcurrency_m <= IDEAL_OFFSET_M
                   and leg.slide_misalignment_rad <= IDEAL_ANGLE_RAD
                   and not leg.spin_joints for leg in self.legs)

    def worst(self) -> dict[str, float | None]:
        """The largest residuals of the import over the six legs (SI)."""
        return {
            "nonconcurrency_m": max(max(leg.base_nonconcurrency_m, leg.platform_nonconcurrency_m)
                                    for leg in self.legs),
            "slide_misalignment_rad": max(leg.slide_misalignment_rad for leg in self.legs),
            "static_force_difference_n": self.static_force_difference_n,
            "encoder_vs_design_lengths_m": self.encoder_vs_design_lengths_m,
            "leg_mass_spread": self.mass_spread["mass"],
            "cardan_mass_kg": max(leg.cardan_mass_kg for leg in self.legs),
            "first_hinge_vs_leg_frame_rad": max(
                (leg.first_hinge_vs_leg_frame_rad for leg in self.legs
                 if leg.first_hinge_vs_leg_frame_rad is not None), default=None),
        }

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-ready data."""
        return {
            "path": self.path, "sha256": self.sha256, "model": self.model,
            "ideal_ups": self.ideal, "base_body": self.base_body,
            "platform_body": self.platform_body, "other_actuators": list(self.other_actuators),
            "worst": self.worst(),
            "platform_bodies": list(self.platform_bodies),
            "ground_bodies": list(self.ground_bodies),
            "unmodelled_bodies_kg": dict(self.unmodelled_bodies),
            "legs": [{k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(leg).items()}
                     for leg in self.legs],
            "mass_spread": dict(self.mass_spread),
            "home_closure_gap_m": self.home_closure_gap_m,
            "static_forces_model_n": list(self.static_forces_model_n),
            "static_forces_design_n": list(self.static_forces_design_n),
            "static_force_difference_n": self.static_force_difference_n,
            "static_solve_residual": self.static_solve_residual,
            "encoder_vs_design_lengths_m": self.encoder_vs_design_lengths_m,
            "posed_samples": self.posed_samples,
            "loaded_closure_stretch_m": self.loaded_closure_stretch_m,
            "loaded_platform_sag_m": self.loaded_platform_sag_m,
            "contacts_at_home": list(self.contacts_at_home),
            "notes": list(self.notes),
        }

    def format(self) -> str:
        """A human-readable summary (mm, degrees, N)."""
        def mm(x: float | None) -> str:
            return "—" if x is None else f"{x * 1e3:.4g} mm"

        lines = [
            f"model           {self.path}",
            f"                {self.model['nbody']} bodies, nq {self.model['nq']}, "
            f"nv {self.model['nv']}, {self.model['neq']} equalities, {self.model['nu']} "
            f"actuators, {self.model['timestep_s'] * 1e3:g} ms {self.model['integrator']}",
            f"frames          base: {self.base_body}; platform: {self.platform_body} "
            f"(with {', '.join(self.platform_bodies[1:]) or 'no other body'})",
            f"ideal U-P-S     {'yes' if self.ideal else 'NO (see below)'}",
            "leg  base joint      non-conc.   platform joint  non-conc.   slide tilt  sign  "
            "cardans   spring     actuator",
        ]
        for i, leg in enumerate(self.legs):
            spring = "—" if leg.slide_stiffness_n_per_m == 0.0 else \
                f"{leg.slide_stiffness_n_per_m:.4g} N/m"
            lines.append(
                f"{i:<4} {leg.base_end:<15} {mm(leg.base_nonconcurrency_m):<11} "
                f"{leg.platform_end:<15} {mm(leg.platform_nonconcurrency_m):<11} "
                f"{leg.slide_misalignment_rad * 1e3:<7.3g} mrad {leg.sign:+.0f}    "
                f"{leg.cardan_mass_kg:<6.3g}kg {spring:<10} {leg.actuator}")
        if self.other_actuators:
            lines.append("other actuators held at 0: " + ", ".join(self.other_actuators))
        lines += [
            f"mass spread     legs differ by up to {self.mass_spread['mass'] * 100:.3g} % in "
            f"mass (the design uses their mean)",
            f"static forces   at home: model {np.round(self.static_forces_model_n, 4).tolist()} "
            "N",
            f"                design (analytic) differs by {self.static_force_difference_n:.3g} N",
            f"leg lengths     encoder vs the design's IK over {self.posed_samples} poses: "
            f"{mm(self.encoder_vs_design_lengths_m)}",
            f"closure         gap at home {mm(self.home_closure_gap_m)}; under the static load "
            f"for 0.2 s it stretches {mm(self.loaded_closure_stretch_m)} and the platform sags "
            f"{mm(self.loaded_platform_sag_m)}",
        ]
        if self.contacts_at_home:
            lines.append(f"contacts        {len(self.contacts_at_home)} at home: "
                         + ", ".join(self.contacts_at_home[:6]))
        if self.unmodelled_bodies:
            lines.append("set aside       " + ", ".join(
                f"{k} ({v:.3g} kg)" for k, v in self.unmodelled_bodies.items()))
        lines += [f"note            {n}" for n in self.notes]
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class ImportedModel:
    """An imported model: the measured design, the maps that run it, the report.

    Attributes
    ----------
    source: what was imported (:class:`ExternalModel`).
    design: the measured :class:`~stewart.design.PlatformDesign`.
    kinematics: the compiled model with its leg and platform maps
        (:class:`~stewart.plants.external_model.ExternalKinematics`).
    report: :class:`ImportReport`.
    """

    source: ExternalModel
    design: PlatformDesign
    kinematics: ExternalKinematics
    report: ImportReport

    @property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel``."""
        return self.kinematics.model


# ----------------------------------------------------------------- loading


def _load(source: ExternalModel) -> tuple[Any, str]:
    path = Path(source.path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        raise InputError(f"the model file {path} does not exist") from exc
    except IsADirectoryError as exc:
        raise InputError(f"the model file {path} is a directory; give an MJCF (.xml) file") \
            from exc
    except OSError as exc:
        raise InputError(f"cannot read the model file {path}: {exc.strerror}") from exc
    root = _root_element(raw)
    if root is not None and root != "mujoco":
        raise InputError(
            f"{path} is not an MJCF file: its root element is <{root}>, not <mujoco>; load a "
            "URDF into MuJoCo and close its loops first (docs/external-models.md)")
    try:
        m = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        text = str(exc).strip().replace("\n", " ")
        raise InputError(f"MuJoCo cannot load {path}: {text}") from exc
    # MuJoCo would otherwise silently reset a diverging simulation to t = 0
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    if source.timestep is not None:
        m.opt.timestep = float(source.timestep)
    return m, hashlib.sha256(raw).hexdigest()


def _root_element(raw: bytes) -> str | None:
    """The XML root element's tag, or None if the text is not XML (MuJoCo then
    gives its own message)."""
    import io
    import xml.etree.ElementTree as ET

    try:
        for _, elem in ET.iterparse(io.BytesIO(raw), events=("start",)):
            return str(elem.tag)
    except ET.ParseError:
        return None
    return None


def _name(m: Any, kind: Any, i: int, fallback: str) -> str:
    n = mujoco.mj_id2name(m, kind, int(i))
    return n if n else f"{fallback} {int(i)}"


def _body_name(m: Any, b: int) -> str:
    return "world" if b == 0 else _name(m, mujoco.mjtObj.mjOBJ_BODY, b, "body")


def _joint_name(m: Any, j: int) -> str:
    return _name(m, mujoco.mjtObj.mjOBJ_JOINT, j, "joint")


# ----------------------------------------------------------------- topology


@dataclass
class _Edge:
    """A joint edge of the mechanism graph between two rigid groups."""

    a: int                 # group ids
    b: int
    kind: str              # "joints" (a tree edge) or "connect"
    joints: tuple[int, ...] = ()
    parent_body: int = -1  # for "joints": the edge goes parent -> child
    child_body: int = -1
    eq: int = -1           # for "connect"
    bodies: tuple[int, int] = (-1, -1)

    def other(self, g: int) -> int:
        return self.b if g == self.a else self.a


@dataclass
class _Leg:
    """One leg's path from the ground group to the platform group."""

    steps: list[tuple[_Edge, int, int]]     # (edge, from group, to group)
    elements: list[tuple[str, int]]          # ("hinge"|"ball"|"slide"|"connect", id) in order
    lower_groups: list[int]
    upper_groups: list[int]
    slide_edge: int


@dataclass
class _Topology:
    group_of: NDArray[np.int64]     # body -> group
    members: dict[int, list[int]]   # group -> bodies
    ground: int
    platform: int
    legs: list[_Leg]
    pruned: list[int]               # bodies set aside
    ignored_equalities: list[str]


def _groups(m: Any) -> tuple[NDArray[np.int64], dict[int, list[int]]]:
    """Rigid groups: bodies without a joint to their parent, or welded together."""
    parent = list(range(m.nbody))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def union(a: int, b: int) -> None:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)

    for b in range(1, m.nbody):
        if int(m.body_jntnum[b]) == 0:
            union(b, int(m.body_parentid[b]))
    for k in range(m.neq):
        if int(m.eq_type[k]) == _WELD and bool(m.eq_active0[k]):
            b1, b2 = _equality_bodies(m, k)
            union(b1, b2)
    group_of = np.array([find(b) for b in range(m.nbody)], dtype=np.int64)
    members: dict[int, list[int]] = {}
    for b, g in enumerate(group_of.tolist()):
        members.setdefault(g, []).append(b)
    return group_of, members


def _equality_bodies(m: Any, k: int) -> tuple[int, int]:
    o1, o2 = int(m.eq_obj1id[k]), int(m.eq_obj2id[k])
    if int(m.eq_objtype[k]) == _SITE:
        return int(m.site_bodyid[o1]), int(m.site_bodyid[o2])
    return o1, max(o2, 0)


def _edges(m: Any, group_of: NDArray[np.int64]) -> tuple[list[_Edge], list[str]]:
    edges: list[_Edge] = []
    ignored: list[str] = []
    for b in range(1, m.nbody):
        n = int(m.body_jntnum[b])
        if n == 0:
            continue
        joints = tuple(range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + n))
        if any(int(m.jnt_type[j]) == _FREE for j in joints):
            continue  # a free joint constrains nothing
        p = int(m.body_parentid[b])
        edges.append(_Edge(a=int(group_of[p]), b=int(group_of[b]), kind="joints", joints=joints,
                           parent_body=p, child_body=b))
    for k in range(m.neq):
        if not bool(m.eq_active0[k]):
            continue
        kind = int(m.eq_type[k])
        if kind == _CONNECT:
            b1, b2 = _equality_bodies(m, k)
            edges.append(_Edge(a=int(group_of[b1]), b=int(group_of[b2]), kind="connect", eq=k,
                               bodies=(b1, b2)))
        elif kind != _WELD:
            ignored.append(_name(m, mujoco.mjtObj.mjOBJ_EQUALITY, k, "equality"))
    return [e for e in edges if e.a != e.b], ignored


def _topology(m: Any, platform_body: str | None) -> _Topology:
    group_of, members = _groups(m)
    edges, ignored = _edges(m, group_of)
    ground = int(group_of[0])
    forced: int | None = None
    if platform_body is not None:
        bid = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, platform_body))
        if bid < 0:
            raise InputError(f"the model has no body named {platform_body!r} (platform_body)")
        forced = int(group_of[bid])
        if forced == ground:
            raise InputError(f"body {platform_body!r} is fixed to the ground; the platform "
                             "must move")
    # set aside the chains that end nowhere (a tool on the platform, loose objects)
    pruned: list[int] = []
    alive = set(members)
    while True:
        degree = {g: 0 for g in alive}
        for e in edges:
            if e.a in alive and e.b in alive:
                degree[e.a] += 1
                degree[e.b] += 1
        leaves = [g for g in alive if g not in (ground, forced) and degree[g] <= 1]
        if not leaves:
            break
        for g in leaves:
            alive.discard(g)
            pruned += members[g]
    edges = [e for e in edges if e.a in alive and e.b in alive]
    if forced is not None:
        platform = forced
    else:
        candidates = [g for g in alive if g != ground and degree[g] == 6]
        if len(candidates) != 1:
            what = ("no rigid body where six chains meet" if not candidates else
                    "several bodies where six chains meet: " + "; ".join(
                        _body_name(m, members[g][0]) for g in candidates))
            raise InputError(f"cannot tell the platform: {what}; name it with platform_body "
                             "(--platform-body)")
        platform = candidates[0]
    if degree[ground] != 6 or degree[platform] != 6:
        raise InputError(
            f"not a six-legged platform: {degree[ground]} chains leave the ground and "
            f"{degree[platform]} reach the platform ({_body_name(m, members[platform][0])}); "
            "a Stewart platform has six legs from the ground to the platform")
    for g in alive:
        if g not in (ground, platform) and degree[g] != 2:
            raise InputError(f"body {_body_name(m, members[g][0])} joins {degree[g]} chains; "
                             "each leg must be one chain from the ground to the platform")
    by_group: dict[int, list[_Edge]] = {g: [] for g in alive}
    for e in edges:
        by_group[e.a].append(e)
        by_group[e.b].append(e)
    legs = [_walk(m, e, ground, platform, by_group, members) for e in by_group[ground]]
    return _Topology(group_of=group_of, members=members, ground=ground, platform=platform,
                     legs=legs, pruned=sorted(pruned), ignored_equalities=ignored)


def _walk(m: Any, first: _Edge, ground: int, platform: int, by_group: dict[int, list[_Edge]],
          members: dict[int, list[int]]) -> _Leg:
    steps: list[tuple[_Edge, int, int]] = []
    cur, edge = ground, first
    while True:
        nxt = edge.other(cur)
        steps.append((edge, cur, nxt))
        if nxt == platform:
            break
        if nxt == ground or len(steps) > 64:
            raise InputError("a chain from the ground returns to the ground without reaching "
                             "the platform")
        edge = next(e for e in by_group[nxt] if e is not edge)
        cur = nxt
    elements: list[tuple[str, int]] = []
    slide_edge = -1
    slides: list[int] = []
    for s, (e, frm, _) in enumerate(steps):
        if e.kind == "connect":
            elements.append(("connect", e.eq))
            continue
        forward = frm == e.a  # a tree edge runs from the parent's group (a) to the child's
        order = list(e.joints) if forward else list(reversed(e.joints))
        for j in order:
            t = int(m.jnt_type[j])
            kind = "hinge" if t == _HINGE else "ball" if t == _BALL else "slide"
            if kind == "slide":
                slides.append(j)
                slide_edge = s
            elements.append((kind, j))
    names = [_body_name(m, b) for _, frm, to in steps[:-1] for b in members[to]]
    if len(slides) != 1:
        raise InputError(
            f"the chain from the ground to the platform through {names or ['(no body)']} has "
            f"{len(slides)} slide joints; each leg needs exactly one prismatic (slide) joint")
    lower = [to for _, _, to in steps[:slide_edge]]
    upper = [to for _, _, to in steps[slide_edge:-1]]
    return _Leg(steps=steps, elements=elements, lower_groups=lower, upper_groups=upper,
                slide_edge=slide_edge)


# ----------------------------------------------------------------- measuring


def _fit_centre(lines: list[tuple[Array, Array]], points: list[Array]) -> tuple[Array, float]:
    """The point nearest all ``lines`` (anchor, unit axis) and ``points`` in
    least squares, and their non-concurrency: the largest distance between
    any two of them [m]."""
    A = np.zeros((3, 3))
    rhs = np.zeros(3)
    for p, a in lines:
        P = np.eye(3) - np.outer(a, a)
        A += P
        rhs += P @ p
    for q in points:
        A += np.eye(3)
        rhs += q
    if np.linalg.eigvalsh(A)[0] < _LOCATE_EIGENVALUE:
        raise ValueError("does not locate a point")
    return np.linalg.solve(A, rhs), _nonconcurrency(lines, points)


def _nonconcurrency(lines: list[tuple[Array, Array]], points: list[Array]) -> float:
    def line_point(p: Array, a: Array, q: Array) -> float:
        return float(np.linalg.norm((np.eye(3) - np.outer(a, a)) @ (q - p)))

    worst = 0.0
    for k, (p1, a1) in enumerate(lines):
        for p2, a2 in lines[k + 1:]:
            c = np.cross(a1, a2)
            nc = float(np.linalg.norm(c))
            dist = abs(float((p2 - p1) @ c)) / nc if nc > 1e-12 else line_point(p1, a1, p2)
            worst = max(worst, dist)
        for q in points:
            worst = max(worst, line_point(p1, a1, q))
    for k, q1 in enumerate(points):
        for q2 in points[k + 1:]:
            worst = max(worst, float(np.linalg.norm(q1 - q2)))
    return worst


def _connect_point(m: Any, d: Any, k: int) -> Array:
    """World position of a connect equality's anchor (on its first object)."""
    if int(m.eq_objtype[k]) == _SITE:
        return np.array(d.site_xpos[int(m.eq_obj1id[k])])
    b1 = int(m.eq_obj1id[k])
    return np.array(d.xpos[b1] + d.xmat[b1].reshape(3, 3) @ m.eq_data[k, :3])


def _end_kind(elements: list[tuple[str, int]]) -> str:
    counts: dict[str, int] = {}
    for kind, _ in elements:
        counts[kind] = counts.get(kind, 0) + 1
    plural = {"hinge": "hinges", "ball": "balls", "connect": "connects"}
    return " + ".join(f"{n} {plural[k] if n > 1 else k}" for k, n in counts.items()) or "none"


def _composite(m: Any, d: Any, bodies: Iterable[int]) -> tuple[float, Array, Array]:
    """Mass [kg], COM (world) and inertia about the COM (world axes) of bodies."""
    mass = 0.0
    first = np.zeros(3)
    parts = []
    for b in bodies:
        mb = float(m.body_mass[b])
        if mb <= 0.0:
            continue
        R = d.ximat[b].reshape(3, 3)
        parts.append((mb, np.array(d.xipos[b]), R @ np.diag(m.body_inertia[b]) @ R.T))
        mass += mb
        first += mb * d.xipos[b]
    if mass == 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    com = first / mass
    inertia = np.zeros((3, 3))
    for mb, c, inertia_b in parts:
        r = c - com
        inertia += inertia_b + mb * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return mass, com, inertia


def _body_in(mass: float, com: Array, inertia: Array, origin: Array, axes: Array) -> RigidBody:
    """A RigidBody in the frame (origin, axes) from world-frame mass properties."""
    if mass <= 0.0:
        return RigidBody(mass=1e-9, com=np.zeros(3), inertia=np.eye(3) * 1e-12)
    local = axes.T @ inertia @ axes
    local = 0.5 * (local + local.T)
    if np.linalg.eigvalsh(local)[0] <= 1e-12 * max(float(np.trace(local)), 1e-300):
        # a point mass (a body with no inertia of its own): keep the design valid
        local = local + np.eye(3) * max(1e-12, 1e-9 * float(np.trace(local)))
    return RigidBody(mass=mass, com=axes.T @ (com - origin), inertia=local)


@dataclass
class _Measured:
    """What one leg measured (world frame, home)."""

    base: Array
    platform: Array
    base_offset: float
    platform_offset: float
    base_kind: str
    platform_kind: str
    slide: int
    sign: float
    misalignment: float
    first_hinge_axis: Array | None
    spins: list[int]
    base_dofs: list[int]          # dof addresses of the base-end rotations
    platform_dofs: list[int]
    connect_at_platform: bool
    base_cone: float | None
    platform_cone: float | None
    q_home: float


def _angle(a: Array, b: Array) -> float:
    """Angle [rad] between two lines (unit directions, either sign), in [0, π/2]."""
    return math.atan2(float(np.linalg.norm(np.cross(a, b))), abs(float(a @ b)))


def _dofs(m: Any, j: int) -> list[int]:
    n = 3 if int(m.jnt_type[j]) == _BALL else 1
    return list(range(int(m.jnt_dofadr[j]), int(m.jnt_dofadr[j]) + n))


def _cone(m: Any, joints: list[int], home_qpos: Array) -> float | None:
    """The joint cone [rad] the ranges of one leg end allow (None: unlimited)."""
    limits: list[float] = []
    for j in joints:
        if not bool(m.jnt_limited[j]):
            continue
        lo, hi = (float(v) for v in m.jnt_range[j])
        if int(m.jnt_type[j]) == _BALL:
            limits.append(hi)
        else:
            q0 = float(home_qpos[int(m.jnt_qposadr[j])])
            limits.append(min(abs(lo - q0), abs(hi - q0)))
    return min(limits) if limits else None


def _measure_leg(m: Any, d: Any, topo: _Topology, leg: _Leg, index: int) -> _Measured:
    slide = next(j for kind, j in leg.elements if kind == "slide")
    axis = np.array(d.xaxis[slide])
    split = next(k for k, (kind, _) in enumerate(leg.elements) if kind == "slide")
    ends: list[tuple[Array, float, str, list[int], list[int], list[int]]] = []
    spins: list[int] = []
    first_hinge: Array | None = None
    for side, elems in (("base", leg.elements[:split]), ("platform", leg.elements[split + 1:])):
        lines: list[tuple[Array, Array]] = []
        points: list[Array] = []
        kept: list[tuple[str, int]] = []
        dofs: list[int] = []
        joints: list[int] = []
        for kind, idx in elems:
            if kind == "hinge":
                a = np.array(d.xaxis[idx])
                if int(m.jnt_bodyid[idx]) == int(m.jnt_bodyid[slide]) and \
                        abs(float(a @ axis)) > math.cos(math.radians(SPIN_AXIS_DEG)):
                    spins.append(idx)  # a cylindrical joint's turn about the leg itself
                    continue
                lines.append((np.array(d.xanchor[idx]), a))
                if side == "base" and first_hinge is None:
                    first_hinge = a
            elif kind == "ball":
                points.append(np.array(d.xanchor[idx]))
            else:
                points.append(_connect_point(m, d, idx))
            kept.append((kind, idx))
            if kind != "connect":
                dofs += _dofs(m, idx)
                joints.append(idx)
        try:
            centre, offset = _fit_centre(lines, points)
        except ValueError:
            raise InputError(
                f"leg {index}: the {side} end ({_end_kind(kept)}: "
                f"{[_joint_name(m, j) for k, j in kept if k != 'connect']}) does not locate a "
                "joint centre (one hinge, or parallel hinges); a leg needs a universal or "
                "spherical joint at each end") from None
        ends.append((centre, offset, _end_kind(kept), dofs, joints,
                     [1 for k, _ in kept if k == "connect"]))
    (b, b_off, b_kind, b_dofs, b_joints, _), (p, p_off, p_kind, p_dofs, p_joints, p_conn) = ends
    L = p - b
    n = L / np.linalg.norm(L)
    # does the slide move its child toward the platform? (the edge's direction on the path)
    edge, frm, _ = leg.steps[leg.slide_edge]
    child_on_platform_side = frm == edge.a
    rate = float(axis @ n) * (1.0 if child_on_platform_side else -1.0)
    # the angle from atan2, not acos: acos loses half the digits near 1
    tilt = _angle(axis, n)
    return _Measured(
        base=b, platform=p, base_offset=b_off, platform_offset=p_off, base_kind=b_kind,
        platform_kind=p_kind, slide=slide, sign=1.0 if rate > 0 else -1.0,
        misalignment=tilt, first_hinge_axis=first_hinge,
        spins=spins, base_dofs=b_dofs, platform_dofs=p_dofs, connect_at_platform=bool(p_conn),
        base_cone=_cone(m, b_joints, d.qpos), platform_cone=_cone(m, p_joints, d.qpos),
        q_home=float(d.qpos[int(m.jnt_qposadr[slide])]))


@dataclass
class _Drive:
    actuator: int
    per_actuator_force: float
    per_ctrl: float
    limit: float | None


def _joint_actuators(m: Any, joint: int) -> list[int]:
    joint_trn = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
    return [k for k in range(m.nu)
            if int(m.actuator_trntype[k]) in joint_trn and int(m.actuator_trnid[k, 0]) == joint]


def _drive(m: Any, slide: int, sign: float, index: int, leg: _Leg) -> _Drive:
    """The actuator on a leg's slide: how a leg force becomes ``ctrl``, and its limit."""
    found = _joint_actuators(m, slide)
    if not found:
        rotary = [(k, j) for kind, j in leg.elements if kind in ("hinge", "ball")
                  for k in _joint_actuators(m, j)]
        if rotary:
            k, j = rotary[0]
            raise InputError(
                f"leg {index} is driven by the rotary actuator "
                f"{_name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, k, 'actuator')!r} on "
                f"{_joint_name(m, j)}; the importer needs a linear force actuator on each "
                f"leg's slide ({_joint_name(m, slide)})")
        raise InputError(f"leg {index}'s slide {_joint_name(m, slide)} has no actuator; a "
                         "Stewart platform needs six force actuators, one on each leg's slide "
                         "(<motor joint=...>)")
    if len(found) > 1:
        names = [_name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, k, "actuator") for k in found]
        raise InputError(f"leg {index}'s slide {_joint_name(m, slide)} has {len(found)} "
                         f"actuators {names}; the importer needs one force actuator per leg")
    k = found[0]
    name = _name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, k, "actuator")
    kinds = (int(m.actuator_gaintype[k]), int(m.actuator_biastype[k]), int(m.actuator_dyntype[k]))
    if kinds != (int(mujoco.mjtGain.mjGAIN_FIXED), int(mujoco.mjtBias.mjBIAS_NONE),
                 int(mujoco.mjtDyn.mjDYN_NONE)):
        raise InputError(
            f"actuator {name!r} on leg {index} is not a force actuator (gain type "
            f"{kinds[0]}, bias type {kinds[1]}, dynamics {kinds[2]}: a position or velocity "
            "servo, a filter or a muscle); the controllers command leg forces: make it a "
            "<motor> (or <general> with a fixed gain and no bias), or remove it so forces go "
            "in as generalized forces")
    gear = float(m.actuator_gear[k, 0])
    gain = float(m.actuator_gainprm[k, 0])
    if gear == 0.0 or gain == 0.0:
        raise InputError(f"actuator {name!r} on leg {index} has gear {gear} and gain {gain}: "
                         "it applies no force")
    limits = []
    for limited, rng, scale in ((m.actuator_ctrllimited[k], m.actuator_ctrlrange[k],
                                 abs(gear * gain)),
                                (m.actuator_forcelimited[k], m.actuator_forcerange[k],
                                 abs(gear))):
        if bool(limited):
            lo, hi = (float(v) for v in rng)
            if lo >= 0.0 or hi <= 0.0:
                raise InputError(f"actuator {name!r} on leg {index} can only push one way "
                                 f"(range [{lo:g}, {hi:g}]); a leg must push and pull")
            limits.append(scale * min(-lo, hi))
    return _Drive(actuator=k, per_actuator_force=sign * gear, per_ctrl=sign * gear * gain,
                  limit=min(limits) if limits else None)


def _stroke(m: Any, slide: int, sign: float, q0: float, length: float
            ) -> tuple[float, float] | None:
    if not bool(m.jnt_limited[slide]):
        return None
    lo, hi = (length + sign * (float(v) - q0) for v in m.jnt_range[slide])
    return (min(lo, hi), max(lo, hi))


# ----------------------------------------------------------------- the import


def import_mjcf(source: ExternalModel | str | Path) -> ImportedModel:
    """Measure a third-party MJCF model of a Stewart platform.

    Parameters
    ----------
    source: an :class:`ExternalModel`, or just the file's path.

    Returns
    -------
    :class:`ImportedModel`: the measured design, the maps to run the model and
    the report (see the module docstring for what is measured and how).

    Raises
    ------
    InputError: the file is missing or MuJoCo cannot load it; the model is not
        a six-legged platform (the message says what was found); a leg end
        does not locate a joint centre; an actuator is not a force actuator;
        the model gives no stroke or force limit and none is given.
    DesignError: the measured values make no valid design.
    """
    src = source if isinstance(source, ExternalModel) else ExternalModel(path=str(source))
    m, sha = _load(src)
    d = mujoco.MjData(m)
    topo = _topology(m, src.platform_body)
    home = _home_qpos(m, src.keyframe)
    pbody = _platform_body(m, topo, src.platform_body)
    # close the loops at home first: a site-form connect may have a gap there
    closer = ExternalKinematics(m, legs=(), platform_body=pbody, p_base=np.zeros(3),
                                R_base=np.eye(3), home_qpos=home)
    d.qpos[:] = home
    mujoco.mj_fwdPosition(m, d)
    home_gap = closer.closure_gaps(d)[0]
    try:
        home = closer.solve_qpos(None, start=home)
    except ConvergenceError as exc:
        raise InputError(f"{src.path}: the loops do not close at home ({exc})") from exc
    mujoco.mj_resetData(m, d)
    d.qpos[:] = home
    mujoco.mj_forward(m, d)
    measured = [_measure_leg(m, d, topo, leg, i) for i, leg in enumerate(topo.legs)]
    drives = [_drive(m, me.slide, me.sign, i, leg)
              for i, (me, leg) in enumerate(zip(measured, topo.legs, strict=True))]
    # legs are numbered in the model's actuator order (the author's numbering)
    order = sorted(range(6), key=lambda i: drives[i].actuator)
    legs = [topo.legs[i] for i in order]
    measured = [measured[i] for i in order]
    drives = [drives[i] for i in order]
    return _assemble(src, sha, m, d, topo, home, home_gap, legs, measured, drives, pbody)


def _home_qpos(m: Any, keyframe: str | None) -> Array:
    if keyframe is None:
        return np.array(m.qpos0)
    k = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, keyframe))
    if k < 0:
        names = [_name(m, mujoco.mjtObj.mjOBJ_KEY, i, "key") for i in range(m.nkey)]
        raise InputError(f"the model has no keyframe {keyframe!r} (it has {names or 'none'})")
    return np.array(m.key_qpos[k])


def _assemble(src: ExternalModel, sha: str, m: Any, d: Any, topo: _Topology, home: Array,
              home_gap: float, legs: list[_Leg], measured: list[_Measured],
              drives: list[_Drive], pbody: int) -> ImportedModel:
    notes: list[str] = []
    bbody = _base_body(m, topo, legs)
    p_B, R_B = np.array(d.xpos[bbody]), d.xmat[bbody].reshape(3, 3).copy()
    x_P, R_P = np.array(d.xpos[pbody]), d.xmat[pbody].reshape(3, 3).copy()
    base_w = np.array([me.base for me in measured])       # world frame
    plat_w = np.array([me.platform for me in measured])
    lengths = np.linalg.norm(plat_w - base_w, axis=1)
    directions_B = ((plat_w - base_w) / lengths[:, None]) @ R_B
    frames_B = rotation_z_to(directions_B)                 # the design's leg frames, in {B}
    frames_w = np.einsum("ab,ibc->iac", R_B, frames_B)
    # mass properties: each leg's two parts in the design's leg frames, then the mean
    lowers, uppers, cardans = [], [], []
    for i, leg in enumerate(legs):
        lo = _composite(m, d, [b for g in leg.lower_groups for b in topo.members[g]])
        up = _composite(m, d, [b for g in leg.upper_groups for b in topo.members[g]])
        lowers.append(_body_in(*lo, base_w[i], frames_w[i]))
        uppers.append(_body_in(*up, plat_w[i], frames_w[i]))
        # bodies between a joint and the part the slide carries: cardans, rod ends
        between = leg.lower_groups[:-1] + leg.upper_groups[1:]
        cardans.append(sum(float(m.body_mass[b]) for g in between for b in topo.members[g]))
    lower, lower_spread = _mean_body(lowers)
    upper, upper_spread = _mean_body(uppers)
    platform = _body_in(*_composite(m, d, topo.members[topo.platform]), x_P, R_P)
    base = _body_in(*_composite(m, d, topo.members[topo.ground]), p_B, R_B)
    friction = _friction(m, measured, notes)
    springs = _springs(m, measured, lengths)
    stroke = _design_stroke(src, m, measured, lengths, notes)
    force = _force_limit(src, drives, notes)
    speed = src.actuator_speed_m_s
    if speed is None:
        speed = ActuatorLimits().speed
        notes.append(f"MuJoCo models carry no speed limit: the design uses {speed:g} m/s "
                     "(actuator_speed_m_s)")
    cones = JointLimits(base_cone=_design_cone([me.base_cone for me in measured], "base",
                                               notes),
                        platform_cone=_design_cone([me.platform_cone for me in measured],
                                                   "platform", notes))
    diameter = _leg_diameter(m, topo, legs, notes)
    from ..rotations import euler_from_matrix

    design = PlatformDesign(
        base_joints=(base_w - p_B) @ R_B, platform_joints=(plat_w - x_P) @ R_P, stroke=stroke,
        lower_leg=lower, upper_leg=upper, platform=platform, base=base, friction=friction,
        spring=springs, actuator=ActuatorLimits(force=force, speed=speed), joint_limits=cones,
        leg_diameter=diameter,
        home_pose=np.concatenate([R_B.T @ (x_P - p_B), euler_from_matrix(R_B.T @ R_P)]),
        gravity=R_B.T @ np.array(m.opt.gravity),
        name=src.name if src.name is not None else f"{Path(src.path).stem} (imported)")
    leg_maps = tuple(LegMap(
        slide_joint=me.slide, slide_qadr=int(m.jnt_qposadr[me.slide]),
        slide_dadr=int(m.jnt_dofadr[me.slide]), sign=me.sign,
        q_home=float(home[int(m.jnt_qposadr[me.slide])]), home_length=float(lengths[i]),
        actuator=dr.actuator, force_per_actuator_force=dr.per_actuator_force,
        force_per_ctrl=dr.per_ctrl, base_point=base_w[i],
        platform_point=R_P.T @ (plat_w[i] - x_P))
        for i, (me, dr) in enumerate(zip(measured, drives, strict=True)))
    kin = ExternalKinematics(m, legs=leg_maps, platform_body=pbody, p_base=p_B, R_base=R_B,
                             home_qpos=home)
    _model_notes(m, topo, measured, notes)
    report = _report(src, sha, m, topo, kin, design, legs, measured, drives, frames_w, lowers,
                     uppers, cardans, lower_spread, upper_spread, home_gap, bbody, notes)
    return ImportedModel(source=src, design=design, kinematics=kin, report=report)


def _base_body(m: Any, topo: _Topology, legs: list[_Leg]) -> int:
    """The body that carries the legs' first joints (the world if they differ)."""
    carriers = set()
    for leg in legs:
        edge, frm, _ = leg.steps[0]
        if edge.kind == "connect":
            b1, b2 = edge.bodies
            carriers.add(b1 if int(topo.group_of[b1]) == frm else b2)
        else:
            carriers.add(edge.parent_body if frm == edge.a else edge.child_body)
    return carriers.pop() if len(carriers) == 1 else 0


def _platform_body(m: Any, topo: _Topology, named: str | None) -> int:
    """The platform body: the named one, else the group's free body, else its heaviest."""
    if named is not None:
        return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, named))
    members = topo.members[topo.platform]
    free = [b for b in members if int(m.body_jntnum[b]) == 1
            and int(m.jnt_type[int(m.body_jntadr[b])]) == _FREE]
    if free:
        return free[0]
    return max(members, key=lambda b: (float(m.body_mass[b]), -b))


def _mean_body(bodies: list[RigidBody]) -> tuple[RigidBody, dict[str, float]]:
    masses = np.array([b.mass for b in bodies])
    coms = np.array([b.com for b in bodies])
    inertias = np.array([b.inertia for b in bodies])
    mean = RigidBody(mass=float(masses.mean()), com=coms.mean(axis=0),
                     inertia=inertias.mean(axis=0))
    scale = max(float(np.max(np.abs(mean.inertia))), 1e-300)
    return mean, {
        "mass": float(np.max(np.abs(masses - mean.mass)) / mean.mass),
        "com_m": float(np.max(np.linalg.norm(coms - mean.com, axis=1))),
        "inertia": float(np.max(np.abs(inertias - mean.inertia)) / scale),
    }


def _spread_note(values: list[float], what: str, unit: str, notes: list[str]) -> float:
    arr = np.array(values)
    mean = float(arr.mean())
    if np.ptp(arr) > 1e-12 * max(abs(mean), 1.0):
        notes.append(f"{what} differs between legs ({arr.min():.4g}–{arr.max():.4g} {unit}); "
                     f"the design uses the mean {mean:.4g} {unit}")
    return mean


def _friction(m: Any, measured: list[_Measured], notes: list[str]) -> Friction:
    cp = _spread_note([float(m.dof_damping[int(m.jnt_dofadr[me.slide])]) for me in measured],
                      "slide damping Cp", "N s/m", notes)
    base = [float(m.dof_damping[k]) for me in measured for k in me.base_dofs]
    cu = _spread_note(base or [0.0], "base joint damping Cu", "N m s/rad", notes)
    plat = [float(m.dof_damping[k]) for me in measured for k in me.platform_dofs]
    plat += [0.0] * (3 * sum(me.connect_at_platform for me in measured))
    cs = _spread_note(plat or [0.0], "platform joint damping Cs", "N m s/rad", notes)
    if any(me.connect_at_platform for me in measured):
        notes.append("a connect equality closes the platform joint: it has no friction in the "
                     "model, so its three rotations count as undamped in Cs")
    return Friction(prismatic=max(cp, 0.0), base_joint=max(cu, 0.0),
                    platform_joint=max(cs, 0.0))


def _springs(m: Any, measured: list[_Measured], lengths: Array) -> SlideSprings:
    """The slides' springs as leg-length springs: MuJoCo's compiled
    ``jnt_stiffness`` and ``qpos_spring`` (what ``stiffness``/``springref`` and
    ``springdamper`` set), the reference mapped to a joint-to-joint length."""
    k = np.array([float(m.jnt_stiffness[me.slide]) for me in measured])
    rest = np.array([
        float(lengths[i]) + me.sign * (float(m.qpos_spring[int(m.jnt_qposadr[me.slide])])
                                       - me.q_home) if k[i] > 0.0 else 0.0
        for i, me in enumerate(measured)])
    if np.any(k > 0.0) and np.any(rest[k > 0.0] < 0.0):
        leg = int(np.flatnonzero((k > 0.0) & (rest < 0.0))[0])
        raise InputError(f"leg {leg}'s slide spring rests at a leg length of {rest[leg]:.4g} m "
                         "(< 0): its springref is past the slide's end; check the model's "
                         "springref")
    return SlideSprings(stiffness=k, rest_length=np.maximum(rest, 0.0))


def _design_stroke(src: ExternalModel, m: Any, measured: list[_Measured], lengths: Array,
                   notes: list[str]) -> tuple[float, float]:
    if src.stroke_m is not None:
        notes.append(f"stroke given: {src.stroke_m[0]:g}–{src.stroke_m[1]:g} m")
        return src.stroke_m
    los, his = [], []
    for i, me in enumerate(measured):
        s = _stroke(m, me.slide, me.sign, me.q_home, float(lengths[i]))
        if s is None:
            raise InputError(f"leg {i}'s slide {_joint_name(m, me.slide)} has no range, so the "
                             "model gives no stroke; give one (stroke_m, --stroke-mm)")
        los.append(s[0])
        his.append(s[1])
    lo, hi = max(los), min(his)
    if np.ptp(los) > 1e-9 or np.ptp(his) > 1e-9:
        notes.append(f"the slides' ranges differ between legs; the design's stroke is the "
                     f"range all of them allow, {lo:.4f}–{hi:.4f} m")
    return lo, hi


def _force_limit(src: ExternalModel, drives: list[_Drive], notes: list[str]) -> float:
    limits = [dr.limit for dr in drives]
    known = [x for x in limits if x is not None]
    if src.actuator_force_n is not None:
        if known and src.actuator_force_n > min(known) * (1 + 1e-9):
            notes.append(f"the given force limit {src.actuator_force_n:g} N exceeds the model's "
                         f"own {min(known):g} N: the model clips beyond it")
        return float(src.actuator_force_n)
    if len(known) < len(limits):
        raise InputError(
            "the model does not limit every leg's force (an actuator without ctrlrange/"
            "forcerange, or no actuator); give the leg force limit (actuator_force_n, "
            "--force-limit-n)")
    if np.ptp(known) > 1e-9 * max(known):
        notes.append(f"the legs' force limits differ ({min(known):g}–{max(known):g} N); the "
                     f"design uses the smallest, {min(known):g} N")
    return float(min(known))


def _design_cone(cones: list[float | None], end: str, notes: list[str]) -> float:
    known = [c for c in cones if c is not None and c > 0.0]
    if len(known) < len(cones):
        notes.append(f"the model does not limit every {end} joint: the design's {end} cone "
                     "limit is the smallest range it gives, or 90 deg where none is given")
    value = min(known) if known else math.pi / 2
    return min(value, math.pi / 2)


def _leg_diameter(m: Any, topo: _Topology, legs: list[_Leg], notes: list[str]) -> float:
    kinds = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER))
    bodies = {b for leg in legs for g in leg.lower_groups + leg.upper_groups
              for b in topo.members[g]}
    sizes = [2.0 * float(m.geom_size[g, 0]) for g in range(m.ngeom)
             if int(m.geom_bodyid[g]) in bodies and int(m.geom_type[g]) in kinds]
    if not sizes:
        notes.append("no capsule or cylinder geom on the legs: leg diameter 0 (no leg-to-leg "
                     "clearance check)")
        return 0.0
    return max(sizes)


def _model_notes(m: Any, topo: _Topology, measured: list[_Measured], notes: list[str]) -> None:
    """What the analytic model does not hold, said once each."""
    leg_dofs = [k for me in measured for k in
                [int(m.jnt_dofadr[me.slide])] + me.base_dofs + me.platform_dofs]
    slides = [int(m.jnt_dofadr[me.slide]) for me in measured]
    arm = [float(m.dof_armature[k]) for k in slides]
    if max(arm) > 0.0:
        notes.append(f"slide armature {max(arm):.4g} kg (reflected actuator inertia) is not in "
                     "the analytic model")
    if any(float(m.dof_armature[k]) > 0.0 for k in leg_dofs if k not in slides):
        notes.append("rotational joint armature is not in the analytic model")
    if any(float(m.dof_frictionloss[k]) > 0.0 for k in leg_dofs):
        notes.append("dry friction (frictionloss) is not in the analytic model")
    if any(float(m.jnt_stiffness[int(m.dof_jntid[k])]) > 0.0 for k in leg_dofs
           if k not in slides):
        notes.append("springs on rotational joints (stiffness) are not in the analytic model "
                     "(the slides' springs are: design.spring)")
    spins = [_joint_name(m, j) for me in measured for j in me.spins]
    if spins:
        notes.append(f"hinges about a leg's own axis ({', '.join(spins)}) are not in the "
                     "analytic model (its legs spin only as the universal joint makes them)")
    if float(np.max(np.abs(m.body_gravcomp))) > 0.0:
        notes.append("gravity compensation (gravcomp) on some bodies is not in the analytic model")
    if m.opt.density > 0.0 or m.opt.viscosity > 0.0:
        notes.append("fluid forces (density/viscosity) are not in the analytic model")
    g = float(np.linalg.norm(m.opt.gravity))
    if not 1.0 < g < 30.0:
        notes.append(f"gravity is {g:g}: the importer assumes SI units (m, kg, s); a model in mm "
                     "must be converted first")
    if topo.ignored_equalities:
        notes.append(f"equalities that close no loop were left as they are: "
                     f"{', '.join(topo.ignored_equalities)}")
    if any(me.first_hinge_axis is None for me in measured):
        notes.append("some base joints have no hinge (ball or connect): their spin is free")


def _report(src: ExternalModel, sha: str, m: Any, topo: _Topology, kin: ExternalKinematics,
            design: PlatformDesign, legs: list[_Leg], measured: list[_Measured],
            drives: list[_Drive], frames: Array, lowers: list[RigidBody],
            uppers: list[RigidBody], cardans: list[float], lower_spread: dict[str, float],
            upper_spread: dict[str, float], home_gap: float, base_body: int,
            notes: list[str]) -> ImportReport:
    from ..dynamics import inverse_dynamics

    leg_reports = []
    for i, (leg, me, dr) in enumerate(zip(legs, measured, drives, strict=True)):
        first = None if me.first_hinge_axis is None else _angle(me.first_hinge_axis,
                                                                frames[i][:, 0])
        leg_reports.append(LegReport(
            bodies=tuple(_body_name(m, b) for g in leg.lower_groups + leg.upper_groups
                         for b in topo.members[g]),
            slide=_joint_name(m, me.slide),
            actuator=_name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, dr.actuator, "actuator"),
            base_end=me.base_kind, platform_end=me.platform_kind,
            base_nonconcurrency_m=me.base_offset, platform_nonconcurrency_m=me.platform_offset,
            slide_misalignment_rad=me.misalignment, sign=me.sign,
            newton_per_ctrl=dr.per_ctrl,
            force_limit_n=dr.limit,
            stroke_m=_stroke(m, me.slide, me.sign, kin.legs[i].q_home, kin.legs[i].home_length),
            first_hinge_vs_leg_frame_rad=first, lower_mass_kg=lowers[i].mass,
            upper_mass_kg=uppers[i].mass, cardan_mass_kg=cardans[i],
            slide_stiffness_n_per_m=float(m.jnt_stiffness[me.slide]),
            slide_spring_rest_length_m=(
                None if float(m.jnt_stiffness[me.slide]) == 0.0 else
                kin.legs[i].home_length + me.sign * (
                    float(m.qpos_spring[int(m.jnt_qposadr[me.slide])]) - kin.legs[i].q_home)),
            spin_joints=tuple(_joint_name(m, j) for j in me.spins)))
    leg_actuators = {dr.actuator for dr in drives}
    others = tuple(_name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, k, "actuator") for k in range(m.nu)
                   if k not in leg_actuators)
    home = design.home_pose
    f_model, residual = kin.rigid_leg_forces(home)
    f_design = inverse_dynamics(design, home, np.zeros(6), np.zeros(6))
    if residual > 1e-6:
        notes.append(f"the model cannot hold still at home with leg forces alone (relative "
                     f"residual {residual:.2g} of the static solve)")
    worst, samples = _encoder_deviation(kin, design, notes)
    stretch, sag = _loaded_stretch(m, kin, f_model, notes)
    contacts = _contacts(m, kin)
    unmodelled = {_body_name(m, b): float(m.body_mass[b]) for b in topo.pruned}
    if unmodelled:
        notes.append("bodies on chains that do not close a leg (a tool, loose parts) are set "
                     "aside: the analytic model does not carry them")
    spread = {"mass": max(lower_spread["mass"], upper_spread["mass"]),
              "com_m": max(lower_spread["com_m"], upper_spread["com_m"]),
              "inertia": max(lower_spread["inertia"], upper_spread["inertia"])}
    integrators = {int(v): k.removeprefix("mjINT_").lower()
                   for k, v in mujoco.mjtIntegrator.__members__.items()}
    info = {"nbody": int(m.nbody), "nq": int(m.nq), "nv": int(m.nv), "neq": int(m.neq),
            "nu": int(m.nu), "timestep_s": float(m.opt.timestep),
            "integrator": integrators.get(int(m.opt.integrator), str(int(m.opt.integrator))),
            "closure_solref": [list(map(float, m.eq_solref[k])) for k in range(m.neq)]}
    return ImportReport(
        path=src.path, sha256=sha, model=info, base_body=_body_name(m, base_body),
        platform_body=_body_name(m, kin.platform_body), other_actuators=others,
        platform_bodies=tuple(_body_name(m, b) for b in
                              sorted(topo.members[topo.platform],
                                     key=lambda b: b != kin.platform_body)),
        ground_bodies=tuple(_body_name(m, b) for b in topo.members[topo.ground]),
        unmodelled_bodies=unmodelled, legs=tuple(leg_reports), mass_spread=spread,
        home_closure_gap_m=home_gap, static_forces_model_n=tuple(map(float, f_model)),
        static_forces_design_n=tuple(map(float, f_design)), static_solve_residual=residual,
        encoder_vs_design_lengths_m=worst, posed_samples=samples,
        loaded_closure_stretch_m=stretch, loaded_platform_sag_m=sag,
        contacts_at_home=contacts, notes=tuple(notes))


#: Poses around home where the encoder lengths are compared with the design's IK:
#: ±10 mm along each axis and ±5° about each.
_PROBES = tuple(np.eye(6)[k] * s * (0.01 if k < 3 else math.radians(5.0))
                for k in range(6) for s in (-1.0, 1.0))


def _encoder_deviation(kin: ExternalKinematics, design: PlatformDesign, notes: list[str]
                       ) -> tuple[float | None, int]:
    """Largest |encoder length − design IK length| [m] over poses around home."""
    from ..kinematics import inverse_kinematics

    worst = 0.0
    done = 0
    lo, hi = design.stroke
    for delta in _PROBES:
        pose = design.home_pose + delta
        ik = inverse_kinematics(design, pose)
        if np.any(ik < lo) or np.any(ik > hi):
            continue
        try:
            q = kin.solve_qpos(pose)
        except StewartError:
            continue
        worst = max(worst, float(np.max(np.abs(kin.encoder_lengths(q) - ik))))
        done += 1
    if done < len(_PROBES):
        notes.append(f"{len(_PROBES) - done} of the {len(_PROBES)} probe poses around home "
                     "could not be reached or posed")
    return (worst if done else None), done


def _loaded_stretch(m: Any, kin: ExternalKinematics, forces: Array, notes: list[str]
                    ) -> tuple[float | None, float | None]:
    """Hold the static forces for 0.2 s from home: the closures' largest
    stretch [m] and how far the platform sags [m] (the model's own constraint
    softness, as it is)."""
    d = mujoco.MjData(m)
    d.qpos[:] = kin.home_qpos
    mujoco.mj_forward(m, d)
    x0, _ = kin.platform_frame(d)
    for leg, f in zip(kin.legs, forces, strict=True):
        d.ctrl[leg.actuator] = f / leg.force_per_ctrl
    for _ in range(max(1, round(0.2 / float(m.opt.timestep)))):
        mujoco.mj_step(m, d)
        if np.any(d.warning.number):
            notes.append("holding the static forces at home made the model diverge")
            return None, None
    mujoco.mj_fwdPosition(m, d)
    x1, _ = kin.platform_frame(d)
    return kin.closure_gaps(d)[0], float(np.linalg.norm(x1 - x0))


def _contacts(m: Any, kin: ExternalKinematics) -> tuple[str, ...]:
    d = mujoco.MjData(m)
    d.qpos[:] = kin.home_qpos
    mujoco.mj_forward(m, d)
    out = []
    for c in range(int(d.ncon)):
        con = d.contact[c]
        b1, b2 = int(m.geom_bodyid[con.geom[0]]), int(m.geom_bodyid[con.geom[1]])
        out.append(f"{_body_name(m, b1)}–{_body_name(m, b2)}")
    return tuple(out)
