"""Frame codec: CRC, round trips, bit flips, garbage, chunking, sequence numbers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stewart.errors import InputError
from stewart.sensors.frames import (
    FRAME_LEN,
    MAX_FIELD,
    SYNC,
    FrameDecoder,
    SampleFrame,
    SequenceTracker,
    SeqVerdict,
    StatusFrame,
    StatusReason,
    crc16_ccitt_false,
    decode_frame,
    encode_sample,
    encode_status,
)


def crc_reference(data: bytes) -> int:
    """Bit-by-bit CRC-16/CCITT-FALSE, written from the definition."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def test_crc_check_value_and_worked_example() -> None:
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    # the worked example of docs/protocol.md
    frame = encode_sample(0x0102, (8176, 8192, 9808), oversample=16)
    assert frame.hex(" ") == "a5 5a 01 04 02 01 f0 1f 00 20 50 26 96 19"
    assert crc16_ccitt_false(frame[2:12]) == 0x1996


@given(st.binary(min_size=0, max_size=64))
def test_crc_matches_bitwise_definition(data: bytes) -> None:
    assert crc16_ccitt_false(data) == crc_reference(data)


samples = st.builds(
    lambda seq, n, raw, ov, tx: (seq, n, tuple(r - r % (16 // n) for r in raw), ov, tx),
    st.integers(0, 0xFFFF), st.sampled_from([1, 2, 4, 8, 16]),
    st.tuples(*[st.integers(0, MAX_FIELD)] * 3), st.booleans(), st.booleans())


@given(samples)
def test_sample_round_trip(args: tuple) -> None:
    seq, n, raw, ov, tx = args
    data = encode_sample(seq, raw, oversample=n, timer_overrun=ov, tx_overflow=tx)
    assert len(data) == FRAME_LEN and data[:2] == SYNC
    fr = decode_frame(data)
    assert fr == SampleFrame(seq=seq, raw=raw, oversample=n, timer_overrun=ov, tx_overflow=tx)
    assert np.allclose(fr.counts, np.asarray(raw) / 16)


@given(st.integers(0, 0xFFFF), st.sampled_from(list(StatusReason)), st.integers(1, 500),
       st.sampled_from([1, 2, 4, 8, 16]))
def test_status_round_trip(seq: int, reason: StatusReason, rate: int, n: int) -> None:
    fr = decode_frame(encode_status(seq, reason, rate_hz=rate, actual_rate_hz=rate, oversample=n))
    assert fr == StatusFrame(seq=seq, reason=reason, rate_hz=rate, actual_rate_hz=float(rate),
                             oversample=n, version=1)


def test_decode_frame_errors_name_the_problem() -> None:
    good = encode_sample(7, (100, 200, 300))
    with pytest.raises(InputError, match="14 bytes"):
        decode_frame(good[:13])
    with pytest.raises(InputError, match="sync"):
        decode_frame(b"\x00" + good[1:])
    with pytest.raises(InputError, match="CRC"):
        decode_frame(good[:12] + b"\x00\x00")
    with pytest.raises(InputError, match="must be 3 integers"):
        encode_sample(0, (0, 0, MAX_FIELD + 1))


def _flips(frame: bytes, max_bits: int):
    bits = len(frame) * 8
    for k in range(1, max_bits + 1):
        for combo in itertools.combinations(range(bits), k):
            data = bytearray(frame)
            for b in combo:
                data[b // 8] ^= 1 << (b % 8)
            yield bytes(data)


@pytest.mark.parametrize("frame", [
    encode_sample(0xFFFF, (8176, 0, MAX_FIELD), oversample=16),
    encode_status(12, StatusReason.RATE_SET, rate_hz=100, actual_rate_hz=100.0, oversample=16),
], ids=["sample", "status"])
def test_every_one_to_three_bit_flip_is_rejected(frame: bytes) -> None:
    """Exhaustive: all 112 + 6216 + 227920 corruptions of a frame."""
    dec = FrameDecoder()
    assert len(dec.feed(frame)) == 1
    checked = 0
    for bad in _flips(frame, 3):
        dec.reset()
        assert dec.feed(bad) == [], bad.hex()
        checked += 1
    assert checked == 112 + 6216 + 227920


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 0xFFFF), st.tuples(*[st.integers(0, 1023)] * 3),
       st.sets(st.integers(0, FRAME_LEN * 8 - 1), min_size=1, max_size=3))
def test_random_frames_with_flips_are_rejected(seq: int, counts: tuple, bits: set) -> None:
    frame = bytearray(encode_sample(seq, tuple(16 * c for c in counts)))
    for b in bits:
        frame[b // 8] ^= 1 << (b % 8)
    assert FrameDecoder().feed(bytes(frame)) == []


def _stream_with_garbage(rng: np.random.Generator, garbage_total: int):
    """Good frames separated by random garbage; returns (stream, good frames)."""
    parts: list[bytes] = []
    good: list[SampleFrame] = []
    seq = int(rng.integers(0, 0xFFFF))
    used = 0
    while used < garbage_total:
        n = int(rng.integers(0, 200))
        junk = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        if rng.random() < 0.2:  # garbage that starts like a frame
            junk = SYNC + junk
        parts.append(junk)
        used += len(junk)
        raw = tuple(int(v) * 16 for v in rng.integers(300, 700, 3))
        parts.append(encode_sample(seq, raw))
        good.append(SampleFrame(seq=seq, raw=raw, oversample=16))
        seq = (seq + 1) & 0xFFFF
    return b"".join(parts), good


def test_million_random_bytes_decode_only_the_good_frames() -> None:
    rng = np.random.default_rng(20240605)
    stream, good = _stream_with_garbage(rng, 1_000_000)
    assert len(stream) > 1_000_000
    dec = FrameDecoder()
    out: list = []
    pos = 0
    while pos < len(stream):  # USB-sized reads
        n = int(rng.integers(1, 4096))
        out.extend(dec.feed(stream[pos:pos + n]))
        pos += n
    assert out == good  # no garbage frame, every good one
    st_ = dec.stats
    assert st_.frames == len(good)
    assert st_.bytes_in == len(stream)
    assert st_.discarded_bytes + FRAME_LEN * len(good) + len(dec._buf) == len(stream)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.lists(st.integers(0, 10_000), max_size=40))
def test_random_splits_decode_identically(seed: int, cuts: list[int]) -> None:
    stream, good = _stream_with_garbage(np.random.default_rng(seed), 3000)
    whole = FrameDecoder()
    ref = whole.feed(stream)
    assert ref == good
    points = sorted({c % (len(stream) + 1) for c in cuts} | {0, len(stream)})
    dec = FrameDecoder()
    got = []
    for a, b in itertools.pairwise(points):
        got.extend(dec.feed(stream[a:b]))
    assert got == ref
    assert dec.stats.frames == whole.stats.frames
    assert dec.stats.rejected == whole.stats.rejected


def test_byte_by_byte_feed_equals_bulk() -> None:
    stream, good = _stream_with_garbage(np.random.default_rng(3), 2000)
    dec = FrameDecoder()
    got = [f for i in range(len(stream)) for f in dec.feed(stream[i:i + 1])]
    assert got == good


def test_trailing_sync_byte_is_kept() -> None:
    frame = encode_sample(5, (16, 32, 48))
    dec = FrameDecoder()
    assert dec.feed(b"\x00\x01" + frame[:1]) == []
    assert dec.feed(frame[1:]) == [decode_frame(frame)]


def test_plausibility_rejects_crc_valid_nonsense() -> None:
    """Frames with a correct CRC but impossible fields never come out."""
    def forge(body: bytes) -> bytes:
        return SYNC + body + crc16_ccitt_false(body).to_bytes(2, "little")

    def u16(v: int) -> bytes:
        return v.to_bytes(2, "little")

    bad = [
        forge(bytes([0x03, 0x04]) + u16(1) + u16(0) * 3),             # unknown type
        forge(bytes([0x01, 0x0C]) + u16(1) + u16(0) * 3),             # reserved flag bit
        forge(bytes([0x01, 0x05]) + u16(1) + u16(0) * 3),             # log2 N = 5
        forge(bytes([0x01, 0x04]) + u16(1) + u16(MAX_FIELD + 1) + u16(0) * 2),  # > 1023*16
        forge(bytes([0x01, 0x02]) + u16(1) + u16(17) + u16(0) * 2),   # N=4: not a multiple of 4
        forge(bytes([0x02, 0x09]) + u16(1) + u16(100) + u16(10000) + u16(0x0110)),  # reason
        forge(bytes([0x02, 0x01]) + u16(1) + u16(900) + u16(10000) + u16(0x0110)),  # rate
        forge(bytes([0x02, 0x01]) + u16(1) + u16(100) + u16(5000) + u16(0x0110)),   # actual
        forge(bytes([0x02, 0x01]) + u16(1) + u16(100) + u16(10000) + u16(0x0210)),  # version
    ]
    dec = FrameDecoder()
    assert dec.feed(b"".join(bad)) == []
    assert dec.stats.rejected == len(bad)


def test_sequence_tracker_counts_gaps_across_the_wrap() -> None:
    tr = SequenceTracker(max_gap=10)
    seqs = [65530, 65531, 65533, 65535, 0, 1, 1, 5, 6]
    verdicts = [tr.update(s) for s in seqs]
    assert verdicts == [SeqVerdict.FIRST, SeqVerdict.NEXT, SeqVerdict.GAP, SeqVerdict.GAP,
                        SeqVerdict.NEXT, SeqVerdict.NEXT, SeqVerdict.DUPLICATE, SeqVerdict.GAP,
                        SeqVerdict.NEXT]
    s = tr.stats
    assert (s.accepted, s.lost, s.gaps, s.duplicates, s.jumps) == (8, 1 + 1 + 3, 3, 1, 0)


def test_sequence_jump_is_dropped_and_a_restart_followed() -> None:
    tr = SequenceTracker(max_gap=10)
    assert tr.update(100) == SeqVerdict.FIRST
    assert tr.update(101) == SeqVerdict.NEXT
    assert tr.update(40000) == SeqVerdict.JUMP        # lone garbage number: dropped
    assert tr.update(102) == SeqVerdict.NEXT          # stream continues unharmed
    assert tr.update(99) == SeqVerdict.JUMP           # stale/reordered: dropped
    assert tr.update(103) == SeqVerdict.NEXT
    assert tr.update(0) == SeqVerdict.JUMP            # device restarted at 0 ...
    assert tr.update(1) == SeqVerdict.RESYNC          # ... confirmed by its successor
    assert tr.update(2) == SeqVerdict.NEXT
    assert tr.stats.jumps == 3 and tr.stats.resyncs == 1
    tr.restart(next_seq=500)
    assert tr.update(500) == SeqVerdict.NEXT


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 0xFFFF), st.lists(st.integers(0, 5), min_size=1, max_size=300))
def test_lost_count_equals_frames_dropped(start: int, skips: list[int]) -> None:
    """Drop ``k`` frames before each received one: lost == sum(k), across wraps."""
    tr = SequenceTracker(max_gap=10)
    seq = start
    assert tr.update(seq) == SeqVerdict.FIRST
    for k in skips:
        seq = (seq + 1 + k) & 0xFFFF
        assert tr.update(seq) in (SeqVerdict.NEXT, SeqVerdict.GAP)
    assert tr.stats.lost == sum(skips)
    assert tr.stats.gaps == sum(1 for k in skips if k)
    assert tr.last == seq
