"""Shared helpers for the benchmark scripts (timing, cold starts, machine info).

Not a benchmark itself (``run_all.py`` runs only ``bench_*.py``).  Timings are
medians over repeats of the public functions as users call them (validation
on); "warm" means after the first call (numba kernels compiled or loaded),
"cold" means the first call in a fresh Python process, numba cache load included.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any


def machine_info() -> str:
    """One line: CPU model, cores, load average, Python, numpy and numba versions."""
    model = platform.processor() or "unknown CPU"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    import numba
    import numpy

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    # the machines are shared: the 1-minute load average says how busy it was
    return (f"{model}, {os.cpu_count()} cores, load {load:.1f}; Python "
            f"{platform.python_version()}, numpy {numpy.__version__}, numba {numba.__version__}")


def median_seconds(fn: Callable[[], Any], *, number: int, repeat: int) -> float:
    """Median over ``repeat`` runs of the mean time of ``number`` calls [s]."""
    fn()  # warm: compile / load kernels, fill caches
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number)
    return statistics.median(samples)


def cold_seconds(setup: str, call: str, runs: int = 3) -> tuple[float, float]:
    """Median (import time, first-call time) [s] of ``call`` in fresh processes.

    ``setup`` runs first (imports, data); the first call includes loading the
    numba kernels from the on-disk cache (or compiling them if it is stale).
    """
    code = (
        "import time\n"
        "t0 = time.perf_counter()\n"
        f"{setup}\n"
        "t1 = time.perf_counter()\n"
        f"{call}\n"
        "t2 = time.perf_counter()\n"
        "print(t1 - t0, t2 - t1)\n"
    )
    imports, firsts = [], []
    for _ in range(runs):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True).stdout.split()
        imports.append(float(out[-2]))
        firsts.append(float(out[-1]))
    return statistics.median(imports), statistics.median(firsts)


def fmt(seconds: float) -> str:
    """Seconds in a readable unit."""
    if seconds < 1e-3:
        return f"{seconds * 1e6:.2f} µs"
    if seconds < 1.0:
        return f"{seconds * 1e3:.1f} ms"
    return f"{seconds:.2f} s"


def report(name: str, seconds: float, target: float | None = None) -> bool:
    """Print one result line (with the target, if any); True if it meets it."""
    if target is None:
        print(f"  {name:<52s} {fmt(seconds):>10s}")
        return True
    ok = seconds <= target
    print(f"  {name:<52s} {fmt(seconds):>10s}   target ≤ {fmt(target):>8s}  "
          f"{'ok' if ok else 'MISSED'}")
    return ok
