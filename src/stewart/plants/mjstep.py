"""What the two MuJoCo plants' ``step`` have in common, written once.

:class:`~stewart.plants.mujoco.MujocoPlant` (the generated model) and
:class:`~stewart.plants.external.ExternalPlant` (a third-party file) step
alike: refuse after a divergence, turn ``dt`` into whole model steps (cached),
validate and clip the leg forces (a compiled fast path for the usual float64
(6,) command, :func:`~stewart.plants.base.check_forces` for anything else and
its messages), advance the model, check its warnings and clock
(:class:`~stewart.plants.divergence.DivergenceMonitor`) and measure in one
compiled call.  Each plant supplies only what differs: where the forces go,
how one substep runs, and what the measurement kernel reads.

The per-step budget above a bare ``mj_step`` is a few µs (docs/performance.md),
so the common path avoids numpy temporaries and makes one allocation per step
— the (5, 6) block that the returned :class:`~stewart.plants.base.Measurement`
views, which must belong to that tick (observers keep it).
"""

from __future__ import annotations

import abc
import ctypes
import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from . import mjcall  # numba's linker learns libmujoco here, once
from .base import Measurement, Plant, SeededNoise, check_forces
from .divergence import DivergenceMonitor

__all__ = ["STATUS_FORCES_NOT_FINITE", "SteppedMujocoPlant", "data_buffer",
           "measurement_of_rows"]

#: Status of a compiled step (beside :mod:`~stewart.plants.divergence`'s):
#: a commanded force was non-finite, nothing was applied or stepped.
STATUS_FORCES_NOT_FINITE = 3

_SIX = (6,)
_F64 = np.dtype(np.float64)
_new = object.__new__
# the slot setters of Measurement's fields, in order (see measurement_of_rows)
_SET_TIME, _SET_LENGTHS, _SET_RATES, _SET_FORCES, _SET_POSE, _SET_TWIST = (
    Measurement.__dict__[f.name].__set__ for f in dataclasses.fields(Measurement))


def measurement_of_rows(time: float, out: Array) -> Measurement:
    """The :class:`Measurement` at ``time`` [s] whose arrays are the rows of
    ``out`` (5, 6): leg lengths, rates, applied forces, pose, twist.

    The same object as ``Measurement(time=..., ...)``, built through the slots'
    own setters instead of the frozen dataclass's ``__init__`` (keyword
    parsing and one ``object.__setattr__`` per field: ≈ 1.5 µs more per step).
    """
    m = _new(Measurement)
    _SET_TIME(m, time)
    _SET_LENGTHS(m, out[0])
    _SET_RATES(m, out[1])
    _SET_FORCES(m, out[2])
    _SET_POSE(m, out[3])
    _SET_TWIST(m, out[4])
    return m


def data_buffer(data: Any, names: tuple[str, ...]) -> tuple[Array, dict[str, int]]:
    """One float64 view over the ``mjData`` arrays ``names`` and each one's
    offset in it [doubles].

    MuJoCo allocates these arrays in one buffer of the ``mjData``; one view of
    the span they occupy lets a compiled kernel read them all through a single
    argument (each array argument of a numba call costs ≈ 0.15 µs to type).
    The view does not own the memory: keep ``data`` alive as long as it.
    """
    arrays = {n: getattr(data, n) for n in names}
    for n, a in arrays.items():
        if a.dtype != _F64:
            raise TypeError(f"mjData.{n} is {a.dtype}, not float64")
    starts = {n: int(a.__array_interface__["data"][0]) for n, a in arrays.items()}
    base = min(starts.values())
    end = max(starts[n] + arrays[n].nbytes for n in names)
    if any((s - base) % 8 for s in starts.values()):
        raise TypeError("mjData arrays are not 8-byte aligned to each other")
    buf = np.ctypeslib.as_array((ctypes.c_double * ((end - base) // 8)).from_address(base))
    offsets = {n: (s - base) // 8 for n, s in starts.items()}
    for n, a in arrays.items():  # the view really is those arrays
        o = offsets[n]
        if not np.shares_memory(buf[o:o + a.size], a):
            raise TypeError(f"mjData.{n} is not in one buffer with the others")
    return buf, offsets


class SteppedMujocoPlant(Plant):
    """The step of a MuJoCo plant; subclasses set, in ``__init__``, ``model``,
    ``data``, ``_monitor`` (a :class:`DivergenceMonitor` of ``data``), ``_noise``
    (:class:`~stewart.plants.base.SeededNoise`) and ``_limit`` (the force limit
    [N]), then call :meth:`_start_clock`, and implement the hooks below.

    Two ways to step, with bitwise equal results (docs/plants.md, "Compiled
    stepping"): through the bindings (force clip, ``mj_step`` calls and the
    measurement as separate calls) or, where :mod:`~stewart.plants.mjcall`
    admits the model, all of it in one compiled call.  :attr:`stepping` says
    which; ``compiled=False`` at construction forces the first.  Where it is
    compiled, the subclass sets ``_compiled_kernel`` and ``_step_args`` such
    that ``_compiled_kernel(*_step_args, forces, n, out)``, for float64 (6,)
    ``forces``, does all of a step: unless a force is non-finite (then
    :data:`STATUS_FORCES_NOT_FINITE`, nothing done), clip and apply them as
    :meth:`_command`, run ``n`` model steps as :meth:`_advance` (a warning
    after one of them but the last returns ``STATUS_WARNED`` at once), then
    :meth:`_measure_into` ``out`` and return its status."""

    model: Any
    data: Any
    _monitor: DivergenceMonitor
    _noise: SeededNoise
    _limit: float
    _compiled_kernel: Any
    _step_args: tuple[Any, ...]

    def _start_clock(self, compiled: bool = True) -> None:
        self._time = 0.0
        self._dt_cache: float | None = None
        self._n_cache = 1
        self._compiled = False
        self.stepping_reason = "compiled=False was asked for"
        if compiled:
            why = mjcall.UNAVAILABLE_REASON or mjcall.arena_is_ample(self.model, self.data)
            self._compiled = why is None
            self.stepping_reason = why or "one compiled call per step"
            self._addresses = (mjcall.address(self.model), mjcall.address(self.data))

    @property
    def stepping(self) -> str:
        """``"compiled"`` (one compiled call per step) or ``"bindings"``;
        :attr:`stepping_reason` says why."""
        return "compiled" if self._compiled else "bindings"

    # ------------------------------------------------------------ hooks

    @abc.abstractmethod
    def _command(self, forces: Array) -> bool:
        """Fast path: ``forces`` is float64 (6,); if all finite, clip them to
        ±``_limit`` and send them to the model (True); else change nothing (False)."""

    @abc.abstractmethod
    def _command_checked(self, forces: Array) -> None:
        """Send already validated and clipped forces [N] (6,) to the model."""

    @abc.abstractmethod
    def _advance(self, n: int, t0: float) -> None:
        """Run ``n`` model steps; after each but the last, ``_monitor.check_warnings(t0)``
        (the last is checked by the measurement kernel)."""

    @abc.abstractmethod
    def _measure_into(self, out: Array) -> int:
        """The compiled checks and measurement into ``out`` (5, 6); a
        :mod:`~stewart.plants.divergence` status."""

    @abc.abstractmethod
    def _substeps(self, dt: float) -> int:
        """Model steps per ``dt`` [s]; InputError unless whole."""

    # ------------------------------------------------------------ shared

    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        """Apply leg forces [N] (validated, clipped to ±the force limit) for
        ``dt`` [s] (a multiple of the model's timestep) and measure.

        ``Measurement.actuator_forces`` are MuJoCo's ``actuator_force`` of the
        last substep: what was applied, not what was commanded.
        """
        monitor = self._monitor
        if monitor.diverged is not None:
            monitor.require_healthy()
        t0 = self._time
        if dt == self._dt_cache:
            n = self._n_cache
        else:
            n = self._substeps(dt)
            self._dt_cache, self._n_cache = dt, n
        if self._compiled:
            return self._step_compiled(forces, n, t0)
        if not (type(forces) is np.ndarray and forces.shape == _SIX
                and forces.dtype is _F64 and self._command(forces)):
            self._command_checked(check_forces(forces, self._limit, t0))
        self._advance(n, t0)
        t1 = self.data.time
        if not t1 > t0:
            monitor.check_clock(t0, t1)
        self._time = t1
        return self._measure(t0)

    def _step_compiled(self, forces: ArrayLike, n: int, t0: float) -> Measurement:
        if not (type(forces) is np.ndarray and forces.shape == _SIX
                and forces.dtype is _F64):
            forces = check_forces(forces, self._limit, t0)
        out = np.empty((5, 6))
        status = self._compiled_kernel(*self._step_args, forces, n, out)
        self.settle(t0, status, forces)
        if self._noise.active:
            self._noise.add(out[0], out[1])
        return measurement_of_rows(self._time, out)

    def compiled_step(self) -> tuple[Any, tuple[Any, ...]] | None:
        """For a compiled loop (:mod:`stewart.loop_ticks`): ``(kernel, args)``
        such that ``kernel(*args, forces, n, out)`` is one :meth:`step` of
        ``n`` model steps without its Python part (the divergence flag, the
        clock, measurement noise, the :class:`Measurement`), returning its
        status; None when this plant does not step compiled or adds noise.
        After such steps, call :meth:`settle`."""
        if not self._compiled or self._noise.active:
            return None
        return self._compiled_kernel, self._step_args

    def settle(self, t0: float, status: int, forces: Array) -> None:
        """After steps through :meth:`compiled_step`: take MuJoCo's clock as
        the plant's, and raise as :meth:`step` would have for ``status`` of
        the step that started at ``t0`` [s] with ``forces`` [N]."""
        monitor = self._monitor
        if status == STATUS_FORCES_NOT_FINITE:
            check_forces(forces, self._limit, t0)
        t1 = self.data.time
        if not t1 > t0:
            monitor.check_clock(t0, t1)
        self._time = t1
        if status:
            monitor.check_status(status, t0)

    def check_step(self, dt: float) -> None:
        """``dt`` [s] must be a whole number of the model's timesteps (InputError)."""
        self._substeps(dt)

    def _measure(self, t0: float) -> Measurement:
        out = np.empty((5, 6))
        status = self._measure_into(out)
        if status:
            self._monitor.check_status(status, t0)
        if self._noise.active:  # skip the call on the (usual) noise-free hot path
            self._noise.add(out[0], out[1])
        return measurement_of_rows(self._time, out)
