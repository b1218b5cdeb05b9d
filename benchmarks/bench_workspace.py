"""Benchmark: pose validity (check_pose), statics and the workspace maps.

Acceptance target (issue 2): the validity check of 10⁶ poses ≤ 3 s; the
safety supervisor also calls it per sensor sample (aim ≤ 20 µs for one pose).
Run: ``.venv/bin/python benchmarks/bench_workspace.py`` (or ``make bench``).
"""

from __future__ import annotations

import sys

import numpy as np

from _bench import cold_seconds, fmt, machine_info, median_seconds, report
from stewart import paper_design
from stewart.workspace import (
    check_pose,
    orientation_workspace,
    position_workspace,
    static_leg_forces,
)


def main() -> int:
    print("bench_workspace —", machine_info())
    d = paper_design()
    ok = True
    rng = np.random.default_rng(0)
    pose = d.home_pose + [0.01, -0.02, 0.03, 0.1, -0.05, 0.2]
    ok &= report("check_pose, one pose (warm, median)",
                 median_seconds(lambda: check_pose(d, pose), number=3000, repeat=15), 20e-6)
    big = d.home_pose + rng.uniform(-1, 1, (1_000_000, 6)) * [0.1, 0.1, 0.1, 0.5, 0.5, 0.8]
    res = check_pose(d, big)
    print(f"    (10^6 random poses: {res.n_invalid} invalid, every constraint evaluated "
          "for every pose)")
    ok &= report("check_pose, 10^6 poses (warm, median)",
                 median_seconds(lambda: check_pose(d, big), number=1, repeat=5), 3.0)
    valid = big[res.valid.ravel()][:1_000_000]
    report(f"static_leg_forces with legs, {valid.shape[0]} poses (warm)",
           median_seconds(lambda: static_leg_forces(d, valid), number=1, repeat=5))
    report("static_leg_forces, one pose (warm, median)",
           median_seconds(lambda: static_leg_forces(d, pose), number=3000, repeat=15))
    report("position_workspace, 5 mm grid (warm)",
           median_seconds(lambda: position_workspace(d, resolution=0.005), number=1, repeat=3))
    report("orientation_workspace, 0.5 deg (warm)",
           median_seconds(lambda: orientation_workspace(d), number=1, repeat=3))
    imp, first = cold_seconds("from stewart import paper_design\nfrom stewart.workspace import "
                              "check_pose\nd = paper_design()", "check_pose(d, d.home_pose)")
    report(f"check_pose, first call in a fresh process (cold; import {fmt(imp)})", first)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
