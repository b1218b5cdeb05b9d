"""Benchmark the closed loop: the paper's experiment on MuJoCo at 1 kHz.

Run: ``.venv/bin/python benchmarks/bench_loop.py``.  Prints medians of:

* ``run_closed_loop(LoopConfig())`` — the default experiment as ``stewart run``
  runs it (10 s, paper-faithful adaptive PID, MuJoCo plant, reference
  precomputed, full logging): wall time, speed-up over real time (target ≥ 20×);
* a bare ``mujoco.mj_step`` loop of the same model for the same 10 000 steps,
  interleaved round by round with the closed loop (the machine is shared), and
  the ratio bare / closed loop (target ≥ 0.35);
* a breakdown per tick: ``MujocoPlant.step``, ``controller.update``,
  ``controller.state``, building the tick's ``LegReference``, and the batch
  reference precomputation (sampling + ``inverse_kinematics`` +
  ``leg_rates`` + ``leg_accelerations`` for all 10 000 ticks) amortised;
* the same experiment through the safety supervisor
  (``supervised_run``, what ``stewart run --supervise`` runs), interleaved
  with the bare default, for information (no target: issue 4's targets are
  for the default experiment, which runs bare);
* the other controllers' loops (one warm run each) for information.

"warm" = after a first run in this process; "cold" = the first run in a fresh
process (numba kernels from the on-disk cache, MuJoCo model compiled).
Exits non-zero if a target is missed.
"""

from __future__ import annotations

import statistics
import sys
import time

import mujoco
import numpy as np

from _bench import cold_seconds, fmt, machine_info, median_seconds, report
from stewart.control import LegReference
from stewart.design import paper_design
from stewart.dynamics import inverse_dynamics
from stewart.experiments import default_controllers, supervised_run
from stewart.loop import LoopConfig, _precompute_reference, run_closed_loop
from stewart.plants.mujoco import MujocoPlant

ROUNDS = 7
SPEEDUP_TARGET = 20.0
RATIO_TARGET = 0.35


def _bare_block(plant: MujocoPlant, forces: np.ndarray, steps: int) -> float:
    """Wall time [s] of ``steps`` bare ``mj_step`` calls on the plant's own model."""
    m, d = plant.model, plant.data
    plant.reset()
    d.ctrl[:] = forces
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return time.perf_counter() - t0


def main() -> int:
    print(f"machine: {machine_info()}; MuJoCo {mujoco.__version__}")
    design = paper_design()
    cfg = LoopConfig()
    ticks = cfg.ticks
    z = np.zeros(6)
    hold = np.ascontiguousarray(inverse_dynamics(design, design.home_pose, z, z))

    imp, first = cold_seconds(
        "from stewart.loop import LoopConfig, run_closed_loop",
        "run_closed_loop(LoopConfig(), progress=False)", runs=3)
    print(f"\ncold: import {fmt(imp)}, first default run {fmt(first)} "
          f"(numba cache load + MuJoCo compile + 10 s simulated)")

    bare_plant = MujocoPlant(design)
    run_closed_loop(cfg, progress=False)  # warm
    _bare_block(bare_plant, hold, ticks)
    loops, bares = [], []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        result = run_closed_loop(cfg, progress=False)
        loops.append(time.perf_counter() - t0)
        bares.append(_bare_block(bare_plant, hold, ticks))
    ratios = [b / lp for b, lp in zip(bares, loops, strict=True)]
    loop_s, bare_s, ratio = statistics.median(loops), statistics.median(bares), \
        statistics.median(ratios)
    speedup = cfg.duration / loop_s
    s = result.summary()
    print(f"\ndefault experiment (10 s at 1 kHz, {ticks} ticks), warm, median of {ROUNDS} "
          "rounds interleaved with the bare loop")
    report("run_closed_loop(LoopConfig()) wall time", loop_s)
    report("  per tick", loop_s / ticks)
    print(f"  {'speed-up over real time':<52s} {speedup:>9.1f}×   target ≥ "
          f"{SPEEDUP_TARGET:g}×  {'ok' if speedup >= SPEEDUP_TARGET else 'MISSED'}")
    report("bare mj_step loop, same model, per step", bare_s / ticks)
    print(f"  {'ratio bare / closed loop (paired rounds)':<52s} {ratio:>10.2f}   target ≥ "
          f"{RATIO_TARGET:g}   {'ok' if ratio >= RATIO_TARGET else 'MISSED'}")
    print(f"  (result: leg RMS last 5 s {1e3 * s['leg_rms_error_last_5s_m']:.3f} mm, "
          f"diverged {s['diverged']})")

    # ---------------------------------------------------------------- supervised
    supervised_run(cfg)  # warm the supervisor's kernels
    plain, supervised = [], []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        run_closed_loop(cfg, progress=False)
        plain.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        _, sup = supervised_run(cfg)
        supervised.append(time.perf_counter() - t0)
    extra = [(b - a) / ticks for a, b in zip(plain, supervised, strict=True)]
    sup_s = statistics.median(supervised)
    print(f"\nthe same experiment through the safety supervisor (supervised_run), warm, "
          f"median of {ROUNDS} rounds interleaved with the bare run; final state "
          f"{sup.state.value}")
    report("supervised_run(LoopConfig()) wall time", sup_s)
    print(f"  {'speed-up over real time':<52s} {cfg.duration / sup_s:>9.1f}×")
    report("  supervisor per tick (paired difference, incl. start())",
           statistics.median(extra))
    print(f"  {'ratio bare mj_step / supervised loop':<52s} {bare_s / sup_s:>10.2f}")

    # ---------------------------------------------------------------- breakdown
    plant = MujocoPlant(design)
    meas = plant.reset()
    ctrl = cfg.controller.build(design, dt=cfg.dt)
    times = np.arange(ticks) * cfg.dt
    batch = _precompute_reference(cfg, times)
    k = 1234
    sample = batch.sample

    def make_ref() -> LegReference:
        return LegReference(lengths=batch.lengths[k], rates=batch.rates[k],
                            accelerations=batch.accelerations[k], pose=sample.pose[k],
                            twist=sample.twist[k], twist_dot=sample.twist_dot[k])

    ref = make_ref()
    parts = {
        "MujocoPlant.step(forces, 1e-3)": median_seconds(lambda: plant.step(hold, 1e-3),
                                                         number=2000, repeat=9),
        "controller.update (paper-adaptive)": median_seconds(
            lambda: ctrl.update(0.0, meas, ref), number=20000, repeat=9),
        "controller.state()": median_seconds(ctrl.state, number=20000, repeat=9),
        "LegReference of the tick (6 row views)": median_seconds(make_ref, number=20000,
                                                                 repeat=9),
        "reference precompute (batch), per tick": median_seconds(
            lambda: _precompute_reference(cfg, times), number=1, repeat=9) / ticks,
    }
    print("\nbreakdown per tick, warm medians")
    for name, sec in parts.items():
        report(name, sec)
    rest = loop_s / ticks - sum(parts.values())
    report("rest of the loop (logging, bookkeeping)", max(rest, 0.0))
    ctrl_share = (parts["controller.update (paper-adaptive)"]
                  + parts["controller.state()"]) / (loop_s / ticks)
    print(f"  controller share of the tick: {100 * ctrl_share:.0f} %; plant share: "
          f"{100 * parts['MujocoPlant.step(forces, 1e-3)'] / (loop_s / ticks):.0f} %")

    # ---------------------------------------------------------------- others
    print("\nother controllers, default experiment on MuJoCo, warm, one run each")
    from dataclasses import replace
    for label, params in default_controllers(design).items():
        c = replace(cfg, controller=params)
        run_closed_loop(replace(c, duration=0.05), progress=False)  # warm this controller
        t0 = time.perf_counter()
        run_closed_loop(c, progress=False)
        wall = time.perf_counter() - t0
        print(f"  {label:<34s} {fmt(wall):>9s}  {cfg.duration / wall:6.1f}× real time, "
              f"{fmt(wall / ticks)} per tick")

    ok = speedup >= SPEEDUP_TARGET and ratio >= RATIO_TARGET
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
