"""Run every ``benchmarks/bench_*.py`` in its own process (``make bench``).

Each script prints its medians and the machine; this runner prints them in
order and exits non-zero if any script failed or missed a target.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


def main() -> int:
    here = Path(__file__).resolve().parent
    scripts = sorted(here.glob("bench_*.py"))
    if len(sys.argv) > 1:  # optional filter: run_all.py kinematics workspace
        scripts = [s for s in scripts if any(k in s.stem for k in sys.argv[1:])]
    failed = []
    for script in scripts:
        print(f"=== {script.name}", flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(script)], cwd=here, check=False)
        print(f"=== {script.name}: exit {proc.returncode} after "
              f"{time.perf_counter() - t0:.1f} s\n", flush=True)
        if proc.returncode != 0:
            failed.append(script.name)
    if failed:
        print("failed or missed a target:", ", ".join(failed))
        return 1
    print(f"all {len(scripts)} benchmark script(s) passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
