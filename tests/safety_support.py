"""Helpers for the safety and fault-injection tests.

* :class:`Rig` drives a :class:`~stewart.safety.Supervisor` tick by tick with
  a test-double measurement (for pure state-machine tests only; every physical
  outcome is checked on the real plants).
* :class:`SimFirmwarePort` is the firmware side of the serial link in
  *simulated* time: it emits the real wire format (frames of
  :mod:`stewart.sensors.frames`) at the firmware's rate with the counts the
  ADXL335 model gives for a tilt.  Everything after it — the fault wrapper,
  :class:`~stewart.sensors.link.SensorLink`, the decoder, calibration, tilt,
  :class:`~stewart.sensors.reference.SensorReference` — is the real chain, so
  runs are deterministic and as fast as the simulation.
* :class:`LinkedReference` is the teleoperation glue in simulated time: each
  control tick polls the link, feeds the stream and samples the reference.
* :class:`CallAt` wraps a real plant to run operator actions (e-stop, arm) at
  given simulation times inside :func:`stewart.loop.run_closed_loop`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from stewart.control.base import LegReference
from stewart.design import PlatformDesign
from stewart.kinematics import inverse_kinematics, leg_accelerations, leg_rates
from stewart.plants.base import Measurement, Plant
from stewart.safety import SafetyLimits, SafetyState, Supervisor
from stewart.sensors.adxl335 import Adxl335Model, gravity_from_tilt
from stewart.sensors.frames import COUNT_SCALE, encode_sample
from stewart.trajectory import ReferenceSample

DT = 1e-3


def leg_reference(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike | None = None,
                  twist_dot: ArrayLike | None = None) -> LegReference:
    """A consistent per-tick reference at ``pose`` (rest unless a twist is given)."""
    p = np.asarray(pose, dtype=np.float64)
    tw = np.zeros(6) if twist is None else np.asarray(twist, dtype=np.float64)
    td = np.zeros(6) if twist_dot is None else np.asarray(twist_dot, dtype=np.float64)
    return LegReference(lengths=inverse_kinematics(design, p), rates=leg_rates(design, p, tw),
                        accelerations=leg_accelerations(design, p, tw, td), pose=p,
                        twist=tw, twist_dot=td)


def measurement_at(design: PlatformDesign, pose: ArrayLike, t: float = 0.0,
                   forces: ArrayLike | None = None, lengths: ArrayLike | None = None,
                   rates: ArrayLike | None = None) -> Measurement:
    """A measurement of a platform at rest at ``pose`` (test double)."""
    p = np.asarray(pose, dtype=np.float64)
    if lengths is None:
        lengths = inverse_kinematics(design, p) if np.all(np.isfinite(p)) else np.full(6, np.nan)
    return Measurement(time=t, leg_lengths=np.asarray(lengths, dtype=np.float64),
                       leg_rates=np.zeros(6) if rates is None
                       else np.asarray(rates, dtype=np.float64),
                       actuator_forces=np.zeros(6) if forces is None
                       else np.asarray(forces, dtype=np.float64),
                       pose=p.copy(), twist=np.zeros(6))


def one_sample(pose: ArrayLike) -> ReferenceSample:
    """A single-sample (live) reference at rest."""
    p = np.asarray(pose, dtype=np.float64)
    return ReferenceSample(pose=p, twist=np.zeros(6), twist_dot=np.zeros(6))


def batch_of(pose: ArrayLike, n: int = 1) -> ReferenceSample:
    """A precomputed trajectory holding ``pose`` for ``n`` ticks."""
    p = np.tile(np.asarray(pose, dtype=np.float64), (n, 1))
    return ReferenceSample(pose=p, twist=np.zeros_like(p), twist_dot=np.zeros_like(p))


class Rig:
    """A supervisor in a tick loop with a test-double plant that follows exactly.

    ``live=True`` gives the supervisor a stream watchdog fed by :meth:`tick`
    (``fresh=False`` simulates a silent stream).  ``measure`` overrides the
    measurement (e.g. a leg that does not follow, NaN).
    """

    def __init__(self, design: PlatformDesign, limits: SafetyLimits | None = None, *,
                 live: bool = True, pose: ArrayLike | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        self.design = design
        self.pose = np.array(design.home_pose if pose is None else pose, dtype=np.float64)
        self.t = 0.0
        self.last_sample = -np.inf
        self.live = live
        self.sup = Supervisor(design, limits, stream=self._last if live else None, clock=clock)
        self.outputs: list[LegReference] = []
        self.forces: list[np.ndarray] = []

    def _last(self) -> float:
        return self.last_sample

    def start(self, arm: bool = True) -> None:
        if arm:
            self.sup.arm()
        m = measurement_at(self.design, self.pose, self.t)
        sample = one_sample(self.pose) if self.live else batch_of(self.pose)
        self.sup.start(self.t, m, sample)

    def running(self) -> Rig:
        self.start()
        self.tick()
        assert self.sup.state is SafetyState.RUNNING, self.sup.state
        return self

    def tick(self, ref: LegReference | None = None, *, fresh: bool = True,
             measure: Measurement | None = None, forces: ArrayLike | None = None,
             state: dict[str, Any] | None = None, dt: float = DT) -> LegReference:
        self.t += dt
        if fresh:
            self.last_sample = self.t
        r = ref if ref is not None else leg_reference(self.design, self.pose)
        applied = self.forces[-1] if self.forces else None
        m = measure if measure is not None else measurement_at(
            self.design, self.pose, self.t, forces=applied)
        out = self.sup.filter_reference(self.t, m, r)
        f = np.full(6, 12.7) if forces is None else np.asarray(forces, dtype=np.float64)
        sent = self.sup.filter_forces(self.t, m, f, state if state is not None else {})
        self.outputs.append(out)
        self.forces.append(np.array(sent))
        return out

    def run_until_rest(self, max_ticks: int = 400) -> None:
        for _ in range(max_ticks):
            if not self.sup.moving:
                return
            self.tick(fresh=False)
        raise AssertionError(f"still moving after {max_ticks} ticks ({self.sup.state})")


class SimFirmwarePort:
    """The firmware's serial output in simulated time (the hardware double).

    Frame ``k`` (sequence ``k mod 2^16``) becomes readable at
    ``k / rate_hz + latency_s`` [s] of ``clock()``; its counts are the ADXL335
    model's noise-free reading for ``tilt(t)`` (roll, pitch [rad]), 16×
    oversampled as the firmware sends them.  ``read`` never blocks.
    """

    def __init__(self, clock: Callable[[], float], *, rate_hz: float = 100.0,
                 tilt: Callable[[float], tuple[float, float]] = lambda t: (0.0, 0.0),
                 latency_s: float = 1e-3, model: Adxl335Model | None = None) -> None:
        self._clock = clock
        self.rate_hz = rate_hz
        self.tilt = tilt
        self.latency_s = latency_s
        self.model = model if model is not None else Adxl335Model()
        self.timeout: float | None = 0.0
        self._k = 0
        self._buf = bytearray()
        self.frames_sent = 0

    def _produce(self) -> None:
        now = self._clock()
        while self._k / self.rate_hz + self.latency_s <= now + 1e-12:
            t = self._k / self.rate_hz
            roll, pitch = self.tilt(t)
            counts = self.model.expected_counts(gravity_from_tilt(roll, pitch))
            raw = tuple(int(round(float(c) * COUNT_SCALE)) for c in counts)
            self._buf += encode_sample(self._k & 0xFFFF, raw, oversample=16)
            self._k += 1
            self.frames_sent += 1

    @property
    def in_waiting(self) -> int:
        self._produce()
        return len(self._buf)

    def read(self, size: int = 1) -> bytes:
        self._produce()
        out = bytes(self._buf[:size])
        del self._buf[:size]
        return out

    def write(self, data: bytes) -> int:
        return len(data)

    def close(self) -> None:
        pass


class SimClock:
    """A settable clock [s]."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class LinkedReference:
    """A live reference for :func:`stewart.loop.run_closed_loop` in simulated time:
    each ``sample(t)`` sets the clock, polls the link until it has read
    everything available, feeds the stream and samples the reference."""

    def __init__(self, link: Any, stream: Any, clock: SimClock) -> None:
        self.link = link
        self.stream = stream
        self.clock = clock
        self.samples = 0

    def sample(self, t: ArrayLike) -> ReferenceSample:
        self.clock.t = float(np.asarray(t))
        for _ in range(8):
            res = self.link.poll()
            if res.samples:
                self.samples += len(res.samples)
                self.stream.ingest(res.samples)
            if not res.samples:
                break
        return self.stream.sample(t)

    @property
    def last_info(self) -> Any:
        return self.stream.reference.last_info


class CallAt(Plant):
    """A real plant that runs ``actions[(t, fn)]`` once its time reaches ``t``."""

    def __init__(self, plant: Plant, actions: list[tuple[float, Callable[[], Any]]]) -> None:
        self.inner = plant
        self.design = plant.design
        self.name = getattr(plant, "name", "plant")
        self._actions = sorted(actions, key=lambda a: a[0])
        self._done = 0
        self.steps = 0

    @property
    def time(self) -> float:
        return self.inner.time

    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        self._done = 0
        return self.inner.reset(pose, twist)

    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        m = self.inner.step(forces, dt)
        self.steps += 1
        while self._done < len(self._actions) and m.time >= self._actions[self._done][0] - 1e-9:
            self._actions[self._done][1]()
            self._done += 1
        return m


def first_event(sup: Supervisor, reason: Any) -> Any:
    """The first event with ``reason`` (AssertionError if none)."""
    for ev in sup.events:
        if ev.reason == reason:
            return ev
    raise AssertionError(f"no {reason} event in {[str(e) for e in sup.events]}")


def count_events(sup: Supervisor, reason: Any) -> int:
    """How many events have ``reason``."""
    return sum(1 for ev in sup.events if ev.reason == reason)
