"""Pose validity and the workspace of states and forces.

One check serves everything that asks "may the platform be here?": the
workspace maps below, the CLI, and the safety supervisor (docs/safety.md).

* :class:`WorkspaceLimits` — the limits a pose is checked against.  They are
  *layered*: a design's limits (stroke, joint cones, leg diameter) are the
  outer bound and a user's limits may only be tighter (design ⊇ user).
* :func:`check_pose` — checks a pose or a batch ``(..., 6)`` against every
  limit and returns a :class:`PoseCheck` with per-constraint margins
  (positive = inside, natural units), the first violated constraint and its
  leg, and a human message (:meth:`PoseCheck.reason`).  Non-finite poses are
  simply invalid (reason ``non_finite``); the batch path never raises on them.
* :func:`require_valid`, :func:`bisect_to_valid` — refuse or clamp a reference.
* Maps: :func:`position_workspace` (constant orientation: volume, boundary,
  slices), :func:`orientation_workspace` (roll/pitch/yaw ranges, roll–pitch
  map), :func:`force_workspace` (static leg forces over the position workspace)
  and :func:`force_envelope` (per-leg force range along a trajectory; statics
  by default, any ``forces_fn`` — e.g. the full inverse dynamics — on request).
* :func:`static_leg_forces` — the statics ``(J⁻¹)ᵀ F = W`` (paper eq. 7 with
  the transpose its eq. 6 drops, docs/conventions.md), optionally with the legs' weight.

The constraints, in the order in which the *first* violated one is reported:

==============  =======================================================  ======
name            margin (positive = inside)                               unit
==============  =======================================================  ======
non_finite      (no margin: a pose with a NaN/inf component is invalid)
stroke_min      ``min_i l_i − l_min``                                    m
stroke_max      ``l_max − max_i l_i``                                    m
base_cone       ``cone_b − max_i ∠(n_i, n_i,home)``                      rad
platform_cone   ``cone_p − max_i ∠(Rᵀ n_i, (Rᵀn_i)_home)``               rad
clearance       ``min_{i<j} dist(segment_i, segment_j) − d_min``         m
singularity     ``q − q_min`` (``q`` below)                              1
position_box    distance to the nearest face of the box (if set)         m
tilt            ``tilt_max − ∠(z_P, z_B)`` (if set)                      rad
==============  =======================================================  ======

Singularity measure ``q``: the inverse Jacobian ``J⁻¹`` (rows
``[n_iᵀ, (R p_i × n_i)ᵀ]``, eq. 7) with its three rotational columns divided
by the characteristic length ``L`` = mean distance of the platform joints from
the platform origin (0.10 m on the default design) is dimensionless; ``q`` is
its normalised Frobenius-norm inverse condition number
``q = 6 / (‖A‖_F ‖A⁻¹‖_F)`` in (0, 1], 0 exactly at a singularity.  It is
within a factor of 6 of the 2-norm inverse condition number
(``σ_min/σ_max ≤ q ≤ 6 σ_min/σ_max``) and needs no SVD, so a million poses
cost about a second.  Default threshold: :data:`DEFAULT_SINGULARITY_THRESHOLD`.
"""

from __future__ import annotations

import math
import sys
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._jit import kernel
from ._types import Array
from .checks import as_batch, check_finite
from .design import PlatformDesign
from .errors import InputError, UnreachablePoseError
from .kernels import jacobian_rows_into, legs_into, pivot_row, solve6
from .kinematics import as_pose_array
from .rotations import matrix_from_euler

__all__ = [
    "PoseValidator",
    "WorkspaceLimits",
    "PoseCheck",
    "check_pose",
    "require_valid",
    "bisect_to_valid",
    "characteristic_length",
    "LimitUsage",
    "limit_usage",
    "Payload",
    "static_leg_forces",
    "PositionWorkspace",
    "PlaneSlice",
    "position_workspace",
    "OrientationWorkspace",
    "AxisRange",
    "orientation_workspace",
    "ForceWorkspace",
    "force_workspace",
    "ForceEnvelope",
    "force_envelope",
    "ForcesFn",
    "CONSTRAINTS",
    "REASONS",
    "DEFAULT_SINGULARITY_THRESHOLD",
    "SINGULARITY_FLOOR",
    "NO_PAYLOAD",
    "DEFAULT_PAYLOAD",
]

#: Constraint names in reporting order; margin column ``k`` of the kernel is
#: ``CONSTRAINTS[k]`` and its reason code is ``k + 2``.
CONSTRAINTS = ("stroke_min", "stroke_max", "base_cone", "platform_cone", "clearance",
               "singularity", "position_box", "tilt")

#: ``REASONS[code]`` names a :attr:`PoseCheck.code`: 0 valid, 1 non-finite, then CONSTRAINTS.
REASONS = ("ok", "non_finite") + CONSTRAINTS

#: Default minimum of the singularity measure ``q`` (module docstring).  The
#: default design has q = 0.44 at home, ≥ 0.39 along the paper's trajectory and
#: ≥ 0.33 over its whole level position workspace; q falls to 0 at its torsion
#: singularity (yaw = ±90°), where holding the platform needs unbounded forces.
#: At q = 0.1 (yaw ≈ 83.5°) the static forces are already ≈ 14× those at home
#: (200 N instead of 14 N), so poses beyond it are refused (docs/workspace.md).
DEFAULT_SINGULARITY_THRESHOLD = 0.1

#: Lowest singularity threshold :class:`WorkspaceLimits` accepts: the design-level
#: bound of the layered limits (below it, forces for a given wrench exceed ≈ 100×
#: those at home on the default design).
SINGULARITY_FLOOR = 0.01

_UNITS = {"stroke_min": "m", "stroke_max": "m", "base_cone": "rad", "platform_cone": "rad",
          "clearance": "m", "singularity": "1", "position_box": "m", "tilt": "rad"}

_N_MARGINS = len(CONSTRAINTS)
_M_BOX = CONSTRAINTS.index("position_box")
_M_TILT = CONSTRAINTS.index("tilt")
_AXES = ("x", "y", "z")


# ====================================================================== limits

@dataclass(frozen=True, kw_only=True)
class WorkspaceLimits:
    """Limits a pose is checked against (SI units).

    Build them with :meth:`from_design` (the design's own limits, optionally
    tightened).  Every limit must lie within the design's (design ⊇ user):
    :meth:`check_within` enforces that, and :func:`check_pose` calls it.

    Attributes
    ----------
    stroke:
        ``(l_min, l_max)`` allowed leg length [m], a sub-range of the design's stroke.
    base_cone:
        Maximum angle between a leg and its home direction at the base joint
        [rad], ≤ the design's ``joint_limits.base_cone``.
    platform_cone:
        Maximum angle at the platform joint, measured in the platform frame
        [rad], ≤ the design's ``joint_limits.platform_cone``.
    min_clearance:
        Minimum distance between two leg centrelines (the segments from base
        joint to platform joint) [m], ≥ the design's ``leg_diameter`` (at which
        two legs of that diameter touch).
    singularity_threshold:
        Minimum of the singularity measure ``q`` (module docstring), in
        [SINGULARITY_FLOOR, 1); default :data:`DEFAULT_SINGULARITY_THRESHOLD`.
    position_box:
        Optional ``((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi))`` for the
        platform origin in the base frame [m].
    max_tilt:
        Optional maximum angle between the platform's and the base's z axes
        [rad], in (0, π].
    """

    stroke: tuple[float, float]
    base_cone: float
    platform_cone: float
    min_clearance: float
    singularity_threshold: float = DEFAULT_SINGULARITY_THRESHOLD
    position_box: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] \
        | None = None
    max_tilt: float | None = None
    _params: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            lo, hi = (float(v) for v in self.stroke)
        except (TypeError, ValueError) as exc:
            raise InputError(
                f"WorkspaceLimits.stroke must be (l_min, l_max) in m, got {self.stroke!r}"
            ) from exc
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
            raise InputError(
                f"WorkspaceLimits.stroke must satisfy 0 < l_min < l_max (finite, m), "
                f"got ({lo}, {hi})"
            )
        object.__setattr__(self, "stroke", (lo, hi))
        for name in ("base_cone", "platform_cone"):
            v = check_finite(getattr(self, name), f"WorkspaceLimits.{name}", "rad")
            if not 0.0 < v <= math.pi / 2:
                raise InputError(f"WorkspaceLimits.{name} must be in (0, pi/2] rad, got {v} rad")
            object.__setattr__(self, name, v)
        c = check_finite(self.min_clearance, "WorkspaceLimits.min_clearance", "m")
        if c < 0.0:
            raise InputError(f"WorkspaceLimits.min_clearance must be >= 0 m, got {c} m")
        object.__setattr__(self, "min_clearance", c)
        q = check_finite(self.singularity_threshold, "WorkspaceLimits.singularity_threshold",
                         "1")
        if not SINGULARITY_FLOOR <= q < 1.0:
            raise InputError(
                f"WorkspaceLimits.singularity_threshold must be in [{SINGULARITY_FLOOR}, 1), "
                f"got {q}; below {SINGULARITY_FLOOR} the platform is effectively singular"
            )
        object.__setattr__(self, "singularity_threshold", q)
        box_params = [-np.inf, np.inf] * 3
        if self.position_box is not None:
            try:
                box = tuple((float(a), float(b)) for a, b in self.position_box)
            except (TypeError, ValueError) as exc:
                raise InputError(
                    "WorkspaceLimits.position_box must be ((x_lo, x_hi), (y_lo, y_hi), "
                    f"(z_lo, z_hi)) in m, got {self.position_box!r}"
                ) from exc
            if len(box) != 3:
                raise InputError(f"WorkspaceLimits.position_box needs 3 axes, got {len(box)}")
            for axis, (a, b) in zip(_AXES, box, strict=True):
                if not (math.isfinite(a) and math.isfinite(b) and a < b):
                    raise InputError(
                        f"WorkspaceLimits.position_box {axis} range must be finite with "
                        f"lo < hi [m], got ({a}, {b})"
                    )
            object.__setattr__(self, "position_box", box)
            box_params = [v for pair in box for v in pair]
        tilt = np.inf
        if self.max_tilt is not None:
            tilt = check_finite(self.max_tilt, "WorkspaceLimits.max_tilt", "rad")
            if not 0.0 < tilt <= math.pi:
                raise InputError(f"WorkspaceLimits.max_tilt must be in (0, pi] rad, got {tilt}")
            object.__setattr__(self, "max_tilt", tilt)
        params = np.array([lo, hi, self.base_cone, self.platform_cone, self.min_clearance,
                           q, *box_params, tilt], dtype=np.float64)
        params.setflags(write=False)
        object.__setattr__(self, "_params", params)

    @classmethod
    def from_design(cls, design: PlatformDesign, **overrides: Any) -> WorkspaceLimits:
        """The design's own limits, with ``overrides`` (any field) tightening them.

        Raises :class:`InputError` if an override is looser than the design's limit.
        """
        known = {"stroke", "base_cone", "platform_cone", "min_clearance",
                 "singularity_threshold", "position_box", "max_tilt"}
        unknown = set(overrides) - known
        if unknown:
            raise InputError(f"unknown WorkspaceLimits field(s) {sorted(unknown)}; "
                             f"allowed: {sorted(known)}")
        values: dict[str, Any] = {
            "stroke": design.stroke,
            "base_cone": design.joint_limits.base_cone,
            "platform_cone": design.joint_limits.platform_cone,
            "min_clearance": design.leg_diameter,
        }
        values.update(overrides)
        limits = cls(**values)
        limits.check_within(design)
        return limits

    @property
    def active(self) -> tuple[str, ...]:
        """Names of the constraints these limits check (optional ones only if set)."""
        names = list(CONSTRAINTS)
        if self.position_box is None:
            names.remove("position_box")
        if self.max_tilt is None:
            names.remove("tilt")
        return tuple(names)

    def check_within(self, design: PlatformDesign) -> None:
        """Raise :class:`InputError` if any limit is looser than the design's."""
        lo, hi = self.stroke
        dlo, dhi = design.stroke
        # A relative tolerance of 1e-12 lets limits read back from a file (or
        # converted through degrees) equal the design's without spurious errors.
        eps = 1e-12
        if lo < dlo * (1 - eps) or hi > dhi * (1 + eps):
            raise InputError(
                f"WorkspaceLimits.stroke ({lo:.6g}, {hi:.6g}) m is not inside the design's "
                f"stroke ({dlo:.6g}, {dhi:.6g}) m; a user limit may only narrow it"
            )
        for name, dv in (("base_cone", design.joint_limits.base_cone),
                         ("platform_cone", design.joint_limits.platform_cone)):
            v = getattr(self, name)
            if v > dv * (1 + eps):
                raise InputError(
                    f"WorkspaceLimits.{name} {math.degrees(v):.4f} deg exceeds the design's "
                    f"{math.degrees(dv):.4f} deg; a user limit may only be tighter"
                )
        if self.min_clearance < design.leg_diameter * (1 - eps):
            raise InputError(
                f"WorkspaceLimits.min_clearance {self.min_clearance * 1e3:.4g} mm is below the "
                f"design's leg diameter {design.leg_diameter * 1e3:.4g} mm; legs would collide"
            )

    def to_json_dict(self) -> dict[str, Any]:
        """Plain-JSON form (SI units in the keys)."""
        return {
            "stroke_m": list(self.stroke),
            "base_cone_rad": self.base_cone,
            "platform_cone_rad": self.platform_cone,
            "min_clearance_m": self.min_clearance,
            "singularity_threshold": self.singularity_threshold,
            "position_box_m": None if self.position_box is None
            else [list(p) for p in self.position_box],
            "max_tilt_rad": self.max_tilt,
        }


# The default limits of a design are built once per design object (check_pose
# runs per sensor sample; rebuilding and validating them costs ≈ 10 µs).
_DEFAULT_LIMITS: dict[int, tuple[weakref.ref[PlatformDesign], WorkspaceLimits]] = {}


def _limits_for(design: PlatformDesign, limits: WorkspaceLimits | None) -> WorkspaceLimits:
    if limits is not None:
        if not isinstance(limits, WorkspaceLimits):
            raise InputError(f"limits must be a WorkspaceLimits, got {type(limits).__name__}")
        limits.check_within(design)
        return limits
    key = id(design)
    hit = _DEFAULT_LIMITS.get(key)
    if hit is not None and hit[0]() is design:
        return hit[1]
    made = WorkspaceLimits.from_design(design)

    def forget(_ref: weakref.ref[PlatformDesign], k: int = key) -> None:
        _DEFAULT_LIMITS.pop(k, None)

    _DEFAULT_LIMITS[key] = (weakref.ref(design, forget), made)
    return made


def characteristic_length(design: PlatformDesign) -> float:
    """Length ``L`` [m] that scales the rotational columns of J⁻¹ in the
    singularity measure: the mean distance of the platform joints from the
    platform origin (0.10 m on the default design)."""
    return float(np.mean(np.linalg.norm(design.platform_joints, axis=1)))


# ====================================================================== kernels

@kernel
def _angle_between(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> float:
    """Angle [rad] between two vectors; atan2 keeps it accurate near 0."""
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ax * bx + ay * by + az * bz)


@kernel
def _clamp01(v: float) -> float:
    return 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)


@kernel
def _segment_distance(p1: Array, d1: Array, p2: Array, d2: Array) -> float:
    """Distance between segments ``p1 + s d1`` and ``p2 + t d2``, s, t ∈ [0, 1].

    Minimises ‖p1 + s d1 − p2 − t d2‖² over the unit square: the unconstrained
    stationary point clamped to the square, then the other parameter
    re-optimised and clamped (exact for this convex quadratic).  Both segments
    have non-zero length (leg lengths are checked > 0 first).
    """
    rx = p1[0] - p2[0]
    ry = p1[1] - p2[1]
    rz = p1[2] - p2[2]
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    c = d1[0] * rx + d1[1] * ry + d1[2] * rz
    f = d2[0] * rx + d2[1] * ry + d2[2] * rz
    denom = a * e - b * b
    # Parallel segments (denom ≈ 0): any s works for the line pair; start at 0.
    s = _clamp01((b * f - c * e) / denom) if denom > 1e-14 * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = _clamp01(-c / a)
    elif t > 1.0:
        t = 1.0
        s = _clamp01((b - c) / a)
    dx = rx + s * d1[0] - t * d2[0]
    dy = ry + s * d1[1] - t * d2[1]
    dz = rz + s * d1[2] - t * d2[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@kernel
def _inverse_condition(A: Array, work: Array) -> float:
    """``6 / (‖A‖_F ‖A⁻¹‖_F)`` for a 6×6 A (Gauss–Jordan, partial pivoting); 0 if singular."""
    fro = 0.0
    for i in range(6):
        for j in range(6):
            work[i, j] = A[i, j]
            work[i, j + 6] = 1.0 if i == j else 0.0
            fro += A[i, j] * A[i, j]
    if not fro > 0.0:
        return 0.0
    scale = math.sqrt(fro)
    for c in range(6):
        piv = pivot_row(work, c)
        best = abs(work[piv, c])
        if not best > 1e-14 * scale:
            return 0.0
        if piv != c:
            for j in range(c, 12):
                t = work[c, j]
                work[c, j] = work[piv, j]
                work[piv, j] = t
        # columns < c are already unit columns (zero in the pivot row): skip them
        inv = 1.0 / work[c, c]
        for j in range(c, 12):
            work[c, j] *= inv
        for r in range(6):
            if r != c:
                f = work[r, c]
                if f != 0.0:
                    for j in range(c, 12):
                        work[r, j] -= f * work[c, j]
    fro_inv = 0.0
    for i in range(6):
        for j in range(6, 12):
            fro_inv += work[i, j] * work[i, j]
    return 6.0 / (scale * math.sqrt(fro_inv))


@kernel
def _check_kernel(poses: Array, b: Array, p: Array, hb: Array, hp: Array, params: Array,
                  margins: Array, legs: NDArray[np.int64], pair: NDArray[np.int64],
                  codes: NDArray[np.int64]) -> int:
    """Margins of every constraint for each pose; returns the number of invalid poses.

    ``params`` = [l_min, l_max, base_cone, platform_cone, min_clearance,
    q_min, x_lo, x_hi, y_lo, y_hi, z_lo, z_hi, max_tilt] (inf = not set).
    """
    R = np.empty((3, 3))
    r = np.empty((6, 3))
    n = np.empty((6, 3))
    lengths = np.empty(6)
    A = np.empty((6, 6))
    work = np.empty((6, 12))
    seg = np.empty((6, 3))
    tip = np.empty((6, 3))
    char_len = 0.0
    for i in range(6):
        char_len += math.sqrt(p[i, 0] ** 2 + p[i, 1] ** 2 + p[i, 2] ** 2)
    char_len /= 6.0
    if not char_len > 0.0:
        char_len = 1.0  # all platform joints at the origin: fall back to 1 m
    n_bad = 0
    for k in range(poses.shape[0]):
        pose = poses[k]
        finite = True
        for j in range(6):
            if not math.isfinite(pose[j]):
                finite = False
        pair[k] = -1
        if not finite:
            for m in range(margins.shape[1]):
                margins[k, m] = np.nan
                legs[k, m] = -1
            codes[k] = 1
            n_bad += 1
            continue
        legs_into(pose, b, p, R, r, n, lengths)
        # Minima over legs keep a NaN once seen (`v < m or v != v`), so a
        # degenerate leg can never hide behind a finite margin.
        # stroke (min and max) ------------------------------------------------
        lo_m, hi_m = np.inf, np.inf
        lo_i, hi_i = 0, 0
        for i in range(6):
            v = lengths[i] - params[0]
            if v < lo_m or v != v:
                lo_m, lo_i = v, i
            v = params[1] - lengths[i]
            if v < hi_m or v != v:
                hi_m, hi_i = v, i
        margins[k, 0], legs[k, 0] = lo_m, lo_i
        margins[k, 1], legs[k, 1] = hi_m, hi_i
        # joint cones -----------------------------------------------------------
        bm, pm = np.inf, np.inf
        bi, pi_ = 0, 0
        for i in range(6):
            v = params[2] - _angle_between(n[i, 0], n[i, 1], n[i, 2],
                                           hb[i, 0], hb[i, 1], hb[i, 2])
            if v < bm or v != v:
                bm, bi = v, i
            # leg direction in the platform frame: Rᵀ n_i
            ux = R[0, 0] * n[i, 0] + R[1, 0] * n[i, 1] + R[2, 0] * n[i, 2]
            uy = R[0, 1] * n[i, 0] + R[1, 1] * n[i, 1] + R[2, 1] * n[i, 2]
            uz = R[0, 2] * n[i, 0] + R[1, 2] * n[i, 1] + R[2, 2] * n[i, 2]
            v = params[3] - _angle_between(ux, uy, uz, hp[i, 0], hp[i, 1], hp[i, 2])
            if v < pm or v != v:
                pm, pi_ = v, i
        margins[k, 2], legs[k, 2] = bm, bi
        margins[k, 3], legs[k, 3] = pm, pi_
        # leg-to-leg clearance: centreline segments b_i → b_i + l_i n_i -------
        for i in range(6):
            for a in range(3):
                seg[i, a] = lengths[i] * n[i, a]
                tip[i, a] = b[i, a]
        cm = np.inf
        ci, cj = 0, 1
        for i in range(6):
            for j in range(i + 1, 6):
                v = _segment_distance(tip[i], seg[i], tip[j], seg[j])
                if v < cm or v != v:
                    cm, ci, cj = v, i, j
        margins[k, 4], legs[k, 4] = cm - params[4], ci
        pair[k] = cj
        # singularity: scaled J⁻¹ ------------------------------------------------
        jacobian_rows_into(r, n, A)
        for i in range(6):
            for a in range(3, 6):
                A[i, a] /= char_len
        margins[k, 5], legs[k, 5] = _inverse_condition(A, work) - params[5], -1
        # position box (axis index in the legs slot) ----------------------------
        xm = np.inf
        xa = -1
        for a in range(3):
            v = min(pose[a] - params[6 + 2 * a], params[7 + 2 * a] - pose[a])
            if v < xm:
                xm, xa = v, a
        margins[k, 6], legs[k, 6] = xm, xa
        # tilt: angle between the platform and base z axes ---------------------
        tilt = math.atan2(math.sqrt(R[0, 2] ** 2 + R[1, 2] ** 2), R[2, 2])
        margins[k, 7], legs[k, 7] = params[12] - tilt, -1
        # first violated constraint; NaN margins count as violated ---------------
        code = 0
        for m in range(margins.shape[1]):
            if not margins[k, m] >= 0.0:
                code = m + 2
                break
        codes[k] = code
        if code != 0:
            n_bad += 1
    return n_bad


# ====================================================================== check_pose

@dataclass(frozen=True, eq=False)
class PoseCheck:
    """Result of :func:`check_pose` over the batch shape ``(...)``.

    Attributes
    ----------
    pose: the checked poses [m, rad], (..., 6).
    valid: True where every limit holds, (...).
    code: first violated constraint, an index into :data:`REASONS`
        (0 valid, 1 non-finite, 2 + k for ``CONSTRAINTS[k]``), (...).
    leg: leg of the first violated constraint, its worst leg (the one with the
        smallest margin); −1 if valid or the constraint is not a leg's, (...).
    other_leg: the second leg of a clearance violation, else −1, (...).
    limits: the limits checked.
    n_invalid: number of invalid poses.

    ``margins`` (dict name → (...) array, positive inside, units
    ``margin_units``; NaN for a non-finite pose) and ``constraint_legs`` (dict
    name → worst leg per pose; for ``clearance`` the first leg of the pair,
    for ``position_box`` the axis 0/1/2) hold every active constraint.
    """

    pose: Array
    valid: NDArray[np.bool_]
    code: NDArray[np.int64]
    leg: NDArray[np.int64]
    other_leg: NDArray[np.int64]
    limits: WorkspaceLimits
    n_invalid: int
    _margins: Array = field(repr=False)
    _legs: NDArray[np.int64] = field(repr=False)
    _pair: NDArray[np.int64] = field(repr=False)

    @property
    def all_valid(self) -> bool:
        """True if every pose of the batch is valid."""
        return self.n_invalid == 0

    @cached_property
    def margins(self) -> dict[str, Array]:
        """Per-constraint margins (positive = inside), shape (...) each."""
        batch = self.valid.shape
        return {name: self._margins[:, k].reshape(batch)
                for k, name in enumerate(CONSTRAINTS) if name in self.limits.active}

    @cached_property
    def constraint_legs(self) -> dict[str, NDArray[np.int64]]:
        """Worst leg per constraint (axis for ``position_box``; −1 if none), (...)."""
        batch = self.valid.shape
        return {name: self._legs[:, k].reshape(batch)
                for k, name in enumerate(CONSTRAINTS) if name in self.limits.active}

    @property
    def margin_units(self) -> dict[str, str]:
        """Unit of each margin: 'm', 'rad' or '1' (the singularity measure)."""
        return {name: _UNITS[name] for name in self.limits.active}

    @property
    def reasons(self) -> NDArray[np.str_]:
        """Name of the first violated constraint per pose ('ok' if valid), (...)."""
        return np.asarray(REASONS)[self.code]

    def min_margin(self, name: str) -> float:
        """Smallest margin of one constraint over the batch (NaN ignored)."""
        if name not in self.margins:
            raise InputError(f"constraint {name!r} is not checked; active: {self.limits.active}")
        vals = self.margins[name]
        finite = vals[np.isfinite(vals)]
        return float(np.min(finite)) if finite.size else math.nan

    def _flat_index(self, index: int | tuple[int, ...] | None) -> int:
        n = self.valid.size
        if index is None:
            bad = np.flatnonzero(~self.valid.ravel())
            return int(bad[0]) if bad.size else 0
        if isinstance(index, tuple):
            try:
                return int(np.ravel_multi_index(index, self.valid.shape))
            except ValueError as exc:
                raise InputError(f"index {index} is outside the batch shape "
                                 f"{self.valid.shape}") from exc
        k = int(index)
        if not -n <= k < n:
            raise InputError(f"index {k} is outside the batch of {n} pose(s)")
        return k % n

    def reason(self, index: int | tuple[int, ...] | None = None) -> str:
        """Human message for one pose: the value, the limit, the leg, what to do.

        ``index`` is a flat index or a tuple into the batch; default the first
        invalid pose (or the first pose if all are valid).
        """
        k = self._flat_index(index)
        multi = self.valid.size > 1
        where = f"pose {k}" if multi else "pose"
        tail = f" ({self.n_invalid} of {self.valid.size} poses invalid)" if multi else ""
        code = int(self.code.ravel()[k])
        pose = self.pose.reshape(-1, 6)[k]
        if code == 0:
            parts = [f"{name} {_fmt_margin(name, float(self._margins[k, j]))}"
                     for j, name in enumerate(CONSTRAINTS) if name in self.limits.active]
            return f"{where} is valid; margins: " + ", ".join(parts) + tail
        if code == 1:
            return (f"{where} is not finite: {pose.tolist()}; a non-finite pose is never "
                    "valid — check the reference source" + tail)
        m = code - 2
        name = CONSTRAINTS[m]
        margin = float(self._margins[k, m])
        leg = int(self._legs[k, m])
        other = int(self._pair[k])
        return f"{where}: {_describe(name, margin, leg, other, self.limits)}{tail}"


def _fmt_margin(name: str, margin: float) -> str:
    unit = _UNITS[name]
    if unit == "m":
        return f"{margin * 1e3:.2f} mm"
    if unit == "rad":
        return f"{math.degrees(margin):.2f} deg"
    return f"{margin:.4f}"


def _describe(name: str, margin: float, leg: int, other: int, lim: WorkspaceLimits) -> str:
    if name == "stroke_min":
        value = lim.stroke[0] + margin
        return (f"leg {leg} length {value:.4f} m is below the stroke minimum "
                f"{lim.stroke[0]:.4f} m by {-margin * 1e3:.2f} mm; raise the platform (z) "
                "or reduce the rotation")
    if name == "stroke_max":
        value = lim.stroke[1] - margin
        return (f"leg {leg} length {value:.4f} m exceeds the stroke maximum "
                f"{lim.stroke[1]:.4f} m by {-margin * 1e3:.2f} mm; lower the platform (z), "
                "move it towards the centre or reduce the rotation")
    if name == "base_cone":
        value = lim.base_cone - margin
        return (f"leg {leg} base joint angle {math.degrees(value):.2f} deg from its home "
                f"direction exceeds the cone limit {math.degrees(lim.base_cone):.2f} deg; "
                "reduce the horizontal offset or the rotation")
    if name == "platform_cone":
        value = lim.platform_cone - margin
        return (f"leg {leg} platform joint angle {math.degrees(value):.2f} deg from its home "
                f"direction exceeds the cone limit {math.degrees(lim.platform_cone):.2f} deg; "
                "reduce the rotation (roll, pitch, yaw)")
    if name == "clearance":
        value = lim.min_clearance + margin
        return (f"legs {leg} and {other} centrelines are {value * 1e3:.2f} mm apart, less than "
                f"the minimum clearance {lim.min_clearance * 1e3:.2f} mm (the legs collide); "
                "reduce the yaw or the rotation that crosses them")
    if name == "singularity":
        value = lim.singularity_threshold + margin
        return (f"the pose is too close to a singularity: measure q = {value:.4f} is below the "
                f"threshold {lim.singularity_threshold:.4f} (normalised inverse condition "
                "number of the scaled J⁻¹); move back towards the home pose")
    if name == "position_box":
        assert lim.position_box is not None  # active only when set
        a, b = lim.position_box[leg]
        return (f"{_AXES[leg]} is {-margin * 1e3:.2f} mm outside the position box "
                f"[{a * 1e3:.2f}, {b * 1e3:.2f}] mm; move the platform back inside")
    assert lim.max_tilt is not None  # the only remaining constraint is tilt
    value = lim.max_tilt - margin
    return (f"platform tilt {math.degrees(value):.2f} deg exceeds the maximum "
            f"{math.degrees(lim.max_tilt):.2f} deg; reduce roll and pitch")


def check_pose(design: PlatformDesign, pose: ArrayLike,
               limits: WorkspaceLimits | None = None) -> PoseCheck:
    """Check pose(s) against every limit (module docstring for the list).

    Parameters
    ----------
    design:
        The platform.
    pose:
        ``[x, y, z, roll, pitch, yaw]`` [m, rad], shape (..., 6).  Non-finite
        entries make that pose invalid (reason ``non_finite``); they never raise.
    limits:
        Limits to check; default ``WorkspaceLimits.from_design(design)``.  A
        limit looser than the design's raises :class:`InputError`.

    Returns
    -------
    PoseCheck with ``valid``, ``margins``, ``code``/``reasons``, ``leg`` and
    :meth:`PoseCheck.reason`.
    """
    lim = _limits_for(design, limits)
    flat, batch = as_batch(pose, "pose", "[m, rad]")
    n = flat.shape[0]
    margins = np.empty((n, _N_MARGINS))
    legs = np.empty((n, _N_MARGINS), dtype=np.int64)
    pair = np.empty(n, dtype=np.int64)
    codes = np.empty(n, dtype=np.int64)
    n_bad = _check_kernel(flat, design.base_joints, design.platform_joints,
                          design.home_directions, design.home_directions_platform,
                          lim._params, margins, legs, pair, codes)
    if n_bad == 0:
        leg = np.full(n, -1, dtype=np.int64)
        other = np.full(n, -1, dtype=np.int64)
    else:
        col = np.clip(codes - 2, 0, _N_MARGINS - 1)
        leg = np.where(codes >= 2, legs[np.arange(n), col], -1)
        # the box stores an axis in the legs slot: it is not a leg
        leg = np.where(codes == _M_BOX + 2, -1, leg)
        other = np.where(codes == CONSTRAINTS.index("clearance") + 2, pair, -1)
    return PoseCheck(pose=flat.reshape(batch + (6,)), valid=(codes == 0).reshape(batch),
                     code=codes.reshape(batch), leg=leg.reshape(batch),
                     other_leg=other.reshape(batch), limits=lim, n_invalid=int(n_bad),
                     _margins=margins, _legs=legs, _pair=pair)


class PoseValidator:
    """The full pose-validity check of one pose, in one compiled call.

    The same decisions as :func:`check_pose` (the same kernel) without its
    result object: the per-tick full check of a live reference and the
    validator of a sensor stream's knots use it, so a 1 kHz loop can afford
    the full check (docs/safety.md, "what is checked, and when").  The limits
    are validated once, on construction (layered: the design's ⊇ ``limits``).
    """

    __slots__ = ("design", "limits", "_args")

    def __init__(self, design: PlatformDesign, limits: WorkspaceLimits | None = None) -> None:
        self.design = design
        self.limits = _limits_for(design, limits)
        self._args = (design.base_joints, design.platform_joints, design.home_directions,
                      design.home_directions_platform, self.limits._params)

    def code(self, pose: Array) -> int:
        """0 if ``pose`` [m, rad] (6,) is valid, else the code of the first
        violated constraint (:data:`CONSTRAINTS` index + 2; 1 = non-finite)."""
        flat = np.ascontiguousarray(pose, dtype=np.float64).reshape(1, 6)
        codes = np.empty(1, dtype=np.int64)
        _check_kernel(flat, *self._args, np.empty((1, _N_MARGINS)),
                      np.empty((1, _N_MARGINS), dtype=np.int64), np.empty(1, dtype=np.int64),
                      codes)
        return int(codes[0])

    def __call__(self, pose: Array) -> bool:
        """True if ``pose`` [m, rad] (6,) passes every check."""
        return self.code(pose) == 0


def require_valid(design: PlatformDesign, pose: ArrayLike,
                  limits: WorkspaceLimits | None = None) -> Array:
    """Return the pose(s) as a float64 array, or raise :class:`UnreachablePoseError`
    naming the first invalid pose's value, limit, leg and what to do."""
    result = check_pose(design, pose, limits)
    if not result.all_valid:
        raise UnreachablePoseError(result.reason())
    return result.pose


def _segment_metric(delta: Array, char_len: float) -> float:
    # Distance along the segment [m]: translation, or rotation (Euler angles,
    # radians) times L — whichever moves the platform joints more.
    return max(float(np.linalg.norm(delta[:3])), char_len * float(np.linalg.norm(delta[3:])))


def bisect_to_valid(design: PlatformDesign, start: ArrayLike, target: ArrayLike,
                    limits: WorkspaceLimits | None = None, *, tol: float = 1e-5,
                    max_step: float = 1e-3, max_iter: int = 60) -> Array:
    """The last valid pose on the straight segment from ``start`` to ``target``.

    The segment is ``start + s (target − start)``, s ∈ [0, 1], linear in the
    pose coordinates (Euler angles included).  It is first scanned in one batch
    at steps of at most ``max_step`` [m] (rotations count as ``L ×`` radians,
    :func:`characteristic_length`), so an invalid stretch longer than that is
    never jumped over; the first invalid sample is then bracketed by bisection
    down to ``tol`` [m].  The result is checked valid before it is returned
    (docs/safety.md: the replacement reference is itself checked).

    Parameters
    ----------
    start:
        A valid pose (6,) [m, rad], e.g. the last valid reference.
    target:
        The requested pose (6,) [m, rad]; may be non-finite (then ``start`` is
        returned) or invalid.
    tol:
        Bisection tolerance along the segment [m].
    max_step:
        Scan step along the segment [m].

    Returns
    -------
    The pose (6,): ``target`` itself if the whole segment is valid.

    Raises
    ------
    UnreachablePoseError: ``start`` is not valid.
    InputError: bad shapes or tolerances.
    """
    if not (math.isfinite(tol) and tol > 0 and math.isfinite(max_step) and max_step >= tol):
        raise InputError(f"need 0 < tol <= max_step (m), got tol={tol}, max_step={max_step}")
    lim = _limits_for(design, limits)
    s0 = as_pose_array(start, "start")
    if s0.shape != (6,):
        raise InputError(f"start must be one pose (6,), got shape {s0.shape}")
    t0 = np.asarray(target, dtype=np.float64)
    if t0.shape != (6,):
        raise InputError(f"target must be one pose (6,), got shape {t0.shape}")
    first = check_pose(design, s0, lim)
    if not first.all_valid:
        raise UnreachablePoseError(
            "bisect_to_valid needs a valid start (the last valid pose): " + first.reason())
    if not np.all(np.isfinite(t0)):
        return s0.copy()
    delta = t0 - s0
    length = _segment_metric(delta, characteristic_length(design))
    n_scan = int(min(max(2, math.ceil(length / max_step) + 1), 1_000_001))
    s = np.linspace(0.0, 1.0, n_scan)
    scan = check_pose(design, s0 + s[:, None] * delta, lim)
    if scan.all_valid:
        return t0.copy()
    k = int(np.argmax(~scan.valid))  # first invalid sample; sample 0 is the valid start
    lo, hi = float(s[k - 1]), float(s[k])
    for _ in range(max_iter):
        if (hi - lo) * length <= tol:
            break
        mid = 0.5 * (lo + hi)
        if check_pose(design, s0 + mid * delta, lim).all_valid:
            lo = mid
        else:
            hi = mid
    out = s0 + lo * delta
    final = check_pose(design, out, lim)
    if not final.all_valid:  # cannot happen: lo is only ever set to a valid point
        raise UnreachablePoseError("bisect_to_valid produced an invalid pose: "
                                   + final.reason())
    return out


# ====================================================================== usage

@dataclass(frozen=True)
class LimitUsage:
    """How much of each limit a set of poses uses (e.g. a trajectory).

    Attributes
    ----------
    n_poses, n_invalid: counts.
    leg_length_min, leg_length_max: extreme leg lengths [m].
    stroke: the limits' stroke [m].
    base_cone_max, platform_cone_max: largest joint angles from home [rad].
    clearance_min: smallest leg-centreline distance [m], between legs ``clearance_legs``.
    singularity_min: smallest singularity measure q.
    first_reason: message of the first invalid pose, or None.
    """

    n_poses: int
    n_invalid: int
    leg_length_min: float
    leg_length_max: float
    stroke: tuple[float, float]
    base_cone_max: float
    platform_cone_max: float
    clearance_min: float
    clearance_legs: tuple[int, int]
    singularity_min: float
    first_reason: str | None

    def to_json_dict(self) -> dict[str, Any]:
        """Plain-JSON form (SI units in the keys)."""
        return {
            "n_poses": self.n_poses, "n_invalid": self.n_invalid,
            "leg_length_min_m": self.leg_length_min, "leg_length_max_m": self.leg_length_max,
            "stroke_m": list(self.stroke), "base_cone_max_rad": self.base_cone_max,
            "platform_cone_max_rad": self.platform_cone_max,
            "clearance_min_m": self.clearance_min, "clearance_legs": list(self.clearance_legs),
            "singularity_min": self.singularity_min, "first_reason": self.first_reason,
        }

    def summary(self) -> str:
        """Human-readable lines (mm, degrees)."""
        status = "all valid" if self.n_invalid == 0 else \
            f"{self.n_invalid} of {self.n_poses} invalid: {self.first_reason}"
        return "\n".join([
            f"  poses checked        {self.n_poses} ({status})",
            f"  leg length used      {self.leg_length_min * 1e3:.1f} … "
            f"{self.leg_length_max * 1e3:.1f} mm of {self.stroke[0] * 1e3:.1f} … "
            f"{self.stroke[1] * 1e3:.1f} mm",
            f"  base joint swing     ≤ {math.degrees(self.base_cone_max):.2f} deg",
            f"  platform joint swing ≤ {math.degrees(self.platform_cone_max):.2f} deg",
            f"  leg centrelines      ≥ {self.clearance_min * 1e3:.1f} mm apart (legs "
            f"{self.clearance_legs[0]} and {self.clearance_legs[1]})",
            f"  singularity measure  ≥ {self.singularity_min:.4f}",
        ])


def limit_usage(design: PlatformDesign, poses: ArrayLike,
                limits: WorkspaceLimits | None = None) -> LimitUsage:
    """Extremes of every limit's value over ``poses`` (..., 6) [m, rad].

    Non-finite poses are counted invalid and left out of the extremes.
    """
    chk = check_pose(design, poses, limits)
    lim = chk.limits
    ok = np.all(np.isfinite(chk._margins[:, :6]), axis=1)
    if not np.any(ok):
        raise InputError("limit_usage needs at least one finite pose")
    M = chk._margins[ok]
    k_clear = CONSTRAINTS.index("clearance")
    j = int(np.argmin(M[:, k_clear]))
    rows = np.flatnonzero(ok)
    return LimitUsage(
        n_poses=int(chk.valid.size), n_invalid=chk.n_invalid,
        leg_length_min=float(lim.stroke[0] + M[:, 0].min()),
        leg_length_max=float(lim.stroke[1] - M[:, 1].min()),
        stroke=lim.stroke,
        base_cone_max=float(lim.base_cone - M[:, 2].min()),
        platform_cone_max=float(lim.platform_cone - M[:, 3].min()),
        clearance_min=float(lim.min_clearance + M[j, k_clear]),
        clearance_legs=(int(chk._legs[rows[j], k_clear]), int(chk._pair[rows[j]])),
        singularity_min=float(lim.singularity_threshold + M[:, 5].min()),
        first_reason=None if chk.all_valid else chk.reason(),
    )


# ====================================================================== statics

@dataclass(frozen=True, kw_only=True)
class Payload:
    """What the platform carries besides its own weight.

    Attributes
    ----------
    mass:
        Tool/payload mass [kg], ≥ 0 (default a 1 kg tool).
    com:
        Its centre of mass in the platform frame [m], (3,) (default the
        platform centre).
    wrench:
        Extra external wrench on the platform ``[f; m]`` [N, N m], base frame,
        moment about the platform origin, (6,) (default zero).
    """

    mass: float = 1.0
    com: Array = field(default_factory=lambda: np.zeros(3))
    wrench: Array = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        m = float(self.mass)
        if not (math.isfinite(m) and m >= 0.0):
            raise InputError(f"Payload.mass must be finite and >= 0 kg, got {self.mass}")
        object.__setattr__(self, "mass", m)
        for name, shape, unit in (("com", (3,), "m"), ("wrench", (6,), "N, N m")):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise InputError(
                    f"Payload.{name} must be finite with shape {shape} [{unit}], got "
                    f"{getattr(self, name)!r}"
                )
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def to_json_dict(self) -> dict[str, Any]:
        """Plain-JSON form (SI units in the keys)."""
        return {"mass_kg": self.mass, "com_platform_m": self.com.tolist(),
                "wrench_base_n_nm": self.wrench.tolist()}


#: No payload at all (the platform's own weight only).
NO_PAYLOAD = Payload(mass=0.0)

#: The default payload: a 1 kg tool at the platform centre.
DEFAULT_PAYLOAD = Payload()


@kernel
def _statics_kernel(poses: Array, b: Array, p: Array, frames: Array, g: Array,
                    load: Array, include_legs: bool, m_d: float, c_d: Array, m_u: float,
                    c_u: Array, out: Array) -> int:
    """Static leg forces; returns the number of singular (NaN) poses.

    ``load`` = [mass, com_x, com_y, com_z (platform frame), f_x, f_y, f_z,
    m_x, m_y, m_z (base frame, about the platform origin)].
    """
    R = np.empty((3, 3))
    r = np.empty((6, 3))
    n = np.empty((6, 3))
    lengths = np.empty(6)
    A = np.empty((6, 6))
    At = np.empty((6, 6))
    rhs = np.empty(6)
    F = np.empty(6)
    RL = np.empty((3, 3))
    n_bad = 0
    m = load[0]
    for k in range(poses.shape[0]):
        pose = poses[k]
        legs_into(pose, b, p, R, r, n, lengths)
        # Applied load on the platform: weight of platform + payload at their
        # COM, plus the external wrench.  The legs must supply its negative.
        cx = R[0, 0] * load[1] + R[0, 1] * load[2] + R[0, 2] * load[3]
        cy = R[1, 0] * load[1] + R[1, 1] * load[2] + R[1, 2] * load[3]
        cz = R[2, 0] * load[1] + R[2, 1] * load[2] + R[2, 2] * load[3]
        fx, fy, fz = m * g[0], m * g[1], m * g[2]
        rhs[0] = -(fx + load[4])
        rhs[1] = -(fy + load[5])
        rhs[2] = -(fz + load[6])
        rhs[3] = -(cy * fz - cz * fy + load[7])
        rhs[4] = -(cz * fx - cx * fz + load[8])
        rhs[5] = -(cx * fy - cy * fx + load[9])
        if include_legs:
            for i in range(6):
                # Leg orientation through the universal joint: hinge α about the
                # home leg frame's x, then β about the new y, so that
                # z_leg = F_i Rx(α) Ry(β) e_z = n_i (docs/conventions.md, §7).
                dx = frames[i, 0, 0] * n[i, 0] + frames[i, 1, 0] * n[i, 1] \
                    + frames[i, 2, 0] * n[i, 2]
                dy = frames[i, 0, 1] * n[i, 0] + frames[i, 1, 1] * n[i, 1] \
                    + frames[i, 2, 1] * n[i, 2]
                dz = frames[i, 0, 2] * n[i, 0] + frames[i, 1, 2] * n[i, 1] \
                    + frames[i, 2, 2] * n[i, 2]
                beta = math.asin(min(1.0, max(-1.0, dx)))
                alpha = math.atan2(-dy, dz)
                ca, sa = math.cos(alpha), math.sin(alpha)
                cb, sb = math.cos(beta), math.sin(beta)
                # Rx(α) Ry(β)
                q00, q01, q02 = cb, 0.0, sb
                q10, q11, q12 = sa * sb, ca, -sa * cb
                q20, q21, q22 = -ca * sb, sa, ca * cb
                for a in range(3):
                    RL[a, 0] = frames[i, a, 0] * q00 + frames[i, a, 1] * q10 \
                        + frames[i, a, 2] * q20
                    RL[a, 1] = frames[i, a, 0] * q01 + frames[i, a, 1] * q11 \
                        + frames[i, a, 2] * q21
                    RL[a, 2] = frames[i, a, 0] * q02 + frames[i, a, 1] * q12 \
                        + frames[i, a, 2] * q22
                # COMs relative to the base joint: lower part from b_i, upper
                # part from the platform joint b_i + l_i n_i.
                gam0, gam1, gam2 = 0.0, 0.0, 0.0
                for part in range(2):
                    mass = m_d if part == 0 else m_u
                    c = c_d if part == 0 else c_u
                    off = 0.0 if part == 0 else lengths[i]
                    ox = RL[0, 0] * c[0] + RL[0, 1] * c[1] + RL[0, 2] * c[2] + off * n[i, 0]
                    oy = RL[1, 0] * c[0] + RL[1, 1] * c[1] + RL[1, 2] * c[2] + off * n[i, 1]
                    oz = RL[2, 0] * c[0] + RL[2, 1] * c[1] + RL[2, 2] * c[2] + off * n[i, 2]
                    gam0 += mass * (oy * g[2] - oz * g[1])
                    gam1 += mass * (oz * g[0] - ox * g[2])
                    gam2 += mass * (ox * g[1] - oy * g[0])
                # Moment balance of the whole leg about its base joint:
                #   l n × f + Γ + τ c = 0,
                # f the force from the platform at the platform joint, Γ the
                # weight moment, τ c the U-joint's constraint torque.  A U-joint
                # transmits torque only along c = a × y' (a = first hinge, y' =
                # second), the cross's normal F Rx(α) e_z, which is *not* the
                # leg axis when β ≠ 0.  Along n: τ = −Γ·n / (c·n), c·n = cos β;
                # then X = Γ + τ c ⟂ n and the transverse force is
                # f_⊥ = (n × X) / l.  The platform feels −f_⊥ at its joint.
                cx_ = -frames[i, 0, 1] * sa + frames[i, 0, 2] * ca
                cy_ = -frames[i, 1, 1] * sa + frames[i, 1, 2] * ca
                cz_ = -frames[i, 2, 1] * sa + frames[i, 2, 2] * ca
                tau = -(gam0 * n[i, 0] + gam1 * n[i, 1] + gam2 * n[i, 2]) / cb
                x0 = gam0 + tau * cx_
                x1 = gam1 + tau * cy_
                x2 = gam2 + tau * cz_
                px = (n[i, 1] * x2 - n[i, 2] * x1) / lengths[i]
                py = (n[i, 2] * x0 - n[i, 0] * x2) / lengths[i]
                pz = (n[i, 0] * x1 - n[i, 1] * x0) / lengths[i]
                rhs[0] += px
                rhs[1] += py
                rhs[2] += pz
                rhs[3] += r[i, 1] * pz - r[i, 2] * py
                rhs[4] += r[i, 2] * px - r[i, 0] * pz
                rhs[5] += r[i, 0] * py - r[i, 1] * px
        jacobian_rows_into(r, n, A)
        for i in range(6):
            for j in range(6):
                At[i, j] = A[j, i]
        if solve6(At, rhs, F):
            for i in range(6):
                out[k, i] = F[i]
                if include_legs:
                    # the actuator also holds the upper part's weight along the leg
                    out[k, i] -= m_u * (n[i, 0] * g[0] + n[i, 1] * g[1] + n[i, 2] * g[2])
        else:
            n_bad += 1
            for i in range(6):
                out[k, i] = np.nan
    return n_bad


def _load_vector(design: PlatformDesign, payload: Payload) -> Array:
    m_p, m_t = design.platform.mass, payload.mass
    m = m_p + m_t
    cp, ct = design.platform.com, payload.com
    w = payload.wrench
    # plain floats: for one pose, numpy's per-call overhead would dominate
    return np.array([m, (m_p * cp[0] + m_t * ct[0]) / m, (m_p * cp[1] + m_t * ct[1]) / m,
                     (m_p * cp[2] + m_t * ct[2]) / m, w[0], w[1], w[2], w[3], w[4], w[5]])


def static_leg_forces(design: PlatformDesign, pose: ArrayLike, payload: Payload | None = None,
                      *, include_legs: bool = True) -> Array:
    """Actuator forces [N] that hold pose(s) at rest, shape (..., 6); > 0 extends.

    Solves the statics ``(J⁻¹)ᵀ F = W`` (eq. 7; docs/conventions.md) where ``W`` is the
    wrench the legs must supply: minus the weight of the platform and the
    payload (at their COM, :attr:`PlatformDesign.gravity`) and minus
    ``payload.wrench``.  With ``include_legs`` the legs' own weight is added:
    each leg's weight moment about its base joint is shared between a
    transverse force at its platform joint and the universal joint's
    constraint torque (about the cross's normal, which leaves the leg axis when
    the second hinge turns), and each actuator also holds its upper part's
    weight along the leg.  Leg orientations follow the universal joint (hinge
    about the home leg frame's x, then y; docs/conventions.md, §7).  Checked against
    virtual work (the gradient of the potential energy) to 1e-8 N in the tests.

    On the default design at home: 5.061 N per leg for the platform alone
    (``payload=NO_PAYLOAD, include_legs=False``), 12.706 N with the legs.

    Parameters
    ----------
    pose: [m, rad], (..., 6), finite.
    payload: default ``Payload()`` (a 1 kg tool at the platform centre).

    Returns
    -------
    forces [N], (..., 6); NaN at an exactly singular pose.
    """
    pl = DEFAULT_PAYLOAD if payload is None else payload
    if not isinstance(pl, Payload):
        raise InputError(f"payload must be a Payload, got {type(pl).__name__}")
    P = as_pose_array(pose)
    flat = P.reshape(-1, 6)
    out = np.empty_like(flat)
    _statics_kernel(flat, design.base_joints, design.platform_joints, design.leg_frames,
                    design.gravity, _load_vector(design, pl), bool(include_legs),
                    design.lower_leg.mass, design.lower_leg.com, design.upper_leg.mass,
                    design.upper_leg.com, out)
    return out.reshape(P.shape)


# ====================================================================== grids

def _progress(total: int, desc: str, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="pose", unit_scale=True, file=sys.stderr,
                disable=not enabled, leave=False)


def _check_chunks(design: PlatformDesign, poses: Array, lim: WorkspaceLimits,
                  progress: bool, desc: str, chunk: int = 250_000
                  ) -> tuple[NDArray[np.int64], Array]:
    """Reason codes (N,) and margins (N, 8) of a flat (N, 6) batch, checked in chunks."""
    n = poses.shape[0]
    codes = np.empty(n, dtype=np.int64)
    margins = np.empty((n, _N_MARGINS))
    with _progress(n, desc, progress) as bar:
        for s in range(0, n, chunk):
            res = check_pose(design, poses[s:s + chunk], lim)
            codes[s:s + chunk] = res.code
            margins[s:s + chunk] = res._margins
            bar.update(min(chunk, n - s))
    return codes, margins


def _sector_interval(e: Array, axis: Array, half_angle: float, r_min: float, r_max: float
                     ) -> tuple[float, float]:
    """Range of ``e · v`` over the spherical sector {v = ρ u: ∠(u, axis) ≤ half_angle,
    r_min ≤ ρ ≤ r_max} (e, axis unit vectors)."""
    ang = math.acos(max(-1.0, min(1.0, float(e @ axis))))
    top = math.cos(max(0.0, ang - half_angle))              # max of e·u over the cap
    bottom = math.cos(min(math.pi, ang + half_angle))       # min of e·u over the cap
    hi = top * (r_max if top > 0 else r_min)
    lo = bottom * (r_max if bottom < 0 else r_min)
    return lo, hi


def _default_bounds(design: PlatformDesign, R: Array, lim: WorkspaceLimits) -> Array:
    # A valid pose puts each platform joint x + R p_i inside the spherical
    # sector at b_i (stroke l_min…l_max, base cone around the home direction),
    # so x lies in the intersection over legs of those sectors' bounding boxes
    # shifted by −R p_i: a box that contains every valid position.
    lo = np.full(3, -np.inf)
    hi = np.full(3, np.inf)
    eye = np.eye(3)
    for i in range(6):
        shift = design.base_joints[i] - R @ design.platform_joints[i]
        for a in range(3):
            s_lo, s_hi = _sector_interval(eye[a], design.home_directions[i], lim.base_cone,
                                          lim.stroke[0], lim.stroke[1])
            lo[a] = max(lo[a], shift[a] + s_lo)
            hi[a] = min(hi[a], shift[a] + s_hi)
    if lim.position_box is not None:
        box = np.asarray(lim.position_box)
        lo = np.maximum(lo, box[:, 0])
        hi = np.minimum(hi, box[:, 1])
    if np.any(hi <= lo):
        raise UnreachablePoseError(
            "no position can be reached at this orientation: the legs' stroke and base-cone "
            "regions do not intersect (or the position box excludes them)")
    return np.column_stack([lo, hi])


def _grid_range(lo: float, hi: float, anchor: float, h: float) -> tuple[int, int]:
    # Grid points anchor + k h, k0 <= k <= k1, covering [lo, hi] (plus one
    # cell), so that the home position and its z/y planes lie exactly on the grid.
    return math.floor((lo - anchor) / h) - 1, math.ceil((hi - anchor) / h) + 1


def _grid_axis(k0: int, k1: int, anchor: float, h: float) -> Array:
    return anchor + h * np.arange(k0, k1 + 1)


def _check_resolution(resolution: float, name: str, unit: str) -> float:
    h = float(resolution)
    if not (math.isfinite(h) and h > 0):
        raise InputError(f"{name} must be > 0 {unit}, got {resolution}")
    return h


@dataclass(frozen=True, eq=False)
class PlaneSlice:
    """A 2-D slice of a position map.

    Attributes
    ----------
    plane: 'xy' or 'xz'.
    level: the fixed coordinate's value (z for 'xy', y for 'xz') [m].
    u, v: the grid axes of the slice (x and y, or x and z) [m].
    code: first violated constraint per point (:data:`REASONS`), (len(u), len(v)).
    value: optional scalar field on the slice (e.g. max |F| [N], NaN where invalid).
    """

    plane: Literal["xy", "xz"]
    level: float
    u: Array
    v: Array
    code: NDArray[np.int64]
    value: Array | None = None

    def to_json_dict(self) -> dict[str, Any]:
        """Summary (the grids themselves go to the NPZ file)."""
        return {"plane": self.plane, "level_m": self.level,
                "n_valid": int(np.count_nonzero(self.code == 0)),
                "shape": list(self.code.shape)}


def _slice_levels(z: Array, z_levels: Sequence[float] | None, h: float) -> list[float] | None:
    """The requested slice heights [m], refused when one lies outside the grid.

    A level is snapped to the nearest grid height; one farther than half a cell
    beyond the grid's z range would silently show the edge slice instead of the
    height asked for, so it is an error that names both (docs/workspace.md).
    """
    if z_levels is None:
        return None
    levels = [float(v) for v in z_levels]
    lo, hi = float(z[0]) - 0.5 * h, float(z[-1]) + 0.5 * h
    for v in levels:
        if not (math.isfinite(v) and lo <= v <= hi):
            raise InputError(
                f"z level {v * 1e3:.3f} mm is outside the workspace grid's z range "
                f"[{float(z[0]) * 1e3:.3f}, {float(z[-1]) * 1e3:.3f}] mm; choose levels inside "
                "it (the default grid holds every valid position, so no pose is valid outside "
                "it; with explicit bounds, widen them)")
    return levels


def _slices_from_grid(x: Array, y: Array, z: Array, code: NDArray[np.int64],
                      z_levels: Sequence[float], y_level: float,
                      value: Array | None = None) -> list[PlaneSlice]:
    out = []
    for zl in z_levels:
        kz = int(np.argmin(np.abs(z - zl)))
        out.append(PlaneSlice(plane="xy", level=float(z[kz]), u=x, v=y, code=code[:, :, kz],
                              value=None if value is None else value[:, :, kz]))
    ky = int(np.argmin(np.abs(y - y_level)))
    out.append(PlaneSlice(plane="xz", level=float(y[ky]), u=x, v=z, code=code[:, ky, :],
                          value=None if value is None else value[:, ky, :]))
    return out


def _boundary_mask(valid: NDArray[np.bool_]) -> NDArray[np.bool_]:
    # A valid cell with an invalid (or out-of-grid) face neighbour.
    padded = np.pad(valid, 1, constant_values=False)
    inner = padded[1:-1, 1:-1, 1:-1]
    all_nb = (padded[:-2, 1:-1, 1:-1] & padded[2:, 1:-1, 1:-1]
              & padded[1:-1, :-2, 1:-1] & padded[1:-1, 2:, 1:-1]
              & padded[1:-1, 1:-1, :-2] & padded[1:-1, 1:-1, 2:])
    return inner & ~all_nb


@dataclass(frozen=True, eq=False)
class PositionWorkspace:
    """Constant-orientation position workspace on a cubic grid.

    Attributes
    ----------
    orientation: ``[roll, pitch, yaw]`` held fixed [rad].
    resolution: grid spacing h [m].
    x, y, z: grid axes [m] (the home position lies on the grid).
    code: first violated constraint per grid point (:data:`REASONS`), (nx, ny, nz).
    volume: ``n_valid · h³`` [m^3] (midpoint rule).
    volume_error: error estimate [m^3]: half the volume of the boundary cells.
    n_valid, n_boundary: counts of valid and boundary cells.
    boundary: centres of the boundary cells (valid with an invalid neighbour) [m], (M, 3).
    extent: bounding box of the valid points ``[[x_lo, x_hi], [y_lo, ...], ...]`` [m].
    limiting: how many grid points each constraint limits (first violated).
    slices: x–y slices at several z and one x–z slice (at the home y).
    limits: the limits used.
    """

    orientation: Array
    resolution: float
    x: Array
    y: Array
    z: Array
    code: NDArray[np.int64]
    volume: float
    volume_error: float
    n_valid: int
    n_boundary: int
    boundary: Array
    extent: Array
    limiting: dict[str, int]
    slices: list[PlaneSlice]
    limits: WorkspaceLimits

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Valid grid points, (nx, ny, nz)."""
        return self.code == 0

    def to_json_dict(self) -> dict[str, Any]:
        """Summary in SI (key units) plus convenient cm^3/mm figures."""
        return {
            "kind": "position",
            "orientation_rad": self.orientation.tolist(),
            "resolution_m": self.resolution,
            "grid_shape": list(self.code.shape),
            "volume_m3": self.volume,
            "volume_cm3": self.volume * 1e6,
            "volume_error_m3": self.volume_error,
            "n_valid": self.n_valid,
            "n_boundary": self.n_boundary,
            "extent_m": self.extent.tolist(),
            "limiting_points": self.limiting,
            "slices": [s.to_json_dict() for s in self.slices],
            "limits": self.limits.to_json_dict(),
        }

    def arrays(self) -> dict[str, Array]:
        """Grids for an NPZ file."""
        out: dict[str, Array] = {"x_m": self.x, "y_m": self.y, "z_m": self.z,
                                 "code": self.code.astype(np.int8),
                                 "boundary_m": self.boundary}
        for k, s in enumerate(self.slices):
            out[f"slice{k}_{s.plane}_code"] = s.code.astype(np.int8)
        return out


def _position_grid(design: PlatformDesign, orientation: ArrayLike, lim: WorkspaceLimits,
                   resolution: float, bounds: ArrayLike | None
                   ) -> tuple[Array, Array, Array, Array, Array]:
    ori = np.asarray(orientation, dtype=np.float64)
    if ori.shape != (3,) or not np.all(np.isfinite(ori)):
        raise InputError(f"orientation must be finite [roll, pitch, yaw] rad, got {orientation!r}")
    h = _check_resolution(resolution, "resolution", "m")
    if bounds is None:
        box = _default_bounds(design, matrix_from_euler(ori), lim)
    else:
        box = np.asarray(bounds, dtype=np.float64)
        if box.shape != (3, 2) or not np.all(np.isfinite(box)) or np.any(box[:, 1] <= box[:, 0]):
            raise InputError(f"bounds must be finite ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi))"
                             f" with lo < hi [m], got {bounds}")
    home = design.home_pose[:3]
    ranges = [_grid_range(box[a, 0], box[a, 1], float(home[a]), h) for a in range(3)]
    # counted before any axis is allocated: at 1e-9 m one axis alone is GBs
    n_points = math.prod(k1 - k0 + 1 for k0, k1 in ranges)
    from .memory import check_budget

    # poses, the grid, margins and legs per constraint, codes, the result's copies
    check_budget(n_points * (8 * (6 + 3 + 2 * _N_MARGINS + 4) * 2),
                 f"a position grid at {h * 1e3:.3g} mm ({n_points:.3g} points)",
                 "use a coarser --resolution or smaller bounds")
    axes = [_grid_axis(k0, k1, float(home[a]), h) for a, (k0, k1) in enumerate(ranges)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    poses = np.empty(X.shape + (6,))
    poses[..., 0], poses[..., 1], poses[..., 2] = X, Y, Z
    poses[..., 3:] = ori
    return ori, axes[0], axes[1], axes[2], poses


def _default_z_levels(z: Array, valid: NDArray[np.bool_], home_z: float, count: int = 5
                      ) -> list[float]:
    zs = z[np.any(valid, axis=(0, 1))]
    if zs.size == 0:
        return [home_z]
    levels = list(np.linspace(zs[0], zs[-1], count + 2)[1:-1])
    # replace the level closest to home by home itself
    j = int(np.argmin(np.abs(np.asarray(levels) - home_z)))
    levels[j] = home_z
    return sorted(levels)


def position_workspace(design: PlatformDesign, *, orientation: ArrayLike = (0.0, 0.0, 0.0),
                       limits: WorkspaceLimits | None = None, resolution: float = 0.005,
                       bounds: ArrayLike | None = None, z_levels: Sequence[float] | None = None,
                       progress: bool = False) -> PositionWorkspace:
    """Constant-orientation position workspace: every grid position checked.

    Parameters
    ----------
    orientation:
        ``[roll, pitch, yaw]`` [rad] held fixed (default level).
    resolution:
        Grid spacing h [m] (default 5 mm); the grid contains the home position.
    bounds:
        Box to search ``((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi))`` [m];
        default a box that provably contains every valid position (each leg's
        stroke and base-cone sector, intersected), so the volume is complete.
    z_levels:
        Heights of the x–y slices [m] (snapped to the grid); default five
        levels across the valid z range, one of them the home height.
    progress:
        Show a tqdm bar on stderr.

    Returns
    -------
    PositionWorkspace with the volume [m^3], its error estimate, boundary and slices.
    """
    lim = _limits_for(design, limits)
    ori, x, y, z, poses = _position_grid(design, orientation, lim, resolution, bounds)
    h = float(resolution)
    asked = _slice_levels(z, z_levels, h)
    codes, _ = _check_chunks(design, poses.reshape(-1, 6), lim, progress, "position workspace")
    code = codes.reshape(poses.shape[:3])
    valid = code == 0
    n_valid = int(np.count_nonzero(valid))
    bmask = _boundary_mask(valid)
    X, Y, Z = (poses[..., a] for a in range(3))
    boundary = np.column_stack([X[bmask], Y[bmask], Z[bmask]])
    if n_valid:
        pts = np.column_stack([X[valid], Y[valid], Z[valid]])
        extent = np.column_stack([pts.min(axis=0), pts.max(axis=0)])
    else:
        extent = np.full((3, 2), np.nan)
    counts = np.bincount(codes, minlength=len(REASONS))
    limiting = {name: int(counts[k]) for k, name in enumerate(REASONS) if counts[k] or k == 0}
    home = design.home_pose
    levels = _default_z_levels(z, valid, float(home[2])) if asked is None else asked
    slices = _slices_from_grid(x, y, z, code, levels, float(home[1]))
    n_b = int(np.count_nonzero(bmask))
    return PositionWorkspace(orientation=ori, resolution=h, x=x, y=y, z=z, code=code,
                             volume=n_valid * h ** 3, volume_error=0.5 * n_b * h ** 3,
                             n_valid=n_valid, n_boundary=n_b, boundary=boundary, extent=extent,
                             limiting=limiting, slices=slices, limits=lim)


# ====================================================================== orientation

@dataclass(frozen=True)
class AxisRange:
    """Range of one rotation axis (the others held), about the base orientation.

    Attributes
    ----------
    axis: 'roll', 'pitch' or 'yaw'.
    lower, upper: offsets from the base orientation [rad] (lower ≤ 0 ≤ upper).
    lower_reason, upper_reason: constraint that ends the range at each side
        ('search_limit' if the search reached ``max_angle`` first).
    """

    axis: str
    lower: float
    upper: float
    lower_reason: str
    upper_reason: str

    @property
    def span(self) -> float:
        """upper − lower [rad]."""
        return self.upper - self.lower

    def to_json_dict(self) -> dict[str, Any]:
        """Plain-JSON form (radians, plus degrees for reading)."""
        return {"axis": self.axis, "lower_rad": self.lower, "upper_rad": self.upper,
                "lower_deg": math.degrees(self.lower), "upper_deg": math.degrees(self.upper),
                "lower_reason": self.lower_reason, "upper_reason": self.upper_reason}


@dataclass(frozen=True, eq=False)
class OrientationWorkspace:
    """Orientation workspace at a fixed position.

    Attributes
    ----------
    position: platform origin [m], (3,).
    orientation: base orientation the ranges are measured from [rad], (3,).
    ranges: roll, pitch and yaw ranges, each axis alone (:class:`AxisRange`).
    roll, pitch: axes of the roll–pitch map [rad] (offsets from the base).
    code: first violated constraint on the roll–pitch map, (n_roll, n_pitch)
        (yaw held at the base yaw).
    step: map spacing [rad]; tol: range end accuracy [rad].
    limits: the limits used.
    """

    position: Array
    orientation: Array
    ranges: dict[str, AxisRange]
    roll: Array
    pitch: Array
    code: NDArray[np.int64]
    step: float
    tol: float
    limits: WorkspaceLimits

    @property
    def map_area(self) -> float:
        """Area of the valid roll–pitch region [rad^2] (midpoint rule)."""
        return float(np.count_nonzero(self.code == 0)) * self.step ** 2

    def to_json_dict(self) -> dict[str, Any]:
        """Summary (the map goes to the NPZ file)."""
        return {
            "kind": "orientation",
            "position_m": self.position.tolist(),
            "orientation_rad": self.orientation.tolist(),
            "ranges": {k: v.to_json_dict() for k, v in self.ranges.items()},
            "roll_pitch_map_step_rad": self.step,
            "roll_pitch_valid_area_rad2": self.map_area,
            "range_tolerance_rad": self.tol,
            "limits": self.limits.to_json_dict(),
        }

    def arrays(self) -> dict[str, Array]:
        """Grids for an NPZ file."""
        return {"roll_rad": self.roll, "pitch_rad": self.pitch,
                "code": self.code.astype(np.int8)}


def _axis_end(design: PlatformDesign, lim: WorkspaceLimits, base: Array, axis: int,
              sign: float, step: float, max_angle: float, tol: float) -> tuple[float, str]:
    """Offset [rad] where the range along ``sign · axis`` ends, and why."""
    k = max(2, math.ceil(max_angle / step) + 1)
    angles = np.linspace(0.0, max_angle, k)
    poses = np.repeat(base[None, :], k, axis=0)
    poses[:, 3 + axis] += sign * angles
    res = check_pose(design, poses, lim)
    if res.all_valid:
        return sign * max_angle, "search_limit"
    j = int(np.argmax(~res.valid))
    lo, hi = float(angles[j - 1]), float(angles[j])
    reason = str(res.reasons[j])
    pose = base.copy()
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        pose[3 + axis] = base[3 + axis] + sign * mid
        chk = check_pose(design, pose, lim)
        if chk.all_valid:
            lo = mid
        else:
            hi = mid
            reason = str(chk.reasons)
    return sign * lo, reason


def orientation_workspace(design: PlatformDesign, *, position: ArrayLike | None = None,
                          orientation: ArrayLike = (0.0, 0.0, 0.0),
                          limits: WorkspaceLimits | None = None,
                          step: float = math.radians(0.5), tol: float = 1e-6,
                          max_angle: float = math.radians(85.0),
                          progress: bool = False) -> OrientationWorkspace:
    """Rotation ranges about ``orientation`` at ``position``, and a roll–pitch map.

    Each axis (roll, pitch, yaw) is turned alone, both ways, from the base
    orientation: it is scanned at ``step`` and the first invalid sample is
    bisected to ``tol`` [rad], so a range is the connected interval around 0
    (an island of valid angles beyond a gap is not counted).  The roll–pitch
    map (yaw at the base yaw) spans 1.25× the larger of the roll and pitch
    ranges each way (at most ``max_angle``) at ``step``.

    Parameters
    ----------
    position: platform origin [m], (3,); default the home position.
    orientation: base orientation [rad], (3,); must be valid at ``position``.
    step: scan / map spacing [rad] (default 0.5°).
    tol: range end accuracy [rad].
    max_angle: search limit each way [rad], < π/2 keeps pitch off gimbal lock.
    """
    lim = _limits_for(design, limits)
    pos = design.home_pose[:3] if position is None else np.asarray(position, dtype=np.float64)
    ori = np.asarray(orientation, dtype=np.float64)
    if pos.shape != (3,) or ori.shape != (3,) or not (np.all(np.isfinite(pos))
                                                      and np.all(np.isfinite(ori))):
        raise InputError(f"position (3,) [m] and orientation (3,) [rad] must be finite, got "
                         f"{position!r} and {orientation!r}")
    h = _check_resolution(step, "step", "rad")
    if not (math.isfinite(max_angle) and h <= max_angle <= math.pi):
        raise InputError(f"max_angle must be in [step, pi] rad, got {max_angle}")
    if not (math.isfinite(tol) and 0 < tol <= h):
        raise InputError(f"tol must be in (0, step] rad, got {tol}")
    base = np.concatenate([pos, ori])
    start = check_pose(design, base, lim)
    if not start.all_valid:
        raise UnreachablePoseError("the base pose of the orientation workspace is not valid: "
                                   + start.reason())
    ranges = {}
    for axis, name in enumerate(("roll", "pitch", "yaw")):
        lo, lo_r = _axis_end(design, lim, base, axis, -1.0, h, max_angle, tol)
        hi, hi_r = _axis_end(design, lim, base, axis, 1.0, h, max_angle, tol)
        ranges[name] = AxisRange(axis=name, lower=lo, upper=hi, lower_reason=lo_r,
                                 upper_reason=hi_r)
    # Map extent: 1.25× the largest roll/pitch range end (room to show what
    # limits it), on the scan step, capped at the search limit.
    reach = max(abs(ranges[a].lower) for a in ("roll", "pitch"))
    reach = max(reach, max(ranges[a].upper for a in ("roll", "pitch")))
    n = max(1, min(math.ceil(1.25 * reach / h), math.floor(max_angle / h + 1e-9)))
    grid = h * np.arange(-n, n + 1)
    Rr, Pp = np.meshgrid(grid, grid, indexing="ij")
    poses = np.repeat(base[None, None, :], grid.size, axis=0).repeat(grid.size, axis=1)
    poses[..., 3] += Rr
    poses[..., 4] += Pp
    codes, _ = _check_chunks(design, poses.reshape(-1, 6), lim, progress,
                             "orientation workspace")
    return OrientationWorkspace(position=pos, orientation=ori, ranges=ranges, roll=grid,
                                pitch=grid.copy(), code=codes.reshape(Rr.shape), step=h,
                                tol=tol, limits=lim)


# ====================================================================== forces

@dataclass(frozen=True, eq=False)
class ForceWorkspace:
    """Static leg forces over the constant-orientation position workspace.

    Attributes
    ----------
    orientation: fixed orientation [rad], (3,).
    resolution: grid spacing [m]; x, y, z: grid axes [m].
    code: first violated constraint per point (:data:`REASONS`).
    max_abs_force: max_i |F_i| per point [N], NaN where the pose is invalid.
    force_limit: the design's actuator limit [N].
    peak_force: largest max |F| over the valid points [N], at ``peak_pose``
        (6,) on leg ``peak_leg``.
    home_forces: the static forces at the home position and this orientation [N], (6,)
        (NaN if that pose is invalid).
    volume: valid volume [m^3]; over_limit_volume: valid volume where max |F|
        exceeds ``force_limit`` [m^3].
    payload: what was carried; include_legs: whether the legs' weight was included.
    slices: max |F| on x–y slices and an x–z slice (``PlaneSlice.value`` [N]).
    limits: the limits used.
    """

    orientation: Array
    resolution: float
    x: Array
    y: Array
    z: Array
    code: NDArray[np.int64]
    max_abs_force: Array
    force_limit: float
    peak_force: float
    peak_pose: Array
    peak_leg: int
    home_forces: Array
    volume: float
    over_limit_volume: float
    payload: Payload
    include_legs: bool
    slices: list[PlaneSlice]
    limits: WorkspaceLimits

    @property
    def over_limit(self) -> NDArray[np.bool_]:
        """Valid points where max |F| exceeds the actuator limit, (nx, ny, nz)."""
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(self.max_abs_force, nan=-1.0) > self.force_limit

    def to_json_dict(self) -> dict[str, Any]:
        """Summary (the grid goes to the NPZ file)."""
        return {
            "kind": "force",
            "orientation_rad": self.orientation.tolist(),
            "resolution_m": self.resolution,
            "grid_shape": list(self.code.shape),
            "payload": self.payload.to_json_dict(),
            "include_legs": self.include_legs,
            "force_limit_n": self.force_limit,
            "peak_force_n": self.peak_force,
            "peak_pose_m_rad": self.peak_pose.tolist(),
            "peak_leg": self.peak_leg,
            "home_forces_n": self.home_forces.tolist(),
            "volume_m3": self.volume,
            "over_limit_volume_m3": self.over_limit_volume,
            "slices": [s.to_json_dict() for s in self.slices],
            "limits": self.limits.to_json_dict(),
        }

    def arrays(self) -> dict[str, Array]:
        """Grids for an NPZ file."""
        out: dict[str, Array] = {"x_m": self.x, "y_m": self.y, "z_m": self.z,
                                 "code": self.code.astype(np.int8),
                                 "max_abs_force_n": self.max_abs_force}
        for k, s in enumerate(self.slices):
            assert s.value is not None
            out[f"slice{k}_{s.plane}_max_abs_force_n"] = s.value
        return out


def force_workspace(design: PlatformDesign, *, orientation: ArrayLike = (0.0, 0.0, 0.0),
                    payload: Payload | None = None, include_legs: bool = True,
                    limits: WorkspaceLimits | None = None, resolution: float = 0.01,
                    bounds: ArrayLike | None = None, z_levels: Sequence[float] | None = None,
                    progress: bool = False) -> ForceWorkspace:
    """Static leg forces (:func:`static_leg_forces`) over the position workspace.

    Parameters as :func:`position_workspace`, plus ``payload`` (default a 1 kg
    tool at the platform centre) and ``include_legs``.  Reports the max |F|
    map, its peak and where it exceeds ``design.actuator.force``.
    """
    lim = _limits_for(design, limits)
    pl = DEFAULT_PAYLOAD if payload is None else payload
    ori, x, y, z, poses = _position_grid(design, orientation, lim, resolution, bounds)
    asked = _slice_levels(z, z_levels, float(resolution))
    flat = poses.reshape(-1, 6)
    codes, _ = _check_chunks(design, flat, lim, progress, "force workspace (limits)")
    valid = codes == 0
    fmax = np.full(flat.shape[0], np.nan)
    leg_of = np.full(flat.shape[0], -1)
    idx = np.flatnonzero(valid)
    chunk = 250_000
    with _progress(idx.size, "force workspace (statics)", progress) as bar:
        for s in range(0, idx.size, chunk):
            sel = idx[s:s + chunk]
            F = np.abs(static_leg_forces(design, flat[sel], pl, include_legs=include_legs))
            fmax[sel] = np.max(F, axis=1)
            leg_of[sel] = np.argmax(F, axis=1)
            bar.update(sel.size)
    h = float(resolution)
    limit = design.actuator.force
    if idx.size:
        j = int(idx[np.nanargmax(fmax[idx])])
        peak, peak_pose, peak_leg = float(fmax[j]), flat[j].copy(), int(leg_of[j])
        over = int(np.count_nonzero(fmax[idx] > limit))
    else:
        peak, peak_pose, peak_leg, over = math.nan, np.full(6, np.nan), -1, 0
    home = np.concatenate([design.home_pose[:3], ori])
    home_f = static_leg_forces(design, home, pl, include_legs=include_legs) \
        if check_pose(design, home, lim).all_valid else np.full(6, np.nan)
    shape = poses.shape[:3]
    code = codes.reshape(shape)
    fgrid = fmax.reshape(shape)
    levels = _default_z_levels(z, code == 0, float(design.home_pose[2])) \
        if asked is None else asked
    slices = _slices_from_grid(x, y, z, code, levels, float(design.home_pose[1]), fgrid)
    return ForceWorkspace(orientation=ori, resolution=h, x=x, y=y, z=z, code=code,
                          max_abs_force=fgrid, force_limit=limit, peak_force=peak,
                          peak_pose=peak_pose, peak_leg=peak_leg, home_forces=home_f,
                          volume=idx.size * h ** 3, over_limit_volume=over * h ** 3,
                          payload=pl, include_legs=bool(include_legs), slices=slices,
                          limits=lim)


#: Signature of a leg-force model for :func:`force_envelope`:
#: ``(design, poses (..., 6), twists (..., 6), twist_dots (..., 6)) -> forces (..., 6)`` [N].
ForcesFn = Callable[[PlatformDesign, Array, Array, Array], Array]


@dataclass(frozen=True, eq=False)
class ForceEnvelope:
    """Leg forces along a trajectory and their per-leg range.

    Attributes
    ----------
    times: sample times [s], (T,).
    forces: leg forces [N], (T, 6); > 0 extends.
    minimum, maximum: per-leg extremes over time [N], (6,).
    peak_abs: max |F| over legs and time [N], on ``peak_leg`` at ``peak_time`` [s].
    force_limit: the actuator limit [N]; exceeds: whether ``peak_abs`` exceeds it.
    method: 'statics' or the name of the ``forces_fn`` used.
    usage: how the trajectory uses the pose limits (:class:`LimitUsage`).
    """

    times: Array
    forces: Array
    minimum: Array
    maximum: Array
    peak_abs: float
    peak_leg: int
    peak_time: float
    force_limit: float
    exceeds: bool
    method: str
    usage: LimitUsage

    def to_json_dict(self) -> dict[str, Any]:
        """Summary (the time series go to the NPZ file)."""
        return {"kind": "force_envelope", "method": self.method,
                "n_samples": int(self.times.size),
                "t_start_s": float(self.times[0]), "t_end_s": float(self.times[-1]),
                "minimum_n": self.minimum.tolist(), "maximum_n": self.maximum.tolist(),
                "peak_abs_n": self.peak_abs, "peak_leg": self.peak_leg,
                "peak_time_s": self.peak_time, "force_limit_n": self.force_limit,
                "exceeds_limit": self.exceeds, "usage": self.usage.to_json_dict()}


def force_envelope(design: PlatformDesign, times: ArrayLike, reference: Any, *,
                   payload: Payload | None = None, include_legs: bool = True,
                   forces_fn: ForcesFn | None = None,
                   limits: WorkspaceLimits | None = None) -> ForceEnvelope:
    """Leg forces along a trajectory: per-leg min/max over time.

    Parameters
    ----------
    times:
        Sample times [s], (T,), increasing.
    reference:
        Anything with ``sample(t) -> ReferenceSample`` (``stewart.trajectory``),
        or a ``ReferenceSample`` already evaluated at ``times``.
    payload, include_legs:
        For the default statics model (:func:`static_leg_forces`; twists ignored).
    forces_fn:
        Any leg-force model ``(design, poses, twists, twist_dots) -> forces``
        (:data:`ForcesFn`), e.g. full inverse dynamics; it then replaces the
        statics (``payload``/``include_legs`` are the caller's to pass in).

    Raises :class:`InputError` if the model returns the wrong shape or
    non-finite forces.
    """
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
        raise InputError(f"times must be a finite 1-D array [s], got shape {t.shape}")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise InputError("times must increase strictly")
    sample = reference.sample(t) if hasattr(reference, "sample") else reference
    try:
        poses = np.asarray(sample.pose, dtype=np.float64)
        twists = np.asarray(sample.twist, dtype=np.float64)
        twist_dots = np.asarray(sample.twist_dot, dtype=np.float64)
    except AttributeError as exc:
        raise InputError("reference must have sample(t) or be a ReferenceSample "
                         "(pose, twist, twist_dot)") from exc
    for name, arr in (("pose", poses), ("twist", twists), ("twist_dot", twist_dots)):
        if arr.shape != (t.size, 6):
            raise InputError(f"reference {name} must have shape ({t.size}, 6), got {arr.shape}")
    usage = limit_usage(design, poses, limits)
    if forces_fn is None:
        forces = static_leg_forces(design, poses, payload, include_legs=include_legs)
        method = "statics" + (" (platform, payload and legs)" if include_legs
                              else " (platform and payload)")
    else:
        forces = np.asarray(forces_fn(design, poses, twists, twist_dots), dtype=np.float64)
        method = getattr(forces_fn, "__name__", type(forces_fn).__name__)
        if forces.shape != (t.size, 6):
            raise InputError(f"forces_fn returned shape {forces.shape}, expected ({t.size}, 6)")
    if not np.all(np.isfinite(forces)):
        k = int(np.argmax(~np.all(np.isfinite(forces), axis=1)))
        raise InputError(f"leg forces are not finite at t = {t[k]:.4f} s (sample {k}); the "
                         "pose may be singular")
    a = np.abs(forces)
    k_peak, leg = (int(v) for v in np.unravel_index(int(np.argmax(a)), a.shape))
    peak = float(a[k_peak, leg])
    return ForceEnvelope(times=t, forces=forces, minimum=forces.min(axis=0),
                         maximum=forces.max(axis=0), peak_abs=peak, peak_leg=leg,
                         peak_time=float(t[k_peak]), force_limit=design.actuator.force,
                         exceeds=peak > design.actuator.force, method=method, usage=usage)
