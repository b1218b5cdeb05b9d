#!/usr/bin/env python3
"""Compare two run folders: time series and summary, wall-clock keys excluded.

Usage: ``python scripts/compare_runs.py RUN_A RUN_B [--rtol 1e-12]``.  Prints
the largest relative difference of ``timeseries.csv`` (column by column, the
same header required) and of every numeric ``summary.json`` figure except the
wall-clock ones (``wall_time_s``, ``realtime_factor``) and the metadata
entries that name the run rather than its physics (``supervised``,
``events``, ``supervisor``); exits 1 if any exceeds ``--rtol``.  Used to check
that a refactor leaves the paper's run unchanged (docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

SKIP = {"wall_time_s", "realtime_factor", "metadata", "events", "supervisor"}


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.maximum(np.abs(a), np.abs(b))
    diff = np.abs(a - b)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(scale > 0, diff / scale, 0.0)
    return float(np.max(rel)) if rel.size else 0.0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    p.add_argument("--rtol", type=float, default=1e-12)
    args = p.parse_args()
    ha = (args.a / "timeseries.csv").read_text().splitlines()[0]
    hb = (args.b / "timeseries.csv").read_text().splitlines()[0]
    if ha != hb:
        print("timeseries.csv headers differ")
        return 1
    ta = np.loadtxt(args.a / "timeseries.csv", delimiter=",", skiprows=1)
    tb = np.loadtxt(args.b / "timeseries.csv", delimiter=",", skiprows=1)
    if ta.shape != tb.shape:
        print(f"timeseries.csv shapes differ: {ta.shape} vs {tb.shape}")
        return 1
    worst_ts = _relative(ta, tb)
    sa = json.loads((args.a / "summary.json").read_text())
    sb = json.loads((args.b / "summary.json").read_text())
    worst_sum, worst_key = 0.0, ""
    for key in sorted(set(sa) | set(sb)):
        if key in SKIP:
            continue
        va, vb = sa.get(key), sb.get(key)
        if isinstance(va, int | float) and isinstance(vb, int | float) \
                and not isinstance(va, bool):
            r = _relative(np.array([va], float), np.array([vb], float))
            if r > worst_sum:
                worst_sum, worst_key = r, key
        elif va != vb:
            print(f"summary key {key!r} differs: {va!r} vs {vb!r}")
            return 1
    print(f"timeseries.csv: {ta.shape[0]} rows x {ta.shape[1]} columns, largest relative "
          f"difference {worst_ts:.3g}")
    print(f"summary.json: largest relative difference {worst_sum:.3g}"
          + (f" ({worst_key})" if worst_key else ""))
    ok = worst_ts <= args.rtol and worst_sum <= args.rtol
    print("equal within" if ok else "DIFFERENT beyond", f"rtol {args.rtol:g}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
