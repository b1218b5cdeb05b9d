"""Every limit the supervisor enforces: :class:`SafetyLimits` (docs/safety.md,
"Default limits"), validated on construction and layered (design ⊇ user)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from ..design import PlatformDesign
from ..errors import InputError
from ..workspace import WorkspaceLimits
from .events import json_value

__all__ = ["SafetyLimits"]

def _pos(value: Any, name: str, unit: str, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"SafetyLimits.{name} must be a number [{unit}], got {value!r}") \
            from exc
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        raise InputError(f"SafetyLimits.{name} must be finite and {'>=' if allow_zero else '>'}"
                         f" 0 [{unit}], got {value!r}")
    return v


@dataclass(frozen=True, kw_only=True)
class SafetyLimits:
    """Every limit the supervisor enforces (SI units; defaults in docs/safety.md).

    The limits are layered: the design's are the outer bound and these may
    only be tighter (design ⊇ user).  :meth:`check_within` enforces that; the
    supervisor calls it, and changes them only while the platform is not
    moving (:meth:`~stewart.safety.Supervisor.set_limits`).

    Attributes
    ----------
    workspace:
        Pose limits of every reference (:class:`~stewart.workspace.WorkspaceLimits`,
        within the design's); None = the design's own.
    max_leg_speed:
        |desired leg rate| [m/s]; None = the design's ``actuator.speed`` (0.5 m/s).
    max_leg_acceleration:
        |desired leg acceleration| [m/s²] (100: what the 300 N actuator limit
        gives a ≈ 3 kg share of the moving mass).
    max_force:
        |force| sent to the plant [N]; None = the design's ``actuator.force``.
        Larger commands are clipped; saturated longer than
        ``force_saturation_time`` trips SAFE_STOP.
    force_saturation_time:
        Continuous saturation of any leg that trips SAFE_STOP [s] (5 ms: at
        ±300 N a 3 kg platform moves ≈ 1 mm in that time).
    max_leg_step, max_translation_step, max_rotation_step:
        Largest change of a desired leg length [m], of the platform position
        [m] and of its orientation (geodesic angle) [rad] from one tick to the
        next (defaults 1 mm, 1 mm, 0.01 rad at 1 kHz; the paper's trajectory
        uses 0.3 mm, 0.1 mm and 0.001 rad).  After ``k`` refused ticks the
        allowed step is ``min(k + 1, 3)`` times these.
    consistency_tolerance:
        |l_d − IK(pose_d)| allowed between a reference's leg lengths and its
        pose [m].
    max_gain_norm:
        Bound on each leg's ‖gains row‖ in the controller's ``state()["gains"]``
        [the controller's gain units]; None = the controller's own
        ``gain_bound`` (:meth:`~stewart.safety.Supervisor.watch_controller`), else unchecked.
        Exceeding it trips SAFE_STOP.
    following_error:
        Trip level of a leg's following error [m] (8 mm: the paper-faithful
        controller peaks at 5.9 mm while it adapts, with noise).
    following_lookahead:
        ``τ`` of the monitored error ``max(|e|, |e + τ ė|)`` [s] (50 ms): a leg
        that stops while its reference moves at ``v`` is seen ``τ v`` early.
    following_time:
        How long the monitored error must exceed ``following_error`` [s] (5 ms).
    rate_following_error:
        Trip level of a leg's *rate lag* [m/s]: the part of the commanded leg
        speed the leg does not deliver, ``min(|l̇_d|, sgn(l̇_d)(l̇_d − l̇))``
        (a jammed leg: ``|l̇_d|``; a leg lagging by ``δ``: ``δ``; a leg that
        moves faster than, or while, commanded to rest: 0; that is left to
        ``following_error``).  0.03 m/s: normal tracking peaks at 16–21 mm/s
        sustained over 15 ms (paper law, robust law, the live sensor chain,
        with σ = 1 mm/s rate noise), so a leg that stops while its reference
        moves at ≥ 40 mm/s trips well within 50 ms.  None disables it.
    rate_following_time:
        How long the rate lag must exceed ``rate_following_error`` [s] (15 ms:
        the live stream's engagement and the paper law's start transient
        exceed 30 mm/s for up to 10 ms).
    force_tracking_tolerance, force_tracking_fraction, force_tracking_time:
        A leg whose reported applied force differs from the force sent in the
        previous tick by more than ``tolerance + fraction·|sent|`` [N] for
        ``time`` [s] trips SAFE_STOP (3 N, 10 %, 5 ms; 3 N covers a matched
        disturbance of that amplitude).
    stream_period:
        Nominal period of a live reference stream [s] (0.01 = 100 Hz).
    stale_periods:
        A live stream without a new sample for this many periods is stale →
        HOLD; in (1, 3], default 2.5, so HOLD comes within 3 periods.
    hold_timeout:
        HOLD longer than this → SAFE_STOP [s] (0.5).
    loop_period:
        The control period [s] (1 ms); a tick later than
        ``deadline_periods × loop_period`` after the previous one is a missed
        deadline.
    deadline_periods:
        See ``loop_period`` (1.5).
    wall_deadline:
        Wall-clock budget between two ticks [s] for real-time loops (checked
        only when the supervisor has a ``clock``); None = not checked.
    max_overruns:
        Consecutive missed deadlines that trip SAFE_STOP (3).
    max_lateness:
        How far a paced (real-time) loop may fall behind the wall clock [s]
        before it is stopped with a FAULT (``deadline-overrun``): a tick's
        lateness is the wall time since the first tick minus its loop time
        (checked only with a ``clock``); None = not checked.  Live
        teleoperation uses 0.1 s (the sensor reference's knot history covers
        0.135 s).
    stop_time:
        Duration of the SAFE_STOP deceleration [s] (0.1).
    hold_stiffness, hold_damping:
        Gains of the hold controller [N/m], [N s/m] (20 000, 400; below the
        ≈ 2 500 N s/m at which a 1 kHz leg loop goes unstable).
    policy:
        ``"refuse"`` (hold the last valid reference) or ``"clamp"`` (bisect
        back towards it) for an invalid reference.
    auto_resume:
        Leave HOLD by itself when the stream returns with a reference within
        one step of the held pose (before ``hold_timeout``); never from
        SAFE_STOP or FAULT.
    """

    workspace: WorkspaceLimits | None = None
    max_leg_speed: float | None = None
    max_leg_acceleration: float = 100.0
    max_force: float | None = None
    force_saturation_time: float = 5e-3
    max_leg_step: float = 1e-3
    max_translation_step: float = 1e-3
    max_rotation_step: float = 0.01
    consistency_tolerance: float = 1e-6
    max_gain_norm: float | None = None
    following_error: float = 8e-3
    following_lookahead: float = 0.05
    following_time: float = 5e-3
    rate_following_error: float | None = 0.03
    rate_following_time: float = 0.015
    force_tracking_tolerance: float = 3.0
    force_tracking_fraction: float = 0.1
    force_tracking_time: float = 5e-3
    stream_period: float = 0.01
    stale_periods: float = 2.5
    hold_timeout: float = 0.5
    loop_period: float = 1e-3
    deadline_periods: float = 1.5
    wall_deadline: float | None = None
    max_overruns: int = 3
    max_lateness: float | None = None
    stop_time: float = 0.1
    hold_stiffness: float = 20_000.0
    hold_damping: float = 400.0
    policy: Literal["refuse", "clamp"] = "refuse"
    auto_resume: bool = True

    def __post_init__(self) -> None:
        if self.workspace is not None and not isinstance(self.workspace, WorkspaceLimits):
            raise InputError(f"SafetyLimits.workspace must be a WorkspaceLimits or None, got "
                             f"{type(self.workspace).__name__}")
        for name, unit in (("max_leg_speed", "m/s"), ("max_force", "N"),
                           ("max_gain_norm", "gain units"), ("wall_deadline", "s"),
                           ("rate_following_error", "m/s"), ("max_lateness", "s")):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _pos(getattr(self, name), name, unit))
        for name, unit in (("max_leg_acceleration", "m/s^2"), ("force_saturation_time", "s"),
                           ("max_leg_step", "m"), ("max_translation_step", "m"),
                           ("max_rotation_step", "rad"), ("consistency_tolerance", "m"),
                           ("following_error", "m"), ("following_time", "s"),
                           ("rate_following_time", "s"),
                           ("force_tracking_tolerance", "N"), ("force_tracking_time", "s"),
                           ("stream_period", "s"), ("hold_timeout", "s"),
                           ("loop_period", "s"), ("stop_time", "s"),
                           ("hold_stiffness", "N/m")):
            object.__setattr__(self, name, _pos(getattr(self, name), name, unit))
        for name, unit in (("following_lookahead", "s"), ("force_tracking_fraction", "-"),
                           ("hold_damping", "N s/m")):
            object.__setattr__(self, name, _pos(getattr(self, name), name, unit,
                                                allow_zero=True))
        sp = float(self.stale_periods)
        if not (math.isfinite(sp) and 1.0 < sp <= 3.0):
            raise InputError(f"SafetyLimits.stale_periods must be in (1, 3] so that a silent "
                             f"stream is held within 3 periods, got {self.stale_periods}")
        object.__setattr__(self, "stale_periods", sp)
        dp = float(self.deadline_periods)
        if not (math.isfinite(dp) and dp > 1.0):
            raise InputError(f"SafetyLimits.deadline_periods must be > 1, got "
                             f"{self.deadline_periods}")
        object.__setattr__(self, "deadline_periods", dp)
        if isinstance(self.max_overruns, bool) or not isinstance(self.max_overruns,
                                                                 int | np.integer) \
                or self.max_overruns < 1:
            raise InputError(f"SafetyLimits.max_overruns must be an integer >= 1, got "
                             f"{self.max_overruns!r}")
        if self.policy not in ("refuse", "clamp"):
            raise InputError(f"SafetyLimits.policy must be 'refuse' or 'clamp', got "
                             f"{self.policy!r}")
        # The hold controller must be stable at the loop rate: K_D Δt / m < 2
        # with m ≳ 1.3 kg of leg-space effective mass (docs/derivations_control.md: ≈ 2.5 N s/mm
        # at 1 kHz for the legs of the default design).
        kd_max = 2.0 * 1.3 / self.loop_period
        if self.hold_damping >= kd_max:
            raise InputError(f"SafetyLimits.hold_damping {self.hold_damping} N s/m is at or "
                             f"above {kd_max:.0f} N s/m, where a leg loop at "
                             f"{1 / self.loop_period:.0f} Hz goes unstable; lower it")

    def check_within(self, design: PlatformDesign) -> None:
        """Raise :class:`InputError` if a limit is looser than the design's (design ⊇ user)."""
        if self.workspace is not None:
            self.workspace.check_within(design)
        if self.max_leg_speed is not None and self.max_leg_speed > design.actuator.speed:
            raise InputError(f"SafetyLimits.max_leg_speed {self.max_leg_speed} m/s exceeds the "
                             f"design's actuator speed {design.actuator.speed} m/s; a user "
                             "limit may only be tighter")
        if self.max_force is not None and self.max_force > design.actuator.force:
            raise InputError(f"SafetyLimits.max_force {self.max_force} N exceeds the design's "
                             f"actuator force {design.actuator.force} N; a user limit may only "
                             "be tighter")

    def replace(self, **changes: Any) -> SafetyLimits:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_json_dict(self, design: PlatformDesign | None = None) -> dict[str, Any]:
        """Plain-JSON form; with ``design`` the design's values fill the Nones."""
        d: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if name == "workspace":
                ws = v if v is not None else (WorkspaceLimits.from_design(design)
                                              if design is not None else None)
                d[name] = None if ws is None else ws.to_json_dict()
            else:
                d[name] = v
        if design is not None:
            d["max_leg_speed"] = self.leg_speed(design)
            d["max_force"] = self.force(design)
        out: dict[str, Any] = json_value(d)
        return out

    def leg_speed(self, design: PlatformDesign) -> float:
        """The effective leg speed limit [m/s]."""
        return design.actuator.speed if self.max_leg_speed is None else self.max_leg_speed

    def force(self, design: PlatformDesign) -> float:
        """The effective force limit [N]."""
        return design.actuator.force if self.max_force is None else self.max_force


