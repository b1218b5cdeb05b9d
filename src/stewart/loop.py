"""The closed-loop runner: reference → (supervisor) → controller → plant.

:func:`run_closed_loop` runs one experiment described by a frozen, picklable
:class:`LoopConfig` and returns a :class:`SimulationResult`:

* fixed control rate (default 1 kHz), zero-order hold: the force computed at
  ``t_k`` acts on the plant during ``[t_k, t_k + Δt)`` (``substeps`` plant
  steps of ``Δt / substeps``);
* the reference (default the paper's eqs. 33–34 ramped in from home, docs/experiment.md)
  is sampled for the whole run **in one batch before motion**, mapped to leg
  lengths, rates and accelerations by :mod:`stewart.kinematics`, and checked
  against the stroke; each tick only takes a view of row k;
* actuator saturation happens in the plant: the log keeps the commanded forces
  and the forces the plant reports as applied;
* measurement noise (leg lengths and rates, seeded) reaches only the
  controller; every error in the result is of the true plant state;
* an optional force disturbance is added at the plant input (a matched
  disturbance, e.g. 2 N at 0.5 Hz on every leg);
* logging goes to preallocated arrays (every ``log_every``-th tick);
* a plant divergence (:class:`~stewart.errors.PlantDivergenceError`) or a
  non-finite command ends the run early and marks it diverged with the reason.

Supervisor hook (:class:`Supervisor`, implemented by :mod:`stewart.safety`):
``start(t0, measurement, reference_batch)`` once before the loop (may raise to
refuse), then per tick ``filter_reference`` before and ``filter_forces`` after
the controller; its ``events`` are copied into the result.

A :class:`LiveReference` (anything with ``sample(t) -> ReferenceSample``) can
replace the precomputed trajectory for teleoperation; ``realtime=True`` paces
the loop to the wall clock.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time as _time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from ._types import Array, is_f64_array, new_slotted, slot_setters
from .control.adaptive import PaperAdaptivePIDParams
from .control.base import Controller, ControllerParams, LegReference
from .design import PlatformDesign, paper_design
from .errors import (
    ConvergenceError,
    InputError,
    PlantDivergenceError,
    SingularityError,
    StewartError,
    UnreachablePoseError,
)
from .kinematics import inverse_kinematics, leg_accelerations, leg_rates, leg_reference
from .plants.base import Measurement, MeasurementNoise, Plant
from .rt_priority import DEFAULT_RT_PRIORITY
from .trajectory import POSE_COLUMNS, Reference, ReferenceSample, paper_reference

_log = logging.getLogger(__name__)

__all__ = [
    "MeasurementNoise",
    "Observer",
    "OBSERVER_BUDGET_S",
    "TickSnapshot",
    "Disturbance",
    "LoopConfig",
    "LiveReference",
    "Supervisor",
    "SimulationResult",
    "run_closed_loop",
    "make_plant",
    "PLANT_KINDS",
    "TRACKING_TOLERANCE_M",
    "SATURATION_LIMIT_FRACTION",
    "PARAMETER_TOLERANCE",
]

#: |leg error| that counts as tracking for ``tracking_settling_time_s`` [m].
TRACKING_TOLERANCE_M = 2e-3
#: Fraction of saturated ticks above which a run counts as diverged.
SATURATION_LIMIT_FRACTION = 0.01
#: Band of ``parameter_settling_time_s``, as a fraction of each gain's largest magnitude.
PARAMETER_TOLERANCE = 0.05

PlantKind = Literal["mujoco", "model", "external"]
#: The plant kinds :func:`make_plant` builds.
PLANT_KINDS = ("mujoco", "model", "external")


# ------------------------------------------------------------------ configuration


@dataclass(frozen=True, kw_only=True)
class Disturbance:
    """A bounded sinusoidal force added to every leg's command at the plant input.

    ``d_i(t) = amplitude_n · sin(2π f t + phase_i)`` [N].

    Attributes
    ----------
    amplitude_n: amplitude [N] ≥ 0 (0: none).
    frequency_hz: frequency [Hz] ≥ 0.
    phases_rad: phase per leg [rad], six values (default all 0: in phase).
    """

    amplitude_n: float = 0.0
    frequency_hz: float = 0.5
    phases_rad: tuple[float, ...] = (0.0,) * 6

    def __post_init__(self) -> None:
        a, f = float(self.amplitude_n), float(self.frequency_hz)
        if not (math.isfinite(a) and a >= 0.0):
            raise InputError(f"disturbance.amplitude_n must be finite and >= 0 N, got {a}")
        if not (math.isfinite(f) and f >= 0.0):
            raise InputError(f"disturbance.frequency_hz must be finite and >= 0 Hz, got {f}")
        ph = tuple(float(v) for v in self.phases_rad)
        if len(ph) != 6 or not all(math.isfinite(v) for v in ph):
            raise InputError(f"disturbance.phases_rad must be six finite angles [rad], got {ph}")
        object.__setattr__(self, "amplitude_n", a)
        object.__setattr__(self, "frequency_hz", f)
        object.__setattr__(self, "phases_rad", ph)

    @property
    def active(self) -> bool:
        return self.amplitude_n > 0.0

    def forces(self, t: Array) -> Array:
        """Disturbance forces [N] at times ``t`` [s], shape ``t.shape + (6,)``."""
        tt = np.asarray(t, dtype=np.float64)[..., None]
        return self.amplitude_n * np.sin(2.0 * math.pi * self.frequency_hz * tt
                                         + np.asarray(self.phases_rad))


@dataclass(frozen=True, kw_only=True)
class LoopConfig:
    """Everything that defines one closed-loop experiment (frozen, picklable).

    Attributes
    ----------
    design: the platform (default :func:`stewart.paper_design`).
    controller: the controller's parameter object; its ``name`` names the
        controller (default the paper-faithful adaptive PID, docs/derivations_control.md).
    reference: where desired poses come from; ``None`` = the paper's eqs. 33–34
        ramped in from the design's home pose over ``ramp_time``
        (:func:`stewart.trajectory.paper_reference`).
    ramp_time: ramp of the default reference [s] > 0.
    plant: ``"mujoco"`` (independent multibody plant generated from the
        design), ``"model"`` (the analytic Newton–Euler model) or
        ``"external"`` (a third-party MJCF model run as it is,
        :class:`~stewart.plants.external.ExternalPlant`; ``plant_options``
        then holds ``model=`` an :class:`~stewart.plants.importer.ExternalModel`,
        and ``design`` is usually that model's measured design:
        :func:`stewart.experiments.external_config` builds both).
    plant_options: keyword arguments for the plant's constructor.
    plant_design: the plant's *true* design when it differs from the
        controller's (an uncertain plant: perturbed masses, friction, joint
        positions, force limit; :mod:`stewart.plants.uncertainty`); ``None``:
        the plant is built from ``design``.  The controller, the reference
        check and the kinematics always use ``design`` (the nominal one).
    duration: simulated time [s] > 0.
    rate_hz: control rate [Hz] > 0.
    substeps: plant steps per control tick (zero-order hold over all of them).
    seed: seed of the measurement noise.
    noise: measurement noise seen by the controller.
    disturbance: force disturbance at the plant input.
    latency_ticks: control latency [ticks] ≥ 0: the controller at tick k sees
        the measurement of tick ``k − latency_ticks`` (the reset measurement
        before that), i.e. sensing plus transport delay of the whole loop.
    log_every: keep every n-th tick in the result (1: all).
    """

    design: PlatformDesign = field(default_factory=paper_design)
    controller: ControllerParams = field(default_factory=PaperAdaptivePIDParams)
    reference: Reference | None = None
    ramp_time: float = 0.5
    plant: PlantKind = "mujoco"
    plant_options: Mapping[str, Any] = field(default_factory=dict)
    plant_design: PlatformDesign | None = None
    duration: float = 10.0
    rate_hz: float = 1000.0
    substeps: int = 1
    seed: int = 0
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    disturbance: Disturbance = field(default_factory=Disturbance)
    latency_ticks: int = 0
    log_every: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.design, PlatformDesign):
            raise InputError(f"design must be a PlatformDesign, got {type(self.design).__name__}")
        if self.plant_design is not None and not isinstance(self.plant_design, PlatformDesign):
            raise InputError("plant_design must be a PlatformDesign (or None: the plant is "
                             f"built from design), got {type(self.plant_design).__name__}")
        lat = self.latency_ticks
        if isinstance(lat, bool) or not isinstance(lat, int | np.integer) or lat < 0:
            raise InputError(f"latency_ticks must be an integer >= 0 [ticks], got {lat!r}")
        object.__setattr__(self, "latency_ticks", int(lat))
        if not isinstance(self.controller, ControllerParams):
            raise InputError("controller must be a controller parameter object "
                             "(e.g. stewart.control.PaperAdaptivePIDParams()), got "
                             f"{type(self.controller).__name__}")
        if self.plant not in PLANT_KINDS:
            raise InputError(f"plant must be 'mujoco', 'model' or 'external', got "
                             f"{self.plant!r}")
        if self.plant == "external":
            from .plants.importer import ExternalModel

            if not isinstance(dict(self.plant_options).get("model"), ExternalModel):
                raise InputError("the external plant needs plant_options={'model': "
                                 "ExternalModel(path=...)} (stewart.experiments."
                                 "external_config builds the whole configuration)")
        for name, unit in (("duration", "s"), ("rate_hz", "Hz"), ("ramp_time", "s")):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"{name} must be a positive finite number [{unit}], got {v}")
            object.__setattr__(self, name, v)
        for name in ("substeps", "log_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise InputError(f"{name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.ticks < 1:
            raise InputError(f"duration {self.duration} s at {self.rate_hz} Hz is less than "
                             "one control tick")
        object.__setattr__(self, "plant_options", dict(self.plant_options))

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate_hz

    @property
    def ticks(self) -> int:
        """Number of control ticks."""
        return int(round(self.duration * self.rate_hz))

    @property
    def true_plant_design(self) -> PlatformDesign:
        """The design the plant is built from (``plant_design`` or ``design``)."""
        return self.plant_design if self.plant_design is not None else self.design

    def resolved_reference(self) -> Reference:
        """The reference actually used (the default one built if ``reference`` is None)."""
        if self.reference is not None:
            return self.reference
        return paper_reference(self.design.home_pose, ramp_time=self.ramp_time)


# ------------------------------------------------------------------ protocols


#: A reference sampled tick by tick (the accelerometer stream, a test double):
#: the one reference protocol (:class:`stewart.trajectory.Reference`) called
#: with a scalar time.  It must be smooth (C¹) at the control rate: filter and
#: interpolate a slower stream first (docs/derivations_control.md).
LiveReference = Reference


class Supervisor(Protocol):
    """What :func:`run_closed_loop` calls on a safety supervisor (the whole
    wiring: the loop screens, guards and reports through these, docs/architecture.md).

    Per tick, in order: :meth:`screen_reference` (live sources: the desired
    pose before any kinematics), :meth:`filter_reference`, the controller only
    while :attr:`controller_active` (its errors go to :meth:`controller_failed`),
    :meth:`filter_forces`.  :meth:`estop` may be called from any thread.
    """

    @property
    def events(self) -> Sequence[Any]:
        """Events recorded so far (each with ``to_dict()``), copied into the result."""
        ...

    @property
    def state(self) -> str:
        """The state's name (``"RUNNING"``, ...), for observers."""
        ...

    @property
    def controller_active(self) -> bool:
        """True while the controller is in charge (RUNNING): otherwise the loop
        does not call it, so its state (adaptive gains) stays frozen."""
        ...

    def watch_controller(self, controller: Controller) -> None:
        """Watch this controller's gain bound (called before :meth:`start`)."""
        ...

    def screen_reference(self, t: Any, sample: ReferenceSample) -> ReferenceSample:
        """The desired poses before the loop computes leg kinematics from them:
        a trajectory (``t`` (N,)) with a non-finite value is refused (raise); a
        non-finite live sample (``t`` scalar) is replaced by the held pose."""
        ...

    def start(self, t0: float, measurement: Measurement,
              reference_batch: ReferenceSample) -> None:
        """Check the whole precomputed trajectory (arrays (N, 6), one row per
        tick) before motion; raise to refuse.  With a live reference it gets
        the single sample at ``t0`` (arrays (6,))."""
        ...

    def filter_reference(self, t: float, measurement: Measurement,
                         reference: LegReference) -> LegReference:
        """The reference actually to track this tick (HOLD/clamp happen here)."""
        ...

    def controller_failed(self, t: float, exc: BaseException) -> None:
        """The controller raised: the supervisor takes over (FAULT)."""
        ...

    def filter_forces(self, t: float, measurement: Measurement, forces: Array,
                      controller_state: dict[str, Array]) -> Array:
        """The forces actually to send [N], (6,)."""
        ...

    def record_exception(self, t: float, exc: BaseException) -> None:
        """An exception ended the run (a plant divergence): record it."""
        ...

    def estop(self, message: str = ...) -> None:
        """Stop now (from any thread)."""
        ...


@dataclass(frozen=True, slots=True)
class TickSnapshot:
    """What observers see after each tick (an immutable record; SI units).

    Its arrays belong to this tick (the loop never writes them again): read
    them, copy what you keep, never modify them.

    t_s: tick time [s]; pose, pose_desired: [m, rad] (6,); leg_lengths,
    leg_lengths_desired: [m] (6,); forces_commanded, forces_applied: [N] (6,);
    gains: the controller's gains (6, k) or None; state: the supervisor's
    state name (``"UNSUPERVISED"`` without one).
    """

    t_s: float
    pose: Array
    pose_desired: Array
    leg_lengths: Array
    leg_lengths_desired: Array
    forces_commanded: Array
    forces_applied: Array
    gains: Array | None
    state: str

    @classmethod
    def of(cls, t_s: float, pose: Array, pose_desired: Array, leg_lengths: Array,
           leg_lengths_desired: Array, forces_commanded: Array, forces_applied: Array,
           gains: Array | None, state: str) -> TickSnapshot:
        """The same object as ``TickSnapshot(t_s=..., ...)`` (the loop makes
        one per tick: :func:`stewart._types.new_slotted`)."""
        return new_slotted(cls, _SNAPSHOT_SETTERS, t_s, pose, pose_desired, leg_lengths,
                           leg_lengths_desired, forces_commanded, forces_applied, gains, state)


_SNAPSHOT_SETTERS = slot_setters(TickSnapshot)


class Observer(Protocol):
    """A per-tick observer (the status line, the web view, test probes).

    ``on_tick`` is called on the control thread after the plant step, with
    the tick's :class:`TickSnapshot`; it must return within
    :data:`OBSERVER_BUDGET_S` (copy and hand off; never block).  One that
    raises is logged and detached, and the loop goes on.
    """

    def on_tick(self, snapshot: TickSnapshot) -> None: ...


#: What an observer may take per tick [s] (over-budget calls are counted in
#: the result's metadata, ``observers``).
OBSERVER_BUDGET_S = 20e-6


# ------------------------------------------------------------------ result


def _settling_time(time: Array, bad: Array) -> float | None:
    """First time after which ``bad`` is False for good (None if the last sample is bad)."""
    if bad.size == 0:
        return None
    if bad[-1]:
        return None
    idx = np.flatnonzero(bad)
    if idx.size == 0:
        return float(time[0])
    return float(time[idx[-1] + 1])


@dataclass(frozen=True, kw_only=True, eq=False)
class SimulationResult:
    """The logged closed-loop run (SI units; every array has ``len(time)`` rows).

    Attributes
    ----------
    time: tick times [s], (n,).
    pose, pose_desired: platform pose and reference [m, rad], (n, 6).
    twist, twist_desired: base-frame twists [m/s, rad/s], (n, 6).
    leg_lengths, leg_lengths_desired: [m], (n, 6).
    leg_rates, leg_rates_desired: [m/s], (n, 6).
    leg_errors: ``leg_lengths − leg_lengths_desired`` [m], (n, 6).
    forces_commanded: forces sent to the plant at each tick, before the
        plant's saturation [N], (n, 6).
    forces_applied: forces the plant applied during the tick (after
        saturation, including any disturbance) [N], (n, 6).
    controller_state: each key of ``Controller.state()`` flattened, (n, size).
    controller_state_labels: column labels (with units) per key.
    events: supervisor events (``event.to_dict()``).
    metadata: configuration and run facts (plant, controller, limits, ...).
    diverged_reason: why the run ended early (plant divergence, non-finite
        command), or None.
    wall_time_s: wall-clock duration of the loop [s].
    """

    time: Array
    pose: Array
    pose_desired: Array
    twist: Array
    twist_desired: Array
    leg_lengths: Array
    leg_lengths_desired: Array
    leg_rates: Array
    leg_rates_desired: Array
    leg_errors: Array
    forces_commanded: Array
    forces_applied: Array
    controller_state: dict[str, Array]
    controller_state_labels: dict[str, list[str]]
    events: list[dict[str, Any]]
    metadata: dict[str, Any]
    diverged_reason: str | None
    wall_time_s: float

    @property
    def gains(self) -> Array | None:
        """The controller's gains history (n, ...) if it has any, else None."""
        return self.controller_state.get("gains")

    def _diverged_reasons(self, saturated_fraction: float) -> list[str]:
        reasons: list[str] = []
        if self.diverged_reason:
            reasons.append(self.diverged_reason)
        arrays = (self.pose, self.leg_lengths, self.leg_rates, self.forces_applied,
                  self.forces_commanded, *self.controller_state.values())
        if not all(bool(np.all(np.isfinite(a))) for a in arrays):
            reasons.append("non-finite state in the log")
        bound = float(self.metadata.get("gain_bound", math.inf))
        gains = self.gains
        if gains is not None and gains.size and math.isfinite(bound):
            peak = float(np.nanmax(np.abs(gains)))
            if peak > bound:
                reasons.append(f"gain magnitude {peak:.4g} exceeds the bound {bound:.4g}")
        if saturated_fraction > SATURATION_LIMIT_FRACTION:
            reasons.append(f"saturated on {100 * saturated_fraction:.2f} % of ticks "
                           f"(> {100 * SATURATION_LIMIT_FRACTION:g} %)")
        return reasons

    def summary(self) -> dict[str, Any]:
        """The run's figures (SI; the keys of summary.json, issue 4).

        * ``leg_rms_error_m``: RMS over ticks and legs of ``l − l_d``; also over
          ``t < 2 s`` and over the last 5 s of the run;
        * ``pose_rms_position_error_m``: RMS of ``‖p − p_d‖``;
          ``pose_rms_orientation_error_rad``: RMS geodesic angle of ``R_dᵀ R``;
        * ``peak_leg_force_n``: max |applied force|;
        * ``saturated_fraction``: ticks with any applied force at the limit;
        * ``tracking_settling_time_s``: time after which every |leg error|
          stays ≤ 2 mm (None if never);
        * ``parameter_settling_time_s``: time after which every gain stays
          within 5 % (of its largest magnitude) of its final value (None if
          the controller does not adapt);
        * ``diverged``: plant divergence, non-finite state, a gain beyond the
          controller's ``gain_bound`` or ``saturated_fraction`` > 1 %.
        """
        from .rotations import geodesic_angle, matrix_from_euler

        md = self.metadata
        t = self.time
        n = t.size
        dt_log = float(md.get("dt_s", 0.0)) * int(md.get("log_every", 1))
        t_end = float(t[-1] + dt_log) if n else 0.0
        e = self.leg_errors

        def rms(x: Array) -> float | None:
            return float(np.sqrt(np.mean(np.square(x)))) if x.size else None

        first = t < 2.0
        last = t >= t_end - 5.0
        pos_err = np.linalg.norm(self.pose[:, :3] - self.pose_desired[:, :3], axis=1)
        ang_err = geodesic_angle(matrix_from_euler(self.pose_desired[:, 3:]),
                                 matrix_from_euler(self.pose[:, 3:])) if n else np.zeros(0)
        limit = float(md.get("force_limit_n", math.inf))
        applied = np.abs(self.forces_applied)
        saturated = np.any(applied >= limit * (1.0 - 1e-9), axis=1) if n else np.zeros(0, bool)
        sat_frac = float(np.mean(saturated)) if n else 0.0
        tracking = _settling_time(t, np.any(np.abs(e) > TRACKING_TOLERANCE_M, axis=1)) \
            if n else None
        param_settle, gain_info = self._gain_summary()
        reasons = self._diverged_reasons(sat_frac)
        out: dict[str, Any] = {
            "plant": md.get("plant"),
            "controller": md.get("controller"),
            "duration_s": float(md.get("duration_s", t_end)),
            "simulated_s": t_end,
            "rate_hz": float(md.get("rate_hz", 0.0)),
            "leg_rms_error_m": rms(e),
            "leg_rms_error_first_2s_m": rms(e[first]),
            "leg_rms_error_last_5s_m": rms(e[last]),
            "leg_max_abs_error_m": float(np.max(np.abs(e))) if n else None,
            "pose_rms_position_error_m": rms(pos_err),
            "pose_rms_orientation_error_rad": rms(ang_err),
            "peak_leg_force_n": float(np.max(applied)) if n else None,
            "saturated_fraction": sat_frac,
            "tracking_settling_time_s": tracking,
            "parameter_settling_time_s": param_settle,
            "diverged": bool(reasons),
            "diverged_reasons": reasons,
            "wall_time_s": float(self.wall_time_s),
            "realtime_factor": (t_end / self.wall_time_s) if self.wall_time_s > 0 else None,
        }
        out.update(gain_info)
        return out

    def _gain_summary(self) -> tuple[float | None, dict[str, Any]]:
        """(parameter settling time [s] or None, the gain figures of the summary)."""
        gains = self.gains
        t = self.time
        if not (self.metadata.get("adaptive", False) and gains is not None and t.size):
            return None, {}
        final = gains[-1]
        tol = PARAMETER_TOLERANCE * np.max(np.abs(gains), axis=0)
        param_settle = _settling_time(t, np.any(np.abs(gains - final) > tol, axis=1))
        with np.errstate(over="ignore"):
            norms = np.linalg.norm(gains, axis=1)
        if not np.all(np.isfinite(norms)) and np.all(np.isfinite(gains)):
            # gains beyond ≈ 1e154 overflow the sum of squares: scale each row first
            scale = np.max(np.abs(gains), axis=1)
            scale[scale == 0.0] = 1.0
            norms = scale * np.linalg.norm(gains / scale[:, None], axis=1)
        info: dict[str, Any] = {"gain_norm_initial": float(norms[0]),
                                "gain_norm_final": float(norms[-1]),
                                "gain_norm_max": float(np.max(norms)),
                                "gain_abs_max": float(np.max(np.abs(gains)))}
        # The D gains matter on their own: the sampled loop's stability limit
        # is on kD (docs/derivations_control.md §6).
        labels = self.controller_state_labels.get("gains", [])
        kd = [j for j, name in enumerate(labels) if "_kD_" in name]
        if kd:
            info["kd_abs_max"] = float(np.max(np.abs(gains[:, kd])))
        return param_settle, info

    def columns(self) -> tuple[list[str], Array]:
        """The time series as (column names with units, (n, c) array)."""
        names: list[str] = ["t_s"]
        blocks: list[Array] = [self.time[:, None]]

        def pose_names(suffix: str) -> list[str]:
            return [f"{c.rsplit('_', 1)[0]}{suffix}_{c.rsplit('_', 1)[1]}" for c in POSE_COLUMNS]

        names += pose_names("_desired") + pose_names("")
        blocks += [self.pose_desired, self.pose]
        for label, arr, unit in (("length_desired", self.leg_lengths_desired, "m"),
                                 ("length", self.leg_lengths, "m"),
                                 ("error", self.leg_errors, "m"),
                                 ("rate_desired", self.leg_rates_desired, "m_s"),
                                 ("rate", self.leg_rates, "m_s"),
                                 ("force_commanded", self.forces_commanded, "N"),
                                 ("force_applied", self.forces_applied, "N")):
            names += [f"leg{i}_{label}_{unit}" for i in range(6)]
            blocks.append(arr)
        for key, arr in self.controller_state.items():
            labels = self.controller_state_labels.get(key) or [f"{key}_{j}"
                                                                for j in range(arr.shape[1])]
            names += list(labels)
            blocks.append(arr)
        return names, np.hstack(blocks) if blocks else np.zeros((0, 0))

    def save(self, out_dir: str | Path, *,
             extra: Mapping[str, Any] | None = None) -> dict[str, Path]:
        """Write ``timeseries.csv`` (units in the column names) and ``summary.json``
        (the summary, the configuration metadata, the events and the ``extra``
        top-level entries, e.g. ``{"supervisor": sup.summary()}``) into ``out_dir``."""
        doc = dict(self.summary())
        clash = sorted(set(extra or {}) & (set(doc) | {"metadata", "events"}))
        if clash:
            raise InputError(f"extra summary keys {clash} would overwrite the run's own")
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        names, data = self.columns()
        csv_path = out / "timeseries.csv"
        _write_csv(csv_path, names, data)
        summary_path = out / "summary.json"
        doc["metadata"] = self.metadata
        doc["events"] = self.events
        doc.update(extra or {})
        summary_path.write_text(json.dumps(doc, indent=2, default=_json_default) + "\n",
                                encoding="utf-8")
        return {"timeseries": csv_path, "summary": summary_path}


#: Rows formatted per ``%`` in :func:`_write_csv`: large enough that the one
#: format call per block costs little per row, small enough that the block's
#: Python floats stay a few MB whatever the run's length.
_CSV_BLOCK_ROWS = 500


def _write_csv(path: str | Path, names: Sequence[str], data: Array) -> None:
    """Write ``data`` (rows × ``len(names)``) to ``path`` as CSV: a header of
    ``names``, then every value as ``%.10g`` — the bytes ``np.savetxt(path,
    data, delimiter=",", header=",".join(names), comments="", fmt="%.10g")``
    writes, ≈ 25 % faster (one ``%`` per block of ``_CSV_BLOCK_ROWS`` rows
    instead of one per row; docs/performance.md, "End of round 5, quiet")."""
    data = np.asarray(data, dtype=np.float64)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] == 0:
            return
        row = ",".join(["%.10g"] * data.shape[1]) + "\n"
        block = row * _CSV_BLOCK_ROWS
        for start in range(0, data.shape[0], _CSV_BLOCK_ROWS):
            part = data[start:start + _CSV_BLOCK_ROWS]
            fmt = block if part.shape[0] == _CSV_BLOCK_ROWS else row * part.shape[0]
            fh.write(fmt % tuple(part.ravel().tolist()))


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


# ------------------------------------------------------------------ plant factory


def make_plant(config: LoopConfig) -> Plant:
    """Build the plant named by ``config.plant`` for its true design
    (``config.plant_design`` if set, else ``config.design``)."""
    options = dict(config.plant_options)
    design = config.true_plant_design
    if config.plant == "mujoco":
        from .plants.mujoco import MujocoPlant
        return MujocoPlant(design, **options)
    if config.plant == "external":
        from .plants.external import ExternalPlant
        return ExternalPlant(options.pop("model"), **options)
    from .plants.model import ModelPlant
    return ModelPlant(design, **options)


# ------------------------------------------------------------------ the loop


@dataclass
class _ReferenceBatch:
    """The precomputed trajectory (read-only arrays, one row per tick)."""

    sample: ReferenceSample
    lengths: Array
    rates: Array
    accelerations: Array


def _precompute_reference(config: LoopConfig, times: Array,
                          supervisor: Supervisor | None) -> _ReferenceBatch:
    ref = config.resolved_reference()
    sample = ref.sample(times)
    if supervisor is not None:
        # the desired poses meet the supervisor before any kinematics
        sample = supervisor.screen_reference(times, sample)
    pose = np.ascontiguousarray(sample.pose, dtype=np.float64)
    twist = np.ascontiguousarray(sample.twist, dtype=np.float64)
    twist_dot = np.ascontiguousarray(sample.twist_dot, dtype=np.float64)
    if pose.shape != times.shape + (6,):
        raise InputError(f"the reference returned poses of shape {pose.shape} for "
                         f"{times.size} times; expected {times.shape + (6,)}")
    lengths = inverse_kinematics(config.design, pose)
    rates = leg_rates(config.design, pose, twist)
    accs = leg_accelerations(config.design, pose, twist, twist_dot)
    arrays = [pose, twist, twist_dot, lengths, rates, accs]
    for a in arrays:
        a.setflags(write=False)
    return _ReferenceBatch(ReferenceSample(pose=pose, twist=twist, twist_dot=twist_dot),
                           lengths, rates, accs)


def _validate_before_move(design: PlatformDesign, times: Array, batch: _ReferenceBatch) -> None:
    """The bare run's validate-before-move: every pose of the precomputed
    trajectory passes the full pose-validity check (stroke, joint cones, leg
    clearance, singularity; docs/workspace.md), or the run is refused with the
    first violation and its time — as the supervisor's ``start`` does."""
    lengths = batch.lengths
    lo, hi = design.stroke
    bad = (lengths < lo) | (lengths > hi)
    if np.any(bad):
        k, i = (int(v) for v in np.argwhere(bad)[0])
        value = lengths[k, i]
        limit, word = (hi, "maximum") if value > hi else (lo, "minimum")
        raise UnreachablePoseError(
            f"leg {i} desired length {value:.4f} m at t = {times[k]:.3f} s is beyond the "
            f"stroke {word} {limit:.4f} m; the trajectory is refused before motion "
            "(scale the reference down or change the design's stroke)")
    from .workspace import check_pose

    chk = check_pose(design, batch.sample.pose)
    if not chk.all_valid:
        k = int(np.flatnonzero(~chk.valid)[0])
        raise UnreachablePoseError(
            f"the trajectory is refused before motion: at t = {times[k]:.3f} s "
            f"{chk.reason(k)}")


def _leg_reference_from_sample(design: PlatformDesign, s: ReferenceSample) -> LegReference:
    pose = np.ascontiguousarray(s.pose, dtype=np.float64).reshape(6)
    twist = np.ascontiguousarray(s.twist, dtype=np.float64).reshape(6)
    twist_dot = np.ascontiguousarray(s.twist_dot, dtype=np.float64).reshape(6)
    # one compiled call per tick (the live loop's budget, docs/performance.md)
    lengths, rates, accelerations = leg_reference(design, pose, twist, twist_dot)
    return LegReference(lengths=lengths, rates=rates, accelerations=accelerations,
                        pose=pose, twist=twist, twist_dot=twist_dot)


def _live_leg_reference(design: PlatformDesign, s: ReferenceSample) -> LegReference | None:
    """The live tick's common case: a finite sample of (6,) float64 rows, which
    screening passes as it is (``Supervisor.screen_reference``), to its leg
    reference in one compiled call — the same arrays and values as
    :func:`_leg_reference_from_sample` after the screen.  None for anything
    else (a non-finite or malformed sample): the general path screens it and
    names what is wrong (docs/architecture.md, "The live tick")."""
    pose, twist, twist_dot = s.pose, s.twist, s.twist_dot
    if not (is_f64_array(pose, (6,)) and is_f64_array(twist, (6,))
            and is_f64_array(twist_dot, (6,))):
        return None
    try:
        lengths, rates, accelerations = leg_reference(design, pose, twist, twist_dot)
    except InputError:  # not finite: the screen's (FAULT and the held pose) or the error
        return None
    return LegReference.of(lengths, rates, accelerations, pose, twist, twist_dot)


def _start_on_batch(supervisor: Supervisor, t0: float, meas: Measurement,
                    batch: _ReferenceBatch) -> None:
    """``supervisor.start`` on the precomputed trajectory; the stock supervisor
    also gets the leg lengths, rates and accelerations computed for the
    controller, which it screens instead of computing them again
    (``Supervisor.start(legs=...)``, docs/performance.md, "Supervisor start(),
    round 5").  Any other supervisor gets the hook protocol's three arguments."""
    if _stock(supervisor, "start"):
        supervisor.start(t0, meas, batch.sample,  # type: ignore[call-arg]
                         legs=(batch.lengths, batch.rates, batch.accelerations))
    else:
        supervisor.start(t0, meas, batch.sample)


def _stock(supervisor: Supervisor, method: str) -> bool:
    """True if ``supervisor``'s ``method`` is :class:`stewart.safety.Supervisor`'s
    own (not overridden): the loop may then rely on what that one does beyond
    the protocol — ``start``'s ``legs``, and ``screen_reference`` passing a
    finite sample as the same object with nothing recorded (``_Run``)."""
    from .safety import Supervisor as StockSupervisor

    return getattr(type(supervisor), method, None) is getattr(StockSupervisor, method)


_DIVERGENCE_ERRORS = (PlantDivergenceError, InputError, SingularityError, ConvergenceError)


class _Logs:
    """Preallocated per-tick logs (every ``log_every``-th tick) of one run."""

    def __init__(self, n_ticks: int, log_every: int, ctrl: Controller,
                 per_tick_reference: bool) -> None:
        n_rows = (n_ticks + log_every - 1) // log_every
        self.every = log_every
        self.t = np.empty(n_rows)
        self.pose = np.empty((n_rows, 6))
        self.twist = np.empty((n_rows, 6))
        self.lengths = np.empty((n_rows, 6))
        self.rates = np.empty((n_rows, 6))
        self.commanded = np.empty((n_rows, 6))
        self.applied = np.empty((n_rows, 6))
        self.reference = {name: np.empty((n_rows, 6)) for name in
                          ("pose", "twist", "lengths", "rates")} if per_tick_reference else None
        # rows whose reference is logged (the others are the precomputed row)
        self.own_reference = np.zeros(n_rows, dtype=bool) if per_tick_reference else None
        state0 = ctrl.state()
        self.state_keys = list(state0)
        self.state = {k: np.empty((n_rows, int(np.asarray(state0[k]).size)))
                      for k in self.state_keys}
        self.labels = ctrl.state_labels()
        self.rows = 0

    def record(self, t: float, meas: Measurement, forces: Array, st: dict[str, Array],
               ref: LegReference, own: bool) -> None:
        """The tick's state before the plant step (row ``rows``, not yet complete);
        ``own``: ``ref`` is not the precomputed row (a live sample, or what the
        supervisor put in its place), so it is logged."""
        row = self.rows
        self.t[row] = t
        self.pose[row] = meas.pose
        self.twist[row] = meas.twist
        self.lengths[row] = meas.leg_lengths
        self.rates[row] = meas.leg_rates
        self.commanded[row] = forces
        for key in self.state_keys:
            self.state[key][row] = st[key].ravel()
        logged_ref = self.reference
        if own and logged_ref is not None:
            self.own_reference[row] = True  # type: ignore[index]
            logged_ref["pose"][row] = ref.pose
            logged_ref["twist"][row] = ref.twist
            logged_ref["lengths"][row] = ref.lengths
            logged_ref["rates"][row] = ref.rates

    def references(self, batch: _ReferenceBatch | None) -> tuple[Array, Array, Array, Array]:
        """The reference of each complete row: pose, twist, lengths, rates, (rows, 6)
        each — the precomputed rows, with the logged ones in their place."""
        rows, lr, own = self.rows, self.reference, self.own_reference
        if batch is None:
            assert lr is not None
            return lr["pose"][:rows], lr["twist"][:rows], lr["lengths"][:rows], \
                lr["rates"][:rows]
        sl = slice(0, rows * self.every, self.every)
        out = (batch.sample.pose[sl].copy(), batch.sample.twist[sl].copy(),
               batch.lengths[sl].copy(), batch.rates[sl].copy())
        if lr is not None and own is not None and own[:rows].any():
            mask = own[:rows]
            for arr, key in zip(out, ("pose", "twist", "lengths", "rates"), strict=True):
                arr[mask] = lr[key][:rows][mask]
        return out

    def complete(self, applied: Array) -> None:
        """The plant stepped: the row is complete."""
        self.applied[self.rows] = applied
        self.rows += 1


@dataclass
class _ObserverStats:
    """One observer's record in the result's metadata."""

    observer: str
    calls: int = 0
    over_budget: int = 0
    max_s: float = 0.0
    detached: str | None = None


class _Observers:
    """The loop's observers: snapshots, the budget, detach on error."""

    def __init__(self, observers: Sequence[Observer]) -> None:
        self.active = list(observers)
        self.stats = [_ObserverStats(type(o).__name__) for o in self.active]
        self._index = {id(o): k for k, o in enumerate(self.active)}
        self._state: object = None  # the supervisor's last state, and its name
        self._name = "UNSUPERVISED"

    def _state_name(self, supervisor: Supervisor | None) -> str:
        """The snapshot's state name (the string made again only when the state changes)."""
        if supervisor is None:
            return "UNSUPERVISED"
        state = supervisor.state
        if state is not self._state:
            self._state, self._name = state, str(state)
        return self._name

    def publish(self, t: float, meas: Measurement, ref: LegReference, forces: Array,
                st: dict[str, Array], supervisor: Supervisor | None) -> None:
        snap = TickSnapshot.of(t, meas.pose, ref.pose, meas.leg_lengths, ref.lengths,
                               np.array(forces, dtype=np.float64), meas.actuator_forces,
                               st.get("gains"), self._state_name(supervisor))
        clock = _time.perf_counter
        for obs in list(self.active):
            stat = self.stats[self._index[id(obs)]]
            t0 = clock()
            try:
                obs.on_tick(snap)
            except Exception as exc:  # noqa: BLE001 - an observer never stops the loop
                _log.exception("observer %s raised at t = %.4f s; detached",
                               type(obs).__name__, t)
                stat.detached = f"{type(exc).__name__} at t = {t:.4f} s: {exc}"
                self.active.remove(obs)
                continue
            took = clock() - t0
            stat.calls += 1
            if took > OBSERVER_BUDGET_S:
                stat.over_budget += 1
            stat.max_s = max(stat.max_s, took)


def _controller_forces(ctrl: Controller, supervisor: Supervisor | None, t: float,
                       meas: Measurement, ref: LegReference, idle: Array) -> Array:
    """The controller's forces; with a supervisor only while it is in charge, and
    a controller error becomes the supervisor's (FAULT), not the run's end."""
    if supervisor is None:
        return ctrl.update(t, meas, ref)
    if not supervisor.controller_active:
        return idle
    try:
        return ctrl.update(t, meas, ref)
    except StewartError as exc:
        supervisor.controller_failed(t, exc)
        return idle


def run_closed_loop(config: LoopConfig, *, progress: bool = True,
                    supervisor: Supervisor | None = None,
                    live_reference: LiveReference | None = None,
                    realtime: bool = False, plant: Plant | None = None,
                    controller: Controller | None = None,
                    observers: Sequence[Observer] = (),
                    rt_priority: int | None = DEFAULT_RT_PRIORITY) -> SimulationResult:
    """Run one closed-loop experiment.

    Parameters
    ----------
    config: the experiment (see :class:`LoopConfig`).
    progress: show a tqdm bar on stderr for runs longer than 2 s simulated.
    supervisor: optional safety supervisor (:class:`Supervisor`): the loop
        screens the reference, guards the controller and reports through it.
    live_reference: sampled every tick instead of the precomputed reference
        (teleoperation); ``config.reference`` is then ignored.
    realtime: sleep so that simulated time follows the wall clock.
    rt_priority: with ``realtime``, run the loop's thread at this SCHED_FIFO
        priority (1–49; by default 10 where the system allows it, else the
        normal scheduler and a warning; :mod:`stewart.rt_priority`); None: the
        normal scheduler.
    plant: use this plant instead of building ``config.plant`` (e.g. a test
        double or a remote plant); it is reset to the design's home pose.
    controller: use this controller instead of building ``config.controller``.
    observers: called after each tick with a :class:`TickSnapshot`.

    Returns
    -------
    SimulationResult; ``result.summary()["diverged"]`` tells whether the run failed.
    A plant divergence ends the run early (the result holds the ticks before it).

    Raises
    ------
    UnreachablePoseError: without a supervisor, if any pose of the precomputed
        trajectory fails the full pose-validity check (stroke, joint cones, leg
        clearance, singularity), checked before motion; with a supervisor, its
        ``start`` decides.
    Whatever ``supervisor.screen_reference`` or ``supervisor.start`` raises to
    refuse the run.
    """
    dt = config.dt
    n_ticks = config.ticks
    _check_memory(config, live_reference is None)
    times = np.arange(n_ticks, dtype=np.float64) * dt
    design = config.design
    batch: _ReferenceBatch | None = None
    if live_reference is None:
        batch = _precompute_reference(config, times, supervisor)
        if supervisor is None:
            _validate_before_move(design, times, batch)

    the_plant = plant if plant is not None else make_plant(config)
    # the plant must accept the tick's step before anything moves
    the_plant.check_step(dt / config.substeps)
    ctrl = controller if controller is not None else config.controller.build(design, dt=dt)
    ctrl.reset()
    meas = the_plant.reset()
    t0 = float(meas.time)
    if supervisor is not None:
        supervisor.watch_controller(ctrl)
        if batch is not None:
            _start_on_batch(supervisor, t0, meas, batch)
        else:
            assert live_reference is not None
            supervisor.start(t0, meas, supervisor.screen_reference(t0, live_reference.sample(t0)))

    logs = _Logs(n_ticks, config.log_every, ctrl, supervisor is not None or batch is None)
    run = _Run(config, the_plant, ctrl, supervisor, live_reference, batch, logs,
               _Observers(observers), realtime, t0, times)
    from .rt_priority import real_time_priority

    with real_time_priority(rt_priority if realtime else None) as sched:
        wall = run.go(meas, progress)
    result = run.result(wall)
    if realtime:
        result.metadata["scheduling"] = sched
    return result


#: Bytes per tick of the precomputed reference (time, pose, twist, twist_dot,
#: lengths, rates, accelerations, and the noise and disturbance draws) and per
#: logged row (the logs, the result's copies and the CSV's table), upper bounds.
_BYTES_PER_TICK = 8 * (1 + 6 * 6 + 3 * 6)
_BYTES_PER_ROW = 8 * (1 + 11 * 6 + 3 * 24) * 2 + 8 * 80


def _check_memory(config: LoopConfig, batch: bool) -> None:
    """Refuse a run whose arrays would exceed the memory budget (stewart.memory)."""
    from .memory import check_budget

    rows = (config.ticks + config.log_every - 1) // config.log_every
    estimate = rows * _BYTES_PER_ROW + (config.ticks * _BYTES_PER_TICK if batch else 0)
    check_budget(estimate, f"a {config.duration:g} s run at {config.rate_hz:g} Hz "
                 f"({config.ticks:.3g} ticks, {rows:.3g} logged)",
                 "choose a shorter --duration (or log every n-th tick: LoopConfig.log_every)")


class _Run:
    """One run's tick loop (the state :func:`run_closed_loop` sets up)."""

    def __init__(self, config: LoopConfig, plant: Plant, ctrl: Controller,
                 supervisor: Supervisor | None, live: LiveReference | None,
                 batch: _ReferenceBatch | None, logs: _Logs, observers: _Observers,
                 realtime: bool, t0: float, times: Array) -> None:
        self.config, self.plant, self.ctrl = config, plant, ctrl
        self.supervisor, self.live, self.batch = supervisor, live, batch
        self.logs, self.observers, self.realtime, self.t0 = logs, observers, realtime, t0
        n_ticks = config.ticks
        # Noise and disturbance drawn in one batch (deterministic for a seed).
        rng = np.random.default_rng(config.seed)
        self.noise_len = self.noise_rate = None
        if config.noise.active:
            self.noise_len = rng.normal(0.0, config.noise.length_std_m, (n_ticks, 6))
            self.noise_rate = rng.normal(0.0, config.noise.rate_std_m_s, (n_ticks, 6))
        self.dist = config.disturbance.forces(t0 + times) if config.disturbance.active \
            else None
        # The measurements the controller has not seen yet (latency_ticks of them).
        self.delayed: deque[Measurement] | None = \
            deque(maxlen=config.latency_ticks + 1) if config.latency_ticks else None
        self.k = 0
        self.busy = 0.0  # [s] of work between the real-time pacing's sleeps
        self.diverged_reason: str | None = None
        self.interrupted = False
        self.idle = np.zeros(6)
        # the live sample's screen is a no-op for a finite sample with the stock
        # supervisor (or none): the live tick then skips it (_live_leg_reference)
        self.plain_screen = live is not None and (
            supervisor is None or _stock(supervisor, "screen_reference"))
        # a live tick's log row and plant step in one compiled call, where the
        # plant and the controller allow it (stewart.loop_ticks.LiveTail)
        self.tail: Any = None
        if live is not None:
            from .loop_ticks import LiveTail

            self.tail = LiveTail.for_run(config, plant, logs)

    def _reference(self, t: float) -> LegReference:
        batch, k = self.batch, self.k
        if batch is not None:
            s = batch.sample
            return LegReference.of(batch.lengths[k], batch.rates[k], batch.accelerations[k],
                                   s.pose[k], s.twist[k], s.twist_dot[k])
        assert self.live is not None
        sample = self.live.sample(t)
        if self.plain_screen:
            ref = _live_leg_reference(self.config.design, sample)
            if ref is not None:
                return ref
        if self.supervisor is not None:
            sample = self.supervisor.screen_reference(t, sample)
        return _leg_reference_from_sample(self.config.design, sample)

    def _tick(self, meas: Measurement, h: float) -> Measurement:
        """One control tick from ``meas``; returns the plant's next measurement."""
        k, sup, logs = self.k, self.supervisor, self.logs
        t = self.t0 + k * self.config.dt
        m_ctrl = meas
        if self.delayed is not None:
            # the reset measurement fills the pipe: the loop starts at rest
            if not self.delayed:
                self.delayed.extend([meas] * self.delayed.maxlen)  # type: ignore[operator]
            else:
                self.delayed.append(meas)
            m_ctrl = self.delayed[0]
        if self.noise_len is not None:
            m_ctrl = Measurement(time=m_ctrl.time,
                                 leg_lengths=m_ctrl.leg_lengths + self.noise_len[k],
                                 leg_rates=m_ctrl.leg_rates + self.noise_rate[k],  # type: ignore[index]
                                 actuator_forces=m_ctrl.actuator_forces, pose=m_ctrl.pose,
                                 twist=m_ctrl.twist)
        ref = given = self._reference(t)
        if sup is not None:
            ref = sup.filter_reference(t, m_ctrl, ref)
        forces = _controller_forces(self.ctrl, sup, t, m_ctrl, ref, self.idle)
        logged = k % logs.every == 0
        st: dict[str, Array] = {}
        if sup is not None:
            st = self.ctrl.state()
            forces = sup.filter_forces(t, m_ctrl, forces, st)
        elif logged or self.observers.active:
            st = self.ctrl.state()
        u = forces if self.dist is None else forces + self.dist[k]
        tail = self.tail
        stepped = None if tail is None else tail.step(t, meas, forces, u, st, ref, logged)
        if stepped is not None:  # the same row and step in one compiled call
            meas = stepped
        else:
            if logged:
                # the precomputed row itself need not be logged (result() has it)
                logs.record(t, meas, forces, st, ref, ref is not given or self.batch is None)
            for _ in range(self.config.substeps):
                meas = self.plant.step(u, h)
            if logged:
                logs.complete(meas.actuator_forces)
        if self.observers.active:
            self.observers.publish(t, meas, ref, forces, st, sup)
        return meas

    def _compiled_ticks(self, meas: Measurement) -> Any:
        """The run's ticks in compiled chunks when nothing in them needs Python
        (stewart.loop_ticks: a precomputed reference, no observers, no pacing,
        and a plant, a controller and a supervisor that allow it)."""
        if self.batch is None or self.realtime or self.observers.active:
            return None
        from .loop_ticks import CompiledTicks

        return CompiledTicks.for_run(self.config, self.plant, self.ctrl, self.logs, self.batch,
                                     self.noise_len, self.noise_rate, self.dist, self.t0, meas,
                                     self.supervisor)

    def go(self, meas: Measurement, progress: bool) -> float:
        """Run every tick (or until a divergence / Ctrl-C); returns the wall time [s]."""
        config = self.config
        n_ticks = config.ticks
        dt = config.dt
        h = dt / config.substeps
        bar = None
        if progress and config.duration > 2.0:
            from tqdm import tqdm
            bar = tqdm(total=n_ticks, unit="tick", file=sys.stderr, leave=False,
                       desc=f"{self.ctrl.name} on {getattr(self.plant, 'name', config.plant)}",
                       disable=None, mininterval=0.5)
        chunk = max(1000, n_ticks // 200)
        fast = self._compiled_ticks(meas)
        wall0 = mark = _time.perf_counter()
        try:
            while self.k < n_ticks:
                stop = min(n_ticks, self.k + chunk)
                while self.k < stop:
                    if fast is not None:  # the same ticks, compiled (stewart.loop_ticks)
                        k0 = self.k
                        self.k, failure = fast.advance(k0, stop)
                        if self.k != k0:
                            meas = fast.measurement()
                        if failure is not None:
                            raise failure
                        if self.k >= stop:
                            break
                    meas = self._tick(meas, h)
                    self.k += 1
                    if fast is not None:  # the supervisor's hooks took that tick
                        fast.resume(meas)
                    if self.realtime:
                        now = _time.perf_counter()
                        self.busy += now - mark
                        ahead = (self.k * dt) - (now - wall0)
                        if ahead > 5e-4:
                            _time.sleep(ahead)
                        mark = _time.perf_counter()
                if bar is not None:
                    bar.update(stop - bar.n)
        except _DIVERGENCE_ERRORS as exc:
            # A tick that failed half-way was never counted (the row completes
            # after the plant step), so the log holds only complete ticks.
            t_fail = self.t0 + self.k * dt
            self.diverged_reason = f"{type(exc).__name__} at t = {t_fail:.4f} s: {exc}"
            # The supervisor's event log must record what ended the run, too.
            if self.supervisor is not None:
                self.supervisor.record_exception(t_fail, exc)
        except KeyboardInterrupt:
            self.interrupted = True
        finally:
            if bar is not None:
                bar.close()
        return _time.perf_counter() - wall0

    def result(self, wall: float) -> SimulationResult:
        """The logged run as a :class:`SimulationResult`."""
        config, logs, batch = self.config, self.logs, self.batch
        rows = logs.rows
        pose_d, twist_d, len_d, rate_d = logs.references(batch)
        lengths = logs.lengths[:rows]
        sup = self.supervisor
        metadata = _metadata(config, self.ctrl, self.plant, batch is None, sup is not None,
                             self.interrupted)
        if self.realtime:
            # the loop's own work per tick, its sleeps (and their oversleep) excluded
            metadata["busy_per_tick_s"] = self.busy / self.k if self.k else None
        if self.observers.stats:
            metadata["observers"] = [vars(st) for st in self.observers.stats]
            metadata["observer_budget_s"] = OBSERVER_BUDGET_S
        events = [ev.to_dict() if hasattr(ev, "to_dict") else {"event": str(ev)}
                  for ev in (sup.events if sup is not None else [])]
        return SimulationResult(
            time=logs.t[:rows], pose=logs.pose[:rows], pose_desired=pose_d,
            twist=logs.twist[:rows], twist_desired=twist_d,
            leg_lengths=lengths, leg_lengths_desired=len_d,
            leg_rates=logs.rates[:rows], leg_rates_desired=rate_d,
            leg_errors=lengths - len_d,
            forces_commanded=logs.commanded[:rows], forces_applied=logs.applied[:rows],
            controller_state={key: arr[:rows] for key, arr in logs.state.items()},
            controller_state_labels=logs.labels, events=events, metadata=metadata,
            diverged_reason=self.diverged_reason, wall_time_s=wall)


def _metadata(config: LoopConfig, ctrl: Controller, plant: Plant, live: bool,
              supervised: bool, interrupted: bool) -> dict[str, Any]:
    from . import __version__

    ref = None if live else config.resolved_reference()
    describe = getattr(plant, "describe", None)
    return {
        "plant": getattr(plant, "name", config.plant),
        # a plant's own account of itself (an external model: its file and sha256)
        "plant_description": describe() if callable(describe) else None,
        "plant_kind": config.plant,
        "plant_options": {k: repr(v) for k, v in config.plant_options.items()},
        "controller": ctrl.name,
        "controller_params": ctrl.describe(),
        "adaptive": bool(ctrl.adaptive),
        "gain_bound": float(ctrl.gain_bound),
        "design": config.design.name,
        # the plant's own limit: saturation is where the true actuators clip
        "force_limit_n": float(getattr(plant, "design", config.true_plant_design)
                               .actuator.force),
        "plant_design_perturbed": config.plant_design is not None,
        "latency_ticks": config.latency_ticks,
        "duration_s": config.duration,
        "rate_hz": config.rate_hz,
        "dt_s": config.dt,
        "substeps": config.substeps,
        "log_every": config.log_every,
        "seed": config.seed,
        "noise": {"length_std_m": config.noise.length_std_m,
                  "rate_std_m_s": config.noise.rate_std_m_s},
        "disturbance": {"amplitude_n": config.disturbance.amplitude_n,
                        "frequency_hz": config.disturbance.frequency_hz,
                        "phases_rad": list(config.disturbance.phases_rad)},
        "reference": "live" if ref is None else repr(ref)[:300],
        "supervised": supervised,
        "interrupted": interrupted,
        "stewart_version": __version__,
    }
