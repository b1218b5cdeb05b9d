"""Reference sources: where desired poses come from.

A reference gives, at time ``t`` [s], the desired pose ``[x, y, z, roll,
pitch, yaw]`` [m, rad], its twist ``[v; ω]`` [m/s, rad/s] and the twist's
derivative ``[v̇; ω̇]`` [m/s^2, rad/s^2], all in the base frame (the
conventions of :mod:`stewart.kinematics`).  Sources:

* :class:`PaperTrajectory` — the paper's eqs. (33)–(34): ``roll = π/6 sin 2t``,
  ``Z = 0.05 sin 2t + 0.3``, all else zero;
* :class:`RampedReference` — blends from a rest pose into another reference
  over ``ramp_time`` (docs/experiment.md: a plant at rest must not be asked to jump onto
  a moving reference);
* :class:`TabulatedReference` — samples from a file (CSV written by
  ``stewart record``), interpolated by a C² cubic spline.

The live sensor stream is :mod:`stewart.sensors.reference`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from ._types import Array
from .errors import InputError
from .rotations import omega_dot_from_euler, omega_from_euler_rates

__all__ = [
    "ReferenceSample",
    "Reference",
    "EulerReference",
    "PaperTrajectory",
    "PaperAboutHome",
    "RampedReference",
    "TabulatedReference",
    "paper_reference",
    "smootherstep",
    "twist_from_pose_derivatives",
    "POSE_COLUMNS",
    "RECORD_EXTRA_COLUMNS",
]


#: Column names of a pose in files (units in the names).
POSE_COLUMNS = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")
#: Columns of a ``stewart record`` file besides ``t_s`` and the pose: allowed
#: in a reference file and not used by it.
RECORD_EXTRA_COLUMNS = ("seq", "sensor_roll_rad", "sensor_pitch_rad")


def _read_table(src: Path, text: str) -> tuple[list[str], dict[str, int],
                                               list[tuple[int, list[float]]]]:
    """(header, column index by name, [(line number, values)]) of a strict CSV."""
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[float]]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header, header_line = cells, lineno
            continue
        if len(cells) != len(header):
            raise InputError(f"{src} line {lineno}: {len(cells)} cells, the header (line "
                             f"{header_line}) has {len(header)}")
        values = []
        for name, cell in zip(header, cells, strict=True):
            if cell == "":
                raise InputError(f"{src} line {lineno}: column {name!r} is empty")
            try:
                v = float(cell)
            except ValueError as exc:
                raise InputError(f"{src} line {lineno}: column {name!r} is {cell!r}, not a "
                                 "number") from exc
            if not math.isfinite(v):
                raise InputError(f"{src} line {lineno}: column {name!r} is {cell}, not finite")
            values.append(v)
        rows.append((lineno, values))
    if header is None:
        raise InputError(f"reference file {src} has no header line (t_s, "
                         f"{', '.join(POSE_COLUMNS)})")
    expected = ("t_s", *POSE_COLUMNS)
    allowed = set(expected) | set(RECORD_EXTRA_COLUMNS)
    unknown = [c for c in header if c not in allowed]
    missing = [c for c in expected if c not in header]
    dupes = sorted({c for c in header if header.count(c) > 1})
    if unknown or missing or dupes:
        what = "; ".join(part for part in (
            f"missing {', '.join(missing)}" if missing else "",
            f"unknown {', '.join(repr(c) for c in unknown)}" if unknown else "",
            f"repeated {', '.join(dupes)}" if dupes else "") if part)
        raise InputError(f"{src} line {header_line}: the header's columns are wrong ({what}); "
                         f"expected {', '.join(expected)} (units in the names; "
                         f"{', '.join(RECORD_EXTRA_COLUMNS)} may follow), found "
                         f"{', '.join(header)}")
    return header, {c: header.index(c) for c in header}, rows


@dataclass(frozen=True, slots=True)
class ReferenceSample:
    """Desired state at one or many instants.

    Attributes
    ----------
    pose: ``[x, y, z, roll, pitch, yaw]`` [m, rad], (..., 6).
    twist: ``[v; ω]`` base frame [m/s, rad/s], (..., 6).
    twist_dot: ``[v̇; ω̇]`` base frame [m/s^2, rad/s^2], (..., 6).
    """

    pose: Array
    twist: Array
    twist_dot: Array


class Reference(Protocol):
    """Anything that yields a :class:`ReferenceSample` for a time ``t`` [s]."""

    def sample(self, t: ArrayLike) -> ReferenceSample:
        """Desired pose, twist and twist derivative at time(s) ``t`` [s]."""
        ...


def twist_from_pose_derivatives(pose: Array, pose_dot: Array, pose_ddot: Array
                                ) -> tuple[Array, Array]:
    """Base-frame twist and its derivative from Euler-pose derivatives.

    ``pose_dot = [ẋ, ẏ, ż, φ̇, θ̇, ψ̇]``; ``ω = E(euler) · euler_rates``.
    """
    twist = np.concatenate([pose_dot[..., :3],
                            omega_from_euler_rates(pose[..., 3:], pose_dot[..., 3:])], axis=-1)
    twist_dot = np.concatenate(
        [pose_ddot[..., :3],
         omega_dot_from_euler(pose[..., 3:], pose_dot[..., 3:], pose_ddot[..., 3:])], axis=-1)
    return twist, twist_dot


class EulerReference(abc.ABC):
    """Base class for references defined by a pose curve in Euler coordinates.

    Subclasses implement :meth:`pose_derivatives` returning the pose and its
    first two time derivatives (Euler rates, not ω); :meth:`sample` converts.
    """

    @abc.abstractmethod
    def pose_derivatives(self, t: Array) -> tuple[Array, Array, Array]:
        """Pose [m, rad], its first and second time derivatives (Euler rates) at ``t``."""

    def sample(self, t: ArrayLike) -> ReferenceSample:
        tt = np.asarray(t, dtype=np.float64)
        if not np.all(np.isfinite(tt)):
            raise InputError(f"reference time must be finite, got {tt}")
        pose, d1, d2 = self.pose_derivatives(tt)
        twist, twist_dot = twist_from_pose_derivatives(pose, d1, d2)
        return ReferenceSample(pose=pose, twist=twist, twist_dot=twist_dot)


@dataclass(frozen=True, kw_only=True)
class PaperTrajectory(EulerReference):
    """The paper's eqs. (33)–(34).

    ``roll(t) = roll_amplitude · sin(ω t)``, ``z(t) = z_mean + z_amplitude ·
    sin(ω t)``, other coordinates zero.

    Attributes
    ----------
    roll_amplitude: [rad], default π/6.
    z_amplitude: [m], default 0.05.
    z_mean: [m], default 0.3 (relative to the base datum; docs/conventions.md).
    angular_frequency: ω [rad/s], default 2.
    """

    roll_amplitude: float = math.pi / 6
    z_amplitude: float = 0.05
    z_mean: float = 0.3
    angular_frequency: float = 2.0

    def __post_init__(self) -> None:
        for name in ("roll_amplitude", "z_amplitude", "z_mean", "angular_frequency"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"PaperTrajectory.{name} must be finite")

    def pose_derivatives(self, t: Array) -> tuple[Array, Array, Array]:
        w = self.angular_frequency
        s, c = np.sin(w * t), np.cos(w * t)
        pose = np.zeros(t.shape + (6,))
        d1 = np.zeros_like(pose)
        d2 = np.zeros_like(pose)
        pose[..., 2] = self.z_mean + self.z_amplitude * s
        pose[..., 3] = self.roll_amplitude * s
        d1[..., 2] = self.z_amplitude * w * c
        d1[..., 3] = self.roll_amplitude * w * c
        d2[..., 2] = -self.z_amplitude * w * w * s
        d2[..., 3] = -self.roll_amplitude * w * w * s
        return pose, d1, d2


@dataclass(frozen=True, kw_only=True)
class PaperAboutHome(EulerReference):
    """The paper's eqs. (33)–(34) about another robot's home pose, scaled.

    ``roll(t) = roll_home + scale · roll_amplitude · sin(ω t)``,
    ``z(t) = z_home + scale · z_amplitude · sin(ω t)``, every other coordinate
    at home: the paper's motion for a platform whose home is not the paper's
    (an imported model).  ``scale`` ≤ 1 shrinks both amplitudes by one common
    factor where the full motion leaves the platform's workspace.

    Attributes
    ----------
    home: the home pose ``[x, y, z, roll, pitch, yaw]`` [m, rad], six numbers.
    scale: common amplitude factor, in (0, 1].
    roll_amplitude: [rad], default π/6; z_amplitude: [m], default 0.05;
    angular_frequency: ω [rad/s], default 2.
    """

    home: tuple[float, ...]
    scale: float = 1.0
    roll_amplitude: float = math.pi / 6
    z_amplitude: float = 0.05
    angular_frequency: float = 2.0

    def __post_init__(self) -> None:
        home = tuple(float(v) for v in self.home)
        if len(home) != 6 or not all(math.isfinite(v) for v in home):
            raise InputError(f"PaperAboutHome.home must be six finite numbers, got {self.home}")
        object.__setattr__(self, "home", home)
        if not (math.isfinite(self.scale) and 0.0 < self.scale <= 1.0):
            raise InputError(f"PaperAboutHome.scale must be in (0, 1], got {self.scale}")
        for name in ("roll_amplitude", "z_amplitude", "angular_frequency"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"PaperAboutHome.{name} must be finite")

    def pose_derivatives(self, t: Array) -> tuple[Array, Array, Array]:
        w = self.angular_frequency
        s, c = np.sin(w * t), np.cos(w * t)
        pose = np.broadcast_to(np.asarray(self.home), t.shape + (6,)).copy()
        d1 = np.zeros_like(pose)
        d2 = np.zeros_like(pose)
        for k, amp in ((2, self.z_amplitude), (3, self.roll_amplitude)):
            a = self.scale * amp
            pose[..., k] += a * s
            d1[..., k] = a * w * c
            d2[..., k] = -a * w * w * s
        return pose, d1, d2


def smootherstep(x: ArrayLike) -> tuple[Array, Array, Array]:
    """Quintic ramp ``6x⁵ − 15x⁴ + 10x³`` on [0, 1] and its two derivatives.

    Quintic (not the cubic smoothstep) so the blended reference is C²: the
    computed-torque baseline feeds forward the reference acceleration, which a
    cubic ramp would make jump at both ends.
    """
    u = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    inside = (np.asarray(x) > 0.0) & (np.asarray(x) < 1.0)
    s = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = np.where(inside, 30.0 * u * u * (1.0 - u) ** 2, 0.0)
    dds = np.where(inside, 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u), 0.0)
    return s, ds, dds


@dataclass(frozen=True, kw_only=True)
class RampedReference(EulerReference):
    """``start + s(t / T) · (inner(t) − start)`` with the quintic ramp ``s``.

    After ``ramp_time`` [s] it equals ``inner`` exactly (docs/experiment.md).

    Attributes
    ----------
    inner: the reference to blend into (an :class:`EulerReference`).
    start: the rest pose [m, rad], (6,).
    ramp_time: T [s], > 0.
    """

    inner: EulerReference
    start: Array = field(default_factory=lambda: np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0]))
    ramp_time: float = 0.5

    def __post_init__(self) -> None:
        start = np.asarray(self.start, dtype=np.float64)
        if start.shape != (6,) or not np.all(np.isfinite(start)):
            raise InputError(f"RampedReference.start must be a finite (6,) pose, got {start}")
        if not (math.isfinite(self.ramp_time) and self.ramp_time > 0.0):
            raise InputError(f"ramp_time must be > 0 s, got {self.ramp_time}")
        object.__setattr__(self, "start", start)

    def pose_derivatives(self, t: Array) -> tuple[Array, Array, Array]:
        p, d1, d2 = self.inner.pose_derivatives(t)
        T = self.ramp_time
        s, ds, dds = smootherstep(t / T)
        s, ds, dds = s[..., None], ds[..., None] / T, dds[..., None] / T ** 2
        delta = p - self.start
        pose = self.start + s * delta
        vel = ds * delta + s * d1
        acc = dds * delta + 2.0 * ds * d1 + s * d2
        return pose, vel, acc


def paper_reference(design_home: ArrayLike | None = None, ramp_time: float = 0.5
                    ) -> RampedReference:
    """The paper's experiment reference: eqs. (33)–(34) ramped in from home."""
    home = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0]) if design_home is None \
        else np.asarray(design_home, float)
    return RampedReference(inner=PaperTrajectory(), start=home, ramp_time=ramp_time)


@dataclass(frozen=True, kw_only=True)
class TabulatedReference(EulerReference):
    """A pose table interpolated by a C² cubic spline (natural ends).

    Attributes
    ----------
    times: strictly increasing sample times [s], (N,), N ≥ 4.
    poses: poses [m, rad], (N, 6).
    hold_after_end: beyond the last sample, hold the last pose at rest.
    """

    times: Array
    poses: Array
    hold_after_end: bool = True

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        t = np.asarray(self.times, dtype=np.float64)
        p = np.asarray(self.poses, dtype=np.float64)
        if t.ndim != 1 or t.size < 4 or p.shape != (t.size, 6):
            raise InputError(
                f"a tabulated reference needs N >= 4 times (N,) and poses (N, 6), got "
                f"{t.shape} and {p.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise InputError("tabulated reference contains non-finite values")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmin(np.diff(t)))
            raise InputError(
                f"reference times must increase strictly: row {k + 1} t = {t[k + 1]} s "
                f"follows t = {t[k]} s"
            )
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "poses", p)
        object.__setattr__(self, "_spline", CubicSpline(t, p, axis=0, bc_type="natural"))

    @property
    def duration(self) -> float:
        """Last sample time [s]."""
        return float(self.times[-1])

    def pose_derivatives(self, t: Array) -> tuple[Array, Array, Array]:
        spline = self._spline  # type: ignore[attr-defined]
        tc = np.clip(t, self.times[0], self.times[-1])
        pose = spline(tc)
        d1 = spline(tc, 1)
        d2 = spline(tc, 2)
        if self.hold_after_end:
            outside = (t > self.times[-1]) | (t < self.times[0])
            d1 = np.where(outside[..., None], 0.0, d1)
            d2 = np.where(outside[..., None], 0.0, d2)
        return pose, d1, d2

    @classmethod
    def from_csv(cls, path: str | Path) -> TabulatedReference:
        """Read a pose file strictly (the format ``stewart record`` writes).

        A header with ``t_s`` and every column of :data:`POSE_COLUMNS` (units in
        the names); the recording's own extra columns (:data:`RECORD_EXTRA_COLUMNS`)
        are allowed and ignored, any other column is an error.  Lines starting
        with ``#`` are comments, blank lines are skipped.  Every cell must be a
        finite number, the times must increase strictly and start at 0 s.
        Every error names the file and its line number (comments counted).
        """
        src = Path(path)
        try:
            text = src.read_bytes().decode("utf-8")
        except FileNotFoundError as exc:
            raise InputError(f"reference file {src} does not exist") from exc
        except IsADirectoryError as exc:
            raise InputError(f"reference file {src} is a directory; give a CSV file") from exc
        except UnicodeDecodeError as exc:
            raise InputError(f"reference file {src} is not UTF-8 text (byte {exc.start}); "
                             "give the CSV that stewart record writes") from exc
        header, columns, rows = _read_table(src, text)
        times = np.array([r[1][columns["t_s"]] for r in rows])
        poses = np.array([[r[1][columns[c]] for c in POSE_COLUMNS] for r in rows])
        for k in range(1, len(rows)):
            if not times[k] > times[k - 1]:
                word = "repeats" if times[k] == times[k - 1] else "goes back from"
                raise InputError(f"{src} line {rows[k][0]}: t_s = {times[k]:g} s {word} "
                                 f"{times[k - 1]:g} s (line {rows[k - 1][0]}); times must "
                                 "increase strictly")
        if len(rows) < 4:
            raise InputError(f"reference file {src} has {len(rows)} sample rows; at least 4 "
                             "are needed (the reference is a cubic spline)")
        if abs(times[0]) > 1e-9:
            raise InputError(f"reference file {src} spans {times[0]:g}–{times[-1]:g} s but must "
                             f"start at 0 s (line {rows[0][0]}); it is never shifted silently")
        del header
        return cls(times=times, poses=poses)

