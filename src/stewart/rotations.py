"""Rotations: ZYX Euler angles, rotation matrices and angular velocity.

Convention (docs/conventions.md): ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` maps
platform-frame vectors into the base frame.  This is the matrix the paper's
eq. (4) intends; the printed eq. (4) has two typos, element (1, 2) should read
``-SψCφ + CψSθSφ`` and element (2, 2) ``CψCφ + SψSθSφ`` (1-based).

Euler angles are for people; inside, the toolkit works with ``R`` and the
angular velocity ``omega`` expressed in the base frame.  The Euler-rate maps are
singular at pitch = ±90° (gimbal lock); the functions that invert them say so.

All functions broadcast over leading batch dimensions.  Angles in [rad],
angular rates in [rad/s], angular accelerations in [rad/s^2].
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ._types import Array
from .errors import InputError, SingularityError

__all__ = [
    "matrix_from_euler",
    "euler_from_matrix",
    "euler_rate_matrix",
    "omega_from_euler_rates",
    "euler_rates_from_omega",
    "omega_dot_from_euler",
    "euler_accels_from_omega_dot",
    "geodesic_angle",
    "skew",
    "rotation_z_to",
    "rotation_vector_from_matrix",
    "matrix_from_rotation_vector",
    "GIMBAL_LOCK_TOLERANCE",
]

#: |cos(pitch)| below this is treated as gimbal lock by the inverting maps.
GIMBAL_LOCK_TOLERANCE = 1e-9



def _as_euler(euler: ArrayLike, name: str = "euler") -> Array:
    arr = np.asarray(euler, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise InputError(
            f"{name} must have shape (..., 3) = [roll, pitch, yaw] in rad, got shape {arr.shape}"
        )
    return arr


def matrix_from_euler(euler: ArrayLike) -> Array:
    """Rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)`` (paper eq. 4, corrected).

    Parameters
    ----------
    euler:
        ``[roll φ, pitch θ, yaw ψ]`` [rad], shape (..., 3).

    Returns
    -------
    R, shape (..., 3, 3): maps platform-frame vectors to the base frame.
    """
    e = _as_euler(euler)
    cr, sr = np.cos(e[..., 0]), np.sin(e[..., 0])
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cy, sy = np.cos(e[..., 2]), np.sin(e[..., 2])
    R = np.empty(e.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = -sy * cr + cy * sp * sr
    R[..., 0, 2] = sy * sr + cy * sp * cr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = cy * cr + sy * sp * sr
    R[..., 1, 2] = -cy * sr + sy * sp * cr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def euler_from_matrix(R: ArrayLike) -> Array:
    """ZYX Euler angles ``[roll, pitch, yaw]`` [rad] of a rotation matrix.

    Pitch is returned in [-π/2, π/2], roll and yaw in (-π, π].  At pitch = ±90°
    (gimbal lock) only roll ± yaw is defined; yaw is then set to 0.
    """
    M = np.asarray(R, dtype=np.float64)
    if M.shape[-2:] != (3, 3):
        raise InputError(f"R must have shape (..., 3, 3), got {M.shape}")
    cp = np.sqrt(M[..., 2, 1] ** 2 + M[..., 2, 2] ** 2)
    locked = cp < GIMBAL_LOCK_TOLERANCE
    roll = np.where(locked, np.arctan2(-M[..., 1, 2], M[..., 1, 1]),
                    np.arctan2(M[..., 2, 1], M[..., 2, 2]))
    yaw = np.where(locked, 0.0, np.arctan2(M[..., 1, 0], M[..., 0, 0]))
    # arcsin(-R20) loses accuracy near ±90°; atan2 of both components does not.
    pitch = np.arctan2(-M[..., 2, 0], cp)
    return np.stack([roll, pitch, yaw], axis=-1)


def euler_rate_matrix(euler: ArrayLike) -> Array:
    """Matrix ``E`` with ``omega_base = E @ [roll_dot, pitch_dot, yaw_dot]``.

    For ``R = Rz(ψ) Ry(θ) Rx(φ)``: ``ω = ψ̇ e_z + Rz θ̇ e_y + Rz Ry φ̇ e_x``.
    Shape (..., 3, 3).
    """
    e = _as_euler(euler)
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cy, sy = np.cos(e[..., 2]), np.sin(e[..., 2])
    E = np.zeros(e.shape[:-1] + (3, 3))
    E[..., 0, 0] = cy * cp
    E[..., 1, 0] = sy * cp
    E[..., 2, 0] = -sp
    E[..., 0, 1] = -sy
    E[..., 1, 1] = cy
    E[..., 2, 2] = 1.0
    return E


def omega_from_euler_rates(euler: ArrayLike, euler_rates: ArrayLike) -> Array:
    """Angular velocity in the base frame [rad/s] from ZYX Euler rates [rad/s]."""
    E = euler_rate_matrix(euler)
    rates = _as_euler(euler_rates, "euler_rates")
    return np.einsum("...ij,...j->...i", E, rates)


def _check_not_locked(euler: Array) -> None:
    cp = np.cos(euler[..., 1])
    if np.any(np.abs(cp) < GIMBAL_LOCK_TOLERANCE):
        bad = np.rad2deg(euler[..., 1][np.abs(cp) < GIMBAL_LOCK_TOLERANCE].ravel()[0])
        raise SingularityError(
            f"pitch {bad:.6f} deg is at the ZYX Euler singularity (pitch = ±90 deg): "
            "Euler rates are undefined there; use R and omega instead"
        )


def euler_rates_from_omega(euler: ArrayLike, omega: ArrayLike) -> Array:
    """ZYX Euler rates [rad/s] from the base-frame angular velocity [rad/s].

    Raises :class:`SingularityError` at pitch = ±90°.
    """
    e = _as_euler(euler)
    _check_not_locked(e)
    w = _as_euler(omega, "omega")
    E = euler_rate_matrix(e)
    return np.linalg.solve(E, w[..., None])[..., 0]


def _euler_rate_matrix_dot(euler: Array, rates: Array) -> Array:
    cp, sp = np.cos(euler[..., 1]), np.sin(euler[..., 1])
    cy, sy = np.cos(euler[..., 2]), np.sin(euler[..., 2])
    pd, yd = rates[..., 1], rates[..., 2]
    Ed = np.zeros(euler.shape[:-1] + (3, 3))
    Ed[..., 0, 0] = -sy * yd * cp - cy * sp * pd
    Ed[..., 1, 0] = cy * yd * cp - sy * sp * pd
    Ed[..., 2, 0] = -cp * pd
    Ed[..., 0, 1] = -cy * yd
    Ed[..., 1, 1] = -sy * yd
    return Ed


def omega_dot_from_euler(euler: ArrayLike, euler_rates: ArrayLike,
                         euler_accels: ArrayLike) -> Array:
    """Angular acceleration in the base frame [rad/s^2]: ``E ë + Ė ė``."""
    e = _as_euler(euler)
    r = _as_euler(euler_rates, "euler_rates")
    a = _as_euler(euler_accels, "euler_accels")
    E = euler_rate_matrix(e)
    Ed = _euler_rate_matrix_dot(e, r)
    return np.einsum("...ij,...j->...i", E, a) + np.einsum("...ij,...j->...i", Ed, r)


def euler_accels_from_omega_dot(euler: ArrayLike, euler_rates: ArrayLike,
                                omega_dot: ArrayLike) -> Array:
    """ZYX Euler accelerations [rad/s^2] from ω̇ (base frame) and the Euler rates."""
    e = _as_euler(euler)
    _check_not_locked(e)
    r = _as_euler(euler_rates, "euler_rates")
    wd = _as_euler(omega_dot, "omega_dot")
    E = euler_rate_matrix(e)
    Ed = _euler_rate_matrix_dot(e, r)
    rhs = wd - np.einsum("...ij,...j->...i", Ed, r)
    return np.linalg.solve(E, rhs[..., None])[..., 0]


def geodesic_angle(R_a: ArrayLike, R_b: ArrayLike) -> Array:
    """Angle [rad] of the rotation ``R_aᵀ R_b`` (the geodesic distance on SO(3))."""
    A = np.asarray(R_a, dtype=np.float64)
    B = np.asarray(R_b, dtype=np.float64)
    trace = np.einsum("...ij,...ij->...", A, B)
    # arccos is ill-conditioned near 0; use atan2 of the skew part's norm instead.
    rel = np.einsum("...ji,...jk->...ik", A, B)
    s = 0.5 * np.sqrt(
        (rel[..., 2, 1] - rel[..., 1, 2]) ** 2
        + (rel[..., 0, 2] - rel[..., 2, 0]) ** 2
        + (rel[..., 1, 0] - rel[..., 0, 1]) ** 2
    )
    c = 0.5 * (trace - 1.0)
    return np.arctan2(s, c)


def skew(v: ArrayLike) -> Array:
    """Cross-product matrix ``[v]×`` with ``[v]× w = v × w``, shape (..., 3, 3)."""
    a = np.asarray(v, dtype=np.float64)
    S = np.zeros(a.shape[:-1] + (3, 3))
    S[..., 0, 1] = -a[..., 2]
    S[..., 0, 2] = a[..., 1]
    S[..., 1, 0] = a[..., 2]
    S[..., 1, 2] = -a[..., 0]
    S[..., 2, 0] = -a[..., 1]
    S[..., 2, 1] = a[..., 0]
    return S


def rotation_z_to(direction: ArrayLike) -> Array:
    """Shortest-arc rotation taking ``e_z`` to the unit vector ``direction``.

    This is the frame MuJoCo builds for ``zaxis="..."`` (``mju_quatZ2Vec``): the
    rotation about ``e_z × d`` by the angle between them; for ``d = -e_z`` it
    is a half turn about ``e_x``.  The leg frames of a design use it so that the
    analytic model and the generated MJCF share the same universal-joint axes.
    Shape (..., 3) → (..., 3, 3).
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    axis = np.stack([-d[..., 1], d[..., 0], np.zeros_like(d[..., 0])], axis=-1)  # e_z × d
    s = np.linalg.norm(axis, axis=-1)
    c = d[..., 2]
    out = np.empty(d.shape[:-1] + (3, 3))
    flat_d = d.reshape(-1, 3)
    flat_axis = axis.reshape(-1, 3)
    flat_s = s.reshape(-1)
    flat_c = c.reshape(-1)
    flat_out = out.reshape(-1, 3, 3)
    for k in range(flat_d.shape[0]):
        if flat_s[k] < 1e-14:
            flat_out[k] = np.eye(3) if flat_c[k] > 0 else np.diag([1.0, -1.0, -1.0])
            continue
        u = flat_axis[k] / flat_s[k]
        K = skew(u)
        flat_out[k] = np.eye(3) + flat_s[k] * K + (1.0 - flat_c[k]) * (K @ K)
    return out


def rotation_vector_from_matrix(R: ArrayLike) -> Array:
    """The rotation vector (axis × angle, angle in [0, π]) [rad] of a rotation
    matrix: the log map of SO(3), shape (3, 3) → (3,).

    ``θ = atan2(|vee(R − Rᵀ)|/2, (tr R − 1)/2)`` (well conditioned near 0, as
    :func:`geodesic_angle`); near a half turn the axis comes from the column
    of ``(R + I)/2`` with the largest diagonal instead of the vanishing skew part.
    """
    M = np.asarray(R, dtype=np.float64)
    if M.shape != (3, 3):
        raise InputError(f"a rotation matrix must have shape (3, 3), got {M.shape}")
    v = 0.5 * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    s = float(np.linalg.norm(v))
    c = 0.5 * (float(np.trace(M)) - 1.0)
    theta = math.atan2(s, c)
    if theta < 1e-8:
        return v * (1.0 + theta * theta / 6.0)  # θ / sin θ to second order
    if math.pi - theta > 1e-6:
        return v * (theta / s)
    B = 0.5 * (M + np.eye(3))
    k = int(np.argmax(np.diag(B)))
    axis = B[:, k] / math.sqrt(max(float(B[k, k]), 1e-300))
    if float(axis @ v) < 0.0:
        axis = -axis
    return theta * axis / float(np.linalg.norm(axis))


def matrix_from_rotation_vector(w: ArrayLike) -> Array:
    """The rotation matrix of a rotation vector [rad] (Rodrigues' formula, the
    exp map of SO(3)), shape (3,) → (3, 3)."""
    a = np.asarray(w, dtype=np.float64)
    if a.shape != (3,):
        raise InputError(f"a rotation vector must have shape (3,), got {a.shape}")
    theta = float(np.linalg.norm(a))
    K = skew(a)
    if theta < 1e-8:
        return np.eye(3) + K + 0.5 * (K @ K)
    return (np.eye(3) + (math.sin(theta) / theta) * K
            + ((1.0 - math.cos(theta)) / (theta * theta)) * (K @ K))
