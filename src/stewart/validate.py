"""Cross-validation of the analytic dynamics against the independent MuJoCo plant.

:func:`run_validation` runs every check of issue 3 item 5 and returns a
:class:`ValidationReport` (a table and a JSON document); ``stewart validate``
prints and writes it.  The checks:

* **inverse dynamics**: :func:`stewart.dynamics.inverse_dynamics` against
  :func:`stewart.plants.mujoco.rigid_inverse_dynamics` (the rigid solve of the
  MuJoCo model, docs/plants.md) with exact velocities and accelerations, along the
  paper trajectory and along random smooth trajectories in which all six
  coordinates move, on the design under test and on
  :func:`asymmetric_test_design` (offset COMs, full inertias, tilted gravity,
  non-level home): max |ΔF| ≤ 1e-6 N;
* **oracle self-checks** that do not use the analytic model: the posed MuJoCo
  model closes its loops to 1e-12 m with ``J_c q̇ = 0`` and
  ``J_c q̈ + J̇_c q̇ = 0`` (``J̇_c`` from MuJoCo's ``mj_jacDot``); MuJoCo's own
  forward dynamics, driven by the oracle's forces, reproduces the requested
  platform acceleration (extrapolated to rigid constraints);
* **hand anchors**: 12.706 N per leg at home on the default design; a
  (near-)vertical leg under gravity (``m_p g / 6 + m_u g`` in the limit, the
  closed form of the symmetric design exactly); the weight of a leg's upper
  part carried along the leg (``F = m_u g / n_z``);
* **power balance** of the analytic model, ``Σ F l̇ + P_ext + P_friction =
  d/dt (T + V)``, to 1e-6 of the peak power;
* **massless legs → statics**: with 1e-9 kg legs the forces tend to the
  solve ``(J⁻¹)ᵀ F = W`` (at rest) and to the platform's own Newton–Euler
  wrench (moving, ``Cu = Cs = 0``);
* **open-loop drift**: the same force history applied to
  :class:`~stewart.plants.model.ModelPlant` and
  :class:`~stewart.plants.mujoco.MujocoPlant`, pose divergence after 0.2 s
  and 1 s (bounded at 0.2 s; the gap is first order in MuJoCo's step);
* **closure under a leg-space PD** along the paper trajectory ≤ 10 µm, and
  **end stops**: each leg driven into each stop from 0.2 m/s at the force
  limit overruns it by ≤ 1.5 mm.

SI units inside; the table labels its units.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._types import Array
from .design import Friction, PlatformDesign, RigidBody, paper_design
from .errors import InputError, StewartError
from .kinematics import (
    forward_kinematics,
    inverse_jacobian,
    inverse_kinematics,
    leg_rates,
)
from .rotations import geodesic_angle, matrix_from_euler
from .trajectory import EulerReference, PaperTrajectory, RampedReference

__all__ = [
    "CheckResult",
    "ValidationReport",
    "SineSumTrajectory",
    "asymmetric_test_design",
    "random_smooth_trajectory",
    "paper_reference_for",
    "track_with_leg_pd",
    "PDRun",
    "end_stop_overrun",
    "EndStopResult",
    "open_loop_drift",
    "DriftResult",
    "run_validation",
    "write_report",
    "leg_weight_anchor_design",
    "vertical_leg_anchor_design",
    "ID_TOLERANCE_N",
    "CLOSURE_LIMIT_M",
    "OVERRUN_LIMIT_M",
]

#: Analytic vs rigid MuJoCo inverse dynamics [N].
ID_TOLERANCE_N = 1e-6
#: MuJoCo loop-closure error along the paper trajectory under PD [m].
CLOSURE_LIMIT_M = 10e-6
#: End-stop overrun from 0.2 m/s at the force limit [m].
OVERRUN_LIMIT_M = 1.5e-3
#: Pose divergence bound of the open-loop comparison at 0.2 s [m] and [rad].
DRIFT_BOUND_POSITION_M = 1e-4
DRIFT_BOUND_ANGLE_RAD = math.radians(0.1)
#: The default design's static force per leg at home (docs/conventions.md) [N], as printed.
HOME_STATIC_FORCE_N = 12.706


# ====================================================================== results


@dataclass(frozen=True)
class CheckResult:
    """One row of the validation table.

    Attributes
    ----------
    name: short identifier (JSON key).
    description: what is checked, one line.
    design: name of the design it ran on.
    value: the measured figure in ``unit`` (NaN if the check errored).
    threshold: the pass limit in ``unit`` (None for a report-only row).
    unit: unit of ``value`` and ``threshold`` (display units, labelled).
    samples: number of samples/cases behind ``value``.
    passed: whether it passed.
    details: extra figures (JSON-serialisable).
    """

    name: str
    description: str
    design: str
    value: float
    threshold: float | None
    unit: str
    samples: int
    passed: bool
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN → None)."""
        return {
            "name": self.name, "description": self.description, "design": self.design,
            "value": _json_float(self.value), "threshold": _json_float(self.threshold),
            "unit": self.unit, "samples": self.samples, "passed": self.passed,
            "details": _jsonable(self.details),
        }


def _json_float(x: float | None) -> float | None:
    if x is None:
        return None
    return float(x) if math.isfinite(x) else None


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


@dataclass(frozen=True)
class ValidationReport:
    """All checks of one :func:`run_validation` call.

    Attributes
    ----------
    checks: the rows, in run order.
    design: name of the design under test.
    quick: whether the reduced sample counts were used.
    elapsed: wall time [s].
    """

    checks: tuple[CheckResult, ...]
    design: str
    quick: bool
    elapsed: float

    @property
    def passed(self) -> bool:
        """True if every check passed."""
        return all(c.passed for c in self.checks)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document written as ``validation.json``."""
        import mujoco

        return {
            "design": self.design, "quick": self.quick, "passed": self.passed,
            "elapsed_s": round(self.elapsed, 3), "mujoco_version": mujoco.__version__,
            "checks": [c.to_dict() for c in self.checks],
        }

    def table(self) -> str:
        """A plain-text table: check, design, measured, threshold, samples, result."""
        rows = [("check", "design", "measured", "threshold", "samples", "result")]
        for c in self.checks:
            value = "error" if not math.isfinite(c.value) else f"{c.value:.4g} {c.unit}"
            limit = "report" if c.threshold is None else f"{c.threshold:.4g} {c.unit}"
            # a row without a threshold cannot fail, so it must not say it passed
            result = "FAIL" if not c.passed else ("report" if c.threshold is None else "pass")
            rows.append((c.name, _short(c.design), value, limit, str(c.samples), result))
        widths = [max(len(r[j]) for r in rows) for j in range(len(rows[0]))]
        lines = []
        for k, r in enumerate(rows):
            lines.append("  ".join(s.ljust(w) for s, w in zip(r, widths, strict=True)).rstrip())
            if k == 0:
                lines.append("  ".join("-" * w for w in widths))
        verdict = "ALL CHECKS PASSED" if self.passed else (
            f"{sum(not c.passed for c in self.checks)} CHECK(S) FAILED")
        gated = sum(c.threshold is not None for c in self.checks)
        lines.append("")
        lines.append(f"{verdict} ({gated} checks with a threshold, "
                     f"{len(self.checks) - gated} report-only rows, {self.elapsed:.1f} s"
                     f"{', quick' if self.quick else ''})")
        for c in self.checks:
            if not c.passed and "error" in c.details:
                lines.append(f"  {c.name}: {c.details['error']}")
        return "\n".join(lines)


def _short(name: str, width: int = 28) -> str:
    return name if len(name) <= width else name[: width - 1] + "…"


# ====================================================================== designs and trajectories


def asymmetric_test_design() -> PlatformDesign:
    """A deliberately irregular design for the cross-validation.

    No symmetry anywhere: joint radii, angles and heights differ per leg; the
    platform COM is 12/−8/25 mm off its origin and the leg parts' COMs a few
    mm off their axes; all three inertias have products of inertia; friction
    differs from the default; gravity is tilted; the home pose is not level.
    A model that silently assumes symmetry, on-axis COMs or diagonal inertias
    fails on it.
    """
    base_deg = np.array([-14.0, 11.0, 104.0, 135.5, 224.0, 255.0])
    plat_deg = np.array([-45.0, 50.0, 70.0, 166.0, 195.0, 284.0])
    base_r = np.array([0.150, 0.155, 0.145, 0.152, 0.148, 0.158])
    plat_r = np.array([0.100, 0.097, 0.104, 0.099, 0.102, 0.095])
    base_z = np.array([-0.050, -0.046, -0.055, -0.049, -0.052, -0.044])
    plat_z = np.array([0.000, 0.004, -0.003, 0.002, -0.005, 0.001])
    a, c = np.deg2rad(base_deg), np.deg2rad(plat_deg)
    b = np.column_stack([base_r * np.cos(a), base_r * np.sin(a), base_z])
    p = np.column_stack([plat_r * np.cos(c), plat_r * np.sin(c), plat_z])

    def inertia(diag: Sequence[float], xy: float, xz: float, yz: float) -> Array:
        return np.diag(diag) + np.array([[0.0, xy, xz], [xy, 0.0, yz], [xz, yz, 0.0]])

    return PlatformDesign.from_points(
        b, p,
        platform=RigidBody(mass=3.4, com=np.array([0.012, -0.008, 0.025]),
                           inertia=inertia([0.065, 0.058, 0.014], 0.002, -0.001, 0.0015)),
        lower_leg=RigidBody(mass=1.1, com=np.array([0.004, -0.003, 0.11]),
                            inertia=inertia([0.0030, 0.0029, 0.00016], 1e-5, -1e-5, 0.8e-5)),
        upper_leg=RigidBody(mass=0.7, com=np.array([-0.002, 0.0035, -0.13]),
                            inertia=inertia([0.0020, 0.0019, 0.00013], -0.5e-5, 0.5e-5,
                                            -0.4e-5)),
        friction=Friction(prismatic=15.0, base_joint=0.08, platform_joint=0.03),
        home_pose=np.array([0.004, -0.003, 0.305, math.radians(2.0), math.radians(-1.5),
                            math.radians(3.0)]),
        gravity=np.array([0.05, -0.03, -9.81]),
        name="asymmetric test design",
    )


@dataclass(frozen=True, kw_only=True)
class SineSumTrajectory(EulerReference):
    """``pose_j(t) = centre_j + Σ_k A_jk sin(2π f_jk t + φ_jk)``: smooth, every
    coordinate moving, exact derivatives.

    Attributes
    ----------
    centre: (6,) [m, rad].
    amplitudes: (6, K) [m, rad].
    frequencies: (6, K) [Hz].
    phases: (6, K) [rad].
    """

    centre: Array
    amplitudes: Array
    frequencies: Array
    phases: Array

    def pose_derivatives(self, t: Array) -> tuple[Array, Array, Array]:
        tt = np.asarray(t, dtype=float)[..., None, None]
        w = 2.0 * np.pi * self.frequencies
        arg = w * tt + self.phases
        s, c = np.sin(arg), np.cos(arg)
        pose = self.centre + np.sum(self.amplitudes * s, axis=-1)
        d1 = np.sum(self.amplitudes * w * c, axis=-1)
        d2 = np.sum(-self.amplitudes * w * w * s, axis=-1)
        return pose, d1, d2


#: Amplitude scale of the random trajectories: [m] for x y z, [rad] for the angles.
_RANDOM_AMPLITUDE = np.array([0.02, 0.02, 0.025, 0.12, 0.12, 0.15])


def _within_stroke(design: PlatformDesign, poses: Array, margin: float = 2e-3) -> bool:
    lo, hi = design.stroke
    lengths = inverse_kinematics(design, poses)
    return bool(np.all(lengths >= lo + margin) and np.all(lengths <= hi - margin))


def random_smooth_trajectory(design: PlatformDesign, seed: int, *, duration: float = 4.0,
                             terms: int = 3) -> tuple[SineSumTrajectory, float]:
    """A random :class:`SineSumTrajectory` about ``design.home_pose``.

    Frequencies 0.2–1.5 Hz, random phases, amplitudes up to ±20 mm (x, y),
    ±25 mm (z), ±7–9° (angles), shrunk by 0.75× until every leg stays 2 mm
    inside the stroke over ``duration`` [s].  Returns the trajectory and the
    amplitude scale used (1 = full).
    """
    rng = np.random.default_rng(seed)
    weights = rng.uniform(0.3, 1.0, (6, terms))
    weights /= weights.sum(axis=1, keepdims=True)
    freqs = rng.uniform(0.2, 1.5, (6, terms))
    phases = rng.uniform(0.0, 2.0 * np.pi, (6, terms))
    t = np.linspace(0.0, duration, 801)
    scale = 1.0
    for _ in range(12):
        traj = SineSumTrajectory(centre=design.home_pose.copy(),
                                 amplitudes=scale * _RANDOM_AMPLITUDE[:, None] * weights,
                                 frequencies=freqs, phases=phases)
        if _within_stroke(design, traj.sample(t).pose):
            return traj, scale
        scale *= 0.75
    raise InputError(f"no random trajectory of seed {seed} fits the stroke of design "
                     f"{design.name!r} even at amplitude scale {scale:.3g}")


def paper_reference_for(design: PlatformDesign, ramp_time: float = 0.5
                        ) -> tuple[RampedReference, float]:
    """The paper's experiment reference (eqs. 33–34, ramped in from home over
    ``ramp_time`` [s]) centred on the design's home height.

    On the default design it is exactly :func:`stewart.trajectory.paper_reference`.
    If a leg would leave the stroke (2 mm margin) on another design, the roll
    and Z amplitudes are shrunk by 0.8× until it fits; returns the reference
    and the amplitude scale (1 = the paper's)."""
    t = np.linspace(0.0, 10.0, 2001)
    scale = 1.0
    for _ in range(15):
        inner = PaperTrajectory(roll_amplitude=scale * math.pi / 6, z_amplitude=scale * 0.05,
                                z_mean=float(design.home_pose[2]))
        ref = RampedReference(inner=inner, start=design.home_pose.copy(), ramp_time=ramp_time)
        if _within_stroke(design, ref.sample(t).pose):
            return ref, scale
        scale *= 0.8
    raise InputError(f"the paper trajectory does not fit design {design.name!r} even at "
                     f"amplitude scale {scale:.3g}")


# ====================================================================== plant experiments

ForcesFn = Callable[[PlatformDesign, Array, Array, Array], Array]


def _analytic_forces(design: PlatformDesign, pose: Array, twist: Array,
                     twist_dot: Array) -> Array:
    from .dynamics import inverse_dynamics

    return inverse_dynamics(design, pose, twist, twist_dot)


@dataclass(frozen=True)
class PDRun:
    """Result of :func:`track_with_leg_pd`.

    Attributes
    ----------
    times: (N,) [s] (after each step).
    closure_error: max leg-tip-to-platform-joint distance after each step [m], (N,).
    leg_error: measured minus desired leg lengths [m], (N, 6).
    forces: applied actuator forces [N], (N, 6).
    """

    times: Array
    closure_error: Array
    leg_error: Array
    forces: Array


def track_with_leg_pd(plant: Any, reference: EulerReference, duration: float, *,
                      dt: float = 1e-3, kp: float = 2e4, kd: float = 400.0,
                      feedforward: ForcesFn | None = None,
                      measure_closure: bool = True) -> PDRun:
    """Drive ``plant`` along ``reference`` with a leg-space PD plus feedforward.

    ``F = F_ff(x_d) + kp (l_d − l) + kd (l̇_d − l̇)`` with ``F_ff`` the inverse
    dynamics of the reference (default :func:`stewart.dynamics.inverse_dynamics`),
    ``kp`` [N/m], ``kd`` [N s/m]; the plant starts at rest at the reference's
    initial pose.  A simple stabilising controller for checking the plant,
    not a controller of the toolkit.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be > 0 s, got {duration}")
    steps = int(round(duration / dt))
    t = np.arange(steps + 1) * dt
    s = reference.sample(t)
    design = plant.design
    ff_fn = feedforward if feedforward is not None else _analytic_forces
    ff = ff_fn(design, s.pose, s.twist, s.twist_dot)
    l_d = inverse_kinematics(design, s.pose)
    ld_d = leg_rates(design, s.pose, s.twist)
    m = plant.reset(s.pose[0], s.twist[0])
    closure = np.zeros(steps)
    err = np.zeros((steps, 6))
    forces = np.zeros((steps, 6))
    for k in range(steps):
        f = ff[k] + kp * (l_d[k] - m.leg_lengths) + kd * (ld_d[k] - m.leg_rates)
        m = plant.step(f, dt)
        if measure_closure:
            closure[k] = plant.closure_error
        err[k] = m.leg_lengths - l_d[k + 1]
        forces[k] = m.actuator_forces
    return PDRun(times=t[1:], closure_error=closure, leg_error=err, forces=forces)


@dataclass(frozen=True)
class EndStopResult:
    """Result of :func:`end_stop_overrun` for one leg and one stop.

    Attributes
    ----------
    leg: leg index; side: ``"max"`` or ``"min"``.
    overrun: peak travel beyond the stop [m].
    steady_overrun: travel beyond the stop at the end, pushed by the full force [m].
    impact_speed: leg rate in the step before the stop engaged [m/s].
    applied_force: the leg's applied force at the end [N].
    max_closure_error: largest closure error during the run [m].
    """

    leg: int
    side: str
    overrun: float
    steady_overrun: float
    impact_speed: float
    applied_force: float
    max_closure_error: float


def _stop_start_pose(design: PlatformDesign, leg: int, stop: float, sign: float,
                     gap: float) -> tuple[Array, Array]:
    """A pose with ``leg`` ``gap`` [m] short of ``stop`` and the other legs moved
    part of the way towards the same end (so the platform can get there)."""
    last: Exception | None = None
    for others in (0.7, 0.5, 0.3, 0.0):
        target = design.home_lengths + others * (stop - design.home_lengths)
        target[leg] = stop - sign * gap
        guess = design.home_pose
        try:
            for a in np.linspace(0.1, 1.0, 10):
                fk = forward_kinematics(design, design.home_lengths
                                        + a * (target - design.home_lengths), guess, strict=True)
                guess = fk.pose
            return guess, target
        except StewartError as exc:
            last = exc
    raise InputError(f"no pose found with leg {leg} at its stroke end {stop:.4f} m "
                     f"({last})")


def end_stop_overrun(plant: Any, leg: int, side: str, *, speed: float = 0.2,
                     duration: float = 0.2, dt: float = 1e-3, gap: float = 5e-5,
                     kp: float = 2e4, kd: float = 400.0) -> EndStopResult:
    """Drive one leg into one stroke end and measure the overrun.

    The plant starts with leg ``leg`` ``gap`` [m] short of its stop moving
    towards it at ``speed`` [m/s] (the other legs at rest); that leg is then
    pushed with the full actuator force towards the stop while the others hold
    their lengths with a PD (gravity feedforward, ``kp`` [N/m], ``kd`` [N s/m]).
    """
    from .dynamics import inverse_dynamics

    design = plant.design
    if side not in ("max", "min"):
        raise InputError(f"side must be 'max' or 'min', got {side!r}")
    lo, hi = design.stroke
    sign, stop = (1.0, hi) if side == "max" else (-1.0, lo)
    pose0, hold = _stop_start_pose(design, leg, stop, sign, gap)
    rates = np.zeros(6)
    rates[leg] = sign * speed
    twist0 = np.linalg.solve(inverse_jacobian(design, pose0), rates)
    m = plant.reset(pose0, twist0)
    f_static = inverse_dynamics(design, pose0, np.zeros(6), np.zeros(6))
    over = 0.0
    impact = math.nan
    closure = 0.0
    for _ in range(int(round(duration / dt))):
        f = f_static + kp * (hold - m.leg_lengths) - kd * m.leg_rates
        f[leg] = sign * design.actuator.force
        prev = m
        m = plant.step(f, dt)
        beyond = sign * (m.leg_lengths[leg] - stop)
        if beyond > 0.0 and math.isnan(impact):
            impact = float(prev.leg_rates[leg])
        over = max(over, beyond)
        if hasattr(plant, "closure_error"):
            closure = max(closure, plant.closure_error)
    return EndStopResult(leg=leg, side=side, overrun=over,
                         steady_overrun=float(sign * (m.leg_lengths[leg] - stop)),
                         impact_speed=impact, applied_force=float(m.actuator_forces[leg]),
                         max_closure_error=closure)


@dataclass(frozen=True)
class DriftResult:
    """Result of :func:`open_loop_drift`.

    Attributes
    ----------
    horizons: the report times [s].
    position: |Δ position| of the two plants' platforms at each horizon [m].
    angle: geodesic angle between their orientations at each horizon [rad].
    reference_position: |ModelPlant − reference| at each horizon [m] (how far
        open loop drifts from the reference itself).
    """

    horizons: tuple[float, ...]
    position: Array
    angle: Array
    reference_position: Array


def open_loop_drift(design: PlatformDesign, reference: EulerReference, *,
                    horizons: Sequence[float] = (0.2, 1.0), dt: float = 1e-3,
                    mujoco_timestep: float = 1e-3) -> DriftResult:
    """Apply one force history open-loop to the analytic and the MuJoCo plant.

    The forces are the analytic inverse dynamics of ``reference`` at the
    start of each step (zero-order hold); both plants start at rest at the
    reference's first pose.  Open loop diverges by nature: this measures how
    fast the two plants part.
    """
    from .dynamics import inverse_dynamics
    from .plants.model import ModelPlant
    from .plants.mujoco import ConstraintSettings, MujocoPlant

    hz = tuple(sorted(float(h) for h in horizons))
    steps = int(round(hz[-1] / dt))
    t = np.arange(steps + 1) * dt
    s = reference.sample(t)
    ff = inverse_dynamics(design, s.pose, s.twist, s.twist_dot)
    tc = max(0.002, 2.0 * mujoco_timestep)
    mj = MujocoPlant(design, timestep=mujoco_timestep,
                     constraints=ConstraintSettings(closure_solref=(tc, 1.0),
                                                    limit_solref=(tc, 1.0)))
    model = ModelPlant(design)
    a = mj.reset(s.pose[0], s.twist[0])
    b = model.reset(s.pose[0], s.twist[0])
    marks = {int(round(h / dt)): j for j, h in enumerate(hz)}
    pos = np.zeros(len(hz))
    ang = np.zeros(len(hz))
    ref_pos = np.zeros(len(hz))
    for k in range(steps):
        a = mj.step(ff[k], dt)
        b = model.step(ff[k], dt)
        j = marks.get(k + 1)
        if j is not None:
            pos[j] = np.linalg.norm(a.pose[:3] - b.pose[:3])
            ang[j] = float(geodesic_angle(matrix_from_euler(a.pose[3:]),
                                          matrix_from_euler(b.pose[3:])))
            ref_pos[j] = np.linalg.norm(b.pose[:3] - s.pose[k + 1, :3])
    return DriftResult(horizons=hz, position=pos, angle=ang, reference_position=ref_pos)


# ====================================================================== the checks


@dataclass(frozen=True)
class _Sizes:
    paper_samples: int
    random_trajectories: int
    random_samples: int
    random_states: int
    pd_duration: float
    stop_duration: float
    drift_horizons: tuple[float, ...]


_FULL = _Sizes(paper_samples=10001, random_trajectories=10, random_samples=1000,
               random_states=200, pd_duration=10.0, stop_duration=0.2,
               drift_horizons=(0.2, 1.0))
_QUICK = _Sizes(paper_samples=1001, random_trajectories=3, random_samples=200,
                random_states=40, pd_duration=3.0, stop_duration=0.1,
                drift_horizons=(0.2, 1.0))


def _result(name: str, description: str, design: PlatformDesign | str, value: float,
            threshold: float | None, unit: str, samples: int,
            passed: bool | None = None, **details: Any) -> CheckResult:
    if passed is None:
        passed = bool(math.isfinite(value) and (threshold is None or value <= threshold))
    label = design if isinstance(design, str) else design.name
    return CheckResult(name=name, description=description, design=label, value=float(value),
                       threshold=threshold, unit=unit, samples=int(samples), passed=passed,
                       details=details)


def _check_id_paper(design: PlatformDesign, sizes: _Sizes, tag: str) -> CheckResult:
    from .dynamics import inverse_dynamics
    from .plants.mujoco import rigid_inverse_dynamics

    ref, scale = paper_reference_for(design)
    t = np.linspace(0.0, 10.0, sizes.paper_samples)
    s = ref.sample(t)
    fa = inverse_dynamics(design, s.pose, s.twist, s.twist_dot)
    fr = rigid_inverse_dynamics(design, s.pose, s.twist, s.twist_dot)
    dF = np.abs(fa - fr)
    k, i = np.unravel_index(int(np.argmax(dF)), dF.shape)
    return _result(f"id_paper{tag}", "analytic vs rigid MuJoCo inverse dynamics, paper "
                   "trajectory (ramped, 10 s)", design, float(dF.max()), ID_TOLERANCE_N, "N",
                   t.size, amplitude_scale=scale, peak_force_n=float(np.abs(fr).max()),
                   worst_time_s=float(t[k]), worst_leg=int(i))


def _check_id_random(design: PlatformDesign, sizes: _Sizes, tag: str, seed0: int
                     ) -> CheckResult:
    from .dynamics import inverse_dynamics
    from .plants.mujoco import rigid_inverse_dynamics

    worst = 0.0
    peak = 0.0
    scales = []
    rng = np.random.default_rng(seed0)
    n = 0
    for j in range(sizes.random_trajectories):
        traj, scale = random_smooth_trajectory(design, seed0 + j)
        scales.append(scale)
        t = np.sort(rng.uniform(0.0, 4.0, sizes.random_samples))
        s = traj.sample(t)
        # a smooth external wrench too, so the wrench path is exercised
        wrench = np.stack([2.0 * np.sin(1.3 * t + j), -1.5 * np.cos(0.7 * t), 1.0 + 0 * t,
                           0.2 * np.sin(t), 0.1 * np.cos(2.0 * t), -0.15 + 0 * t], axis=-1)
        fa = inverse_dynamics(design, s.pose, s.twist, s.twist_dot, wrench)
        fr = rigid_inverse_dynamics(design, s.pose, s.twist, s.twist_dot, wrench)
        worst = max(worst, float(np.abs(fa - fr).max()))
        peak = max(peak, float(np.abs(fr).max()))
        n += t.size
    return _result(f"id_random{tag}", "analytic vs rigid MuJoCo inverse dynamics, random "
                   "smooth 6-DOF trajectories + external wrench", design, worst, ID_TOLERANCE_N,
                   "N", n, trajectories=sizes.random_trajectories, amplitude_scales=scales,
                   peak_force_n=peak)


def _random_states(design: PlatformDesign, n: int, seed: int) -> tuple[Array, Array, Array]:
    rng = np.random.default_rng(seed)
    traj, _ = random_smooth_trajectory(design, seed)
    s = traj.sample(rng.uniform(0.0, 4.0, n))
    twist = s.twist + rng.normal(0.0, 0.2, (n, 6))
    twist_dot = s.twist_dot + rng.normal(0.0, 1.0, (n, 6))
    return s.pose, twist, twist_dot


def _check_oracle_posing(design: PlatformDesign, sizes: _Sizes) -> CheckResult:
    import mujoco

    from .plants.mujoco import compile_model

    worst_c = worst_v = worst_a = 0.0
    n = 0
    for base_joint in ("universal", "spherical"):
        mm = compile_model(design, base_joint=base_joint)
        P, T, D = _random_states(design, sizes.random_states, 11)
        js = mm.joint_state(P, T, D)
        m, d = mm.model, mm.data
        jp = np.zeros((3, m.nv))
        for k in range(P.shape[0]):
            d.qpos[:] = js.qpos[k]
            d.qvel[:] = js.qvel[k]
            mujoco.mj_forward(m, d)
            worst_c = max(worst_c, mm.closure_error())
            Jc = mm.equality_jacobian()
            worst_v = max(worst_v, float(np.abs(Jc @ js.qvel[k]).max()))
            jd = np.zeros(18)
            for i in range(6):
                for site, body, sg in ((mm.tip_sites[i], mm.upper_bodies[i], 1.0),
                                       (mm.joint_sites[i], mm.platform_body, -1.0)):
                    mujoco.mj_jacDot(m, d, jp, None, d.site_xpos[site], int(body))
                    jd[3 * i:3 * i + 3] += sg * (jp @ js.qvel[k])
            worst_a = max(worst_a, float(np.abs(Jc @ js.qacc[k] + jd).max()))
            n += 1
    passed = worst_c <= 1e-12 and worst_v <= 1e-12 and worst_a <= 1e-10
    return _result("oracle_posing", "posed MuJoCo model: closure gap, |J_c qdot|, |J_c qddot + "
                   "Jdot_c qdot| (mj_jacDot), universal + spherical", design, worst_c, 1e-12, "m",
                   n, passed=passed, velocity_residual_m_s=worst_v,
                   acceleration_residual_m_s2=worst_a, velocity_threshold=1e-12,
                   acceleration_threshold=1e-10)


def _check_oracle_forward(design: PlatformDesign, sizes: _Sizes) -> CheckResult:
    from .plants.mujoco import ConstraintSettings, compile_model, forward_twist_dot
    from .plants.mujoco import rigid_inverse_dynamics as rid

    imps = (0.999, 0.9999)
    eps = [(1.0 - d) / d for d in imps]
    worst = 0.0
    worst_raw = 0.0
    n = 0
    for base_joint in ("universal", "spherical"):
        models = [compile_model(design, base_joint=base_joint,
                                constraints=ConstraintSettings(closure_solimp=(d, d, 1e-4, 0.5,
                                                                               2.0)))
                  for d in imps]
        P, T, D = _random_states(design, max(sizes.random_states // 4, 10), 12)
        F = rid(design, P, T, D, base_joint=base_joint)
        for k in range(P.shape[0]):
            acc = [forward_twist_dot(mm, P[k], T[k], F[k]) for mm in models]
            # MuJoCo's soft constraints leave an error ∝ ε = (1 − d)/d; extrapolate to ε = 0.
            rigid = acc[1] - (acc[0] - acc[1]) * eps[1] / (eps[0] - eps[1])
            scale = 1.0 + float(np.abs(D[k]).max())
            worst = max(worst, float(np.abs(rigid - D[k]).max()) / scale)
            worst_raw = max(worst_raw, float(np.abs(acc[1] - D[k]).max()) / scale)
            n += 1
    return _result("oracle_forward", "MuJoCo forward dynamics under the oracle's forces "
                   "reproduces twist_dot (rel. error, extrapolated to rigid constraints)", design,
                   worst, 1e-5, "rel", n, error_at_dmin_0_9999=worst_raw)


def _check_home_anchor() -> CheckResult:
    from .dynamics import inverse_dynamics
    from .plants.mujoco import rigid_inverse_dynamics

    d = paper_design()
    z = np.zeros(6)
    fa = inverse_dynamics(d, d.home_pose, z, z)
    fr = rigid_inverse_dynamics(d, d.home_pose, z, z)
    # 12.706 is printed to 3 decimals: agree with it to half a unit of the last digit.
    err = float(max(np.abs(fa - HOME_STATIC_FORCE_N).max(), np.abs(fr - HOME_STATIC_FORCE_N).max()))
    return _result("anchor_home_12.706N", "static force per leg at home, default design, "
                   "analytic and MuJoCo oracle, vs 12.706 N", d, err, 5e-4, "N", 12,
                   analytic_n=fa.tolist(), mujoco_n=fr.tolist())


def leg_weight_anchor_design() -> PlatformDesign:
    """The default geometry with a (nearly) massless platform and lower leg
    parts and the upper parts' COM at the platform joint.

    Each upper part's weight then acts at its platform joint, so every leg is
    a two-force member (its moment balance about the base joint leaves only an
    axial tip load), and by the design's three-fold symmetry each leg carries
    its own part's weight along itself: ``F = m_u |g| / n_z`` with ``n_z`` the
    vertical component of the home leg direction; a vertical leg carries
    exactly ``m_u |g|``.
    """
    d = paper_design()
    tiny = RigidBody(mass=1e-9, com=np.zeros(3), inertia=np.eye(3) * 1e-12)
    return d.replace(platform=tiny, lower_leg=tiny,
                     upper_leg=RigidBody(mass=0.75, com=np.zeros(3),
                                         inertia=np.eye(3) * 1e-12),
                     name="leg-weight anchor (paper geometry, point-mass upper parts)")


def _check_leg_weight_anchor() -> CheckResult:
    from .dynamics import inverse_dynamics
    from .plants.mujoco import rigid_inverse_dynamics

    d = leg_weight_anchor_design()
    z = np.zeros(6)
    # hand value: the geometry of docs/conventions.md at home, joints 35° apart in azimuth
    horizontal = math.sqrt(0.15 ** 2 + 0.10 ** 2 - 2 * 0.15 * 0.10 * math.cos(math.radians(35)))
    nz = 0.35 / math.hypot(0.35, horizontal)
    hand = 0.75 * 9.81 / nz
    fa = inverse_dynamics(d, d.home_pose, z, z)
    fr = rigid_inverse_dynamics(d, d.home_pose, z, z)
    err = float(max(np.abs(fa - hand).max(), np.abs(fr - hand).max()))
    return _result("anchor_leg_weight", "each leg carries its upper part's weight: F = m_u g / "
                   f"n_z = {hand:.6f} N (vertical leg: m_u g)", d, err, 1e-6, "N", 12,
                   hand_n=hand, n_z=nz, analytic_n=fa.tolist(), mujoco_n=fr.tolist())


def vertical_leg_anchor_design() -> PlatformDesign:
    """A symmetric design whose legs are within 0.33° of vertical at z = 0.3 m.

    Six exactly vertical legs make J⁻¹ singular, so the single vertical leg
    is the limit of this three-fold, mirror-symmetric layout (base and
    platform joints on 0.1 m circles at 120°k ± 15° and ± 16°, base joints at
    z = 0); the same case as the dynamics tests' vertical-leg anchor.
    """
    def ring(radius: float, half: float) -> Array:
        a = np.deg2rad(half)
        ang = np.array([-a, a, 2 * np.pi / 3 - a, 2 * np.pi / 3 + a, 4 * np.pi / 3 - a,
                        4 * np.pi / 3 + a])
        return np.column_stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(6)])

    return PlatformDesign.from_points(ring(0.1, 15.0), ring(0.1, 16.0), stroke=(0.1, 0.8),
                                      name="vertical-leg anchor (legs 0.33 deg from vertical)")


def _symmetric_static_force(design: PlatformDesign, pose: Array) -> float:
    """Leg force of a symmetric design at a level pose, by hand (COMs on the axes).

    Leg tilt θ (``cos θ = n_z``), length ``l``: the leg's weight moment about
    its base joint, ``(m_d c_d + m_u (l − c_u)) g sin θ``, is held by a tip
    force normal to the leg of that moment over ``l``; along the leg the upper
    part adds ``m_u g cos θ``; the platform's vertical balance then gives
    ``F = [m_p g/6 + m_u g cos²θ + (m_d c_d + m_u (l − c_u)) g sin²θ / l] / cos θ``,
    which for a vertical leg is ``m_p g / 6 + m_u g``.
    """
    g = float(np.linalg.norm(design.gravity))
    lengths = inverse_kinematics(design, pose)
    L = pose[:3] + matrix_from_euler(pose[3:]) @ design.platform_joints[0] \
        - design.base_joints[0]
    length = float(lengths[0])
    nz = float(L[2] / length)
    md, cd = design.lower_leg.mass, float(design.lower_leg.com[2])
    mu, cu = design.upper_leg.mass, float(-design.upper_leg.com[2])
    sin2 = 1.0 - nz * nz
    return (design.platform.mass * g / 6 + mu * g * nz * nz
            + (md * cd + mu * (length - cu)) * g * sin2 / length) / nz


def _check_vertical_leg_anchor() -> CheckResult:
    from .dynamics import inverse_dynamics
    from .plants.mujoco import rigid_inverse_dynamics

    d = vertical_leg_anchor_design()
    pose = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    z = np.zeros(6)
    hand = _symmetric_static_force(d, pose)
    g = float(np.linalg.norm(d.gravity))
    vertical = d.platform.mass * g / 6 + d.upper_leg.mass * g
    fa = inverse_dynamics(d, pose, z, z)
    fr = rigid_inverse_dynamics(d, pose, z, z)
    err = float(max(np.abs(fa - hand).max(), np.abs(fr - hand).max()))
    return _result("anchor_vertical_leg", "near-vertical legs: F = m_p g/6 + m_u g cos^2 + "
                   "moment term sin^2 (hand); vertical limit m_p g/6 + m_u g", d, err, 1e-8, "N",
                   12, hand_n=hand, vertical_limit_n=vertical, analytic_n=fa.tolist(),
                   mujoco_n=fr.tolist())


def _check_power_balance(design: PlatformDesign, sizes: _Sizes) -> CheckResult:
    from .dynamics import friction_power, inverse_dynamics, kinetic_energy, potential_energy

    traj, _ = random_smooth_trajectory(design, 21)
    t = np.linspace(0.2, 3.8, max(sizes.random_samples, 200))
    h = 1e-3
    s = traj.sample(t)
    wrench = np.stack([1.5 * np.sin(t), 0.5 + 0 * t, -1.0 * np.cos(2 * t), 0.1 + 0 * t,
                       0.05 * np.sin(3 * t), -0.08 * np.cos(t)], axis=-1)
    F = inverse_dynamics(design, s.pose, s.twist, s.twist_dot, wrench)
    p_act = np.einsum("ni,ni->n", F, leg_rates(design, s.pose, s.twist))
    p_ext = np.einsum("ni,ni->n", wrench, s.twist)
    p_fric = friction_power(design, s.pose, s.twist)

    def energy(tt: Array) -> Array:
        q = traj.sample(tt)
        out: Array = kinetic_energy(design, q.pose, q.twist) + potential_energy(design, q.pose)
        return out

    # five-point central difference of the analytic trajectory: O(h⁴) ≈ 1e-12 relative
    dE = (-energy(t + 2 * h) + 8 * energy(t + h) - 8 * energy(t - h) + energy(t - 2 * h)) / (12 * h)
    residual = p_act + p_ext + p_fric - dE
    peak = float(max(np.abs(p_act).max(), np.abs(dE).max()))
    rel = float(np.abs(residual).max()) / peak
    return _result("power_balance", "analytic model: sum F ldot + P_ext + P_friction = d/dt(T+V) "
                   "(relative to peak power)", design, rel, 1e-6, "rel", t.size,
                   peak_power_w=peak, max_residual_w=float(np.abs(residual).max()))


def _massless_legs(design: PlatformDesign, friction: Friction | None = None) -> PlatformDesign:
    tiny = RigidBody(mass=1e-9, com=np.zeros(3), inertia=np.eye(3) * 1e-12)
    return design.replace(lower_leg=tiny, upper_leg=tiny,
                          friction=friction if friction is not None else design.friction,
                          name=design.name + " (1e-9 kg legs)")


def _check_massless_legs(design: PlatformDesign, sizes: _Sizes) -> CheckResult:
    from .dynamics import inverse_dynamics

    n = sizes.random_states
    P, T, D = _random_states(design, n, 31)
    W = np.random.default_rng(32).normal(0.0, 2.0, (n, 6))
    z = np.zeros_like(P)
    # (1) at rest: (J⁻¹)ᵀ F = −(platform weight wrench + external wrench)
    light = _massless_legs(design)
    Jinv = inverse_jacobian(light, P)
    R = matrix_from_euler(P[:, 3:])
    mp, c_body, Ip = design.platform.mass, design.platform.com, design.platform.inertia
    c = np.einsum("nab,b->na", R, c_body)
    g = design.gravity
    weight = np.concatenate([np.broadcast_to(mp * g, c.shape), np.cross(c, mp * g)], axis=-1)
    f_static = np.linalg.solve(np.swapaxes(Jinv, -1, -2), -(weight + W)[..., None])[..., 0]
    err_rest = float(np.abs(inverse_dynamics(light, P, z, z, W) - f_static).max())
    # (2) moving, Cu = Cs = 0: the platform's own Newton–Euler wrench, plus Cp l̇ per leg
    cp = design.friction.prismatic
    light2 = _massless_legs(design, Friction(prismatic=cp, base_joint=0.0, platform_joint=0.0))
    w = T[:, 3:]
    vd, wd = D[:, :3], D[:, 3:]
    a_c = vd + np.cross(wd, c) + np.cross(w, np.cross(w, c))
    Iw = R @ Ip @ np.swapaxes(R, -1, -2)
    f_lin = mp * (a_c - g)
    m_o = (np.einsum("nab,nb->na", Iw, wd) + np.cross(w, np.einsum("nab,nb->na", Iw, w))
           + np.cross(c, f_lin))
    need = np.concatenate([f_lin, m_o], axis=-1) - W
    f_dyn = (np.linalg.solve(np.swapaxes(Jinv, -1, -2), need[..., None])[..., 0]
             + cp * leg_rates(design, P, T))
    err_move = float(np.abs(inverse_dynamics(light2, P, T, D, W) - f_dyn).max())
    err = max(err_rest, err_move)
    return _result("massless_legs_statics", "1e-9 kg legs: forces -> statics (J^-1)^T F = W at "
                   "rest, and the platform's Newton-Euler wrench moving (Cu = Cs = 0)", design,
                   err, 1e-6, "N", 2 * n, at_rest_n=err_rest, moving_n=err_move)


def _check_drift(design: PlatformDesign, sizes: _Sizes) -> CheckResult:
    ref, _ = paper_reference_for(design)
    r1 = open_loop_drift(design, ref, horizons=sizes.drift_horizons)
    r2 = open_loop_drift(design, ref, horizons=sizes.drift_horizons[:1], mujoco_timestep=5e-4)
    j = 0  # the bounded short horizon (0.2 s)
    order = float(r1.position[j] / r2.position[0]) if r2.position[0] > 0 else math.nan
    passed = bool(r1.position[j] <= DRIFT_BOUND_POSITION_M
                  and r1.angle[j] <= DRIFT_BOUND_ANGLE_RAD)
    details = {
        "bound_position_mm": DRIFT_BOUND_POSITION_M * 1e3,
        "bound_angle_deg": math.degrees(DRIFT_BOUND_ANGLE_RAD),
        "mujoco_timestep_ratio_1ms_over_0.5ms_at_0.2s": order,
    }
    for h, p_, a_, r_ in zip(r1.horizons, r1.position, r1.angle, r1.reference_position,
                             strict=True):
        details[f"position_mm_at_{h:g}s"] = float(p_ * 1e3)
        details[f"angle_deg_at_{h:g}s"] = math.degrees(float(a_))
        details[f"model_vs_reference_mm_at_{h:g}s"] = float(r_ * 1e3)
    return _result("open_loop_drift_0.2s", "same force history open-loop on ModelPlant and "
                   "MujocoPlant: pose gap at 0.2 s (1 s reported in JSON)", design,
                   float(r1.position[j] * 1e3), DRIFT_BOUND_POSITION_M * 1e3, "mm",
                   int(round(r1.horizons[-1] / 1e-3)), passed=passed, **details)


def _drift_report_row(check: CheckResult) -> CheckResult:
    d = check.details
    key = [k for k in d if k.startswith("position_mm_at_") and not k.endswith("_0.2s")]
    if not key:
        return check
    h = key[-1].removeprefix("position_mm_at_")
    return CheckResult(name=f"open_loop_drift_{h}", description="pose gap of the open-loop "
                       f"comparison at {h} (report: open loop diverges by nature)",
                       design=check.design, value=float(d[key[-1]]), threshold=None, unit="mm",
                       samples=check.samples, passed=True,
                       details={"angle_deg": d.get(f"angle_deg_at_{h}")})


def _check_closure_pd(design: PlatformDesign, sizes: _Sizes) -> CheckResult:
    from .plants.mujoco import MujocoPlant

    ref, scale = paper_reference_for(design)
    plant = MujocoPlant(design)
    run = track_with_leg_pd(plant, ref, sizes.pd_duration)
    return _result("closure_pd_paper", "MuJoCo closure error along the paper trajectory under "
                   "a leg-space PD + feedforward", design, float(run.closure_error.max() * 1e6),
                   CLOSURE_LIMIT_M * 1e6, "um", run.times.size, amplitude_scale=scale,
                   duration_s=sizes.pd_duration,
                   max_leg_error_mm=float(np.abs(run.leg_error).max() * 1e3),
                   peak_force_n=float(np.abs(run.forces).max()))


def _check_end_stops(design: PlatformDesign, sizes: _Sizes) -> CheckResult:
    from .plants.mujoco import MujocoPlant

    plant = MujocoPlant(design)
    results = [end_stop_overrun(plant, leg, side, duration=sizes.stop_duration)
               for leg in range(6) for side in ("max", "min")]
    worst = max(r.overrun for r in results)
    return _result("end_stop_overrun", "each leg into each stop from 0.2 m/s at the force "
                   "limit: peak overrun", design, worst * 1e3, OVERRUN_LIMIT_M * 1e3, "mm",
                   len(results),
                   steady_overrun_mm=max(r.steady_overrun for r in results) * 1e3,
                   impact_speed_m_s=[r.impact_speed for r in results],
                   overrun_mm=[r.overrun * 1e3 for r in results],
                   max_closure_error_um=max(r.max_closure_error for r in results) * 1e6)


def run_validation(design: PlatformDesign | None = None, *, quick: bool = False,
                   progress: bool | None = None) -> ValidationReport:
    """Run every cross-validation check; see the module docstring.

    Parameters
    ----------
    design: the design under test (default :func:`~stewart.design.paper_design`).
        The inverse-dynamics checks also run on :func:`asymmetric_test_design`;
        the hand anchors always use the default geometry.
    quick: fewer samples and shorter runs (≈ 10× faster; same thresholds).
    progress: show a tqdm bar on stderr (default: when stderr is a terminal).
    """
    from tqdm import tqdm

    start = time.perf_counter()
    d = design if design is not None else paper_design()
    asym = asymmetric_test_design()
    sizes = _QUICK if quick else _FULL
    jobs: list[tuple[str, Callable[[], CheckResult]]] = [
        ("oracle_posing", lambda: _check_oracle_posing(d, sizes)),
        ("oracle_forward", lambda: _check_oracle_forward(d, sizes)),
        ("anchor_home_12.706N", _check_home_anchor),
        ("anchor_vertical_leg", _check_vertical_leg_anchor),
        ("anchor_leg_weight", _check_leg_weight_anchor),
        ("id_paper", lambda: _check_id_paper(d, sizes, "")),
        ("id_random", lambda: _check_id_random(d, sizes, "", 100)),
        ("id_paper_asym", lambda: _check_id_paper(asym, sizes, "_asym")),
        ("id_random_asym", lambda: _check_id_random(asym, sizes, "_asym", 200)),
        ("power_balance", lambda: _check_power_balance(d, sizes)),
        ("massless_legs_statics", lambda: _check_massless_legs(d, sizes)),
        ("open_loop_drift_0.2s", lambda: _check_drift(d, sizes)),
        ("closure_pd_paper", lambda: _check_closure_pd(d, sizes)),
        ("end_stop_overrun", lambda: _check_end_stops(d, sizes)),
    ]
    show = sys.stderr.isatty() if progress is None else progress
    checks: list[CheckResult] = []
    bar = tqdm(jobs, desc="validate", unit="check", disable=not show, file=sys.stderr)
    for name, job in bar:
        bar.set_postfix_str(name)
        try:
            res = job()
        except StewartError as exc:
            res = _result(name, "raised an error", d, math.nan, None, "", 0, passed=False,
                          error=f"{type(exc).__name__}: {exc}")
        checks.append(res)
        if res.name == "open_loop_drift_0.2s":
            checks.append(_drift_report_row(res))
    return ValidationReport(checks=tuple(checks), design=d.name, quick=quick,
                            elapsed=time.perf_counter() - start)


def write_report(report: ValidationReport, out_dir: str | Path) -> Path:
    """Write ``validation.json`` into ``out_dir`` (created) and return its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "validation.json"
    path.write_text(json.dumps(report.to_dict(), indent=2) + "\n", encoding="utf-8")
    return path

