"""Sweep throughput: the shipped 64-run study on a 1-worker vs a 2-worker LocalCluster.

The study is the first 64 runs of ``studies/paper-sensitivity.toml`` (the
paper law's 8 × 8 γ × λ grid on MuJoCo at 1 kHz) with each run shortened to
``--duration`` seconds (default 2 s; the shipped 10 s with ``--duration 10``).  For each cluster
size the script starts a ``LocalCluster`` (one single-threaded worker process
per core asked for), warms every worker with
one short run (numba cache load + first MuJoCo compile: the worker's
first-run cost, printed), then times ``run_study`` against that cluster's
scheduler — the same client path as ``stewart sweep run --scheduler`` —
from submission to the last row written.  It also times a bare ``mj_step``
loop in this process so the per-run figure can be stated as a ratio.

Target (issue 12): 2 workers ≥ 1.7× faster than 1 worker, wall clock, on a
machine with ≥ 2 free cores.  ``--runs N`` uses the first N runs only.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from _bench import machine_info
from stewart.design import paper_design
from stewart.dynamics import inverse_dynamics
from stewart.plants.mujoco import MujocoPlant
from stewart.sweep.runner import run_study
from stewart.sweep.study import Study, parse_study

STUDY = Path(__file__).resolve().parents[1] / "studies" / "paper-sensitivity.toml"
SPEEDUP_TARGET = 1.7


def _warm() -> float:
    """One short run in this worker: its first-run cost [s]."""
    from stewart.loop import LoopConfig, run_closed_loop

    t0 = time.perf_counter()
    run_closed_loop(LoopConfig(duration=0.05), progress=False)
    return time.perf_counter() - t0


def _bare_step_s(steps: int = 10_000) -> float:
    design = paper_design()
    plant = MujocoPlant(design)
    z = np.zeros(6)
    plant.data.ctrl[:] = inverse_dynamics(design, design.home_pose, z, z)
    m, d = plant.model, plant.data
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / steps


def _study(duration: float) -> Study:
    """The shipped study with its run duration replaced (the file's text, edited)."""
    text = STUDY.read_text(encoding="utf-8")
    edited = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {duration!r}", text)
    return parse_study(edited.encode(), source=f"{STUDY.name} (duration_s = {duration:g})")


def _timed(study: Study, workers: int, runs: int) -> tuple[float, list[float], int]:
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        warm = list(client.run(_warm).values())
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            outcome = run_study(study, Path(tmp) / "sweep", limit=runs,
                                scheduler=cluster.scheduler_address, progress=False,
                                say=lambda m: None)
            wall = time.perf_counter() - t0
    return wall, warm, outcome.ran


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated time per run [s]")
    args = ap.parse_args()
    study = _study(args.duration)
    print(f"machine: {machine_info()}; MuJoCo {mujoco.__version__}")
    bare = _bare_step_s()
    print(f"bare mj_step of the default model: {1e6 * bare:.1f} µs per step")
    results = {}
    for workers in (1, 2):
        wall, warm, ran = _timed(study, workers, args.runs)
        results[workers] = wall
        per_run = wall * workers / max(ran, 1)
        steps = round(args.duration * 1000)
        print(f"{workers} worker(s): {ran} runs of {args.duration:g} s in {wall:.1f} s wall "
              f"({per_run:.2f} s of a worker per run = {per_run / (steps * bare):.2f}× "
              f"{steps} bare mj_step); worker first-run warm-up "
              f"{', '.join(f'{w:.2f}' for w in warm)} s")
    speedup = results[1] / results[2]
    ok = speedup >= SPEEDUP_TARGET
    print(f"speed-up 2 workers / 1 worker: {speedup:.2f}×   target ≥ {SPEEDUP_TARGET:g}   "
          f"{'ok' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
