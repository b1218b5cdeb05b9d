"""A third-party multibody model as the plant, run as it is.

:class:`ExternalPlant` steps an MJCF file the project did not write — the
paper's path from CAD to ADAMS — behind the same
:class:`~stewart.plants.base.Plant` interface as the generated MuJoCo plant,
so every controller, the supervisor and the loop run against it unchanged.
:func:`stewart.plants.importer.import_mjcf` measures the model first; the
plant then uses what it measured:

* leg forces go to each leg's actuator as ``ctrl = F / (sign · gear · gain)``
  (clipped to the design's force limit first); other actuators stay at 0;
* leg lengths are what the actuators' encoders read (home length + the
  slide's travel), leg rates the slide velocities; the applied forces are
  MuJoCo's ``actuator_force`` mapped back to the leg (what was applied, after
  the model's own clamping);
* the pose and twist are those of the platform body's frame {P} in the base
  frame {B} (the import's frames), read from the body's kinematics of the *new*
  state: each step runs ``mj_step2`` then ``mj_step1`` (the same work as
  ``mj_step``, in the order that leaves positions and velocities current);
  with RK4, which that split does not support, ``mj_step`` and then the
  kinematics and body velocities.

The model is not changed: its own integrator, timestep, solver, constraint
softness, contacts and friction are what the controller meets.  The one
exception is MuJoCo's auto-reset, disabled so that a divergence raises
:class:`~stewart.errors.PlantDivergenceError` (docs/plants.md) instead of
silently starting over.  Units: SI.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import kernel
from .._types import Array
from ..errors import DependencyError, InputError
from ..kernels import euler_into
from .base import (
    Measurement,
    MeasurementNoise,
    Plant,
    SeededNoise,
    check_forces,
    clip_into,
    whole_steps,
)
from .divergence import DivergenceMonitor
from .importer import ExternalModel, ImportedModel, import_mjcf
from .mjcf import MUJOCO_REQUIREMENT

try:
    import mujoco
except ImportError as _exc:  # pragma: no cover - exercised only without mujoco
    raise DependencyError(MUJOCO_REQUIREMENT) from _exc

__all__ = ["ExternalPlant"]

IntArray = NDArray[np.int64]

#: Integrators that ``mj_step1``/``mj_step2`` support (RK4 silently falls back to Euler).
_SPLIT_INTEGRATORS = (int(mujoco.mjtIntegrator.mjINT_EULER),
                      int(mujoco.mjtIntegrator.mjINT_IMPLICIT),
                      int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST))


@kernel
def _measure_kernel(qpos: Array, qvel: Array, qacc: Array, warnings: Array, xpos: Array,
                    xmat: Array, cvel: Array, subtree_com: Array, actuator_force: Array,
                    idx: IntArray, scal: Array, out: Array) -> int:
    """Divergence checks and the measurement of an external model, one call.

    ``idx`` = [platform body, its tree's root body, 6 slide qpos addresses, 6
    slide dof addresses, 6 actuator ids]; ``scal`` = [origin of {B} in the
    world (3), axes of {B} (9, row-major), home lengths (6), slide signs (6),
    home slide coordinates (6), leg force per actuator force (6)].  ``out``
    (5, 6): leg lengths, rates, applied forces, pose and twist of {P} in {B}.
    Returns 1 if a MuJoCo warning counter is nonzero, 2 if the state is
    non-finite, else 0 (:mod:`stewart.plants.divergence`).
    """
    for k in range(warnings.shape[0]):
        if warnings[k] != 0:
            return 1
    for arr in (qpos, qvel, qacc):
        for v in arr:
            if not math.isfinite(v):
                return 2
    b = idx[0]
    root = idx[1]
    lengths = out[0]
    rates = out[1]
    applied = out[2]
    pose = out[3]
    twist = out[4]
    # cvel is [ω; v at the tree root's subtree COM], world axes: v of the body origin
    wx, wy, wz = cvel[b, 0], cvel[b, 1], cvel[b, 2]
    rx = xpos[b, 0] - subtree_com[root, 0]
    ry = xpos[b, 1] - subtree_com[root, 1]
    rz = xpos[b, 2] - subtree_com[root, 2]
    v0 = cvel[b, 3] + wy * rz - wz * ry
    v1 = cvel[b, 4] + wz * rx - wx * rz
    v2 = cvel[b, 5] + wx * ry - wy * rx
    # in {B}: x = R_Bᵀ (x_w − p_B), R = R_Bᵀ R_w, v = R_Bᵀ v_w, ω = R_Bᵀ ω_w
    r = np.empty(9)
    for i in range(3):
        acc = 0.0
        for k in range(3):
            acc += scal[3 + 3 * k + i] * (xpos[b, k] - scal[k])
        pose[i] = acc
        twist[i] = scal[3 + i] * v0 + scal[6 + i] * v1 + scal[9 + i] * v2
        twist[3 + i] = scal[3 + i] * wx + scal[6 + i] * wy + scal[9 + i] * wz
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += scal[3 + 3 * k + i] * xmat[b, 3 * k + j]
            r[3 * i + j] = acc
    euler_into(r[0], r[3], r[6], r[4], r[5], r[7], r[8], pose)
    for i in range(6):
        sign = scal[18 + i]
        lengths[i] = scal[12 + i] + sign * (qpos[idx[2 + i]] - scal[24 + i])
        rates[i] = sign * qvel[idx[8 + i]]
        applied[i] = scal[30 + i] * actuator_force[idx[14 + i]]
    return 0


@kernel
def _apply_kernel(forces: Array, actuators: IntArray, per_ctrl: Array, ctrl: Array) -> None:
    """Leg forces [N] (already clipped) into the legs' actuators' ``ctrl``."""
    for i in range(6):
        ctrl[actuators[i]] = forces[i] / per_ctrl[i]


class ExternalPlant(Plant):
    """A third-party MJCF model behind the :class:`~stewart.plants.base.Plant` API.

    Parameters
    ----------
    model: an :class:`~stewart.plants.importer.ExternalModel`, a file path, or
        an already imported :class:`~stewart.plants.importer.ImportedModel`.
    noise: optional :class:`~stewart.plants.base.MeasurementNoise` on the
        measured leg lengths and rates (as the other plants).
    noise_seed: seed of that noise, integer ≥ 0.

    :attr:`design` is the measured design (what the controller should be
    built for unless you study a model error); :attr:`imported` holds the
    import report.  ``step(forces, dt)`` needs ``dt`` a multiple of the
    model's own timestep.
    """

    name = "external"

    def __init__(self, model: ExternalModel | ImportedModel | str | Path, *,
                 noise: MeasurementNoise | None = None, noise_seed: int = 0) -> None:
        imported = model if isinstance(model, ImportedModel) else import_mjcf(model)
        self.imported = imported
        self.design = imported.design
        self.kin = imported.kinematics
        self.model = imported.model
        self.data = mujoco.MjData(self.model)
        self._noise = SeededNoise(noise, noise_seed)
        self._limit = float(self.design.actuator.force)
        self._split = int(self.model.opt.integrator) in _SPLIT_INTEGRATORS
        self._monitor = DivergenceMonitor(self.data, self._platform_state)
        legs = self.kin.legs
        self._actuators = np.array([leg.actuator for leg in legs], dtype=np.int64)
        self._per_ctrl = np.array([leg.force_per_ctrl for leg in legs])
        self._forces = np.zeros(6)
        pb = self.kin.platform_body
        idx = np.r_[pb, int(self.model.body_rootid[pb]), self.kin.slide_qadr,
                    self.kin.slide_dadr, self._actuators].astype(np.int64)
        scal = np.r_[self.kin.p_base, self.kin.R_base.ravel(), self.kin.home_lengths,
                     self.kin.signs, self.kin.q_home,
                     [leg.force_per_actuator_force for leg in legs]].astype(np.float64)
        d = self.data
        self._kernel_args = (d.qpos, d.qvel, d.qacc, self._monitor.warnings, d.xpos, d.xmat,
                             d.cvel, d.subtree_com, d.actuator_force, idx, scal)
        self._apply_args = (self._actuators, self._per_ctrl, d.ctrl)
        self._time = 0.0
        self._dt_cache: float | None = None
        self._n_cache = 1
        self.reset()

    # ---------------------------------------------------------------- API

    @property
    def time(self) -> float:
        """Current simulation time [s]."""
        return self._time

    @property
    def timestep(self) -> float:
        """The model's own step [s]."""
        return float(self.model.opt.timestep)

    @property
    def noise(self) -> MeasurementNoise | None:
        """The measurement noise model (None: noise-free)."""
        return self._noise.noise

    @property
    def closure_error(self) -> float:
        """Largest position gap [m] of the closing equalities now."""
        m, d = self.model, self.data
        scratch = mujoco.MjData(m)
        scratch.qpos[:] = d.qpos
        mujoco.mj_fwdPosition(m, scratch)
        return self.kin.closure_gaps(scratch)[0]

    @property
    def joint_centre_lengths(self) -> Array:
        """Distances between each leg's two joint centres now [m], (6,) (what
        the design's inverse kinematics computes; the measurement is the encoder)."""
        scratch = mujoco.MjData(self.model)
        scratch.qpos[:] = self.data.qpos
        mujoco.mj_kinematics(self.model, scratch)
        return self.kin.centre_lengths(scratch)

    def describe(self) -> dict[str, Any]:
        """The model file, its sha256 and the import's headline figures (for run metadata)."""
        rep = self.imported.report
        return {"path": rep.path, "sha256": rep.sha256, "ideal_ups": rep.ideal,
                "timestep_s": self.timestep, "integrator": rep.model["integrator"]}

    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        """Put the model at ``pose`` [m, rad] (default: the model's own home)
        with ``twist`` [m/s, rad/s] (default rest), time 0, and measure.

        Other poses are found by closing the loops numerically from home
        (:meth:`~stewart.plants.external_model.ExternalKinematics.solve_qpos`);
        idle motions start at rest.  Raises UnreachablePoseError if a leg
        would leave the stroke, ConvergenceError if the pose cannot be reached.
        """
        kin, m, d = self.kin, self.model, self.data
        qpos: Array
        if pose is None:
            qpos = kin.home_qpos
        else:
            p = np.asarray(pose, dtype=np.float64)
            if p.shape != (6,) or not np.all(np.isfinite(p)):
                raise InputError(f"pose must be six finite numbers [m, rad], got {pose!r}")
            qpos = kin.solve_qpos(p)
            kin.check_stroke(qpos, self.design.stroke)
        qvel = kin.solve_qvel(qpos, None if twist is None else np.asarray(twist, float))
        mujoco.mj_resetData(m, d)  # time, warnings, ctrl, applied forces
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(m, d)
        self._forces[:] = 0.0
        self._noise.restart()
        self._monitor.clear()
        self._time = float(d.time)
        return self._measure(self._time)

    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        """Apply leg forces [N] (validated, clipped to ±the design's force limit)
        for ``dt`` [s] (a multiple of the model's timestep) and measure."""
        monitor = self._monitor
        monitor.require_healthy()
        t0 = self._time
        if dt == self._dt_cache:
            n = self._n_cache
        else:
            n = self._substeps(dt)
            self._dt_cache, self._n_cache = dt, n
        if not (type(forces) is np.ndarray and forces.shape == (6,)
                and forces.dtype == np.float64 and clip_into(forces, self._limit, self._forces)):
            self._forces[:] = check_forces(forces, self._limit, t0)
        _apply_kernel(self._forces, *self._apply_args)
        m, d = self.model, self.data
        for k in range(n):
            if self._split:
                # step1 of this state ran at the end of the previous step (or in reset)
                mujoco.mj_step2(m, d)
                mujoco.mj_step1(m, d)
            else:
                mujoco.mj_step(m, d)
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                mujoco.mj_comVel(m, d)
            if k < n - 1:
                monitor.check_warnings(t0)
        t1 = d.time
        monitor.check_clock(t0, t1)
        self._time = t1
        return self._measure(t0)

    def check_step(self, dt: float) -> None:
        """``dt`` [s] must be a whole number of the model's timesteps (InputError)."""
        self._substeps(dt)

    # ---------------------------------------------------------------- internals

    def _substeps(self, dt: float) -> int:
        ts = self.timestep
        return whole_steps(dt, ts, "the model's timestep",
                           f" (choose a control rate that divides {1.0 / ts:g} Hz)")

    def _platform_state(self) -> tuple[Array, Array, Array, Array]:
        d = self.data
        x = self.kin.pose(d)[:3]
        quat = np.array(d.xquat[self.kin.platform_body])
        return x, quat, self.kin.encoder_lengths(np.asarray(d.qpos)), self._forces.copy()

    def _measure(self, t0: float) -> Measurement:
        out = np.empty((5, 6))
        status = _measure_kernel(*self._kernel_args, out)
        if status:
            self._monitor.check_status(status, t0)
        if self._noise.active:
            self._noise.add(out[0], out[1])
        return Measurement(time=self._time, leg_lengths=out[0], leg_rates=out[1],
                           actuator_forces=out[2], pose=out[3], twist=out[4])
