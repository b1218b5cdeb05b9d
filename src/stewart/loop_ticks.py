"""The unsupervised batch run's ticks, in compiled chunks.

The Python tick of :func:`stewart.loop.run_closed_loop` is already a few
calls (reference row, controller kernel, logs, the plant's one compiled
step), but on the slower machines of our kind those calls cost as much as
the MuJoCo step itself (docs/performance.md).  When a run's every tick is
fixed in advance — a precomputed reference, no observers, no real-time
pacing, the generated MuJoCo plant stepping compiled, a controller of the
adaptive-PID family whose feedforward does not depend on the tick —
:class:`CompiledTicks` runs the ticks a chunk at a time in one numba call.
With a supervisor (no latency pipe then), each tick also goes through the
supervisor's fused RUNNING passes (:mod:`stewart.safety.compiled`), and the
first tick that does not pass is handed back to the Python tick and its
hooks with the supervisor's and the controller's state as they were.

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

import math
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ._jit import inline_kernel, kernel
from ._types import Array, is_f64_array
from .control.adaptive import PaperAdaptivePID, adaptive_pid_kernel
from .control.base import LegReference
from .plants.base import Measurement, whole_steps
from .plants.mjstep import measurement_of_rows
from .plants.mujoco import MujocoPlant, plant_step_kernel
from .safety import tickstate as ts
from .safety.fused import running_batch_reference, running_forces

__all__ = ["CompiledTicks", "LiveTail"]

IntArray = NDArray[np.int64]

#: The chunk's outcome in ``ints`` slot 2 besides the plant's own statuses:
#: all ticks done, the controller's force was non-finite, or the tick needs
#: the supervisor's Python hooks (a fused pass did not pass, or another thread
#: waits to act): nothing of it was done.
_DONE, _CONTROLLER_NON_FINITE, _HOOKS = 0, -1, -2
#: Slots of the chunk's carried state: ``ints`` = [tick reached, log rows,
#: outcome, oldest slot of the latency ring, ring filled, last tick that passed
#: the supervisor's passes (−1: none)]; ``floats`` = [plant time, start time of
#: the last (or failing) model step, time of the measurement that tick saw].
_K, _ROWS, _OUTCOME, _HEAD, _FILLED, _PASSED = range(6)
_TP, _TSTEP, _TSEEN = range(3)


@inline_kernel
def _keep(gains: Array, integ: Array, xi: Array, u: Array, saved: Array, save: bool) -> None:
    """The controller's state into ``saved`` (4, 18), or back from it."""
    for i in range(6):
        for j in range(3):
            if save:
                saved[0, 3 * i + j] = gains[i, j]
                saved[2, 3 * i + j] = xi[i, j]
            else:
                gains[i, j] = saved[0, 3 * i + j]
                xi[i, j] = saved[2, 3 * i + j]
        if save:
            saved[1, i] = integ[i]
            saved[3, i] = u[i]
        else:
            integ[i] = saved[1, i]
            u[i] = saved[3, i]


@inline_kernel
def _tick_state(src: Array, dst: Array) -> None:
    """The supervisor's per-tick state (``tickstate.TICK`` … ``TICK_END``, 50
    of its 195 slots) from ``src`` into ``dst``: saved before a supervised
    tick, put back when the tick goes to the Python hooks."""
    for j in range(ts.TICK, ts.TICK_END):
        dst[j] = src[j]


@inline_kernel
def _log_row(row: int, t: float, pose: Array, twist: Array, lengths: Array, rates: Array,
             cmd: Array, gains: Array, integ: Array, log_t: Array, log_pose: Array,
             log_twist: Array, log_len: Array, log_rate: Array, log_cmd: Array,
             log_gains: Array, log_integ: Array) -> None:
    """Row ``row`` of a run's logs (``_Logs.record``): time [s], the measured
    pose [m, rad] and twist, leg lengths [m] and rates [m/s] before the step,
    the commanded forces [N] and the controller's state; shared by the batch
    chunk and the live tail (inlined: copies only, no arithmetic)."""
    log_t[row] = t
    for i in range(6):
        log_pose[row, i] = pose[i]
        log_twist[row, i] = twist[i]
        log_len[row, i] = lengths[i]
        log_rate[row, i] = rates[i]
        log_cmd[row, i] = cmd[i]
        log_integ[row, i] = integ[i]
    for j in range(gains.size):
        log_gains[row, j] = gains.flat[j]


@kernel
def _ticks_kernel(k1: int, t0: float, dt: float, every: int, substeps: int, n_sub: int,
                  timestep: float, ints: IntArray, floats: Array,
                  ref_len: Array, ref_rate: Array, ref_acc: Array, ref_pose: Array,
                  ref_twist: Array, ref_twist_dot: Array,
                  noise_len: Array, noise_rate: Array, dist: Array, ring: Array,
                  ff: Array, gains: Array, integ: Array, k_ref: Array, xi: Array,
                  k_box: Array, par: Array, u: Array, ctrl_save: Array,
                  log_t: Array, log_pose: Array, log_twist: Array, log_len: Array,
                  log_rate: Array, log_cmd: Array, log_app: Array, log_gains: Array,
                  log_integ: Array,
                  p_ints: IntArray, p_floats: Array, p_buf: Array, p_warn: Array,
                  meas: Array, step_out: Array, ctrl_meas: Array, u_total: Array,
                  sup_st: Array, sup_save: Array, sup_batch: Array, sup_proof: Array,
                  sup_t0: float,
                  sup_scalars: Array, sup_last: Array, sup_sent: Array,
                  sup_interrupt: Array, seen: Array) -> None:
    """Ticks ``ints[_K]`` … ``k1 − 1`` of ``stewart.loop._Run._tick``.

    ``meas`` (5, 6) is the plant's current measurement (lengths, rates,
    applied forces, pose, twist), updated in place; ``ring`` (L+1, 2, 6) the
    measurements the controller has not seen yet (latency L ticks; empty
    when 0); ``noise_len``/``noise_rate``/``dist`` have zero rows when off.
    Supervised (``sup_st`` not empty): each tick first passes
    :func:`~stewart.safety.fused.running_batch_reference` (``sup_proof``: the
    validated lengths of ``sup_batch``, what it may take as proven) and, after
    the controller,
    :func:`~stewart.safety.fused.running_forces` — the hooks' fast paths —
    or the chunk ends before it (``_HOOKS``) with the supervisor's state and
    the controller's as they were; ``seen`` (5, 6) keeps what the controller
    saw at the last tick that passed.
    """
    lat = ring.shape[0] - 1
    rows = ints[_ROWS]
    tp = floats[_TP]
    has_noise = noise_len.shape[0] > 0
    has_dist = dist.shape[0] > 0
    supervised = sup_st.shape[0] > 0
    for k in range(ints[_K], k1):
        t = t0 + k * dt
        if supervised and sup_interrupt[0] != 0.0:
            ints[_K], ints[_ROWS], ints[_OUTCOME] = k, rows, _HOOKS
            floats[_TP] = tp
            return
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
        if supervised:
            _tick_state(sup_st, sup_save)
            code = running_batch_reference(
                sup_st, t, sup_scalars[0], int(sup_scalars[1]), math.nan, sup_t0,
                ctrl_meas[0], ctrl_meas[1], meas[3], meas[4], meas[2], ref_len[k],
                ref_rate[k], ref_acc[k], ref_pose[k], ref_twist[k], ref_twist_dot[k],
                sup_last[0], sup_last[1], sup_batch, sup_proof, -1)
            if code != 0:
                _tick_state(sup_save, sup_st)
                ints[_K], ints[_ROWS], ints[_OUTCOME] = k, rows, _HOOKS
                floats[_TP] = tp
                return
            _keep(gains, integ, xi, u, ctrl_save, True)
        ok = adaptive_pid_kernel(ctrl_meas[0], ctrl_meas[1], ref_len[k], ref_rate[k], ff,
                                 gains, integ, k_ref, xi, k_box, par, u)
        if supervised and (not ok or running_forces(sup_st, u, meas[2], sup_sent, gains,
                                                    integ) != 0):
            # the hooks take this tick from the start: everything as it was
            _tick_state(sup_save, sup_st)
            _keep(gains, integ, xi, u, ctrl_save, False)
            ints[_K], ints[_ROWS], ints[_OUTCOME] = k, rows, _HOOKS
            floats[_TP] = tp
            return
        if not ok:
            ints[_K], ints[_ROWS], ints[_OUTCOME] = k, rows, _CONTROLLER_NON_FINITE
            floats[_TP] = tp
            return
        if supervised:  # the hooks' bookkeeping of a tick that passed
            sup_scalars[0] = t
            sup_scalars[1] = 1.0
            # element by element: a slice assignment checks for overlap and
            # copies through a generic strided loop (docs/performance.md, "Round 7")
            for i in range(6):
                sup_last[0, i] = ref_pose[k, i]
                sup_last[1, i] = ref_len[k, i]
                seen[0, i] = ctrl_meas[0, i]
                seen[1, i] = ctrl_meas[1, i]
                for r in range(2, 5):
                    seen[r, i] = meas[r, i]
            floats[_TSEEN] = tp
            ints[_PASSED] = k
        logged = k % every == 0
        if logged:
            _log_row(rows, t, meas[3], meas[4], meas[0], meas[1], u, gains, integ, log_t,
                     log_pose, log_twist, log_len, log_rate, log_cmd, log_gains, log_integ)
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
            for r in range(5):  # element by element, as the bookkeeping above
                for i in range(6):
                    meas[r, i] = step_out[r, i]
        if logged:
            for i in range(6):
                log_app[rows, i] = meas[2, i]
            rows += 1
    ints[_K], ints[_ROWS], ints[_OUTCOME] = k1, rows, _DONE
    floats[_TP] = tp


class CompiledTicks:
    """A run's ticks in compiled chunks (see the module doc); build with
    :meth:`for_run`, which returns None for a run that needs the Python tick."""

    def __init__(self, plant: MujocoPlant, ctrl: PaperAdaptivePID, logs: Any, config: Any,
                 batch: Any, noise_len: Array | None, noise_rate: Array | None,
                 dist: Array | None, t0: float, meas: Measurement,
                 controller_state: tuple[Array, ...], step: tuple[Any, tuple[Any, ...]],
                 supervisor: Any) -> None:
        self.plant, self.ctrl, self.supervisor, self.batch = plant, ctrl, supervisor, batch
        self._consts = (config.dt, config.log_every, config.substeps,
                        whole_steps(config.dt / config.substeps, plant.timestep,
                                    "the MuJoCo timestep"), plant.timestep)
        self.t0 = t0
        self._ints = np.zeros(6, dtype=np.int64)
        self._floats = np.zeros(3)
        empty = np.zeros((0, 6))
        lat = config.latency_ticks
        self._meas = np.empty((5, 6))
        self._seen = np.empty((5, 6))
        self.resume(meas)
        self._logs = logs
        st = logs.state
        sample = batch.sample
        self._head: tuple[Any, ...] = (
            batch.lengths, batch.rates, batch.accelerations, sample.pose, sample.twist,
            sample.twist_dot,
            empty if noise_len is None else noise_len,
            empty if noise_rate is None else noise_rate,
            empty if dist is None else np.ascontiguousarray(dist, dtype=np.float64),
            np.zeros((lat + 1 if lat else 0, 2, 6)),
            *controller_state, np.zeros((4, 18)),
            logs.t, logs.pose, logs.twist, logs.lengths, logs.rates, logs.commanded,
            logs.applied, st["gains"], st["integrators"],
            *step[1],
            self._meas, np.empty((5, 6)), np.empty((2, 6)), np.empty(6))
        self._unsupervised: tuple[Any, ...] = (np.zeros(0), np.zeros(0), empty, empty, 0.0,
                                               np.zeros(2), np.zeros((2, 6)), np.zeros(6),
                                               np.zeros(1), self._seen)

    @classmethod
    def for_run(cls, config: Any, plant: Any, ctrl: Any, logs: Any, batch: Any,
                noise_len: Array | None, noise_rate: Array | None, dist: Array | None,
                t0: float, meas: Measurement, supervisor: Any = None) -> CompiledTicks | None:
        """The compiled ticks of a batch run (no observers, not paced: the
        caller's part), or None if the run needs the Python tick."""
        if not isinstance(plant, MujocoPlant) or not isinstance(ctrl, PaperAdaptivePID):
            return None
        step = plant.compiled_step()
        state = ctrl.kernel_state()
        if step is None or step[0] is not plant_step_kernel or state is None:
            return None
        if logs.state_keys != ["gains", "integrators"]:
            return None
        if supervisor is None:
            if logs.reference is not None:
                return None
        elif not hasattr(supervisor, "compiled_running") or config.latency_ticks:
            # the hooks hand ticks back and forth: one measurement, no latency pipe
            return None
        # the Python tick's clock check is what catches MuJoCo's silent auto-reset;
        # here the model must not be able to do it
        if not int(plant.model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_AUTORESET):
            return None
        return cls(plant, ctrl, logs, config, batch, noise_len, noise_rate, dist, t0, meas,
                   state, step, supervisor)

    def resume(self, meas: Measurement) -> None:
        """Take the plant's current measurement (after ticks of the Python tick)."""
        self._meas[:] = (meas.leg_lengths, meas.leg_rates, meas.actuator_forces, meas.pose,
                         meas.twist)

    def measurement(self) -> Measurement:
        """The plant's current measurement (for a tick of the Python tick)."""
        return measurement_of_rows(self.plant.time, self._meas.copy())

    def advance(self, k: int, stop: int) -> tuple[int, BaseException | None]:
        """Run ticks ``k`` … ``stop − 1`` as far as they can be compiled; the
        tick reached (where the Python tick must go on, if before ``stop``)
        and, if a tick failed there, the error the Python tick would have raised."""
        if self.supervisor is None:
            return self._advance(k, stop, self._unsupervised)
        with self.supervisor.compiled_running() as port:
            if port is None:
                return k, None
            self._ints[_PASSED] = -1
            sup = (port.state, np.empty_like(port.state), port.batch_pose, port.batch_lengths,
                   port.batch_t0,
                   port.scalars, port.last, port.sent, port.interrupt, self._seen)
            reached, failure = self._advance(k, stop, sup)
            passed = int(self._ints[_PASSED])
            if passed >= 0:  # the hooks' bookkeeping, as of the last tick that passed
                s, b = self.batch.sample, self.batch
                port.settle(self.t0 + passed * self._consts[0],
                            measurement_of_rows(float(self._floats[_TSEEN]), self._seen.copy()),
                            LegReference.of(b.lengths[passed], b.rates[passed],
                                            b.accelerations[passed], s.pose[passed],
                                            s.twist[passed], s.twist_dot[passed]))
        return reached, failure

    def _advance(self, k: int, stop: int, sup: tuple[Any, ...]
                 ) -> tuple[int, BaseException | None]:
        dt, every, substeps, n_sub, timestep = self._consts
        ints, floats = self._ints, self._floats
        ints[_K] = k
        # the Python tick may have stepped and logged meanwhile: its clock and rows
        ints[_ROWS] = self._logs.rows
        floats[_TP] = floats[_TSTEP] = self.plant.time
        _ticks_kernel(stop, self.t0, dt, every, substeps, n_sub, timestep, ints, floats,
                      *self._head, *sup)
        reached, outcome = int(ints[_K]), int(ints[_OUTCOME])
        self._logs.rows = int(ints[_ROWS])
        if reached > k or outcome > 0:  # the plant stepped (or failed): its clock, its error
            try:
                self.plant.settle(float(floats[_TSTEP]), max(outcome, 0), self._head[-1])
            except Exception as exc:  # noqa: BLE001 - handed to the loop, which reports it
                return reached, exc
        if outcome == _CONTROLLER_NON_FINITE:
            return reached, self.ctrl.non_finite_error(self.t0 + reached * dt)
        return reached, None


# ------------------------------------------------------------ the live tick's tail


@kernel
def _live_tail_kernel(row: int, t: float, logged: bool, pose: Array, twist: Array,
                      lengths: Array, rates: Array, forces: Array, gains: Array, integ: Array,
                      ref_pose: Array, ref_twist: Array, ref_len: Array, ref_rate: Array,
                      u: Array, n_sub: int, out: Array, log_t: Array, log_pose: Array,
                      log_twist: Array, log_len: Array, log_rate: Array, log_cmd: Array,
                      log_app: Array, log_gains: Array, log_integ: Array, lr_pose: Array,
                      lr_twist: Array, lr_len: Array, lr_rate: Array, own: Array,
                      p_ints: IntArray, p_floats: Array, p_buf: Array, p_warn: Array) -> int:
    """The end of one Python tick of ``stewart.loop._Run._tick`` (a live run):
    the log row of the tick's state before the step (``_Logs.record``, its
    reference included) when ``logged``, the plant's step with ``u`` [N]
    (:func:`~stewart.plants.mujoco.plant_step_kernel`, ``n_sub`` model steps,
    the measurement into ``out`` (5, 6)) and the row's applied forces.  Returns
    the step's status (the caller settles it with the plant, which raises as
    its ``step`` would; a row counts only if that passes)."""
    if logged:
        _log_row(row, t, pose, twist, lengths, rates, forces, gains, integ, log_t, log_pose,
                 log_twist, log_len, log_rate, log_cmd, log_gains, log_integ)
        for i in range(6):
            lr_pose[row, i] = ref_pose[i]
            lr_twist[row, i] = ref_twist[i]
            lr_len[row, i] = ref_len[i]
            lr_rate[row, i] = ref_rate[i]
        own[row] = True
    status = plant_step_kernel(p_ints, p_floats, p_buf, p_warn, u, n_sub, out)
    if logged:
        for i in range(6):
            log_app[row, i] = out[2, i]
    return status


class LiveTail:
    """The end of a live run's Python tick — log row, plant step, applied
    forces — in one compiled call (docs/architecture.md, "The live tick").

    For the generated MuJoCo plant stepping compiled without noise, one plant
    step per tick, and a controller whose state is ``gains`` (6, k) and
    ``integrators`` (6,); :meth:`for_run` returns None otherwise.  The row and
    the step are those of ``_Logs.record``, ``MujocoPlant.step`` and
    ``_Logs.complete``, value for value (tests/test_loop_live.py)."""

    def __init__(self, plant: MujocoPlant, logs: Any, step_args: tuple[Any, ...],
                 n_sub: int) -> None:
        self.plant, self.logs = plant, logs
        ref = logs.reference
        self._logs: tuple[Any, ...] = (
            logs.t, logs.pose, logs.twist, logs.lengths, logs.rates, logs.commanded,
            logs.applied, logs.state["gains"], logs.state["integrators"], ref["pose"],
            ref["twist"], ref["lengths"], ref["rates"], logs.own_reference)
        self._step: tuple[Any, ...] = step_args
        self._n_sub = n_sub

    @classmethod
    def for_run(cls, config: Any, plant: Any, logs: Any) -> LiveTail | None:
        """The tail of a live run's ticks, or None if they need the Python one."""
        if not isinstance(plant, MujocoPlant) or config.substeps != 1:
            return None
        step = plant.compiled_step()
        if step is None or step[0] is not plant_step_kernel:
            return None
        if logs.state_keys != ["gains", "integrators"] or logs.reference is None:
            return None
        return cls(plant, logs, step[1], whole_steps(config.dt, plant.timestep,
                                                     "the MuJoCo timestep"))

    def step(self, t: float, meas: Measurement, forces: Array, u: Array,
             st: dict[str, Any], ref: LegReference, logged: bool) -> Measurement | None:
        """Log (if ``logged``) and step as the Python tick would; the plant's
        next measurement, or None (nothing done) when the arguments are not the
        plain arrays the kernel takes — the Python tick's tail then runs.  The
        measurement's and the reference's arrays are the plant's, the loop's or
        the supervisor's own float64 (6,) rows (typed by the kernel's call)."""
        gains, integ = st.get("gains"), st.get("integrators")
        if gains is None or integ is None or not (
                is_f64_array(u, (6,)) and is_f64_array(forces, (6,)) and is_f64_array(integ, (6,))
                and type(gains) is np.ndarray and gains.dtype == np.float64
                and gains.ndim == 2 and gains.shape[0] == 6 and gains.flags.c_contiguous):
            return None
        logs = self.logs
        row = logs.rows
        out = np.empty((5, 6))
        t0 = self.plant.time
        status = _live_tail_kernel(row, t, logged, meas.pose, meas.twist, meas.leg_lengths,
                                   meas.leg_rates, forces, gains, integ, ref.pose, ref.twist,
                                   ref.lengths, ref.rates, u, self._n_sub, out, *self._logs,
                                   *self._step)
        self.plant.settle(t0, status, u)  # raises as the plant's step would
        if logged:
            logs.rows = row + 1
        return measurement_of_rows(self.plant.time, out)
