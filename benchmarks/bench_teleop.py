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

Targets (issue 9): real-time factor ≥ 0.999, lateness p99 ≤ 2 ms, no
supervisor fault, and the control thread busy ≤ 30 % of the 1 ms period.
``--neighbour N`` runs N CPU-bound processes beside the sessions (the "one
CPU-bound process beside it" case: no deadline fault).  ``--rt-priority=N``
runs the loop at that SCHED_FIFO priority, ``--rt-priority=0`` at normal
priority (default: the library's, SCHED_FIFO 10 where the system grants it;
printed per session).  ``--stages`` adds,
per session, the control thread's time per tick in each stage it calls
through a public object (the live reference's sample and, within it, the link
fetch and the curve's sample; the supervisor's two passes; the controller;
the plant step; the status tap), timed by wrappers installed through
``TeleopHooks.running`` (they add ≈ 1 µs per call); the rest of the busy
time is the loop's own (leg reference, logs, snapshot, pacing).  ``--hot``
times instead the live tick's work alone, load-robust: the supervised live
loop on MuJoCo driven by a sensor reference fed knots at 100 Hz (no link, not
paced), the control thread's CPU time per tick against a bare ``mj_step``'s
in alternating rounds (median ratio of 9 rounds of 3000 ticks).  A bare ``mj_step`` of
the default model is timed in the same run, so the figures can be read as
ratios on machines of different speed.  Exits non-zero if a target is
missed.  These are wall-clock figures on a shared machine: they vary with its
load (printed).
"""

from __future__ import annotations

import collections
import contextlib
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from _bench import machine_info
from stewart.commands.sensor import EMULATED_PART
from stewart.sensors.adxl335 import gravity_from_tilt
from stewart.sensors.calibration import fit_ellipsoid, orientation_tilt
from stewart.sensors.hil import missing_hil_tools
from stewart.teleop import TeleopConfig, TeleopHooks, TeleopSession, run_teleop

RTF_TARGET = 0.999
P99_TARGET_MS = 2.0
BUSY_TARGET = 0.30  # of the control period


def _bare_mj_step_us() -> float:
    """Median of a bare ``mj_step`` of the default model [µs] (the ratio's unit)."""
    import mujoco

    from stewart import paper_design
    from stewart.plants.mujoco import MujocoPlant

    plant = MujocoPlant(paper_design())
    m, d = plant.model, plant.data
    samples = []
    for _ in range(7):
        t0 = time.perf_counter()
        for _ in range(1000):
            mujoco.mj_step(m, d)
        samples.append((time.perf_counter() - t0) / 1000)
    return float(np.median(samples)) * 1e6


class StageTimers:
    """Wall time per call of the stages a session's loop calls through public
    objects (instance attributes wrapped for the run, then removed)."""

    def __init__(self) -> None:
        self.total: collections.Counter[str] = collections.Counter()
        self.calls: collections.Counter[str] = collections.Counter()

    def _wrap(self, obj: Any, name: str, label: str) -> None:
        inner: Callable[..., Any] = getattr(obj, name)
        clock, total, calls = time.perf_counter, self.total, self.calls

        def timed(*args: Any, **kw: Any) -> Any:
            t0 = clock()
            try:
                return inner(*args, **kw)
            finally:
                total[label] += clock() - t0
                calls[label] += 1

        setattr(obj, name, timed)

    @contextlib.contextmanager
    def running(self, session: TeleopSession) -> Iterator[None]:
        """``TeleopHooks.running``: the wrappers, for the session's real-time loop."""
        live, ref = session.live_reference, session.reference
        stages = [(live, "sample", "live reference sample"),
                  (ref, "fetch", "  link fetch (in the sample)"),
                  (session.supervisor, "filter_reference", "supervisor reference pass"),
                  (session.supervisor, "filter_forces", "supervisor force pass"),
                  (session.plan.controller, "update", "controller update"),
                  (session.plan.controller, "state", "controller state"),
                  (session.plan.plant, "step", "plant step (its own step)"),
                  (session.tap, "on_tick", "status tap")]
        if ref.reference is not None:
            stages.append((ref.reference, "sample", "  curve sample (in the sample)"))
        try:  # the live tick's log row and plant step in one call, where the tree has it
            from stewart.loop_ticks import LiveTail
        except ImportError:
            pass
        else:
            stages.append((LiveTail, "step", "log row + plant step (LiveTail)"))
        # what each instance had of its own (a fetch callable, say), to put back
        own = [(obj, name, vars(obj)[name]) if name in vars(obj) else (obj, name, None)
               for obj, name, _ in stages]
        for obj, name, label in stages:
            self._wrap(obj, name, label)
        try:
            yield
        finally:
            for obj, name, value in own:
                if value is not None:
                    setattr(obj, name, value)
                else:
                    delattr(obj, name)

    def report(self, ticks: int, busy_us: float, bare_us: float) -> None:
        inner = 0.0
        for label, total in self.total.most_common():
            per = total / ticks * 1e6
            if not label.startswith("  "):
                inner += per
            print(f"      {label:34s} {per:7.1f} µs/tick ({per / bare_us:4.2f} × mj_step, "
                  f"{self.calls[label] / ticks:.2f} calls/tick)")
        print(f"      {'the loop itself (the rest)':34s} {busy_us - inner:7.1f} µs/tick")


def _session(label: str, seconds: float, strict_busy: bool = True, stages: float = 0.0,
             **kw: Any) -> bool:
    readings = np.array([EMULATED_PART.expected_counts(gravity_from_tilt(*orientation_tilt(k)))
                         for k in range(26)])
    cal = fit_ellipsoid(readings)
    timers = StageTimers() if stages else None
    hooks = TeleopHooks(running=timers.running) if timers is not None else None
    res = run_teleop(TeleopConfig(seconds=seconds, calibration=cal, **kw), hooks=hooks)
    rep = res.report
    rt = rep["realtime"]
    late = rt["tick_lateness_after_100_ticks_ms"]
    first = rt["tick_lateness_ms"]
    dly = rt["knot_delivery_delay_ms"]
    trk = rep.get("tracking", {})
    truth = trk.get("desired_vs_truth", {})
    act = trk.get("actual_minus_desired_deg", {})
    faults = [e for e in res.events if e.is_fault]
    busy = rt["loop_busy_per_tick_ms"]
    if strict_busy:
        ok = (rt["realtime_factor"] >= RTF_TARGET and late["p99"] <= P99_TARGET_MS
              and not faults and busy <= BUSY_TARGET)
    else:  # loaded machine: the target is no deadline fault
        ok = not any(e.reason.value == "deadline-overrun" for e in faults)
    print(f"  {label}")
    print(f"    real-time factor {rt['realtime_factor']:.5f}  (loop {rt['loop_wall_s']:.3f} s "
          f"for {rt['simulated_s']:.3f} s)   target ≥ {RTF_TARGET}")
    print(f"    tick lateness median {late['median']:.3f} ms, p99 {late['p99']:.3f} ms, "
          f"max {late['max']:.3f} ms, std {late['std']:.3f} ms (first 100 ticks: max "
          f"{first['max']:.2f} ms)   target p99 ≤ {P99_TARGET_MS} ms")
    print(f"    knot delivery delay median {dly['median']:.2f} ms, p99 {dly['p99']:.2f} ms, "
          f"max {dly['max']:.2f} ms; process CPU {rt['cpu_per_tick_ms'] * 1e3:.0f} µs per "
          f"tick; control thread busy {busy * 1e3:.0f} µs per tick "
          f"({busy / 1.0:.0%} of the period; target ≤ {BUSY_TARGET:.0%})")
    if truth:
        print(f"    lag desired vs true roll {truth['roll_lag_ms']:.1f} ms (residual "
              f"{truth['roll_residual_deg']:.3f} deg); actual − desired roll RMS "
              f"{act['roll_rms']:.3f} deg, max {act['roll_max']:.3f} deg")
    sched = res.result.metadata.get("scheduling") if res.result is not None else None
    print(f"    supervisor {res.final_state.value}, {len(faults)} faults -> "
          f"{'ok' if ok else 'MISSED'}; the loop's scheduling: {sched}")
    if timers is not None:
        print("    per stage (wrapped; the wrappers' own cost included):")
        timers.report(int(rt["ticks"]), busy * 1e3, stages)
    for e in faults[:3]:
        print(f"      {e}")
    return ok


class _Knots:
    """A sensor reference fed a roll sine at 100 Hz (every 10th tick), as the
    sensor chain feeds it (``--hot``); ``last_info`` feeds the stream watchdog."""

    def __init__(self, design: Any, validate: Callable[[Any], bool]) -> None:
        from stewart.sensors.reference import ReferenceConfig, SensorReference

        self.ref = SensorReference(ReferenceConfig(latency_margin_s=0.01), validate=validate)
        self.home = np.asarray(design.home_pose, dtype=np.float64)
        self.next = 0.0

    def sample(self, t: Any) -> Any:
        tt = float(t)
        while self.next <= tt:
            pose = self.home.copy()
            pose[3] = 0.2 * np.sin(2.0 * self.next)
            self.ref.push(self.next, pose)
            self.next += 0.01
        return self.ref.sample(tt)

    @property
    def last_info(self) -> Any:
        return self.ref.last_info


class _Tap:
    def on_tick(self, snap: Any) -> None:  # the status tap's place, doing nothing
        pass


def _hot(rounds: int = 9, ticks: int = 3000) -> None:
    """The live tick's CPU time, unpaced, against a bare ``mj_step`` (``--hot``)."""
    import mujoco

    from stewart import paper_design
    from stewart.loop import LoopConfig, run_closed_loop
    from stewart.plants.mujoco import MujocoPlant
    from stewart.safety import Supervisor

    design = paper_design()
    plant, bare_plant = MujocoPlant(design), MujocoPlant(design)

    def live(n: int) -> float:
        sup = Supervisor(design)
        knots = _Knots(design, sup.validate_pose)
        sup.watch_stream(knots)
        sup.arm()
        cfg = LoopConfig(design=design, duration=n * 1e-3, plant="mujoco")
        c0 = time.thread_time()
        res = run_closed_loop(cfg, progress=False, supervisor=sup, live_reference=knots,
                              plant=plant, observers=[_Tap()])
        took = (time.thread_time() - c0) / n
        if res.diverged_reason or sup.state.value != "RUNNING":
            raise SystemExit(f"the hot live run did not stay RUNNING: {res.diverged_reason}")
        return took

    def bare(n: int = 1000) -> float:
        m, d = bare_plant.model, bare_plant.data
        c0 = time.thread_time()
        for _ in range(n):
            mujoco.mj_step(m, d)
        return (time.thread_time() - c0) / n

    live(300)  # warm: kernels loaded
    tick, step = [], []
    for _ in range(rounds):
        step.append(bare())
        tick.append(live(ticks))
    ratio = np.array(tick) / np.array(step)
    print(f"  hot live tick (thread CPU, unpaced, {rounds} × {ticks} ticks): median "
          f"{np.median(tick) * 1e6:.1f} µs per tick, bare mj_step {np.median(step) * 1e6:.1f} µs; "
          f"ratio median {np.median(ratio):.2f} (range {ratio.min():.2f}–{ratio.max():.2f})")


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
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    seconds = float(args[0]) if args else 10.0
    neighbours = 0
    staged = "--stages" in sys.argv[1:]
    rt: dict[str, Any] = {}
    for a in sys.argv[1:]:
        if a.startswith("--neighbour"):
            neighbours = int(a.split("=", 1)[1]) if "=" in a else 1
        if a.startswith("--rt-priority="):
            rt["rt_priority"] = int(a.split("=", 1)[1]) or None
    print(f"bench_teleop: {seconds:g} s sessions, paper motion, robust-adaptive on MuJoCo; "
          f"{machine_info()}")
    if "--hot" in sys.argv[1:]:
        _hot()
        print(f"  {machine_info()}")
        return 0
    bare = _bare_mj_step_us()
    print(f"  bare mj_step of the default model: {bare:.1f} µs (median of 7 × 1000)")
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(neighbours)]
    if hogs:
        print(f"  with {neighbours} CPU-bound process(es) beside the sessions: the target is "
              "no deadline fault (lateness and busy time are reported)")
    try:
        strict = not hogs
        st = bare if staged else 0.0
        ok = _session("emulated, reader thread", seconds, strict, st, reader="thread", **rt)
        ok &= _session("emulated, poll per tick", seconds, strict, st, reader="poll", **rt)
        if not missing_hil_tools():
            ok &= _session("hil (real firmware on simavr), reader thread", seconds, strict, st,
                           port="hil", **rt)
        else:
            print("  hil: skipped (AVR toolchain missing)")
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    _cold()
    print(f"  bare mj_step again: {_bare_mj_step_us():.1f} µs; {machine_info()}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
