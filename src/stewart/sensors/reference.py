"""A smooth (C¹) reference from the ~100 Hz sensor stream, sampled at 1 kHz.

The adaptive law's D term differentiates the reference; fed a 100 Hz stair,
it kicks at every step (docs/derivations_control.md).  :class:`SensorReference` therefore turns
the stream of desired poses ("knots", from :mod:`stewart.sensors.tilt`) into a
piecewise-cubic Hermite curve evaluated ``delay_s`` in the past:

* **Slopes**: at knot k the weighted harmonic mean of the two neighbouring
  secants (Fritsch–Carlson / PCHIP), zero where the secants change sign.  The
  curve is C¹ and *monotone* between knots: per coordinate it never leaves
  the range of the two knots it joins, so it does not overshoot a validated
  request.  Its speed is at most 3× the larger neighbouring secant speed.
* **Delay**: the slope at knot k needs knot k + 1, so the segment ending at k
  can be drawn only once k + 1 has arrived: two input periods, plus
  ``latency_margin_s`` for transport jitter.  ``delay_s = 2 / input_rate_hz +
  latency_margin_s`` (25 ms at 100 Hz with the default 5 ms margin).
* **Late or missing data**: if the knot a segment needs has not arrived when
  the segment is sampled, a *hold* knot (the last pose again, one period
  later) is appended for good — knots are never changed once used, so the
  output stays C¹ whatever arrives later; the curve comes to rest.  A sample
  reports ``stale`` while it is past the last real knot.
* **Validity**: every new request is first rate-limited against the previous
  knot (``max_rate``, per coordinate), then checked with ``validate(pose)``
  (e.g. the workspace check ``stewart.workspace.check_pose(design,
  pose).valid``).  An invalid one is never passed on: with policy "hold" the
  last valid knot is repeated; with "clamp" the pose is moved back along the
  segment from the last valid knot by bisection to the farthest point that
  passes ``validate`` (itself checked).

Output, per :meth:`SensorReference.sample`: pose ``[x, y, z, roll, pitch,
yaw]`` [m, rad], twist ``[v; ω]`` [m/s, rad/s] and its derivative [m/s²,
rad/s²], both in the base frame, with ``ω = E(φ, θ, ψ) [φ̇, θ̇, ψ̇]`` for
``R = Rz(ψ) Ry(θ) Rx(φ)`` (:mod:`stewart.rotations`) — not the Euler rates.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .._jit import kernel
from .._types import Array
from ..errors import InputError
from ..kernels import all_finite
from ..trajectory import ReferenceSample
from .calibration import Calibration, nominal_calibration
from .tilt import HOME_POSE, TiltToPose

__all__ = [
    "ReferenceConfig",
    "PushResult",
    "ReferenceInfo",
    "SensorReference",
    "StreamReference",
    "Validator",
]

#: A pose check: True if the pose [m, rad] (6,) may be commanded.
Validator = Callable[[Array], bool]


@dataclass(frozen=True, kw_only=True)
class ReferenceConfig:
    """Settings of a :class:`SensorReference`.

    Attributes
    ----------
    input_rate_hz: nominal rate of the incoming stream [Hz].
    latency_margin_s: extra delay for transport jitter [s].
    initial_pose: pose before the first request [m, rad] (6,); must be valid.
    invalid_policy: "hold" the last valid knot, or "clamp" by bisection.
    bisection_steps: iterations of the clamp bisection (2^-n of the step).
    max_rate: per-coordinate limit on knot-to-knot speed [m/s ×3, rad/s ×3].
    history: knots kept [-].
    """

    input_rate_hz: float = 100.0
    latency_margin_s: float = 0.005
    initial_pose: tuple[float, ...] = HOME_POSE
    invalid_policy: Literal["hold", "clamp"] = "clamp"
    bisection_steps: int = 20
    max_rate: tuple[float, ...] = (0.2, 0.2, 0.2, 2.0, 2.0, 2.0)
    history: int = 16

    def __post_init__(self) -> None:
        if not 1.0 <= self.input_rate_hz <= 500.0:
            raise InputError(f"input_rate_hz {self.input_rate_hz} must be within 1-500 Hz")
        if not 0.0 <= self.latency_margin_s <= 1.0:
            raise InputError(f"latency_margin_s {self.latency_margin_s} must be within 0-1 s")
        pose = tuple(float(v) for v in self.initial_pose)
        if len(pose) != 6 or not all(math.isfinite(v) for v in pose):
            raise InputError(f"initial_pose must be 6 finite values, got {self.initial_pose}")
        object.__setattr__(self, "initial_pose", pose)
        if self.invalid_policy not in ("hold", "clamp"):
            raise InputError(f"invalid_policy {self.invalid_policy!r} must be 'hold' or 'clamp'")
        if not 1 <= self.bisection_steps <= 60:
            raise InputError(f"bisection_steps {self.bisection_steps} must be within 1..60")
        rate = tuple(float(v) for v in self.max_rate)
        if len(rate) != 6 or not all(v > 0 and math.isfinite(v) for v in rate):
            raise InputError(f"max_rate must be 6 positive values, got {self.max_rate}")
        object.__setattr__(self, "max_rate", rate)
        if self.history < 4:
            raise InputError(f"history {self.history} must be >= 4 knots")

    @property
    def period_s(self) -> float:
        """Nominal input period [s]."""
        return 1.0 / self.input_rate_hz

    @property
    def delay_s(self) -> float:
        """Fixed delay of the output behind the input [s]."""
        return 2.0 * self.period_s + self.latency_margin_s


@dataclass(frozen=True, kw_only=True, slots=True)
class PushResult:
    """What became of one request.

    pose: the knot actually stored [m, rad] (6,); action: "accepted",
    "rate-limited", "clamped" or "held"; fraction: how far along the
    (rate-limited) step from the last valid knot the stored knot lies [0, 1];
    t_s: knot time [s].
    """

    pose: Array
    action: Literal["accepted", "rate-limited", "clamped", "held"]
    fraction: float
    t_s: float


@dataclass(frozen=True, kw_only=True, slots=True)
class ReferenceInfo:
    """State of the last :meth:`SensorReference.sample`.

    t_s: sample time [s]; tau_s: curve time = t_s - delay [s]; stale: past the
    last real knot; age_s: tau_s minus the last real knot's time (negative
    while fresh) [s]; hold_knots: hold knots appended so far.
    """

    t_s: float
    tau_s: float
    stale: bool
    age_s: float
    hold_knots: int


def _pchip_slope(p0: Array, p1: Array, p2: Array, h0: float, h1: float) -> Array:
    """Fritsch–Carlson slope at the middle of three knots, per coordinate."""
    d0 = (p1 - p0) / h0
    d1 = (p2 - p1) / h1
    w1 = 2.0 * h1 + h0
    w2 = h1 + 2.0 * h0
    same = d0 * d1 > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        m = (w1 + w2) / (w1 / d0 + w2 / d1)
    return np.where(same, m, 0.0)


@kernel
def _hermite_sample(p0: Array, p1: Array, m0: Array, m1: Array, h: float, s: float,
                    out: Array) -> None:
    """The cubic Hermite segment from knot ``p0`` (slope ``m0``) to ``p1``
    (``m1``), of length ``h`` [s], at fraction ``s`` ∈ [0, 1]: pose, twist and
    twist derivative into rows 0–2 of ``out`` (3, 6), in one compiled call.

    The angular part maps the ZYX Euler rates to the base-frame ω = E ė and
    ω̇ = E ë + Ė ė (the formulas of :mod:`stewart.rotations`, inlined).
    """
    s2 = s * s
    s3 = s2 * s
    d1 = np.empty(6)
    d2 = np.empty(6)
    for c in range(6):
        a0, b0 = p0[c], m0[c] * h
        a1, b1 = p1[c], m1[c] * h
        out[0, c] = ((2 * s3 - 3 * s2 + 1) * a0 + (s3 - 2 * s2 + s) * b0
                     + (-2 * s3 + 3 * s2) * a1 + (s3 - s2) * b1)
        d1[c] = ((6 * s2 - 6 * s) * a0 + (3 * s2 - 4 * s + 1) * b0
                 + (-6 * s2 + 6 * s) * a1 + (3 * s2 - 2 * s) * b1) / h
        d2[c] = ((12 * s - 6) * a0 + (6 * s - 4) * b0 + (-12 * s + 6) * a1
                 + (6 * s - 2) * b1) / (h * h)
    for c in range(3):
        out[1, c] = d1[c]
        out[2, c] = d2[c]
    pitch, yaw = out[0, 4], out[0, 5]
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rd, pd, yd = d1[3], d1[4], d1[5]
    ra, pa, ya = d2[3], d2[4], d2[5]
    # ω = E ė with E = [[cy cp, -sy, 0], [sy cp, cy, 0], [-sp, 0, 1]]
    out[1, 3] = cy * cp * rd - sy * pd
    out[1, 4] = sy * cp * rd + cy * pd
    out[1, 5] = -sp * rd + yd
    # ω̇ = E ë + Ė ė
    out[2, 3] = (cy * cp * ra - sy * pa) + ((-sy * yd * cp - cy * sp * pd) * rd - cy * yd * pd)
    out[2, 4] = (sy * cp * ra + cy * pa) + ((cy * yd * cp - sy * sp * pd) * rd - sy * yd * pd)
    out[2, 5] = (-sp * ra + ya) + (-cp * pd * rd)


class SensorReference:
    """Knots in, a C¹ pose/twist/twist_dot reference out (see the module doc).

    ``push(t_s, pose)`` at the stream's rate; ``sample(t_s)`` at the control
    rate, with non-decreasing ``t_s`` on the same clock.  Satisfies the
    :class:`stewart.trajectory.Reference` protocol for scalar times.
    """

    def __init__(self, config: ReferenceConfig | None = None, *,
                 validate: Validator | None = None) -> None:
        self.config = config or ReferenceConfig()
        self._validate = validate
        p0 = np.array(self.config.initial_pose, dtype=np.float64)
        if validate is not None and not bool(validate(p0)):
            raise InputError(
                f"initial_pose {np.round(p0, 4).tolist()} fails the validator; give a valid "
                "pose (e.g. the design's home pose)"
            )
        self._t: list[float] = []
        self._p: list[Array] = []
        self._real: list[bool] = []
        self._m: dict[int, Array] = {}  # slope by absolute knot index
        self._base = 0  # absolute index of self._t[0]
        self._last_valid = p0
        self._last_real_t = -math.inf
        self._hold_knots = 0
        self.counts = {"accepted": 0, "rate-limited": 0, "clamped": 0, "held": 0}
        self.last_info: ReferenceInfo | None = None
        self._delay_s = self.config.delay_s
        self._max_rate = np.asarray(self.config.max_rate, dtype=np.float64)

    # ---- input ----
    def _is_valid(self, pose: Array) -> bool:
        if not all_finite(pose):
            return False
        return True if self._validate is None else bool(self._validate(pose))

    def push(self, t_s: float, pose: ArrayLike) -> PushResult:
        """Add a requested pose [m, rad] (6,) taken at ``t_s`` [s]."""
        req = np.asarray(pose, dtype=np.float64).reshape(-1)
        if req.shape != (6,):
            raise InputError(f"pose must have 6 values [x, y, z, roll, pitch, yaw], got {req}")
        t = float(t_s)
        if not math.isfinite(t):
            raise InputError(f"knot time {t_s} must be finite")
        if self._t:
            # knots stay ordered and at least half a period apart, whatever
            # the stream's timestamps do
            t = max(t, self._t[-1] + 0.5 * self.config.period_s)
        else:
            # start from the initial pose, at rest, one period before the
            # first request: the rate limit then ramps the curve towards it
            self._append(t - self.config.period_s, self._last_valid.copy(), real=False)
        prev = self._last_valid
        action: Literal["accepted", "rate-limited", "clamped", "held"] = "accepted"
        target = req
        if not all_finite(req):
            target = prev.copy()
            action = "held"
        else:
            dt = t - self._t[-1]
            step_max = self._max_rate * dt
            step = np.clip(req - prev, -step_max, step_max)
            if np.any(np.abs(step - (req - prev)) > 1e-15):
                action = "rate-limited"
            target = prev + step
        fraction = 1.0
        if action != "held" and not self._is_valid(target):
            if self.config.invalid_policy == "hold":
                target, fraction, action = prev.copy(), 0.0, "held"
            else:
                lo, hi = 0.0, 1.0
                delta = target - prev
                for _ in range(self.config.bisection_steps):
                    mid = 0.5 * (lo + hi)
                    if self._is_valid(prev + mid * delta):
                        lo = mid
                    else:
                        hi = mid
                target = prev + lo * delta
                fraction = lo
                action = "clamped" if lo > 0.0 else "held"
        self.counts[action] += 1
        self._last_valid = target
        self._append(t, target, real=True)
        self._last_real_t = t
        return PushResult(pose=target.copy(), action=action, fraction=fraction, t_s=t)

    def _append(self, t: float, p: Array, *, real: bool) -> None:
        self._t.append(t)
        self._p.append(p)
        self._real.append(real)
        excess = len(self._t) - self.config.history
        if excess > 0:
            del self._t[:excess], self._p[:excess], self._real[:excess]
            for k in range(self._base, self._base + excess):
                self._m.pop(k, None)
            self._base += excess

    def _slope(self, j: int) -> Array:
        """Slope at local knot index j (needs j + 1 to exist)."""
        key = self._base + j
        m = self._m.get(key)
        if m is None:
            if j == 0:
                m = np.zeros(6)
            else:
                m = _pchip_slope(self._p[j - 1], self._p[j], self._p[j + 1],
                                 self._t[j] - self._t[j - 1], self._t[j + 1] - self._t[j])
            self._m[key] = m
        return m

    # ---- output ----
    def sample(self, t: ArrayLike) -> ReferenceSample:
        """Pose, twist and twist derivative at host time ``t`` [s] (scalar)."""
        if type(t) is float:  # the loop's tick time: no array to make (a few µs a tick)
            tf = t
        else:
            tt = np.asarray(t, dtype=np.float64)
            if tt.ndim != 0:
                raise InputError(f"SensorReference.sample takes one finite time [s], got {t!r}")
            tf = float(tt)
        if not math.isfinite(tf):
            raise InputError(f"SensorReference.sample takes one finite time [s], got {t!r}")
        tau = tf - self._delay_s
        pose, twist, twist_dot = self._evaluate(tau)
        self.last_info = ReferenceInfo(t_s=tf, tau_s=tau,
                                       stale=tau > self._last_real_t,
                                       age_s=tau - self._last_real_t,
                                       hold_knots=self._hold_knots)
        return ReferenceSample(pose=pose, twist=twist, twist_dot=twist_dot)

    def _evaluate(self, tau: float) -> tuple[Array, Array, Array]:
        """Pose, twist and twist derivative on the curve at ``tau`` [s]."""
        out = np.zeros((3, 6))
        if not self._t:
            out[0] = self.config.initial_pose
        elif tau <= self._t[0]:
            out[0] = self._p[0]
        else:
            # make sure the segment containing tau and the knot after it exist
            while True:
                n = len(self._t)
                j = bisect.bisect_right(self._t, tau) - 1  # t[j] <= tau
                if j + 2 < n:
                    break
                self._append(self._t[-1] + self.config.period_s, self._p[-1].copy(), real=False)
                self._hold_knots += 1
            h = self._t[j + 1] - self._t[j]
            _hermite_sample(self._p[j], self._p[j + 1], self._slope(j), self._slope(j + 1), h,
                            (tau - self._t[j]) / h, out)
            return out[0], out[1], out[2]
        return out[0], out[1], out[2]

    @property
    def last_valid_pose(self) -> Array:
        """The newest stored knot [m, rad] (6,)."""
        return self._last_valid.copy()


@dataclass
class StreamReference:
    """Samples in, reference out: calibration -> tilt -> pose -> :class:`SensorReference`.

    ``ingest(samples)`` with link samples (``t_s``, ``counts``); ``sample(t)``
    at the control rate.  The whole chain's lag for a slow sine is about
    ``tilt.delay_s + reference.delay_s`` plus the firmware's sampling and
    transmission latency (≈ 4 ms at 100 Hz); docs/protocol.md has the figures.
    """

    calibration: Calibration = field(default_factory=nominal_calibration)
    tilt_to_pose: TiltToPose = field(default_factory=TiltToPose)
    reference: SensorReference = field(default_factory=SensorReference)
    rejected: int = 0

    def ingest(self, samples: Iterable[object]) -> list[PushResult]:
        """Push every sample (objects with ``t_s`` [s] and ``counts`` (3,))."""
        out: list[PushResult] = []
        for s in samples:
            accel = self.calibration.accel_from_counts(s.counts)  # type: ignore[attr-defined]
            t = float(s.t_s)  # type: ignore[attr-defined]
            desired = self.tilt_to_pose.update(t, accel)
            if desired is None:
                self.rejected += 1
                continue
            out.append(self.reference.push(desired.t_s, desired.pose))
        return out

    def sample(self, t: ArrayLike) -> ReferenceSample:
        """The reference at host time ``t`` [s]."""
        return self.reference.sample(t)
