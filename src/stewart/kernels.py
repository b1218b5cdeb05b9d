"""Compiled building blocks shared by the kinematics, dynamics, workspace,
control and safety kernels (numba, ``stewart._jit.kernel``).

They work on one pose at a time and write into caller-owned arrays (the
``_into`` suffix) so the kernels that call them allocate nothing per sample.
Conventions (docs/conventions.md): ``R = Rz(yaw) Ry(pitch) Rx(roll)``, leg i
joins base joint ``b_i`` to platform joint ``p_i``, ``L_i = x + R p_i − b_i``.
"""

from __future__ import annotations

import math

from ._jit import inline_kernel, kernel
from ._types import Array

__all__ = [
    "pivot_row",
    "swap_rows",
    "all_finite",
    "rotation_into",
    "euler_into",
    "legs_into",
    "leg_vector",
    "leg_vector_of",
    "body_accel_into",
    "jacobian_rows_into",
    "solve6",
    "solve6_sign",
    "solve6_in_place",
    "solve6_lanes",
]


@kernel
def all_finite(a: Array) -> bool:
    """True if every entry of ``a`` (any shape) is finite."""
    for v in a.flat:
        if not math.isfinite(v):
            return False
    return True


@kernel
def rotation_into(roll: float, pitch: float, yaw: float, R: Array) -> None:
    """Write ``Rz(yaw) Ry(pitch) Rx(roll)`` (angles [rad]) into ``R`` (3, 3)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    R[0, 0] = cy * cp
    R[0, 1] = -sy * cr + cy * sp * sr
    R[0, 2] = sy * sr + cy * sp * cr
    R[1, 0] = sy * cp
    R[1, 1] = cy * cr + sy * sp * sr
    R[1, 2] = -cy * sr + sy * sp * cr
    R[2, 0] = -sp
    R[2, 1] = cp * sr
    R[2, 2] = cp * cr


@kernel
def euler_into(r00: float, r10: float, r20: float, r11: float, r12: float, r21: float,
               r22: float, out: Array) -> None:
    """ZYX Euler angles ``[roll, pitch, yaw]`` [rad] of a rotation matrix (its
    entries ``r<row><col>``) into ``out[3:6]``, as
    :func:`stewart.rotations.euler_from_matrix` (gimbal lock: yaw := 0)."""
    cp = math.sqrt(r21 * r21 + r22 * r22)
    if cp < 1e-9:
        out[3] = math.atan2(-r12, r11)
        out[5] = 0.0
    else:
        out[3] = math.atan2(r21, r22)
        out[5] = math.atan2(r10, r00)
    out[4] = math.atan2(-r20, cp)


@kernel
def legs_into(pose: Array, b: Array, p: Array, R: Array, r: Array, n: Array,
              lengths: Array) -> None:
    """For one pose [m, rad]: R (3, 3), r_i = R p_i [m] (6, 3), the unit leg
    directions n_i (6, 3) and the lengths l_i [m] (6) (outputs written in place)."""
    rotation_into(pose[3], pose[4], pose[5], R)
    for i in range(6):
        sq = 0.0
        for a in range(3):
            ra = R[a, 0] * p[i, 0] + R[a, 1] * p[i, 1] + R[a, 2] * p[i, 2]
            r[i, a] = ra
            la = pose[a] + ra - b[i, a]
            n[i, a] = la
            sq += la * la
        length = math.sqrt(sq)
        lengths[i] = length
        for a in range(3):
            n[i, a] /= length


@inline_kernel
def leg_vector(R: Array, x: Array, pi: Array, bi: Array
               ) -> tuple[float, float, float, float, float, float]:
    """``r = R p_i`` and the leg vector ``L = x + r − b_i`` [m] of one leg, as
    six scalars ``(r0, r1, r2, L0, L1, L2)``: the start of the per-leg
    computations on scalars (the dynamics' leg state, the model plant's leg
    length and rate).  Inlined: the callers keep the six in registers."""
    return leg_vector_of((R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0],
                          R[2, 1], R[2, 2]), (x[0], x[1], x[2]), pi, bi)


@inline_kernel
def leg_vector_of(R: tuple[float, float, float, float, float, float, float, float, float],
                  x: tuple[float, float, float], pi: Array, bi: Array
                  ) -> tuple[float, float, float, float, float, float]:
    """:func:`leg_vector` of ``R`` given as its nine entries row by row and
    ``x`` [m] as three scalars: for kernels that hold the platform's state in
    registers (the inverse dynamics runs it for many samples at once,
    docs/performance.md "Round 8")."""
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
    r0 = R00 * pi[0] + R01 * pi[1] + R02 * pi[2]
    r1 = R10 * pi[0] + R11 * pi[1] + R12 * pi[2]
    r2 = R20 * pi[0] + R21 * pi[1] + R22 * pi[2]
    return r0, r1, r2, x[0] + r0 - bi[0], x[1] + r1 - bi[1], x[2] + r2 - bi[2]


@kernel
def body_accel_into(w: Array, wd: Array, rho: Array, base: Array, out: Array) -> None:
    """out = base + ω̇ × ρ + ω × (ω × ρ): the acceleration [m/s²] of a point at
    ρ [m] from a reference point accelerating at ``base`` [m/s²] on a body
    turning at ω [rad/s] with ω̇ [rad/s²] (all in the base frame)."""
    c0 = w[1] * rho[2] - w[2] * rho[1]
    c1 = w[2] * rho[0] - w[0] * rho[2]
    c2 = w[0] * rho[1] - w[1] * rho[0]
    out[0] = base[0] + wd[1] * rho[2] - wd[2] * rho[1] + w[1] * c2 - w[2] * c1
    out[1] = base[1] + wd[2] * rho[0] - wd[0] * rho[2] + w[2] * c0 - w[0] * c2
    out[2] = base[2] + wd[0] * rho[1] - wd[1] * rho[0] + w[0] * c1 - w[1] * c0


@kernel
def jacobian_rows_into(r: Array, n: Array, J: Array) -> None:
    """Inverse-Jacobian rows ``[n_iᵀ, (r_i × n_i)ᵀ]`` into ``J`` (6, 6) from
    ``r`` (6, 3) [m] and ``n`` (6, 3) of :func:`legs_into`."""
    for i in range(6):
        J[i, 0] = n[i, 0]
        J[i, 1] = n[i, 1]
        J[i, 2] = n[i, 2]
        J[i, 3] = r[i, 1] * n[i, 2] - r[i, 2] * n[i, 1]
        J[i, 4] = r[i, 2] * n[i, 0] - r[i, 0] * n[i, 2]
        J[i, 5] = r[i, 0] * n[i, 1] - r[i, 1] * n[i, 0]


@kernel
def solve6(A: Array, rhs: Array, x: Array) -> bool:
    """Gaussian elimination with partial pivoting on a 6×6 copy; False if singular."""
    return solve6_sign(A, rhs, x) != 0


@kernel
def swap_rows(M: Array, a: int, b: int) -> None:
    """Exchange rows ``a`` and ``b`` of ``M`` in place (the LU's row pivoting)."""
    for j in range(M.shape[1]):
        t = M[a, j]
        M[a, j] = M[b, j]
        M[b, j] = t


@kernel
def pivot_row(M: Array, c: int) -> int:
    """Partial pivoting of a 6×6 LU: the row ``≥ c`` with the largest
    ``|M[row, c]|`` (the first of equals), shared by the solve, the
    determinant of :mod:`stewart.fk_tracking` and the condition number of
    :mod:`stewart.workspace`."""
    piv = c
    best = abs(M[c, c])
    for rr in range(c + 1, 6):
        if abs(M[rr, c]) > best:
            best = abs(M[rr, c])
            piv = rr
    return piv


@kernel
def solve6_sign(A: Array, rhs: Array, x: Array) -> int:
    """:func:`solve6`, also giving the sign of ``det A`` from its LU factors
    (1 or −1; 0 if singular, ``x`` then unset): forward kinematics compares
    it along its iterates (docs/kinematics.md) at no extra factorisation."""
    return solve6_in_place(A.copy(), rhs.copy(), x)


@inline_kernel
def solve6_in_place(M: Array, y: Array, x: Array) -> int:
    """:func:`solve6_sign` on ``M`` (6, 6) and ``y`` (6) themselves, which it
    overwrites (the LU factors and the forward-substituted right-hand side):
    for a kernel that builds both into scratch arrays per sample and needs
    neither afterwards, without the two copies (docs/performance.md,
    "Supervisor start(), round 5").  The same operations in the same order,
    so the same ``x``, bit for bit."""
    sign = 1
    scale = 0.0
    for i in range(6):
        for j in range(6):
            scale = max(scale, abs(M[i, j]))
    if scale == 0.0:
        return 0
    for c in range(6):
        piv = pivot_row(M, c)
        best = abs(M[piv, c])
        if best <= 1e-13 * scale:
            return 0
        if piv != c:
            sign = -sign
            swap_rows(M, c, piv)
            t = y[c]
            y[c] = y[piv]
            y[piv] = t
        if M[c, c] < 0.0:
            sign = -sign
        for rr in range(c + 1, 6):
            f = M[rr, c] / M[c, c]
            if f != 0.0:
                for j in range(c, 6):
                    M[rr, j] -= f * M[c, j]
                y[rr] -= f * y[c]
    for c in range(5, -1, -1):
        s = y[c]
        for j in range(c + 1, 6):
            s -= M[c, j] * x[j]
        x[c] = s / M[c, c]
    return sign


@inline_kernel
def solve6_lanes(A: Array, y: Array, x: Array, failed: Array, work: Array, n: int) -> None:
    """:func:`solve6_in_place` for ``n`` systems at once, one per last index:
    ``A`` (6, 6, ≥ n) ``[row, column, system]`` and ``y`` (6, ≥ n), which it
    overwrites, the solutions into ``x`` (6, ≥ n) and ``failed[k] = 1.0``
    where system k is singular (where :func:`solve6_in_place` returns 0;
    its ``x`` is then meaningless), else 0.0; ``work`` (4, ≥ n) scratch.

    The same operations on each system in the same order, so the same ``x``
    bit for bit.  Every innermost loop runs over the systems and reads and
    writes one column of each array, and the pivot search, the row exchange
    and the skipped elimination of a zero factor are selects, not branches:
    that lets LLVM run the systems in SIMD lanes (the inverse dynamics'
    solve, docs/performance.md "Round 8").  Only the columns ≥ c of row c and
    its pivot row are exchanged: the columns < c are never read again (the
    sign of the determinant is not kept).
    """
    tol = work[0]
    best = work[1]
    piv = work[2]
    f = work[3]
    for k in range(n):
        tol[k] = 0.0
    for i in range(6):
        for j in range(6):
            for k in range(n):
                tol[k] = max(tol[k], abs(A[i, j, k]))
    for k in range(n):
        failed[k] = 1.0 if tol[k] == 0.0 else 0.0
        tol[k] = 1e-13 * tol[k]
    for c in range(6):
        for k in range(n):
            best[k] = abs(A[c, c, k])
            piv[k] = c
        for rr in range(c + 1, 6):
            for k in range(n):
                v = abs(A[rr, c, k])
                better = v > best[k]
                best[k] = v if better else best[k]
                piv[k] = rr if better else piv[k]
        for k in range(n):
            failed[k] = 1.0 if best[k] <= tol[k] else failed[k]
        for rr in range(c + 1, 6):
            for j in range(c, 6):
                for k in range(n):
                    a = A[c, j, k]
                    b = A[rr, j, k]
                    swap = piv[k] == rr
                    A[c, j, k] = b if swap else a
                    A[rr, j, k] = a if swap else b
            for k in range(n):
                a = y[c, k]
                b = y[rr, k]
                swap = piv[k] == rr
                y[c, k] = b if swap else a
                y[rr, k] = a if swap else b
        for rr in range(c + 1, 6):
            for k in range(n):
                f[k] = A[rr, c, k] / A[c, c, k]
            for j in range(c, 6):
                for k in range(n):
                    v = A[rr, j, k]
                    A[rr, j, k] = v if f[k] == 0.0 else v - f[k] * A[c, j, k]
            for k in range(n):
                v = y[rr, k]
                y[rr, k] = v if f[k] == 0.0 else v - f[k] * y[c, k]
    for c in range(5, -1, -1):
        for k in range(n):
            x[c, k] = y[c, k]
        for j in range(c + 1, 6):
            for k in range(n):
                x[c, k] -= A[c, j, k] * x[j, k]
        for k in range(n):
            x[c, k] = x[c, k] / A[c, c, k]
