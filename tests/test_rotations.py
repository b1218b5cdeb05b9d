"""ZYX Euler angles, rotation matrices and angular-velocity maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stewart.errors import InputError, SingularityError
from stewart.rotations import (
    euler_accels_from_omega_dot,
    euler_from_matrix,
    euler_rate_matrix,
    euler_rates_from_omega,
    geodesic_angle,
    matrix_from_euler,
    omega_dot_from_euler,
    omega_from_euler_rates,
    rotation_z_to,
    skew,
)


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    K = skew(u)
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


angles = st.floats(-math.pi, math.pi, allow_nan=False)
pitches = st.floats(-1.5, 1.5, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(roll=angles, pitch=angles, yaw=angles)
def test_matrix_is_rz_ry_rx(roll: float, pitch: float, yaw: float) -> None:
    R = matrix_from_euler([roll, pitch, yaw])
    np.testing.assert_allclose(R, _rz(yaw) @ _ry(pitch) @ _rx(roll), atol=1e-15)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


def test_corrected_eq4_elements_and_the_printed_typos() -> None:
    phi, theta, psi = 0.3, -0.4, 1.1  # roll, pitch, yaw
    R = matrix_from_euler([phi, theta, psi])
    S, C = math.sin, math.cos
    # corrected (1,2) and (2,2) (1-based) of the paper's eq. (4)
    assert R[0, 1] == pytest.approx(-S(psi) * C(phi) + C(psi) * S(theta) * S(phi), abs=1e-15)
    assert R[1, 1] == pytest.approx(C(psi) * C(phi) + S(psi) * S(theta) * S(phi), abs=1e-15)
    # the other seven elements exactly as printed
    assert R[0, 0] == pytest.approx(C(psi) * C(theta), abs=1e-15)
    assert R[0, 2] == pytest.approx(S(psi) * S(phi) + C(psi) * S(theta) * C(phi), abs=1e-15)
    assert R[1, 0] == pytest.approx(S(psi) * C(theta), abs=1e-15)
    assert R[1, 2] == pytest.approx(-C(psi) * S(phi) + S(psi) * S(theta) * C(phi), abs=1e-15)
    assert R[2, 0] == pytest.approx(-S(theta), abs=1e-15)
    assert R[2, 1] == pytest.approx(C(theta) * S(phi), abs=1e-15)
    assert R[2, 2] == pytest.approx(C(theta) * C(phi), abs=1e-15)
    # as printed ("-Sz Cz + ...", "Cz Cz + ...") the matrix is not a rotation
    printed = R.copy()
    printed[0, 1] = -S(psi) * C(psi) + C(psi) * S(theta) * S(phi)
    printed[1, 1] = C(psi) * C(psi) + S(theta) * S(psi) * S(phi)
    assert np.max(np.abs(printed @ printed.T - np.eye(3))) > 0.05


def test_matrix_broadcasts_and_checks_shape() -> None:
    e = np.random.default_rng(1).uniform(-1, 1, (4, 5, 3))
    R = matrix_from_euler(e)
    assert R.shape == (4, 5, 3, 3)
    np.testing.assert_allclose(R[2, 3], matrix_from_euler(e[2, 3]), atol=0)
    with pytest.raises(InputError, match=r"euler must have shape \(\.\.\., 3\)"):
        matrix_from_euler([0.1, 0.2])
    with pytest.raises(InputError, match=r"R must have shape \(\.\.\., 3, 3\)"):
        euler_from_matrix(np.eye(2))


@settings(max_examples=60, deadline=None)
@given(roll=angles, pitch=pitches, yaw=angles)
def test_euler_round_trip(roll: float, pitch: float, yaw: float) -> None:
    e = euler_from_matrix(matrix_from_euler([roll, pitch, yaw]))
    np.testing.assert_allclose(matrix_from_euler(e), matrix_from_euler([roll, pitch, yaw]),
                               atol=1e-14)
    # inside the principal range the angles themselves come back
    if abs(roll) < math.pi - 1e-9 and abs(yaw) < math.pi - 1e-9:
        np.testing.assert_allclose(e, [roll, pitch, yaw], atol=1e-12)


def test_euler_from_matrix_at_gimbal_lock_reproduces_the_matrix() -> None:
    for pitch in (math.pi / 2, -math.pi / 2):
        R = matrix_from_euler([0.7, pitch, -0.4])
        e = euler_from_matrix(R)
        assert e[2] == 0.0 and abs(e[1]) == pytest.approx(math.pi / 2)
        np.testing.assert_allclose(matrix_from_euler(e), R, atol=1e-12)


def test_euler_from_matrix_accurate_near_ninety_degrees() -> None:
    pitch = math.pi / 2 - 1e-7
    e = euler_from_matrix(matrix_from_euler([0.2, pitch, 0.3]))
    assert e[1] == pytest.approx(pitch, abs=1e-13)


def _omega_fd(euler: np.ndarray, rates: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """ω from ω̂ = Ṙ Rᵀ with a central difference of R along euler + t·rates."""
    Rp = matrix_from_euler(euler + h * rates)
    Rm = matrix_from_euler(euler - h * rates)
    W = (Rp - Rm) / (2 * h) @ matrix_from_euler(euler).T
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


@settings(max_examples=40, deadline=None)
@given(e=st.tuples(angles, pitches, angles), r=st.tuples(*[st.floats(-3, 3)] * 3))
def test_omega_from_euler_rates_matches_finite_differences(e: tuple, r: tuple) -> None:
    euler, rates = np.array(e), np.array(r)
    omega = omega_from_euler_rates(euler, rates)
    np.testing.assert_allclose(omega, _omega_fd(euler, rates), atol=1e-8)
    np.testing.assert_allclose(euler_rate_matrix(euler) @ rates, omega, atol=1e-15)
    np.testing.assert_allclose(euler_rates_from_omega(euler, omega), rates, atol=1e-9)


def test_omega_dot_matches_finite_differences_of_omega() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        e0 = rng.uniform([-1, -1.2, -3], [1, 1.2, 3])
        r0 = rng.uniform(-2, 2, 3)
        a0 = rng.uniform(-5, 5, 3)

        def omega_at(t: float, e0: np.ndarray = e0, r0: np.ndarray = r0,
                     a0: np.ndarray = a0) -> np.ndarray:
            return omega_from_euler_rates(e0 + r0 * t + 0.5 * a0 * t * t, r0 + a0 * t)

        h = 1e-5
        fd = (omega_at(h) - omega_at(-h)) / (2 * h)
        wd = omega_dot_from_euler(e0, r0, a0)
        np.testing.assert_allclose(wd, fd, atol=1e-7)
        np.testing.assert_allclose(euler_accels_from_omega_dot(e0, r0, wd), a0, atol=1e-9)


def test_euler_rate_inverses_raise_at_gimbal_lock() -> None:
    locked = [0.1, math.pi / 2, 0.2]
    with pytest.raises(SingularityError, match=r"pitch 90.000000 deg is at the ZYX Euler "
                                               r"singularity.*use R and omega"):
        euler_rates_from_omega(locked, [0.1, 0.0, 0.0])
    with pytest.raises(SingularityError, match=r"Euler singularity"):
        euler_accels_from_omega_dot(np.array([locked, [0, 0, 0]]), np.zeros((2, 3)),
                                    np.zeros((2, 3)))
    # the forward maps are fine there
    assert np.all(np.isfinite(omega_from_euler_rates(locked, [1.0, 2.0, 3.0])))


@pytest.mark.parametrize("angle", [1e-9, 1e-4, 0.5, 2.0, math.pi - 1e-6])
def test_geodesic_angle_is_the_relative_rotation_angle(angle: float) -> None:
    rng = np.random.default_rng(3)
    Ra = matrix_from_euler(rng.uniform(-1, 1, 3))
    axis = rng.normal(size=3)
    Rb = Ra @ _axis_angle(axis, angle)
    assert geodesic_angle(Ra, Rb) == pytest.approx(angle, rel=1e-9, abs=1e-15)
    assert geodesic_angle(Rb, Ra) == pytest.approx(angle, rel=1e-9, abs=1e-15)
    assert geodesic_angle(Ra, Ra) == pytest.approx(0.0, abs=1e-15)


def test_skew_is_the_cross_product() -> None:
    rng = np.random.default_rng(5)
    v, w = rng.normal(size=(2, 7, 3))
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", skew(v), w), np.cross(v, w),
                               atol=1e-15)


def test_rotation_z_to_is_the_shortest_arc() -> None:
    rng = np.random.default_rng(11)
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    R = rotation_z_to(d)
    np.testing.assert_allclose(R[:, :, 2], d, atol=1e-14)
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", R, R), np.broadcast_to(np.eye(3),
                                                                              R.shape), atol=1e-14)
    for k in range(d.shape[0]):
        angle = geodesic_angle(np.eye(3), R[k])
        assert angle == pytest.approx(math.acos(np.clip(d[k, 2], -1, 1)), abs=1e-9)
        # the rotation axis lies in the x–y plane (perpendicular to e_z and d)
        axis = np.array([R[k, 2, 1] - R[k, 1, 2], R[k, 0, 2] - R[k, 2, 0],
                         R[k, 1, 0] - R[k, 0, 1]])
        assert abs(axis[2]) < 1e-12
    np.testing.assert_array_equal(rotation_z_to([0, 0, 1]), np.eye(3))
    np.testing.assert_array_equal(rotation_z_to([0, 0, -2]), np.diag([1.0, -1.0, -1.0]))


def test_rotation_z_to_is_mujocos_zaxis_frame() -> None:
    import mujoco  # a dev dependency: an independent engine as the oracle
    rng = np.random.default_rng(13)
    dirs = rng.normal(size=(8, 3))
    dirs[0] = [0.2, -0.1, 0.97]  # like a leg direction
    bodies = ""
    for k, d in enumerate(dirs):
        zaxis = " ".join(repr(float(v)) for v in d)
        bodies += f'<body name="b{k}" zaxis="{zaxis}"><geom size="0.01"/></body>'
    model = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{bodies}</worldbody></mujoco>")
    for k, d in enumerate(dirs):
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, model.body_quat[k + 1])
        np.testing.assert_allclose(rotation_z_to(d), mat.reshape(3, 3), atol=1e-12)


def test_rotation_vector_round_trip_and_edge_cases() -> None:
    from stewart.rotations import matrix_from_rotation_vector, rotation_vector_from_matrix

    rng = np.random.default_rng(11)
    for w in [*rng.normal(size=(200, 3)), np.zeros(3), np.array([1e-10, -2e-10, 0.0]),
              np.array([0.0, 0.0, np.pi - 1e-9]), np.array([np.pi, 0.0, 0.0]) / 1.0]:
        theta = float(np.linalg.norm(w))
        if theta > np.pi:  # the log map returns the angle in [0, π]
            w = w * (1.0 - 2.0 * np.pi / theta) if theta < 2 * np.pi else w / theta
        R = matrix_from_rotation_vector(w)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        back = rotation_vector_from_matrix(R)
        # the same rotation (a half turn's sign is either way)
        np.testing.assert_allclose(matrix_from_rotation_vector(back), R, atol=1e-9)
        if np.linalg.norm(w) < np.pi - 1e-6:
            np.testing.assert_allclose(back, w, atol=1e-12)
    with pytest.raises(InputError, match="shape"):
        rotation_vector_from_matrix(np.eye(2))
