"""The supervisor's RUNNING tick in one compiled call per hook (docs/safety.md,
"What is checked, and when"; docs/performance.md, "Supervisor per tick
(helper round 3)").

:func:`running_reference` fuses, for ``filter_reference``, the monitors'
kernels: the measurement and following-error pass (:func:`monitor_kernel`),
the cheap screen of the reference (:func:`screen_kernel`) with the lookup of
the validated row, the tick timing (:func:`deadline_step`) and the two timed
following monitors (:func:`following_step`, :func:`rate_step`).
:func:`running_forces` fuses, for ``filter_forces``, the controller-state
check (:func:`state_kernel`), the force checks (:func:`force_kernel`) and the
force monitors' timers.

:func:`running_batch_reference` is :func:`running_reference` on a validated
trajectory whose leg lengths ``start()`` kept: on a tick that is the
validated row after the validated row before it (:func:`batch_proven`) the
screen does not recompute the pose-only checks the batch proved
(docs/safety.md, "What the batch proves and what is still checked per
tick"; docs/performance.md, "Supervisor per tick, round 4").

Both work on the :class:`~stewart.safety.tickstate.TickState` array.  They
return 0 when everything passed — the general path's outcome, with its state
changes made (timers, counters, the checked pose) — and 1 otherwise, with the
tick state as it was: the general path then decides and names what did not
pass.  No Python object is made on the way.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import inline_kernel, kernel
from .._types import Array
from . import tickstate as ts
from .monitors import (
    SCREEN_SIZE,
    SCREEN_STEPS,
    SCREEN_WORK,
    following_step,
    force_kernel,
    monitor_kernel,
    rate_step,
    screen_kernel,
    screen_proven,
    state_kernel,
)
from .tickstate import deadline_step, timer_step

__all__ = ["running_reference", "running_batch_reference", "batch_proven", "running_forces",
           "PASSED", "NEEDS_FULL_CHECK"]

#: What the fused passes return when every check passed.
PASSED = 0
#: :func:`running_reference`: the cheap checks passed but the pose is new (not
#: the validated row, not the last one checked): call again with ``full`` set.
NEEDS_FULL_CHECK = 2

_N_MUTABLE = ts.MUT_END - ts.MUT


@kernel
def running_reference(st: Array, t: float, prev: float, since_ok: int, now: float,
                      t0: float, lengths: Array, rates: Array, pose: Array, twist: Array,
                      applied: Array, ref_lengths: Array, ref_rates: Array, ref_accs: Array,
                      ref_pose: Array, ref_twist: Array, ref_twist_dot: Array,
                      last_pose: Array, last_lengths: Array, batch_pose: Array,
                      full: int) -> int:
    """``filter_reference`` while RUNNING, every check in one pass.

    ``t``, ``prev``: this tick's and the previous tick's loop time [s] (NaN:
    none); ``since_ok``: ticks since the last accepted reference (the step
    limits are multiplied by it, at most 3); ``now``: the wall clock [s] (NaN:
    none); ``t0``, ``batch_pose``: start [s] and the poses (N, 6) of the
    validated trajectory ((0, 6) without one); the measurement, the reference
    and the last accepted reference's pose and lengths as (6,) arrays [SI];
    ``full``: the code of the full ``check_pose`` of ``ref_pose`` (0 valid) or
    -1 if not computed.  Returns :data:`PASSED`, :data:`NEEDS_FULL_CHECK`
    or 1 (in both, nothing changed).  Every check of the screen runs
    (:func:`running_batch_reference` skips those the batch proved).
    """
    return running_batch_reference(st, t, prev, since_ok, now, t0, lengths, rates, pose,
                                   twist, applied, ref_lengths, ref_rates, ref_accs, ref_pose,
                                   ref_twist, ref_twist_dot, last_pose, last_lengths,
                                   batch_pose, batch_pose[:0], full)


@inline_kernel
def batch_proven(k: int, batch_pose: Array, batch_lengths: Array, ref_pose: Array,
                 ref_lengths: Array, last_pose: Array, last_lengths: Array) -> bool:
    """True if the batch validation proved the pose-only checks of this tick's
    screen (docs/safety.md, "What the batch proves and what is still checked
    per tick"): the reference's pose and lengths are the validated row ``k``
    and the last accepted ones are row ``k − 1`` (value for value; ``k ≥ 1``),
    of a trajectory whose validated lengths ``batch_lengths`` were kept (same
    number of rows as ``batch_pose``; (0, 6): nothing proved)."""
    n = batch_lengths.shape[0]
    if n != batch_pose.shape[0] or not 1 <= k < n:
        return False
    # rolled, not unrolled: see stewart.safety.monitors' kernels
    for i in range(ref_pose.shape[0]):
        if ref_pose[i] != batch_pose[k, i] or ref_lengths[i] != batch_lengths[k, i] \
                or last_pose[i] != batch_pose[k - 1, i] \
                or last_lengths[i] != batch_lengths[k - 1, i]:
            return False
    return True


@kernel
def running_batch_reference(st: Array, t: float, prev: float, since_ok: int, now: float,
                            t0: float, lengths: Array, rates: Array, pose: Array,
                            twist: Array, applied: Array, ref_lengths: Array,
                            ref_rates: Array, ref_accs: Array, ref_pose: Array,
                            ref_twist: Array, ref_twist_dot: Array, last_pose: Array,
                            last_lengths: Array, batch_pose: Array, batch_lengths: Array,
                            full: int) -> int:
    """:func:`running_reference` on a validated trajectory whose lengths
    ``batch_lengths`` (N, 6) the validation kept ((0, 6): none): on a tick
    :func:`batch_proven` holds for, with one tick's steps, the screen skips
    the checks the batch proved (:func:`~stewart.safety.monitors.screen_proven`);
    same arguments and results otherwise."""
    if not math.isfinite(t):
        return 1
    mout = st[ts.MOUT:ts.MOUT + 6]
    sout = st[ts.SOUT:ts.SOUT + 5]
    par = st[ts.PAR:ts.PAR + SCREEN_SIZE]
    leg = monitor_kernel(lengths, rates, pose, twist, applied, ref_lengths, ref_rates,
                         st[ts.TAU], mout)
    if leg == -2:
        return 1
    par[SCREEN_STEPS] = min(max(since_ok, 1), 3)
    trusted = st[ts.TRUSTED:ts.TRUSTED + 6]
    trusted[:] = math.nan
    n = batch_pose.shape[0]
    k = -1
    if n:
        k = int(np.rint((t - t0) / st[ts.PERIOD]))
        if 0 <= k < n:
            for i in range(6):
                trusted[i] = batch_pose[k, i]
    if par[SCREEN_STEPS] == 1.0 and batch_proven(k, batch_pose, batch_lengths, ref_pose,
                                                 ref_lengths, last_pose, last_lengths):
        code = screen_proven(ref_lengths, ref_rates, ref_accs, ref_pose, ref_twist,
                             ref_twist_dot, last_lengths, trusted, par, sout)
    else:
        code = screen_kernel(ref_lengths, ref_rates, ref_accs, ref_pose, ref_twist,
                             ref_twist_dot, last_pose, last_lengths, trusted,
                             st[ts.BASE:ts.BASE + 18].reshape((6, 3)),
                             st[ts.PLAT:ts.PLAT + 18].reshape((6, 3)), par, sout,
                             st[ts.WORK:ts.WORK + SCREEN_WORK])
    sout[4] = leg
    if code != 0:
        return 1
    checked = st[ts.CHECKED:ts.CHECKED + 6]
    fresh = False
    if sout[3] != 1.0:
        for i in range(6):
            if ref_pose[i] != checked[i]:
                fresh = True
        if fresh and full == -1:
            return NEEDS_FULL_CHECK
        if fresh and full != 0:
            return 1
    # the timed monitors change the state: keep it, to restore if one trips
    # (element by element: a slice assignment between two views of one array
    # checks for overlap and copies through a generic loop)
    for j in range(_N_MUTABLE):
        st[ts.SAVE + j] = st[ts.MUT + j]
    if deadline_step(st, t, prev, True, now) == 0 and not following_step(st, t) \
            and not rate_step(st, t, True):
        if fresh:
            for i in range(6):
                checked[i] = ref_pose[i]
        return PASSED
    for j in range(_N_MUTABLE):
        st[ts.MUT + j] = st[ts.SAVE + j]
    return 1


@kernel
def running_forces(st: Array, forces: Array, applied: Array, sent: Array, gains: Array,
                   other: Array) -> int:
    """``filter_forces`` while RUNNING, every check in one pass.

    ``forces``: the controller's (6,) [N]; ``applied``: the measured applied
    forces [N]; ``sent``: the forces sent last [N]; ``gains``: the controller's
    gains (6, k) ((0, k): none); ``other``: another state value that must be
    finite ((0,): none).  On :data:`PASSED` the forces pass unchanged, the
    force monitors' timers are cleared and ``forces`` is copied into the tick
    state's ``SENT`` slots; else 1 (nothing changed)."""
    fout = st[ts.FOUT:ts.FOUT + 3]
    if gains.shape[0] and state_kernel(gains, True, st[ts.GAIN_BOUND], fout) != 0:
        return 1
    for i in range(other.shape[0]):
        if not math.isfinite(other[i]):
            return 1
    if force_kernel(forces, st[ts.FORCE_LIMIT], sent, applied, st[ts.TRACK_TOL],
                    st[ts.TRACK_FRAC], True, fout) != 0:
        return 1
    # neither force condition holds: their timers clear (the one timer rule)
    timer_step(st, ts.T_SATURATION, 0.0, False, 0.0, True)
    timer_step(st, ts.T_TRACKING, 0.0, False, 0.0, True)
    out = st[ts.SENT:ts.SENT + 6]
    for i in range(6):
        out[i] = forces[i]
    return PASSED
