"""Benchmark: inverse and forward kinematics through the public functions.

Acceptance targets (issue 2, 2-core machine): IK of one pose ≤ 5 µs and of
10⁶ poses ≤ 0.3 s; FK of one pose from a warm start (guess within 1 mm and
0.01 rad) ≤ 30 µs and of 10⁵ such poses ≤ 0.5 s.  Run:
``.venv/bin/python benchmarks/bench_kinematics.py`` (or ``make bench``).

Each timing is also given as a multiple of a bare ``mujoco.mj_step`` of the
default plant measured in the same run (the machine is shared: ratios travel
better than times).  FK is timed with its default ``method="auto"`` (Newton,
the tracker only where Newton fails its check, docs/kinematics.md) and, for
the tracker's own cost, with ``method="track"`` on the same warm starts.
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np

from _bench import cold_seconds, fmt, machine_info, median_seconds, report
from stewart import forward_kinematics, inverse_kinematics, paper_design
from stewart.plants.mujoco import MujocoPlant


def _poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    home = paper_design().home_pose
    return home + rng.uniform(-1, 1, (n, 6)) * [0.05, 0.05, 0.05, 0.3, 0.3, 0.3]


def _warm_guesses(poses: np.ndarray, seed: int) -> np.ndarray:
    # within 1 mm (each axis ≤ 1/√3 mm) and 0.01 rad (each angle ≤ 0.01/√3 rad)
    rng = np.random.default_rng(seed)
    offs = np.concatenate([rng.uniform(-1, 1, poses.shape[:-1] + (3,)) * 1e-3 / np.sqrt(3),
                           rng.uniform(-1, 1, poses.shape[:-1] + (3,)) * 0.01 / np.sqrt(3)],
                          axis=-1)
    return poses + offs


def _bare_mj_step_seconds() -> float:
    """Median wall time [s] of one bare ``mj_step`` of the default plant's model."""
    plant = MujocoPlant(paper_design())
    m, data = plant.model, plant.data
    return median_seconds(lambda: mujoco.mj_step(m, data), number=2000, repeat=15)


def main() -> int:
    print("bench_kinematics —", machine_info())
    d = paper_design()
    ok = True
    step = _bare_mj_step_seconds()
    report("bare mj_step of the default plant (reference)", step)

    def timed(name: str, seconds: float, target: float | None = None) -> bool:
        return report(f"{name} [{seconds / step:.3g} mj_step]", seconds, target)

    pose = _poses(1, 0)[0]
    ok &= timed("IK, one pose (warm, median)",
                median_seconds(lambda: inverse_kinematics(d, pose), number=5000, repeat=15),
                5e-6)
    big = _poses(1_000_000, 1)
    ok &= timed("IK, 10^6 poses (warm, median)",
                median_seconds(lambda: inverse_kinematics(d, big), number=1, repeat=7), 0.3)
    lengths = inverse_kinematics(d, pose)
    guess = _warm_guesses(pose, 2)
    res = forward_kinematics(d, lengths, guess=guess)
    assert res.converged and np.max(np.abs(res.pose - pose)) < 1e-9, res.message()
    ok &= timed("FK, one pose, warm start 1 mm / 0.01 rad (warm, median)",
                median_seconds(lambda: forward_kinematics(d, lengths, guess=guess),
                               number=2000, repeat=15), 30e-6)
    poses = _poses(100_000, 3)
    L = inverse_kinematics(d, poses)
    G = _warm_guesses(poses, 4)
    res = forward_kinematics(d, L, guess=G)
    err = float(np.max(np.abs(res.pose - poses)))
    assert bool(np.all(res.converged)) and err < 1e-9, f"FK batch error {err}"
    print(f"    (FK batch: all converged, max |pose error| {err:.1e}, "
          f"mean {float(np.mean(res.iterations)):.2f} iterations)")
    ok &= timed("FK, 10^5 poses, warm starts (warm, median)",
                median_seconds(lambda: forward_kinematics(d, L, guess=G), number=1, repeat=7),
                0.5)
    res = forward_kinematics(d, L, guess=G, method="track")
    err = float(np.max(np.abs(res.pose - poses)))
    assert bool(np.all(res.converged)) and err < 1e-9, f"FK track batch error {err}"
    print(f"    (tracker batch: all converged, max |pose error| {err:.1e}, "
          f"mean {float(np.mean(res.iterations)):.2f} linear solves)")
    timed("FK method='track', one pose, same warm start (warm, median)",
          median_seconds(lambda: forward_kinematics(d, lengths, guess=guess, method="track"),
                         number=2000, repeat=15))
    timed("FK method='track', 10^5 poses, same warm starts",
          median_seconds(lambda: forward_kinematics(d, L, guess=G, method="track"),
                         number=1, repeat=5))
    setup = ("import numpy as np\nfrom stewart import paper_design, inverse_kinematics, "
             "forward_kinematics\nd = paper_design()\np = d.home_pose + 0.01")
    imp, first = cold_seconds(setup, "inverse_kinematics(d, p)")
    report(f"IK, first call in a fresh process (cold; import {fmt(imp)})", first)
    imp, first = cold_seconds(setup + "\nl = inverse_kinematics(d, p)",
                              "forward_kinematics(d, l, guess=p + 1e-4)")
    report(f"FK, first call in a fresh process (cold; import {fmt(imp)})", first)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
