"""Forward kinematics by continuation in leg-length space (docs/kinematics.md).

Newton's method from a guess converges to *an* assembly; near a singularity
(``det J⁻¹ = 0``, two assemblies merging) its first steps can jump over the
singularity surface and land on the neighbouring assembly.  The tracker here
defines the answer instead of leaving it to Newton's basins: the guess
``x0`` solves ``l(x) = l(x0)`` exactly, and the path ``x(t)`` solving

    l(x(t)) = (1 − t) l(x0) + t l_target,   t: 0 → 1,

is followed with an Euler predictor along the tangent ``A(x) ẋ = l_target −
l(x0)`` (``A = ∂l/∂pose``) and a Newton corrector at fixed ``t``, with an
adaptive step.  Along a regular path ``det J⁻¹`` keeps its sign; a step whose
corrected point has the other sign, or whose corrector does not contract, is
halved.  If the step shrinks to nothing the path has reached a turning point
(it folds back at a singularity: the guess's branch does not reach the target
lengths) and the tracker says so instead of returning a point.

Conventions (docs/conventions.md): pose ``[x, y, z, roll, pitch, yaw]`` [m,
rad], ``R = Rz(yaw) Ry(pitch) Rx(roll)``, ``L_i = x + R p_i − b_i``.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel
from ._types import Array
from .kernels import jacobian_rows_into, legs_into, pivot_row, solve6, swap_rows

__all__ = [
    "TRACK_CONVERGED",
    "TRACK_SINGULAR",
    "TRACK_TURNING_POINT",
    "TRACK_NO_CONVERGENCE",
    "fk_residual",
    "euler_jacobian_into",
    "det6",
    "det_sign",
    "track_into",
]

TRACK_CONVERGED = 0
TRACK_NO_CONVERGENCE = 1
TRACK_SINGULAR = 2
TRACK_TURNING_POINT = 4

#: Smallest path step (in t) before the tracker declares a turning point.
_MIN_STEP = 1e-7
#: Residual [m] the corrector reaches at every intermediate point of the path:
#: tight enough that the corrected point stays on its branch at cond(J⁻¹) 10⁶.
_PATH_TOL = 1e-12
_EPS = 2.220446049250313e-16
#: Corrector iterations per path step; more means the step was too long.
_CORRECTOR_ITERATIONS = 6
#: Bent paths tried (each leg's length up, then down) when the straight one folds.
_DETOURS = 6


@kernel
def fk_residual(pose: Array, b: Array, p: Array, target: Array, R: Array, r: Array,
                n: Array, lengths: Array, f: Array) -> float:
    """``f = l(pose) − target`` [m] (6) and its max norm; fills R, r, n, lengths
    as :func:`stewart.kernels.legs_into` does."""
    legs_into(pose, b, p, R, r, n, lengths)
    worst = 0.0
    for i in range(6):
        f[i] = lengths[i] - target[i]
        worst = max(worst, abs(f[i]))
    return worst


@kernel
def euler_jacobian_into(pose: Array, r: Array, n: Array, A: Array) -> None:
    """``A = ∂l/∂[x, y, z, roll, pitch, yaw]`` (6, 6) at ``pose`` from ``r``,
    ``n`` of :func:`stewart.kernels.legs_into`: the inverse-Jacobian rows with
    their angular part times the Euler-rate matrix ``E`` (``ω = E ė``)."""
    jacobian_rows_into(r, n, A)
    cp, sp = math.cos(pose[4]), math.sin(pose[4])
    cy, sy = math.cos(pose[5]), math.sin(pose[5])
    for i in range(6):
        w0, w1, w2 = A[i, 3], A[i, 4], A[i, 5]
        A[i, 3] = w0 * cy * cp + w1 * sy * cp - w2 * sp
        A[i, 4] = -w0 * sy + w1 * cy
        A[i, 5] = w2


@kernel
def det6(M: Array) -> float:
    """Determinant of a 6×6 matrix by LU with partial pivoting, in place
    (``M`` is overwritten: no allocation on the FK fast path)."""
    det = 1.0
    for c in range(6):
        piv = pivot_row(M, c)
        best = abs(M[piv, c])
        if best == 0.0:
            return 0.0
        if piv != c:
            det = -det
            swap_rows(M, c, piv)
        det *= M[c, c]
        for rr in range(c + 1, 6):
            f = M[rr, c] / M[c, c]
            for j in range(c, 6):
                M[rr, j] -= f * M[c, j]
    return det


@kernel
def det_sign(r: Array, n: Array, J: Array) -> int:
    """Sign (−1, 0, 1) of ``det J⁻¹`` from ``r``, ``n`` of ``legs_into``
    (``J`` is scratch, 6×6, overwritten).  The twist form, not ``A``: its sign does not
    depend on the Euler-angle chart."""
    jacobian_rows_into(r, n, J)
    d = det6(J)
    return 1 if d > 0.0 else (-1 if d < 0.0 else 0)


@kernel
def _correct(y: Array, lt: Array, b: Array, p: Array, tol: float, R: Array, r: Array,
             n: Array, lengths: Array, f: Array, A: Array, step: Array) -> int:
    """Newton on ``l(y) = lt`` in place; the iterations used, −1 if the
    corrections stop contracting (the step left the branch's basin), −2 if
    they reach round-off before ``tol`` (a ``tol`` below what double
    precision resolves)."""
    # residuals this small are round-off of the lengths themselves
    floor = 0.0
    for i in range(6):
        floor = max(floor, 64.0 * _EPS * abs(lt[i]))
    prev = np.inf
    for it in range(_CORRECTOR_ITERATIONS + 1):
        err = fk_residual(y, b, p, lt, R, r, n, lengths, f)
        if not math.isfinite(err):
            return -1
        if err <= tol:
            return it
        if it == _CORRECTOR_ITERATIONS:
            return -2 if err <= floor else -1
        euler_jacobian_into(y, r, n, A)
        for i in range(6):
            f[i] = -f[i]
        if not solve6(A, f, step):
            return -1
        size = 0.0
        for j in range(6):
            size = max(size, abs(step[j]))
        if size > 0.5 * prev:
            return -2 if err <= floor else -1
        prev = size
        for j in range(6):
            y[j] += step[j]
    return -1


@kernel
def _segment(x: Array, l_from: Array, l_to: Array, b: Array, p: Array, side: int, tol: float,
             max_steps: int, max_step_m: float, max_step_rad: float, R: Array, r: Array,
             n: Array, lengths: Array, f: Array, A: Array, scratch: Array) -> tuple[int, int]:
    """Track ``x`` (solving ``l(x) = l_from``) along the straight path to
    ``l_to``, keeping ``sign det J⁻¹ = side``; ``(status, linear solves)``."""
    v = scratch[0]
    step = scratch[1]
    y = scratch[2]
    lt = scratch[3]
    delta = scratch[4]
    for i in range(6):
        delta[i] = l_to[i] - l_from[i]
    t = 0.0
    h = 1.0
    solves = 0
    steps = 0
    while t < 1.0:
        if steps >= max_steps:
            return TRACK_NO_CONVERGENCE, solves
        steps += 1
        # predictor: the tangent at x, the step capped in pose space
        legs_into(x, b, p, R, r, n, lengths)
        euler_jacobian_into(x, r, n, A)
        solves += 1
        if not solve6(A, delta, v):
            return TRACK_TURNING_POINT, solves
        h = min(h, 1.0 - t)
        tn = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        an = math.sqrt(v[3] ** 2 + v[4] ** 2 + v[5] ** 2)
        if h * tn > max_step_m:
            h = max_step_m / tn
        if h * an > max_step_rad:
            h = max_step_rad / an
        t_new = 1.0 if h >= 1.0 - t else t + h
        for i in range(6):
            lt[i] = l_to[i] if t_new == 1.0 else (1.0 - t_new) * l_from[i] + t_new * l_to[i]
            y[i] = x[i] + (t_new - t) * v[i]
        used = _correct(y, lt, b, p, tol if t_new == 1.0 else max(tol, _PATH_TOL), R, r, n,
                        lengths, f, A, step)
        if used == -2 and t_new == 1.0:
            # at the end, on the branch, but tol is below round-off: say so
            legs_into(y, b, p, R, r, n, lengths)
            if det_sign(r, n, A) == side:
                x[:] = y
                return TRACK_NO_CONVERGENCE, solves + _CORRECTOR_ITERATIONS
        if used >= 0:
            solves += used
            legs_into(y, b, p, R, r, n, lengths)
            if det_sign(r, n, A) == side:
                x[:] = y
                t = t_new
                if used <= 2:
                    h = 2.0 * h
                continue
        h = 0.5 * h
        if h < _MIN_STEP:
            return TRACK_TURNING_POINT, solves
    return TRACK_CONVERGED, solves


@kernel
def track_into(target: Array, guess: Array, b: Array, p: Array, tol: float, max_steps: int,
               max_step_m: float, max_step_rad: float, x: Array) -> tuple[int, int, float]:
    """Follow the leg-length path from ``guess`` to ``target`` [m] (module
    docstring); the pose reached goes into ``x`` (6).

    Returns ``(status, iterations, residual)``: status 0 converged to ``tol``
    [m]; 1 step limit or ``tol`` below round-off (``x`` the last point); 2
    singular Jacobian at the guess, 4 turning point (``x`` the guess, for
    these two); iterations counts linear solves.
    """
    R = np.empty((3, 3))
    r = np.empty((6, 3))
    n = np.empty((6, 3))
    lengths = np.empty(6)
    f = np.empty(6)
    A = np.empty((6, 6))
    scratch = np.empty((5, 6))
    l0 = np.empty(6)
    mid = np.empty(6)
    x[:] = guess
    legs_into(x, b, p, R, r, n, l0)
    side = det_sign(r, n, A)
    if side == 0:
        return TRACK_SINGULAR, 0, fk_residual(x, b, p, target, R, r, n, lengths, f)
    st, solves = _segment(x, l0, target, b, p, side, tol, max_steps, max_step_m, max_step_rad,
                          R, r, n, lengths, f, A, scratch)
    rho = 0.0
    for i in range(6):
        rho = max(rho, abs(target[i] - l0[i]))
    k = 0
    while st == TRACK_TURNING_POINT and k < 2 * _DETOURS:
        # the straight path folds: go round by a bent one, l0 -> mid -> target
        for i in range(6):
            mid[i] = 0.5 * (l0[i] + target[i])
        mid[k // 2] += rho if k % 2 == 0 else -rho
        k += 1
        x[:] = guess
        st, used = _segment(x, l0, mid, b, p, side, max(tol, _PATH_TOL), max_steps,
                            max_step_m, max_step_rad, R, r, n, lengths, f, A, scratch)
        solves += used
        if st == TRACK_CONVERGED:
            st, used = _segment(x, mid, target, b, p, side, tol, max_steps, max_step_m,
                                max_step_rad, R, r, n, lengths, f, A, scratch)
            solves += used
    if st != TRACK_CONVERGED and st != TRACK_NO_CONVERGENCE:
        x[:] = guess
    return st, solves, fk_residual(x, b, p, target, R, r, n, lengths, f)
