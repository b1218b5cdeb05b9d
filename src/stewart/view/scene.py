"""The platform in 3D on a viser scene (docs/operator-view.md).

:class:`DesignGeometry` draws what a :class:`~stewart.design.PlatformDesign`
says: the base plate and its joints, the platform (a frame at the pose) with
its joints, each leg as two tubes (the lower part from the base joint, the
upper part from the platform joint, sliding in each other), and the desired
pose as a translucent ghost of the platform.  Each leg is coloured by
``|applied force| / force limit`` (green → amber → red at the limit).

The seam for other models: anything with the :class:`SceneGeometry`
methods can replace it — e.g. a run on an external MJCF plant would draw the
model's own geoms and meshes (placed from the model's body poses) instead of
the design's idealised parts.  :func:`geometry_for` is where that choice
is made.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .._types import Array
from ..rotations import matrix_from_euler
from .mcap_export import quaternions

if TYPE_CHECKING:
    from ..design import PlatformDesign

__all__ = ["SceneGeometry", "DesignGeometry", "geometry_for", "force_colour", "wxyz"]

_BASE_GREY = (150, 150, 155)
_JOINT = (60, 60, 70)
_PLATFORM = (70, 110, 200)
_GHOST = (120, 220, 255)
_GHOST_OPACITY = 0.3
#: facets of the discs (few: software WebGL draws every triangle on the CPU)
_SEGMENTS = 24
#: levels of the force colour map (a leg's colour is resent only when it changes level)
_COLOUR_LEVELS = 20


def force_colour(fraction: float) -> tuple[int, int, int]:
    """RGB of a leg at ``fraction`` = |force| / limit: green 0, amber 0.5, red ≥ 1
    (NaN: magenta, a value that must not be mistaken for a small force)."""
    if not math.isfinite(fraction):
        return (255, 0, 255)
    f = min(max(fraction, 0.0), 1.0)
    f = round(f * _COLOUR_LEVELS) / _COLOUR_LEVELS
    if f <= 0.5:
        a = f / 0.5
        return (int(40 + a * (240 - 40)), int(180 + a * (170 - 180)), 60)
    a = (f - 0.5) / 0.5
    return (int(240 + a * (220 - 240)), int(170 * (1 - a) + 30 * a), int(60 * (1 - a) + 30 * a))


def wxyz(euler: Array) -> Array:
    """viser's ``(w, x, y, z)`` of ZYX Euler angles [rad] (..., 3)."""
    q = quaternions(euler)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def _unit_tube(segments: int = 10) -> tuple[Array, Array]:
    """A closed cylinder of radius 1 along z from −0.5 to 0.5: (vertices, faces)."""
    a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    bottom = np.column_stack([ring, np.full(segments, -0.5)])
    top = np.column_stack([ring, np.full(segments, 0.5)])
    verts = np.vstack([bottom, top, [[0.0, 0.0, -0.5], [0.0, 0.0, 0.5]]])
    faces = []
    cb, ct = 2 * segments, 2 * segments + 1
    for i in range(segments):
        j = (i + 1) % segments
        faces += [(i, j, segments + j), (i, segments + j, segments + i),
                  (cb, j, i), (ct, segments + i, segments + j)]
    return verts.astype(np.float32), np.array(faces, dtype=np.uint32)


def _z_to(directions: Array) -> Array:
    """``(w, x, y, z)`` of the shortest-arc rotations from e_z to each unit
    direction (n, 3) — the leg frames of docs/conventions.md."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    w = 1.0 + d[:, 2]
    q = np.column_stack([w, -d[:, 1], d[:, 0], np.zeros(len(d))])
    flip = w < 1e-9  # pointing straight down: any half turn about a horizontal axis
    q[flip] = (0.0, 1.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


class SceneGeometry(Protocol):
    """What the view draws and moves (the seam for other models' geometry)."""

    def draw(self, scene: Any) -> None:
        """Add the nodes to a viser scene (``server.scene``)."""

    def show(self, pose: Array, pose_desired: Array, forces: Array) -> None:
        """Place everything at ``pose`` [m, rad] (6,), the ghost at ``pose_desired``,
        colour the legs by ``forces`` [N] (6,)."""

    def set_robot_visible(self, visible: bool) -> None:
        """Show or hide the moving parts (platform, ghost, legs)."""


class DesignGeometry:
    """The platform as the design describes it (see the module doc)."""

    def __init__(self, design: PlatformDesign) -> None:
        self.design = design
        self.base_joints = np.asarray(design.base_joints, dtype=np.float64)
        self.platform_joints = np.asarray(design.platform_joints, dtype=np.float64)
        self.limit = float(design.actuator.force)
        lo = 2.0 * float(design.lower_leg.com[2])
        up = -2.0 * float(design.upper_leg.com[2])
        smin = float(design.stroke[0])
        # the parts' lengths: twice their COM offsets (COMs at mid-part,
        # docs/conventions.md), else half the shortest leg each
        self.lower_len = lo if lo > 0 else smin / 2
        self.upper_len = up if up > 0 else smin / 2
        self.leg_radius = max(float(design.leg_diameter) / 2, 0.004)
        self._nodes: dict[str, Any] = {}
        self._colours: list[tuple[int, int, int]] = []
        self._legs: Any = None

    def draw(self, scene: Any) -> None:
        b = self.base_joints
        p = self.platform_joints
        base_r = float(np.max(np.hypot(b[:, 0], b[:, 1]))) + 0.025
        plat_r = float(np.max(np.hypot(p[:, 0], p[:, 1]))) + 0.015
        z_base = float(np.min(b[:, 2]))
        scene.add_cylinder("/base", radius=base_r, height=0.01, color=_BASE_GREY,
                           radial_segments=_SEGMENTS, position=(0.0, 0.0, z_base - 0.006))
        for i, bi in enumerate(b):
            scene.add_icosphere(f"/base_joint{i}", radius=0.011, color=_JOINT,
                                subdivisions=1, position=tuple(bi))
        home = np.asarray(self.design.home_pose, dtype=np.float64)
        q0 = tuple(wxyz(home[3:]))
        nodes = self._nodes
        nodes["platform"] = scene.add_frame("/platform", show_axes=True, axes_length=0.06,
                                            axes_radius=0.002, wxyz=q0,
                                            position=tuple(home[:3]))
        scene.add_cylinder("/platform/plate", radius=plat_r, height=0.012, color=_PLATFORM,
                           radial_segments=_SEGMENTS,
                           position=(0.0, 0.0, float(np.mean(p[:, 2])) + 0.008))
        for i, pi in enumerate(p):
            scene.add_icosphere(f"/platform/joint{i}", radius=0.01, color=_JOINT,
                                subdivisions=1, position=tuple(pi))
        nodes["ghost"] = scene.add_frame("/ghost", show_axes=False, wxyz=q0,
                                         position=tuple(home[:3]))
        scene.add_cylinder("/ghost/plate", radius=plat_r, height=0.012, color=_GHOST,
                           opacity=_GHOST_OPACITY, cast_shadow=False,
                           radial_segments=_SEGMENTS,
                           position=(0.0, 0.0, float(np.mean(p[:, 2])) + 0.008))
        # the twelve tubes are one batched mesh: one message per property and
        # frame instead of four per tube (the page's cost is per message)
        verts, faces = _unit_tube()
        n = 12
        self._legs = scene.add_batched_meshes_simple(
            "/legs", verts, faces, batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
            batched_positions=np.zeros((n, 3)), batched_scales=np.ones((n, 3)),
            batched_colors=np.tile(force_colour(0.0), (n, 1)).astype(np.uint8),
            cast_shadow=False, receive_shadow=False, lod="off")
        self.show(home, home, np.zeros(6))

    def show(self, pose: Array, pose_desired: Array, forces: Array) -> None:
        pose = np.asarray(pose, dtype=np.float64)
        R = matrix_from_euler(pose[3:])
        tops = pose[:3] + self.platform_joints @ R.T
        legs = tops - self.base_joints
        lengths = np.linalg.norm(legs, axis=1)
        n = legs / np.where(lengths > 1e-12, lengths, 1.0)[:, None]
        q = _z_to(n)
        nodes = self._nodes
        nodes["platform"].position = tuple(pose[:3])
        nodes["platform"].wxyz = tuple(wxyz(pose[3:]))
        pd = np.asarray(pose_desired, dtype=np.float64)
        nodes["ghost"].position = tuple(pd[:3])
        nodes["ghost"].wxyz = tuple(wxyz(pd[3:]))
        lo = np.minimum(self.lower_len, lengths)
        up = np.minimum(self.upper_len, lengths)
        r = self.leg_radius
        positions = np.vstack([self.base_joints + n * (lo / 2)[:, None],
                               tops - n * (up / 2)[:, None]])
        scales = np.vstack([np.column_stack([np.full(6, r), np.full(6, r), lo]),
                            np.column_stack([np.full(6, 0.65 * r), np.full(6, 0.65 * r), up])])
        legs = self._legs
        legs.batched_positions = positions
        legs.batched_wxyzs = np.vstack([q, q])
        legs.batched_scales = scales
        frac = np.abs(np.asarray(forces, dtype=np.float64)) / self.limit
        colours = [force_colour(float(f)) for f in frac]
        if colours != self._colours:
            self._colours = list(colours)
            legs.batched_colors = np.array(colours + colours, dtype=np.uint8)

    def set_robot_visible(self, visible: bool) -> None:
        self._nodes["platform"].visible = visible
        self._nodes["ghost"].visible = visible
        self._legs.visible = visible


def geometry_for(design: PlatformDesign, metadata: dict[str, Any] | None = None
                 ) -> SceneGeometry:
    """The geometry to draw for a run: the design's (an external-MJCF plant's
    own geoms would be chosen here from ``metadata["plant_kind"]``)."""
    del metadata  # one kind of geometry so far
    return DesignGeometry(design)
