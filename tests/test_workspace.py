"""Pose validity (check_pose and friends), statics, and the workspace maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart import ActuatorLimits, PlatformDesign, inverse_jacobian
from stewart.errors import InputError, UnreachablePoseError
from stewart.kinematics import leg_geometry
from stewart.rotations import euler_from_matrix, matrix_from_euler, skew
from stewart.trajectory import ReferenceSample, paper_reference
from stewart.workspace import (
    CONSTRAINTS,
    DEFAULT_SINGULARITY_THRESHOLD,
    NO_PAYLOAD,
    REASONS,
    SINGULARITY_FLOOR,
    Payload,
    WorkspaceLimits,
    bisect_to_valid,
    characteristic_length,
    check_pose,
    force_envelope,
    force_workspace,
    limit_usage,
    orientation_workspace,
    position_workspace,
    require_valid,
    static_leg_forces,
)

G = 9.81

# ====================================================================== oracles


def _point_segment(p: np.ndarray, a: np.ndarray, d: np.ndarray) -> float:
    t = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
    return float(np.linalg.norm(a + t * d - p))


def _segment_distance_oracle(a: np.ndarray, da: np.ndarray, b: np.ndarray,
                             db: np.ndarray) -> float:
    """Exact by enumeration: the interior stationary point (if inside the unit
    square) and the four end-point-to-segment distances."""
    cands = [_point_segment(a, b, db), _point_segment(a + da, b, db),
             _point_segment(b, a, da), _point_segment(b + db, a, da)]
    M = np.array([[da @ da, -da @ db], [-da @ db, db @ db]])
    rhs = np.array([-(a - b) @ da, (a - b) @ db])
    if abs(np.linalg.det(M)) > 1e-14:
        s, t = np.linalg.solve(M, rhs)
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append(float(np.linalg.norm(a + s * da - b - t * db)))
    return min(cands)


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    cos = np.sum(u * v, axis=-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _oracle(design: PlatformDesign, pose: np.ndarray, lim: WorkspaceLimits
            ) -> dict[str, tuple[float, int]]:
    """(margin, worst leg) of each constraint, computed with plain numpy."""
    g = leg_geometry(design, pose)
    n, L = g.directions, g.lengths
    out: dict[str, tuple[float, int]] = {}
    out["stroke_min"] = (float(L.min() - lim.stroke[0]), int(np.argmin(L)))
    out["stroke_max"] = (float(lim.stroke[1] - L.max()), int(np.argmax(L)))
    ab = _angle(n, design.home_directions)
    out["base_cone"] = (float(lim.base_cone - ab.max()), int(np.argmax(ab)))
    ap = _angle(n @ g.R, design.home_directions_platform)
    out["platform_cone"] = (float(lim.platform_cone - ap.max()), int(np.argmax(ap)))
    best, pair = np.inf, (0, 1)
    for i in range(6):
        for j in range(i + 1, 6):
            dist = _segment_distance_oracle(design.base_joints[i], L[i] * n[i],
                                            design.base_joints[j], L[j] * n[j])
            if dist < best:
                best, pair = dist, (i, j)
    out["clearance"] = (best - lim.min_clearance, pair[0])
    A = inverse_jacobian(design, pose)
    A[:, 3:] /= characteristic_length(design)
    q = 6.0 / (np.linalg.norm(A) * np.linalg.norm(np.linalg.inv(A)))
    out["singularity"] = (float(q - lim.singularity_threshold), -1)
    return out


def _random_poses(design: PlatformDesign, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return design.home_pose + rng.uniform(-1, 1, (n, 6)) * [0.12, 0.12, 0.1, 0.6, 0.6, 1.2]


# ====================================================================== limits


def test_default_limits_are_the_designs(paper: PlatformDesign) -> None:
    lim = WorkspaceLimits.from_design(paper)
    assert lim.stroke == paper.stroke
    assert lim.base_cone == paper.joint_limits.base_cone
    assert lim.platform_cone == paper.joint_limits.platform_cone
    assert lim.min_clearance == paper.leg_diameter
    assert lim.singularity_threshold == DEFAULT_SINGULARITY_THRESHOLD
    assert lim.position_box is None and lim.max_tilt is None
    assert set(lim.active) == set(CONSTRAINTS) - {"position_box", "tilt"}
    assert check_pose(paper, paper.home_pose).limits == lim


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"stroke": (0.25, 0.47)}, r"stroke \(0.25, 0.47\) m is not inside the design's stroke "
                                   r"\(0.26, 0.48\) m; a user limit may only narrow it"),
        ({"stroke": (0.27, 0.49)}, r"is not inside the design's stroke"),
        ({"base_cone": math.radians(26)}, r"base_cone 26.0000 deg exceeds the design's "
                                          r"25.0000 deg"),
        ({"platform_cone": math.radians(45)}, r"platform_cone 45.0000 deg exceeds"),
        ({"min_clearance": 0.02}, r"min_clearance 20 mm is below the design's leg diameter "
                                  r"30 mm; legs would collide"),
        ({"singularity_threshold": SINGULARITY_FLOOR / 2},
         r"singularity_threshold must be in \[0.01, 1\), got 0.005"),
        ({"singularity_threshold": 1.0}, r"singularity_threshold must be in"),
        ({"stroke": (0.3, 0.3)}, r"stroke must satisfy 0 < l_min < l_max"),
        ({"base_cone": -0.1}, r"base_cone must be in \(0, pi/2\] rad"),
        ({"min_clearance": math.nan}, r"min_clearance must be finite \[m\]"),
        ({"position_box": ((0, 1), (0, 1))}, r"position_box needs 3 axes, got 2"),
        ({"position_box": ((0, 1), (1, 0), (0, 1))}, r"position_box y range must be finite "
                                                     r"with lo < hi"),
        ({"position_box": "big"}, r"position_box must be \(\(x_lo, x_hi\)"),
        ({"max_tilt": 0.0}, r"max_tilt must be in \(0, pi\] rad"),
        ({"wheels": 4}, r"unknown WorkspaceLimits field\(s\) \['wheels'\]"),
    ],
)
def test_user_limits_never_exceed_the_designs(paper: PlatformDesign, overrides: dict,
                                              match: str) -> None:
    with pytest.raises(InputError, match=match):
        WorkspaceLimits.from_design(paper, **overrides)


def test_limits_built_directly_are_checked_against_the_design(paper: PlatformDesign) -> None:
    loose = WorkspaceLimits(stroke=(0.2, 0.5), base_cone=0.4, platform_cone=0.6,
                            min_clearance=0.03)
    with pytest.raises(InputError, match=r"not inside the design's stroke"):
        check_pose(paper, paper.home_pose, loose)
    with pytest.raises(InputError, match=r"limits must be a WorkspaceLimits, got dict"):
        check_pose(paper, paper.home_pose, {"stroke": (0.3, 0.4)})  # type: ignore[arg-type]


def test_tighter_limits_only_shrink_the_valid_set(paper: PlatformDesign) -> None:
    poses = _random_poses(paper, 4000, seed=1)
    tight = WorkspaceLimits.from_design(paper, stroke=(0.28, 0.45), base_cone=0.35,
                                        platform_cone=0.5, min_clearance=0.035,
                                        singularity_threshold=0.2)
    v_default = check_pose(paper, poses).valid
    v_tight = check_pose(paper, poses, tight).valid
    assert np.all(v_default[v_tight])
    assert np.count_nonzero(v_tight) < np.count_nonzero(v_default)


# ====================================================================== margins


@pytest.mark.parametrize("which", ["paper", "general_design"])
def test_margins_match_independent_numpy(which: str, request: pytest.FixtureRequest) -> None:
    design = request.getfixturevalue(which)
    poses = _random_poses(design, 150, seed=2)
    res = check_pose(design, poses)
    for k, pose in enumerate(poses):
        want = _oracle(design, pose, res.limits)
        for name, (margin, leg) in want.items():
            assert res.margins[name][k] == pytest.approx(margin, abs=1e-9), name
            if name != "singularity":
                # ties are possible only by symmetry; these random poses have none
                assert res.constraint_legs[name][k] == leg, name
        first = next((n for n in CONSTRAINTS if n in want and want[n][0] < 0), "ok")
        assert res.reasons[k] == first


def test_singularity_measure_bounds_the_2norm_condition(paper: PlatformDesign) -> None:
    poses = _random_poses(paper, 200, seed=3)
    q = check_pose(paper, poses).margins["singularity"] + DEFAULT_SINGULARITY_THRESHOLD
    A = inverse_jacobian(paper, poses)
    A[..., 3:] /= characteristic_length(paper)
    s = np.linalg.svd(A, compute_uv=False)
    inv_cond = s[:, -1] / s[:, 0]
    assert np.all(inv_cond <= q * (1 + 1e-12))
    assert np.all(q <= 6 * inv_cond * (1 + 1e-12))
    assert characteristic_length(paper) == pytest.approx(0.10, abs=1e-15)


def test_clearance_kernel_handles_parallel_and_crossing_segments() -> None:
    from stewart.workspace import _segment_distance

    rng = np.random.default_rng(4)
    cases = [
        # parallel, overlapping and not
        (np.zeros(3), np.array([1.0, 0, 0]), np.array([0.3, 0.2, 0]), np.array([1.0, 0, 0])),
        (np.zeros(3), np.array([1.0, 0, 0]), np.array([1.5, 0.2, 0]), np.array([1.0, 0, 0])),
        # crossing (distance 0) and skew
        (np.zeros(3), np.array([1.0, 1, 0]), np.array([0, 1.0, 0]), np.array([1.0, -1, 0])),
        (np.zeros(3), np.array([1.0, 0, 0]), np.array([0.5, -1, 0.3]), np.array([0, 2.0, 0])),
    ]
    cases += [tuple(rng.normal(size=(4, 3))) for _ in range(300)]
    for a, da, b, db in cases:
        assert _segment_distance(a, da, b, db) == pytest.approx(
            _segment_distance_oracle(a, da, b, db), abs=1e-12)


def _boundary(design: PlatformDesign, lim: WorkspaceLimits, start: np.ndarray,
              direction: np.ndarray, name: str, s_max: float) -> float:
    """Path parameter where the margin of ``name`` changes sign (bisection)."""
    def margin(s: float) -> float:
        return float(check_pose(design, start + s * direction, lim).margins[name])

    lo, hi = 0.0, s_max
    assert margin(lo) > 0 > margin(hi), f"{name} does not change sign on the path"
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


E = np.eye(6)
# (constraint, limits overrides, design fixture, start offset from home, direction, s_max,
#  pattern of the message just outside)
BOUNDARY_CASES = [
    ("stroke_max", {}, "general_design", np.zeros(6), E[2], 0.2,
     r"leg \d length 0.4800 m exceeds the stroke maximum 0.4800 m by 0.00 mm; lower the "
     r"platform"),
    ("stroke_min", {}, "general_design", np.zeros(6), -E[2], 0.2,
     r"leg \d length 0.2600 m is below the stroke minimum 0.2600 m"),
    ("base_cone", {}, "general_design", np.zeros(6), E[0], 0.3,
     r"leg \d base joint angle 25.00 deg from its home direction exceeds the cone limit "
     r"25.00 deg; reduce the horizontal offset"),
    ("platform_cone", {}, "general_design", np.zeros(6), E[3], 1.0,
     r"leg \d platform joint angle 40.00 deg .* exceeds the cone limit 40.00 deg; reduce the "
     r"rotation"),
    ("singularity", {}, "paper", np.array([0.002, -0.001, 0, 0, 0, 0]), E[5], 1.55,
     r"too close to a singularity: measure q = 0.1000 is below the threshold 0.1000"),
    ("clearance", {"min_clearance": 0.042}, "paper", np.array([0.003, 0.002, 0, 0, 0, 0]),
     E[3], 0.6, r"legs \d and \d centrelines are 42.00 mm apart, less than the minimum "
                r"clearance 42.00 mm"),
    ("position_box", {"position_box": ((-0.05, 0.04), (-0.05, 0.05), (0.2, 0.4))}, "paper",
     np.zeros(6), E[0], 0.1, r"x is 0.00 mm outside the position box \[-50.00, 40.00\] mm"),
    ("tilt", {"max_tilt": math.radians(12.0)}, "paper", np.zeros(6), E[4] + 0.5 * E[3], 0.5,
     r"platform tilt 12.00 deg exceeds the maximum 12.00 deg; reduce roll and pitch"),
]


@pytest.mark.parametrize(("name", "overrides", "which", "offset", "direction", "s_max",
                          "message"), BOUNDARY_CASES, ids=[c[0] for c in BOUNDARY_CASES])
def test_each_limit_just_inside_passes_just_outside_fails(
        name: str, overrides: dict, which: str, offset: np.ndarray, direction: np.ndarray,
        s_max: float, message: str, request: pytest.FixtureRequest) -> None:
    design = request.getfixturevalue(which)
    lim = WorkspaceLimits.from_design(design, **overrides)
    start = design.home_pose + offset
    s_star = _boundary(design, lim, start, direction, name, s_max)
    delta = 1e-7
    inside = check_pose(design, start + (s_star - delta) * direction, lim)
    outside_pose = start + (s_star + delta) * direction
    outside = check_pose(design, outside_pose, lim)
    assert inside.all_valid, inside.reason()
    assert not outside.all_valid
    assert outside.reasons == name and outside.code == REASONS.index(name)
    if name in ("position_box", "tilt", "singularity"):
        assert outside.leg == -1
    else:
        assert outside.leg == _oracle(design, outside_pose, lim)[name][1]
    if name == "clearance":
        assert outside.other_leg > outside.leg
    assert outside.reason() == outside.reason(0)
    import re

    assert re.search(message, outside.reason()), outside.reason()
    # the margin is continuous through the limit and changes sign there
    s = s_star + np.linspace(-1e-3, 1e-3, 201) * s_max
    m = check_pose(design, start + s[:, None] * direction, lim).margins[name]
    assert np.all(m[s < s_star] > 0) and np.all(m[s > s_star] < 0)
    steps = np.abs(np.diff(m))
    assert steps.max() < 20 * np.median(steps) + 1e-12  # no jumps


def test_require_valid_raises_with_the_reason(general_design: PlatformDesign) -> None:
    ok = require_valid(general_design, general_design.home_pose)
    np.testing.assert_array_equal(ok, general_design.home_pose)
    high = general_design.home_pose + [0, 0, 0.2, 0, 0, 0]
    with pytest.raises(UnreachablePoseError, match=r"pose: leg \d length 0.5\d+ m exceeds the "
                                                   r"stroke maximum 0.4800 m"):
        require_valid(general_design, high)
    with pytest.raises(UnreachablePoseError, match=r"pose 1: .*\(1 of 2 poses invalid\)"):
        require_valid(general_design, np.stack([general_design.home_pose, high]))


def test_non_finite_poses_are_invalid_and_never_raise(paper: PlatformDesign) -> None:
    poses = np.tile(paper.home_pose, (4, 1))
    poses[1, 2] = np.nan
    poses[3, 5] = np.inf
    res = check_pose(paper, poses)
    assert res.valid.tolist() == [True, False, True, False]
    assert res.reasons.tolist() == ["ok", "non_finite", "ok", "non_finite"]
    assert np.isnan(res.margins["stroke_min"][1]) and res.leg[1] == -1
    assert "is not finite" in res.reason(1) and "2 of 4 poses invalid" in res.reason(1)
    assert res.reason(0).startswith("pose 0 is valid; margins: stroke_min")
    single = check_pose(paper, [np.nan] * 6)
    assert single.valid.shape == () and not single.valid
    with pytest.raises(UnreachablePoseError, match=r"not finite"):
        require_valid(paper, [0, 0, np.nan, 0, 0, 0])
    with pytest.raises(InputError, match=r"pose must have shape \(\.\.\., 6\)"):
        check_pose(paper, np.zeros((3, 5)))


def test_check_pose_shapes(paper: PlatformDesign) -> None:
    poses = _random_poses(paper, 12, seed=5).reshape(3, 4, 6)
    res = check_pose(paper, poses)
    assert res.valid.shape == res.code.shape == res.leg.shape == (3, 4)
    assert all(m.shape == (3, 4) for m in res.margins.values())
    flat = check_pose(paper, poses.reshape(-1, 6))
    np.testing.assert_array_equal(res.code.ravel(), flat.code)
    k = int(np.flatnonzero(~flat.valid)[0])
    assert res.reason(tuple(int(v) for v in np.unravel_index(k, (3, 4)))) == flat.reason(k)
    with pytest.raises(InputError, match=r"index 12 is outside the batch of 12 pose"):
        res.reason(12)
    assert res.min_margin("stroke_min") == pytest.approx(float(np.min(flat._margins[:, 0])))
    with pytest.raises(InputError, match=r"constraint 'tilt' is not checked"):
        res.min_margin("tilt")


# ====================================================================== bisect_to_valid


def test_bisect_to_valid_clamps_on_the_segment(general_design: PlatformDesign) -> None:
    d = general_design
    start = d.home_pose.copy()
    target = start + [0.05, -0.03, 0.25, 0.3, -0.2, 0.4]  # far outside
    out = bisect_to_valid(d, start, target, tol=1e-6)
    assert check_pose(d, out).all_valid
    delta = target - start
    s = float((out - start) @ delta / (delta @ delta))
    np.testing.assert_allclose(out, start + s * delta, atol=1e-15)  # on the segment
    assert 0 < s < 1
    # the last valid pose: a little further along is invalid
    length = max(np.linalg.norm(delta[:3]), 0.1 * np.linalg.norm(delta[3:]))
    nxt = start + (s + 3e-6 / length) * delta
    assert not check_pose(d, nxt).all_valid
    # and the whole stretch before it is valid
    assert check_pose(d, start + np.linspace(0, s, 500)[:, None] * delta).all_valid


def test_bisect_to_valid_edge_cases(paper: PlatformDesign) -> None:
    home = paper.home_pose
    near = home + [0.01, 0, 0.01, 0.05, 0, 0]
    np.testing.assert_array_equal(bisect_to_valid(paper, home, near), near)
    np.testing.assert_array_equal(bisect_to_valid(paper, home, [np.nan] * 6), home)
    bad_start = home + [0, 0, 0.3, 0, 0, 0]
    with pytest.raises(UnreachablePoseError, match=r"needs a valid start .*stroke maximum"):
        bisect_to_valid(paper, bad_start, home)
    with pytest.raises(InputError, match=r"need 0 < tol <= max_step"):
        bisect_to_valid(paper, home, near, tol=0.0)
    with pytest.raises(InputError, match=r"target must be one pose \(6,\)"):
        bisect_to_valid(paper, home, np.zeros((2, 6)))
    # an invalid stretch in the middle of the segment is not jumped over
    through = home + [0.0, 0.0, 0.0, 0.0, 0.0, 2 * math.radians(90.0)]  # yaw 0 -> 180 deg
    out = bisect_to_valid(paper, home, through)
    assert math.degrees(out[5]) < 90.0


# ====================================================================== paper trajectory


def test_paper_trajectory_is_valid_on_the_default_design(paper: PlatformDesign) -> None:
    t = np.linspace(0.0, 10.0, 4001)
    poses = paper_reference(paper.home_pose).sample(t).pose
    assert check_pose(paper, poses).all_valid
    u = limit_usage(paper, poses)
    # docs/conventions.md: 0.270–0.458 m of the 0.26–0.48 m stroke, base joints ≤ 7°,
    # platform joints ≈ 35°, leg centrelines ≥ 41 mm apart
    assert u.leg_length_min == pytest.approx(0.270, abs=5e-4)
    assert u.leg_length_max == pytest.approx(0.458, abs=5e-4)
    assert math.degrees(u.base_cone_max) <= 7.0
    assert math.degrees(u.platform_cone_max) == pytest.approx(35.0, abs=0.5)
    assert 0.041 <= u.clearance_min <= 0.042
    assert u.n_invalid == 0 and u.first_reason is None
    assert "all valid" in u.summary()


# ====================================================================== statics


def test_static_forces_at_home_match_design_notes(paper: PlatformDesign) -> None:
    home = paper.home_pose
    np.testing.assert_allclose(static_leg_forces(paper, home, NO_PAYLOAD, include_legs=False),
                               5.061, atol=5e-4)  # docs/conventions.md: the platform alone
    np.testing.assert_allclose(static_leg_forces(paper, home, NO_PAYLOAD, include_legs=True),
                               12.706, atol=5e-4)  # docs/conventions.md: platform and legs
    # a 1 kg tool at the centre adds 1/3 of the platform's share
    np.testing.assert_allclose(static_leg_forces(paper, home, include_legs=False),
                               5.061 * 4 / 3, atol=5e-4)


def _leg_frame_oracle(frame: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Leg orientation a U-joint allows: first axis a = F e_x fixed, second
    axis ⟂ a and n, z = n (constructed geometrically, no hinge angles)."""
    a = frame[:, 0]
    y = np.cross(n, a)
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, n), y, n])


def _potential(design: PlatformDesign, pose: np.ndarray, payload: Payload) -> float:
    g = design.gravity
    geo = leg_geometry(design, pose)
    V = -(design.platform.mass * g @ (pose[:3] + geo.R @ design.platform.com))
    V -= payload.mass * g @ (pose[:3] + geo.R @ payload.com)
    for i in range(6):
        RL = _leg_frame_oracle(design.leg_frames[i], geo.directions[i])
        tip = pose[:3] + geo.r[i]
        V -= design.lower_leg.mass * g @ (design.base_joints[i] + RL @ design.lower_leg.com)
        V -= design.upper_leg.mass * g @ (tip + RL @ design.upper_leg.com)
    return float(V)


def _step(pose: np.ndarray, twist: np.ndarray, eps: float) -> np.ndarray:
    w = twist[3:] * eps
    angle = np.linalg.norm(w)
    R = matrix_from_euler(pose[3:])
    if angle > 0:
        K = skew(w / angle)
        R = (np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K) @ R
    return np.concatenate([pose[:3] + eps * twist[:3], euler_from_matrix(R)])


def test_static_forces_obey_virtual_work_on_a_general_design(
        general_design: PlatformDesign) -> None:
    # Quasi-static power balance: Σ F_i l̇_i + w·twist = dV/dt for every twist,
    # V the potential energy of platform, payload and both parts of every leg.
    d = general_design
    payload = Payload(mass=0.7, com=[0.01, -0.02, 0.04], wrench=[1.0, -2.0, 0.5, 0.1, 0.2, -0.3])
    rng = np.random.default_rng(6)
    h = 1e-6
    for _ in range(8):
        pose = d.home_pose + rng.uniform(-1, 1, 6) * [0.04, 0.04, 0.04, 0.3, 0.3, 0.4]
        F = static_leg_forces(d, pose, payload, include_legs=True)
        J = inverse_jacobian(d, pose)
        for k in range(6):
            twist = np.eye(6)[k]
            dV = (_potential(d, _step(pose, twist, h), payload)
                  - _potential(d, _step(pose, twist, -h), payload)) / (2 * h)
            assert F @ (J @ twist) + payload.wrench @ twist == pytest.approx(dV, abs=1e-8)


def test_static_forces_without_legs_are_the_direct_solve(general_design: PlatformDesign) -> None:
    d = general_design
    payload = Payload(mass=1.5, com=[0.02, 0.0, 0.05], wrench=[0.0, 3.0, -1.0, 0.2, 0.0, 0.1])
    poses = _random_poses(d, 20, seed=7) * 0.3 + d.home_pose * 0.7
    F = static_leg_forces(d, poses, payload, include_legs=False)
    for pose, f in zip(poses, F, strict=True):
        R = matrix_from_euler(pose[3:])
        m = d.platform.mass + payload.mass
        com = R @ ((d.platform.mass * d.platform.com + payload.mass * payload.com) / m)
        weight = m * d.gravity
        load = np.concatenate([weight, np.cross(com, weight)]) + payload.wrench
        np.testing.assert_allclose(f, np.linalg.solve(inverse_jacobian(d, pose).T, -load),
                                   atol=1e-9)
    assert F.shape == (20, 6)


def test_payload_validation() -> None:
    with pytest.raises(InputError, match=r"Payload.mass must be finite and >= 0 kg"):
        Payload(mass=-1.0)
    with pytest.raises(InputError, match=r"Payload.com must be finite with shape \(3,\)"):
        Payload(com=[0, 0])
    with pytest.raises(InputError, match=r"Payload.wrench must be finite with shape \(6,\)"):
        Payload(wrench=[0, 0, 0, 0, 0, np.nan])


# ====================================================================== maps


def test_position_volume_converges_with_resolution(paper: PlatformDesign) -> None:
    coarse = position_workspace(paper, resolution=0.02)
    mid = position_workspace(paper, resolution=0.01)
    fine = position_workspace(paper, resolution=0.005)
    assert abs(coarse.volume - fine.volume) <= coarse.volume_error
    assert abs(mid.volume - fine.volume) <= mid.volume_error
    assert fine.volume_error < mid.volume_error < coarse.volume_error
    assert mid.volume_error == pytest.approx(coarse.volume_error / 2, rel=0.2)
    assert fine.n_valid * fine.resolution ** 3 == pytest.approx(fine.volume)
    # the home position is on the grid and valid
    i, j, k = (int(np.argmin(np.abs(ax - paper.home_pose[a])))
               for a, ax in enumerate((fine.x, fine.y, fine.z)))
    assert fine.code[i, j, k] == 0 and fine.z[k] == pytest.approx(0.3, abs=1e-15)


def test_position_volume_of_a_box_limit_is_the_box(paper: PlatformDesign) -> None:
    box = ((-0.0213, 0.0187), (-0.0151, 0.0149), (0.2902, 0.3101))
    lim = WorkspaceLimits.from_design(paper, position_box=box)
    ws = position_workspace(paper, limits=lim, resolution=0.002)
    exact = np.prod([b - a for a, b in box])
    assert abs(ws.volume - exact) <= ws.volume_error
    assert ws.limiting == {"ok": ws.n_valid, "position_box": int(ws.code.size - ws.n_valid)}


def test_position_slices_and_boundary_agree_with_check_pose(paper: PlatformDesign) -> None:
    ws = position_workspace(paper, orientation=(0.1, 0.0, 0.05), resolution=0.01)
    assert len(ws.slices) == 6 and ws.slices[-1].plane == "xz"
    for s in ws.slices:
        U, V = np.meshgrid(s.u, s.v, indexing="ij")
        poses = np.zeros(U.shape + (6,))
        poses[..., 3:] = ws.orientation
        if s.plane == "xy":
            poses[..., 0], poses[..., 1], poses[..., 2] = U, V, s.level
        else:
            poses[..., 0], poses[..., 1], poses[..., 2] = U, s.level, V
        np.testing.assert_array_equal(s.code, check_pose(paper, poses).code)
    # boundary cells are valid and touch an invalid neighbour
    idx = np.argwhere(ws.code == 0)
    assert ws.boundary.shape == (ws.n_boundary, 3)
    pts = np.concatenate([ws.boundary, np.broadcast_to(ws.orientation, (ws.n_boundary, 3))],
                         axis=1)
    assert check_pose(paper, pts).all_valid
    h = ws.resolution
    shifted = [pts + np.concatenate([sgn * h * np.eye(3)[a], np.zeros(3)])
               for a in range(3) for sgn in (-1, 1)]
    neighbour_valid = np.stack([check_pose(paper, p).valid for p in shifted])
    assert np.all(~np.all(neighbour_valid, axis=0))
    assert idx.shape[0] == ws.n_valid
    js = ws.to_json_dict()
    assert js["volume_m3"] == ws.volume and js["grid_shape"] == list(ws.code.shape)


def test_position_workspace_errors(paper: PlatformDesign) -> None:
    with pytest.raises(InputError, match=r"resolution must be > 0 m"):
        position_workspace(paper, resolution=0.0)
    with pytest.raises(InputError, match=r"bounds must be finite"):
        position_workspace(paper, bounds=((0, 1), (0, 1), (1, 0)))
    # the memory budget (stewart.memory) refuses a grid that would not fit, up front
    with pytest.raises(InputError, match=r"would need about .* GiB of memory, more than the "
                                         r"budget"):
        position_workspace(paper, resolution=1e-4)
    with pytest.raises(InputError, match=r"orientation must be finite"):
        position_workspace(paper, orientation=(0, np.nan, 0))
    lim = WorkspaceLimits.from_design(paper, position_box=((1.0, 1.1), (1.0, 1.1), (1.0, 1.1)))
    with pytest.raises(UnreachablePoseError, match=r"no position can be reached"):
        position_workspace(paper, limits=lim)


def test_a_position_grid_over_budget_is_refused_before_its_axes_are_allocated(
        paper: PlatformDesign) -> None:
    """The budget is checked from the point count alone: at 4e-8 m each axis of
    the default box would hold ~10⁷ points (~80 MB), at 1e-9 m GBs."""
    import tracemalloc

    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=r"more than the budget"):
            position_workspace(paper, resolution=4e-8)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8e6, f"{peak / 1e6:.0f} MB allocated before the refusal"


def test_orientation_ranges(paper: PlatformDesign) -> None:
    ow = orientation_workspace(paper, step=math.radians(1.0), tol=1e-7)
    base = np.concatenate([paper.home_pose[:3], np.zeros(3)])
    for axis, name in enumerate(("roll", "pitch", "yaw")):
        rng = ow.ranges[name]
        for end, reason, sgn in ((rng.lower, rng.lower_reason, -1), (rng.upper, rng.upper_reason,
                                                                      1)):
            pose = base.copy()
            pose[3 + axis] = end
            assert check_pose(paper, pose).all_valid
            pose[3 + axis] = end + sgn * 1e-6
            out = check_pose(paper, pose)
            assert not out.all_valid and out.reasons == reason
    # the layout is mirror-symmetric about the x–z plane: roll (and yaw) ranges are symmetric
    assert ow.ranges["roll"].lower == pytest.approx(-ow.ranges["roll"].upper, abs=1e-6)
    assert ow.ranges["yaw"].lower == pytest.approx(-ow.ranges["yaw"].upper, abs=1e-6)
    assert ow.ranges["roll"].upper_reason == "platform_cone"
    assert ow.ranges["yaw"].upper_reason == "singularity"
    # the paper's ±30° roll fits
    assert ow.ranges["roll"].upper > math.radians(30)
    # map: the axes' valid stretches agree with the ranges
    j0 = int(np.argmin(np.abs(ow.pitch)))
    valid_roll = ow.roll[ow.code[:, j0] == 0]
    assert valid_roll.min() >= ow.ranges["roll"].lower - 1e-12
    assert valid_roll.max() <= ow.ranges["roll"].upper + 1e-12
    assert ow.to_json_dict()["ranges"]["roll"]["upper_deg"] == pytest.approx(
        math.degrees(ow.ranges["roll"].upper))


def test_orientation_workspace_errors(paper: PlatformDesign) -> None:
    with pytest.raises(UnreachablePoseError, match=r"base pose of the orientation workspace is "
                                                   r"not valid: .*stroke maximum"):
        orientation_workspace(paper, position=[0, 0, 0.6])
    with pytest.raises(InputError, match=r"step must be > 0 rad"):
        orientation_workspace(paper, step=-0.1)
    with pytest.raises(InputError, match=r"tol must be in \(0, step\]"):
        orientation_workspace(paper, tol=1.0)


def test_force_map_peak_equals_a_direct_statics_solve(paper: PlatformDesign) -> None:
    design = paper.replace(actuator=ActuatorLimits(force=30.0))
    fw = force_workspace(design, resolution=0.02, include_legs=False)
    X, Y, Z = np.meshgrid(fw.x, fw.y, fw.z, indexing="ij")
    poses = np.stack([X, Y, Z] + [np.zeros_like(X)] * 3, axis=-1)[fw.code == 0]
    J = inverse_jacobian(design, poses)
    m = design.platform.mass + 1.0
    W = np.array([0.0, 0.0, m * G, 0.0, 0.0, 0.0])
    F = np.linalg.solve(np.swapaxes(J, -1, -2), np.broadcast_to(W, (len(poses), 6))[..., None])
    fmax = np.abs(F[..., 0]).max(axis=1)
    assert fw.peak_force == pytest.approx(fmax.max(), rel=1e-10)
    np.testing.assert_allclose(np.sort(fw.max_abs_force[fw.code == 0]), np.sort(fmax),
                               rtol=1e-10)
    assert np.all(np.isnan(fw.max_abs_force[fw.code != 0]))
    Jp = inverse_jacobian(design, fw.peak_pose)
    assert np.abs(np.linalg.solve(Jp.T, W)).max() == pytest.approx(fw.peak_force, rel=1e-10)
    over = int(np.count_nonzero(fmax > 30.0))
    assert 0 < over < len(poses)
    assert fw.over_limit_volume == pytest.approx(over * 0.02 ** 3)
    assert int(np.count_nonzero(fw.over_limit)) == over
    np.testing.assert_allclose(fw.home_forces, 5.061 * 4 / 3, atol=5e-4)
    assert fw.to_json_dict()["peak_force_n"] == fw.peak_force


def test_force_envelope_statics_and_forces_fn(paper: PlatformDesign) -> None:
    ref = paper_reference(paper.home_pose)
    t = np.linspace(0.0, 4.0, 401)
    env = force_envelope(paper, t, ref)
    direct = static_leg_forces(paper, ref.sample(t).pose)
    np.testing.assert_allclose(env.forces, direct, atol=0)
    np.testing.assert_allclose(env.minimum, direct.min(axis=0))
    np.testing.assert_allclose(env.maximum, direct.max(axis=0))
    assert env.peak_abs == pytest.approx(np.abs(direct).max())
    assert abs(direct[np.argmin(np.abs(t - env.peak_time)), env.peak_leg]) == env.peak_abs
    assert not env.exceeds and env.method.startswith("statics")
    assert env.usage.n_invalid == 0
    seen: dict[str, tuple] = {}

    def doubled(design: PlatformDesign, poses: np.ndarray, twists: np.ndarray,
                twist_dots: np.ndarray) -> np.ndarray:
        seen["shapes"] = (poses.shape, twists.shape, twist_dots.shape)
        return 2 * static_leg_forces(design, poses) + twists[:, :1]

    env2 = force_envelope(paper, t, ref, forces_fn=doubled)
    assert seen["shapes"] == ((401, 6),) * 3 and env2.method == "doubled"
    s = ref.sample(t)
    np.testing.assert_allclose(env2.forces, 2 * direct + s.twist[:, :1])
    # a precomputed ReferenceSample works too
    env3 = force_envelope(paper, t, ReferenceSample(pose=s.pose, twist=s.twist,
                                                    twist_dot=s.twist_dot))
    np.testing.assert_array_equal(env3.forces, env.forces)


def test_force_envelope_errors(paper: PlatformDesign) -> None:
    ref = paper_reference(paper.home_pose)
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(InputError, match=r"forces_fn returned shape \(11, 5\)"):
        force_envelope(paper, t, ref, forces_fn=lambda d, p, v, a: np.zeros((11, 5)))
    with pytest.raises(InputError, match=r"leg forces are not finite at t = 0.0000 s"):
        force_envelope(paper, t, ref, forces_fn=lambda d, p, v, a: np.full((11, 6), np.nan))
    with pytest.raises(InputError, match=r"times must increase strictly"):
        force_envelope(paper, t[::-1], ref)
    with pytest.raises(InputError, match=r"reference must have sample\(t\) or be a "
                                         r"ReferenceSample"):
        force_envelope(paper, t, object())


def test_limit_usage_errors_and_non_finite(paper: PlatformDesign) -> None:
    with pytest.raises(InputError, match=r"at least one finite pose"):
        limit_usage(paper, [np.nan] * 6)
    poses = np.stack([paper.home_pose, [np.nan] * 6])
    u = limit_usage(paper, poses)
    assert u.n_invalid == 1 and u.leg_length_max == pytest.approx(paper.home_lengths[0])


def test_default_limits_are_built_once_per_design(paper: PlatformDesign) -> None:
    # the supervisor calls check_pose per sample: the default limits are cached
    a = check_pose(paper, paper.home_pose)
    b = check_pose(paper, paper.home_pose)
    assert a.limits is b.limits and a.all_valid
    other = paper.replace(leg_diameter=0.035)
    assert check_pose(other, other.home_pose).limits.min_clearance == 0.035


def test_statics_agree_with_the_inverse_dynamics_at_rest(paper: PlatformDesign,
                                                         general_design: PlatformDesign) -> None:
    # stewart.dynamics is written independently (Newton–Euler of the two-part
    # legs); at zero velocity and acceleration it must give the same forces
    from stewart.dynamics import inverse_dynamics

    wrench = np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3])
    for d in (paper, general_design):
        poses = d.home_pose + np.random.default_rng(8).uniform(-1, 1, (6, 6)) * [
            0.04, 0.04, 0.04, 0.3, 0.3, 0.4]
        want = inverse_dynamics(d, poses, np.zeros(6), np.zeros(6), wrench=wrench)
        got = static_leg_forces(d, poses, Payload(mass=0.0, wrench=wrench))
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_slice_levels_outside_the_grid_are_errors_not_clamped(paper: PlatformDesign) -> None:
    # before: a level 1 m up was snapped silently to the grid's top slice
    with pytest.raises(InputError, match=r"z level 1000\.000 mm is outside the workspace grid's "
                                         r"z range \[\d+\.\d+, \d+\.\d+\] mm"):
        position_workspace(paper, resolution=0.02, z_levels=[1.0])
    with pytest.raises(InputError, match=r"z level nan mm is outside"):
        force_workspace(paper, resolution=0.02, z_levels=[math.nan])
    inside = position_workspace(paper, resolution=0.02, z_levels=[float(paper.home_pose[2])])
    assert inside.slices[0].level == pytest.approx(paper.home_pose[2], abs=0.01)
