"""Hardware-in-the-loop: the real firmware ELF on simavr's ATmega2560.

The firmware and the harness are built from source (firmware/, hil/) into a
fresh directory; the ADC pins get integer millivolts from the ADXL335 model;
the host side is the ordinary SensorLink on the harness's pty.  Emulated time
comes from the harness (cycle-stamped UART bytes), so the results do not
depend on the speed of this machine.  The pure-Python emulator is not used.

Without the Debian toolchain these tests skip (naming the packages) — except
under CI (CI=true), where they fail.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from stewart.sensors.adxl335 import Adxl335Model
from stewart.sensors.calibration import (
    POSE_TILTS,
    Calibration,
    calibrate_ellipsoid,
    calibrate_six_position,
    orientation_tilt,
)
from stewart.sensors.emulator import firmware_timing
from stewart.sensors.frames import FRAME_LEN, SampleFrame, StatusFrame, StatusReason
from stewart.sensors.hil import (
    HilArtifacts,
    HilConfig,
    HilHarness,
    build_as_arduino_ide,
    build_hil,
)
from stewart.sensors.link import LinkConfig, Sample, SensorLink
from stewart.sensors.reference import StreamReference
from stewart.sensors.tilt import tilt_from_gravity

pytestmark = pytest.mark.hil

#: A part with large but datasheet-legal errors: zero-g offsets of +120, -80,
#: +200 mV, sensitivities +4 %, -3 %, +5 %, cross-axis terms up to 1 %.
PART = Adxl335Model(
    offset_v=np.array([0.120, -0.080, 0.200]),
    scale_error=np.array([0.04, -0.03, 0.05]),
    cross_axis=np.array([[0.0, 0.008, -0.006], [0.005, 0.0, 0.009], [-0.007, 0.004, 0.0]]),
)


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory: pytest.TempPathFactory, hil_toolchain: None) -> HilArtifacts:
    t0 = time.perf_counter()
    arts = build_hil(build_dir=tmp_path_factory.mktemp("hil-build"))
    print(f"\nHIL build from source: {time.perf_counter() - t0:.2f} s")
    return arts


class Bench:
    """Harness (fast mode) + SensorLink on its pty, on the emulated clock."""

    def __init__(self, artifacts: HilArtifacts, *, model: Adxl335Model = PART,
                 seed: int | None = 1, tilt=lambda t: (0.0, 0.0)) -> None:
        self.h = HilHarness(HilConfig(model=model, tilt=tilt, seed=seed), artifacts=artifacts)
        self.h.start()
        self.link = SensorLink(LinkConfig(port=self.h.pty_path), clock=self.h.clock)
        self.link.open()
        self.statuses: list[StatusFrame] = []

    def close(self) -> None:
        self.link.close()
        self.h.stop()

    def frame_time(self) -> dict[int, float]:
        """seq -> emulated time [s] of the sample frame's last byte."""
        return {tf.frame.seq: tf.t_s for tf in self.h.frames if isinstance(tf.frame, SampleFrame)}

    def _drain(self, out: list[Sample]) -> None:
        want = len(self.h.frames)
        deadline = time.monotonic() + 5.0
        # a pty hands written bytes to its reader asynchronously; poll only once
        # they are readable, or the jump of the emulated clock looks like silence.
        # Count bytes, not frames: the link may already hold the first bytes of
        # a frame that was half sent when the last advance stopped (otherwise
        # this wait ran into its 5 s deadline on such chunks).
        total = FRAME_LEN * want
        # ... and stop waiting once nothing more arrives for 50 ms: the byte count
        # is a hint (a decoder that resynchronised counts differently), the frame
        # count below is the check
        last, still = -1, time.monotonic()
        while (self.link.status.decoder.bytes_in + self.link.bytes_waiting < total
               and time.monotonic() < deadline):
            now_waiting = self.link.bytes_waiting
            if now_waiting != last:
                last, still = now_waiting, time.monotonic()
            elif time.monotonic() - still > 0.05:
                break
            time.sleep(0.0001)
        while self.link.status.decoder.frames < want and time.monotonic() < deadline:
            res = self.link.poll()
            out.extend(res.samples)
            self.statuses.extend(res.statuses)
        res = self.link.poll()
        out.extend(res.samples)
        self.statuses.extend(res.statuses)
        assert self.link.status.decoder.frames == want, "frames lost between pty and link"

    def run(self, seconds: float, chunk: float = 0.1) -> list[Sample]:
        out: list[Sample] = []
        end = self.h.emulated_time_s + seconds
        while self.h.emulated_time_s < end - 1e-9:
            self.h.advance(min(chunk, end - self.h.emulated_time_s))
            self._drain(out)
        return out

    def stream(self, chunk: float = 0.05) -> Iterator[Sample]:
        while True:
            yield from self.run(chunk, chunk)

    def while_running(self, fn: Callable[[], object]) -> object:
        """Call fn (which talks to the firmware) while emulation advances."""
        stop = threading.Event()

        def loop() -> None:
            while not stop.is_set():
                self.h.advance(0.005)

        th = threading.Thread(target=loop, daemon=True)
        th.start()
        try:
            return fn()
        finally:
            stop.set()
            th.join(timeout=5.0)


@pytest.fixture
def bench(artifacts: HilArtifacts) -> Iterator[Bench]:
    b = Bench(artifacts)
    yield b
    b.close()


def test_firmware_boots_reads_aref_and_streams_at_100_hz(artifacts: HilArtifacts) -> None:
    """Noise-free nominal part, level: the counts are simavr's AREF arithmetic
    (AVcc = 5 V would give 337/405), the period is exactly 10 ms."""
    b = Bench(artifacts, model=Adxl335Model(), seed=None)
    try:
        samples = b.run(1.0)
        events = [e.kind for e in b.link.events]
        boot = b.statuses[0]
        assert boot.reason == StatusReason.BOOT and boot.rate_hz == 100
        assert (boot.oversample, boot.version) == (16, 1)
        assert events[:3] == ["opened", "device-reset", "trusted"]
        expect = [1650 * 1023 // 3300, 1650 * 1023 // 3300, 1980 * 1023 // 3300]
        assert expect == [511, 511, 613]
        assert all(list(s.counts) == expect for s in samples)
        t = np.array([tf.t_s for tf in b.h.frames if isinstance(tf.frame, SampleFrame)])
        assert len(t) == 99  # the first tick comes 10 ms after boot
        # the first burst is 96 µs longer (the first conversion takes 25 ADC clocks)
        assert abs(t[1] - t[0] - 0.010) < 2e-4
        assert np.allclose(np.diff(t[1:]), 0.010, atol=1e-7)
        assert [s.seq for s in samples] == list(range(2, 99))
    finally:
        b.close()


def test_rate_command_changes_the_frame_period(bench: Bench) -> None:
    bench.run(0.3)
    for rate in (50, 250, 500, 7, 1, 100):
        ack = bench.while_running(lambda r=rate: bench.link.set_rate(r, timeout_s=2.0))
        assert isinstance(ack, StatusFrame) and ack.reason == StatusReason.RATE_SET
        actual, n = firmware_timing(rate)  # the emulator's model of the firmware
        assert (ack.rate_hz, ack.actual_rate_hz, ack.oversample) == (rate, actual, n)
        start = bench.h.emulated_time_s
        bench.run(max(8.0 / rate, 0.2))
        t = np.array([tf.t_s for tf in bench.h.frames
                      if isinstance(tf.frame, SampleFrame) and tf.t_s > start])
        periods = np.diff(t)[1:]  # the first spans the timer restart
        assert len(periods) >= 4
        assert np.allclose(periods, 1.0 / actual, atol=2e-6), (rate, periods[:5])
        assert all(isinstance(tf.frame, SampleFrame) and tf.frame.oversample == n
                   for tf in bench.h.frames if tf.t_s > start + 1.0 / actual)
    for bad, reason in ((b"R0\n", StatusReason.RATE_REJECTED),
                        (b"R501\n", StatusReason.RATE_REJECTED),
                        (b"Rx\n", StatusReason.BAD_COMMAND),
                        (b"hello world\n", StatusReason.BAD_COMMAND)):
        st = bench.while_running(lambda c=bad: bench.link.command(c, timeout_s=2.0))
        assert isinstance(st, StatusFrame) and st.reason == reason, bad
        assert st.rate_hz == 100  # unchanged
    # no sample frame was lost or flagged through all of it
    seqs = [tf.frame.seq for tf in bench.h.frames if isinstance(tf.frame, SampleFrame)]
    assert seqs == list(range(len(seqs)))
    assert not any(tf.frame.timer_overrun or tf.frame.tx_overflow for tf in bench.h.frames
                   if isinstance(tf.frame, SampleFrame))



def test_a_rate_change_during_a_burst_raises_no_overrun(bench: Bench) -> None:
    """R500 lands at 8 phases across a 250 Hz period, whose N = 8 burst fills
    2.5 of its 4 ms.  Regression: the first 500 Hz tick used to come before the
    old rate's burst had ended and flag a spurious timer overrun.

    The commands are written to the pty while emulation is paused, so the
    harness hands them to the UART at a known emulated instant (not at
    whatever instant a background thread happens to reach)."""
    fd = os.open(bench.h.pty_path, os.O_WRONLY | os.O_NOCTTY)

    def inject(command: bytes) -> None:
        os.write(fd, command)
        time.sleep(0.05)  # the paused harness polls its pty every 5 ms of wall time

    try:
        bench.run(0.05)
        for k in range(8):
            inject(b"R250\n")
            bench.run(0.020 + 0.0005 * k)  # 5 periods, then step the phase by 1/8
            start = len(bench.h.frames)
            inject(b"R500\n")
            bench.run(0.030)
            new = bench.h.frames[start:]
            acks = [tf.frame for tf in new if isinstance(tf.frame, StatusFrame)]
            assert [(a.reason, a.rate_hz) for a in acks] == [(StatusReason.RATE_SET, 500)], k
            flagged = [tf.t_s for tf in new if isinstance(tf.frame, SampleFrame)
                       and (tf.frame.timer_overrun or tf.frame.tx_overflow)]
            assert not flagged, (k, flagged)
    finally:
        os.close(fd)
    seqs = [tf.frame.seq for tf in bench.h.frames if isinstance(tf.frame, SampleFrame)]
    assert seqs == list(range(len(seqs)))

def test_the_sketch_built_as_the_arduino_ide_runs_like_the_makefile_build(
        artifacts: HilArtifacts, arduino_core: None,
        tmp_path_factory: pytest.TempPathFactory) -> None:
    """`make arduino` reproduces the IDE's build of the sketch folder (core.a,
    the .ino wrapped behind Arduino.h, -flto): it links — our main() and ISRs,
    none of the core's — and on the HIL it boots, streams the same counts at
    the same exact period and obeys a rate command like the Makefile's ELF."""
    elf = build_as_arduino_ide(build_dir=tmp_path_factory.mktemp("ide-build"))
    ide = HilArtifacts(elf=elf, harness=artifacts.harness)
    runs = {}
    for name, arts in (("make", artifacts), ("ide", ide)):
        b = Bench(arts, model=Adxl335Model(), seed=None)
        try:
            samples = b.run(0.5)
            ack = b.while_running(lambda b=b: b.link.set_rate(250, timeout_s=2.0))
            start = b.h.emulated_time_s
            b.run(0.2)
            assert isinstance(ack, StatusFrame) and ack.reason == StatusReason.RATE_SET
            t = np.array([tf.t_s for tf in b.h.frames
                          if isinstance(tf.frame, SampleFrame) and tf.t_s > start])
            runs[name] = (b.statuses[0], [list(s.counts) for s in samples],
                          np.diff(t)[1:], (ack.rate_hz, ack.actual_rate_hz, ack.oversample))
        finally:
            b.close()
    (boot_m, counts_m, periods_m, ack_m), (boot_i, counts_i, periods_i, ack_i) = \
        runs["make"], runs["ide"]
    assert boot_i.reason == StatusReason.BOOT and boot_i.rate_hz == 100
    assert (boot_i.version, boot_i.oversample) == (boot_m.version, boot_m.oversample)
    assert counts_i == counts_m and len(counts_i) >= 45
    assert ack_i == ack_m == (250, 250.0, 8)
    assert len(periods_i) >= 40 and np.allclose(periods_i, 1 / 250, atol=2e-6)
    assert np.allclose(periods_m, 1 / 250, atol=2e-6)


def hold(b: Bench, roll: float, pitch: float, seconds: float) -> list[Sample]:
    """Tilt the sensor, run, and return the samples whose ADC burst started after it."""
    start = b.h.emulated_time_s
    b.h.set_tilt(lambda t: (roll, pitch))
    samples = b.run(seconds)
    times = b.frame_time()
    return [s for s in samples if times[s.seq] > start + 0.012]


def calibrate_on_bench(b: Bench, method: str) -> Calibration:
    stream = b.stream()
    if method == "ellipsoid":
        return calibrate_ellipsoid(stream, orientations=18, prompt=lambda s: None,
                                   confirm=lambda s: None, clock=b.h.clock,
                                   on_pose=lambda k: b.h.set_tilt(
                                       lambda t, k=k: orientation_tilt(k)))
    return calibrate_six_position(stream, prompt=lambda s: None, confirm=lambda s: None,
                                  clock=b.h.clock,
                                  on_pose=lambda p: b.h.set_tilt(lambda t, p=p: POSE_TILTS[p]),
                                  full_matrix=method == "six-position-full")


def tilt_errors_deg(b: Bench, cal: Calibration, poses) -> float:
    worst = 0.0
    for roll, pitch in poses:
        got = hold(b, roll, pitch, 0.15)
        assert len(got) >= 10
        r, p = tilt_from_gravity(cal.accel_from_counts(np.stack([s.counts for s in got])))
        err = max(np.abs(r - roll).max(), np.abs(p - pitch).max())
        worst = max(worst, math.degrees(float(err)))
    return worst


SINGLE = [(math.radians(a), 0.0) for a in range(-60, 61, 5)] + \
         [(0.0, math.radians(a)) for a in range(-60, 61, 5)]
COMBINED = [(math.radians(r), math.radians(p)) for r in range(-45, 46, 15)
            for p in range(-45, 46, 15)]


@pytest.mark.parametrize(("method", "single_limit_deg"), [("ellipsoid", 1.0),
                                                         ("six-position-full", 1.0),
                                                         ("six-position", 1.25)])
def test_calibrated_tilt_accuracy(bench: Bench, method: str, single_limit_deg: float) -> None:
    """After calibration on the HIL: single-axis tilts to ±60° within 1°,
    combined |roll|, |pitch| <= 45° within 1.5° — every frame, not averages.

    The ellipsoid fit (full symmetric 3x3) and the full-matrix six-position
    fit (the poses here are exactly square) meet both.  The per-axis
    six-position fit cannot remove this part's 1 % cross-axis terms; its
    single-axis error is ≈ 1.07°, so it is held to 1.25° here (docs/protocol.md
    recommends the other two for the 1° figure)."""
    bench.run(0.2)
    cal = calibrate_on_bench(bench, method)
    assert cal.method == method
    single = tilt_errors_deg(bench, cal, SINGLE)
    combined = tilt_errors_deg(bench, cal, COMBINED)
    print(f"\n{method}: residual {cal.residual_g * 1e3:.2f} mg, worst single-axis error "
          f"{single:.3f} deg, worst combined error {combined:.3f} deg")
    assert single < single_limit_deg
    assert combined < 1.5
    # and without calibration this part is far off (the test can tell)
    from stewart.sensors.calibration import nominal_calibration

    assert tilt_errors_deg(bench, nominal_calibration(), SINGLE[:3]) > 3.0


def test_firmware_latency_from_a_voltage_ramp(artifacts: HilArtifacts) -> None:
    """X ramps at 1 V/s: a frame's average says when it was sampled; its last
    byte leaves 3.9 ms later (half the 5 ms burst + main loop + 14 bytes)."""
    def accel(t: float) -> np.ndarray:  # X output voltage 1.0 V + 1 V/s * t
        return np.array([(1.0 + t - 1.65) / 0.33, 0.0, 1.0])

    h = HilHarness(HilConfig(model=Adxl335Model(), accel=accel, seed=None,
                             voltage_step_s=2e-5), artifacts=artifacts)
    h.start()
    try:
        frames = h.advance(0.6)
    finally:
        h.stop()
    lat = []
    for tf in frames:
        if isinstance(tf.frame, SampleFrame) and tf.t_s > 0.05:
            mv = (tf.frame.counts[0] + 0.5) * 3300 / 1023  # inverse of simavr's floor
            lat.append(tf.t_s - (mv / 1000.0 - 1.0))
    print(f"\nfirmware latency {np.mean(lat) * 1e3:.2f} ms (std {np.std(lat) * 1e3:.2f} ms)")
    assert len(lat) > 50
    assert abs(np.mean(lat) - 0.0039) < 3e-4


def test_sine_tilt_desired_pose_lag(bench: Bench) -> None:
    """0.5 Hz, 20° roll sine -> firmware -> link -> tilt filter -> 1 kHz reference.

    Stated lag: first-order 5 Hz filter 26.8 ms (τ - dt/2) + reference delay
    25 ms (2 periods + 5 ms margin) + firmware ≈ 3.9 ms (mean ADC sampling
    instant to the frame's last byte in simavr) = 55.7 ms; tested within ±3 ms.
    """
    w = 2 * math.pi * 0.5
    amp = math.radians(20)
    bench.run(0.2)
    cal = calibrate_on_bench(bench, "ellipsoid")
    hold(bench, 0.0, 0.0, 0.5)  # level, at rest, like the initial (home) pose
    t_start = bench.h.emulated_time_s
    bench.h.set_tilt(lambda t: (amp * math.sin(w * (t - t_start)), 0.0))
    samples = bench.run(8.0)
    times = bench.frame_time()
    chain = StreamReference(calibration=cal)
    # replay as live: a frame is pushed once it has arrived, the reference sampled at 1 kHz
    arrivals = sorted((times[s.seq], s) for s in samples if times[s.seq] > t_start)
    ts, roll, rate = [], [], []
    k = 0
    for t in np.arange(t_start, t_start + 8.0, 0.001):
        while k < len(arrivals) and arrivals[k][0] <= t:
            t_arr, s = arrivals[k]
            chain.ingest([type("S", (), {"t_s": t_arr, "counts": s.counts})()])
            k += 1
        ref = chain.sample(t)
        ts.append(t - t_start)
        roll.append(ref.pose[3])
        rate.append(ref.twist[3])
    tt, rr = np.array(ts), np.array(roll)
    m = tt > 2.0
    A = np.column_stack([np.sin(w * tt[m]), np.cos(w * tt[m])])
    (a, b), *_ = np.linalg.lstsq(A, rr[m], rcond=None)
    lag = -math.atan2(b, a) / w
    gain = math.hypot(a, b) / amp
    resid = rr[m] - A @ np.array([a, b])
    rate_err = np.array(rate)[m] - amp * w * np.cos(w * (tt[m] - lag))
    print(f"\nlag {lag * 1e3:.2f} ms, gain {gain:.4f}, residual RMS "
          f"{math.degrees(float(np.sqrt(np.mean(resid ** 2)))):.3f} deg, rate error RMS "
          f"{float(np.sqrt(np.mean(rate_err ** 2))):.4f} rad/s, max |d rate| per ms "
          f"{np.max(np.abs(np.diff(rate))):.4f} rad/s")
    stated = chain.tilt_to_pose.tilt.delay_s(0.01) + chain.reference.config.delay_s + 0.0039
    assert abs(lag - stated) < 0.003
    assert abs(gain - 1.0) < 0.02  # 0.995 from the filter at 0.5 Hz
    assert float(np.sqrt(np.mean(resid ** 2))) < math.radians(0.3)
    # the desired pose is smooth: the roll rate follows the true rate and never
    # jumps between 1 kHz ticks (|roll acceleration| < 200 rad/s^2 throughout)
    assert float(np.sqrt(np.mean(rate_err ** 2))) < 0.1
    assert np.max(np.abs(np.diff(rate))) < 0.2
    assert chain.reference.last_info is not None and chain.reference.last_info.hold_knots == 0


def test_build_errors_name_the_packages(monkeypatch: pytest.MonkeyPatch,
                                        tmp_path: Path) -> None:
    from stewart.errors import DependencyError
    from stewart.sensors import hil

    monkeypatch.setattr(hil, "missing_hil_tools", lambda: ["gcc-avr", "libsimavr-dev"])
    with pytest.raises(DependencyError, match="gcc-avr libsimavr-dev.*apt-get install"):
        hil.build_hil(build_dir=tmp_path)


@pytest.mark.realtime
def test_realtime_mode_is_paced_to_the_wall_clock(artifacts: HilArtifacts) -> None:
    """--realtime (what `--port hil` uses): never faster than 100 frames per
    wall-clock second (fast mode runs ≈ 60× faster).  How closely it keeps
    real time on a busy machine is a speed figure (docs/performance.md); the
    generous timeouts let a starved harness catch up instead of failing."""
    h = HilHarness(HilConfig(model=PART, realtime=True, trace_uart=False), artifacts=artifacts)
    h.start()
    try:
        with SensorLink(LinkConfig(port=h.pty_path)) as link:
            first = link.read_samples(3, timeout_s=20.0)
            got = link.read_samples(100, timeout_s=30.0)
    finally:
        h.stop()
    span = got[-1].t_arrival_s - first[-1].t_arrival_s
    assert span > 0.9, span  # paced to the wall clock, not 60x faster
    assert [s.seq for s in got] == list(range(first[-1].seq + 1, first[-1].seq + 101))


def test_advance_always_moves_the_emulated_clock(artifacts: HilArtifacts) -> None:
    # a time between two CPU cycles rounded to zero cycles: callers that
    # advance "up to" such a time looped forever (seen in CI)
    h = HilHarness(HilConfig(model=Adxl335Model(), seed=None), artifacts=artifacts)
    h.start()
    try:
        t0 = h.emulated_time_s
        h.advance(1e-9)  # a sixteenth of a cycle at 16 MHz
        assert h.emulated_time_s > t0
    finally:
        h.stop()
