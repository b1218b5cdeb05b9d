"""What one supervised run has seen so far (shared by the supervisor's parts)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np

from .._types import Array
from ..control.base import LegReference

if TYPE_CHECKING:
    from ..plants.base import Measurement

__all__ = ["RunState"]


class RunState:
    """The run's mutable state (SI units).

    t: the loop time of the last tick [s] (None before the first);
    meas / last_finite_meas: the measurement of this tick (None if it was not
    finite) / the last finite one; mode: ``"batch"`` (a validated trajectory),
    ``"live"`` (a stream) or ``"none"``; batch_pose, batch_t0: the validated
    trajectory's poses (read-only) and its start [s]; batch_lengths: the leg
    lengths the validation computed for those poses (read-only; None: none,
    or the limits changed since: nothing is taken as proven by the batch,
    docs/safety.md); need_start: a new
    ``start()`` is needed before motion; armed_at: the loop time of the last
    arming [s]; last_ok: the last reference accepted; since_ok: ticks since
    then (≥ 1); out: the reference given to the controller last; sent: the
    forces sent last [N] (None before the first tick); operator_hold: a HOLD
    the operator's front end asked for (its page went away) — no automatic
    resume until the operator resumes or re-arms.
    """

    __slots__ = ("t", "meas", "last_finite_meas", "mode", "batch_pose", "batch_t0",
                 "batch_lengths",
                 "need_start", "armed_at", "last_ok", "since_ok", "out", "sent", "nan6",
                 "operator_hold")

    def __init__(self) -> None:
        self.t: float | None = None
        self.meas: Measurement | None = None
        self.last_finite_meas: Measurement | None = None
        self.mode: Literal["none", "batch", "live"] = "none"
        self.batch_pose: Array | None = None
        self.batch_t0 = 0.0
        self.batch_lengths: Array | None = None
        self.need_start = True
        self.armed_at = -math.inf
        self.last_ok: LegReference | None = None
        self.since_ok = 1
        self.out: LegReference | None = None
        self.sent: Array | None = None
        self.nan6 = np.full(6, np.nan)
        self.operator_hold = False

    def now(self) -> float:
        """The loop time [s] events are stamped with (0 before the first tick)."""
        return self.t if self.t is not None else 0.0

    def trusted_row(self, t: float, period: float) -> Array:
        """The validated trajectory's pose for the tick at ``t`` [s], else NaN."""
        P = self.batch_pose
        if P is None:
            return self.nan6
        k = int(round((t - self.batch_t0) / period))
        return P[k] if 0 <= k < P.shape[0] else self.nan6

    def accept(self, ref: LegReference) -> None:
        """``ref`` passed: it is the last valid reference."""
        self.last_ok = ref
        self.since_ok = 1
