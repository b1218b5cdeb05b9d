"""The independent multibody plant: a MuJoCo model generated from any design.

This is the project's stand-in for the paper's ADAMS model (§II-D): a
multibody simulation that shares *no* dynamics code with
:mod:`stewart.dynamics`.  What it shares is only the geometry and the mass
properties of the :class:`~stewart.design.PlatformDesign` (docs/plants.md
has the full story and the pitfalls).

The work is split in three modules; this one holds the plant and re-exports
the public names of the other two, so ``stewart.plants.mujoco`` stays the
one import for users:

* :mod:`stewart.plants.mjcf`: the MJCF text of a design (:func:`build_mjcf`,
  :class:`ConstraintSettings`);
* :mod:`stewart.plants.mujoco_model`: the compiled model (:class:`MujocoModel`,
  :func:`compile_model`), posing it at platform states (:func:`joint_state`)
  and the rigid inverse dynamics oracle (:func:`rigid_inverse_dynamics`);
* :mod:`stewart.plants.divergence`: telling that the simulation went invalid;
* here: :class:`MujocoPlant`, the :class:`~stewart.plants.base.Plant`.  It
  applies the platform-joint friction ``Cs`` as a passive torque each step.

Units: SI throughout ([m], [rad], [kg], [N], [s]).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import kernel
from .._types import Array
from ..design import PlatformDesign
from ..errors import DependencyError
from ..kernels import euler_into
from . import mjcall
from .base import Measurement, MeasurementNoise, SeededNoise, clip_into, whole_steps
from .divergence import DivergenceMonitor
from .mjcf import MUJOCO_REQUIREMENT, BaseJoint, ConstraintSettings, build_mjcf
from .mjstep import STATUS_FORCES_NOT_FINITE, SteppedMujocoPlant, data_buffer
from .mujoco_model import (
    JointState,
    MujocoModel,
    compile_model,
    export_mjcf,
    forward_twist_dot,
    joint_state,
    rigid_inverse_dynamics,
)

try:
    import mujoco
except ImportError as _exc:  # pragma: no cover - exercised only without mujoco
    raise DependencyError(MUJOCO_REQUIREMENT) from _exc

__all__ = [
    "BaseJoint",
    "ConstraintSettings",
    "MujocoModel",
    "MujocoPlant",
    "JointState",
    "build_mjcf",
    "compile_model",
    "export_mjcf",
    "joint_state",
    "rigid_inverse_dynamics",
    "forward_twist_dot",
]

IntArray = NDArray[np.int64]


@kernel
def _measure_kernel(qpos: Array, qvel: Array, qacc: Array, warnings: Array,
                    actuator_force: Array, idx: IntArray, home: Array, out: Array) -> int:
    """Divergence checks and the measurement in one compiled call.

    ``idx`` = [free-joint qpos address, free-joint dof address, 6 slide qpos
    addresses, 6 slide dof addresses]; ``out`` (5, 6) receives the rows leg
    lengths (home length + slide offset = distance of the leg's two joint
    centres), leg rates, applied actuator forces, pose and twist (ω rotated
    from the free joint's body frame to the base frame).  Returns
    ``STATUS_WARNED`` (1) if a MuJoCo warning counter is nonzero,
    ``STATUS_NON_FINITE`` (2) if qpos, qvel or qacc is non-finite, else
    ``STATUS_OK`` (0) (:mod:`stewart.plants.divergence` reads them).  One
    call with few arguments because the plant's whole overhead budget above a
    bare ``mj_step`` is a few µs and each numpy call costs ≈ 1 µs.
    """
    fq = idx[0]
    fd = idx[1]
    lengths = out[0]
    rates = out[1]
    applied = out[2]
    pose = out[3]
    twist = out[4]
    for k in range(warnings.shape[0]):
        if warnings[k] != 0:
            return 1
    for arr in (qpos, qvel, qacc):
        for v in arr:
            if not math.isfinite(v):
                return 2
    w, x, y, z = qpos[fq + 3], qpos[fq + 4], qpos[fq + 5], qpos[fq + 6]
    s = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * s, x * s, y * s, z * s
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r01 = 2.0 * (x * y - w * z)
    r02 = 2.0 * (x * z + w * y)
    r10 = 2.0 * (x * y + w * z)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    r12 = 2.0 * (y * z - w * x)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    for a in range(3):
        pose[a] = qpos[fq + a]
        twist[a] = qvel[fd + a]
    euler_into(r00, r10, r20, r11, r12, r21, r22, pose)
    wx, wy, wz = qvel[fd + 3], qvel[fd + 4], qvel[fd + 5]
    twist[3] = r00 * wx + r01 * wy + r02 * wz
    twist[4] = r10 * wx + r11 * wy + r12 * wz
    twist[5] = r20 * wx + r21 * wy + r22 * wz
    for i in range(6):
        lengths[i] = home[i] + qpos[idx[2 + i]]
        rates[i] = qvel[idx[8 + i]]
        applied[i] = actuator_force[i]
    return 0


@kernel
def _cs_torque_kernel(cvel: Array, upper: IntArray, platform: int, cs: float,
                      xfrc: Array) -> None:
    """Platform-joint friction as body torques (world axes) into xfrc_applied."""
    for c in range(3):
        xfrc[platform, 3 + c] = 0.0
    for i in range(upper.shape[0]):
        b = upper[i]
        for c in range(3):
            rel = cvel[b, c] - cvel[platform, c]
            xfrc[b, 3 + c] = -cs * rel
            xfrc[platform, 3 + c] += cs * rel


#: The mjData arrays one compiled step reads and writes, seen through one
#: buffer view (:func:`~stewart.plants.mjstep.data_buffer`).
_STEP_ARRAYS = ("qpos", "qvel", "qacc", "ctrl", "cvel", "xfrc_applied", "actuator_force")
#: Slots of the compiled step's ``ints``: the model and data pointers, the
#: platform body, sizes, the buffer offsets of ``_STEP_ARRAYS``, then the six
#: upper-leg bodies and the measurement kernel's ``idx`` (14).
_I_MODEL, _I_DATA, _I_PLATFORM, _I_NBODY, _I_NQ, _I_NV, _I_NU = range(7)
_I_OFFSETS = 7
_I_UPPER = _I_OFFSETS + len(_STEP_ARRAYS)
_I_IDX = _I_UPPER + 6


@kernel
def plant_step_kernel(ints: IntArray, floats: Array, buf: Array, warnings: Array,
                 forces: Array, n: int, out: Array) -> int:
    """One whole plant step in one compiled call (``SteppedMujocoPlant._compiled_kernel``):
    the same operations, in the same order, as the path through the bindings
    (:func:`~stewart.plants.base.clip_into`, ``n`` × [``mj_step1`` →
    :func:`_cs_torque_kernel` → ``mj_step2``] or ``mj_step``, the warning check
    between substeps, :func:`_measure_kernel`), so the results are bitwise equal.

    Few arguments because each costs the call ≈ 0.1 µs to type: ``ints`` (the
    ``_I_*`` slots), ``floats`` = [Cs, force limit, home lengths (6)], ``buf``
    the view of ``_STEP_ARRAYS``, ``warnings`` MuJoCo's warning counters."""
    model, data = ints[_I_MODEL], ints[_I_DATA]
    nbody, nq, nv, nu = ints[_I_NBODY], ints[_I_NQ], ints[_I_NV], ints[_I_NU]
    o = ints[_I_OFFSETS:_I_UPPER]
    qpos = buf[o[0]:o[0] + nq]
    qvel = buf[o[1]:o[1] + nv]
    qacc = buf[o[2]:o[2] + nv]
    ctrl = buf[o[3]:o[3] + nu]
    cvel = buf[o[4]:o[4] + 6 * nbody].reshape((nbody, 6))
    xfrc = buf[o[5]:o[5] + 6 * nbody].reshape((nbody, 6))
    actuator_force = buf[o[6]:o[6] + nu]
    cs, limit = floats[0], floats[1]
    for i in range(6):
        if not math.isfinite(forces[i]):
            return STATUS_FORCES_NOT_FINITE
    for i in range(6):
        ctrl[i] = min(max(forces[i], -limit), limit)
    for k in range(n):
        if k:
            for w in range(warnings.shape[0]):
                if warnings[w] != 0:
                    return 1
        if cs > 0.0:
            mjcall.mj_step1(model, data)
            _cs_torque_kernel(cvel, ints[_I_UPPER:_I_IDX], ints[_I_PLATFORM], cs, xfrc)
            mjcall.mj_step2(model, data)
        else:
            mjcall.mj_step(model, data)
    return _measure_kernel(qpos, qvel, qacc, warnings, actuator_force, ints[_I_IDX:],
                           floats[2:8], out)


class MujocoPlant(SteppedMujocoPlant):
    """The MuJoCo multibody plant behind the :class:`~stewart.plants.base.Plant` API.

    Parameters
    ----------
    design: the platform.
    base_joint: ``"universal"`` (default) or ``"spherical"``.
    timestep: MuJoCo step [s]; ``step(forces, dt)`` needs ``dt`` a multiple.
    constraints: closure/limit stiffness (:class:`ConstraintSettings`).
    noise: optional :class:`~stewart.plants.base.MeasurementNoise` (the same
        type as the analytic plant's): Gaussian noise on the measured leg
        lengths and rates, from ``numpy.random.default_rng(noise_seed)``
        restarted at every :meth:`reset`, so equal seeds give equal runs (and
        the same draws as :class:`~stewart.plants.model.ModelPlant`).
    noise_seed: seed of that generator, integer ≥ 0.

    Each MuJoCo step applies the platform-joint friction ``Cs`` as passive
    torques computed from the velocities at the start of the step
    (``mj_step1`` → torques into ``xfrc_applied`` → ``mj_step2``); joint
    damping ``Cp``/``Cu`` is MuJoCo's own (implicit).  After every step the
    warning counters, the finiteness of ``qpos/qvel/qacc`` and the clock are
    checked (:class:`~stewart.plants.divergence.DivergenceMonitor`); any
    failure raises :class:`~stewart.errors.PlantDivergenceError` with the time
    and the state, and the plant refuses to step until reset.
    """

    name = "mujoco"

    def __init__(self, design: PlatformDesign, *, base_joint: BaseJoint = "universal",
                 timestep: float = 1e-3, constraints: ConstraintSettings | None = None,
                 noise: MeasurementNoise | None = None, noise_seed: int = 0,
                 compiled: bool = True) -> None:
        self.design = design
        self.mj = compile_model(design, base_joint=base_joint, timestep=timestep,
                                constraints=constraints)
        self.model = self.mj.model
        # A data of its own: the MujocoModel's scratch data is for posing/oracles.
        self.data = mujoco.MjData(self.model)
        self._noise = SeededNoise(noise, noise_seed)
        self._limit = float(design.actuator.force)
        self._cs = float(design.friction.platform_joint)
        self._home = np.ascontiguousarray(design.home_lengths, dtype=np.float64)
        self._monitor = DivergenceMonitor(self.data, self._platform_state)
        self._start_clock(compiled)
        # Views and buffers used by every step (no allocation per step).
        self._ctrl = self.data.ctrl
        self._cvel = self.data.cvel
        self._xfrc = self.data.xfrc_applied
        self._upper = self.mj.upper_bodies
        self._pbody = self.mj.platform_body
        idx = np.r_[self.mj.free_qadr, self.mj.free_dadr, self.mj.slide_qadr,
                    self.mj.slide_dadr].astype(np.int64)
        # Everything the measurement kernel reads, bound once (views into mjData).
        self._kernel_args = (self.data.qpos, self.data.qvel, self.data.qacc,
                             self._monitor.warnings, self.data.actuator_force, idx, self._home)
        if self._compiled:
            m = self.model
            buf, off = data_buffer(self.data, _STEP_ARRAYS)
            ints = np.r_[self._addresses, self._pbody, m.nbody, m.nq, m.nv, m.nu,
                         [off[a] for a in _STEP_ARRAYS], self._upper, idx].astype(np.int64)
            floats = np.r_[self._cs, self._limit, self._home].astype(np.float64)
            self._compiled_kernel = plant_step_kernel
            self._step_args = (ints, floats, buf, self._monitor.warnings)
        self.reset()

    # ---------------------------------------------------------------- API

    @property
    def time(self) -> float:
        """Current simulation time [s]."""
        return self._time

    @property
    def noise(self) -> MeasurementNoise | None:
        """The measurement noise model (None: noise-free)."""
        return self._noise.noise

    @property
    def noise_seed(self) -> int:
        """Seed of the noise generator."""
        return self._noise.seed

    @property
    def base_joint(self) -> BaseJoint:
        """The base joint kind of the model."""
        return self.mj.base_joint

    @property
    def timestep(self) -> float:
        """MuJoCo step [s]."""
        return self.mj.timestep

    @property
    def closure_error(self) -> float:
        """Max distance [m] between each leg tip and its platform joint now."""
        return self.mj.closure_error(self.data)

    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        """Pose the model at ``pose`` [m, rad] (default home) with ``twist``
        [m/s, rad/s] (default rest), time 0, closure exact, and measure.

        Raises UnreachablePoseError if a leg length is outside the stroke.
        """
        p = self.design.home_pose if pose is None else pose
        # clears time, warnings, ctrl, xfrc_applied
        self.mj.pose_data(self.data, p, twist)
        mujoco.mj_forward(self.model, self.data)
        self._noise.restart()
        self._monitor.clear()
        self._time = float(self.data.time)
        return self._measure(self._time)

    # ---------------------------------------------------------------- internals

    def _platform_state(self) -> tuple[Array, Array, Array, Array]:
        """Position [m], quaternion, leg lengths [m] and commanded forces [N]
        of the state in ``data`` (from qpos: what a divergence message names)."""
        q = np.asarray(self.data.qpos)
        fq = self.mj.free_qadr
        return (q[fq:fq + 3], q[fq + 3:fq + 7], self._home + q[self.mj.slide_qadr],
                np.asarray(self.data.ctrl))

    def _substeps(self, dt: float) -> int:
        return whole_steps(dt, self.mj.timestep, "the MuJoCo timestep")

    def _command(self, forces: Array) -> bool:
        # the motors have gear 1 and are the legs in order: ctrl is the leg force
        return bool(clip_into(forces, self._limit, self._ctrl))

    def _command_checked(self, forces: Array) -> None:
        self._ctrl[:] = forces

    def _advance(self, n: int, t0: float) -> None:
        m, d = self.model, self.data
        for k in range(n):
            if k:  # the last substep is checked by the measurement kernel
                self._monitor.check_warnings(t0)
            if self._cs > 0.0:
                mujoco.mj_step1(m, d)
                _cs_torque_kernel(self._cvel, self._upper, self._pbody, self._cs, self._xfrc)
                mujoco.mj_step2(m, d)
            else:
                mujoco.mj_step(m, d)

    def _measure_into(self, out: Array) -> int:
        return int(_measure_kernel(*self._kernel_args, out))


