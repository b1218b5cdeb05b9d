"""Benchmark the dynamics (public functions, validation on).

Run: ``.venv/bin/python benchmarks/bench_dynamics.py``.  Prints median timings:

* ``inverse_dynamics`` of a 10 000-sample paper trajectory (target ≤ 50 ms);
* ``inverse_dynamics`` and ``forward_dynamics`` of one state;
* ``mass_matrix`` of one pose;
* ``ModelPlant.step`` at dt = 1 ms with the default internal step (2.5e-4 s,
  four RK4 sub-steps) and with 1e-3 s (one sub-step);
* the accuracy of the default internal step (pose after 1 s of feed-forward
  versus a 1e-5 s reference).

"cold" = first call in a fresh process (numba loads its on-disk cache, or
compiles if the cache is missing); "warm" = median of repeated calls.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import numpy as np

import stewart
from stewart import dynamics as dy
from stewart.plants.model import ModelPlant
from stewart.trajectory import paper_reference


def _median(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    design = stewart.paper_design()
    ref = paper_reference()
    s = ref.sample(np.linspace(0.0, 10.0, 10_000))
    one = ref.sample(np.array(1.234))
    hold = dy.inverse_dynamics(design, design.home_pose, np.zeros(6), np.zeros(6))

    t0 = time.perf_counter()
    dy.inverse_dynamics(design, s.pose, s.twist, s.twist_dot)
    cold = time.perf_counter() - t0

    rows = [
        ("inverse_dynamics, 10 000 samples (cold)", cold),
        ("inverse_dynamics, 10 000 samples (warm)",
         _median(lambda: dy.inverse_dynamics(design, s.pose, s.twist, s.twist_dot), 30)),
        ("inverse_dynamics, 1 state (warm)",
         _median(lambda: dy.inverse_dynamics(design, one.pose, one.twist, one.twist_dot), 2000)),
        ("forward_dynamics, 1 state (warm)",
         _median(lambda: dy.forward_dynamics(design, one.pose, one.twist, hold), 2000)),
        ("mass_matrix, 1 pose (warm)",
         _median(lambda: dy.mass_matrix(design, one.pose), 2000)),
    ]
    for h in (2.5e-4, 1e-3):
        plant = ModelPlant(design, internal_step=h)
        plant.reset()
        plant.step(hold, 1e-3)
        rows.append((f"ModelPlant.step(dt=1 ms), internal_step={h:g} s (warm)",
                     _median(lambda p=plant: p.step(hold, 1e-3), 3000)))

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, numpy {np.__version__}")
    for name, sec in rows:
        unit, scale = ("ms", 1e3) if sec > 1e-3 else ("µs", 1e6)
        print(f"  {name:<62s} {sec * scale:9.2f} {unit}")

    # accuracy of the internal step: open-loop feed-forward of the paper motion
    times = np.arange(1000) * 1e-3
    forces = dy.inverse_dynamics(design, *(lambda r: (r.pose, r.twist, r.twist_dot))(
        ref.sample(times + 5e-4)))
    ends = {}
    for h in (1e-3, 5e-4, 2.5e-4, 1e-5):
        plant = ModelPlant(design, internal_step=h)
        plant.reset()
        for f in forces:
            meas = plant.step(f, 1e-3)
        ends[h] = meas.pose
    for h in (1e-3, 5e-4, 2.5e-4):
        err = np.abs(ends[h] - ends[1e-5])
        print(f"  internal_step {h:g} s: pose after 1 s vs 1e-5 s reference: "
              f"{err[:3].max() * 1e6:.3g} µm, {np.rad2deg(err[3:].max()) * 1e3:.3g} mdeg")


if __name__ == "__main__":
    main()
