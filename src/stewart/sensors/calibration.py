"""Accelerometer calibration: counts -> specific force [g].

A :class:`Calibration` maps averaged ADC counts ``c`` (3,) to the specific
force in the sensor frame, in g::

    a = M (c - b)        b: zero-g reading [counts], M: [g/count] (3, 3)

Three ways to get one:

* :func:`nominal_calibration` — datasheet values (0 g at Vs/2, 300 mV/g at
  3 V, ratiometric; 102.4 counts/g with AREF = Vs).  Used when no file is
  given.  Zero-g offsets of real parts differ by up to a few hundred mV, so
  expect errors of several degrees.
* :func:`fit_six_position` — the sensor rests with each axis pointing up and
  down (±1 g).  Per axis (the default): ``b_i = (c_i(+i) + c_i(-i)) / 2`` and
  sensitivity ``s_i = (c_i(+i) - c_i(-i)) / 2``; ``M = diag(1/s)``.
  Cross-axis terms are not estimated, and a pose tilted by δ costs only
  ``1 - cos δ`` of scale.  With ``full_matrix=True`` (method
  "six-position-full") all three channels of every pose are used: column ``i``
  of the gain matrix is ``(c(+i) - c(-i)) / 2``, ``b`` is the mean of the six
  readings and ``M`` the inverse — scale, cross-axis and the sensor's
  rotation relative to the poses, but a pose tilted by δ now tilts its column
  by ≈ δ/2, so the poses must be square (a cube or a machined fixture); the
  fit refuses poses whose pair midpoints disagree.
  :func:`calibrate_six_position` is the guided procedure.
* :func:`fit_ellipsoid` — least squares on many static orientations: the
  calibrated readings must lie on the unit sphere, ``‖M (c - b)‖ = 1``.  Gives
  the offset and a full symmetric 3×3 ``M`` (scale and cross-axis).  A rotation
  of the sensor in its mount cannot be seen from magnitudes alone; the
  symmetric ``M`` is the choice without rotation.  :func:`calibrate_ellipsoid`
  is the guided procedure.

Calibrations are saved to / loaded from TOML with the date, method, residual
and number of readings (:meth:`Calibration.save`, :meth:`Calibration.load`).
"""

from __future__ import annotations

import datetime as _dt
import math
import time
import tomllib
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..checks import check_value_kind
from ..errors import CalibrationError, InputError
from .adxl335 import NOMINAL_SUPPLY_V, nominal_counts_per_g, nominal_zero_g_counts

__all__ = [
    "Calibration",
    "CalibrationMethod",
    "nominal_calibration",
    "fit_six_position",
    "fit_ellipsoid",
    "SIX_POSES",
    "POSE_DESCRIPTIONS",
    "POSE_TILTS",
    "orientation_tilt",
    "StillnessConfig",
    "PoseGates",
    "StaticReading",
    "CountSample",
    "wait_until_still",
    "calibrate_six_position",
    "calibrate_ellipsoid",
    "CALIBRATION_FORMAT_VERSION",
]

CALIBRATION_FORMAT_VERSION = 1
CalibrationMethod = Literal["nominal", "six-position", "six-position-full", "ellipsoid"]
_METHODS: tuple[str, ...] = ("nominal", "six-position", "six-position-full", "ellipsoid")

#: The six poses, in the order the guided procedure asks for them.
SIX_POSES: tuple[str, ...] = ("+z", "-z", "+x", "-x", "+y", "-y")
#: What the user is asked to do for each pose.
POSE_DESCRIPTIONS: dict[str, str] = {
    "+z": "flat on the table, component side up (Z axis pointing up)",
    "-z": "flat, upside down (Z axis pointing down)",
    "+x": "on its edge with the X arrow pointing up",
    "-x": "on its edge with the X arrow pointing down",
    "+y": "on its edge with the Y arrow pointing up",
    "-y": "on its edge with the Y arrow pointing down",
}
_AXIS = {"x": 0, "y": 1, "z": 2}
#: Sensor tilt (roll, pitch) [rad] that puts each pose's axis up (paper eq. 30).
POSE_TILTS: dict[str, tuple[float, float]] = {
    "+z": (0.0, 0.0), "-z": (math.pi, 0.0),
    "+x": (0.0, -math.pi / 2), "-x": (0.0, math.pi / 2),
    "+y": (math.pi / 2, 0.0), "-y": (-math.pi / 2, 0.0),
}


def orientation_tilt(k: int) -> tuple[float, float]:
    """A spread of orientations for the ellipsoid procedure: the six axis poses
    first, then a golden-angle spiral over the sphere; (roll, pitch) [rad]."""
    if k < len(SIX_POSES):
        return POSE_TILTS[SIX_POSES[k]]
    i = k - len(SIX_POSES)
    z = 1.0 - 2.0 * ((i * 0.618034 + 0.25) % 1.0)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    r = math.sqrt(max(0.0, 1.0 - z * z))
    gx, gy, gz = r * math.cos(phi), r * math.sin(phi), z
    return math.atan2(gy, gz), math.atan2(-gx, math.hypot(gy, gz))


def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


@dataclass(frozen=True, kw_only=True, eq=False)
class Calibration:
    """Counts -> g map ``a = M (c - b)`` of one sensor.

    Attributes
    ----------
    offset_counts: zero-g reading ``b`` [counts], (3,).
    matrix_g_per_count: ``M`` [g/count], (3, 3).
    method: "nominal", "six-position", "six-position-full" or "ellipsoid".
    created: ISO 8601 UTC date-time of the fit.
    residual_g: RMS of ``‖a‖ - 1`` over the calibration readings [g].
    readings: number of static readings used.
    aref_v: ADC reference the counts refer to [V] (informative).
    note: free text (sensor serial, board, ...).
    """

    offset_counts: Array
    matrix_g_per_count: Array
    method: CalibrationMethod
    created: str = field(default_factory=_utc_now)
    residual_g: float = 0.0
    readings: int = 0
    aref_v: float = NOMINAL_SUPPLY_V
    note: str = ""

    def __post_init__(self) -> None:
        b = np.array(self.offset_counts, dtype=np.float64).reshape(-1)
        M = np.array(self.matrix_g_per_count, dtype=np.float64)
        if b.shape != (3,) or not np.all(np.isfinite(b)):
            raise CalibrationError(f"offset_counts must be 3 finite values, got {b}")
        if not np.all((b > 0) & (b < 1023)):
            raise CalibrationError(
                f"offset_counts {np.round(b, 2)} must lie inside the ADC range 0..1023"
            )
        if M.shape != (3, 3) or not np.all(np.isfinite(M)):
            raise CalibrationError(f"matrix_g_per_count must be a finite 3x3 matrix, got {M}")
        det = float(np.linalg.det(M))
        if det <= 0:
            raise CalibrationError(
                f"matrix_g_per_count has determinant {det:.3g} <= 0 (axes flipped or "
                "degenerate); redo the calibration"
            )
        cond = float(np.linalg.cond(M))
        if cond > 3.0:
            raise CalibrationError(
                f"matrix_g_per_count is badly conditioned (condition number {cond:.2f} > 3): "
                "the axes' sensitivities differ by more than 3x; redo the calibration"
            )
        sens = 1.0 / np.abs(np.diag(M))
        if np.any((sens < 20) | (sens > 400)):
            raise CalibrationError(
                f"sensitivities {np.round(sens, 1)} counts/g are outside 20..400 "
                "(nominal 102.4 with AREF = 3.3 V); check the wiring and AREF"
            )
        if self.method not in _METHODS:
            raise CalibrationError(
                f"method {self.method!r} must be one of {', '.join(map(repr, _METHODS))}"
            )
        if not (math.isfinite(self.residual_g) and self.residual_g >= 0):
            raise CalibrationError(f"residual_g {self.residual_g} must be finite and >= 0")
        try:
            _dt.datetime.fromisoformat(self.created.replace("Z", "+00:00"))
        except ValueError as exc:
            raise CalibrationError(f"created {self.created!r} is not an ISO 8601 date") from exc
        b.setflags(write=False)
        M.setflags(write=False)
        object.__setattr__(self, "offset_counts", b)
        object.__setattr__(self, "matrix_g_per_count", M)

    def accel_from_counts(self, counts: ArrayLike) -> Array:
        """Specific force [g] in the sensor frame for counts (..., 3)."""
        c = np.asarray(counts, dtype=np.float64)
        if c.shape[-1:] != (3,):
            raise InputError(f"counts must have shape (..., 3), got {c.shape}")
        return np.einsum("ij,...j->...i", self.matrix_g_per_count, c - self.offset_counts)

    def counts_from_accel(self, accel_g: ArrayLike) -> Array:
        """Inverse map: counts (..., 3) this calibration expects for ``accel_g`` [g]."""
        a = np.asarray(accel_g, dtype=np.float64)
        K = np.linalg.inv(self.matrix_g_per_count)
        return np.einsum("ij,...j->...i", K, a) + self.offset_counts

    @property
    def sensitivity_counts_per_g(self) -> Array:
        """Per-axis sensitivity, diagonal of ``M⁻¹`` [counts/g], (3,)."""
        return np.diag(np.linalg.inv(self.matrix_g_per_count)).copy()

    # ---- TOML ----
    def to_toml(self) -> str:
        """The calibration as a TOML document."""
        import tomli_w

        doc = {
            "calibration": {
                "format_version": CALIBRATION_FORMAT_VERSION,
                "method": self.method,
                "created": self.created,
                "residual_g": float(self.residual_g),
                "readings": int(self.readings),
                "aref_v": float(self.aref_v),
                "note": self.note,
                "offset_counts": [float(v) for v in self.offset_counts],
                "matrix_g_per_count": [[float(v) for v in row]
                                       for row in self.matrix_g_per_count],
            }
        }
        header = ("# stewart accelerometer calibration: accel_g = M @ (counts - offset)\n"
                  "# offset_counts [ADC counts], matrix_g_per_count [g/count], residual_g [g]\n")
        return header + tomli_w.dumps(doc)

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_toml` to ``path``; returns the path."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(self.to_toml(), encoding="utf-8")
        return p

    @classmethod
    def from_toml(cls, text: str, *, source: str = "<string>") -> Calibration:
        """Parse a TOML document written by :meth:`to_toml`."""
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise CalibrationError(f"{source} is not valid TOML: {exc}") from exc
        sec = doc.get("calibration")
        if not isinstance(sec, dict):
            raise CalibrationError(f"{source} has no [calibration] table")
        version = sec.get("format_version")
        if version != CALIBRATION_FORMAT_VERSION:
            raise CalibrationError(
                f"{source}: format_version {version!r} is not {CALIBRATION_FORMAT_VERSION}"
            )
        missing = [k for k in ("method", "offset_counts", "matrix_g_per_count") if k not in sec]
        if missing:
            raise CalibrationError(f"{source}: missing keys {missing} in [calibration]")
        unknown = sorted(set(sec) - set(_CALIBRATION_KEYS))
        if unknown:
            raise CalibrationError(f"{source}: unknown key(s) {unknown} in [calibration]; "
                                   f"allowed: {sorted(_CALIBRATION_KEYS)}")
        for key, kind in _CALIBRATION_KEYS.items():
            if key in sec:
                check_value_kind(sec[key], kind, f"{source}: calibration.{key}",
                                 error=CalibrationError)
        return cls(offset_counts=np.asarray(sec["offset_counts"], float),
                   matrix_g_per_count=np.asarray(sec["matrix_g_per_count"], float),
                   method=sec["method"], created=str(sec.get("created", _utc_now())),
                   residual_g=float(sec.get("residual_g", 0.0)),
                   readings=int(sec.get("readings", 0)),
                   aref_v=float(sec.get("aref_v", NOMINAL_SUPPLY_V)),
                   note=str(sec.get("note", "")))

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a calibration TOML file (strictly: every key of its kind)."""
        p = Path(path)
        try:
            text = p.read_bytes().decode("utf-8")
        except FileNotFoundError as exc:
            raise CalibrationError(
                f"calibration file {p} does not exist; create it with "
                "`stewart calibrate --out FILE`"
            ) from exc
        except IsADirectoryError as exc:
            raise CalibrationError(f"calibration file {p} is a directory; give the .toml "
                                   "file `stewart calibrate` wrote") from exc
        except UnicodeDecodeError as exc:
            raise CalibrationError(f"calibration file {p} is not UTF-8 text (byte "
                                   f"{exc.start}); give the .toml file `stewart calibrate` "
                                   "wrote") from exc
        return cls.from_toml(text, source=str(p))


#: The keys of a calibration file's [calibration] table and their kinds
#: (stewart.checks.check_value_kind).
_CALIBRATION_KEYS: dict[str, object] = {
    "format_version": "int", "method": "str", "created": "str", "note": "str",
    "offset_counts": ("vec", 3), "matrix_g_per_count": ("mat", 3, 3),
    "residual_g": "num", "readings": "int", "aref_v": "num",
}


def nominal_calibration(*, supply_v: float = NOMINAL_SUPPLY_V,
                        aref_v: float = NOMINAL_SUPPLY_V) -> Calibration:
    """Datasheet calibration (0 g = Vs/2, 300 mV/g at 3 V, ratiometric)."""
    b = np.full(3, nominal_zero_g_counts(supply_v=supply_v, aref_v=aref_v))
    s = nominal_counts_per_g(supply_v=supply_v, aref_v=aref_v)
    return Calibration(offset_counts=b, matrix_g_per_count=np.eye(3) / s, method="nominal",
                       aref_v=aref_v, note="ADXL335 datasheet typical values")


def _residual(cal_M: Array, cal_b: Array, readings: Array) -> float:
    a = (readings - cal_b) @ cal_M.T
    return float(np.sqrt(np.mean((np.linalg.norm(a, axis=1) - 1.0) ** 2)))


def fit_six_position(readings: Mapping[str, ArrayLike], *, aref_v: float = NOMINAL_SUPPLY_V,
                     note: str = "", full_matrix: bool = False,
                     max_midpoint_spread_g: float = 0.006) -> Calibration:
    """Offset and scale (per axis, or the full matrix) from the six static ±1 g poses.

    ``readings`` maps each of :data:`SIX_POSES` ("+x", "-x", ...) to the mean
    counts (3,) of that pose.  ``full_matrix=True``: the full gain matrix
    (module docstring); then each pair's midpoint ``(c(+i) + c(-i)) / 2``
    must lie within ``max_midpoint_spread_g`` [g] of the offset ``b`` (the
    mean of all six) — one pose tilted by δ puts its pair's midpoint
    ≈ sin δ / 3 g from ``b`` (5.8 mg per degree), so the default 6 mg admits
    about 1° of single-pose error (≈ 0.5° on its column).
    """
    missing = [p for p in SIX_POSES if p not in readings]
    if missing:
        raise CalibrationError(f"six-position calibration needs all six poses; missing {missing}")
    r = {k: np.asarray(readings[k], dtype=np.float64).reshape(3) for k in SIX_POSES}
    b = np.empty(3)
    s = np.empty(3)
    for name, i in _AXIS.items():
        up, down = r["+" + name][i], r["-" + name][i]
        s[i] = 0.5 * (up - down)
        b[i] = 0.5 * (up + down)
        if s[i] <= 0:
            raise CalibrationError(
                f"axis {name.upper()}: reading up {up:.1f} is not above reading down "
                f"{down:.1f} counts; the +{name}/-{name} poses were swapped or wrong"
            )
    data = np.stack([r[k] for k in SIX_POSES])
    if not full_matrix:
        M = np.diag(1.0 / s)
        return Calibration(offset_counts=b, matrix_g_per_count=M, method="six-position",
                           residual_g=_residual(M, b, data), readings=6, aref_v=aref_v,
                           note=note)
    if not (math.isfinite(max_midpoint_spread_g) and max_midpoint_spread_g > 0):
        raise InputError(f"max_midpoint_spread_g must be finite and > 0 g, got "
                         f"{max_midpoint_spread_g}")
    # c(±i) = ±K e_i + b: column i of K from the pair, b from all six readings
    K = np.column_stack([0.5 * (r["+" + name] - r["-" + name]) for name in "xyz"])
    b = data.mean(axis=0)
    try:
        M = np.asarray(np.linalg.inv(K), dtype=np.float64)
    except np.linalg.LinAlgError as exc:
        raise CalibrationError("the six poses give a singular gain matrix; redo them") from exc
    for name in "xyz":
        mid = 0.5 * (r["+" + name] + r["-" + name])
        off_g = float(np.linalg.norm(M @ (mid - b)))
        if off_g > max_midpoint_spread_g:
            raise CalibrationError(
                f"the ±{name.upper()} poses' midpoint is {off_g * 1e3:.1f} mg from the offset "
                f"all six poses give (limit {max_midpoint_spread_g * 1e3:.1f} mg; one pose "
                "tilted by 1° gives ≈ 6 mg): a pose was not square. The full-matrix fit needs "
                "square poses (a cube or fixture); redo them, or use the per-axis six-position "
                "fit"
            )
    return Calibration(offset_counts=b, matrix_g_per_count=M, method="six-position-full",
                       residual_g=_residual(M, b, data), readings=6, aref_v=aref_v, note=note)


def _sym_from_params(p: Array) -> Array:
    return np.array([[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]])


def fit_ellipsoid(readings: ArrayLike, *, aref_v: float = NOMINAL_SUPPLY_V,
                  max_residual_g: float = 0.03, note: str = "") -> Calibration:
    """Least-squares ellipsoid fit: offset and symmetric 3×3 ``M`` from static readings.

    ``readings`` (N, 3) mean counts of N ≥ 12 static orientations that point
    each axis both up and down.  An algebraic quadric fit gives the start; a
    geometric fit of ``‖M (c - b)‖ - 1`` (scipy least_squares) refines it.
    Raises :class:`CalibrationError` if the orientations cover too little of
    the sphere or the residual exceeds ``max_residual_g`` [g].
    """
    from scipy.optimize import least_squares

    X = np.asarray(readings, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] < 12:
        raise CalibrationError(
            f"the ellipsoid fit needs at least 12 static readings (N, 3), got shape {X.shape}; "
            "record more orientations"
        )
    if not np.all(np.isfinite(X)):
        raise CalibrationError("ellipsoid readings contain non-finite values")
    z0 = nominal_zero_g_counts(aref_v=aref_v)
    s0 = nominal_counts_per_g(aref_v=aref_v)
    U = (X - z0) / s0  # about ±1, for conditioning
    u, v, w = U.T
    D = np.column_stack([u * u, v * v, w * w, 2 * u * v, 2 * u * w, 2 * v * w,
                         2 * u, 2 * v, 2 * w])
    p, *_ = np.linalg.lstsq(D, np.ones(len(U)), rcond=None)
    A = _sym_from_params(p[:6])
    g = p[6:]
    try:
        c = -np.linalg.solve(A, g)
    except np.linalg.LinAlgError as exc:
        raise CalibrationError("the ellipsoid fit is degenerate; record more orientations") \
            from exc
    A = A / (1.0 + c @ A @ c)
    evals, evecs = np.linalg.eigh(A)
    if np.any(evals <= 0):
        raise CalibrationError(
            "the readings do not lie on an ellipsoid (the fit is not positive definite); "
            "the sensor was probably moving: hold each orientation still"
        )
    M0 = evecs @ np.diag(np.sqrt(evals)) @ evecs.T

    def resid(q: Array) -> Array:
        M = _sym_from_params(q[:6])
        return np.asarray(np.linalg.norm((U - q[6:]) @ M.T, axis=1) - 1.0)

    q0 = np.concatenate([[M0[0, 0], M0[1, 1], M0[2, 2], M0[0, 1], M0[0, 2], M0[1, 2]], c])
    sol = least_squares(resid, q0, method="lm", xtol=1e-12, ftol=1e-12)
    Mu = _sym_from_params(sol.x[:6])
    cu = sol.x[6:]
    dirs = (U - cu) @ Mu.T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for i, name in enumerate("XYZ"):
        if dirs[:, i].max() < 0.5 or dirs[:, i].min() > -0.5:
            raise CalibrationError(
                f"the orientations never point the {name} axis both up and down "
                f"(its gravity component ranges {dirs[:, i].min():+.2f}.."
                f"{dirs[:, i].max():+.2f} g); "
                f"add orientations with {name} pointing up and down"
            )
    M = Mu / s0
    b = z0 + s0 * cu
    res = _residual(M, b, X)
    if res > max_residual_g:
        raise CalibrationError(
            f"ellipsoid fit residual {res * 1e3:.1f} mg exceeds {max_residual_g * 1e3:.1f} mg: "
            "some orientations were not static; redo them"
        )
    return Calibration(offset_counts=b, matrix_g_per_count=M, method="ellipsoid",
                       residual_g=res, readings=len(X), aref_v=aref_v, note=note)


# ---------------------------------------------------------------------------
# guided procedures
# ---------------------------------------------------------------------------


class CountSample(Protocol):
    """Anything with a time ``t_s`` [s] and averaged ``counts`` (3,) — e.g.
    :class:`stewart.sensors.link.Sample`."""

    @property
    def t_s(self) -> float: ...

    @property
    def counts(self) -> Array: ...


@dataclass(frozen=True, kw_only=True)
class StillnessConfig:
    """When is the sensor "still"?

    Attributes
    ----------
    settle_s: ignore samples for this long after the user confirms a pose [s].
    window_s: length of the window that must be still [s].
    max_std_counts: per-axis standard deviation allowed in the window [counts]
        (the sensor's own noise is below 1 count; a hand-held one moves more).
    average_s: once still, average over this long (still throughout) [s].
    timeout_s: give up waiting for stillness after this long [s].
    """

    settle_s: float = 0.3
    window_s: float = 0.5
    max_std_counts: float = 1.5
    average_s: float = 1.0
    timeout_s: float = 30.0

    def __post_init__(self) -> None:
        for name in ("window_s", "max_std_counts", "average_s", "timeout_s"):
            if getattr(self, name) <= 0:
                raise InputError(f"{name} {getattr(self, name)} must be > 0")
        if self.settle_s < 0:
            raise InputError(f"settle_s {self.settle_s} must be >= 0")


@dataclass(frozen=True, kw_only=True)
class PoseGates:
    """Plausibility gates for the six-position procedure, in nominal g.

    Before calibration the zero-g offsets are unknown (datasheet: up to ±0.5 g
    on X/Y, ±1 g on Z at 3 V), so the single-pose gate is loose; the pair
    gate (difference of the up and down poses, where offsets cancel) is tight.

    Attributes
    ----------
    zero_tolerance_g: per-axis tolerance on the single-pose reading, (3,) [g].
    pair_scale_tolerance: allowed relative error of (up - down)/2 vs the
        nominal sensitivity [-].
    pair_cross_tolerance_g: allowed change of the other two axes between the up
        and down poses [g] (a tilted pose shows here).
    """

    zero_tolerance_g: tuple[float, float, float] = (0.6, 0.6, 1.0)
    pair_scale_tolerance: float = 0.2
    pair_cross_tolerance_g: float = 0.25


@dataclass(frozen=True, kw_only=True)
class StaticReading:
    """Mean of a still period: counts (3,) [counts], per-axis std [counts],
    number of samples, start time [s]."""

    counts: Array
    std_counts: Array
    samples: int
    t_start_s: float


def wait_until_still(samples: Iterator[CountSample], config: StillnessConfig, *,
                     not_before_s: float = -math.inf) -> StaticReading:
    """Consume ``samples`` until a still window is followed by ``average_s`` of
    stillness; return the mean.  Samples older than ``not_before_s`` [s] are
    skipped.  Raises :class:`CalibrationError` after ``timeout_s`` of sensor time.
    """
    window: deque[tuple[float, Array]] = deque()
    t_first: float | None = None
    for s in samples:
        t = float(s.t_s)
        if t < not_before_s:
            continue
        if t_first is None:
            t_first = t
        if t - t_first > config.timeout_s:
            raise CalibrationError(
                f"the sensor did not keep still (std <= {config.max_std_counts} counts over "
                f"{config.window_s} s) within {config.timeout_s:.0f} s; rest it on a firm surface"
            )
        window.append((t, np.asarray(s.counts, dtype=np.float64)))
        span = config.window_s + config.average_s
        while window and t - window[0][0] > span:
            window.popleft()
        if t - window[0][0] < span * 0.999:
            continue
        data = np.stack([c for _, c in window])
        if np.all(data.std(axis=0) <= config.max_std_counts):
            return StaticReading(counts=data.mean(axis=0), std_counts=data.std(axis=0),
                                 samples=len(data), t_start_s=window[0][0])
        # not still: drop the oldest half so the window slides on
        for _ in range(len(window) // 2):
            window.popleft()
    raise CalibrationError("the sample stream ended before the sensor was still")


def _check_single_pose(pose: str, counts: Array, gates: PoseGates, zero: float,
                       sens: float) -> str | None:
    g = (counts - zero) / sens
    axis = _AXIS[pose[1]]
    sign = 1.0 if pose[0] == "+" else -1.0
    tol = gates.zero_tolerance_g[axis]
    if not (1.0 - tol <= sign * g[axis] <= 1.0 + tol):
        return (f"pose {pose}: axis {pose[1].upper()} reads {g[axis]:+.2f} g (nominal), expected "
                f"{sign:+.0f} g within ±{tol:.2f} g; place it {POSE_DESCRIPTIONS[pose]}")
    for j in range(3):
        if j != axis and abs(g[j]) > gates.zero_tolerance_g[j] + 0.2:
            return (f"pose {pose}: axis {'XYZ'[j]} reads {g[j]:+.2f} g (nominal), expected near "
                    f"0 g (±{gates.zero_tolerance_g[j] + 0.2:.2f} g); the sensor is tilted")
    return None


def _check_pair(axis_name: str, up: Array, down: Array, gates: PoseGates,
                sens: float) -> str | None:
    i = _AXIS[axis_name]
    half = 0.5 * (up[i] - down[i]) / sens
    if abs(half - 1.0) > gates.pair_scale_tolerance:
        return (f"axis {axis_name.upper()}: (up - down)/2 = {half:.3f} g (nominal), expected "
                f"1 ± {gates.pair_scale_tolerance:.2f} g; redo both {axis_name} poses")
    for j in range(3):
        if j != i:
            d = abs(up[j] - down[j]) / sens
            if d > gates.pair_cross_tolerance_g:
                return (f"axis {axis_name.upper()}: axis {'XYZ'[j]} changed by {d:.2f} g between "
                        f"the up and down poses (limit {gates.pair_cross_tolerance_g:.2f} g); "
                        "hold the sensor square to the table and redo both poses")
    return None


def calibrate_six_position(samples: Iterator[CountSample], *,
                           prompt: Callable[[str], object] = print,
                           confirm: Callable[[str], object] = input,
                           clock: Callable[[], float] = time.monotonic,
                           stillness: StillnessConfig | None = None,
                           gates: PoseGates | None = None, max_attempts: int = 3,
                           aref_v: float = NOMINAL_SUPPLY_V, note: str = "",
                           on_pose: Callable[[str], object] | None = None,
                           full_matrix: bool = False) -> Calibration:
    """Guided six-position calibration (per-axis, or ``full_matrix``: see
    :func:`fit_six_position`).

    For each pose of :data:`SIX_POSES`: ``confirm(text)`` asks the user to place
    the sensor (returns when they are ready, e.g. ``input``), the procedure
    waits until the sensor is still, averages, and checks the pose (loose
    single-pose gate, then the pair gate once both poses of an axis are in).
    A rejected pose is explained with ``prompt`` and asked again, up to
    ``max_attempts`` times.  ``samples`` yields trusted samples (their ``t_s``
    on the same clock as ``clock``).  ``on_pose(name)`` is called with the pose
    ("+z", ...) before each request (an emulated sensor uses it to move).
    """
    still = stillness or StillnessConfig()
    gate = gates or PoseGates()
    zero = nominal_zero_g_counts(aref_v=aref_v)
    sens = nominal_counts_per_g(aref_v=aref_v)
    readings: dict[str, Array] = {}
    order = list(SIX_POSES)
    attempts: dict[str, int] = dict.fromkeys(order, 0)
    k = 0
    while k < len(order):
        pose = order[k]
        attempts[pose] += 1
        if attempts[pose] > max_attempts:
            raise CalibrationError(
                f"pose {pose} was rejected {max_attempts} times; check the wiring (X/Y/Z -> "
                "A0/A1/A2, AREF -> 3.3 V) and the axis markings"
            )
        if on_pose is not None:
            on_pose(pose)
        confirm(f"[{k + 1}/6] Place the sensor {POSE_DESCRIPTIONS[pose]}, keep it still, "
                "then press Enter")
        reading = wait_until_still(samples, still, not_before_s=clock() + still.settle_s)
        problem = _check_single_pose(pose, reading.counts, gate, zero, sens)
        if problem:
            prompt("rejected: " + problem)
            continue
        readings[pose] = reading.counts
        prompt(f"pose {pose}: counts {np.round(reading.counts, 2)} "
               f"(std {np.round(reading.std_counts, 2)}) accepted")
        if pose[0] == "-":
            axis = pose[1]
            problem = _check_pair(axis, readings["+" + axis], readings[pose], gate, sens)
            if problem:
                prompt("rejected: " + problem)
                del readings["+" + axis], readings[pose]
                k -= 1
                continue
        k += 1
    cal = fit_six_position(readings, aref_v=aref_v, note=note, full_matrix=full_matrix)
    prompt(f"{cal.method} calibration: offsets {np.round(cal.offset_counts, 2)} counts, "
           f"sensitivities {np.round(cal.sensitivity_counts_per_g, 2)} counts/g, "
           f"residual {cal.residual_g * 1e3:.2f} mg")
    return cal


def calibrate_ellipsoid(samples: Iterator[CountSample], *, orientations: int = 14,
                        prompt: Callable[[str], object] = print,
                        confirm: Callable[[str], object] = input,
                        clock: Callable[[], float] = time.monotonic,
                        stillness: StillnessConfig | None = None,
                        aref_v: float = NOMINAL_SUPPLY_V, note: str = "",
                        on_pose: Callable[[int], object] | None = None) -> Calibration:
    """Guided ellipsoid calibration from ``orientations`` (≥ 12) static poses.

    The user is asked for widely different orientations (each axis up and
    down, and in between); each is recorded once still.  See :func:`fit_ellipsoid`.
    ``on_pose(k)`` is called before request k (0-based; an emulated sensor uses it).
    """
    if orientations < 12:
        raise InputError(f"orientations {orientations} must be >= 12 for the ellipsoid fit")
    still = stillness or StillnessConfig()
    hints = ["Z up", "Z down", "X up", "X down", "Y up", "Y down"]
    data: list[Array] = []
    for k in range(orientations):
        hint = hints[k] if k < len(hints) else "any new, tilted orientation"
        if on_pose is not None:
            on_pose(k)
        confirm(f"[{k + 1}/{orientations}] Rest the sensor still with {hint}, then press Enter")
        reading = wait_until_still(samples, still, not_before_s=clock() + still.settle_s)
        data.append(reading.counts)
        prompt(f"orientation {k + 1}: counts {np.round(reading.counts, 2)} recorded")
    cal = fit_ellipsoid(np.stack(data), aref_v=aref_v, note=note)
    prompt(f"ellipsoid calibration: offsets {np.round(cal.offset_counts, 2)} counts, "
           f"residual {cal.residual_g * 1e3:.2f} mg over {cal.readings} orientations")
    return cal

