"""Serial link to the ADXL335 firmware: read, trust, time-stamp, reconnect.

:class:`SensorLink` opens a device path (``/dev/ttyACM0``, a pty) or any
pyserial URL (``loop://``, ``socket://host:port``, ``rfc2217://...``), feeds
what it reads to a :class:`~stewart.sensors.frames.FrameDecoder` and passes on
only *trusted* samples:

* **Arduino reset on open.**  Opening the port toggles DTR, the Mega resets
  and its bootloader runs for ≈ 0.5–2 s, possibly printing bytes of its own.
  No frame is trusted until ``trust_after`` (K) consecutive valid frames with
  consecutive sequence numbers have arrived; a boot status frame, a restarted
  sequence, a reconnect or a silence start the count again.
* **Silence** is detected by the frame counter, not by constant data (a still
  sensor legitimately repeats its counts): if no *new* sequence number has
  arrived for ``silence_periods`` frame periods (default 2.5) the link reports
  it, so the report comes within 3 frame periods of the last frame.
* **Unplug**: a read error closes the port; the link tries to reopen it every
  ``reconnect_interval_s`` and reports both events.
* **Timestamps**: each sample gets the host arrival time and a smoothed
  frame-clock time ``t_s`` = sequence number × frame period + an offset that
  tracks the earliest arrivals (USB delivers frames in bursts; the firmware's
  timer does not jitter).

pyserial is an optional dependency (``pip install 'stewart[serial]'``); it is
imported only here, when a link is opened.
"""

from __future__ import annotations

import collections
import enum
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .._types import Array
from ..errors import DependencyError, InputError, LinkError
from .frames import (
    RATE_MAX_HZ,
    RATE_MIN_HZ,
    DecoderStats,
    FrameDecoder,
    SampleFrame,
    SequenceStats,
    SequenceTracker,
    SeqVerdict,
    StatusFrame,
    StatusReason,
)

__all__ = [
    "LinkConfig",
    "LinkState",
    "LinkEvent",
    "LinkStatus",
    "Sample",
    "PollResult",
    "FrameClock",
    "SerialPort",
    "FrameStream",
    "SensorLink",
    "open_serial",
    "rate_command",
]


class SerialPort(Protocol):
    """The part of ``serial.Serial`` the link uses (so tests can fake it)."""

    timeout: float | None

    @property
    def in_waiting(self) -> int: ...

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes) -> int | None: ...

    def close(self) -> None: ...


def open_serial(port: str, *, baudrate: int = 115200, timeout_s: float = 0.01) -> SerialPort:
    """Open ``port`` (device path or pyserial URL) with pyserial.

    Raises :class:`DependencyError` without pyserial and :class:`LinkError` if
    the port cannot be opened.
    """
    try:
        import serial
    except ImportError as exc:  # pragma: no cover - pyserial is in the dev extras
        raise DependencyError(
            "the serial link needs pyserial: pip install 'stewart[serial]' (or pyserial)"
        ) from exc
    try:
        ser = serial.serial_for_url(port, baudrate=baudrate, timeout=timeout_s,
                                    write_timeout=1.0)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise LinkError(
            f"cannot open serial port {port!r}: {exc}; check the cable and the path "
            "(ls /dev/ttyACM* /dev/ttyUSB*), that your user is in the 'dialout' group, "
            "or use --port emulated"
        ) from exc
    return ser


def rate_command(rate_hz: int) -> bytes:
    """The ASCII command that sets the firmware's sample rate: ``R<hz>\\n``."""
    if not isinstance(rate_hz, int | np.integer) or not RATE_MIN_HZ <= int(rate_hz) <= RATE_MAX_HZ:
        raise InputError(
            f"sample rate {rate_hz!r} Hz is outside the firmware's {RATE_MIN_HZ}-{RATE_MAX_HZ} Hz "
            "(integer); choose a rate in that range"
        )
    return b"R%d\n" % int(rate_hz)


@dataclass(frozen=True, kw_only=True)
class LinkConfig:
    """Settings of a :class:`SensorLink`.

    Attributes
    ----------
    port: device path or pyserial URL.
    baudrate: [baud]; the firmware uses 115200.
    expected_rate_hz: frame rate assumed until the firmware reports its own [Hz].
    trust_after: K, consecutive valid frames needed before samples are passed on.
    silence_periods: frame periods without a new frame before the link is
        reported silent [-] (must be < 3).
    startup_timeout_s: time after opening before "no data" is reported [s]
        (covers the Arduino bootloader).
    poll_interval_s: longest a single read blocks [s]; None = a fifth of the
        frame period, within 1–20 ms.
    reconnect: reopen the port after an error (else raise :class:`LinkError`).
    reconnect_interval_s: time between reopen attempts [s].
    max_gap: larger sequence jumps are dropped as implausible [frames].
    max_clock_drift: how fast the frame clock's offset may grow [s/s].
    """

    port: str
    baudrate: int = 115200
    expected_rate_hz: float = 100.0
    trust_after: int = 3
    silence_periods: float = 2.5
    startup_timeout_s: float = 3.0
    poll_interval_s: float | None = None
    reconnect: bool = True
    reconnect_interval_s: float = 0.5
    max_gap: int = 200
    max_clock_drift: float = 2e-4

    def __post_init__(self) -> None:
        if not isinstance(self.port, str) or not self.port:
            raise InputError(f"port {self.port!r} must be a device path or a pyserial URL")
        if not RATE_MIN_HZ <= self.expected_rate_hz <= RATE_MAX_HZ:
            raise InputError(
                f"expected_rate_hz {self.expected_rate_hz} is outside "
                f"{RATE_MIN_HZ}-{RATE_MAX_HZ} Hz"
            )
        if not 1 <= self.trust_after <= 100:
            raise InputError(f"trust_after {self.trust_after} must be within 1..100 frames")
        if not 1.0 < self.silence_periods < 3.0:
            raise InputError(
                f"silence_periods {self.silence_periods} must be within (1, 3) so that a "
                "silent link is reported within 3 frame periods"
            )
        if self.poll_interval_s is not None and not 0 < self.poll_interval_s <= 0.5:
            raise InputError(f"poll_interval_s {self.poll_interval_s} must be in (0, 0.5] s")
        if self.startup_timeout_s <= 0 or self.reconnect_interval_s <= 0:
            raise InputError("startup_timeout_s and reconnect_interval_s must be > 0 s")
        if self.baudrate <= 0:
            raise InputError(f"baudrate {self.baudrate} must be > 0")


class LinkState(enum.Enum):
    """State of a :class:`SensorLink`."""

    CLOSED = "closed"
    SYNCING = "syncing"            #: open, waiting for K consecutive valid frames
    TRUSTED = "trusted"            #: samples are passed on
    SILENT = "silent"              #: no new frame for silence_periods frame periods
    DISCONNECTED = "disconnected"  #: the port failed; reconnecting


@dataclass(frozen=True, kw_only=True, slots=True)
class LinkEvent:
    """Something the link reports: ``kind`` in {"opened", "trusted", "silent",
    "resumed", "device-reset", "disconnected", "reconnected", "no-data",
    "rate"}, at host time ``t_s`` [s] (``time.monotonic`` base)."""

    t_s: float
    kind: str
    message: str


@dataclass(frozen=True, kw_only=True, slots=True)
class Sample:
    """One trusted accelerometer sample.

    Attributes
    ----------
    seq: firmware sequence number (uint16, wraps).
    t_s: frame-clock time [s] on the host's monotonic clock: regular, follows
        the firmware's timer.
    t_arrival_s: host time the bytes were read [s].
    counts: averaged ADC counts X, Y, Z [counts], (3,).
    oversample: conversions averaged per axis.
    lost_before: frames lost immediately before this one.
    """

    seq: int
    t_s: float
    t_arrival_s: float
    counts: Array
    oversample: int
    lost_before: int = 0


@dataclass(frozen=True, kw_only=True, slots=True)
class PollResult:
    """What one :meth:`SensorLink.poll` produced."""

    samples: list[Sample]
    events: list[LinkEvent]
    statuses: list[StatusFrame] = field(default_factory=list)


@dataclass(frozen=True, kw_only=True, slots=True)
class LinkStatus:
    """Snapshot of a link: state, rate and counters."""

    state: LinkState
    port: str
    rate_hz: float
    trusted_samples: int
    reconnects: int
    silences: int
    seconds_since_frame: float | None
    decoder: DecoderStats
    sequence: SequenceStats


class FrameClock:
    """Regular timestamps for frames from their sequence numbers.

    ``t = t0 + n · period + offset``; the offset follows an arrival that is
    earlier than predicted at once and a later one by at most ``max_drift``
    seconds per second (crystal and rounding errors are < 100 ppm), so it
    settles on the least-delayed arrivals and ignores USB burst delays.  An
    arrival more than ``max_lag_s`` late re-anchors the clock (wrong period,
    or a stall), so the stamps never fall far behind.
    """

    def __init__(self, period_s: float, *, max_drift: float = 2e-4,
                 max_lag_s: float = 0.05) -> None:
        self.period_s = float(period_s)
        self.max_drift = float(max_drift)
        self.max_lag_s = float(max_lag_s)
        self._n = 0
        self._t0: float | None = None
        self._last_arrival = 0.0

    def reset(self, period_s: float | None = None) -> None:
        """Forget the anchor (new stream or new rate)."""
        if period_s is not None:
            self.period_s = float(period_s)
        self._t0 = None

    def stamp(self, advance: int, arrival_s: float) -> float:
        """Timestamp [s] of a frame ``advance`` frames after the previous one
        (1 normally, more after a gap), read at ``arrival_s`` [s]."""
        if self._t0 is None:
            self._t0 = arrival_s
            self._n = 0
            self._last_arrival = arrival_s
            return arrival_s
        self._n += advance
        predicted = self._t0 + self._n * self.period_s
        err = arrival_s - predicted
        if err < 0.0 or err > self.max_lag_s:
            self._t0 += err
        else:
            dt = max(arrival_s - self._last_arrival, 0.0)
            self._t0 += min(err, self.max_drift * dt)
        self._last_arrival = arrival_s
        return self._t0 + self._n * self.period_s


Opener = Callable[[LinkConfig], SerialPort]


def _default_opener(config: LinkConfig) -> SerialPort:
    return open_serial(config.port, baudrate=config.baudrate, timeout_s=0.01)


class FrameStream:
    """The protocol half of a sensor link: bytes in, trusted time-stamped samples out.

    Decodes frames (sync, CRC), tracks the sequence (gaps, duplicates, the
    16-bit wrap), trusts the stream after ``trust_after`` consecutive valid
    frames, stamps samples with the frame clock, reports silence by the
    frame counter and follows the firmware's status frames (boot, rate).
    :meth:`ingest` takes chunks of bytes with their arrival times; it needs
    no port (:class:`SensorLink` adds one).  ``clock`` replaces ``time.monotonic``.
    """

    def __init__(self, config: LinkConfig, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self._clock = clock
        self._state = LinkState.CLOSED
        self._decoder = FrameDecoder()
        self._tracker = SequenceTracker(max_gap=config.max_gap)
        self._rate_hz = float(config.expected_rate_hz)
        self._frame_clock = FrameClock(1.0 / self._rate_hz, max_drift=config.max_clock_drift)
        self._run = 0
        self._trusted_samples = 0
        self._reconnects = 0
        self._silences = 0
        self._opened_at = 0.0
        self._last_frame_at: float | None = None
        self._no_data_reported = False
        self._requested_rate: int | None = None
        self._pending: collections.deque[Sample] = collections.deque()
        # Guards the protocol state when a reader thread does the I/O half
        # (SensorLink.read_chunk) and another thread the protocol half (ingest).
        self._lock = threading.RLock()
        self._pending_events: list[LinkEvent] = []
        self._pending_status: list[StatusFrame] = []
        self.events: collections.deque[LinkEvent] = collections.deque(maxlen=1000)

    @property
    def state(self) -> LinkState:
        """Current :class:`LinkState`."""
        return self._state

    @property
    def rate_hz(self) -> float:
        """Frame rate the link expects [Hz] (as last reported by the firmware)."""
        return self._rate_hz

    @property
    def period_s(self) -> float:
        """Frame period [s]."""
        return 1.0 / self._rate_hz

    @property
    def silent(self) -> bool:
        """True while the link is silent or disconnected."""
        return self._state in (LinkState.SILENT, LinkState.DISCONNECTED)

    @property
    def status(self) -> LinkStatus:
        """Snapshot of state and counters."""
        since = None if self._last_frame_at is None else self._clock() - self._last_frame_at
        return LinkStatus(state=self._state, port=self.config.port, rate_hz=self._rate_hz,
                          trusted_samples=self._trusted_samples, reconnects=self._reconnects,
                          silences=self._silences, seconds_since_frame=since,
                          decoder=self._decoder.stats, sequence=self._tracker.stats)

    def _emit(self, kind: str, message: str) -> None:
        ev = LinkEvent(t_s=self._clock(), kind=kind, message=message)
        self.events.append(ev)
        self._pending_events.append(ev)

    def _start_stream(self) -> None:
        now = self._clock()
        self._state = LinkState.SYNCING
        self._decoder.reset()
        self._tracker.restart()
        self._frame_clock.reset()
        self._run = 0
        self._opened_at = now
        self._last_frame_at = None
        self._no_data_reported = False

    def _lose_trust(self) -> None:
        self._run = 0
        if self._state == LinkState.TRUSTED:
            self._state = LinkState.SYNCING

    def _on_status(self, st: StatusFrame) -> None:
        self._pending_status.append(st)
        if st.reason == StatusReason.BOOT:
            self._emit("device-reset", f"firmware (protocol v{st.version}) booted at "
                                       f"{st.rate_hz} Hz; re-establishing trust")
            self._tracker.restart(next_seq=st.seq)
            self._frame_clock.reset()
            self._lose_trust()
            if self._requested_rate is not None and st.rate_hz != self._requested_rate:
                self._write(rate_command(self._requested_rate))
        if st.reason in (StatusReason.BOOT, StatusReason.RATE_SET, StatusReason.QUERY):
            if abs(st.actual_rate_hz - self._rate_hz) > 1e-9:
                self._rate_hz = st.actual_rate_hz
                self._frame_clock.reset(1.0 / self._rate_hz)
                self._emit("rate", f"firmware rate {st.rate_hz} Hz "
                                   f"(actual {st.actual_rate_hz:.2f} Hz, {st.oversample}x "
                                   "oversampling)")

    def _on_sample(self, fr: SampleFrame, arrival: float, out: list[Sample]) -> None:
        prev = self._tracker.last
        verdict = self._tracker.update(fr.seq)
        if verdict in (SeqVerdict.DUPLICATE, SeqVerdict.JUMP):
            return
        self._last_frame_at = arrival
        if self._state == LinkState.SILENT:
            self._emit("resumed", f"frames resumed on {self.config.port} (seq {fr.seq})")
            self._state = LinkState.SYNCING
            self._frame_clock.reset()  # the pause would otherwise bias the clock
        lost = 0
        advance = 1
        if verdict in (SeqVerdict.FIRST, SeqVerdict.RESYNC):
            self._frame_clock.reset()
            self._lose_trust()
            self._run = 1
        elif verdict == SeqVerdict.NEXT:
            self._run += 1
        else:  # GAP: frames were lost, this one is valid
            advance = (fr.seq - (prev if prev is not None else fr.seq)) & 0xFFFF
            lost = advance - 1
            self._run = self._run + 1 if self._state == LinkState.TRUSTED else 1
        t = self._frame_clock.stamp(advance, arrival)
        if self._state == LinkState.SYNCING and self._run >= self.config.trust_after:
            self._state = LinkState.TRUSTED
            self._emit("trusted", f"{self._run} consecutive valid frames: stream trusted")
        if self._state == LinkState.TRUSTED:
            self._trusted_samples += 1
            out.append(Sample(seq=fr.seq, t_s=t, t_arrival_s=arrival, counts=fr.counts,
                              oversample=fr.oversample, lost_before=lost))

    def _check_silence(self, now: float) -> None:
        if self._state in (LinkState.SILENT, LinkState.DISCONNECTED, LinkState.CLOSED):
            return
        if self._last_frame_at is None:
            if not self._no_data_reported and now - self._opened_at > \
                    self.config.startup_timeout_s:
                self._no_data_reported = True
                self._emit("no-data", f"no valid frame from {self.config.port} within "
                                      f"{self.config.startup_timeout_s:.1f} s of opening; "
                                      "is the firmware flashed and the baud rate 115200?")
            return
        limit = self.config.silence_periods * self.period_s
        quiet = now - self._last_frame_at
        if quiet > limit:
            self._silences += 1
            self._state = LinkState.SILENT
            self._run = 0
            self._emit("silent", f"no new frame from {self.config.port} for {quiet * 1e3:.1f} ms "
                                 f"(limit {limit * 1e3:.1f} ms = {self.config.silence_periods} "
                                 f"frame periods); the sensor link is silent")

    def ingest(self, chunks: Iterable[tuple[float, bytes]]) -> PollResult:
        """The protocol half of :meth:`poll`: decode ``chunks`` (from
        :meth:`read_chunk`), update trust, sequence and silence, and return the
        trusted samples and the events since the last call."""
        with self._lock:
            out: list[Sample] = list(self._pending)
            self._pending.clear()
            for arrival, data in chunks:
                if not data:
                    continue
                for fr in self._decoder.feed(data):
                    if isinstance(fr, StatusFrame):
                        self._on_status(fr)
                    else:
                        self._on_sample(fr, arrival, out)
            self._check_silence(self._clock())
            events, self._pending_events = self._pending_events, []
            statuses, self._pending_status = self._pending_status, []
        return PollResult(samples=out, events=events, statuses=statuses)

    def _write(self, data: bytes) -> None:
        """Send bytes to the firmware (a port-less stream cannot)."""
        raise LinkError("this frame stream has no port to write to")


class SensorLink(FrameStream):
    """A trusted, time-stamped stream of samples from the firmware.

    Use as a context manager::

        with SensorLink(LinkConfig(port="/dev/ttyACM0")) as link:
            for sample in link.iter_samples(duration_s=5.0):
                print(sample.seq, sample.counts)

    ``opener`` (tests) replaces pyserial; ``clock`` replaces ``time.monotonic``.
    """

    def __init__(self, config: LinkConfig, *, opener: Opener | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(config, clock=clock)
        self._opener = opener or _default_opener
        self._port: SerialPort | None = None
        self._port_timeout: float | None = None  # what port.timeout was last set to [s]
        self._next_reconnect = 0.0

    def __enter__(self) -> SensorLink:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        """Open the port (raises :class:`LinkError` if it cannot be opened)."""
        if self._port is not None:
            return
        self._port = self._opener(self.config)
        self._port.timeout = self._port_timeout = self.poll_interval_s
        self._start_stream()
        self._emit("opened", f"opened {self.config.port}; waiting for "
                             f"{self.config.trust_after} consecutive valid frames")

    def close(self) -> None:
        """Close the port (idempotent)."""
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except Exception:  # noqa: BLE001 - closing a dead port may fail; it is closed
                pass
        self._state = LinkState.CLOSED

    @property
    def poll_interval_s(self) -> float:
        """Longest a single read blocks [s]."""
        if self.config.poll_interval_s is not None:
            return self.config.poll_interval_s
        return min(max(0.2 * self.period_s, 0.001), 0.02)

    @property
    def bytes_waiting(self) -> int:
        """Bytes the port has received and the link not yet read (0 if closed)."""
        if self._port is None:
            return 0
        try:
            return int(self._port.in_waiting)
        except Exception:  # noqa: BLE001 - a dead port reports nothing waiting
            return 0

    def _read_bytes(self, timeout_s: float | None) -> bytes:
        port = self._port
        if port is None:
            raise LinkError(f"serial port {self.config.port} is not open")
        waiting = port.in_waiting
        if waiting == 0 and timeout_s == 0:
            return b""
        timeout = self.poll_interval_s if timeout_s is None else timeout_s
        # pyserial reconfigures the port (tcsetattr) on every timeout assignment,
        # even to the same value: set it only when it changes, so a reader that
        # blocks on the port costs one read per wake-up (docs/performance.md)
        if timeout != self._port_timeout:
            port.timeout = timeout
            self._port_timeout = timeout
        return port.read(max(1, min(waiting, 4096)))

    def _handle_port_error(self, exc: BaseException) -> None:
        self.close()
        self._state = LinkState.DISCONNECTED
        self._next_reconnect = self._clock() + self.config.reconnect_interval_s
        self._emit("disconnected", f"{self.config.port}: {exc}; "
                                   + ("reconnecting" if self.config.reconnect
                                      else "reconnect is off"))
        if not self.config.reconnect:
            raise LinkError(
                f"serial port {self.config.port} failed ({exc}); check the cable, or enable "
                "reconnect"
            ) from exc

    def _try_reconnect(self) -> float:
        """Reopen the port when it is time; returns how long to wait first [s]."""
        now = self._clock()
        if now < self._next_reconnect:
            return min(self.poll_interval_s, max(self._next_reconnect - now, 0.0))
        try:
            port = self._opener(self.config)
        except LinkError as exc:
            self._next_reconnect = now + self.config.reconnect_interval_s
            self.events.append(LinkEvent(t_s=now, kind="reconnect-failed", message=str(exc)))
            return 0.0
        port.timeout = self._port_timeout = self.poll_interval_s
        self._port = port
        self._reconnects += 1
        self._start_stream()
        self._emit("reconnected", f"reopened {self.config.port}; waiting for "
                                  f"{self.config.trust_after} consecutive valid frames")
        if self._requested_rate is not None:
            self._write(rate_command(self._requested_rate))
        return 0.0

    def poll(self, timeout_s: float | None = None) -> PollResult:
        """Read what is available and return the trusted samples and the events
        since the last call.  Waits for data at most ``timeout_s`` [s]
        (default :attr:`poll_interval_s`; 0 = do not wait, for a 1 kHz loop).

        The same as :meth:`ingest` of one :meth:`read_chunk`."""
        return self.ingest((self.read_chunk(timeout_s),))

    def read_chunk(self, timeout_s: float | None = None) -> tuple[float, bytes]:
        """The I/O half of :meth:`poll`: reconnect a lost port when it is time,
        then read the bytes that arrive within ``timeout_s`` [s].

        Returns ``(arrival [s, link clock], data)``; ``data`` may be empty.  A
        reader thread calls this and hands the chunks to the thread that calls
        :meth:`ingest`, so the reader holds the interpreter lock only for the
        read itself (docs/teleop.md, "reading the link")."""
        if timeout_s is not None and not 0 <= timeout_s <= 1.0:
            raise InputError(f"poll timeout_s {timeout_s} must be within 0-1 s")
        wait = 0.0
        with self._lock:
            if self._state == LinkState.CLOSED:
                raise LinkError("the link is closed; call open() first")
            if self._state == LinkState.DISCONNECTED:
                wait = self._try_reconnect()
            port = self._port
        if port is None:
            if wait > 0.0:
                time.sleep(wait)
            return self._clock(), b""
        try:
            data = self._read_bytes(timeout_s)
        except Exception as exc:  # noqa: BLE001 - SerialException, OSError, ...
            with self._lock:
                self._handle_port_error(exc)
            data = b""
        return self._clock(), data

    def iter_samples(self, duration_s: float | None = None,
                     on_event: Callable[[LinkEvent], Any] | None = None) -> Iterator[Sample]:
        """Yield trusted samples for ``duration_s`` [s] (forever if None)."""
        end = None if duration_s is None else self._clock() + duration_s
        while end is None or self._clock() < end:
            res = self.poll()
            if on_event is not None:
                for ev in res.events:
                    on_event(ev)
            yield from res.samples

    def read_samples(self, count: int, timeout_s: float) -> list[Sample]:
        """Exactly ``count`` trusted samples, or :class:`LinkError` after ``timeout_s`` [s]."""
        got: list[Sample] = []
        end = self._clock() + timeout_s
        while len(got) < count:
            if self._clock() > end:
                raise LinkError(
                    f"only {len(got)} of {count} samples from {self.config.port} within "
                    f"{timeout_s:.2f} s (state {self._state.value}); check the sensor link"
                )
            got.extend(self.poll().samples)
        self._pending.extendleft(reversed(got[count:]))
        return got[:count]

    def command(self, data: bytes, *, accept: Callable[[StatusFrame], bool] | None = None,
                timeout_s: float = 1.0) -> StatusFrame:
        """Send raw command bytes (e.g. ``b"R50\\n"``, ``b"Q\\n"``) and return the first
        status frame that ``accept`` accepts (any, by default).  Samples read
        meanwhile are kept for the next :meth:`poll`.  Raises :class:`LinkError`
        without a reply within ``timeout_s`` [s] (on the link's clock)."""
        self._write(data)
        end = self._clock() + timeout_s
        while self._clock() < end:
            res = self.poll()
            self._pending.extend(res.samples)
            self._pending_events.extend(res.events)
            for st in res.statuses:
                if accept is None or accept(st):
                    return st
        raise LinkError(
            f"no reply to {data!r} from {self.config.port} within {timeout_s:.2f} s; "
            "is the adxl335_stream firmware running?"
        )

    def set_rate(self, rate_hz: int, timeout_s: float = 1.0) -> StatusFrame:
        """Set the firmware's sample rate [Hz] (1–500); returns its acknowledgement.

        Raises :class:`InputError` for a rate out of range, :class:`LinkError` if
        the firmware rejects it or does not answer within ``timeout_s`` [s].
        """
        cmd = rate_command(rate_hz)
        st = self.command(cmd, accept=lambda s: s.reason in (StatusReason.RATE_SET,
                                                             StatusReason.RATE_REJECTED),
                          timeout_s=timeout_s)
        if st.reason == StatusReason.RATE_REJECTED:
            raise LinkError(f"the firmware rejected rate {rate_hz} Hz (kept {st.rate_hz} Hz)")
        self._requested_rate = int(rate_hz)
        return st

    def query(self, timeout_s: float = 1.0) -> StatusFrame:
        """Ask the firmware for its status (rate, oversampling, version)."""
        return self.command(b"Q\n", accept=lambda s: s.reason == StatusReason.QUERY,
                            timeout_s=timeout_s)

    def _write(self, data: bytes) -> None:  # the port half of the boot/rate handling
        if self._port is None:
            raise LinkError(f"serial port {self.config.port} is not open")
        try:
            self._port.write(data)
        except Exception as exc:  # noqa: BLE001 - pyserial raises several types
            self._handle_port_error(exc)
