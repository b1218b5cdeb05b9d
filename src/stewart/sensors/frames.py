"""Wire format of the ADXL335 stream: encode, decode, resynchronise, count.

Every frame is :data:`FRAME_LEN` = 14 bytes, multi-byte fields little-endian
(docs/protocol.md is the normative description; the firmware's
``protocol.h`` the other side)::

    offset  size  field
    0       2     sync  A5 5A
    2       1     type  01 sample | 02 status
    3       1     sample: flags  bits 0-2 log2(oversamples N), bit 6 timer
                                 overrun, bit 7 TX overflow, bits 3-5 zero
                  status: reason 0 boot, 1 rate set, 2 rate rejected,
                                 3 bad command, 4 query reply
    4       2     seq   sample sequence number, uint16, wraps 65535 -> 0
                        (a status frame carries the next sample's number)
    6       6     sample: X, Y, Z = average of N conversions x 16  (uint16,
                          0 .. 16368; 4 fractional bits)
                  status: rate [Hz], actual rate [0.01 Hz], version<<8 | N
    12      2     CRC-16/CCITT-FALSE of bytes 2..11

CRC-16/CCITT-FALSE: polynomial 0x1021, init 0xFFFF, no reflection, no final
XOR (check value of ``b"123456789"`` is 0x29B1); it is exactly
:func:`binascii.crc_hqx` with initial value 0xFFFF, which runs in C.  Its
Hamming distance is 4 at this length, so every 1-, 2- and 3-bit error in a
frame is detected.

:class:`FrameDecoder` takes arbitrary chunks of bytes, finds sync markers
with ``bytes.find`` (so megabytes of garbage cost little), checks the CRC and
the plausibility of every field, and after a rejected candidate resumes the
search one byte later, so a good frame right after garbage is never lost.
:class:`SequenceTracker` classifies sequence numbers (next, gap, duplicate,
jump) with 16-bit wrap-around and keeps the drop statistics.
"""

from __future__ import annotations

import binascii
import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._types import Array
from ..errors import InputError

__all__ = [
    "SYNC",
    "FRAME_LEN",
    "TYPE_SAMPLE",
    "TYPE_STATUS",
    "PROTOCOL_VERSION",
    "COUNT_SCALE",
    "MAX_FIELD",
    "RATE_MIN_HZ",
    "RATE_MAX_HZ",
    "StatusReason",
    "SampleFrame",
    "StatusFrame",
    "Frame",
    "crc16_ccitt_false",
    "encode_sample",
    "encode_status",
    "decode_frame",
    "DecoderStats",
    "FrameDecoder",
    "SeqVerdict",
    "SequenceStats",
    "SequenceTracker",
]

SYNC = b"\xa5\x5a"
FRAME_LEN = 14
TYPE_SAMPLE = 0x01
TYPE_STATUS = 0x02
PROTOCOL_VERSION = 1
#: Counts are sent as the oversample average times 16 (4 fractional bits).
COUNT_SCALE = 16
#: Largest legal count field: 1023 * 16.
MAX_FIELD = 1023 * COUNT_SCALE
MAX_LOG2_OVERSAMPLE = 4
RATE_MIN_HZ = 1
RATE_MAX_HZ = 500

_FLAG_LOG2N = 0x07
_FLAG_RESERVED = 0x38
_FLAG_TIMER_OVERRUN = 0x40
_FLAG_TX_OVERFLOW = 0x80


class StatusReason(enum.IntEnum):
    """Why the firmware sent a status frame."""

    BOOT = 0
    RATE_SET = 1
    RATE_REJECTED = 2
    BAD_COMMAND = 3
    QUERY = 4


@dataclass(frozen=True, kw_only=True, slots=True)
class SampleFrame:
    """One decoded sample frame.

    Attributes
    ----------
    seq: sequence number (uint16, wraps).
    raw: the three count fields as sent, X/Y/Z, in 1/16 count [-].
    oversample: conversions averaged per axis (1, 2, 4, 8, 16).
    timer_overrun: the firmware skipped a sampling tick since the last frame.
    tx_overflow: the firmware dropped a frame (its TX buffer was full).
    """

    seq: int
    raw: tuple[int, int, int]
    oversample: int
    timer_overrun: bool = False
    tx_overflow: bool = False

    @property
    def counts(self) -> Array:
        """Averaged ADC counts X, Y, Z [counts, 0..1023], float64 (3,)."""
        return np.asarray(self.raw, dtype=np.float64) / COUNT_SCALE


@dataclass(frozen=True, kw_only=True, slots=True)
class StatusFrame:
    """One decoded status frame (boot, rate acknowledgement, query reply).

    Attributes
    ----------
    seq: sequence number the next sample frame will carry.
    reason: why it was sent.
    rate_hz: configured sample rate [Hz].
    actual_rate_hz: rate the timer really produces [Hz] (0.01 Hz resolution).
    oversample: conversions averaged per axis at this rate.
    version: protocol version of the firmware.
    """

    seq: int
    reason: StatusReason
    rate_hz: int
    actual_rate_hz: float
    oversample: int
    version: int


Frame = SampleFrame | StatusFrame


def crc16_ccitt_false(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0)."""
    return binascii.crc_hqx(data, 0xFFFF)


def _finish(body: bytes) -> bytes:
    crc = crc16_ccitt_false(body)
    return SYNC + body + crc.to_bytes(2, "little")


def encode_sample(seq: int, raw: Sequence[int] | Array, *,
                  oversample: int = 16, timer_overrun: bool = False,
                  tx_overflow: bool = False) -> bytes:
    """Bytes of a sample frame (what the firmware sends).

    ``raw``: X/Y/Z count fields in 1/16 count (0..16368); ``oversample`` a power
    of two 1..16.
    """
    if oversample not in (1, 2, 4, 8, 16):
        raise InputError(f"oversample {oversample} must be 1, 2, 4, 8 or 16")
    vals = [int(v) for v in raw]
    if len(vals) != 3 or any(not 0 <= v <= MAX_FIELD for v in vals):
        raise InputError(f"raw counts {vals} must be 3 integers in 0..{MAX_FIELD}")
    flags = oversample.bit_length() - 1
    flags |= _FLAG_TIMER_OVERRUN if timer_overrun else 0
    flags |= _FLAG_TX_OVERFLOW if tx_overflow else 0
    body = bytes([TYPE_SAMPLE, flags]) + (int(seq) & 0xFFFF).to_bytes(2, "little")
    body += b"".join(v.to_bytes(2, "little") for v in vals)
    return _finish(body)


def encode_status(seq: int, reason: StatusReason | int, *, rate_hz: int,
                  actual_rate_hz: float, oversample: int,
                  version: int = PROTOCOL_VERSION) -> bytes:
    """Bytes of a status frame."""
    body = bytes([TYPE_STATUS, int(reason)]) + (int(seq) & 0xFFFF).to_bytes(2, "little")
    body += int(rate_hz).to_bytes(2, "little")
    body += int(round(actual_rate_hz * 100)).to_bytes(2, "little")
    body += ((int(version) << 8) | int(oversample)).to_bytes(2, "little")
    return _finish(body)


def _parse(buf: bytes | bytearray, i: int) -> Frame | None:
    """Frame at ``buf[i:i+14]`` (sync already matched) or None if implausible/bad CRC."""
    crc = buf[i + 12] | (buf[i + 13] << 8)
    if binascii.crc_hqx(buf[i + 2:i + 12], 0xFFFF) != crc:
        return None
    kind = buf[i + 2]
    code = buf[i + 3]
    seq = buf[i + 4] | (buf[i + 5] << 8)
    a = buf[i + 6] | (buf[i + 7] << 8)
    b = buf[i + 8] | (buf[i + 9] << 8)
    c = buf[i + 10] | (buf[i + 11] << 8)
    if kind == TYPE_SAMPLE:
        if code & _FLAG_RESERVED:
            return None
        log2n = code & _FLAG_LOG2N
        if log2n > MAX_LOG2_OVERSAMPLE:
            return None
        # the firmware sends sum * 16 / N: a multiple of 16 / N, at most 1023 * 16
        step = COUNT_SCALE >> log2n
        if a > MAX_FIELD or b > MAX_FIELD or c > MAX_FIELD:
            return None
        if a % step or b % step or c % step:
            return None
        return SampleFrame(seq=seq, raw=(a, b, c), oversample=1 << log2n,
                           timer_overrun=bool(code & _FLAG_TIMER_OVERRUN),
                           tx_overflow=bool(code & _FLAG_TX_OVERFLOW))
    if kind == TYPE_STATUS:
        if code > max(StatusReason):
            return None
        version, n = c >> 8, c & 0xFF
        if version != PROTOCOL_VERSION or n not in (1, 2, 4, 8, 16):
            return None
        if not RATE_MIN_HZ <= a <= RATE_MAX_HZ:
            return None
        actual = b / 100.0
        if abs(actual - a) > 0.02 * a + 0.01:
            return None
        return StatusFrame(seq=seq, reason=StatusReason(code), rate_hz=a,
                           actual_rate_hz=actual, oversample=n, version=version)
    return None


def decode_frame(data: bytes | bytearray) -> Frame:
    """Decode exactly one frame; raises :class:`InputError` naming what is wrong."""
    if len(data) != FRAME_LEN:
        raise InputError(f"a frame is {FRAME_LEN} bytes, got {len(data)}")
    if bytes(data[:2]) != SYNC:
        raise InputError(f"frame starts with {bytes(data[:2]).hex()}, expected sync a55a")
    frame = _parse(data, 0)
    if frame is None:
        crc = data[12] | (data[13] << 8)
        calc = crc16_ccitt_false(data[2:12])
        if crc != calc:
            raise InputError(f"frame CRC 0x{crc:04x} does not match the computed 0x{calc:04x}")
        raise InputError(f"frame {bytes(data).hex()} has implausible fields")
    return frame


@dataclass(frozen=True, slots=True)
class DecoderStats:
    """Byte-level statistics of a :class:`FrameDecoder`.

    bytes_in: bytes fed; frames: good frames; rejected: sync candidates that
    failed the CRC or the plausibility checks; discarded_bytes: bytes not part
    of any good frame.
    """

    bytes_in: int
    frames: int
    rejected: int
    discarded_bytes: int


class FrameDecoder:
    """Incremental decoder: feed arbitrary chunks, get the good frames in order.

    Decoding is independent of how the stream is split into chunks.  At most
    ``FRAME_LEN - 1`` bytes are held back between calls.
    """

    __slots__ = ("_buf", "_bytes_in", "_frames", "_rejected", "_discarded")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.reset_stats()

    def reset(self) -> None:
        """Drop buffered bytes (e.g. after a reconnect); keeps the statistics."""
        self._discarded += len(self._buf)
        self._buf.clear()

    def reset_stats(self) -> None:
        """Zero the statistics."""
        self._bytes_in = 0
        self._frames = 0
        self._rejected = 0
        self._discarded = 0

    @property
    def stats(self) -> DecoderStats:
        """Snapshot of the counters."""
        return DecoderStats(self._bytes_in, self._frames, self._rejected, self._discarded)

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Frame]:
        """Append ``chunk`` and return every complete good frame it finishes."""
        self._bytes_in += len(chunk)
        buf = self._buf
        buf += chunk
        out: list[Frame] = []
        pos = 0
        n = len(buf)
        find = buf.find
        while True:
            i = find(SYNC, pos)
            if i < 0:
                # keep a trailing first sync byte: it may start the next frame
                keep = n - 1 if n > pos and buf[n - 1] == SYNC[0] else n
                self._discarded += keep - pos
                pos = keep
                break
            if n - i < FRAME_LEN:
                self._discarded += i - pos
                pos = i
                break
            frame = _parse(buf, i)
            if frame is None:
                self._rejected += 1
                self._discarded += i + 1 - pos
                pos = i + 1
                continue
            self._discarded += i - pos
            out.append(frame)
            pos = i + FRAME_LEN
        if pos:
            del buf[:pos]
        self._frames += len(out)
        return out


class SeqVerdict(enum.Enum):
    """How a sequence number relates to the previous one."""

    FIRST = "first"          #: no previous number (start, after a reset)
    NEXT = "next"            #: previous + 1
    GAP = "gap"              #: previous + 2 .. previous + max_gap + 1: frames lost
    DUPLICATE = "duplicate"  #: equal to the previous: drop it
    JUMP = "jump"            #: anything else: stale, reordered or garbage; drop it
    RESYNC = "resync"        #: follows a JUMP candidate by one: the stream restarted


@dataclass(frozen=True, slots=True)
class SequenceStats:
    """Counters of a :class:`SequenceTracker`.

    accepted: frames passed on; lost: frames missing in gaps; gaps: gap
    events; duplicates; jumps: implausible numbers dropped; resyncs: times the
    tracker followed a restarted stream.
    """

    accepted: int
    lost: int
    gaps: int
    duplicates: int
    jumps: int
    resyncs: int


class SequenceTracker:
    """Classifies 16-bit sequence numbers (wrap 65535 -> 0) and counts drops.

    A number more than ``max_gap + 1`` ahead (or behind) of the last accepted
    one is dropped as a JUMP — a garbage frame that slipped through the CRC
    cannot move the stream — but remembered: if the next number follows it,
    the stream really restarted (e.g. an unnoticed Arduino reset) and the
    tracker re-anchors there (RESYNC).
    """

    __slots__ = ("max_gap", "_last", "_candidate", "_accepted", "_lost", "_gaps",
                 "_dups", "_jumps", "_resyncs")

    def __init__(self, *, max_gap: int = 200) -> None:
        if not 0 <= max_gap < 32767:
            raise InputError(f"max_gap {max_gap} must be within 0..32766 frames")
        self.max_gap = max_gap
        self._last: int | None = None
        self._candidate: int | None = None
        self._accepted = self._lost = self._gaps = 0
        self._dups = self._jumps = self._resyncs = 0

    @property
    def last(self) -> int | None:
        """Last accepted sequence number, or None."""
        return self._last

    def restart(self, next_seq: int | None = None) -> None:
        """Forget the previous number (the device rebooted).

        With ``next_seq`` (from a status frame) the next frame is expected to
        carry it; otherwise any number is accepted as FIRST.
        """
        self._last = None if next_seq is None else (next_seq - 1) & 0xFFFF
        self._candidate = None

    @property
    def stats(self) -> SequenceStats:
        """Snapshot of the counters."""
        return SequenceStats(self._accepted, self._lost, self._gaps, self._dups,
                             self._jumps, self._resyncs)

    def update(self, seq: int) -> SeqVerdict:
        """Classify ``seq``; FIRST, NEXT, GAP and RESYNC mean "accept the frame"."""
        seq &= 0xFFFF
        last = self._last
        if last is None:
            self._last = seq
            self._accepted += 1
            return SeqVerdict.FIRST
        delta = (seq - last) & 0xFFFF
        if delta == 1:
            verdict = SeqVerdict.NEXT
        elif delta == 0:
            self._dups += 1
            return SeqVerdict.DUPLICATE
        elif delta <= self.max_gap + 1:
            verdict = SeqVerdict.GAP
            self._gaps += 1
            self._lost += delta - 1
        else:
            cand = self._candidate
            if cand is not None and ((seq - cand) & 0xFFFF) == 1:
                self._candidate = None
                self._last = seq
                self._resyncs += 1
                self._accepted += 1
                return SeqVerdict.RESYNC
            self._candidate = seq
            self._jumps += 1
            return SeqVerdict.JUMP
        self._candidate = None
        self._last = seq
        self._accepted += 1
        return verdict
