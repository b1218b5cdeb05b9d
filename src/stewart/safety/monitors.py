"""The per-tick monitors of the supervisor and their compiled kernels
(docs/safety.md, "What is checked, and when").

Each limit is a monitor with a name and its own parameters (a small frozen
dataclass built from :class:`~stewart.safety.SafetyLimits`): the cheap screen
of every reference (:class:`ReferenceScreen`), the following error and the
rate lag, the force limit and the actuators' force tracking, the controller's
state, the tick timing and the stream's age.  A condition that must last
(following error, rate lag, force saturation, force tracking) is timed by one
:class:`Persistence`.  A monitor returns a typed :class:`Trip` only when its
limit is exceeded; the supervisor applies it.

Each monitor's compiled check works on the supervisor's :class:`TickState`
(its parameters and its timer are slots there); :mod:`stewart.safety.fused`
runs them all in one compiled call per hook while RUNNING (docs/performance.md,
"Supervisor per tick (helper round 3)"); the general path names whatever does
not pass.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._jit import inline_kernel, kernel
from .._types import Array
from ..control.base import LegReference
from ..design import PlatformDesign
from ..errors import InputError
from ..kernels import all_finite, leg_vector_of, legs_into, rotation_into
from ..workspace import REASONS, PoseValidator, WorkspaceLimits, check_pose
from . import tickstate as ts
from .limits import SafetyLimits
from .states import Reason
from .tickstate import TickState, deadline_step, timer_step

__all__ = [
    "CHECK_NAMES",
    "SCREEN_STROKE_MIN",
    "SCREEN_STROKE_MAX",
    "SCREEN_SPEED",
    "SCREEN_ACCELERATION",
    "SCREEN_LEG_STEP",
    "SCREEN_TRANSLATION_STEP",
    "SCREEN_ROTATION_STEP",
    "SCREEN_TOLERANCE",
    "SCREEN_STEPS",
    "SCREEN_SIZE",
    "SCREEN_WORK",
    "screen_kernel",
    "screen_proven",
    "screen_batch",
    "monitor_kernel",
    "force_kernel",
    "state_kernel",
    "following_step",
    "rate_step",
    "TickCheck",
    "TICK_OK",
    "Trip",
    "Persistence",
    "ScreenParams",
    "ReferenceScreen",
    "FollowingParams",
    "FollowingMonitor",
    "RateFollowingParams",
    "RateFollowingMonitor",
    "ForceLimitParams",
    "ForceLimitMonitor",
    "ForceTrackingParams",
    "ForceTrackingMonitor",
    "ControllerStateMonitor",
    "DeadlineParams",
    "DeadlineMonitor",
    "StreamWatch",
]

#: Per-tick check codes of :func:`screen_kernel` (see :class:`TickCheck`).
CHECK_NAMES = ("ok", "non_finite", "stroke_min", "stroke_max", "inconsistent", "speed",
               "acceleration", "leg_step", "translation_step", "rotation_step")

#: Indices of the screen's parameter vector (:meth:`ScreenParams.vector`).
SCREEN_STROKE_MIN = 0
SCREEN_STROKE_MAX = 1
SCREEN_SPEED = 2
SCREEN_ACCELERATION = 3
SCREEN_LEG_STEP = 4
SCREEN_TRANSLATION_STEP = 5
SCREEN_ROTATION_STEP = 6
SCREEN_TOLERANCE = 7
SCREEN_STEPS = 8  #: how many ticks' steps are allowed (1, 2 or 3)
SCREEN_SIZE = 9
#: Scratch floats :func:`screen_kernel` needs (its 3×3, 6×3 and (6,) work arrays).
SCREEN_WORK = 69


# ====================================================================== kernels

# The per-tick kernels loop over the legs as ``range(arr.shape[0])``, not
# ``range(6)``: LLVM cannot see that trip count, so it keeps those loops rolled
# instead of unrolling them six times; the per-tick code runs once per tick,
# after a MuJoCo step has evicted it from the instruction cache, so its size
# costs more than its loop counters (docs/performance.md, "Round 8").


@inline_kernel
def _screen_values(lengths: Array, rates: Array, accs: Array, pose: Array, twist: Array,
                   twist_dot: Array, par: Array, out: Array) -> int:
    """The screen's first checks (codes 1–3: finite, stroke); resets ``out``."""
    out[0] = 0.0
    out[1] = 0.0
    out[2] = -1.0
    out[3] = 0.0
    for i in range(lengths.shape[0]):
        if not (math.isfinite(lengths[i]) and math.isfinite(rates[i])
                and math.isfinite(accs[i]) and math.isfinite(pose[i])
                and math.isfinite(twist[i]) and math.isfinite(twist_dot[i])):
            out[2] = i
            return 1
    for i in range(lengths.shape[0]):
        if lengths[i] < par[SCREEN_STROKE_MIN]:
            out[0], out[1], out[2] = lengths[i], par[SCREEN_STROKE_MIN], i
            return 2
        if lengths[i] > par[SCREEN_STROKE_MAX]:
            out[0], out[1], out[2] = lengths[i], par[SCREEN_STROKE_MAX], i
            return 3
    return 0


@inline_kernel
def _screen_legs(lengths: Array, rates: Array, accs: Array, last_lengths: Array, par: Array,
                 out: Array) -> int:
    """The screen's leg checks (codes 5–7: speed, acceleration, leg step)."""
    n = par[SCREEN_STEPS]
    for i in range(lengths.shape[0]):
        if abs(rates[i]) > par[SCREEN_SPEED]:
            out[0], out[1], out[2] = rates[i], par[SCREEN_SPEED], i
            return 5
    for i in range(lengths.shape[0]):
        if abs(accs[i]) > par[SCREEN_ACCELERATION]:
            out[0], out[1], out[2] = accs[i], par[SCREEN_ACCELERATION], i
            return 6
    for i in range(lengths.shape[0]):
        d = abs(lengths[i] - last_lengths[i])
        if d > par[SCREEN_LEG_STEP] * n:
            out[0], out[1], out[2] = d, par[SCREEN_LEG_STEP] * n, i
            return 7
    return 0


@inline_kernel
def _screen_trusted(pose: Array, trusted: Array, out: Array) -> None:
    """``out[3]``: 1 if ``pose`` equals ``trusted`` (the validated row) value for value."""
    same = 1.0
    for i in range(pose.shape[0]):
        if pose[i] != trusted[i]:
            same = 0.0
    out[3] = same


@inline_kernel
def _screen_consistent(lengths: Array, pose: Array, b: Array, p: Array, par: Array,
                       out: Array, R: Array, r: Array, nn: Array, ik: Array) -> int:
    """The consistency check (code 4: ``|l − IK(pose)| ≤ tol``), with the
    work arrays of ``legs_into`` (``R`` = R(pose) for the rotation step)."""
    legs_into(pose, b, p, R, r, nn, ik)
    for i in range(6):
        d = abs(ik[i] - lengths[i])
        if not d <= par[SCREEN_TOLERANCE]:
            out[0], out[1], out[2] = d, par[SCREEN_TOLERANCE], i
            return 4
    return 0


@inline_kernel
def _screen_translation(pose: Array, last_pose: Array, par: Array, out: Array) -> int:
    """The translation step from ``last_pose`` (code 8)."""
    n = par[SCREEN_STEPS]
    dx = pose[0] - last_pose[0]
    dy = pose[1] - last_pose[1]
    dz = pose[2] - last_pose[2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > par[SCREEN_TRANSLATION_STEP] * n:
        out[0], out[1] = dist, par[SCREEN_TRANSLATION_STEP] * n
        return 8
    return 0


@inline_kernel
def _screen_rotation(R: Array, Rl: Array, Q: Array, par: Array, out: Array) -> int:
    """The rotation step (code 9) from R(last pose) ``Rl`` to R(pose) ``R``
    (``Q``: work (3, 3))."""
    n = par[SCREEN_STEPS]
    # geodesic angle of R_lastᵀ R: atan2 of the skew part, accurate near 0
    for a in range(3):
        for c in range(3):
            s = 0.0
            for k in range(3):
                s += Rl[k, a] * R[k, c]
            Q[a, c] = s
    sx = Q[2, 1] - Q[1, 2]
    sy = Q[0, 2] - Q[2, 0]
    sz = Q[1, 0] - Q[0, 1]
    ang = math.atan2(0.5 * math.sqrt(sx * sx + sy * sy + sz * sz),
                     0.5 * (Q[0, 0] + Q[1, 1] + Q[2, 2] - 1.0))
    if ang > par[SCREEN_ROTATION_STEP] * n:
        out[0], out[1] = ang, par[SCREEN_ROTATION_STEP] * n
        return 9
    return 0


@kernel
def screen_kernel(lengths: Array, rates: Array, accs: Array, pose: Array, twist: Array,
                   twist_dot: Array, last_pose: Array, last_lengths: Array, trusted: Array,
                   b: Array, p: Array, par: Array, out: Array, work: Array) -> int:
    """The cheap per-tick checks of one reference; returns a code (``CHECK_NAMES``).

    ``par`` is :meth:`ScreenParams.vector` (indices ``SCREEN_*``; the steps are
    multiplied by ``par[SCREEN_STEPS]``).  ``out = [value, limit, leg, trusted]``;
    ``trusted`` is 1 if ``pose`` equals ``trusted`` bit for bit (a row of the
    validated batch).  ``work``: ``SCREEN_WORK`` scratch floats (no allocation
    per tick).
    """
    code = _screen_values(lengths, rates, accs, pose, twist, twist_dot, par, out)
    if code != 0:
        return code
    R = work[0:9].reshape((3, 3))
    code = _screen_consistent(lengths, pose, b, p, par, out, R, work[9:27].reshape((6, 3)),
                              work[27:45].reshape((6, 3)), work[45:51])
    if code != 0:
        return code
    code = _screen_legs(lengths, rates, accs, last_lengths, par, out)
    if code != 0:
        return code
    code = _screen_translation(pose, last_pose, par, out)
    if code != 0:
        return code
    Rl = work[51:60].reshape((3, 3))
    rotation_into(last_pose[3], last_pose[4], last_pose[5], Rl)
    code = _screen_rotation(R, Rl, work[60:69].reshape((3, 3)), par, out)
    if code != 0:
        return code
    _screen_trusted(pose, trusted, out)
    return 0


@inline_kernel
def screen_proven(lengths: Array, rates: Array, accs: Array, pose: Array, twist: Array,
                  twist_dot: Array, last_lengths: Array, trusted: Array, par: Array,
                  out: Array) -> int:
    """:func:`screen_kernel` of a reference whose pose-only checks the batch
    validation proved (docs/safety.md, "What the batch proves and what is
    still checked per tick"): the consistency of ``lengths`` with ``pose`` and
    the translation and rotation steps from the previous pose are not
    recomputed — the caller has made sure that ``pose``, ``lengths`` and the
    previous pose and lengths are the validated rows k and k − 1 and that the
    limits are the validated ones.  Every other check runs, in the same order;
    the same code and ``out`` as :func:`screen_kernel` on such a reference."""
    code = _screen_values(lengths, rates, accs, pose, twist, twist_dot, par, out)
    if code != 0:
        return code
    code = _screen_legs(lengths, rates, accs, last_lengths, par, out)
    if code != 0:
        return code
    _screen_trusted(pose, trusted, out)
    return 0


#: Rows per block of :func:`screen_batch`'s first pass (its work arrays, ≈ 10 KB,
#: stay in the first-level cache).
SCREEN_BLOCK = 64


@inline_kernel
def _screen_rows(L: Array, Ld: Array, Ldd: Array, P: Array, T: Array, D: Array,
                 k_start: int, k_end: int, last_pose: Array, last_len: Array, b: Array,
                 p: Array, par: Array, out: Array, work: Array) -> int:
    """:func:`screen_kernel`'s checks on rows ``k_start`` … ``k_end − 1``, each
    against the one before (row ``k_start`` against ``last_pose``/``last_len``,
    whose rotation ``work[51:60]`` holds); the first failing code, its row in
    ``out[4]``, or 0.

    The same checks in the same order as :func:`screen_kernel` row by row, its
    pieces inlined here only (inlined into the compiled ticks as well they
    made the chunk slower, docs/performance.md, "Supervisor per tick, round
    4"), and R(row k − 1) for the rotation step is the R(pose) the
    consistency check of row k − 1 computed — the same kernel
    (``rotation_into``) on the same pose, so the same numbers — instead of
    computed again (docs/performance.md, "Supervisor start(), round 5").
    """
    R = work[0:9].reshape((3, 3))
    r = work[9:27].reshape((6, 3))
    nn = work[27:45].reshape((6, 3))
    ik = work[45:51]
    Rl = work[51:60].reshape((3, 3))
    Q = work[60:69].reshape((3, 3))
    for k in range(k_start, k_end):
        pose = P[k]
        lengths = L[k]
        code = _screen_values(lengths, Ld[k], Ldd[k], pose, T[k], D[k], par, out)
        if code == 0:
            code = _screen_consistent(lengths, pose, b, p, par, out, R, r, nn, ik)
        if code == 0:
            code = _screen_legs(lengths, Ld[k], Ldd[k], last_len, par, out)
        if code == 0:
            code = _screen_translation(pose, last_pose, par, out)
        if code == 0:
            code = _screen_rotation(R, Rl, Q, par, out)
        if code != 0:
            out[4] = k
            return code
        _screen_trusted(pose, pose, out)
        for i in range(3):
            for j in range(3):
                Rl[i, j] = R[i, j]
        last_pose = pose
        last_len = lengths
    return 0


#: Rows of :func:`screen_batch`'s block array: R (9, row by row), pose (6),
#: leg lengths (6), rates (6), accelerations (6), and the finiteness sum (1).
_SB_R, _SB_POSE, _SB_LEN, _SB_RATE, _SB_ACC, _SB_FINITE, _SB_ROWS = 0, 9, 15, 21, 27, 33, 34


@inline_kernel
def _screen_flags(S: Array, n: int, b: Array, p: Array, par: Array, bad: Array,
                  yx: Array) -> None:
    """Whether each of a block's ``n`` rows fails any check of
    :func:`_screen_rows` (``bad[k]`` 1.0, else 0.0), computed for all the rows
    at once in SIMD lanes (docs/performance.md, "Round 8").

    ``S`` (``_SB_ROWS``, n + 1): the block's rows by columns (see ``_SB_*``),
    the row before the block in column 0 and the block's rows in columns
    1 … n.  Each check's value is computed by the same operations in the same
    order as in :func:`_screen_rows` and compared the same way, so a row passes
    here exactly when it passes there.  The loop reads one array and writes two,
    so LLVM's check that they do not overlap stays small enough for it to
    vectorise; the rotation step's ``atan2``, which it cannot run in lanes, is
    taken in a scalar loop of its own (its two arguments through ``yx`` (2, n)).
    """
    smin = par[SCREEN_STROKE_MIN]
    smax = par[SCREEN_STROKE_MAX]
    vmax = par[SCREEN_SPEED]
    amax = par[SCREEN_ACCELERATION]
    tol = par[SCREEN_TOLERANCE]
    steps = par[SCREEN_STEPS]
    leg_step = par[SCREEN_LEG_STEP] * steps
    trans_step = par[SCREEN_TRANSLATION_STEP] * steps
    rot_step = par[SCREEN_ROTATION_STEP] * steps
    for k in range(1, n + 1):
        fail = not S[_SB_FINITE, k] == 0.0
        dx = S[_SB_POSE, k] - S[_SB_POSE, k - 1]
        dy = S[_SB_POSE + 1, k] - S[_SB_POSE + 1, k - 1]
        dz = S[_SB_POSE + 2, k] - S[_SB_POSE + 2, k - 1]
        fail |= math.sqrt(dx * dx + dy * dy + dz * dz) > trans_step
        # Q = R(row before)ᵀ R(row), the rotation step's matrix (entry by entry
        # as _screen_rotation sums it)
        q00 = 0.0
        q01 = 0.0
        q02 = 0.0
        q10 = 0.0
        q11 = 0.0
        q12 = 0.0
        q20 = 0.0
        q21 = 0.0
        q22 = 0.0
        for m in range(3):
            q00 += S[_SB_R + 3 * m, k - 1] * S[_SB_R + 3 * m, k]
            q01 += S[_SB_R + 3 * m, k - 1] * S[_SB_R + 3 * m + 1, k]
            q02 += S[_SB_R + 3 * m, k - 1] * S[_SB_R + 3 * m + 2, k]
            q10 += S[_SB_R + 3 * m + 1, k - 1] * S[_SB_R + 3 * m, k]
            q11 += S[_SB_R + 3 * m + 1, k - 1] * S[_SB_R + 3 * m + 1, k]
            q12 += S[_SB_R + 3 * m + 1, k - 1] * S[_SB_R + 3 * m + 2, k]
            q20 += S[_SB_R + 3 * m + 2, k - 1] * S[_SB_R + 3 * m, k]
            q21 += S[_SB_R + 3 * m + 2, k - 1] * S[_SB_R + 3 * m + 1, k]
            q22 += S[_SB_R + 3 * m + 2, k - 1] * S[_SB_R + 3 * m + 2, k]
        sx = q21 - q12
        sy = q02 - q20
        sz = q10 - q01
        yx[0, k - 1] = 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz)
        yx[1, k - 1] = 0.5 * (q00 + q11 + q22 - 1.0)
        bad[k - 1] = 1.0 if fail else 0.0
    # the leg checks leg by leg (one leg's joints per loop: more of them in one
    # loop kept LLVM from vectorising it)
    for i in range(6):
        pi = p[i]
        bi = b[i]
        for k in range(1, n + 1):
            length = S[_SB_LEN + i, k]
            fail = (length < smin) | (length > smax)
            # the consistency check's inverse kinematics: legs_into's operations
            _r0, _r1, _r2, la0, la1, la2 = leg_vector_of(
                (S[_SB_R, k], S[_SB_R + 1, k], S[_SB_R + 2, k], S[_SB_R + 3, k],
                 S[_SB_R + 4, k], S[_SB_R + 5, k], S[_SB_R + 6, k], S[_SB_R + 7, k],
                 S[_SB_R + 8, k]), (S[_SB_POSE, k], S[_SB_POSE + 1, k], S[_SB_POSE + 2, k]),
                pi, bi)
            sq = 0.0
            sq += la0 * la0
            sq += la1 * la1
            sq += la2 * la2
            fail |= not abs(math.sqrt(sq) - length) <= tol
            fail |= abs(S[_SB_RATE + i, k]) > vmax
            fail |= abs(S[_SB_ACC + i, k]) > amax
            fail |= abs(length - S[_SB_LEN + i, k - 1]) > leg_step
            bad[k - 1] = 1.0 if fail else bad[k - 1]
    for k in range(n):
        if math.atan2(yx[0, k], yx[1, k]) > rot_step:
            bad[k] = 1.0


@inline_kernel
def _screen_block_column(S: Array, c: int, L: Array, Ld: Array, Ldd: Array, P: Array,
                         T: Array, D: Array, k: int, R33: Array) -> None:
    """Row ``k`` of the trajectory into column ``c`` of :func:`screen_batch`'s
    block array: R(pose) by ``rotation_into`` (as the consistency check computes
    it), the pose, lengths, rates, accelerations, and the sum of all 36 values
    times zero (0 when every value is finite, NaN otherwise)."""
    rotation_into(P[k, 3], P[k, 4], P[k, 5], R33)
    for i in range(3):
        for j in range(3):
            S[_SB_R + 3 * i + j, c] = R33[i, j]
    z = 0.0
    for i in range(6):
        S[_SB_POSE + i, c] = P[k, i]
        S[_SB_LEN + i, c] = L[k, i]
        S[_SB_RATE + i, c] = Ld[k, i]
        S[_SB_ACC + i, c] = Ldd[k, i]
        z += L[k, i] * 0.0 + Ld[k, i] * 0.0 + Ldd[k, i] * 0.0 + P[k, i] * 0.0 \
            + T[k, i] * 0.0 + D[k, i] * 0.0
    S[_SB_FINITE, c] = z


@kernel
def screen_batch(L: Array, Ld: Array, Ldd: Array, P: Array, T: Array, D: Array,
                  pose0: Array, len0: Array, b: Array, p: Array, par: Array,
                  out: Array) -> int:
    """:func:`screen_kernel` along a trajectory (each row against the one before,
    row 0 against ``pose0``/``len0``); returns the first failing code, its row in
    ``out[4]`` (every row counts as trusted: it was checked in full before).

    In blocks of :data:`SCREEN_BLOCK` rows: :func:`_screen_flags` finds in SIMD
    lanes whether any row of the block fails a check; only then does
    :func:`_screen_rows`, the checks row by row in their order, run over the
    block to name the first failing row, check, value and limit.  Both compute
    every check's value the same way, so the outcome and ``out`` are what
    :func:`_screen_rows` over the whole trajectory gives (docs/performance.md,
    "Round 8").
    """
    work = np.empty(SCREEN_WORK)
    Rl = work[51:60].reshape((3, 3))
    R33 = np.empty((3, 3))
    nb = SCREEN_BLOCK
    S = np.empty((_SB_ROWS, nb + 1))
    bad = np.empty(nb)
    yx = np.empty((2, nb))
    rotation_into(pose0[3], pose0[4], pose0[5], R33)
    for i in range(3):
        for j in range(3):
            S[_SB_R + 3 * i + j, 0] = R33[i, j]
    for i in range(6):
        S[_SB_POSE + i, 0] = pose0[i]
        S[_SB_LEN + i, 0] = len0[i]
    n_all = P.shape[0]
    for k0 in range(0, n_all, nb):
        n = min(nb, n_all - k0)
        for k in range(n):
            _screen_block_column(S, k + 1, L, Ld, Ldd, P, T, D, k0 + k, R33)
        _screen_flags(S, n, b, p, par, bad, yx)
        failing = False
        for k in range(n):
            if bad[k] != 0.0:
                failing = True
        if failing:
            for i in range(3):
                for j in range(3):
                    Rl[i, j] = S[_SB_R + 3 * i + j, 0]
            if k0 == 0:
                code = _screen_rows(L, Ld, Ldd, P, T, D, 0, n, pose0, len0, b, p, par, out,
                                    work)
            else:
                code = _screen_rows(L, Ld, Ldd, P, T, D, k0, k0 + n, P[k0 - 1], L[k0 - 1], b,
                                    p, par, out, work)
            if code != 0:
                return code
        for i in range(_SB_ROWS):
            S[i, 0] = S[i, n]
    if n_all > 0:
        # what the row-by-row checks leave after a last row that passed
        out[0] = 0.0
        out[1] = 0.0
        out[2] = -1.0
        out[3] = 1.0
    out[4] = -1.0
    return 0


@inline_kernel
def monitor_kernel(lengths: Array, rates: Array, pose: Array, twist: Array, applied: Array,
                    lengths_d: Array, rates_d: Array, tau: float, out: Array) -> int:
    """Measurement finiteness and the following error of one tick.

    Returns -2 if a measured value is not finite, else the worst leg of
    ``max(|e|, |e + τ ė|)`` (``out[0]``; ``out[1] = e`` of that leg) with
    ``e = l − l_d``, ``ė = l̇ − l̇_d``.  ``out[2]`` is the worst rate lag
    ``min(|l̇_d|, sgn(l̇_d)(l̇_d − l̇))`` (the commanded leg speed not delivered),
    ``out[3]`` its leg, ``out[4], out[5]`` that leg's ``l̇_d`` and ``l̇``.
    """
    for i in range(lengths.shape[0]):
        if not (math.isfinite(lengths[i]) and math.isfinite(rates[i])
                and math.isfinite(pose[i]) and math.isfinite(twist[i])
                and math.isfinite(applied[i])):
            return -2
    worst = -1.0
    leg = 0
    lag_worst = -math.inf
    for i in range(lengths.shape[0]):
        e = lengths[i] - lengths_d[i]
        ed = rates[i] - rates_d[i]
        m = max(abs(e), abs(e + tau * ed))
        if not m <= worst:
            worst, leg = m, i
            out[1] = e
        vd = rates_d[i]
        lag = min(abs(vd), -ed if vd > 0.0 else (ed if vd < 0.0 else 0.0))
        if lag > lag_worst:
            lag_worst = lag
            out[3] = i
            out[4] = vd
            out[5] = rates[i]
    out[0] = worst
    out[2] = lag_worst
    return leg


@inline_kernel
def force_kernel(forces: Array, limit: float, sent: Array, applied: Array, tol: float,
                  frac: float, have_sent: bool, out: Array) -> int:
    """Flags: bit 0 a force is non-finite, bit 1 a force exceeds ``limit``, bit 2 an
    applied force differs from the one sent.  ``out = [saturated leg, mismatch leg,
    mismatch N]``."""
    flags = 0
    out[0] = -1.0
    out[1] = -1.0
    out[2] = 0.0
    for i in range(forces.shape[0]):
        f = forces[i]
        if not math.isfinite(f):
            flags |= 1
        elif abs(f) > limit:
            flags |= 2
            out[0] = i
    if have_sent:
        worst = 0.0
        for i in range(forces.shape[0]):
            d = abs(applied[i] - sent[i])
            if not math.isfinite(d):
                d = math.inf
            if d > tol + frac * abs(sent[i]) and d > worst:
                worst = d
                out[1] = i
        if worst > 0.0:
            flags |= 4
            out[2] = worst
    return flags


@inline_kernel
def state_kernel(a: Array, check_norm: bool, bound: float, out: Array) -> int:
    """0 ok, 1 a value is not finite, 2 a row's norm exceeds ``bound``
    (``out = [row, norm]``)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return 1
    if check_norm:
        for i in range(a.shape[0]):
            sq = 0.0
            for j in range(a.shape[1]):
                sq += a[i, j] * a[i, j]
            nrm = math.sqrt(sq)
            if nrm > bound:
                out[0] = i
                out[1] = nrm
                return 2
    return 0


# ====================================================================== results


@dataclass(frozen=True)
class TickCheck:
    """Result of :meth:`~stewart.safety.Supervisor.check_reference` (the per-tick screen).

    ok: the reference may reach the controller unchanged; check: name of the
    first failed check (``"ok"``, a per-tick check, or ``"workspace:<constraint>"``);
    value, limit: the offending value and its limit (SI; for a workspace
    constraint the margin, negative outside, and 0); leg: the leg (−1 if
    none); :attr:`message`: human text (built only when asked for).
    """

    ok: bool
    check: str
    value: float
    limit: float
    leg: int
    text: str = ""
    detail: Any = None

    @property
    def message(self) -> str:
        """What failed, with the value, the limit and what to do."""
        return self.detail.reason() if self.detail is not None else self.text


#: The screen's result for a reference that passes.
TICK_OK = TickCheck(ok=True, check="ok", value=0.0, limit=0.0, leg=-1, text="ok")


@dataclass(frozen=True)
class Trip:
    """A monitor's limit was exceeded: what the supervisor records and does
    (``fault``: FAULT, else SAFE_STOP)."""

    reason: Reason
    message: str
    values: dict[str, Any]
    fault: bool = False


class Persistence:
    """How long a condition has been true: it starts at the first tick it
    holds (:attr:`since` [s]) and is cleared at the first tick it does not.

    The onset lives in slot ``slot`` of the supervisor's :class:`TickState`
    (NaN: not holding), where the fused passes update it with the same rule
    (:func:`~stewart.safety.tickstate.timer_step`)."""

    __slots__ = ("store", "slot")

    def __init__(self, store: TickState, slot: int) -> None:
        self.store = store
        self.slot = slot

    @property
    def since(self) -> float | None:
        """Onset [s] of the condition, None while it does not hold."""
        return self.store.get(self.slot)

    def clear(self) -> None:
        """The condition does not hold (any more)."""
        self.store.put(self.slot, None)

    def update(self, t: float, holds: bool, duration: float, *, active: bool = True) -> bool:
        """The condition's value at tick ``t`` [s]: cleared when it does not
        hold; timed only while ``active``; True once it has held ``duration`` [s]."""
        if not holds:  # timer_step's first case, without a compiled call (the usual one)
            self.store.v[self.slot] = math.nan
            return False
        return bool(timer_step(self.store.v, self.slot, float(t), True, float(duration),
                               bool(active)))

    def elapsed(self, t: float) -> float:
        """How long it has held at ``t`` [s] (after :meth:`update` returned True)."""
        since = self.since
        assert since is not None
        return t - since


# ====================================================================== the screen


@dataclass(frozen=True)
class ScreenParams:
    """The cheap per-tick checks of every reference (SI units)."""

    stroke_min: float
    stroke_max: float
    max_speed: float
    max_acceleration: float
    max_leg_step: float
    max_translation_step: float
    max_rotation_step: float
    consistency_tolerance: float

    @classmethod
    def from_limits(cls, limits: SafetyLimits, design: PlatformDesign,
                    workspace: WorkspaceLimits) -> ScreenParams:
        return cls(stroke_min=workspace.stroke[0], stroke_max=workspace.stroke[1],
                   max_speed=limits.leg_speed(design),
                   max_acceleration=limits.max_leg_acceleration,
                   max_leg_step=limits.max_leg_step,
                   max_translation_step=limits.max_translation_step,
                   max_rotation_step=limits.max_rotation_step,
                   consistency_tolerance=limits.consistency_tolerance)

    def vector(self) -> Array:
        """The kernels' parameter array (indices ``SCREEN_*``; one tick's steps)."""
        par = np.empty(SCREEN_SIZE)
        par[SCREEN_STROKE_MIN] = self.stroke_min
        par[SCREEN_STROKE_MAX] = self.stroke_max
        par[SCREEN_SPEED] = self.max_speed
        par[SCREEN_ACCELERATION] = self.max_acceleration
        par[SCREEN_LEG_STEP] = self.max_leg_step
        par[SCREEN_TRANSLATION_STEP] = self.max_translation_step
        par[SCREEN_ROTATION_STEP] = self.max_rotation_step
        par[SCREEN_TOLERANCE] = self.consistency_tolerance
        par[SCREEN_STEPS] = 1.0
        return par


class ReferenceScreen:
    """The screen of every reference (monitor ``"reference"``): the cheap checks
    in one kernel, and the full :func:`~stewart.workspace.check_pose` of a pose
    that is neither a row of the validated trajectory nor the last one checked.

    ``par``/``info``: the kernels' parameter and output arrays (``info =
    [value, limit, leg, trusted, row or worst leg]``); ``checked_pose``: the
    last pose that passed the full check.
    """

    name = "reference"

    def __init__(self, design: PlatformDesign, limits: SafetyLimits,
                 workspace: WorkspaceLimits, store: TickState) -> None:
        self.design = design
        # views of the supervisor's tick state: the fused pass reads the same
        self.base = store.view(ts.BASE, 18, (6, 3))
        self.base[:] = design.base_joints
        self.plat = store.view(ts.PLAT, 18, (6, 3))
        self.plat[:] = design.platform_joints
        self.par = store.view(ts.PAR, SCREEN_SIZE)
        self.info = store.view(ts.SOUT, 5)
        self.checked_pose = store.view(ts.CHECKED, 6)
        self.work = store.view(ts.WORK, SCREEN_WORK)
        self.nan6 = np.full(6, np.nan)
        self.configure(limits, workspace)

    def configure(self, limits: SafetyLimits, workspace: WorkspaceLimits) -> None:
        """New limits: new parameters; nothing counts as checked any more."""
        self.workspace = workspace
        self.validator = PoseValidator(self.design, workspace)
        self.params = ScreenParams.from_limits(limits, self.design, workspace)
        self.par[:] = self.params.vector()
        self.checked_pose[:] = np.nan  # checked against the old limits

    def set_steps(self, ticks: int) -> Array:
        """Allow ``min(max(ticks, 1), 3)`` ticks' steps; returns ``par``."""
        par = self.par
        par[SCREEN_STEPS] = float(min(max(ticks, 1), 3))
        return par

    def check(self, ref: LegReference, prev: LegReference | None, ticks: int,
              trusted: Array) -> TickCheck:
        """The screen of ``ref`` after ``prev`` (``trusted``: the validated row of
        this tick, or NaN)."""
        par = self.set_steps(ticks)
        if prev is None:
            last_pose, last_len = ref.pose, ref.lengths
        else:
            last_pose, last_len = prev.pose, prev.lengths
        info = self.info
        try:
            code = screen_kernel(ref.lengths, ref.rates, ref.accelerations, ref.pose,
                                 ref.twist, ref.twist_dot, last_pose, last_len, trusted,
                                 self.base, self.plat, par, info, self.work)
        except Exception as exc:  # noqa: BLE001 - wrong shapes/types: not a valid reference
            return TickCheck(ok=False, check="malformed", value=math.nan, limit=math.nan,
                             leg=-1, text=f"malformed reference ({exc}); arrays of "
                             "shape (6,) float64 are required")
        if code != 0:
            return self.describe(code, float(info[0]), float(info[1]), int(info[2]))
        if info[3] == 1.0 or bool((ref.pose == self.checked_pose).all()):
            return TICK_OK
        # the full check in one compiled call; the result object (margins, for
        # the message) only when it fails
        if self.validator.code(ref.pose) != 0:
            chk = check_pose(self.design, ref.pose, self.workspace)
            name = REASONS[int(chk.code)]
            return TickCheck(ok=False, check=f"workspace:{name}", value=math.nan, limit=0.0,
                             leg=int(chk.leg), detail=chk)
        self.checked_pose[:] = ref.pose
        return TICK_OK

    def batch(self, L: Array, Ld: Array, Ldd: Array, P: Array, T: Array, D: Array,
              pose0: Array, len0: Array) -> int:
        """:func:`screen_batch` with one tick's steps (row in ``info[4]``)."""
        return screen_batch(L, Ld, Ldd, P, T, D, pose0, len0, self.base, self.plat,
                            self.set_steps(1), self.info)

    @staticmethod
    def describe(code: int, value: float, limit: float, leg: int) -> TickCheck:
        """The :class:`TickCheck` of a failed kernel check, with its message."""
        name = CHECK_NAMES[code]
        if name == "non_finite":
            msg = (f"leg {leg}: the reference has a non-finite value (length, rate, "
                   "acceleration, pose, twist or twist_dot); check the reference source")
        elif name == "stroke_min":
            msg = (f"leg {leg} desired length {value:.4f} m is below the stroke minimum "
                   f"{limit:.4f} m")
        elif name == "stroke_max":
            msg = (f"leg {leg} desired length {value:.4f} m exceeds the stroke maximum "
                   f"{limit:.4f} m")
        elif name == "inconsistent":
            msg = (f"leg {leg} desired length differs by {value * 1e3:.4f} mm from the inverse "
                   f"kinematics of the desired pose (tolerance {limit * 1e3:.4f} mm); the "
                   "reference is corrupt")
        elif name == "speed":
            msg = (f"leg {leg} desired rate {value:.4f} m/s exceeds the speed limit "
                   f"{limit:.4f} m/s; slow the reference down")
        elif name == "acceleration":
            msg = (f"leg {leg} desired acceleration {value:.4g} m/s^2 exceeds the limit "
                   f"{limit:.4g} m/s^2; smooth the reference")
        elif name == "leg_step":
            msg = (f"leg {leg} desired length jumps {value * 1e3:.4f} mm in one tick (limit "
                   f"{limit * 1e3:.4f} mm); the reference is not continuous")
        elif name == "translation_step":
            msg = (f"desired position jumps {value * 1e3:.4f} mm in one tick (limit "
                   f"{limit * 1e3:.4f} mm); the reference is not continuous")
        else:
            msg = (f"desired orientation turns {math.degrees(value):.4f} deg in one tick "
                   f"(limit {math.degrees(limit):.4f} deg); the reference is not continuous")
        return TickCheck(ok=False, check=name, value=value, limit=limit, leg=leg, text=msg)


# ====================================================================== measured motion


@dataclass(frozen=True)
class FollowingParams:
    """Trip level [m], lookahead ``τ`` [s] and debounce [s] of the following error."""

    limit: float
    lookahead: float
    time: float


@inline_kernel
def following_step(st: Array, t: float) -> bool:
    """The following monitor's tick on :func:`monitor_kernel`'s output in the
    tick state: True once the monitored error has exceeded its limit long enough."""
    return timer_step(st, ts.T_FOLLOW, t, st[ts.MOUT] > st[ts.FOLLOW_LIMIT],
                      st[ts.FOLLOW_TIME], True)


@inline_kernel
def rate_step(st: Array, t: float, live: bool) -> bool:
    """The rate-lag monitor's tick (off while its limit is NaN; timed only
    while ``live``): True once the lag has exceeded its limit long enough."""
    thr = st[ts.RATE_LIMIT]
    holds = not math.isnan(thr) and live and st[ts.MOUT + 2] > thr
    return timer_step(st, ts.T_RATE, t, holds, st[ts.RATE_TIME], True)


class FollowingMonitor:
    """``max(|e|, |e + τ ė|)`` above ``limit`` for ``time`` (``fo`` of
    :func:`monitor_kernel`: ``[monitored, e, ...]``, the tick state's ``MOUT``)."""

    name = "following-error"

    def __init__(self, params: FollowingParams, store: TickState) -> None:
        self.store = store
        self.timer = Persistence(store, ts.T_FOLLOW)
        self.params = params

    @property
    def params(self) -> FollowingParams:
        """The monitor's parameters (written into the tick state)."""
        return self._params

    @params.setter
    def params(self, p: FollowingParams) -> None:
        self._params = p
        v = self.store.v
        v[ts.TAU], v[ts.FOLLOW_LIMIT], v[ts.FOLLOW_TIME] = p.lookahead, p.limit, p.time

    def check(self, t: float, fo: Array, leg: int) -> Trip | None:
        p = self.params
        timer = self.timer
        if not following_step(self.store.v, float(t)):
            return None
        return Trip(Reason.FOLLOWING_ERROR,
                    f"leg {leg} does not follow: monitored error max(|e|, |e + τ ė|) = "
                    f"{fo[0] * 1e3:.2f} mm (e = {fo[1] * 1e3:.2f} mm) above "
                    f"{p.limit * 1e3:.2f} mm for {timer.elapsed(t) * 1e3:.1f} ms; stopping",
                    {"leg": leg, "monitored_error_m": float(fo[0]),
                     "error_m": float(fo[1]), "limit_m": p.limit, "onset_s": timer.since})


@dataclass(frozen=True)
class RateFollowingParams:
    """Trip level of the rate lag [m/s] (None: off) and its debounce [s]."""

    limit: float | None
    time: float


class RateFollowingMonitor:
    """The rate lag ``min(|l̇_d|, sgn(l̇_d)(l̇_d − l̇))`` above ``limit`` for
    ``time`` (``fo[2:6]`` of :func:`monitor_kernel`), while ``live``."""

    name = "rate-following-error"

    def __init__(self, params: RateFollowingParams, store: TickState) -> None:
        self.store = store
        self.timer = Persistence(store, ts.T_RATE)
        self.params = params

    @property
    def params(self) -> RateFollowingParams:
        """The monitor's parameters (written into the tick state)."""
        return self._params

    @params.setter
    def params(self, p: RateFollowingParams) -> None:
        self._params = p
        v = self.store.v
        v[ts.RATE_LIMIT] = math.nan if p.limit is None else p.limit
        v[ts.RATE_TIME] = p.time

    def check(self, t: float, fo: Array, live: bool) -> Trip | None:
        p = self.params
        thr = p.limit
        timer = self.timer
        if not rate_step(self.store.v, float(t), bool(live)):
            return None
        assert thr is not None  # it held
        rl = int(fo[3])
        return Trip(Reason.RATE_FOLLOWING_ERROR,
                    f"leg {rl} does not move as commanded: it runs at "
                    f"{fo[5] * 1e3:.1f} mm/s against {fo[4] * 1e3:.1f} mm/s desired "
                    f"(lag {fo[2] * 1e3:.1f} mm/s above {thr * 1e3:.1f} mm/s for "
                    f"{timer.elapsed(t) * 1e3:.1f} ms); jammed or weak? stopping",
                    {"leg": rl, "rate_error_m_s": float(fo[5] - fo[4]),
                     "rate_lag_m_s": float(fo[2]), "rate_m_s": float(fo[5]),
                     "rate_desired_m_s": float(fo[4]), "limit_m_s": thr,
                     "onset_s": timer.since})


# ====================================================================== forces


@dataclass(frozen=True)
class ForceLimitParams:
    """The force limit [N] and how long a command may saturate it [s]."""

    limit: float
    time: float


class ForceLimitMonitor:
    """A force command beyond ``limit`` (clipped) for ``time`` trips."""

    name = "force-limit"

    def __init__(self, params: ForceLimitParams, store: TickState) -> None:
        self.store = store
        self.timer = Persistence(store, ts.T_SATURATION)
        self.params = params

    @property
    def params(self) -> ForceLimitParams:
        """The monitor's parameters (written into the tick state)."""
        return self._params

    @params.setter
    def params(self, p: ForceLimitParams) -> None:
        self._params = p
        self.store.v[ts.FORCE_LIMIT], self.store.v[ts.SATURATION_TIME] = p.limit, p.time

    def check(self, t: float, saturated: bool, active: bool, leg: int,
              force: float) -> Trip | None:
        """``saturated``: a leg (``leg``, command ``force`` [N]) is beyond the limit;
        timed only while ``active`` (RUNNING)."""
        p = self.params
        timer = self.timer
        if not timer.update(t, saturated, p.time, active=active):
            return None
        return Trip(Reason.FORCE_LIMIT,
                    f"leg {leg} force command {force:.1f} N beyond the limit "
                    f"{p.limit:.1f} N for {timer.elapsed(t) * 1e3:.1f} ms; "
                    "the controller is saturating (diverging?); stopping",
                    {"leg": leg, "force_n": force, "limit_n": p.limit,
                     "onset_s": timer.since})


@dataclass(frozen=True)
class ForceTrackingParams:
    """Allowed |applied − sent| = ``tolerance`` [N] + ``fraction``·|sent|, for ``time`` [s]."""

    tolerance: float
    fraction: float
    time: float


class ForceTrackingMonitor:
    """An actuator whose applied force differs from the force sent trips."""

    name = "actuator-force"

    def __init__(self, params: ForceTrackingParams, store: TickState) -> None:
        self.store = store
        self.timer = Persistence(store, ts.T_TRACKING)
        self.params = params

    @property
    def params(self) -> ForceTrackingParams:
        """The monitor's parameters (written into the tick state)."""
        return self._params

    @params.setter
    def params(self, p: ForceTrackingParams) -> None:
        self._params = p
        v = self.store.v
        v[ts.TRACK_TOL], v[ts.TRACK_FRAC], v[ts.TRACKING_TIME] = p.tolerance, p.fraction, p.time

    def check(self, t: float, mismatch: bool, active: bool, leg: int, applied: float,
              sent: float, difference: float) -> Trip | None:
        """``mismatch``: leg ``leg`` applied ``applied`` [N] against ``sent`` [N];
        timed only while ``active`` (not FAULT)."""
        p = self.params
        timer = self.timer
        if not timer.update(t, mismatch, p.time, active=active):
            return None
        return Trip(Reason.ACTUATOR_FORCE,
                    f"leg {leg} actuator applied {applied:.2f} N but was sent "
                    f"{sent:.2f} N (difference {difference:.2f} N above "
                    f"{p.tolerance:.1f} N + {p.fraction * 100:.0f} %) for "
                    f"{timer.elapsed(t) * 1e3:.1f} ms; the actuator is weak or "
                    "failing; stopping",
                    {"leg": leg, "applied_n": applied, "sent_n": sent,
                     "onset_s": timer.since})


class ControllerStateMonitor:
    """The controller's ``state()``: every value finite, each leg's gains row
    within the gain bound."""

    name = "controller-state"

    def __init__(self, limit: float | None, store: TickState) -> None:
        self.out = np.zeros(3)
        self.store = store
        self.controller_bound = math.inf
        self.limit = limit  # SafetyLimits.max_gain_norm

    @property
    def limit(self) -> float | None:
        """``SafetyLimits.max_gain_norm`` (None: the controller's own bound)."""
        return self._limit

    @limit.setter
    def limit(self, value: float | None) -> None:
        self._limit = value
        self.store.v[ts.GAIN_BOUND] = self.bound

    @property
    def bound(self) -> float:
        """Bound on each leg's gain-row norm (inf = unchecked)."""
        lim = self._limit
        return lim if lim is not None else self.controller_bound

    def watch(self, controller: Any) -> None:
        """Use ``controller.gain_bound`` when the limits set none."""
        bound = float(getattr(controller, "gain_bound", math.inf))
        self.controller_bound = bound if bound > 0 else math.inf
        self.store.v[ts.GAIN_BOUND] = self.bound

    def check(self, state: Mapping[str, Any]) -> Trip | None:
        bound = self.bound
        fo = self.out
        for key, value in state.items():
            arr = value if type(value) is np.ndarray and value.dtype == np.float64 \
                else np.asarray(value, dtype=np.float64)
            if key == "gains" and math.isfinite(bound) and arr.size:
                if arr.ndim != 2 or arr.shape[0] != 6:
                    arr = arr.reshape(6, -1) if arr.size % 6 == 0 else arr.reshape(1, -1)
                code = state_kernel(np.ascontiguousarray(arr), True, bound, fo)
            else:
                code = 0 if all_finite(arr) else 1
            if code == 1:
                return Trip(Reason.NON_FINITE, f"controller state {key!r} is not finite; "
                            "the controller diverged", {"key": key}, fault=True)
            if code == 2:
                leg = int(fo[0])
                return Trip(Reason.GAIN_LIMIT,
                            f"leg {leg} gain norm {fo[1]:.4g} exceeds the bound {bound:.4g} "
                            "(controller gain units); the adaptive law is drifting; stopping",
                            {"leg": leg, "gain_norm": float(fo[1]), "bound": bound,
                             "gains": arr[leg].copy()})
        return None


# ====================================================================== timing


@dataclass(frozen=True)
class DeadlineParams:
    """The tick interval's limits (``SafetyLimits`` fields of the same names)."""

    loop_period: float
    deadline_periods: float
    max_overruns: int
    wall_deadline: float | None
    max_lateness: float | None


class DeadlineMonitor:
    """The tick timing, in one place (docs/architecture.md): the loop time's
    interval, the wall clock's interval and how far a paced loop is behind the
    wall clock (only with a ``clock``).  Its counters live in the tick state
    and :func:`~stewart.safety.tickstate.deadline_step` decides; this class
    names what tripped."""

    name = "deadline"

    def __init__(self, params: DeadlineParams, clock: Callable[[], float] | None,
                 store: TickState) -> None:
        self.store = store
        self.clock = clock
        self.params = params
        self.rearm()
        self.restart()

    @property
    def params(self) -> DeadlineParams:
        """The monitor's parameters (written into the tick state)."""
        return self._params

    @params.setter
    def params(self, p: DeadlineParams) -> None:
        self._params = p
        v = self.store.v
        v[ts.PERIOD], v[ts.DEADLINE_PERIODS] = p.loop_period, p.deadline_periods
        v[ts.MAX_OVERRUNS] = p.max_overruns
        v[ts.WALL_DEADLINE] = math.nan if p.wall_deadline is None else p.wall_deadline
        v[ts.MAX_LATENESS] = math.nan if p.max_lateness is None else p.max_lateness

    @property
    def overruns(self) -> int:
        """Consecutive loop-time overruns."""
        return int(self.store.v[ts.OVERRUNS])

    @property
    def wall_overruns(self) -> int:
        """Consecutive wall-clock overruns."""
        return int(self.store.v[ts.WALL_OVERRUNS])

    def restart(self) -> None:
        """A new run: the wall clock starts again at its first tick."""
        v = self.store.v
        v[ts.WALL_PREV] = v[ts.ANCHOR] = math.nan
        v[ts.LATE_REPORTED] = 0.0

    def rearm(self) -> None:
        """Forget the missed deadlines."""
        v = self.store.v
        v[ts.OVERRUNS] = v[ts.WALL_OVERRUNS] = 0.0

    def now(self) -> float:
        """The wall clock [s] (NaN without one or with neither wall limit)."""
        p = self._params
        if self.clock is None or (p.max_lateness is None and p.wall_deadline is None):
            return math.nan
        return float(self.clock())

    def check(self, t: float, prev: float | None, running: bool,
              react: Callable[[Trip], None]) -> None:
        """Tick at ``t`` [s] after ``prev``; each problem goes to ``react`` in
        this order: loop time backwards, loop-time deadline, lateness, wall clock."""
        flags = deadline_step(self.store.v, float(t), math.nan if prev is None else float(prev),
                              bool(running), self.now())
        if flags:
            for trip in self.trips(flags, t, prev):
                react(trip)

    def trips(self, flags: int, t: float, prev: float | None) -> list[Trip]:
        """The :class:`Trip` of each flag of :func:`deadline_step`."""
        p = self._params
        v = self.store.v
        out: list[Trip] = []
        deadline = p.deadline_periods * p.loop_period
        if flags & ts.DEADLINE_BACKWARDS:
            out.append(Trip(Reason.INTERNAL_ERROR, f"the loop time went back from "
                            f"{prev:.6f} s to {t:.6f} s", {"t_prev_s": prev, "t_s": t},
                            fault=True))
        if flags & ts.DEADLINE_INTERVAL:
            gap = float(v[ts.DOUT])
            out.append(Trip(Reason.DEADLINE, f"tick {gap * 1e3:.3f} ms after the previous "
                            f"one (deadline {deadline * 1e3:.3f} ms); the control loop is "
                            "late (or loop_period is wrong)",
                            {"interval_s": gap, "deadline_s": deadline}))
        if flags & ts.DEADLINE_LATENESS:
            late, limit = float(v[ts.DOUT + 1]), p.max_lateness
            assert limit is not None
            out.append(Trip(Reason.DEADLINE,
                            f"the control loop is {late * 1e3:.1f} ms behind the wall clock "
                            f"at t = {t:.3f} s (limit {limit * 1e3:.0f} ms); the machine "
                            "cannot keep real time — stopping",
                            {"lateness_s": late, "limit_s": limit}, fault=True))
        if flags & ts.DEADLINE_WALL:
            gap, wall = float(v[ts.DOUT + 2]), p.wall_deadline
            assert wall is not None
            out.append(Trip(Reason.DEADLINE, f"{self.wall_overruns} ticks in a row took "
                            f"longer than the wall-clock deadline {wall * 1e3:.3f} ms "
                            f"(last {gap * 1e3:.3f} ms); the loop cannot keep "
                            "real time", {"interval_s": gap, "deadline_s": wall}))
        return out


class StreamWatch:
    """The age of a live reference stream (monitor ``"stream"``): the time of
    its newest real sample, stale after ``window`` [s] = ``stale_periods ×
    stream_period``."""

    name = "stream"

    def __init__(self, window: float) -> None:
        self.stream: Any = None
        self.window = window

    def watch(self, stream: Any) -> None:
        """Feed the watchdog from ``stream`` (see :class:`~stewart.safety.Supervisor`)."""
        if not (callable(stream) or hasattr(stream, "last_info")
                or hasattr(getattr(stream, "reference", None), "last_info")):
            raise InputError("stream must have last_info (SensorReference), "
                             "reference.last_info (StreamReference) or be a callable "
                             "returning the time [s] of the newest real sample")
        self.stream = stream

    def last(self) -> float | None:
        """Time [s] of the newest real sample (None: none yet, or no stream)."""
        src = self.stream
        if src is None:
            return None
        if callable(src) and not hasattr(src, "last_info") and not hasattr(src, "reference"):
            v = src()
            return None if v is None else float(v)
        info = getattr(src, "last_info", None)
        if info is None:
            inner = getattr(src, "reference", None)
            info = getattr(inner, "last_info", None)
        if info is None:
            return None
        return float(info.tau_s - info.age_s)
