"""Benchmark live teleoperation (stewart.teleop.run_teleop) in real time.

Run: ``.venv/bin/python benchmarks/bench_teleop.py [SECONDS]`` (default 10 s
per session).  Each session is the public function as the CLI calls it
(supervisor, validation and the whole sensor chain on), quiet, with a
calibration of the emulated part:

* emulated sensor, link read by a reader thread (the default);
* emulated sensor, link polled once per tick (``reader="poll"``);
* the real firmware on simavr (``--port hil``), reader thread — if the AVR
  toolchain is installed;
* cold: ``stewart teleop --seconds 1`` in a fresh process, wall time from
  start to exit (imports, MuJoCo model, warm-up, opening the sensor, saving).

Per session it prints the real-time factor (simulated / loop wall time), the
tick lateness (``monotonic() − anchor − t`` at each tick; after the first
100 ticks) median / p99 / max, the knot delivery delay (the tick that used a
sample minus the sample's time), the process CPU per tick, the chain's lag
(desired vs the simulated sensor's true roll) and the tracking error.

Targets: real-time factor ≥ 0.99, lateness p99 ≤ 5 ms, no supervisor fault.
Exits non-zero if a target is missed.  These are wall-clock figures on a
shared machine: they vary with its load (printed).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from _bench import machine_info
from stewart.commands.sensor import EMULATED_PART
from stewart.sensors.adxl335 import gravity_from_tilt
from stewart.sensors.calibration import fit_ellipsoid, orientation_tilt
from stewart.sensors.hil import missing_hil_tools
from stewart.teleop import TeleopConfig, run_teleop

RTF_TARGET = 0.99
P99_TARGET_MS = 5.0


def _session(label: str, seconds: float, **kw: Any) -> bool:
    readings = np.array([EMULATED_PART.expected_counts(gravity_from_tilt(*orientation_tilt(k)))
                         for k in range(26)])
    cal = fit_ellipsoid(readings)
    res = run_teleop(TeleopConfig(seconds=seconds, calibration=cal, **kw), quiet=True)
    rep = res.report
    rt = rep["realtime"]
    late = rt["tick_lateness_after_100_ticks_ms"]
    first = rt["tick_lateness_ms"]
    dly = rt["knot_delivery_delay_ms"]
    trk = rep.get("tracking", {})
    truth = trk.get("desired_vs_truth", {})
    act = trk.get("actual_minus_desired_deg", {})
    faults = [e for e in res.events if e.is_fault]
    ok = (rt["realtime_factor"] >= RTF_TARGET and late["p99"] <= P99_TARGET_MS
          and not faults)
    print(f"  {label}")
    print(f"    real-time factor {rt['realtime_factor']:.5f}  (loop {rt['loop_wall_s']:.3f} s "
          f"for {rt['simulated_s']:.3f} s)   target ≥ {RTF_TARGET}")
    print(f"    tick lateness median {late['median']:.3f} ms, p99 {late['p99']:.3f} ms, "
          f"max {late['max']:.3f} ms, std {late['std']:.3f} ms (first 100 ticks: max "
          f"{first['max']:.2f} ms)   target p99 ≤ {P99_TARGET_MS} ms")
    print(f"    knot delivery delay median {dly['median']:.2f} ms, p99 {dly['p99']:.2f} ms, "
          f"max {dly['max']:.2f} ms; CPU {rt['cpu_per_tick_ms'] * 1e3:.0f} µs per tick")
    if truth:
        print(f"    lag desired vs true roll {truth['roll_lag_ms']:.1f} ms (residual "
              f"{truth['roll_residual_deg']:.3f} deg); actual − desired roll RMS "
              f"{act['roll_rms']:.3f} deg, max {act['roll_max']:.3f} deg")
    print(f"    supervisor {res.final_state.value}, {len(faults)} faults -> "
          f"{'ok' if ok else 'MISSED'}")
    for e in faults[:3]:
        print(f"      {e}")
    return ok


def _cold() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "stewart", "teleop", "--seconds", "1",
                               "--quiet", "--out", str(Path(tmp) / "o")], capture_output=True,
                              text=True, check=False)
        wall = time.perf_counter() - t0
    print(f"  cold `stewart teleop --seconds 1`: {wall:.2f} s wall (exit {proc.returncode}); "
          f"≈ {wall - 1.0:.2f} s of start-up and saving")


def main() -> int:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    print(f"bench_teleop: {seconds:g} s sessions, paper motion, robust-adaptive on MuJoCo; "
          f"{machine_info()}")
    ok = _session("emulated, reader thread", seconds, reader="thread")
    ok &= _session("emulated, poll per tick", seconds, reader="poll")
    if not missing_hil_tools():
        ok &= _session("hil (real firmware on simavr), reader thread", seconds, port="hil")
    else:
        print("  hil: skipped (AVR toolchain missing)")
    _cold()
    print(f"  {machine_info()}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
