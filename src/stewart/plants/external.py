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
from . import mjcall
from .base import Measurement, MeasurementNoise, SeededNoise, whole_steps
from .divergence import DivergenceMonitor
from .importer import ExternalModel, ImportedModel, import_mjcf
from .mjcf import MUJOCO_REQUIREMENT
from .mjstep import STATUS_FORCES_NOT_FINITE, SteppedMujocoPlant, data_buffer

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


#: Slots of the measurement kernel's ``idx`` (offsets into the mjData buffer view,
#: then model indices).
_OFF_QPOS, _N_Q, _OFF_QVEL, _N_V, _OFF_QACC, _OFF_XPOS, _OFF_XMAT, _OFF_CVEL, _OFF_SUBCOM, \
    _OFF_AFRC, _BODY, _ROOT = range(12)
_SLIDE_Q, _SLIDE_D, _ACT = 12, 18, 24

#: The mjData arrays the measurement reads, seen through one buffer view.
_BUFFER_ARRAYS = ("qpos", "qvel", "qacc", "xpos", "xmat", "cvel", "subtree_com",
                  "actuator_force")


@kernel
def _rot(scal: Array, buf: Array, pm: int, i: int, j: int) -> float:
    """Entry (i, j) of R_Bᵀ R_w: {B}'s axes in ``scal[3:12]``, the body's
    ``xmat`` at ``buf[pm:pm + 9]`` (row-major)."""
    acc = 0.0
    for k in range(3):
        acc += scal[3 + 3 * k + i] * buf[pm + 3 * k + j]
    return acc


@kernel
def _measure_kernel(buf: Array, warnings: Array, idx: IntArray, scal: Array,
                    out: Array) -> int:
    """Divergence checks and the measurement of an external model, one call.

    ``buf`` is one view over the mjData arrays of ``_BUFFER_ARRAYS``
    (:func:`~stewart.plants.mjstep.data_buffer`); ``idx`` = [their offsets and
    sizes (the ``_OFF_*``/``_N_*`` slots), platform body, its tree's root body, 6
    slide qpos addresses, 6 slide dof addresses, 6 actuator ids]; ``scal`` =
    [origin of {B} in the world (3), axes of {B} (9, row-major), home lengths
    (6), slide signs (6), home slide coordinates (6), leg force per actuator
    force (6)].  ``out`` (5, 6): leg lengths, rates, applied forces, pose and
    twist of {P} in {B}.  Returns 1 if a MuJoCo warning counter is nonzero, 2
    if the state is non-finite, else 0 (:mod:`stewart.plants.divergence`).
    """
    for k in range(warnings.shape[0]):
        if warnings[k] != 0:
            return 1
    oq, ov, oa = idx[_OFF_QPOS], idx[_OFF_QVEL], idx[_OFF_QACC]
    for k in range(idx[_N_Q]):
        if not math.isfinite(buf[oq + k]):
            return 2
    for k in range(idx[_N_V]):
        if not (math.isfinite(buf[ov + k]) and math.isfinite(buf[oa + k])):
            return 2
    b = idx[_BODY]
    root = idx[_ROOT]
    px = idx[_OFF_XPOS] + 3 * b
    pm = idx[_OFF_XMAT] + 9 * b
    pc = idx[_OFF_CVEL] + 6 * b
    ps = idx[_OFF_SUBCOM] + 3 * root
    lengths = out[0]
    rates = out[1]
    applied = out[2]
    pose = out[3]
    twist = out[4]
    # cvel is [ω; v at the tree root's subtree COM], world axes: v of the body origin
    wx, wy, wz = buf[pc], buf[pc + 1], buf[pc + 2]
    rx = buf[px] - buf[ps]
    ry = buf[px + 1] - buf[ps + 1]
    rz = buf[px + 2] - buf[ps + 2]
    v0 = buf[pc + 3] + wy * rz - wz * ry
    v1 = buf[pc + 4] + wz * rx - wx * rz
    v2 = buf[pc + 5] + wx * ry - wy * rx
    # in {B}: x = R_Bᵀ (x_w − p_B), R = R_Bᵀ R_w, v = R_Bᵀ v_w, ω = R_Bᵀ ω_w
    for i in range(3):
        acc = 0.0
        for k in range(3):
            acc += scal[3 + 3 * k + i] * (buf[px + k] - scal[k])
        pose[i] = acc
        twist[i] = scal[3 + i] * v0 + scal[6 + i] * v1 + scal[9 + i] * v2
        twist[3 + i] = scal[3 + i] * wx + scal[6 + i] * wy + scal[9 + i] * wz
    euler_into(_rot(scal, buf, pm, 0, 0), _rot(scal, buf, pm, 1, 0),
               _rot(scal, buf, pm, 2, 0), _rot(scal, buf, pm, 1, 1),
               _rot(scal, buf, pm, 1, 2), _rot(scal, buf, pm, 2, 1),
               _rot(scal, buf, pm, 2, 2), pose)
    af = idx[_OFF_AFRC]
    for i in range(6):
        sign = scal[18 + i]
        lengths[i] = scal[12 + i] + sign * (buf[oq + idx[_SLIDE_Q + i]] - scal[24 + i])
        rates[i] = sign * buf[ov + idx[_SLIDE_D + i]]
        applied[i] = scal[30 + i] * buf[af + idx[_ACT + i]]
    return 0


@kernel
def _command_kernel(forces: Array, limit: float, actuators: IntArray, per_ctrl: Array,
                    clipped: Array, ctrl: Array) -> bool:
    """If all ``forces`` [N] are finite: clip them to ±``limit`` into
    ``clipped`` and write ``ctrl = F / per_ctrl`` of the legs' actuators
    (True); else write nothing (False)."""
    for i in range(6):
        if not math.isfinite(forces[i]):
            return False
    for i in range(6):
        f = min(max(forces[i], -limit), limit)
        clipped[i] = f
        ctrl[actuators[i]] = f / per_ctrl[i]
    return True


@kernel
def _apply_kernel(forces: Array, actuators: IntArray, per_ctrl: Array, ctrl: Array) -> None:
    """Leg forces [N] (already clipped) into the legs' actuators' ``ctrl``."""
    for i in range(6):
        ctrl[actuators[i]] = forces[i] / per_ctrl[i]


@kernel
def _step_kernel(model: int, data: int, split: bool, limit: float, actuators: IntArray,
                 per_ctrl: Array, clipped: Array, ctrl: Array, buf: Array, warnings: Array,
                 idx: IntArray, scal: Array, forces: Array, n: int, out: Array) -> int:
    """One whole step in one compiled call (``SteppedMujocoPlant._compiled_kernel``):
    :func:`_command_kernel`, then ``n`` model steps exactly as
    ``ExternalPlant._advance`` runs them (``mj_step2`` → ``mj_step1``, or
    ``mj_step`` and the kinematics), the warning check between them, and
    :func:`_measure_kernel`: the same operations in the same order, so the
    results are bitwise those of the path through the bindings."""
    if not _command_kernel(forces, limit, actuators, per_ctrl, clipped, ctrl):
        return STATUS_FORCES_NOT_FINITE
    for k in range(n):
        if k:
            for w in range(warnings.shape[0]):
                if warnings[w] != 0:
                    return 1
        if split:
            mjcall.mj_step2(model, data)
            mjcall.mj_step1(model, data)
        else:
            mjcall.mj_step(model, data)
            mjcall.mj_kinematics(model, data)
            mjcall.mj_comPos(model, data)
            mjcall.mj_comVel(model, data)
    return _measure_kernel(buf, warnings, idx, scal, out)


class ExternalPlant(SteppedMujocoPlant):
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
                 noise: MeasurementNoise | None = None, noise_seed: int = 0,
                 compiled: bool = True) -> None:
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
        m, d = self.model, self.data
        # everything the kernels read, bound once: one view of the mjData arrays,
        # the index and scale arrays (no lookups or allocations per step)
        self._buf, off = data_buffer(d, _BUFFER_ARRAYS)
        pb = self.kin.platform_body
        idx = np.r_[off["qpos"], m.nq, off["qvel"], m.nv, off["qacc"], off["xpos"],
                    off["xmat"], off["cvel"], off["subtree_com"], off["actuator_force"],
                    pb, int(m.body_rootid[pb]), self.kin.slide_qadr, self.kin.slide_dadr,
                    self._actuators].astype(np.int64)
        scal = np.r_[self.kin.p_base, self.kin.R_base.ravel(), self.kin.home_lengths,
                     self.kin.signs, self.kin.q_home,
                     [leg.force_per_actuator_force for leg in legs]].astype(np.float64)
        self._kernel_args = (self._buf, self._monitor.warnings, idx, scal)
        self._command_args = (self._actuators, self._per_ctrl, self._forces, d.ctrl)
        self._apply_args = (self._actuators, self._per_ctrl, d.ctrl)
        self._start_clock(compiled)
        if self._compiled:
            self._compiled_kernel = _step_kernel
            self._step_args = (*self._addresses, self._split, self._limit,
                               *self._command_args, *self._kernel_args)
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

    # ---------------------------------------------------------------- internals

    def _substeps(self, dt: float) -> int:
        ts = self.timestep
        return whole_steps(dt, ts, "the model's timestep",
                           f" (choose a control rate that divides {1.0 / ts:g} Hz)")

    def _command(self, forces: Array) -> bool:
        return bool(_command_kernel(forces, self._limit, *self._command_args))

    def _command_checked(self, forces: Array) -> None:
        self._forces[:] = forces
        _apply_kernel(self._forces, *self._apply_args)

    def _advance(self, n: int, t0: float) -> None:
        m, d = self.model, self.data
        if self._split:
            step1, step2 = mujoco.mj_step1, mujoco.mj_step2
            # step1 of this state ran at the end of the previous step (or in reset)
            step2(m, d)
            step1(m, d)
            for _ in range(n - 1):
                self._monitor.check_warnings(t0)
                step2(m, d)
                step1(m, d)
        else:
            for k in range(n):
                if k:
                    self._monitor.check_warnings(t0)
                mujoco.mj_step(m, d)
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                mujoco.mj_comVel(m, d)

    def _platform_state(self) -> tuple[Array, Array, Array, Array]:
        d = self.data
        x = self.kin.pose(d)[:3]
        quat = np.array(d.xquat[self.kin.platform_body])
        return x, quat, self.kin.encoder_lengths(np.asarray(d.qpos)), self._forces.copy()

    def _measure_into(self, out: Array) -> int:
        return int(_measure_kernel(*self._kernel_args, out))


