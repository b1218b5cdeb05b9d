"""Serial link: trust after reset, silence by frame counter, reconnect, rate, URLs."""

from __future__ import annotations

import math
import os
import socket
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from stewart.errors import InputError, LinkError
from stewart.sensors.adxl335 import Adxl335Model, gravity_from_tilt
from stewart.sensors.calibration import nominal_calibration
from stewart.sensors.emulator import EmulatorConfig, SensorEmulator, firmware_timing, still_tilt
from stewart.sensors.frames import StatusReason, encode_sample, encode_status
from stewart.sensors.link import FrameClock, LinkConfig, LinkState, SensorLink, rate_command
from stewart.sensors.tilt import tilt_from_gravity

PERIOD = 0.01


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class ScriptedPort:
    """An in-memory serial port: bytes become readable at scheduled times on a
    fake clock; a read with nothing available blocks (advances the clock) up to
    its timeout, like pyserial."""

    def __init__(self, clock: FakeClock, schedule: list[tuple[float, bytes]],
                 max_read: int | None = None) -> None:
        self.clock = clock
        self.queue = deque(sorted(schedule, key=lambda x: x[0]))
        self.buf = bytearray()
        self.timeout: float | None = 0.01
        self.max_read = max_read
        self.written = bytearray()
        self.closed = False

    def _pull(self) -> None:
        while self.queue and self.queue[0][0] <= self.clock.t + 1e-12:
            self.buf += self.queue.popleft()[1]

    @property
    def in_waiting(self) -> int:
        self._pull()
        return len(self.buf)

    def read(self, size: int = 1) -> bytes:
        self._pull()
        if not self.buf:
            limit = self.clock.t + (self.timeout or 0.0)
            nxt = self.queue[0][0] if self.queue else math.inf
            self.clock.t = min(limit, nxt)
            self._pull()
        n = min(size, len(self.buf), self.max_read or size)
        out = bytes(self.buf[:n])
        del self.buf[:n]
        return out

    def write(self, data: bytes) -> int:
        self.written += data
        return len(data)

    def close(self) -> None:
        self.closed = True


def frames_at(t0: float, seq0: int, n: int, counts=(512, 512, 614), period: float = PERIOD):
    """Schedule of n sample frames, one per period (arrival = send time + 1 ms)."""
    return [(t0 + k * period + 0.001,
             encode_sample((seq0 + k) & 0xFFFF, tuple(16 * c for c in counts)))
            for k in range(n)]


def boot(t: float, seq: int = 0, rate: int = 100) -> tuple[float, bytes]:
    actual, n = firmware_timing(rate)
    return t, encode_status(seq, StatusReason.BOOT, rate_hz=rate, actual_rate_hz=actual,
                            oversample=n)


def make_link(schedule, *, max_read=None, **cfg):
    clock = FakeClock()
    port = ScriptedPort(clock, schedule, max_read=max_read)
    link = SensorLink(LinkConfig(port="fake", **cfg), opener=lambda c: port, clock=clock)
    link.open()
    return link, port, clock


def run(link: SensorLink, clock: FakeClock, until: float):
    samples, events = [], []
    while clock.t < until:
        res = link.poll()
        samples += res.samples
        events += res.events
    return samples, events


def test_no_sample_before_k_consecutive_valid_frames_after_reset() -> None:
    bootloader = (0.0, b"\x00\xff\x1b\x14\x10stk500v2\x00" * 20)
    sched = [bootloader, boot(0.5)] + frames_at(0.51, 0, 20)
    link, _, clock = make_link(sched, trust_after=3)
    samples, events = run(link, clock, 0.71)
    assert [s.seq for s in samples] == list(range(2, 20))  # frames 0 and 1 only count
    kinds = [e.kind for e in events]
    assert kinds[:3] == ["opened", "device-reset", "trusted"]
    assert link.state == LinkState.TRUSTED


def test_device_reset_midstream_restarts_trust() -> None:
    sched = frames_at(0.0, 1000, 10) + [boot(0.105)] + frames_at(0.11, 0, 10)
    link, _, clock = make_link(sched, trust_after=3)
    samples, events = run(link, clock, 0.3)
    assert [s.seq for s in samples] == list(range(1002, 1010)) + list(range(2, 10))
    assert "device-reset" in [e.kind for e in events]


def test_restart_without_boot_frame_is_followed_after_confirmation() -> None:
    sched = frames_at(0.0, 5000, 10) + frames_at(0.1, 0, 10)
    link, _, clock = make_link(sched, trust_after=3)
    samples, _ = run(link, clock, 0.3)
    seqs = [s.seq for s in samples]
    # 0 is a jump (dropped), 1 confirms the restart; trust needs 3 again: 1, 2, 3
    assert seqs == list(range(5002, 5010)) + list(range(3, 10))
    assert link.status.sequence.resyncs == 1


def test_partial_reads_give_the_same_samples() -> None:
    sched = [boot(0.0)] + frames_at(0.01, 0, 50)
    a, _, ca = make_link(sched)
    b, _, cb = make_link(sched, max_read=1)
    sa, _ = run(a, ca, 0.7)
    sb, _ = run(b, cb, 0.7)
    assert [s.seq for s in sa] == [s.seq for s in sb] == list(range(2, 50))
    assert all(np.array_equal(x.counts, y.counts) for x, y in zip(sa, sb, strict=True))


def test_silent_link_reported_within_three_frame_periods() -> None:
    sched = [boot(0.0)] + frames_at(0.01, 0, 100)
    link, _, clock = make_link(sched)
    samples, events = run(link, clock, 2.0)
    last_arrival = samples[-1].t_arrival_s
    silent = [e for e in events if e.kind == "silent"]
    assert len(silent) == 1
    delay = silent[0].t_s - last_arrival
    assert 2.0 * PERIOD < delay <= 3.0 * PERIOD, delay
    assert link.state == LinkState.SILENT and link.silent


def test_silence_is_detected_by_the_counter_not_by_constant_data() -> None:
    # a still sensor: identical counts, advancing counter -> never silent
    link, _, clock = make_link([boot(0.0)] + frames_at(0.01, 0, 100))
    _, events = run(link, clock, 0.95)
    assert "silent" not in [e.kind for e in events]
    # a stuck firmware repeating one frame: same counter -> silent, within 3 periods
    stuck = [boot(0.0)] + frames_at(0.01, 0, 5) + [
        (0.06 + k * PERIOD, encode_sample(4, (16 * 512,) * 3)) for k in range(50)]
    link, _, clock = make_link(stuck)
    samples, events = run(link, clock, 0.6)
    silent = [e for e in events if e.kind == "silent"]
    assert len(silent) == 1
    assert silent[0].t_s - samples[-1].t_arrival_s <= 3 * PERIOD
    assert link.status.sequence.duplicates > 10


def test_link_resumes_and_retrusts_after_silence() -> None:
    sched = [boot(0.0)] + frames_at(0.01, 0, 20) + frames_at(0.5, 20, 20)
    link, _, clock = make_link(sched)
    samples, events = run(link, clock, 0.7)
    kinds = [e.kind for e in events]
    assert kinds.count("silent") == 1 and kinds.count("resumed") == 1
    # after the pause, 3 consecutive frames again before samples flow
    assert [s.seq for s in samples] == list(range(2, 20)) + list(range(22, 40))


def test_non_blocking_poll_for_a_1khz_loop() -> None:
    sched = [boot(0.0)] + frames_at(0.01, 0, 50)
    link, _, clock = make_link(sched)
    samples, events = [], []
    while clock.t < 0.505:  # the caller's 1 kHz clock; poll(0) never advances it
        before = clock.t
        res = link.poll(timeout_s=0)
        assert clock.t == before
        samples += res.samples
        events += res.events
        clock.t += 0.001
    assert [s.seq for s in samples] == list(range(2, 50))
    assert "silent" not in [e.kind for e in events]
    while clock.t < 0.55:
        events += link.poll(timeout_s=0).events
        clock.t += 0.001
    assert "silent" in [e.kind for e in events]  # silence detection still runs
    with pytest.raises(InputError, match="timeout_s"):
        link.poll(timeout_s=-1)


def test_no_data_after_open_is_reported() -> None:
    link, _, clock = make_link([], startup_timeout_s=1.0)
    _, events = run(link, clock, 1.2)
    assert [e.kind for e in events] == ["opened", "no-data"]
    assert "115200" in events[-1].message


def test_frame_clock_is_regular_despite_bursty_arrival() -> None:
    rng = np.random.default_rng(1)
    clock = FrameClock(PERIOD)
    stamps, arrivals = [], []
    for k in range(500):
        burst_end = (k // 5 + 1) * 5 * PERIOD  # USB delivers 5 frames at once
        arrival = burst_end + 0.002 + rng.uniform(0, 0.004)
        arrivals.append(arrival)
        stamps.append(clock.stamp(1, arrival))
    d = np.diff(stamps[50:])
    assert np.ptp(np.diff(arrivals)) > 0.04  # arrivals jitter by tens of ms ...
    assert np.all(np.abs(d - PERIOD) < 1e-3)  # ... the frame clock by < 1 ms
    sent = np.arange(500) * PERIOD + 0.002  # no stamp before the frame can exist
    assert np.all(np.asarray(stamps) >= sent - 1e-9)
    assert np.all(np.asarray(stamps) <= np.asarray(arrivals) + 1e-12)
    # a wrong period (1 % slow) cannot make the stamps lag more than max_lag_s
    clock = FrameClock(PERIOD * 0.99)
    lags = [k * PERIOD + 0.003 - clock.stamp(1, k * PERIOD + 0.003) for k in range(1, 2000)]
    assert max(lags) <= clock.max_lag_s + PERIOD


def test_garbage_never_reaches_the_tilt_output() -> None:
    """10^5 garbage bytes incl. CRC-valid forged frames between good frames:
    every trusted sample is a good frame, and each good frame after trust is delivered."""
    rng = np.random.default_rng(7)
    model = Adxl335Model()
    sched = [boot(0.0)]
    truth = {}
    t = 0.01
    forged_n = 0
    for seq in range(3000):
        roll, pitch = math.radians(40) * math.sin(0.3 * seq), math.radians(20) * math.cos(0.2 * seq)
        counts = model.expected_counts(gravity_from_tilt(roll, pitch)) + 0.5
        raw = tuple(int(16 * c) for c in counts)
        truth[seq] = (raw, roll, pitch)
        junk = rng.integers(0, 256, int(rng.integers(0, 60)), dtype=np.uint8).tobytes()
        if seq % 10 == 5:  # a CRC-valid, plausible frame with a wrong sequence number
            junk += encode_sample(int(rng.integers(10000, 60000)), (16 * 1000,) * 3)
            forged_n += 1
        sched.append((t, junk + encode_sample(seq, raw)))
        t += PERIOD
    link, _, clock = make_link(sched, max_gap=50)
    samples, _ = run(link, clock, t + 0.05)
    assert [s.seq for s in samples] == list(range(2, 3000))
    cal = nominal_calibration()
    for s in samples:
        raw, roll, pitch = truth[s.seq]
        assert tuple(int(v) for v in s.counts * 16) == raw
        r, p = tilt_from_gravity(cal.accel_from_counts(s.counts))
        assert abs(r - roll) < math.radians(1.0) and abs(p - pitch) < math.radians(1.0)
    assert link.status.sequence.jumps == forged_n


def test_loop_url_with_pyserial() -> None:
    import serial

    ser = serial.serial_for_url("loop://", timeout=0.01)
    link = SensorLink(LinkConfig(port="loop://"), opener=lambda c: ser)
    with link:
        ser.write(encode_status(0, StatusReason.BOOT, rate_hz=100, actual_rate_hz=100.0,
                                oversample=16)
                  + b"".join(encode_sample(k, (8192, 8192, 9824)) for k in range(10)))
        got = link.read_samples(8, timeout_s=2.0)
    assert [s.seq for s in got] == list(range(2, 10))
    assert np.allclose(got[0].counts, [512, 512, 614])


@pytest.mark.realtime
def test_socket_url_with_pyserial() -> None:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]

    def serve() -> None:
        conn, _ = srv.accept()
        with conn:
            time.sleep(0.2)  # pyserial's socket:// discards what arrives while it opens
            data = b"".join(encode_sample(k, (16 * 500, 16 * 510, 16 * 600)) for k in range(30))
            for i in range(0, len(data), 7):  # dribble it in small pieces
                conn.sendall(data[i:i + 7])
            time.sleep(0.5)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    with SensorLink(LinkConfig(port=f"socket://127.0.0.1:{port}")) as link:
        got = link.read_samples(28, timeout_s=5.0)
    th.join(timeout=2.0)
    srv.close()
    assert [s.seq for s in got] == list(range(2, 30))


def test_missing_port_raises_link_error_with_advice() -> None:
    with pytest.raises(LinkError, match="cannot open serial port.*--port emulated"):
        SensorLink(LinkConfig(port="/dev/does-not-exist-stewart")).open()


def test_config_and_command_validation() -> None:
    with pytest.raises(InputError, match="within 3 frame periods"):
        LinkConfig(port="x", silence_periods=3.5)
    with pytest.raises(InputError, match="trust_after"):
        LinkConfig(port="x", trust_after=0)
    with pytest.raises(InputError, match="outside the firmware's 1-500 Hz"):
        rate_command(501)
    with pytest.raises(InputError, match="outside the firmware's 1-500 Hz"):
        rate_command(0)
    assert rate_command(250) == b"R250\n"


# ---- real ptys with the pure-Python emulator ----

@pytest.mark.realtime
def test_emulator_rate_change_and_query() -> None:
    noise = bytes(range(256)) + b"\xa5\x5a" * 40  # a chatty bootloader before the firmware
    with SensorEmulator(EmulatorConfig(tilt=still_tilt, boot_garbage=noise)) as emu, \
            SensorLink(LinkConfig(port=emu.port)) as link:
        link.read_samples(3, timeout_s=3.0)
        ack = link.set_rate(50)
        assert ack.reason == StatusReason.RATE_SET and ack.rate_hz == 50
        assert link.rate_hz == pytest.approx(50.0)
        got = link.read_samples(15, timeout_s=3.0)
        gaps = np.diff([s.t_arrival_s for s in got[3:]])
        assert 0.012 < float(np.median(gaps)) < 0.03
        assert link.query().rate_hz == 50


@pytest.mark.realtime
def test_emulator_pause_reported_silent_within_three_periods() -> None:
    with SensorEmulator(EmulatorConfig(rate_hz=20, tilt=still_tilt)) as emu, \
            SensorLink(LinkConfig(port=emu.port, expected_rate_hz=20)) as link:
        got = link.read_samples(5, timeout_s=3.0)
        emu.pause()
        last = got[-1].t_arrival_s
        silent = None
        deadline = time.monotonic() + 2.0
        while silent is None and time.monotonic() < deadline:
            res = link.poll()
            if res.samples:
                last = res.samples[-1].t_arrival_s
            silent = next((e for e in res.events if e.kind == "silent"), None)
        assert silent is not None
        assert silent.t_s - last <= 3 * 0.05
        emu.resume()
        assert link.read_samples(3, timeout_s=3.0)


def test_reconnect_after_unplug(tmp_path: Path) -> None:
    """The port (a by-id style symlink) disappears and comes back."""
    link_path = tmp_path / "ttyACM-stewart"
    first = SensorEmulator(EmulatorConfig(tilt=still_tilt))
    first.start()
    os.symlink(first.port, link_path)
    link = SensorLink(LinkConfig(port=str(link_path), reconnect_interval_s=0.1))
    link.open()
    try:
        link.read_samples(3, timeout_s=3.0)
        first.stop()  # unplug
        os.unlink(link_path)
        kinds: list[str] = []
        deadline = time.monotonic() + 3.0
        while "disconnected" not in kinds and time.monotonic() < deadline:
            kinds += [e.kind for e in link.poll().events]
        assert "disconnected" in kinds and link.state == LinkState.DISCONNECTED
        second = SensorEmulator(EmulatorConfig(tilt=still_tilt))  # plug back in
        second.start()
        try:
            os.symlink(second.port, link_path)
            got = link.read_samples(5, timeout_s=5.0)
            assert len(got) == 5
            kinds = [e.kind for e in link.events]
            assert kinds.index("reconnected") > kinds.index("disconnected")
            assert link.status.reconnects == 1 and link.state == LinkState.TRUSTED
        finally:
            second.stop()
    finally:
        link.close()
        first.stop()


def test_reconnect_off_raises() -> None:
    emu = SensorEmulator(EmulatorConfig(tilt=still_tilt))
    emu.start()
    link = SensorLink(LinkConfig(port=emu.port, reconnect=False))
    link.open()
    link.read_samples(3, timeout_s=3.0)
    emu.stop()
    with pytest.raises(LinkError, match="failed"):
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            link.poll()
    link.close()


# ---- the CLI on the emulator ----

def test_cli_dump_json_lines(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from stewart.cli import main

    assert main(["sensor", "dump", "--json", "--seconds", "0.3"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) >= 15
    assert set(lines[0]) == {"seq", "t_s", "counts", "accel_g", "roll_rad", "pitch_rad"}
    assert lines[0]["t_s"] == 0.0 and len(lines[0]["counts"]) == 3
    seqs = [x["seq"] for x in lines]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    for x in lines:  # the tilt fields are eqs. 31-32 of the accel field
        r, p = tilt_from_gravity(np.asarray(x["accel_g"]))
        assert abs(r - x["roll_rad"]) < 1e-3 and abs(p - x["pitch_rad"]) < 1e-3


@pytest.mark.parametrize("method", ["six-position", "six-position-full"])
def test_cli_calibrate_on_the_emulator(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       method: str) -> None:
    from stewart.cli import main
    from stewart.commands.sensor import EMULATED_PART
    from stewart.sensors.calibration import Calibration

    out = tmp_path / "cal.toml"
    assert main(["calibrate", "--out", str(out), "--rate", "200", "--window-s", "0.2",
                 "--average-s", "0.3", "--method", method]) == 0
    assert f"saved {method} calibration" in capsys.readouterr().out
    cal = Calibration.load(out)
    assert cal.method == method and cal.note == "port emulated"
    zero = EMULATED_PART.zero_g_v / EMULATED_PART.supply_v * 1024 - 0.5
    assert np.all(np.abs(cal.offset_counts - zero) < 0.6)  # ≈ 6 mg
