"""Count the supervisor's instructions and cache misses per tick under
valgrind's cachegrind: figures that do not move with the machine's load
(docs/performance.md, "Round 7: counting instructions").

Run: ``.venv/bin/python benchmarks/bench_instructions.py`` (about 10 minutes:
four ``stewart run`` under cachegrind, two at a time; needs ``valgrind``,
Debian package ``valgrind``).

On a shared VM whose speed swings by tens of percent from minute to minute,
a 10 % change in a 3 µs share of a 20 µs tick is below what timing can
resolve.  Counting can: cachegrind executes the program on a simulated CPU and
counts every instruction and every first-level cache miss.  This script runs
``stewart run`` supervised and ``--no-supervise`` for 2 s and 10 s of
simulated time and prints, per tick (the 10 s run minus the 2 s run, over
8 000 ticks, so that start-up cancels): instructions, first-level instruction
and data cache misses, in all and in the numba-compiled code alone (which
cachegrind sees without symbols, as ``???``).  The supervisor's share is the
supervised figure minus the unsupervised one; it includes ``start()``'s
batch validation amortised (the inverse dynamics of every row: ≈ 2 200
instructions per row since round 8, ≈ 7 400 before), as the timed
``bench_loop.py --supervisor`` does.

numba compiles for the CPU it detects, and valgrind's simulated CPU is a
different one (Haswell-like, fewer features): the kernels are compiled once
outside valgrind for that CPU (``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES``) into
a cache folder of their own, so the runs under valgrind load them instead
of compiling.  ``PYTHONHASHSEED`` is fixed so that two runs of one tree
differ by little (≈ 0.1 % of the total).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

SHORT, LONG = 2, 10  # simulated seconds
TICKS = (LONG - SHORT) * 1000


def _valgrind_cpu() -> tuple[str, str]:
    """The CPU name and features LLVM detects under valgrind."""
    code = ("import llvmlite.binding as b; print(b.get_host_cpu_name()); "
            "print(b.get_host_cpu_features().flatten())")
    out = subprocess.run(["valgrind", "--tool=none", "-q", sys.executable, "-c", code],
                         capture_output=True, text=True, check=True).stdout.split()
    return out[-2], out[-1]


def _counts(path: Path) -> tuple[list[int], list[int]]:
    """(all, compiled code) × (instructions, I1 misses, D1 read misses, D1 write
    misses) of one cachegrind output file."""
    out = subprocess.run(["cg_annotate", "--show=Ir,I1mr,D1mr,D1mw", "--threshold=0.001",
                          str(path)], capture_output=True, text=True, check=True).stdout
    total = jit = [0, 0, 0, 0]
    for line in out.splitlines():
        nums = [int(x.replace(",", "")) for x in re.findall(r"(-?\d[\d,]*) \(", line)][:4]
        if line.rstrip().endswith("PROGRAM TOTALS"):
            total = nums
        elif line.rstrip().endswith("???:???"):
            jit = nums
    return total, jit


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--keep", type=Path, default=None,
                   help="folder to keep the cachegrind files in (default: a temporary "
                        "folder, removed at the end)")
    args = p.parse_args()
    if shutil.which("valgrind") is None or shutil.which("cg_annotate") is None:
        print("needs valgrind and cg_annotate: sudo apt-get install valgrind", file=sys.stderr)
        return 2
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        return _measure(args.keep)
    with tempfile.TemporaryDirectory(prefix="stewart-cg-") as tmp:
        return _measure(Path(tmp))


def _measure(work: Path) -> int:
    """Compile for valgrind's CPU, run the four cases, print the table."""
    name, features = _valgrind_cpu()
    env = {**os.environ, "NUMBA_CPU_NAME": name, "NUMBA_CPU_FEATURES": features,
           "NUMBA_CACHE_DIR": str(work / "numba-cache"), "PYTHONHASHSEED": "0"}
    cmd = [sys.executable, "-m", "stewart", "run", "--no-progress"]
    print(f"valgrind's CPU for numba: {name}; files in {work}")
    for flag in ("", "--no-supervise"):  # compile outside valgrind, for its CPU
        subprocess.run(cmd + ["--duration", "0.2", "--out", str(work / "warm")]
                       + ([flag] if flag else []), env=env, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def run(mode: str, seconds: int) -> Path:
        out = work / f"cg.{mode}.{seconds}"
        subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=yes",
                        f"--cachegrind-out-file={out}"] + cmd
                       + ["--duration", str(seconds), "--out", str(work / f"run.{mode}.{seconds}")]
                       + (["--no-supervise"] if mode == "bare" else []),
                       env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return out

    jobs = [(m, s) for m in ("supervised", "bare") for s in (SHORT, LONG)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        files = dict(zip(jobs, pool.map(lambda j: run(*j), jobs), strict=True))
    per: dict[str, tuple[list[float], list[float]]] = {}
    for mode in ("supervised", "bare"):
        (t0, j0), (t1, j1) = _counts(files[mode, SHORT]), _counts(files[mode, LONG])
        per[mode] = ([(b - a) / TICKS for a, b in zip(t0, t1, strict=True)],
                     [(b - a) / TICKS for a, b in zip(j0, j1, strict=True)])
    print(f"\nper tick ({LONG} s run minus {SHORT} s run, {TICKS} ticks)")
    print(f"  {'':34s} {'instructions':>13s} {'I1 misses':>10s} {'D1 rd miss':>10s} "
          f"{'D1 wr miss':>10s}")
    for mode in ("supervised", "bare"):
        for what, row in zip(("all", "compiled code"), per[mode], strict=True):
            print(f"  {mode + ', ' + what:34s} {row[0]:13.0f} {row[1]:10.0f} {row[2]:10.0f} "
                  f"{row[3]:10.0f}")
    for i, what in enumerate(("all", "compiled code")):
        d = [s - b for s, b in zip(per["supervised"][i], per["bare"][i], strict=True)]
        print(f"  {'supervisor, ' + what:34s} {d[0]:13.0f} {d[1]:10.0f} {d[2]:10.0f} "
              f"{d[3]:10.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
