"""Fault injection where the fault really happens (docs/safety.md).

Each fault enters the system at its physical place, never as a flag inside
the supervisor, so what detects it is the real chain:

=======================  ==========================================  =========================
fault                    where it enters                             wrapper
=======================  ==========================================  =========================
``sensor-dropout``       serial byte stream: bytes are lost          :class:`FaultySerialPort`
``stuck-counter``        serial byte stream: the firmware's frame    :class:`FaultySerialPort`
                         counter stops (valid CRC, same seq)
``corrupt-frames``       serial byte stream: bit errors in frames    :class:`FaultySerialPort`
``nan-reference``        the reference source returns NaN            :class:`FaultyReference`
``spike-reference``      the reference jumps (+30 mm in z)           :class:`FaultyReference`
``stuck-leg``            one actuator jams at its length             :class:`FaultyActuatorPlant`
``weak-leg``             one actuator delivers half its force        :class:`FaultyActuatorPlant`
``controller-divergence`` the bare adaptive law with an absurd γ     :class:`DivergentAdaptivePID`
``plant-divergence``     the plant's state becomes non-finite        :class:`DivergingPlant`
``nan-measurement``      the plant's sensors report NaN              :class:`DivergingPlant`
=======================  ==========================================  =========================

Specs on the command line: ``NAME[:LEG][@START[+DURATION]]`` — e.g.
``stuck-leg:2@3.0``, ``sensor-dropout@1.0+0.5`` — with times [s] of the run
(see :data:`FAULT_HELP`).  :func:`add_inject_argument` adds ``--inject`` to a
parser and :func:`apply_injections` wraps the run's plant, controller,
reference and serial port accordingly.

Units: SI ([s], [m], [N]).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ._types import Array
from .control.adaptive import PaperAdaptivePIDParams, adaptive_pid_law
from .control.base import Controller, LegReference
from .errors import InputError, PlantDivergenceError
from .plants.base import Measurement, Plant, check_forces
from .sensors.frames import FRAME_LEN, SYNC, TYPE_SAMPLE, crc16_ccitt_false
from .trajectory import ReferenceSample

if TYPE_CHECKING:
    from .sensors.link import LinkConfig, SerialPort

__all__ = [
    "FAULT_NAMES",
    "FAULT_HELP",
    "FaultSpec",
    "parse_fault",
    "ByteStreamFault",
    "FaultySerialPort",
    "faulty_opener",
    "FaultyReference",
    "FaultyActuatorPlant",
    "DivergingPlant",
    "DivergentAdaptivePID",
    "Injected",
    "apply_injections",
    "add_inject_argument",
    "fault_kind",
]

from .fault_specs import (
    ACTUATOR_FAULTS,
    FAULT_HELP,
    FAULT_NAMES,
    PLANT_FAULTS,
    REFERENCE_FAULTS,
    SERIAL_FAULTS,
    FaultSpec,
    add_inject_argument,
    fault_kind,
    parse_fault,
)

# ====================================================================== serial bytes


class ByteStreamFault:
    """A byte-stream filter between the serial port and the frame decoder.

    :meth:`feed` takes the bytes read at time ``t`` [s] and returns the bytes
    the decoder gets.  Outside the fault's window bytes pass unchanged (none
    is held back).  Inside it:

    * ``sensor-dropout``: every byte is lost;
    * ``stuck-counter``: every sample frame's sequence number is replaced by
      the last one before the onset, with a *valid* CRC (the firmware's counter
      stopped; the data still changes) — only the link's sequence check can
      tell;
    * ``corrupt-frames``: one to three bits of every frame flip (CRC-16 has
      Hamming distance 4 at this length: all are detected).

    During the two frame-level faults a partial frame at the end of a read is
    held back until it is complete (at most 13 bytes, < 1.2 ms at 115200 baud).
    """

    def __init__(self, spec: FaultSpec, *, seed: int = 0) -> None:
        if spec.name not in SERIAL_FAULTS:
            raise InputError(f"{spec.name} is not a serial byte-stream fault "
                             f"({', '.join(SERIAL_FAULTS)})")
        self.spec = spec
        self._rng = np.random.default_rng(seed)
        self._buf = bytearray()
        self._last_seq: int | None = None
        self._tail = b""
        self.bytes_dropped = 0
        self.frames_rewritten = 0

    def feed(self, data: bytes, t: float) -> bytes:
        """The bytes that reach the decoder for ``data`` read at ``t`` [s]."""
        spec = self.spec
        if not spec.active(t):
            out = bytes(self._buf) + data if self._buf else data
            self._buf.clear()
            if spec.name == "stuck-counter" and t < spec.start:
                # the counter value that will freeze: the last complete sample frame
                # (a frame may straddle two reads, so scan the recent bytes)
                self._tail = (self._tail + out)[-2 * FRAME_LEN:]
                self._track_seq(self._tail)
            return out
        if spec.name == "sensor-dropout":
            self.bytes_dropped += len(data) + len(self._buf)
            self._buf.clear()
            return b""
        self._buf += data
        return self._rewrite_frames()

    def _track_seq(self, data: bytes) -> None:
        i = data.find(SYNC)
        while i >= 0 and i + FRAME_LEN <= len(data):
            frame = data[i:i + FRAME_LEN]
            if frame[2] == TYPE_SAMPLE and crc16_ccitt_false(frame[2:12]) == \
                    (frame[12] | frame[13] << 8):
                self._last_seq = frame[4] | frame[5] << 8
                i = data.find(SYNC, i + FRAME_LEN)
            else:
                i = data.find(SYNC, i + 1)

    def _rewrite_frames(self) -> bytes:
        buf = self._buf
        out = bytearray()
        i = 0
        while True:
            j = buf.find(SYNC, i)
            if j < 0:
                # keep a trailing 0xA5: it may be the first half of a sync
                keep = 1 if buf and buf[-1] == SYNC[0] else 0
                out += buf[i:len(buf) - keep]
                del buf[:len(buf) - keep]
                break
            out += buf[i:j]
            if j + FRAME_LEN > len(buf):
                del buf[:j]
                break
            frame = bytearray(buf[j:j + FRAME_LEN])
            good = crc16_ccitt_false(bytes(frame[2:12])) == (frame[12] | frame[13] << 8)
            if not good:
                out += frame[:1]
                i = j + 1
                continue
            if self.spec.name == "stuck-counter":
                if frame[2] == TYPE_SAMPLE:
                    if self._last_seq is None:
                        self._last_seq = frame[4] | frame[5] << 8
                    frame[4:6] = int(self._last_seq).to_bytes(2, "little")
                    frame[12:14] = crc16_ccitt_false(bytes(frame[2:12])).to_bytes(2, "little")
            else:  # corrupt-frames: 1-3 distinct bit errors anywhere after the sync
                n_bits = int(self._rng.integers(1, 4))
                for bit in self._rng.choice(8 * (FRAME_LEN - 2), size=n_bits, replace=False):
                    frame[2 + int(bit) // 8] ^= 1 << (int(bit) % 8)
            self.frames_rewritten += 1
            out += frame
            i = j + FRAME_LEN
        return bytes(out)


class FaultySerialPort:
    """A pyserial-like port whose reads pass through a :class:`ByteStreamFault`.

    Wraps the port a :class:`stewart.sensors.link.SensorLink` reads (a pty from
    the emulator, a real ``/dev/ttyACM0``, a ``loop://`` URL).  ``clock``
    gives the fault's time [s] (default: seconds since this port was made).
    """

    def __init__(self, port: SerialPort, spec: FaultSpec, *,
                 clock: Callable[[], float] | None = None, seed: int = 0) -> None:
        self._port = port
        self.fault = ByteStreamFault(spec, seed=seed)
        if clock is None:
            t0 = time.monotonic()
            self._clock: Callable[[], float] = lambda: time.monotonic() - t0
        else:
            self._clock = clock
        self._ready = b""

    @property
    def timeout(self) -> float | None:
        return self._port.timeout

    @timeout.setter
    def timeout(self, value: float | None) -> None:
        self._port.timeout = value

    @property
    def in_waiting(self) -> int:
        if self._ready:
            return len(self._ready)
        n = self._port.in_waiting
        return 0 if self.fault.spec.active(self._clock()) else n

    def read(self, size: int = 1) -> bytes:
        if not self._ready:
            # read what the port has (blocking up to its timeout, like the real one)
            waiting = self._port.in_waiting
            data = self._port.read(max(size, waiting))
            self._ready = self.fault.feed(data, self._clock())
        out, self._ready = self._ready[:size], self._ready[size:]
        return out

    def write(self, data: bytes) -> int | None:
        return self._port.write(data)

    def close(self) -> None:
        self._port.close()


def faulty_opener(opener: Callable[[LinkConfig], SerialPort], spec: FaultSpec, *,
                  clock: Callable[[], float] | None = None, seed: int = 0
                  ) -> Callable[[LinkConfig], SerialPort]:
    """An ``opener`` for :class:`~stewart.sensors.link.SensorLink` that wraps each
    opened port in a :class:`FaultySerialPort` (the fault's clock survives reconnects)."""
    if clock is None:
        t0 = time.monotonic()

        def fault_clock() -> float:
            return time.monotonic() - t0
    else:
        fault_clock = clock

    def _open(config: LinkConfig) -> SerialPort:
        return FaultySerialPort(opener(config), spec, clock=fault_clock, seed=seed)
    return _open


# ====================================================================== reference


class FaultyReference:
    """A reference whose samples go bad inside the fault's window.

    ``nan-reference``: z becomes NaN; ``spike-reference``: z jumps by
    ``spike`` [m] (default +30 mm).  Works for a batch of times (the
    precomputed trajectory: the supervisor refuses it before motion) and for
    single times (a live reference: refused or FAULT at the tick).
    """

    def __init__(self, inner: Any, spec: FaultSpec, *, spike: float = 0.03) -> None:
        if spec.name not in REFERENCE_FAULTS:
            raise InputError(f"{spec.name} is not a reference fault "
                             f"({', '.join(REFERENCE_FAULTS)})")
        if not hasattr(inner, "sample"):
            raise InputError("the wrapped reference needs sample(t) -> ReferenceSample")
        self.inner = inner
        self.spec = spec
        self.spike = float(spike)
        self.injected = 0

    def sample(self, t: ArrayLike) -> ReferenceSample:
        s = self.inner.sample(t)
        tt = np.asarray(t, dtype=np.float64)
        on = (tt >= self.spec.start) & (tt < self.spec.end)
        if not np.any(on):
            return s
        pose = np.array(s.pose, dtype=np.float64)
        if self.spec.name == "nan-reference":
            pose[..., 2] = np.where(on, np.nan, pose[..., 2])
        else:
            pose[..., 2] = np.where(on, pose[..., 2] + self.spike, pose[..., 2])
        self.injected += int(np.count_nonzero(on))
        return ReferenceSample(pose=pose, twist=np.asarray(s.twist),
                               twist_dot=np.asarray(s.twist_dot))

    def __getattr__(self, name: str) -> Any:
        # freshness (last_info) and anything else of a live reference pass through
        if name in ("inner", "spec", "spike", "injected"):
            raise AttributeError(name)
        return getattr(self.inner, name)

    def __repr__(self) -> str:
        return f"FaultyReference({self.inner!r}, {self.spec})"


# ====================================================================== plant


class FaultyActuatorPlant(Plant):
    """A plant with one failing actuator (the fault acts on the applied forces).

    ``weak-leg``: the leg's actuator delivers ``factor`` (0.5) of the commanded
    force; the measurement reports the force actually applied (a load cell
    sees it).  ``stuck-leg``: the leg's screw jams at its length at the onset:
    the slide force becomes that of a stiff brake about the jammed length,
    ``F = F₀ + K_b (l_jam − l) − D_b l̇`` (``F₀`` the force at the onset,
    ``K_b`` = 10⁵ N/m, ``D_b`` = 600 N s/m), whatever the motor commands; the
    motor stalls and its current sensor still reports the commanded force.
    The inner plant clips the total to the actuator limit (this brake cannot
    exceed it).

    Parameters
    ----------
    plant: the real plant (MuJoCo or the model).
    spec: ``stuck-leg`` or ``weak-leg`` fault.
    factor: force fraction of a weak leg, in [0, 1).
    brake_stiffness, brake_damping: ``K_b`` [N/m], ``D_b`` [N s/m].
    """

    def __init__(self, plant: Plant, spec: FaultSpec, *, factor: float = 0.5,
                 brake_stiffness: float = 1e5, brake_damping: float = 600.0) -> None:
        if spec.name not in ACTUATOR_FAULTS:
            raise InputError(f"{spec.name} is not an actuator fault ({', '.join(ACTUATOR_FAULTS)})")
        if not 0.0 <= float(factor) < 1.0:
            raise InputError(f"weak-leg factor must be in [0, 1), got {factor}")
        self.inner = plant
        self.design = plant.design
        self.spec = spec
        self.name = f"{getattr(plant, 'name', 'plant')}+{spec}"
        self.factor = float(factor)
        self.brake_stiffness = float(brake_stiffness)
        self.brake_damping = float(brake_damping)
        self._meas: Measurement | None = None
        self._jam: tuple[float, float] | None = None
        self.onset_time: float | None = None

    @property
    def time(self) -> float:
        return self.inner.time

    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        self._meas = self.inner.reset(pose, twist)
        self._jam = None
        self.onset_time = None
        return self._meas

    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        t = self.inner.time
        cmd = check_forces(forces, self.design.actuator.force, t)
        leg = self.spec.leg
        if not self.spec.active(t) or self._meas is None:
            self._jam = None
            self._meas = self.inner.step(cmd, dt)
            return self._meas
        if self.onset_time is None:
            self.onset_time = t
        applied = cmd.copy()
        if self.spec.name == "weak-leg":
            applied[leg] *= self.factor
            self._meas = self.inner.step(applied, dt)
            return self._meas
        prev = self._meas
        if self._jam is None:
            self._jam = (float(prev.leg_lengths[leg]), float(prev.actuator_forces[leg]))
        l_jam, f0 = self._jam
        applied[leg] = f0 + self.brake_stiffness * (l_jam - prev.leg_lengths[leg]) \
            - self.brake_damping * prev.leg_rates[leg]
        m = self.inner.step(applied, dt)
        reported = np.array(m.actuator_forces, dtype=np.float64)
        reported[leg] = cmd[leg]  # the stalled motor's current still says "commanded"
        self._meas = replace(m, actuator_forces=reported)
        return self._meas


class DivergingPlant(Plant):
    """A plant whose state becomes non-finite at the onset.

    ``plant-divergence``: on a MuJoCo plant the velocities in its ``data`` are
    set to NaN before the step, so the plant's own checks raise
    :class:`~stewart.errors.PlantDivergenceError` exactly as for a real
    divergence; any other plant raises it at the onset the same way.
    ``nan-measurement``: the plant steps normally but its sensors report NaN
    (leg lengths, rates and pose) from the onset, so the supervisor sees a
    non-finite measurement (the true state stays finite).
    """

    def __init__(self, plant: Plant, spec: FaultSpec) -> None:
        if spec.name not in PLANT_FAULTS:
            raise InputError(f"{spec.name} is not a plant fault ({', '.join(PLANT_FAULTS)})")
        self.inner = plant
        self.design = plant.design
        self.spec = spec
        self.name = f"{getattr(plant, 'name', 'plant')}+{spec}"
        self.true_measurement: Measurement | None = None
        self.forces_received: list[Array] = []
        #: the true platform poses [m, rad] after each step (what the sensors no longer say)
        self.true_poses: list[Array] = []

    @property
    def time(self) -> float:
        return self.inner.time

    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        m = self.inner.reset(pose, twist)
        self.true_measurement = m
        self.forces_received.clear()
        self.true_poses.clear()
        return m

    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        t = self.inner.time
        self.forces_received.append(np.array(forces, dtype=np.float64))
        if self.spec.active(t) and self.spec.name == "plant-divergence":
            data = getattr(self.inner, "data", None)
            if data is not None and hasattr(data, "qvel"):
                data.qvel[:] = np.nan  # the real plant detects this itself
            else:
                raise PlantDivergenceError(
                    f"{getattr(self.inner, 'name', 'plant')} diverged at t = {t:.6f} s "
                    "(injected: the next state is non-finite)")
        m = self.inner.step(forces, dt)
        self.true_measurement = m
        self.true_poses.append(np.array(m.pose))
        if self.spec.active(t) and self.spec.name == "nan-measurement":
            nan = np.full(6, np.nan)
            return replace(m, leg_lengths=nan, leg_rates=nan.copy(), pose=nan.copy(),
                           twist=nan.copy())
        return m


# ====================================================================== controller


class DivergentAdaptivePID(Controller):
    """The bare adaptive law of docs/derivations_control.md whose γ becomes absurd at the onset.

    Before ``spec.start`` it is exactly the paper-faithful law
    (:func:`stewart.control.adaptive_pid_law`, the pure function of
    :class:`~stewart.control.PaperAdaptivePID`); from then on γ is multiplied
    by ``gamma_factor`` (10⁴): the gains run away within milliseconds.
    """

    name: ClassVar[str] = "paper-adaptive-divergent"
    adaptive: ClassVar[bool] = True

    def __init__(self, spec: FaultSpec, *, dt: float,
                 params: PaperAdaptivePIDParams | None = None,
                 gamma_factor: float = 1e4) -> None:
        if spec.name != "controller-divergence":
            raise InputError(f"{spec.name} is not controller-divergence")
        self.spec = spec
        self.params = params if params is not None else PaperAdaptivePIDParams()
        self.dt = float(dt)
        self.gamma_factor = float(gamma_factor)
        self.gain_bound = self.params.gain_bound
        self._k0 = np.tile(np.asarray(self.params.k0, dtype=np.float64), (6, 1))
        self.reset()

    def reset(self) -> None:
        self._k: Array = self._k0.copy()
        self._integ: Array = np.zeros(6)

    def update(self, t: float, measurement: Measurement, reference: LegReference) -> Array:
        p = self.params
        gamma = p.gamma * (self.gamma_factor if self.spec.active(t) else 1.0)
        u, self._k, self._integ = adaptive_pid_law(
            self._k, self._integ, measurement.leg_lengths, measurement.leg_rates,
            reference.lengths, reference.rates, dt=self.dt, gamma=gamma, lam=p.lam,
            units=p.units, integrator_limit=p.integrator_limit)
        return u

    def state(self) -> dict[str, Array]:
        return {"gains": self._k.copy(), "integrators": self._integ.copy()}

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "fault": str(self.spec), "gamma_factor": self.gamma_factor,
                "gamma": self.params.gamma, "units": self.params.units}


# ====================================================================== wiring


@dataclass(frozen=True)
class Injected:
    """What :func:`apply_injections` produced (None where nothing was given)."""

    specs: tuple[FaultSpec, ...]
    plant: Plant | None
    controller: Controller | None
    reference: Any
    opener: Callable[[LinkConfig], SerialPort] | None

    def describe(self) -> list[str]:
        """One line per fault: what it is and where it entered."""
        where = {**{n: "serial byte stream" for n in SERIAL_FAULTS},
                 **{n: "reference" for n in REFERENCE_FAULTS},
                 **{n: "plant actuators" for n in ACTUATOR_FAULTS},
                 "controller-divergence": "controller", "plant-divergence": "plant state",
                 "nan-measurement": "plant sensors"}
        return [f"injecting {s} into the {where[s.name]}" for s in self.specs]


def apply_injections(specs: Sequence[FaultSpec | str], *, dt: float,
                     plant: Plant | None = None, controller: Controller | None = None,
                     reference: Any = None,
                     opener: Callable[[LinkConfig], SerialPort] | None = None,
                     clock: Callable[[], float] | None = None, seed: int = 0) -> Injected:
    """Wrap the parts of a run for each fault spec (strings are parsed).

    ``dt`` is the control period [s] (for ``controller-divergence``); a fault
    whose target is not given raises :class:`InputError` (e.g. a serial fault
    on a run without a sensor stream).  ``controller-divergence`` replaces the
    controller by :class:`DivergentAdaptivePID` (with the given controller's
    parameters if it is a paper-adaptive one).
    """
    parsed = tuple(s if isinstance(s, FaultSpec) else parse_fault(s) for s in specs)
    for k, s in enumerate(parsed):
        if s.name in SERIAL_FAULTS:
            if opener is None:
                raise InputError(f"{s} needs a sensor stream (a serial port opener), e.g. "
                                 "stewart teleop; stewart run has none")
            opener = faulty_opener(opener, s, clock=clock, seed=seed + k)
        elif s.name in REFERENCE_FAULTS:
            if reference is None:
                raise InputError(f"{s} needs a reference to wrap")
            reference = FaultyReference(reference, s)
        elif s.name in ACTUATOR_FAULTS:
            if plant is None:
                raise InputError(f"{s} needs a plant to wrap")
            plant = FaultyActuatorPlant(plant, s)
        elif s.name in PLANT_FAULTS:
            if plant is None:
                raise InputError(f"{s} needs a plant to wrap")
            plant = DivergingPlant(plant, s)
        else:
            params = getattr(controller, "params", None)
            base = params if type(params) is PaperAdaptivePIDParams else None
            controller = DivergentAdaptivePID(s, dt=dt, params=base)
    return Injected(specs=parsed, plant=plant, controller=controller, reference=reference,
                    opener=opener)


