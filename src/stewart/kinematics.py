"""Kinematics of the 6-UPS platform: IK, inverse Jacobian (paper eq. 7), FK.

Conventions (docs/conventions.md):

* pose ``[x, y, z, roll, pitch, yaw]`` of {P} in {B} [m, rad], shape (..., 6),
  ``R = Rz(yaw) Ry(pitch) Rx(roll)``;
* twist ``[v; ω]``: velocity of the platform frame origin and angular
  velocity, both in the base frame [m/s, rad/s], shape (..., 6);
* leg i joins base joint ``b_i`` to platform joint ``p_i``:
  ``L_i = x + R p_i − b_i``, ``l_i = ‖L_i‖``, ``n_i = L_i / l_i``;
* the inverse Jacobian has rows ``[n_iᵀ, (R p_i × n_i)ᵀ]`` and maps the twist
  to the leg rates: ``l̇ = J⁻¹ [v; ω]``.  By virtual work the leg forces give
  the platform wrench ``W = (J⁻¹)ᵀ F`` (the paper's eq. 6 drops the transpose).

The per-pose kernels are compiled with numba (docs/performance.md): numpy's per-call
overhead alone is ≈ 30 µs for one small IK, the single-pose targets are a few
µs.  There is one implementation per kernel; the public functions validate
their inputs (shape, finiteness) and call it for any batch size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._jit import kernel
from ._types import Array
from .checks import as_batch, raise_non_finite
from .design import PlatformDesign
from .errors import ConvergenceError, InputError
from .fk_tracking import (
    TRACK_CONVERGED,
    TRACK_TURNING_POINT,
    det_sign,
    euler_jacobian_into,
    fk_residual,
    track_into,
)
from .kernels import (
    all_finite,
    body_accel_into,
    jacobian_rows_into,
    legs_into,
    rotation_into,
    solve6_sign,
)

__all__ = [
    "inverse_kinematics",
    "inverse_jacobian",
    "leg_rates",
    "leg_accelerations",
    "leg_reference",
    "leg_geometry",
    "LegGeometry",
    "forward_kinematics",
    "FKResult",
    "as_pose_array",
]


# ------------------------------------------------------------------ helpers


def as_pose_array(pose: ArrayLike, name: str = "pose") -> Array:
    """Validate a pose (or batch): float64, shape (..., 6), finite. Returns the array."""
    flat, batch = as_batch(pose, name, "[m, m, m, rad, rad, rad]")
    if not all_finite(flat):
        raise_non_finite(flat, name, "")
    return flat.reshape(batch + (6,))


@kernel
def _ik_kernel(poses: Array, b: Array, p: Array, out: Array) -> bool:
    finite = True
    R = np.empty((3, 3))
    for k in range(poses.shape[0]):
        pose = poses[k]
        for j in range(6):
            if not math.isfinite(pose[j]):
                finite = False
        rotation_into(pose[3], pose[4], pose[5], R)
        for i in range(6):
            sq = 0.0
            for a in range(3):
                la = pose[a] + R[a, 0] * p[i, 0] + R[a, 1] * p[i, 1] + R[a, 2] * p[i, 2] \
                    - b[i, a]
                sq += la * la
            out[k, i] = math.sqrt(sq)
    return finite


@kernel
def _jinv_kernel(poses: Array, b: Array, p: Array, out: Array) -> bool:
    finite = True
    R = np.empty((3, 3))
    r = np.empty((6, 3))
    n = np.empty((6, 3))
    lengths = np.empty(6)
    for k in range(poses.shape[0]):
        for j in range(6):
            if not math.isfinite(poses[k, j]):
                finite = False
        legs_into(poses[k], b, p, R, r, n, lengths)
        jacobian_rows_into(r, n, out[k])
    return finite


@kernel
def _rates_kernel(poses: Array, twists: Array, twist_dots: Array, b: Array, p: Array,
                  want_acc: bool, rates: Array, accs: Array) -> bool:
    finite = True
    R = np.empty((3, 3))
    r = np.empty((6, 3))
    n = np.empty((6, 3))
    lengths = np.empty(6)
    acc = np.empty(3)
    for k in range(poses.shape[0]):
        for j in range(6):
            if not (math.isfinite(poses[k, j]) and math.isfinite(twists[k, j])
                    and math.isfinite(twist_dots[k, j])):
                finite = False
        legs_into(poses[k], b, p, R, r, n, lengths)
        v = twists[k, :3]
        w = twists[k, 3:]
        for i in range(6):
            # velocity of the platform joint: v + ω × r
            ux = v[0] + w[1] * r[i, 2] - w[2] * r[i, 1]
            uy = v[1] + w[2] * r[i, 0] - w[0] * r[i, 2]
            uz = v[2] + w[0] * r[i, 1] - w[1] * r[i, 0]
            ld = n[i, 0] * ux + n[i, 1] * uy + n[i, 2] * uz
            rates[k, i] = ld
            if want_acc:
                # joint acceleration: a + α × r + ω × (ω × r)
                body_accel_into(w, twist_dots[k, 3:], r[i], twist_dots[k, :3], acc)
                sq = ux * ux + uy * uy + uz * uz
                accs[k, i] = (n[i, 0] * acc[0] + n[i, 1] * acc[1] + n[i, 2] * acc[2]
                              + (sq - ld * ld) / lengths[i])
    return finite


@kernel
def _leg_reference_kernel(pose: Array, twist: Array, twist_dot: Array, b: Array, p: Array,
                          out: Array) -> bool:
    """One pose: leg lengths, rates and accelerations into rows 0, 1, 2 of
    ``out`` (3, 6) in one compiled call (the live loop's per-tick kinematics)."""
    finite = True
    for j in range(6):
        if not (math.isfinite(pose[j]) and math.isfinite(twist[j])
                and math.isfinite(twist_dot[j])):
            finite = False
    R = np.empty((3, 3))
    r = np.empty((6, 3))
    n = np.empty((6, 3))
    acc = np.empty(3)
    legs_into(pose, b, p, R, r, n, out[0])
    v = twist[:3]
    w = twist[3:]
    for i in range(6):
        ux = v[0] + w[1] * r[i, 2] - w[2] * r[i, 1]
        uy = v[1] + w[2] * r[i, 0] - w[0] * r[i, 2]
        uz = v[2] + w[0] * r[i, 1] - w[1] * r[i, 0]
        ld = n[i, 0] * ux + n[i, 1] * uy + n[i, 2] * uz
        out[1, i] = ld
        body_accel_into(w, twist_dot[3:], r[i], twist_dot[:3], acc)
        sq = ux * ux + uy * uy + uz * uz
        out[2, i] = (n[i, 0] * acc[0] + n[i, 1] * acc[1] + n[i, 2] * acc[2]
                     + (sq - ld * ld) / out[0, i])
    return finite


# ------------------------------------------------------------------ public API

def inverse_kinematics(design: PlatformDesign, pose: ArrayLike) -> Array:
    """Leg lengths [m] for platform pose(s).

    Parameters
    ----------
    design:
        The platform.
    pose:
        ``[x, y, z, roll, pitch, yaw]`` [m, rad], shape (..., 6).

    Returns
    -------
    lengths ``l_i = ‖x + R p_i − b_i‖`` [m], shape (..., 6).  No limit is
    checked here: use :func:`stewart.workspace.check_pose` for that.
    """
    flat, batch = as_batch(pose, "pose", "[m, rad]")
    out = np.empty_like(flat)
    if not _ik_kernel(flat, design.base_joints, design.platform_joints, out):
        raise_non_finite(flat, "pose", "")
    return out.reshape(batch + (6,))


def inverse_jacobian(design: PlatformDesign, pose: ArrayLike) -> Array:
    """Inverse Jacobian ``J⁻¹`` of the paper's eq. (7), shape (..., 6, 6).

    Row i is ``[n_iᵀ, (R p_i × n_i)ᵀ]``; ``l̇ = J⁻¹ @ [v; ω]`` with ``v`` the
    platform origin's velocity [m/s] and ``ω`` [rad/s], both in the base frame.
    """
    flat, batch = as_batch(pose, "pose", "[m, rad]")
    out = np.empty((flat.shape[0], 6, 6))
    if not _jinv_kernel(flat, design.base_joints, design.platform_joints, out):
        raise_non_finite(flat, "pose", "")
    return out.reshape(batch + (6, 6))


def _rates(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike,
           twist_dot: ArrayLike | None) -> tuple[Array, Array, tuple[int, ...]]:
    pose_a = np.asarray(pose, dtype=np.float64)
    twist_a = np.asarray(twist, dtype=np.float64)
    dot_a = np.zeros_like(twist_a) if twist_dot is None else np.asarray(twist_dot, np.float64)
    try:
        shape = np.broadcast_shapes(pose_a.shape, twist_a.shape, dot_a.shape)
    except ValueError as exc:
        raise InputError(
            f"pose {pose_a.shape}, twist {twist_a.shape} and twist_dot {dot_a.shape} "
            "do not broadcast"
        ) from exc
    P, batch = as_batch(np.broadcast_to(pose_a, shape), "pose", "[m, rad]")
    T, _ = as_batch(np.broadcast_to(twist_a, shape), "twist", "[m/s, rad/s]")
    D, _ = as_batch(np.broadcast_to(dot_a, shape), "twist_dot", "[m/s^2, rad/s^2]")
    rates = np.empty_like(P)
    accs = np.empty_like(P)
    if not _rates_kernel(P, T, D, design.base_joints, design.platform_joints,
                         twist_dot is not None, rates, accs):
        for arr, name in ((P, "pose"), (T, "twist"), (D, "twist_dot")):
            if not np.all(np.isfinite(arr)):
                raise_non_finite(arr, name, "")
    return rates, accs, batch


def leg_rates(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike) -> Array:
    """Leg rates ``l̇ = J⁻¹ [v; ω]`` [m/s], shape (..., 6) (inputs broadcast)."""
    rates, _, batch = _rates(design, pose, twist, None)
    return rates.reshape(batch + (6,))


def leg_accelerations(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike,
                      twist_dot: ArrayLike) -> Array:
    """Leg accelerations ``l̈`` [m/s^2], shape (..., 6).

    ``l̈_i = n_i · ä_i + (‖u_i‖² − l̇_i²) / l_i`` with ``u_i = v + ω × R p_i``
    and ``ä_i = v̇ + ω̇ × R p_i + ω × (ω × R p_i)`` the platform joint's
    velocity and acceleration; ``twist_dot = [v̇; ω̇]`` in the base frame.
    """
    _, accs, batch = _rates(design, pose, twist, twist_dot)
    return accs.reshape(batch + (6,))


def leg_reference(design: PlatformDesign, pose: Array, twist: Array,
                  twist_dot: Array) -> tuple[Array, Array, Array]:
    """Leg lengths [m], rates [m/s] and accelerations [m/s²] at one pose, in one
    compiled call: the same values as :func:`inverse_kinematics`,
    :func:`leg_rates` and :func:`leg_accelerations` (bitwise), without their
    broadcasting — for a control loop's per-tick use.

    ``pose`` (6,) [m, rad], ``twist`` (6,) [m/s, rad/s], ``twist_dot`` (6,)
    [m/s², rad/s²], float64 and C-contiguous.  Raises :class:`InputError` on a
    non-finite input.
    """
    out = np.empty((3, 6))
    if not _leg_reference_kernel(pose, twist, twist_dot, design.base_joints,
                                 design.platform_joints, out):
        for arr, name in ((pose, "pose"), (twist, "twist"), (twist_dot, "twist_dot")):
            if not np.all(np.isfinite(arr)):
                raise_non_finite(np.asarray(arr).reshape(1, 6), name, "")
    return out[0], out[1], out[2]


@dataclass(frozen=True)
class LegGeometry:
    """Leg vectors at a pose (numpy, for models that need more than lengths).

    Attributes
    ----------
    R: platform orientation, (..., 3, 3).
    r: platform joints relative to the platform origin in the base frame,
       ``R p_i`` [m], (..., 6, 3).
    directions: unit leg vectors ``n_i`` (base → platform), (..., 6, 3).
    lengths: ``l_i`` [m], (..., 6).
    """

    R: Array
    r: Array
    directions: Array
    lengths: Array


def leg_geometry(design: PlatformDesign, pose: ArrayLike) -> LegGeometry:
    """Rotation, joint offsets, leg directions and lengths at pose(s) (..., 6)."""
    from .rotations import matrix_from_euler

    P = as_pose_array(pose)
    R = matrix_from_euler(P[..., 3:])
    r = np.einsum("...ab,ib->...ia", R, design.platform_joints)
    L = P[..., None, :3] + r - design.base_joints
    lengths = np.linalg.norm(L, axis=-1)
    return LegGeometry(R=R, r=r, directions=L / lengths[..., None], lengths=lengths)


# ------------------------------------------------------------------ forward kinematics

#: FK status codes (``FKResult.status``).
FK_CONVERGED = 0
FK_MAX_ITERATIONS = 1
FK_SINGULAR = 2
FK_NON_FINITE = 3
FK_TURNING_POINT = TRACK_TURNING_POINT
FK_OTHER_SIDE = 5
_FK_STATUS_TEXT = {
    FK_CONVERGED: "converged",
    FK_MAX_ITERATIONS: "did not converge within the iteration limit",
    FK_SINGULAR: "hit a singular Jacobian",
    FK_NON_FINITE: "produced a non-finite iterate",
    FK_TURNING_POINT: "found no assembly on the guess's side of a singularity (the "
                      "leg-length path from the guess folds back)",
    FK_OTHER_SIDE: "converged, but across a singularity from the guess (det J⁻¹ changed "
                   "sign; the guess's own branch folds back before these lengths)",
}
_FK_METHODS = {"auto": 0, "newton": 1, "track": 2}
#: Path steps the tracker may take per sample (docs/kinematics.md).
_TRACK_MAX_STEPS = 400


@dataclass(frozen=True)
class FKResult:
    """Result of :func:`forward_kinematics` (arrays over the batch shape).

    Attributes
    ----------
    pose: the pose found [m, rad], (..., 6).
    converged: True where ``residual <= tol`` (status 0 or 5), (...).
    iterations: linear solves used (Newton's iterations plus, where the tracker
        ran, its predictor and corrector solves), (...).
    residual: max |l_i(pose) − l_i| [m], (...).
    distance_from_guess: translation between guess and result [m], (...).
    rotation_from_guess: rotation angle between guess and result [rad], (...).
    status: 0 converged, 1 iteration limit, 2 singular Jacobian, 3 non-finite,
        4 turning point (no assembly reached on the guess's side of
        ``det J⁻¹ = 0``), 5 converged across ``det J⁻¹ = 0`` from the guess
        (docs/kinematics.md).
    """

    pose: Array
    converged: NDArray[np.bool_]
    iterations: NDArray[np.int64]
    residual: Array
    distance_from_guess: Array
    rotation_from_guess: Array
    status: NDArray[np.int64]

    def message(self) -> str:
        """One line describing the worst sample."""
        flat = np.atleast_1d(self.residual).ravel()
        k = int(np.argmax(flat))
        st = int(np.atleast_1d(self.status).ravel()[k])
        return (f"forward kinematics {_FK_STATUS_TEXT[st]} (sample {k}: residual "
                f"{flat[k]:.3e} m after {int(np.atleast_1d(self.iterations).ravel()[k])} "
                "iterations)")


@kernel
def _newton_into(target: Array, b: Array, p: Array, tol: float, max_iter: int,
                 max_step_m: float, max_step_rad: float, x: Array, err: float, R: Array,
                 r: Array, n: Array, lengths: Array, f: Array, A: Array, step: Array,
                 trial: Array) -> tuple[int, int, float, int]:
    """Safeguarded Newton–Raphson in place from ``x`` (``r``, ``n``, ``f`` and
    ``err`` those of :func:`fk_residual` at it): ``(status, iterations,
    residual, side)`` with ``side`` the sign of ``det J⁻¹`` at the start (from
    the first factorisation; 0 if none was made); on return ``r`` and ``n``
    are those of ``x``."""
    it = 0
    side = 0
    while True:
        if err <= tol:
            return FK_CONVERGED, it, err, side
        if it >= max_iter:
            return FK_MAX_ITERATIONS, it, err, side
        it += 1
        euler_jacobian_into(x, r, n, A)
        for i in range(6):
            f[i] = -f[i]
        sign_a = solve6_sign(A, f, step)
        if sign_a == 0:
            return FK_SINGULAR, it, err, side
        if it == 1:
            # det A = det J⁻¹ · cos(pitch) (A's angular columns are J⁻¹'s times E)
            side = sign_a if math.cos(x[4]) > 0.0 else -sign_a
        # Safeguard 1: cap the step so one iteration cannot jump to another
        # assembly mode of the platform.
        tn = math.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2)
        an = math.sqrt(step[3] ** 2 + step[4] ** 2 + step[5] ** 2)
        scale = 1.0
        if tn > max_step_m:
            scale = min(scale, max_step_m / tn)
        if an > max_step_rad:
            scale = min(scale, max_step_rad / an)
        # Safeguard 2: backtracking line search on the max residual.
        accepted = False
        e_new = err
        for _ in range(30):
            for j in range(6):
                trial[j] = x[j] + scale * step[j]
            e_new = fk_residual(trial, b, p, target, R, r, n, lengths, f)
            if math.isfinite(e_new) and e_new < err:
                accepted = True
                break
            scale *= 0.5
        if not accepted:
            # No decrease possible in double precision: stop where we are.
            err = fk_residual(x, b, p, target, R, r, n, lengths, f)
            return (FK_CONVERGED if err <= tol else FK_MAX_ITERATIONS), it, err, side
        x[:] = trial
        err = e_new


@kernel
def _fk_kernel(targets: Array, guesses: Array, b: Array, p: Array, tol: float,
               max_iter: int, max_step_m: float, max_step_rad: float, method: int,
               poses: Array, iters: NDArray[np.int64], resid: Array,
               status: NDArray[np.int64], converged: NDArray[np.bool_], dist: Array,
               rot: Array) -> None:
    """FK per sample (``method``: 0 auto, 1 Newton only, 2 tracker only; see
    :func:`forward_kinematics`); ``guesses`` has one row (shared) or one per sample.

    Also writes the translation ``dist`` [m] and rotation angle ``rot`` [rad]
    between each guess and its result (here, not in numpy: for one pose the
    numpy calls cost more than the solve).
    """
    R = np.empty((3, 3))
    Rg = np.empty((3, 3))
    r = np.empty((6, 3))
    n = np.empty((6, 3))
    lengths = np.empty(6)
    f = np.empty(6)
    A = np.empty((6, 6))
    step = np.empty(6)
    trial = np.empty(6)
    tracked = np.empty(6)
    shared = guesses.shape[0] == 1
    for k in range(targets.shape[0]):
        g = guesses[0] if shared else guesses[k]
        x = poses[k]
        x[:] = g
        ok = True
        for j in range(6):
            if not (math.isfinite(x[j]) and math.isfinite(targets[k, j])):
                ok = False
        if not ok:
            status[k] = FK_NON_FINITE
            converged[k] = False
            iters[k] = 0
            resid[k] = np.inf
            dist[k] = np.nan
            rot[k] = np.nan
            continue
        st, it, err = FK_MAX_ITERATIONS, 0, np.inf
        if method != 2:
            err = fk_residual(x, b, p, targets[k], R, r, n, lengths, f)
            st, it, err, side = _newton_into(targets[k], b, p, tol, max_iter, max_step_m,
                                             max_step_rad, x, err, R, r, n, lengths, f, A,
                                             step, trial)
            # Newton's answer stands if it converged without crossing det J⁻¹ = 0
            # (docs/kinematics.md); otherwise the tracker defines the assembly.
            if method == 1 or (st == FK_CONVERGED
                               and (it == 0 or det_sign(r, n, A) == side)):
                method_done = True
            else:
                method_done = False
        else:
            method_done = False
        if not method_done:
            t_st, t_it, t_err = track_into(targets[k], g, b, p, tol, _TRACK_MAX_STEPS,
                                           max_step_m, max_step_rad, tracked)
            it += t_it
            if t_st == TRACK_CONVERGED:
                x[:] = tracked
                st, err = FK_CONVERGED, t_err
            elif st == FK_CONVERGED:
                # Newton converged across det J⁻¹ = 0 and the guess's own branch
                # folds back before these lengths: keep Newton's pose, say so.
                st = FK_OTHER_SIDE
            elif method == 2 or t_err < err:
                x[:] = tracked
                st, err = t_st, t_err
        iters[k] = it
        resid[k] = err
        status[k] = st
        converged[k] = st == FK_CONVERGED or st == FK_OTHER_SIDE
        dist[k] = math.sqrt((x[0] - g[0]) ** 2 + (x[1] - g[1]) ** 2 + (x[2] - g[2]) ** 2)
        # rotation angle of Rgᵀ R: atan2(|skew part|, (trace − 1) / 2), accurate near 0
        rotation_into(g[3], g[4], g[5], Rg)
        rotation_into(x[3], x[4], x[5], R)
        tr = 0.0
        for i in range(3):
            for m in range(3):
                tr += Rg[m, i] * R[m, i]
        sx, sy, sz = 0.0, 0.0, 0.0
        for m in range(3):
            sx += Rg[m, 2] * R[m, 1] - Rg[m, 1] * R[m, 2]
            sy += Rg[m, 0] * R[m, 2] - Rg[m, 2] * R[m, 0]
            sz += Rg[m, 1] * R[m, 0] - Rg[m, 0] * R[m, 1]
        rot[k] = math.atan2(0.5 * math.sqrt(sx * sx + sy * sy + sz * sz), 0.5 * (tr - 1.0))


def forward_kinematics(design: PlatformDesign, lengths: ArrayLike,
                       guess: ArrayLike | None = None, *, tol: float = 1e-12,
                       max_iter: int = 50, max_step_m: float = 0.05,
                       max_step_rad: float = 0.25, strict: bool = False,
                       method: str = "auto") -> FKResult:
    """Platform pose(s) from leg lengths: safeguarded Newton–Raphson, with a
    leg-length continuation from the guess where Newton fails (docs/kinematics.md).

    Parameters
    ----------
    design:
        The platform (any geometry: non-symmetric, joints off a plane).
    lengths:
        Leg lengths [m], shape (..., 6).
    guess:
        Starting pose(s) [m, rad], broadcastable to (..., 6); default the
        design's home pose.  The guess picks the assembly: the one its own
        branch reaches, on its side of the singularity surface ``det J⁻¹ = 0``
        (docs/kinematics.md).  Each Newton step is capped at ``max_step_m``
        [m] and ``max_step_rad`` [rad] and backtracked until the residual
        decreases.
    tol:
        Convergence threshold on max |l_i(pose) − l_i| [m].
    strict:
        Raise :class:`ConvergenceError` instead of returning
        ``converged=False``.
    method:
        ``"auto"`` (default): Newton; where it does not converge or converges
        across ``det J⁻¹ = 0`` from the guess, the tracker follows the
        straight leg-length path from the guess's own lengths to ``lengths``
        (predictor–corrector, adaptive step; bent paths if it folds) and its
        answer is taken.  ``"newton"``: Newton only.  ``"track"``: the
        tracker only.

    Returns
    -------
    FKResult: ``pose``, ``converged``, ``iterations``, ``residual`` [m],
    ``distance_from_guess`` [m], ``rotation_from_guess`` [rad], ``status``.
    A non-converged sample keeps its last iterate and says so.
    """
    targets, batch = as_batch(lengths, "lengths", "[m]")
    bad = _lengths_status(targets)
    if bad == 1:
        raise_non_finite(targets, "lengths", "m")
    if bad == 2:
        k, i = (int(v) for v in np.argwhere(targets <= 0.0)[0])
        raise InputError(f"leg {i} length {targets[k, i]} m (sample {k}) must be > 0")
    if not (tol > 0 and max_iter >= 1 and max_step_m > 0 and max_step_rad > 0):
        raise InputError("tol, max_iter, max_step_m and max_step_rad must be positive")
    if method not in _FK_METHODS:
        raise InputError(f"method {method!r} is not one of {sorted(_FK_METHODS)}")
    guesses = _guess_rows(design, guess, batch)
    n = targets.shape[0]
    poses = np.empty((n, 6))
    iters = np.empty(n, dtype=np.int64)
    resid = np.empty(n)
    status = np.empty(n, dtype=np.int64)
    converged = np.empty(n, dtype=np.bool_)
    dist = np.empty(n)
    rot = np.empty(n)
    _fk_kernel(targets, guesses, design.base_joints, design.platform_joints, float(tol),
               int(max_iter), float(max_step_m), float(max_step_rad), _FK_METHODS[method],
               poses, iters, resid, status, converged, dist, rot)
    result = FKResult(
        pose=poses.reshape(batch + (6,)),
        converged=converged.reshape(batch),
        iterations=iters.reshape(batch),
        residual=resid.reshape(batch),
        distance_from_guess=dist.reshape(batch),
        rotation_from_guess=rot.reshape(batch),
        status=status.reshape(batch),
    )
    if strict and not np.all(converged):
        raise ConvergenceError(result.message() + "; give a guess closer to the true pose")
    return result


def _guess_rows(design: PlatformDesign, guess: ArrayLike | None,
                batch: tuple[int, ...]) -> Array:
    """The guesses as rows (k, 6), validated: one shared row or one per sample."""
    g = design.home_pose if guess is None else np.asarray(guess, dtype=np.float64)
    if g.shape[-1:] != (6,):
        raise InputError(f"guess must have shape (..., 6), got {g.shape}")
    if g.ndim == 1:
        # one guess for every sample: the kernel shares the row (no broadcast copy)
        guesses = np.ascontiguousarray(g).reshape(1, 6)
    else:
        try:
            g_full = np.broadcast_to(g, batch + (6,))
        except ValueError as exc:
            raise InputError(f"guess of shape {g.shape} does not broadcast to the lengths' "
                             f"batch {batch + (6,)}") from exc
        guesses = np.ascontiguousarray(g_full.reshape(-1, 6))
    if not all_finite(guesses):
        raise_non_finite(guesses, "guess", "")
    return guesses


@kernel
def _lengths_status(a: Array) -> int:
    """0 if every length is finite and > 0, 1 if one is non-finite, 2 if one is <= 0."""
    worst = 0
    for v in a.flat:
        if not math.isfinite(v):
            return 1
        if v <= 0.0:
            worst = 2
    return worst
