"""A pure-Python stand-in for the Arduino firmware, on a pseudo-terminal.

For users without the AVR toolchain (``--port emulated``, the CLI default):
:class:`SensorEmulator` opens a pty pair (``os.openpty``), and a thread writes
the firmware's frames to it at the firmware's rate, with counts from the
ADXL335 model (:mod:`stewart.sensors.adxl335`) for a tilt function of time.
It answers the same ``R<hz>`` and ``Q`` commands with the same status frames,
picks the same timer rate and oversampling (:func:`firmware_timing`) and
averages the same way.  The host opens :attr:`SensorEmulator.port` with
pyserial like a real board.

It is a model of the firmware, not the firmware: the hardware-in-the-loop
tests run the real ELF on simavr (:mod:`stewart.sensors.hil`) instead.

**Isolation.**  With ``isolation="process"`` the emulator runs in a child
process (:class:`~stewart.sensors.device.DeviceProcess`), as simavr does: a
device is not a thread of the host.  A thread that wakes every ≤ 2 ms competes
for the interpreter lock with a 1 kHz control loop in the same process and,
on the slower machines of our kind, doubles a bare ``mj_step``'s median
(docs/performance.md, "live teleoperation").  ``stewart teleop`` uses the
process; tests of the emulator's own behaviour may use the thread.
"""

from __future__ import annotations

import fcntl
import math
import os
import struct
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..errors import InputError
from .adxl335 import Adxl335Model, gravity_from_tilt
from .frames import (
    COUNT_SCALE,
    RATE_MAX_HZ,
    RATE_MIN_HZ,
    StatusReason,
    encode_sample,
    encode_status,
)

if TYPE_CHECKING:
    from .device import DeviceProcess

__all__ = [
    "EMULATED_PART",
    "TiltFunction",
    "paper_tilt",
    "cone_tilt",
    "still_tilt",
    "Isolation",
    "firmware_timing",
    "EmulatorConfig",
    "SensorEmulator",
    "F_CPU_HZ",
]

#: tilt(t [s]) -> (roll [rad], pitch [rad]) of the sensor.
TiltFunction = Callable[[float], tuple[float, float]]

#: ATmega2560 clock on the Arduino Mega [Hz].
F_CPU_HZ = 16_000_000
_PRESCALERS = (1, 8, 64, 256, 1024)
_CYCLES_PER_CONVERSION = 13 * 128


#: The simulated part behind ``--port emulated`` and ``--port hil``: offsets
#: and sensitivity errors typical of a breakout, so calibration has work to do.
EMULATED_PART = Adxl335Model(offset_v=np.array([0.040, -0.025, 0.060]),
                             scale_error=np.array([0.02, -0.015, 0.01]),
                             cross_axis=np.array([[0.0, 0.004, -0.003],
                                                  [0.002, 0.0, 0.005],
                                                  [-0.004, 0.003, 0.0]]))

def paper_tilt(t_s: float) -> tuple[float, float]:
    """The paper's eq. (33) as a sensor motion: roll = π/6 sin 2t, pitch 0."""
    return (math.pi / 6.0) * math.sin(2.0 * t_s), 0.0


def cone_tilt(t_s: float) -> tuple[float, float]:
    """A sensor tracing a cone: roll = 15° sin 2t, pitch = 15° cos 2t [rad]."""
    a = math.radians(15.0)
    return a * math.sin(2.0 * t_s), a * math.cos(2.0 * t_s)


def still_tilt(t_s: float) -> tuple[float, float]:
    """A level sensor at rest."""
    return 0.0, 0.0


def firmware_timing(rate_hz: int) -> tuple[float, int]:
    """(actual rate [Hz], oversamples per axis) the firmware uses for ``rate_hz``.

    The same arithmetic as ``configure_rate`` in adxl335_stream.c: Timer1 CTC
    with the smallest prescaler whose TOP fits 16 bits; N = the largest power
    of two ≤ 16 whose 3·N conversions (1664 cycles each) fit in 3/4 of a period.
    """
    if not RATE_MIN_HZ <= rate_hz <= RATE_MAX_HZ:
        raise InputError(f"rate {rate_hz} Hz outside {RATE_MIN_HZ}-{RATE_MAX_HZ} Hz")
    ticks = presc = 0
    for presc in _PRESCALERS:
        tick_hz = F_CPU_HZ // presc
        ticks = (tick_hz + rate_hz // 2) // rate_hz
        if ticks <= 65536:
            break
    period_cycles = ticks * presc
    n = 16
    while n > 1 and 3 * n * _CYCLES_PER_CONVERSION > period_cycles // 4 * 3:
        n //= 2
    centi = (F_CPU_HZ * 100 + period_cycles // 2) // period_cycles
    return centi / 100.0, n


@dataclass(frozen=True, kw_only=True)
class EmulatorConfig:
    """Settings of a :class:`SensorEmulator`.

    Attributes
    ----------
    rate_hz: initial sample rate [Hz] (the firmware boots at 100).
    model: the ADXL335 part.
    tilt: roll/pitch [rad] as a function of time since start [s].
    seed: noise seed (None: fresh entropy).
    adc_noise_counts: ADC transition noise RMS [counts].
    aref_v: ADC reference [V]; None = the sensor supply (ratiometric wiring).
    boot_garbage: bytes sent before the boot frame (a bootloader's output).
    """

    rate_hz: int = 100
    model: Adxl335Model = field(default_factory=Adxl335Model)
    tilt: TiltFunction = paper_tilt
    seed: int | None = 0
    adc_noise_counts: float = 0.3
    aref_v: float | None = None
    boot_garbage: bytes = b""

    def __post_init__(self) -> None:
        firmware_timing(self.rate_hz)  # validates the range
        if self.adc_noise_counts < 0:
            raise InputError(f"adc_noise_counts {self.adc_noise_counts} must be >= 0")


#: Bytes a pty's input queue holds before the line discipline throttles it.
_TTY_QUEUE_BYTES = 4095
#: How long :meth:`SensorEmulator.advance` waits for its bytes to be readable [s].
_DELIVERY_TIMEOUT_S = 1.0


def _readable(fd: int) -> int:
    """Bytes waiting in a tty's input queue (``FIONREAD``), 0 if it cannot say."""
    try:
        raw = fcntl.ioctl(fd, termios.FIONREAD, b"\0\0\0\0")
    except OSError:
        return 0
    return int(struct.unpack("i", raw)[0])


#: Where the emulator runs: a thread of this process, or a child process.
Isolation = Literal["thread", "process"]

class SensorEmulator:
    """The firmware's protocol on a pty, driven by the ADXL335 model.

    ``start()`` opens the pty and the thread (or the child process, see the
    module doc); :attr:`port` is the path to give to
    :class:`~stewart.sensors.link.SensorLink`.  ``pause()``/``resume()`` stop
    and restart the frames (a silent link), ``inject(data)`` writes raw bytes
    (garbage) into the stream.  In a child process the tilt function must be
    picklable (a module-level function such as :func:`paper_tilt`).
    """

    def __init__(self, config: EmulatorConfig | None = None, *,
                 isolation: Isolation = "thread") -> None:
        if isolation not in ("thread", "process"):
            raise InputError(f"isolation {isolation!r} must be 'thread' or 'process'")
        self.isolation: Isolation = isolation
        self._device: DeviceProcess | None = None
        self.config = config or EmulatorConfig()
        self._master = -1
        self._slave = -1
        self._port = ""
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._lock = threading.Lock()
        self._inject: list[bytes] = []
        self._rate = self.config.rate_hz
        self._seq = 0
        self._rng = np.random.default_rng(self.config.seed)
        self._t0 = 0.0
        self._tilt: TiltFunction = self.config.tilt
        self._frames_sent = 0
        self._bytes_dropped = 0
        self._rx = bytearray()
        self._next_t = 0.0
        self._bytes_written = 0

    @property
    def port(self) -> str:
        """Path of the pty's slave side (open it like /dev/ttyACM0)."""
        if not self._port:
            raise InputError("the emulator is not started; call start() first")
        return self._port

    @property
    def rate_hz(self) -> int:
        """Current sample rate [Hz]."""
        return int(self._device.get("rate_hz")) if self._device is not None else self._rate

    @property
    def frames_sent(self) -> int:
        """Sample frames written so far."""
        return int(self._device.get("frames_sent")) if self._device is not None \
            else self._frames_sent

    @property
    def bytes_dropped(self) -> int:
        """Bytes dropped because nobody read the pty (like USB CDC)."""
        return int(self._device.get("bytes_dropped")) if self._device is not None \
            else self._bytes_dropped

    @property
    def start_time_monotonic(self) -> float:
        """``time.monotonic()`` [s] at which the tilt function's time was 0 (the
        clock is system-wide, so this holds for a child process too)."""
        return self._t0


    def __enter__(self) -> SensorEmulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        """Open the pty and start streaming."""
        if self.isolation == "process":
            self._start_child()
            return
        if self._thread is not None:
            return
        self._master, self._slave = os.openpty()
        # raw, no echo: otherwise the line discipline echoes our own frames
        # back to us and rewrites bytes such as 0x0A
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self._port = os.ttyname(self._slave)
        self._stop.clear()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="stewart-sensor-emulator",
                                        daemon=True)
        self._thread.start()

    def _start_child(self) -> None:
        if self._device is not None:
            return
        from .device import DeviceProcess

        device = DeviceProcess("emulator", self.config)
        device.start()
        self._device = device
        self._port = device.get("port")
        self._t0 = device.get("start_time_monotonic")

    def _stop_child(self) -> None:
        device, self._device = self._device, None
        if device is not None:
            device.stop()

    def stop(self) -> None:
        """Stop the thread (or the child process) and close the pty."""
        if self.isolation == "process":
            self._stop_child()
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1

    def pause(self) -> None:
        """Stop sending frames (the link should report silence)."""
        if self._device is not None:
            self._device.call("pause")
            return
        self._paused.set()

    def resume(self) -> None:
        """Send frames again."""
        if self._device is not None:
            self._device.call("resume")
            return
        self._paused.clear()

    def set_tilt(self, tilt: TiltFunction) -> None:
        """Move the emulated sensor: ``tilt(t)`` from now on (t since start [s])."""
        if self._device is not None:
            self._device.call("set_tilt", tilt)
            return
        with self._lock:
            self._tilt = tilt

    def inject(self, data: bytes) -> None:
        """Write ``data`` into the stream before the next frame."""
        if self._device is not None:
            self._device.call("inject", bytes(data))
            return
        with self._lock:
            self._inject.append(bytes(data))

    # ---- the thread ----
    def _write(self, data: bytes) -> None:
        try:
            n = os.write(self._master, data)
        except BlockingIOError:
            n = 0
        except OSError:
            return
        self._bytes_written += n
        if n < len(data):
            self._bytes_dropped += len(data) - n  # nobody reads: drop like USB CDC

    def _status(self, reason: StatusReason) -> bytes:
        actual, n = firmware_timing(self._rate)
        return encode_status(self._seq, reason, rate_hz=self._rate, actual_rate_hz=actual,
                             oversample=n)

    def _handle(self, line: bytes) -> None:
        cmd = line.strip().decode("ascii", "replace")
        if cmd == "Q":
            self._write(self._status(StatusReason.QUERY))
        elif cmd.startswith("R") and 2 <= len(cmd) <= 4 and cmd[1:].isdigit():
            hz = int(cmd[1:])
            if RATE_MIN_HZ <= hz <= RATE_MAX_HZ:
                self._rate = hz
                self._write(self._status(StatusReason.RATE_SET))
            else:
                self._write(self._status(StatusReason.RATE_REJECTED))
        elif cmd:
            self._write(self._status(StatusReason.BAD_COMMAND))

    def _sample(self, t: float) -> bytes:
        _, n = firmware_timing(self._rate)
        with self._lock:
            tilt = self._tilt
        roll, pitch = tilt(t)
        g = gravity_from_tilt(roll, pitch)
        counts = self.config.model.sample_counts(
            g, self._rng, oversample=n, adc_noise_counts=self.config.adc_noise_counts,
            aref_v=self.config.aref_v)
        raw = tuple(int(round(c * COUNT_SCALE)) for c in counts)
        frame = encode_sample(self._seq, (raw[0], raw[1], raw[2]), oversample=n)
        self._seq = (self._seq + 1) & 0xFFFF
        return frame

    def _boot(self) -> None:
        if self.config.boot_garbage:
            self._write(self.config.boot_garbage)
        self._write(self._status(StatusReason.BOOT))
        self._rx = bytearray()
        self._next_t = time.monotonic()

    def _step(self, now: float) -> None:
        """Answer the commands received, write injected bytes and every sample
        frame due by ``now`` [s, on the clock the frames are scheduled on]."""
        try:
            data = os.read(self._master, 256)
        except (BlockingIOError, OSError):
            data = b""
        if data:
            rx = self._rx
            rx += data
            while b"\n" in rx or b"\r" in rx:
                cut = min(i for i in (rx.find(b"\n"), rx.find(b"\r")) if i >= 0)
                line = bytes(rx[:cut])
                del rx[:cut + 1]
                self._handle(line)
        with self._lock:
            pending, self._inject = self._inject, []
        for chunk in pending:
            self._write(chunk)
        while now >= self._next_t:
            actual, _ = firmware_timing(self._rate)
            period = 1.0 / actual
            if not self._paused.is_set():
                self._write(self._sample(self._next_t - self._t0))
                self._frames_sent += 1
            self._next_t += period
            if now - self._next_t > 0.5:  # the host stalled us: do not burst to catch up
                self._next_t = now + period

    def _run(self) -> None:
        self._boot()
        while not self._stop.is_set():
            self._step(time.monotonic())
            time.sleep(max(0.0, min(self._next_t - time.monotonic(), 0.002)))

    # ---- a simulated clock ----
    def advance(self, now: float) -> None:
        """Take the emulator off the wall clock and bring it to ``now`` [s].

        For a session on a simulated clock (docs/teleop.md, "Simulated clock"):
        the first call stops the thread (which paced the frames on
        ``time.monotonic`` until then: the link's start-up handshake); from then
        on the frames due by ``now`` — the session's simulated monotonic time —
        are written by this call, on the caller's thread, so a session is
        deterministic and never late.  Thread isolation only.
        """
        if self.isolation != "thread":
            raise InputError("SensorEmulator.advance needs isolation='thread' (the frames "
                             "are written on the caller's thread)")
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._master < 0:
            raise InputError("the emulator is not started; call start() first")
        before = self._bytes_written
        waiting = _readable(self._slave)
        self._step(now)
        # The kernel moves pty bytes from the master to the slave's input queue
        # in a worker of its own, later: on a loaded machine tens of ms later,
        # which an unpaced loop would see as a silent sensor.  Wait until what
        # was written is readable, so a simulated session sees each frame at
        # the tick that wrote it (bounded: a full queue drops like USB CDC).
        expected = min(waiting + self._bytes_written - before, _TTY_QUEUE_BYTES)
        deadline = time.monotonic() + _DELIVERY_TIMEOUT_S
        while _readable(self._slave) < expected and time.monotonic() < deadline:
            time.sleep(50e-6)
