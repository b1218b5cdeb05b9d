"""Inverse/forward kinematics, the inverse Jacobian (eq. 7), leg rates and accelerations."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from stewart import (
    PlatformDesign,
    forward_kinematics,
    inverse_jacobian,
    inverse_kinematics,
    leg_accelerations,
    leg_rates,
)
from stewart.errors import ConvergenceError, InputError
from stewart.kinematics import as_pose_array, leg_geometry
from stewart.rotations import (
    euler_from_matrix,
    geodesic_angle,
    matrix_from_euler,
    omega_dot_from_euler,
    omega_from_euler_rates,
    skew,
)


def _ik_numpy(design: PlatformDesign, pose: np.ndarray) -> np.ndarray:
    """Independent IK: l_i = ‖x + R p_i − b_i‖ with numpy."""
    R = matrix_from_euler(pose[3:])
    return np.linalg.norm(pose[:3] + design.platform_joints @ R.T - design.base_joints, axis=1)


def _rotate(pose: np.ndarray, omega: np.ndarray, eps: float) -> np.ndarray:
    """The pose after turning by ``eps · omega`` (base frame) and no translation."""
    angle = eps * np.linalg.norm(omega)
    R = matrix_from_euler(pose[3:])
    if angle != 0:
        K = skew(omega / np.linalg.norm(omega))
        R = (np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K) @ R
    return np.concatenate([pose[:3], euler_from_matrix(R)])


def _moved(pose: np.ndarray, twist: np.ndarray, eps: float) -> np.ndarray:
    out = _rotate(pose, twist[3:], eps)
    out[:3] += eps * twist[:3]
    return out


poses_near_home = st.tuples(
    st.floats(-0.06, 0.06), st.floats(-0.06, 0.06), st.floats(0.24, 0.38),
    st.floats(-0.35, 0.35), st.floats(-0.35, 0.35), st.floats(-0.5, 0.5),
).map(np.array)

# ------------------------------------------------------------------ inverse kinematics


def test_home_leg_length(paper: PlatformDesign) -> None:
    lengths = inverse_kinematics(paper, paper.home_pose)
    np.testing.assert_allclose(lengths, 0.3611, atol=5e-5)  # docs/conventions.md/§4
    np.testing.assert_allclose(lengths, paper.home_lengths, atol=1e-15)


@pytest.mark.parametrize("which", ["paper", "general_design"])
def test_ik_matches_an_independent_formula(which: str, request: pytest.FixtureRequest) -> None:
    design = request.getfixturevalue(which)
    rng = np.random.default_rng(2)
    poses = design.home_pose + rng.uniform(-1, 1, (100, 6)) * [0.05, 0.05, 0.05, 0.4, 0.4, 0.6]
    got = inverse_kinematics(design, poses)
    want = np.array([_ik_numpy(design, p) for p in poses])
    np.testing.assert_allclose(got, want, atol=1e-15, rtol=1e-14)


def test_batch_shapes_and_broadcasting(paper: PlatformDesign) -> None:
    rng = np.random.default_rng(4)
    poses = paper.home_pose + rng.uniform(-0.05, 0.05, (2, 3, 6))
    L = inverse_kinematics(paper, poses)
    assert L.shape == (2, 3, 6)
    np.testing.assert_allclose(L[1, 2], inverse_kinematics(paper, poses[1, 2]), atol=0)
    J = inverse_jacobian(paper, poses)
    assert J.shape == (2, 3, 6, 6)
    twists = rng.normal(size=(4, 1, 6))
    rates = leg_rates(paper, poses[0], twists)  # (3, 6) with (4, 1, 6) -> (4, 3, 6)
    assert rates.shape == (4, 3, 6)
    np.testing.assert_allclose(rates[2, 1], J[0, 1] @ twists[2, 0], atol=1e-14)
    acc = leg_accelerations(paper, paper.home_pose, twists[:, 0], np.zeros(6))
    assert acc.shape == (4, 6)
    fk = forward_kinematics(paper, L, guess=paper.home_pose)
    assert fk.pose.shape == (2, 3, 6) and fk.converged.shape == (2, 3)
    assert fk.iterations.shape == fk.residual.shape == fk.distance_from_guess.shape == (2, 3)
    assert inverse_kinematics(paper, np.zeros((0, 6))).shape == (0, 6)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda d: inverse_kinematics(d, [0, 0, 0.3, 0, 0]), r"pose must have shape \(\.\.\., 6\)"),
        (lambda d: inverse_kinematics(d, [0, 0, np.nan, 0, 0, 0]),
         r"pose must be finite: sample 0, component 2 is nan"),
        (lambda d: inverse_kinematics(d, [[0, 0, 0.3, 0, 0, 0], [0, 0, 0.3, np.inf, 0, 0]]),
         r"sample 1, component 3 is inf"),
        (lambda d: inverse_jacobian(d, [0, 0, 0.3, 0, 0, np.nan]), r"pose must be finite"),
        (lambda d: leg_rates(d, d.home_pose, [0, 0, np.nan, 0, 0, 0]), r"twist must be finite"),
        (lambda d: leg_rates(d, np.zeros((3, 6)), np.zeros((2, 6))), r"do not broadcast"),
        (lambda d: leg_accelerations(d, d.home_pose, np.zeros(6), [np.nan] * 6),
         r"twist_dot must be finite"),
        (lambda d: forward_kinematics(d, [0.36] * 5 + [np.nan]), r"lengths must be finite"),
        (lambda d: forward_kinematics(d, [0.36] * 5 + [0.0]), r"leg 5 length 0.0 m .* must be > 0"),
        (lambda d: forward_kinematics(d, [0.36] * 6, guess=[0, 0, 0.3]),
         r"guess must have shape \(\.\.\., 6\)"),
        (lambda d: forward_kinematics(d, [0.36] * 6, guess=[0, 0, np.nan, 0, 0, 0]),
         r"guess must be finite"),
        (lambda d: forward_kinematics(d, [0.36] * 6, tol=0.0), r"must be positive"),
        (lambda d: forward_kinematics(d, [0.36] * 6, method="lm"),
         r"method 'lm' is not one of \['auto', 'newton', 'track'\]"),
        (lambda d: as_pose_array([1, 2, 3, 4, 5, math.nan], "reference"),
         r"reference must be finite"),
    ],
)
def test_bad_inputs_raise(paper: PlatformDesign, call: Callable, match: str) -> None:
    with pytest.raises(InputError, match=match):
        call(paper)


def test_leg_geometry_agrees_with_ik(general_design: PlatformDesign) -> None:
    pose = general_design.home_pose + [0.01, -0.02, 0.03, 0.1, -0.2, 0.3]
    g = leg_geometry(general_design, pose)
    np.testing.assert_allclose(g.lengths, inverse_kinematics(general_design, pose), atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(g.directions, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(pose[:3] + g.r - general_design.base_joints,
                               g.directions * g.lengths[:, None], atol=1e-15)


# ------------------------------------------------------------------ Jacobian, rates, accelerations


@pytest.mark.parametrize("which", ["paper", "general_design"])
def test_inverse_jacobian_matches_finite_differences_of_ik(which: str,
                                                           request: pytest.FixtureRequest) -> None:
    design = request.getfixturevalue(which)
    rng = np.random.default_rng(8)
    h = 1e-6
    for _ in range(10):
        pose = design.home_pose + rng.uniform(-1, 1, 6) * [0.05, 0.05, 0.05, 0.5, 0.5, 0.8]
        J = inverse_jacobian(design, pose)
        for k in range(6):
            twist = np.eye(6)[k]
            fd = (inverse_kinematics(design, _moved(pose, twist, h))
                  - inverse_kinematics(design, _moved(pose, twist, -h))) / (2 * h)
            np.testing.assert_allclose(J[:, k], fd, atol=2e-9)
        # the paper's eq. (7) row structure [n_iᵀ, (R p_i × n_i)ᵀ]
        g = leg_geometry(design, pose)
        np.testing.assert_allclose(J[:, :3], g.directions, atol=1e-15)
        np.testing.assert_allclose(J[:, 3:], np.cross(g.r, g.directions), atol=1e-15)


def _euler_trajectory(e0: np.ndarray, r0: np.ndarray, a0: np.ndarray, x0: np.ndarray,
                      v0: np.ndarray, c0: np.ndarray
                      ) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    """Pose and twist of a constant-acceleration motion in (x, Euler) coordinates."""
    def at(t: float) -> tuple[np.ndarray, np.ndarray]:
        e = e0 + r0 * t + 0.5 * a0 * t * t
        pose = np.concatenate([x0 + v0 * t + 0.5 * c0 * t * t, e])
        twist = np.concatenate([v0 + c0 * t, omega_from_euler_rates(e, r0 + a0 * t)])
        return pose, twist
    return at


@pytest.mark.parametrize("which", ["paper", "general_design"])
def test_leg_rates_and_accelerations_match_finite_differences(
        which: str, request: pytest.FixtureRequest) -> None:
    design = request.getfixturevalue(which)
    rng = np.random.default_rng(9)
    for _ in range(10):
        x0 = design.home_pose[:3] + rng.uniform(-0.04, 0.04, 3)
        e0 = design.home_pose[3:] + rng.uniform(-0.4, 0.4, 3)
        v0, c0 = rng.uniform(-0.3, 0.3, 3), rng.uniform(-2, 2, 3)
        r0, a0 = rng.uniform(-1.5, 1.5, 3), rng.uniform(-8, 8, 3)
        at = _euler_trajectory(e0, r0, a0, x0, v0, c0)
        pose, twist = at(0.0)
        twist_dot = np.concatenate([c0, omega_dot_from_euler(e0, r0, a0)])
        # leg rates = d/dt of IK
        h = 1e-6
        fd_rate = (inverse_kinematics(design, at(h)[0])
                   - inverse_kinematics(design, at(-h)[0])) / (2 * h)
        rates = leg_rates(design, pose, twist)
        np.testing.assert_allclose(rates, fd_rate, atol=1e-8)
        np.testing.assert_allclose(rates, inverse_jacobian(design, pose) @ twist, atol=1e-14)
        # leg accelerations = d/dt of the leg rates, and = d²/dt² of IK
        acc = leg_accelerations(design, pose, twist, twist_dot)
        fd_acc = (leg_rates(design, *at(h)) - leg_rates(design, *at(-h))) / (2 * h)
        np.testing.assert_allclose(acc, fd_acc, atol=1e-7)
        h2 = 1e-4
        fd2 = (inverse_kinematics(design, at(h2)[0]) - 2 * inverse_kinematics(design, pose)
               + inverse_kinematics(design, at(-h2)[0])) / h2 ** 2
        np.testing.assert_allclose(acc, fd2, atol=2e-5)


def test_statics_platform_weight_needs_5_061_newton_per_leg(paper: PlatformDesign) -> None:
    # (J⁻¹)ᵀ F = W (docs/conventions.md): the legs hold up the 3 kg platform at home
    J = inverse_jacobian(paper, paper.home_pose)
    W = np.array([0.0, 0.0, paper.platform.mass * 9.81, 0.0, 0.0, 0.0])
    F = np.linalg.solve(J.T, W)
    np.testing.assert_allclose(F, 5.061, atol=5e-4)
    # virtual work: the same forces do the work of lifting the platform
    twist = np.array([0.0, 0.0, 1e-3, 0.0, 0.0, 0.0])
    assert F @ (J @ twist) == pytest.approx(W @ twist, rel=1e-12)


# ------------------------------------------------------------------ forward kinematics


@settings(max_examples=80, deadline=None)
@given(pose=poses_near_home)
def test_fk_inverts_ik_across_the_workspace(paper: PlatformDesign, general_design: PlatformDesign,
                                            pose: np.ndarray,
                                            assert_poses_close: Callable) -> None:
    for design in (paper, general_design):
        target = pose.copy()
        target[:3] += design.home_pose[:3] - [0, 0, 0.3]
        fk = forward_kinematics(design, inverse_kinematics(design, target))
        assert fk.converged and fk.residual <= 1e-12
        assert_poses_close(fk.pose, target, atol_m=1e-9, atol_rad=1e-9)


large_rotations = st.tuples(
    st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(0.25, 0.40),
    st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.5, 1.5),
).map(np.array)


def _conditioning(design: PlatformDesign, pose: np.ndarray) -> float:
    """σ_min/σ_max of J⁻¹ with its rotational columns scaled by 1/(0.1 m)."""
    J = inverse_jacobian(design, pose)
    J[:, 3:] /= 0.1
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[-1] / s[0])


@settings(max_examples=60, deadline=None)
@given(pose=large_rotations, seed=st.integers(0, 2 ** 31))
@example(pose=np.array([0.0, 0.015625, 0.25, 0.875, 1.0, 0.25]), seed=11634)
def test_fk_with_large_rotations_from_a_warm_start(paper: PlatformDesign,
                                                   general_design: PlatformDesign,
                                                   pose: np.ndarray, seed: int,
                                                   assert_poses_close: Callable) -> None:
    rng = np.random.default_rng(seed)
    for design in (paper, general_design):
        lengths = inverse_kinematics(design, pose)
        guess = pose + np.concatenate([rng.uniform(-0.01, 0.01, 3), rng.uniform(-0.05, 0.05, 3)])
        fk = forward_kinematics(design, lengths, guess=guess)
        side = np.sign(np.linalg.det(inverse_jacobian(design, guess)))
        if _conditioning(design, pose) > 0.02 and \
                side == np.sign(np.linalg.det(inverse_jacobian(design, pose))):
            # away from singularities, from a guess on the pose's side of
            # det J⁻¹ = 0, the guess's branch is the pose (docs/kinematics.md,
            # "Which assembly: the policy")
            assert fk.converged
            assert_poses_close(fk.pose, pose, atol_m=1e-9, atol_rad=1e-9)
        else:
            # near one, or from a guess across one (a 0.05 rad perturbation can
            # cross it at a conditioning of 0.03: hypothesis found pose
            # (0, 0.015625, 0.25, 0.875, 1, 0.25), seed 11634, on the paper
            # design), FK may land on another assembly, but must say where, and
            # a status-0 answer is on the guess's side
            if fk.converged:
                assert np.max(np.abs(inverse_kinematics(design, fk.pose) - lengths)) <= 1e-12
                if fk.status == 0:
                    assert np.sign(np.linalg.det(inverse_jacobian(design, fk.pose))) == side
            assert fk.distance_from_guess == pytest.approx(
                np.linalg.norm(fk.pose[:3] - guess[:3]), abs=1e-12)


def _mirror(pose: np.ndarray, plane_z: float) -> np.ndarray:
    """The other assembly of a design with coplanar base and platform joints:
    the platform reflected through the base-joint plane (a proper rigid motion
    because the platform joints are coplanar too)."""
    S = np.diag([1.0, 1.0, -1.0])
    R = S @ matrix_from_euler(pose[3:]) @ S
    x = S @ pose[:3] + [0.0, 0.0, 2 * plane_z]
    return np.concatenate([x, euler_from_matrix(R)])


def test_fk_stays_on_the_assembly_of_its_guess(paper: PlatformDesign,
                                               assert_poses_close: Callable) -> None:
    a = np.array([0.01, 0.02, 0.3, 0.1, -0.05, 0.2])
    b = _mirror(a, plane_z=-0.05)
    lengths = inverse_kinematics(paper, a)
    np.testing.assert_allclose(inverse_kinematics(paper, b), lengths, atol=1e-14)
    assert np.linalg.norm(a[:3] - b[:3]) > 0.5  # truly another assembly
    offset = np.array([0.005, -0.004, 0.003, 0.03, -0.02, 0.04])
    for want in (a, b):
        fk = forward_kinematics(paper, lengths, guess=want + offset, strict=True)
        assert_poses_close(fk.pose, want, atol_m=1e-9, atol_rad=1e-9)
        guess = want + offset
        assert fk.distance_from_guess == pytest.approx(np.linalg.norm(offset[:3]), abs=1e-9)
        assert fk.rotation_from_guess == pytest.approx(
            float(geodesic_angle(matrix_from_euler(guess[3:]), matrix_from_euler(want[3:]))),
            abs=1e-9)
    # a batch of both guesses at once keeps each on its own assembly
    fk2 = forward_kinematics(paper, np.stack([lengths, lengths]),
                             guess=np.stack([a + offset, b + offset]))
    assert_poses_close(fk2.pose, np.stack([a, b]), atol_m=1e-9, atol_rad=1e-9)


def test_fk_reports_unreachable_lengths(paper: PlatformDesign) -> None:
    # leg 5 would need 0.9 m while the others are 0.27 m: no assembly exists
    # (|P5 − b5| ≤ |P5 − P0| + |P0 − b0| + |b0 − b5| ≤ 0.2 + 0.27 + 0.3 m)
    lengths = np.array([0.27] * 5 + [0.9])
    fk = forward_kinematics(paper, lengths)
    assert not fk.converged and fk.status != 0
    assert fk.residual > 1e-3
    # the reported residual is the true one of the returned pose
    assert fk.residual == pytest.approx(
        np.max(np.abs(inverse_kinematics(paper, fk.pose) - lengths)), rel=1e-12)
    assert "did not converge" in fk.message() or "singular" in fk.message()
    with pytest.raises(ConvergenceError, match=r"forward kinematics .*residual .* m after \d+ "
                                               r"iterations.*give a guess closer"):
        forward_kinematics(paper, lengths, strict=True)
    # one bad sample in a batch is flagged, the good one is still solved
    both = forward_kinematics(paper, np.stack([paper.home_lengths, lengths]))
    assert both.converged.tolist() == [True, False]


@settings(max_examples=60, deadline=None)
@given(lengths=st.lists(st.floats(0.26, 0.48), min_size=6, max_size=6).map(np.array))
def test_fk_is_never_silently_wrong(paper: PlatformDesign, lengths: np.ndarray) -> None:
    fk = forward_kinematics(paper, lengths)
    true_residual = float(np.max(np.abs(inverse_kinematics(paper, fk.pose) - lengths)))
    assert fk.residual == pytest.approx(true_residual, rel=1e-9, abs=1e-15)
    if fk.converged:
        assert true_residual <= 1e-12
    else:
        assert true_residual > 1e-12


def test_fk_iteration_limit_is_reported(paper: PlatformDesign,
                                        assert_poses_close: Callable) -> None:
    target = paper.home_pose + [0.04, 0.0, 0.05, 0.3, 0.0, 0.0]
    lengths = inverse_kinematics(paper, target)
    fk = forward_kinematics(paper, lengths, max_iter=1, method="newton")
    assert not fk.converged and fk.status == 1 and fk.iterations == 1
    # by default the tracker takes over where Newton stops (docs/kinematics.md)
    fk = forward_kinematics(paper, lengths, max_iter=1)
    assert fk.converged and fk.status == 0 and fk.iterations > 1
    assert_poses_close(fk.pose, target, atol_m=1e-9, atol_rad=1e-9)
