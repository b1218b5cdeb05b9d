"""Benchmark the safety supervisor (stewart.safety) as the loop calls it.

Run: ``.venv/bin/python benchmarks/bench_safety.py``.  Prints medians of:

* ``Supervisor.start`` on the default 10 s trajectory (10 000 samples checked
  in full: workspace, leg speeds/accelerations/steps, inverse-dynamics forces);
* one control tick (``filter_reference`` + ``filter_forces``) while RUNNING:
  a row of the validated trajectory (trusted: cheap checks only), a new pose
  (a live sample: cheap checks + the full ``check_pose``), and a refused one;
* one tick while holding (hold controller) and the entry into SAFE_STOP
  (planning the deceleration);
* the default experiment on MuJoCo with and without the supervisor
  (information: the machine is shared, differences of whole runs are noisy).

Target: one RUNNING tick on a validated trajectory ≤ 20 µs.

``--cpu``: time with this thread's CPU time (``time.thread_time``) instead of
the wall clock, for figures that hold on a loaded shared machine.

"warm" = after a first call in this process; "cold" = ``import stewart.safety``
and the first supervised tick in a fresh process (numba kernels from the cache).
Exits non-zero if a target is missed.
"""

from __future__ import annotations

import statistics
import sys
import time
import types

import numpy as np

from _bench import cold_seconds, fmt, machine_info, median_seconds, report
from stewart.control.base import LegReference
from stewart.design import paper_design
from stewart.kinematics import inverse_kinematics, leg_accelerations, leg_rates
from stewart.loop import LoopConfig, _precompute_reference, run_closed_loop
from stewart.plants.base import Measurement
from stewart.safety import SafetyLimits, Supervisor
from stewart.trajectory import ReferenceSample

TICK_TARGET = 20e-6


def _meas(design, pose: np.ndarray, forces: np.ndarray) -> Measurement:  # type: ignore[no-untyped-def]
    return Measurement(time=0.0, leg_lengths=inverse_kinematics(design, pose),
                       leg_rates=np.zeros(6), actuator_forces=forces, pose=pose.copy(),
                       twist=np.zeros(6))


def _ref(design, pose: np.ndarray) -> LegReference:  # type: ignore[no-untyped-def]
    z = np.zeros(6)
    return LegReference(lengths=inverse_kinematics(design, pose), rates=leg_rates(design, pose, z),
                        accelerations=leg_accelerations(design, pose, z, z), pose=pose,
                        twist=z, twist_dot=z)


class _PassThrough:
    """A supervisor that changes nothing (measures the loop's side of the hooks)."""

    events: list[object] = []
    state = "RUNNING"
    controller_active = True

    def watch_controller(self, controller) -> None:  # type: ignore[no-untyped-def]
        return None

    def screen_reference(self, t, sample):  # type: ignore[no-untyped-def]
        return sample

    def start(self, t0, measurement, reference_batch) -> None:  # type: ignore[no-untyped-def]
        return None

    def controller_failed(self, t, exc) -> None:  # type: ignore[no-untyped-def]
        raise exc

    def record_exception(self, t, exc) -> None:  # type: ignore[no-untyped-def]
        return None

    def estop(self, message: str = "") -> None:
        return None

    def filter_reference(self, t, measurement, reference):  # type: ignore[no-untyped-def]
        return reference

    def filter_forces(self, t, measurement, forces, controller_state):  # type: ignore[no-untyped-def]
        return forces


def main() -> int:
    clock = time.perf_counter
    if "--cpu" in sys.argv[1:]:
        import _bench

        clock = time.thread_time
        _bench.time = types.SimpleNamespace(perf_counter=clock)  # type: ignore[assignment]
    print(f"machine: {machine_info()}; clock {clock.__name__}")
    design = paper_design()
    cfg = LoopConfig()
    times = np.arange(cfg.ticks) * cfg.dt
    batch = _precompute_reference(cfg, times, None)
    home = design.home_pose.copy()
    F = np.full(6, 12.7)
    m = _meas(design, home, F)
    ok = True

    def start() -> None:
        sup = Supervisor(design)
        sup.arm()
        sup.start(0.0, m, batch.sample)

    print("start (validate before move), warm:")
    report("Supervisor.start, 10 000-sample trajectory", median_seconds(start, number=1,
                                                                        repeat=7))

    lim = SafetyLimits(following_error=1.0)  # the measurement double does not follow
    state = {"gains": np.ones((6, 3)), "integrators": np.zeros(6)}

    def ticker(refs: list[LegReference], sup: Supervisor) -> tuple[float, Supervisor]:
        clock = [0.0]
        k = [0]

        def tick() -> None:
            clock[0] += cfg.dt
            r = refs[k[0] % len(refs)]
            k[0] += 1
            sup.filter_reference(clock[0], m, r)
            sup.filter_forces(clock[0], m, F, state)
        return median_seconds(tick, number=2000, repeat=7), sup

    def running() -> Supervisor:
        sup = Supervisor(design, lim)
        sup.arm()
        sup.start(0.0, m, ReferenceSample(pose=np.tile(home, (1, 1)), twist=np.zeros((1, 6)),
                                          twist_dot=np.zeros((1, 6))))
        return sup

    print("one tick (filter_reference + filter_forces), warm:")
    # trusted rows: a trajectory that holds home, so every tick is its row
    sup = Supervisor(design, lim)
    sup.arm()
    n = 20_000
    hold_batch = ReferenceSample(pose=np.tile(home, (n, 1)), twist=np.zeros((n, 6)),
                                 twist_dot=np.zeros((n, 6)))
    sup.start(0.0, m, hold_batch)
    s_trusted, _ = ticker([_ref(design, home)], sup)
    ok &= report("RUNNING, a row of the validated trajectory", s_trusted, TICK_TARGET)
    wiggle = [_ref(design, home + np.array([0, 0, 1e-5 * (k % 2), 0, 0, 0])) for k in range(2)]
    s_new, _ = ticker(wiggle, running())
    report("RUNNING, a new pose (full check_pose)", s_new)
    far = [_ref(design, home + np.array([0, 0, 0.01, 0, 0, 0]))]
    s_ref, sup_r = ticker(far, running())
    report("RUNNING, a refused reference (step limit)", s_ref)
    assert sup_r.counters.get("refused_ticks", 0) > 0
    held = running()
    held.estop()
    s_hold, _ = ticker([_ref(design, home)], held)
    report("SAFE_STOP, hold controller", s_hold)

    def stop_entry() -> None:
        sup = running()
        sup.estop()
    entry = median_seconds(stop_entry, number=20, repeat=5) - median_seconds(
        running, number=20, repeat=5)
    report("entering SAFE_STOP (plan the 0.1 s deceleration)", entry)

    print("default experiment on MuJoCo (10 s at 1 kHz), warm, interleaved rounds:")
    plain, null, supervised = [], [], []
    for _ in range(7):
        t0 = clock()
        run_closed_loop(cfg, progress=False)
        plain.append(clock() - t0)
        t0 = clock()
        run_closed_loop(cfg, progress=False, supervisor=_PassThrough())
        null.append(clock() - t0)
        ctrl = cfg.controller.build(design, dt=cfg.dt)
        sup = Supervisor(design)
        sup.arm()  # the loop itself guards the controller (controller_active)
        t0 = clock()
        run_closed_loop(cfg, progress=False, supervisor=sup, controller=ctrl)
        supervised.append(clock() - t0)
    a, n0, b = (statistics.median(x) for x in (plain, null, supervised))
    report("run_closed_loop without supervisor", a)
    report("run_closed_loop with a pass-through supervisor", n0)
    report("run_closed_loop with the supervisor (guarded controller)", b)
    loop_side = statistics.median([(y - x) / cfg.ticks for x, y in zip(plain, null,
                                                                          strict=True)])
    per_tick = statistics.median([(y - x) / cfg.ticks for x, y in zip(null, supervised,
                                                                         strict=True)])
    report("loop's own extra work when supervised, per tick", loop_side)
    report("supervisor per tick in the loop (incl. start)", per_tick)

    imp, first = cold_seconds(
        "import numpy as np\nfrom stewart.safety import Supervisor\n"
        "from stewart import paper_design\nfrom stewart.plants.base import Measurement\n"
        "from stewart.kinematics import inverse_kinematics\nd = paper_design()\n"
        "h = d.home_pose.copy()\n"
        "m = Measurement(time=0.0, leg_lengths=inverse_kinematics(d, h), leg_rates=np.zeros(6),"
        " actuator_forces=np.zeros(6), pose=h, twist=np.zeros(6))\n"
        "from stewart.trajectory import ReferenceSample\n"
        "s = ReferenceSample(pose=h[None], twist=np.zeros((1, 6)), twist_dot=np.zeros((1, 6)))",
        "sup = Supervisor(d); sup.arm(); sup.start(0.0, m, s)")
    print(f"cold: import + setup {fmt(imp)}, first arm+start {fmt(first)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
