"""The supervisor's RUNNING tick, lent to a compiled loop (docs/safety.md,
"Compiled ticks").

:func:`stewart.safety.fused.running_reference` and
:func:`~stewart.safety.fused.running_forces` are what the supervisor's two
hooks do while RUNNING when every check passes; they return a status and
change nothing otherwise.  A compiled loop (:mod:`stewart.loop_ticks`) can
therefore call them itself, tick after tick, and hand a tick back to the
Python hooks the moment one does not pass.  :class:`RunningPort` is what it
gets for that, under the supervisor's lock: the tick-state array and the
arrays the passes read, the bookkeeping the Python hooks would have done
(:meth:`RunningPort.settle`), and an ``interrupt`` flag that every operator
action from another thread raises before it waits for the lock, so an e-stop
is seen at the next tick, as with the Python hooks.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from .._types import Array
from ..control.base import LegReference
from .run import RunState
from .states import SafetyState
from .ticks import ForcePath, ReferencePath

__all__ = ["ActionGate", "RunningPort", "running_port"]


class ActionGate:
    """The supervisor's lock, and the interrupt that tells a compiled loop
    holding it (for many ticks) that an action from outside waits."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        #: how many actions wait or run (a count: nested or concurrent ones each hold it up)
        self.interrupt = np.zeros(1)

    @contextlib.contextmanager
    def outside(self) -> Iterator[None]:
        """The lock, for an action that may come from another thread than the
        loop's: raise the interrupt first, so a compiled loop stops at its
        next tick and lets the action in."""
        self.interrupt[0] += 1.0  # one element: done under the interpreter lock
        try:
            with self.lock:
                yield
        finally:
            self.interrupt[0] -= 1.0


@dataclass(eq=False)
class RunningPort:
    """What a compiled loop needs to run RUNNING ticks itself.

    Attributes
    ----------
    state: the supervisor's tick-state array (the fused passes' ``st``).
    batch_pose: the validated trajectory's poses (N, 6); ``batch_t0`` its start [s].
    scalars: ``[previous tick's time [s], ticks since the last accepted
        reference]``, carried from tick to tick by the loop.
    last: ``[pose; lengths]`` (2, 6) of the last accepted reference.
    sent: the forces sent last [N] (the tick state's own slots).
    interrupt: (1,) nonzero when another thread waits to act: stop at once.
    batch_lengths: the leg lengths (N, 6) the validation checked ``batch_pose``
        with ((0, 6): none): what
        :func:`~stewart.safety.fused.running_batch_reference` takes as proven.
    """

    state: Array
    batch_pose: Array
    batch_t0: float
    scalars: Array
    last: Array
    sent: Array
    interrupt: Array
    _run: RunState
    batch_lengths: Array = field(default_factory=lambda: np.zeros((0, 6)))

    def settle(self, t: float, measurement: object, reference: LegReference) -> None:
        """The Python hooks' bookkeeping of the last tick that passed both
        (time ``t`` [s], the measurement the controller saw, its reference)."""
        run = self._run
        run.meas = measurement  # type: ignore[assignment]
        run.last_finite_meas = measurement  # type: ignore[assignment]
        run.t = t
        run.last_ok = reference
        run.out = reference
        run.since_ok = int(self.scalars[1])


def running_port(run: RunState, state: SafetyState, refs: ReferencePath, forces: ForcePath,
                 interrupt: Array) -> RunningPort | None:
    """The port while the fast paths can take the next tick as the hooks
    would — RUNNING on a validated trajectory, after a first tick through the
    hooks, without a wall clock to read per tick — else None."""
    if state is not SafetyState.RUNNING or run.mode != "batch" or run.batch_pose is None:
        return None
    if run.t is None or run.last_ok is None or run.sent is not forces.sent:
        return None
    if not math.isnan(refs.deadline.now()) or interrupt[0] != 0.0:
        return None
    last = run.last_ok
    proof = run.batch_lengths if run.batch_lengths is not None else refs.no_batch
    return RunningPort(state=refs.store.v, batch_pose=run.batch_pose, batch_t0=run.batch_t0,
                       scalars=np.array([run.t, float(run.since_ok)]),
                       last=np.array([last.pose, last.lengths], dtype=np.float64),
                       sent=forces.sent, interrupt=interrupt, _run=run, batch_lengths=proof)
