"""Benchmark ``stewart run`` end to end against its own loop (issue 9, item 7).

Run: ``.venv/bin/python benchmarks/bench_startup.py [ROUNDS]`` (default 3).
Fresh processes, interleaved round by round (the machine is shared); prints
medians of:

* ``stewart run`` (supervised, the default) of 2 s, 10 s (the default) and
  22 s end to end, outputs included, and the loop's own wall time from each
  run's ``summary.json`` (``wall_time_s``: the ticks only); the ratio end to
  end / loop of the 10 s run (target ≤ 2);
* ``stewart run --no-supervise`` of 10 s, the same two figures;
* end to end per simulated second (22 s minus 2 s) against 1000 bare
  ``mj_step`` of the same model measured in this process between the rounds
  (target ratio ≥ 0.35);
* ``stewart --help`` minus ``python -c pass`` (target ≤ 0.3 s);
* the CPU time [s] of each run (the process and its figure child, user +
  system), the figure to compare on a shared machine, where wall times swing.

``--baseline DIR`` (repeatable): also run the same cases with another
checkout's ``DIR/src`` first on ``PYTHONPATH`` (e.g. ``git archive`` of the
commit before a change), interleaved round by round, and print each.

Exits non-zero if a target is missed (by this checkout).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from _bench import fmt, machine_info, report
from stewart.design import paper_design
from stewart.dynamics import inverse_dynamics
from stewart.plants.mujoco import MujocoPlant

E2E_LOOP_TARGET = 2.0      # end to end / the run's own loop, 10 s run
E2E_RATIO_TARGET = 0.35    # 1000 bare mj_step / end-to-end per simulated second
HELP_TARGET_S = 0.3        # stewart --help minus python -c pass


def _env(src: Path | None) -> dict[str, str] | None:
    """The environment that makes ``python -m stewart`` import ``src``'s stewart."""
    if src is None:
        return None
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(src), env.get("PYTHONPATH")) if p)
    return env


def _children_cpu() -> float:
    """CPU time [s] (user + system) of this process's waited-for children so far."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(args: list[str], out: Path, src: Path | None = None
         ) -> tuple[float, float, float]:
    """(end-to-end wall time [s], the loop's wall_time_s, CPU time [s] of the
    process and its figure child) of one ``stewart run``."""
    cmd = [sys.executable, "-m", "stewart", "run", "--no-progress", "--out", str(out), *args]
    cpu0 = _children_cpu()
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=_env(src))
    wall = time.perf_counter() - t0
    cpu = _children_cpu() - cpu0
    loop = json.loads((out / "summary.json").read_text())["wall_time_s"]
    return wall, float(loop), cpu


def _bare_step_s(plant: MujocoPlant, forces: np.ndarray, steps: int = 10000) -> float:
    """Mean wall time [s] of one bare ``mj_step`` of the plant's own model."""
    m, d = plant.model, plant.data
    plant.reset()
    d.ctrl[:] = forces
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / steps


def _wall(cmd: list[str], src: Path | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=_env(src))
    return time.perf_counter() - t0


CASES = {"2 s": ["--duration", "2"], "10 s": [], "22 s": ["--duration", "22"],
         "10 s --no-supervise": ["--no-supervise"]}


def _measure(trees: dict[str, Path | None], rounds: int, plant: MujocoPlant,
             hold: np.ndarray) -> tuple[dict[str, dict[str, list[tuple[float, float, float]]]],
                                        float]:
    """{tree: {case: [(end to end, loop, CPU), ...]}} over ``rounds`` interleaved
    rounds, and the median bare ``mj_step`` [s] measured between them."""
    runs: dict[str, dict[str, list[tuple[float, float, float]]]] = {
        t: {c: [] for c in CASES} for t in trees}
    bares: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for src in trees.values():
            _run(["--duration", "2"], Path(tmp) / "warm", src)  # the disk cache
        for r in range(rounds):
            for name, extra in CASES.items():
                for tree, src in trees.items():
                    out = Path(tmp) / f"{tree}-{r}-{name.replace(' ', '_')}"
                    runs[tree][name].append(_run(extra, out, src))
            bares.append(_bare_step_s(plant, hold))
    return runs, statistics.median(bares)


def _report(tree: str, cases: dict[str, list[tuple[float, float, float]]], bare: float
            ) -> tuple[float, float]:
    """Print one tree's figures; returns (10 s end to end / loop, e2e ratio)."""
    print(f"\n{tree}: stewart run, fresh processes, medians (end to end, the run's own "
          "loop from summary.json wall_time_s, their ratio, CPU of the run and its figure "
          "child)")
    med = {}
    for name, runs in cases.items():
        med[name] = statistics.median(w for w, _, _ in runs)
        loop = statistics.median(lp for _, lp, _ in runs)
        ratio = statistics.median(w / lp for w, lp, _ in runs)
        cpu = statistics.median(c for _, _, c in runs)
        # the least loaded round too: the machines are shared
        least = min(runs)
        print(f"  {'stewart run ' + name:<30s} {fmt(med[name]):>9s}  loop {fmt(loop):>9s}  "
              f"ratio {ratio:5.2f}  CPU {fmt(cpu):>9s}   (fastest: {fmt(least[0])}, "
              f"loop {fmt(least[1])})")
    ratio10 = statistics.median(w / lp for w, lp, _ in cases["10 s"])
    print(f"  {'10 s run: end to end / its loop':<52s} {ratio10:>10.2f}   target ≤ "
          f"{E2E_LOOP_TARGET:g}   {'ok' if ratio10 <= E2E_LOOP_TARGET else 'MISSED'}")
    per_s = (med["22 s"] - med["2 s"]) / 20.0
    e2e = 1000 * bare / per_s
    report("end to end per simulated second (22 s minus 2 s)", per_s)
    print(f"  {'ratio 1000 bare mj_step / that':<52s} {e2e:>10.2f}   target ≥ "
          f"{E2E_RATIO_TARGET:g}   {'ok' if e2e >= E2E_RATIO_TARGET else 'MISSED'}")
    return ratio10, e2e


def _help_start(src: Path | None) -> float:
    """Median ``stewart --help`` minus median ``python -c pass`` [s] (5 each)."""
    helps = [_wall([sys.executable, "-m", "stewart", "--help"], src) for _ in range(5)]
    passes = [_wall([sys.executable, "-c", "pass"], src) for _ in range(5)]
    return statistics.median(helps) - statistics.median(passes)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("rounds", type=int, nargs="?", default=3)
    p.add_argument("--baseline", type=Path, action="append", default=[],
                   help="another checkout, run interleaved with this one (repeatable)")
    args = p.parse_args()
    print(f"machine: {machine_info()}; MuJoCo {mujoco.__version__}")
    design = paper_design()
    plant = MujocoPlant(design)
    z = np.zeros(6)
    hold = np.ascontiguousarray(inverse_dynamics(design, design.home_pose, z, z))
    _bare_step_s(plant, hold)  # warm
    trees: dict[str, Path | None] = {str(b): b / "src" for b in args.baseline}
    trees["this checkout"] = None
    runs, bare = _measure(trees, args.rounds, plant, hold)
    report("\nbare mj_step (this process, between rounds)", bare)
    ok = True
    for tree, src in trees.items():
        ratio10, e2e = _report(tree, runs[tree], bare)
        start = _help_start(src)
        report("stewart --help minus python -c pass", start, HELP_TARGET_S)
        if src is None:
            ok = ratio10 <= E2E_LOOP_TARGET and e2e >= E2E_RATIO_TARGET \
                and start <= HELP_TARGET_S
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
