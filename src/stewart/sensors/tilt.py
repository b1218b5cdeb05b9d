"""Tilt from gravity and the map from tilt to a desired platform pose.

Paper eqs. (28)–(32): a static sensor with orientation ``R = Rz(ψ) Ry(θ) Rx(φ)``
measures ``G = Rᵀ [0, 0, 1] g = [-sin θ, cos θ sin φ, cos θ cos φ] g`` (eq. 30;
eq. 29 calls ``R`` a translation — it is a rotation, ``R⁻¹ = Rᵀ``), hence

    φ = atan2(Gy, Gz)                    (eq. 31)
    θ = atan2(-Gx, √(Gy² + Gz²))         (eq. 32)

``atan2`` keeps the quadrant and needs no ``|G|``; yaw is unobservable from
gravity.  The chain per sample (:class:`TiltToPose`):

1. magnitude gate: a reading whose ``‖a‖`` is far from 1 g is not gravity alone
   (the sensor accelerates, or the data is bad) and is dropped;
2. low-pass filter of the unit gravity vector (first order, or second order =
   two first-order sections, critically damped); filtering the vector rather
   than the angles avoids any wrap-around;
3. eqs. (31)–(32);
4. map to the platform: ``roll_d = roll_scale · φ + roll_offset``, clipped to
   ``±roll_limit`` and rate-limited (likewise pitch); ``x, y, yaw`` from the
   home pose; ``z`` from the home pose or a profile like eq. (34).

Angles [rad], times [s], accelerations [g] (the accelerometer's unit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..errors import InputError

__all__ = [
    "tilt_from_gravity",
    "TiltConfig",
    "LowPassFilter",
    "TiltEstimate",
    "TiltEstimator",
    "ZProfile",
    "PoseMapConfig",
    "PoseMapper",
    "DesiredPose",
    "TiltToPose",
    "HOME_POSE",
]

#: The paper's home pose [x, y, z, roll, pitch, yaw] [m, rad] (docs/conventions.md).
HOME_POSE = (0.0, 0.0, 0.3, 0.0, 0.0, 0.0)


def tilt_from_gravity(accel_g: ArrayLike) -> tuple[Array, Array]:
    """Roll φ and pitch θ [rad] from measured gravity (..., 3) (eqs. 31–32).

    Any positive scale of ``accel_g`` gives the same angles.  Roll in (-π, π],
    pitch in [-π/2, π/2].
    """
    a = np.asarray(accel_g, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise InputError(f"accel_g must have shape (..., 3), got {a.shape}")
    gx, gy, gz = a[..., 0], a[..., 1], a[..., 2]
    roll = np.arctan2(gy, gz)
    pitch = np.arctan2(-gx, np.hypot(gy, gz))
    return roll, pitch


@dataclass(frozen=True, kw_only=True)
class TiltConfig:
    """Tilt estimation settings.

    Attributes
    ----------
    magnitude_tolerance_g: drop samples with ``|‖a‖ - 1| >`` this [g].
    filter: "none", "first-order" or "second-order" (two first-order sections).
    cutoff_hz: corner frequency of each first-order section [Hz].  The low-
        frequency delay is ``1/(2π f) - dt/2`` per section (26.8 ms at 5 Hz
        and 100 Hz sampling), see :meth:`delay_s`.
    max_gap_s: a longer gap between samples restarts the filter [s].
    """

    magnitude_tolerance_g: float = 0.15
    filter: Literal["none", "first-order", "second-order"] = "first-order"
    cutoff_hz: float = 5.0
    max_gap_s: float = 0.5

    def __post_init__(self) -> None:
        if not 0 < self.magnitude_tolerance_g < 1:
            raise InputError(
                f"magnitude_tolerance_g {self.magnitude_tolerance_g} must be in (0, 1) g"
            )
        if self.filter not in ("none", "first-order", "second-order"):
            raise InputError(
                f"filter {self.filter!r} must be 'none', 'first-order' or 'second-order'"
            )
        if not 0 < self.cutoff_hz <= 100:
            raise InputError(f"cutoff_hz {self.cutoff_hz} must be in (0, 100] Hz")
        if self.max_gap_s <= 0:
            raise InputError(f"max_gap_s {self.max_gap_s} must be > 0 s")

    def delay_s(self, sample_period_s: float) -> float:
        """Low-frequency delay of the filter [s] at a given sample period [s]:
        ``n (τ - dt/2)`` for n sections (see :class:`LowPassFilter`)."""
        sections = {"none": 0, "first-order": 1, "second-order": 2}[self.filter]
        return sections * (1 / (2 * math.pi * self.cutoff_hz) - 0.5 * sample_period_s)


class LowPassFilter:
    """First- or second-order low-pass for irregularly spaced samples.

    Each section is ``y += (1 - exp(-dt/τ)) (x - y)``, ``τ = 1/(2π f_c)``: the
    exact response of ``τ ẏ = x - y`` when the new sample ``x`` is taken to hold
    over the interval ``dt`` that just ended.  That assumption leads a plain
    zero-order hold by one sample, so the low-frequency delay is ``τ - dt/2``
    per section instead of ``τ + dt/2`` (15.4 ms less at 5 Hz, 100 Hz).
    """

    def __init__(self, order: int, cutoff_hz: float) -> None:
        if order not in (0, 1, 2):
            raise InputError(f"filter order {order} must be 0, 1 or 2")
        if cutoff_hz <= 0:
            raise InputError(f"cutoff_hz {cutoff_hz} must be > 0")
        self.order = order
        self.tau_s = 1.0 / (2 * math.pi * cutoff_hz)
        self._state: list[Array] | None = None

    def reset(self) -> None:
        """Forget the state; the next input passes through unchanged."""
        self._state = None

    def step(self, x: ArrayLike, dt_s: float) -> Array:
        """Filter one sample ``x`` taken ``dt_s`` [s] after the previous one."""
        xv: Array = np.asarray(x, dtype=np.float64)
        if self.order == 0:
            return xv.copy()
        if self._state is None:
            self._state = [xv.copy() for _ in range(self.order)]
            return xv.copy()
        alpha = 1.0 - math.exp(-max(dt_s, 0.0) / self.tau_s)
        inp = xv
        for k in range(self.order):
            self._state[k] = self._state[k] + alpha * (inp - self._state[k])
            inp = self._state[k]
        return inp.copy()


@dataclass(frozen=True, kw_only=True, slots=True)
class TiltEstimate:
    """One tilt sample.

    t_s [s]; accel_g raw specific force (3,) [g]; magnitude_g [g];
    roll_rad, pitch_rad of the raw sample; roll_filtered_rad,
    pitch_filtered_rad after the low-pass.
    """

    t_s: float
    accel_g: Array
    magnitude_g: float
    roll_rad: float
    pitch_rad: float
    roll_filtered_rad: float
    pitch_filtered_rad: float


class TiltEstimator:
    """Magnitude gate + low-pass + eqs. (31)–(32), one sample at a time."""

    def __init__(self, config: TiltConfig | None = None) -> None:
        self.config = config or TiltConfig()
        order = {"none": 0, "first-order": 1, "second-order": 2}[self.config.filter]
        self._filter = LowPassFilter(order, self.config.cutoff_hz)
        self._last_t: float | None = None
        self.rejected = 0
        self.accepted = 0

    def reset(self) -> None:
        """Restart the filter."""
        self._filter.reset()
        self._last_t = None

    def update(self, t_s: float, accel_g: ArrayLike) -> TiltEstimate | None:
        """Process a sample at ``t_s`` [s]; None if the magnitude gate drops it."""
        a = np.asarray(accel_g, dtype=np.float64).reshape(3)
        mag = float(np.linalg.norm(a))
        if not math.isfinite(mag) or abs(mag - 1.0) > self.config.magnitude_tolerance_g:
            self.rejected += 1
            return None
        if self._last_t is None or not 0 < t_s - self._last_t <= self.config.max_gap_s:
            self._filter.reset()
            dt = 0.0
        else:
            dt = t_s - self._last_t
        self._last_t = t_s
        gf = self._filter.step(a / mag, dt)
        r, p = tilt_from_gravity(a)
        rf, pf = tilt_from_gravity(gf)
        self.accepted += 1
        return TiltEstimate(t_s=t_s, accel_g=a, magnitude_g=mag, roll_rad=float(r),
                            pitch_rad=float(p), roll_filtered_rad=float(rf),
                            pitch_filtered_rad=float(pf))


@dataclass(frozen=True, kw_only=True)
class ZProfile:
    """``z(t) = mean_m + amplitude_m · sin(angular_frequency_rad_s · t + phase_rad)``
    (the paper's eq. 34 is mean 0.3 m, amplitude 0.05 m, 2 rad/s)."""

    mean_m: float = 0.3
    amplitude_m: float = 0.05
    angular_frequency_rad_s: float = 2.0
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.mean_m, self.amplitude_m, self.angular_frequency_rad_s, self.phase_rad)
        if not all(math.isfinite(v) for v in vals):
            raise InputError("ZProfile fields must be finite")
        if self.amplitude_m < 0 or self.angular_frequency_rad_s < 0:
            raise InputError("ZProfile amplitude_m and angular_frequency_rad_s must be >= 0")

    def __call__(self, t_s: float) -> float:
        return self.mean_m + self.amplitude_m * math.sin(
            self.angular_frequency_rad_s * t_s + self.phase_rad)


@dataclass(frozen=True, kw_only=True)
class PoseMapConfig:
    """Tilt -> desired platform pose.

    Attributes
    ----------
    home_pose: [x, y, z, roll, pitch, yaw] [m, rad]; x, y, yaw (and z without
        a profile) are taken from it.
    roll_scale, pitch_scale: platform angle per sensor angle [-].
    roll_offset_rad, pitch_offset_rad: added after scaling [rad] (a level
        sensor that is not level on its mount).
    roll_limit_rad, pitch_limit_rad: symmetric clip [rad].
    max_rate_rad_s: roll/pitch rate limit [rad/s] (the paper's trajectory
        peaks at π/3 ≈ 1.05 rad/s).
    z_profile: optional z(t) [m] of the stream time since the first sample.
    """

    home_pose: tuple[float, ...] = HOME_POSE
    roll_scale: float = 1.0
    pitch_scale: float = 1.0
    roll_offset_rad: float = 0.0
    pitch_offset_rad: float = 0.0
    roll_limit_rad: float = math.radians(30.0)
    pitch_limit_rad: float = math.radians(30.0)
    max_rate_rad_s: float = 2.0
    z_profile: ZProfile | None = None

    def __post_init__(self) -> None:
        home = tuple(float(v) for v in self.home_pose)
        if len(home) != 6 or not all(math.isfinite(v) for v in home):
            raise InputError(f"home_pose must be 6 finite values [m, rad], got {self.home_pose}")
        object.__setattr__(self, "home_pose", home)
        for name in ("roll_limit_rad", "pitch_limit_rad"):
            v = getattr(self, name)
            if not 0 < v <= math.radians(80):
                raise InputError(f"{name} {v} rad must be in (0, 80°]")
        if not 0 < self.max_rate_rad_s <= 20:
            raise InputError(f"max_rate_rad_s {self.max_rate_rad_s} must be in (0, 20] rad/s")
        for name in ("roll_scale", "pitch_scale", "roll_offset_rad", "pitch_offset_rad"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"{name} must be finite")


@dataclass(frozen=True, kw_only=True, slots=True)
class DesiredPose:
    """A desired platform pose from one tilt sample.

    t_s [s]; pose [x, y, z, roll, pitch, yaw] [m, rad] (6,); limited: the clip
    or the rate limit changed roll or pitch; tilt: the estimate it came from.
    """

    t_s: float
    pose: Array
    limited: bool
    tilt: TiltEstimate


class PoseMapper:
    """Scale, offset, clip and rate-limit filtered tilt into a desired pose."""

    def __init__(self, config: PoseMapConfig | None = None) -> None:
        self.config = config or PoseMapConfig()
        self._last: tuple[float, float, float] | None = None  # t, roll, pitch
        self._t0: float | None = None

    def reset(self) -> None:
        """Forget the previous output (no rate limit on the next one)."""
        self._last = None
        self._t0 = None

    def map(self, t_s: float, roll_rad: float, pitch_rad: float) -> tuple[Array, bool]:
        """Desired pose (6,) and whether a limit acted, for filtered tilt at ``t_s``."""
        c = self.config
        roll = c.roll_scale * roll_rad + c.roll_offset_rad
        pitch = c.pitch_scale * pitch_rad + c.pitch_offset_rad
        r = min(max(roll, -c.roll_limit_rad), c.roll_limit_rad)
        p = min(max(pitch, -c.pitch_limit_rad), c.pitch_limit_rad)
        if self._last is not None:
            t_prev, r_prev, p_prev = self._last
            step = c.max_rate_rad_s * max(t_s - t_prev, 0.0)
            r = r_prev + min(max(r - r_prev, -step), step)
            p = p_prev + min(max(p - p_prev, -step), step)
        limited = abs(r - roll) > 1e-12 or abs(p - pitch) > 1e-12
        self._last = (t_s, r, p)
        if self._t0 is None:
            self._t0 = t_s
        pose = np.array(c.home_pose, dtype=np.float64)
        pose[3] = r
        pose[4] = p
        if c.z_profile is not None:
            pose[2] = c.z_profile(t_s - self._t0)
        return pose, limited


@dataclass
class TiltToPose:
    """Calibrated acceleration -> desired pose: :class:`TiltEstimator` then
    :class:`PoseMapper`."""

    tilt: TiltConfig = field(default_factory=TiltConfig)
    mapping: PoseMapConfig = field(default_factory=PoseMapConfig)

    def __post_init__(self) -> None:
        self.estimator = TiltEstimator(self.tilt)
        self.mapper = PoseMapper(self.mapping)

    def reset(self) -> None:
        """Restart the filter and the rate limiter."""
        self.estimator.reset()
        self.mapper.reset()

    def update(self, t_s: float, accel_g: ArrayLike) -> DesiredPose | None:
        """One sample; None if it was rejected by the magnitude gate."""
        est = self.estimator.update(t_s, accel_g)
        if est is None:
            return None
        pose, limited = self.mapper.map(t_s, est.roll_filtered_rad, est.pitch_filtered_rad)
        return DesiredPose(t_s=t_s, pose=pose, limited=limited, tilt=est)
