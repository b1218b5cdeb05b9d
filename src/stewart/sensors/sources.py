"""Sensor sources of a live session: the device a :class:`~stewart.sensors.link.SensorLink`
opens and, for a simulated sensor, its true tilt.

``port`` (docs/teleop.md): ``"emulated"`` (the pure-Python firmware model on
a pty, in a child process), ``"hil"`` (the real firmware ELF on simavr, paced
to the wall clock, in a child process), a device path (``/dev/ttyACM0``) or
a pyserial URL.  :func:`open_source` starts the one named; ``close()`` stops
it.  A simulated source knows its motion (:data:`MOTIONS`) and the monotonic
time at which the motion's time is 0, so :class:`SensorTruth` can say what
the sensor really did at each loop time (the reports' lag and residual).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._types import Array
from ..errors import InputError, SensorError
from .emulator import TiltFunction, cone_tilt, paper_tilt, still_tilt
from .link import LinkConfig, open_serial

if TYPE_CHECKING:
    from .link import SerialPort

__all__ = [
    "MOTIONS",
    "MOTION_FORMULAS",
    "SensorSource",
    "SerialSource",
    "EmulatedSource",
    "HilSource",
    "SensorTruth",
    "open_source",
    "serial_opener",
]


#: Motions of a simulated sensor (``--motion``): tilt(t [s]) -> (roll, pitch) [rad].
MOTIONS: dict[str, TiltFunction] = {"paper": paper_tilt, "cone": cone_tilt,
                                    "still": still_tilt}

#: What each motion is, for the summary and the docs.
MOTION_FORMULAS = {"paper": "roll = pi/6 sin(2 t), pitch = 0 (the paper's eq. 33)",
                   "cone": "roll = 15 deg sin(2 t), pitch = 15 deg cos(2 t)",
                   "still": "roll = 0, pitch = 0"}


@dataclass(frozen=True, slots=True)
class SensorTruth:
    """What a simulated sensor really did: its motion and clocks.

    ``offset_s`` is the monotonic time [s] at which the motion's time is 0,
    ``anchor_s`` the monotonic time of the loop's time 0 (docs/teleop.md,
    "Clock").
    """

    motion: str
    offset_s: float
    anchor_s: float

    def tilt(self, t_loop: Array) -> tuple[Array, Array]:
        """True roll, pitch [rad] at loop times ``t_loop`` [s]."""
        fn = MOTIONS[self.motion]
        tm = np.asarray(t_loop, dtype=np.float64) + (self.anchor_s - self.offset_s)
        rp = np.array([fn(float(x)) for x in tm]).reshape(-1, 2)
        return rp[:, 0], rp[:, 1]


class SensorSource:
    """An open sensor source: the device to open and, if simulated, its truth."""

    kind: str = "serial"
    device: str = ""
    motion: str | None = None

    def truth_offset(self) -> float | None:
        """Monotonic time [s] at which the simulated sensor's motion time is 0."""
        return None

    def truth(self, anchor: float | None) -> SensorTruth | None:
        """The simulated sensor's truth against a loop anchored at ``anchor``
        (monotonic [s]); None for real hardware or before the clocks are known."""
        offset = self.truth_offset()
        if self.motion is None or offset is None or anchor is None:
            return None
        return SensorTruth(motion=self.motion, offset_s=offset, anchor_s=anchor)

    #: True for a source that a simulated clock can step (:meth:`advance`).
    steppable = False

    def advance(self, now: float) -> None:
        """Write what the device sends by ``now`` [s] (a simulated clock only)."""
        raise InputError(f"a {self.kind} sensor cannot run on a simulated clock; use the "
                         "emulated sensor (--port emulated)")

    def close(self) -> None:
        """Stop the emulator / harness."""


class SerialSource(SensorSource):
    """A real device (a path or a pyserial URL): nothing to start."""

    def __init__(self, port: str) -> None:
        self.kind = "serial"
        self.device = port


class EmulatedSource(SensorSource):
    """The firmware emulator on a pty: in a child process on the wall clock, or
    stepped by the session (``stepped=True``: a simulated clock)."""

    def __init__(self, motion: str, *, stepped: bool = False) -> None:
        from .emulator import EMULATED_PART, EmulatorConfig, SensorEmulator

        self.kind = "emulated"
        self.motion = motion
        self.steppable = stepped
        # On the wall clock a child process, like the HIL's simavr: an emulator
        # thread here would compete with the control loop for the interpreter
        # lock.  Stepped, it writes its frames on the control thread (advance).
        self._emu = SensorEmulator(EmulatorConfig(model=EMULATED_PART, tilt=MOTIONS[motion]),
                                   isolation="thread" if stepped else "process")
        self._emu.start()
        self._t0 = self._emu.start_time_monotonic
        self.device = self._emu.port

    def truth_offset(self) -> float | None:
        return self._t0

    def advance(self, now: float) -> None:
        if not self.steppable:
            super().advance(now)
        self._emu.advance(now)

    def close(self) -> None:
        self._emu.stop()


class HilSource(SensorSource):
    """The real firmware on simavr (a child process, paced to the wall clock).

    Its truth clock is estimated from the emulated time the harness reports;
    a daemon thread refines the estimate every ``refine_every_s`` until
    :meth:`close`.
    """

    def __init__(self, motion: str, *, refine_every_s: float = 0.05) -> None:
        from .device import DeviceProcess
        from .emulator import EMULATED_PART
        from .hil import HilConfig

        self.kind = "hil"
        self.motion = motion
        # The harness's feeder (ADC voltages every 10 ms of emulated time) runs
        # in a child process with it: not a thread beside the control loop.
        self._h = DeviceProcess("hil", HilConfig(model=EMULATED_PART, tilt=MOTIONS[motion],
                                                 realtime=True, trace_uart=False))
        self._h.start()
        self.device = self._h.get("pty_path")
        self._offset = math.inf
        self._lock = threading.Lock()
        self.refine()
        self._every = float(refine_every_s)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._refine_until_closed, daemon=True,
                                        name="stewart-teleop-hil-clock")
        self._thread.start()

    def truth_offset(self) -> float | None:
        with self._lock:
            return None if not math.isfinite(self._offset) else self._offset

    def refine(self) -> None:
        """Improve the truth clock estimate (one query of the harness)."""
        # The harness reports the emulated time it reached (an "AT" line, read by
        # its feeder thread); reading it later can only make monotonic − emulated
        # larger than the true offset, so the minimum converges to it.
        try:
            t_emu = float(self._h.get("emulated_time_s"))
        except SensorError:  # stopped (the session is ending): the estimate stands
            return
        now = time.monotonic()
        if t_emu > 0.0:
            with self._lock:
                self._offset = min(self._offset, now - t_emu)

    def _refine_until_closed(self) -> None:
        while not self._stop.wait(self._every):
            self.refine()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._h.stop()


def open_source(port: str, motion: str, *, stepped: bool = False) -> SensorSource:
    """Start the source ``port`` names (``"emulated"``, ``"hil"``, else a device);
    ``motion`` is what a simulated sensor does (a key of :data:`MOTIONS`);
    ``stepped``: the emulator, stepped by a simulated clock (others refuse)."""
    if port == "emulated":
        return EmulatedSource(motion, stepped=stepped)
    if stepped:
        raise InputError(f"port {port!r} cannot run on a simulated clock (it has its own "
                         "time); use --port emulated")
    if port == "hil":
        return HilSource(motion)
    return SerialSource(port)


def serial_opener(config: LinkConfig) -> SerialPort:
    """The link's port opener for a live session (10 ms read timeout)."""
    return open_serial(config.port, baudrate=config.baudrate, timeout_s=0.01)
