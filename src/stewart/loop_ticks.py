"""The unsupervised batch run's ticks, in compiled chunks.

The Python tick of :func:`stewart.loop.run_closed_loop` is already a few
calls (reference row, controller kernel, logs, the plant's one compiled
step), but on the slower machines of our kind those calls cost as much as
the MuJoCo step itself (docs/performance.md).  When a run's every tick is
fixed in advance — a precomputed reference, no supervisor, no observers, no
real-time pacing, the generated MuJoCo plant stepping compiled, a controller
of the adaptive-PID family whose feedforward does not depend on the tick —
:class:`CompiledTicks` runs the ticks a chunk at a time in one numba call.

The chunk kernel calls the very kernels the Python tick calls, with the same
arguments in the same order (the controller's
:func:`~stewart.control.adaptive.adaptive_pid_kernel`, the plant's
:func:`~stewart.plants.mujoco.plant_step_kernel`), fills the same log rows,
and applies latency, measurement noise and the disturbance as the Python tick
does, so a run's results are bitwise equal either way (tests/test_loop_ticks.py).
A failing tick stops the chunk before it is counted and the error raised is
the one the Python tick raises (the controller's non-finite force, the plant's
divergence, built by their own code).  Every other run uses the Python tick.
docs/architecture.md, "The data path of one run", has the whole picture.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ._jit import kernel
from ._types import Array
from .control.adaptive import PaperAdaptivePID, adaptive_pid_kernel
from .plants.base import whole_steps
from .plants.mujoco import MujocoPlant, plant_step_kernel

__all__ = ["CompiledTicks"]

IntArray = NDArray[np.int64]

#: The chunk's outcome in ``ints`` slot 2 besides the plant's own statuses:
#: all ticks done, or the controller's force was non-finite.
_DONE, _CONTROLLER_NON_FINITE = 0, -1
#: Slots of the chunk's carried state: ``ints`` = [tick reached, log rows,
#: outcome, oldest slot of the latency ring, ring filled]; ``floats`` =
#: [plant time, start time of the last (or failing) model step].
_K, _ROWS, _OUTCOME, _HEAD, _FILLED = range(5)
_TP, _TSTEP = range(2)


@kernel
def _ticks_kernel(k1: int, t0: float, dt: float, every: int, substeps: int, n_sub: int,
                  timestep: float, ints: IntArray, floats: Array,
                  ref_len: Array, ref_rate: Array, noise_len: Array, noise_rate: Array,
                  dist: Array, ring: Array,
                  ff: Array, gains: Array, integ: Array, k_ref: Array, xi: Array,
                  k_box: Array, par: Array, u: Array,
                  log_t: Array, log_pose: Array, log_twist: Array, log_len: Array,
                  log_rate: Array, log_cmd: Array, log_app: Array, log_gains: Array,
                  log_integ: Array,
                  p_ints: IntArray, p_floats: Array, p_buf: Array, p_warn: Array,
                  meas: Array, step_out: Array, ctrl_meas: Array, u_total: Array) -> None:
    """Ticks ``ints[_K]`` … ``k1 − 1`` of ``stewart.loop._Run._tick``, unsupervised.

    ``meas`` (5, 6) is the plant's current measurement (lengths, rates,
    applied forces, pose, twist), updated in place; ``ring`` (L+1, 2, 6) the
    measurements the controller has not seen yet (latency L ticks; empty
    when 0); ``noise_len``/``noise_rate``/``dist`` have zero rows when off.
    """
    lat = ring.shape[0] - 1
    rows = ints[_ROWS]
    tp = floats[_TP]
    has_noise = noise_len.shape[0] > 0
    has_dist = dist.shape[0] > 0
    for k in range(ints[_K], k1):
        t = t0 + k * dt
        # what the controller sees: the delayed measurement, plus noise
        src = meas
        if lat > 0:
            head = ints[_HEAD]
            if ints[_FILLED] == 0:
                for j in range(lat + 1):
                    ring[j, 0, :] = meas[0]
                    ring[j, 1, :] = meas[1]
                ints[_FILLED] = 1
            else:
                ring[head, 0, :] = meas[0]
                ring[head, 1, :] = meas[1]
                head = (head + 1) % (lat + 1)
                ints[_HEAD] = head
            src = ring[head]
        for i in range(6):
            if has_noise:
                ctrl_meas[0, i] = src[0, i] + noise_len[k, i]
                ctrl_meas[1, i] = src[1, i] + noise_rate[k, i]
            else:
                ctrl_meas[0, i] = src[0, i]
                ctrl_meas[1, i] = src[1, i]
        if not adaptive_pid_kernel(ctrl_meas[0], ctrl_meas[1], ref_len[k], ref_rate[k], ff,
                                   gains, integ, k_ref, xi, k_box, par, u):
            ints[_K], ints[_ROWS], ints[_OUTCOME] = k, rows, _CONTROLLER_NON_FINITE
            floats[_TP] = tp
            return
        logged = k % every == 0
        if logged:
            log_t[rows] = t
            for i in range(6):
                log_pose[rows, i] = meas[3, i]
                log_twist[rows, i] = meas[4, i]
                log_len[rows, i] = meas[0, i]
                log_rate[rows, i] = meas[1, i]
                log_cmd[rows, i] = u[i]
                log_integ[rows, i] = integ[i]
            for j in range(gains.size):
                log_gains[rows, j] = gains.flat[j]
        for i in range(6):
            u_total[i] = u[i] + dist[k, i] if has_dist else u[i]
        for _ in range(substeps):
            floats[_TSTEP] = tp
            status = plant_step_kernel(p_ints, p_floats, p_buf, p_warn, u_total, n_sub,
                                       step_out)
            if status != 0:
                ints[_K], ints[_ROWS], ints[_OUTCOME] = k, rows, status
                floats[_TP] = tp
                return
            for _s in range(n_sub):
                tp = tp + timestep  # as MuJoCo advances its clock
            meas[:, :] = step_out
        if logged:
            for i in range(6):
                log_app[rows, i] = meas[2, i]
            rows += 1
    ints[_K], ints[_ROWS], ints[_OUTCOME] = k1, rows, _DONE
    floats[_TP] = tp


class CompiledTicks:
    """A run's ticks in compiled chunks (see the module doc); build with
    :meth:`for_run`, which returns None for a run that needs the Python tick."""

    def __init__(self, plant: MujocoPlant, ctrl: PaperAdaptivePID, logs: Any,
                 config: Any, ref_len: Array, ref_rate: Array, noise_len: Array | None,
                 noise_rate: Array | None, dist: Array | None, t0: float,
                 meas: Any, controller_state: tuple[Array, ...],
                 step: tuple[Any, tuple[Any, ...]]) -> None:
        self.plant, self.ctrl = plant, ctrl
        self._consts = (config.dt, config.log_every, config.substeps,
                        whole_steps(config.dt / config.substeps, plant.timestep,
                                    "the MuJoCo timestep"), plant.timestep)
        self.t0 = t0
        self._ints = np.zeros(5, dtype=np.int64)
        self._floats = np.array([plant.time, plant.time])
        empty = np.zeros((0, 6))
        lat = config.latency_ticks
        self._meas = np.array([meas.leg_lengths, meas.leg_rates, meas.actuator_forces,
                               meas.pose, meas.twist], dtype=np.float64)
        self._logs = logs
        st = logs.state
        self._arrays: tuple[Any, ...] = (
            ref_len, ref_rate,
            empty if noise_len is None else noise_len,
            empty if noise_rate is None else noise_rate,
            empty if dist is None else np.ascontiguousarray(dist, dtype=np.float64),
            np.zeros((lat + 1 if lat else 0, 2, 6)),
            *controller_state,
            logs.t, logs.pose, logs.twist, logs.lengths, logs.rates, logs.commanded,
            logs.applied, st["gains"], st["integrators"],
            *step[1],
            self._meas, np.empty((5, 6)), np.empty((2, 6)), np.empty(6))

    @classmethod
    def for_run(cls, config: Any, plant: Any, ctrl: Any, logs: Any, batch: Any,
                noise_len: Array | None, noise_rate: Array | None, dist: Array | None,
                t0: float, meas: Any) -> CompiledTicks | None:
        """The compiled ticks of an unsupervised batch run (no observers, not
        paced: the caller's part), or None if the run needs the Python tick."""
        if not isinstance(plant, MujocoPlant) or not isinstance(ctrl, PaperAdaptivePID):
            return None
        step = plant.compiled_step()
        state = ctrl.kernel_state()
        if step is None or step[0] is not plant_step_kernel or state is None:
            return None
        if logs.reference is not None or logs.state_keys != ["gains", "integrators"]:
            return None
        # the Python tick's clock check is what catches MuJoCo's silent auto-reset;
        # here the model must not be able to do it
        if not int(plant.model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_AUTORESET):
            return None
        return cls(plant, ctrl, logs, config, batch.lengths, batch.rates, noise_len,
                   noise_rate, dist, t0, meas, state, step)

    def advance(self, k: int, stop: int) -> tuple[int, BaseException | None]:
        """Run ticks ``k`` … ``stop − 1``; the tick reached and, if a tick
        failed there, the error the Python tick would have raised."""
        dt, every, substeps, n_sub, timestep = self._consts
        ints, floats = self._ints, self._floats
        ints[_K] = k
        _ticks_kernel(stop, self.t0, dt, every, substeps, n_sub, timestep, ints, floats,
                      *self._arrays)
        reached, outcome = int(ints[_K]), int(ints[_OUTCOME])
        self._logs.rows = int(ints[_ROWS])
        if outcome == _CONTROLLER_NON_FINITE:
            return reached, self.ctrl.non_finite_error(self.t0 + reached * dt)
        u_total = self._arrays[-1]
        try:
            self.plant.settle(float(floats[_TSTEP]), outcome, u_total)
        except Exception as exc:  # noqa: BLE001 - handed to the loop, which reports it
            return reached, exc
        return reached, None
