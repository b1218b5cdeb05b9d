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
* the same experiment through the safety supervisor (``supervised_run``,
  what ``stewart run`` runs by default), interleaved with the bare run: the
  ratio bare ``mj_step`` / supervised loop (target ≥ 0.45) and the
  supervisor's cost per tick as a fraction of a bare ``mj_step`` (target ≤
  10 %);
* end to end: ``stewart run --duration 22`` minus ``stewart run --duration 2``
  (fresh processes, outputs included), per simulated second, against 1000 bare
  ``mj_step`` (target ratio ≥ 0.35), and the ``stewart --help`` start-up
  against ``python -c pass`` (target ≤ 0.3 s more);
* the other controllers' loops (one warm run each) for information.

"warm" = after a first run in this process; "cold" = the first run in a fresh
process (numba kernels from the on-disk cache, MuJoCo model compiled).
Exits non-zero if a target is missed.

``bench_loop.py --supervisor [--cpu]`` measures only the supervisor's share:
rounds of (bare ``mj_step`` block, unsupervised run, supervised run) in turn,
the two supervisor ratios above, and the time inside each of its hooks during
a supervised run (``--rounds N``: N rounds instead of 7); ``--cpu`` times
with this thread's CPU time (``time.thread_time``) instead of the wall clock,
so that the figures hold on a loaded shared machine (docs/performance.md,
"Supervisor per tick (helper round 3)").
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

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
#: Issue 4's speed-up over real time, measured on the faster machines of our
#: kind; machines differ ~3x, so the gating targets are the ratios below.
SPEEDUP_TARGET = 20.0
RATIO_TARGET = 0.5        # bare mj_step / unsupervised closed loop (issue 9)
SUP_RATIO_TARGET = 0.45   # bare mj_step / supervised closed loop
SUP_SHARE_TARGET = 0.10   # supervisor per tick / bare mj_step
E2E_RATIO_TARGET = 0.35   # 1000 bare mj_step / end-to-end per simulated second


def _bare_block(plant: MujocoPlant, forces: np.ndarray, steps: int,
                clock: Callable[[], float] = time.perf_counter) -> float:
    """Time [s] (``clock``) of ``steps`` bare ``mj_step`` calls on the plant's own model."""
    m, d = plant.model, plant.data
    plant.reset()
    d.ctrl[:] = forces
    t0 = clock()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return clock() - t0


def _timed_hooks(sup_cls: type, clock: Callable[[], float]) -> dict[str, tuple[float, int]]:
    """Seconds per tick inside each supervisor hook during a supervised default
    run, and how often it was called (each hook wrapped by ``clock``; the
    wrapper's own cost subtracted per call).  The compiled ticks call the
    Python hooks only on the ticks they hand back (docs/architecture.md,
    "Compiled ticks"): the rest of the supervisor's work is inside the chunk."""
    spent: dict[str, float] = {}
    calls: dict[str, int] = {}
    saved = {}
    for name in ("filter_reference", "filter_forces", "start"):
        inner = saved[name] = getattr(sup_cls, name)
        spent[name] = 0.0
        calls[name] = 0

        def timed(self: Any, *args: Any, _inner: Any = inner, _name: str = name,
                  **kwargs: Any) -> Any:
            calls[_name] += 1
            t0 = clock()
            try:
                return _inner(self, *args, **kwargs)
            finally:
                spent[_name] += clock() - t0
        setattr(sup_cls, name, timed)
    try:
        cfg = LoopConfig()
        supervised_run(cfg)
        for name in spent:
            spent[name] = 0.0
            calls[name] = 0
        supervised_run(cfg)
    finally:
        for name, inner in saved.items():
            setattr(sup_cls, name, inner)
    t0 = clock()
    for _ in range(1000):
        clock()
    overhead = (clock() - t0) / 1000
    ticks = cfg.ticks
    return {name: (max(0.0, v - overhead * calls[name]) / ticks, calls[name])
            for name, v in spent.items()}


def supervisor_only(clock: Callable[[], float], rounds: int = ROUNDS) -> int:
    """The supervisor's share of the closed loop (``--supervisor``)."""
    from stewart.safety import Supervisor

    print(f"machine: {machine_info()}; MuJoCo {mujoco.__version__}; clock "
          f"{clock.__name__}")
    design = paper_design()
    cfg = LoopConfig()
    ticks = cfg.ticks
    z = np.zeros(6)
    hold = np.ascontiguousarray(inverse_dynamics(design, design.home_pose, z, z))
    bare_plant = MujocoPlant(design)
    run_closed_loop(cfg, progress=False)  # warm
    supervised_run(cfg)
    _bare_block(bare_plant, hold, ticks, clock)
    bares, plain, supervised = [], [], []
    for _ in range(rounds):
        bares.append(_bare_block(bare_plant, hold, ticks, clock))
        t0 = clock()
        run_closed_loop(cfg, progress=False)
        plain.append(clock() - t0)
        t0 = clock()
        supervised_run(cfg)
        supervised.append(clock() - t0)
    med = statistics.median
    bare = med(bares) / ticks
    sup_tick = med([(b - a) / ticks for a, b in zip(plain, supervised, strict=True)])
    sup_ratio = med([b / s for b, s in zip(bares, supervised, strict=True)])
    print(f"\nmedians of {rounds} rounds (bare block, unsupervised, supervised in turn)")
    report("bare mj_step, per step", bare)
    report("unsupervised closed loop, per tick", med(plain) / ticks)
    report("supervised closed loop, per tick", med(supervised) / ticks)
    report("supervisor per tick (paired difference, incl. start())", sup_tick)
    print(f"  {'ratio bare mj_step / supervised loop (paired rounds)':<52s} {sup_ratio:>10.2f}"
          f"   target ≥ {SUP_RATIO_TARGET:g}")
    print(f"  {'supervisor per tick / bare mj_step':<52s} {100 * sup_tick / bare:>9.0f} %   "
          f"target ≤ {100 * SUP_SHARE_TARGET:g} %")
    print("inside the hooks during one supervised run, per tick")
    for name, (sec, n) in _timed_hooks(Supervisor, clock).items():
        report(f"  Supervisor.{name} ({n} calls)" + (", amortised" if name == "start" else ""),
               sec)
    ok = sup_ratio >= SUP_RATIO_TARGET and sup_tick / bare <= SUP_SHARE_TARGET
    return 0 if ok else 1


def main() -> int:
    if "--supervisor" in sys.argv[1:]:
        rounds = ROUNDS
        if "--rounds" in sys.argv[1:]:
            rounds = int(sys.argv[sys.argv.index("--rounds") + 1])
        return supervisor_only(time.thread_time if "--cpu" in sys.argv[1:]
                               else time.perf_counter, rounds)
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
    print(f"  {'speed-up over real time':<52s} {speedup:>9.1f}×   (issue 4: ≥ "
          f"{SPEEDUP_TARGET:g}× on the faster machines; information)")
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
    sup_tick = statistics.median(extra)
    report("  supervisor per tick (paired difference, incl. start())", sup_tick)
    sup_ratio = bare_s / sup_s
    sup_share = sup_tick / (bare_s / ticks)
    print(f"  {'ratio bare mj_step / supervised loop':<52s} {sup_ratio:>10.2f}   target ≥ "
          f"{SUP_RATIO_TARGET:g}   {'ok' if sup_ratio >= SUP_RATIO_TARGET else 'MISSED'}")
    print(f"  {'supervisor per tick / bare mj_step':<52s} {100 * sup_share:>9.0f} %   target ≤ "
          f"{100 * SUP_SHARE_TARGET:g} %  {'ok' if sup_share <= SUP_SHARE_TARGET else 'MISSED'}")
    e2e_ratio = _end_to_end(bare_s / ticks)

    # ---------------------------------------------------------------- breakdown
    plant = MujocoPlant(design)
    meas = plant.reset()
    ctrl = cfg.controller.build(design, dt=cfg.dt)
    times = np.arange(ticks) * cfg.dt
    batch = _precompute_reference(cfg, times, None)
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
            lambda: _precompute_reference(cfg, times, None), number=1, repeat=9) / ticks,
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

    ok = (ratio >= RATIO_TARGET
          and sup_ratio >= SUP_RATIO_TARGET and sup_share <= SUP_SHARE_TARGET
          and e2e_ratio >= E2E_RATIO_TARGET)
    return 0 if ok else 1


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def _end_to_end(bare_step_s: float) -> float:
    """`stewart run` of 22 s minus 2 s, per simulated second, against 1000 bare
    mj_step; and `stewart --help` against `python -c pass`.  Returns the ratio."""
    with tempfile.TemporaryDirectory() as tmp:
        base = [sys.executable, "-m", "stewart", "run", "--no-progress"]
        _wall(base + ["--duration", "2", "--out", f"{tmp}/w"])  # warm the disk cache
        short = statistics.median(_wall(base + ["--duration", "2", "--out", f"{tmp}/a"])
                                  for _ in range(3))
        long = statistics.median(_wall(base + ["--duration", "22", "--out", f"{tmp}/b"])
                                 for _ in range(3))
        bare_short = statistics.median(_wall(base + ["--no-supervise", "--duration", "2",
                                                     "--out", f"{tmp}/c"]) for _ in range(3))
    per_s = (long - short) / 20.0
    e2e = 1000 * bare_step_s / per_s
    helps = [_wall([sys.executable, "-m", "stewart", "--help"]) for _ in range(5)]
    passes = [_wall([sys.executable, "-c", "pass"]) for _ in range(5)]
    start = statistics.median(helps) - statistics.median(passes)
    print("\nend to end (fresh processes, outputs included, medians of 3)")
    report("stewart run --duration 2", short)
    report("stewart run --no-supervise --duration 2", bare_short)
    report("stewart run --duration 22", long)
    report("  per simulated second (22 s minus 2 s)", per_s)
    print(f"  {'ratio 1000 bare mj_step / that':<52s} {e2e:>10.2f}   target ≥ "
          f"{E2E_RATIO_TARGET:g}   {'ok' if e2e >= E2E_RATIO_TARGET else 'MISSED'}")
    report("stewart --help minus python -c pass", start)
    return e2e


if __name__ == "__main__":
    sys.exit(main())
