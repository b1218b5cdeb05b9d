"""Benchmark: tick lateness of live teleoperation with the live web view closed
and open (docs/performance.md, "the operator's view").

Run: ``.venv/bin/python benchmarks/bench_view.py [SECONDS] [RUNS] [RT_PRIORITY]``
(default 10 s per session, 3 runs, the loop at the library's default
scheduling — SCHED_FIFO 10 where the system grants it; ``RT_PRIORITY``: the
loop at that SCHED_FIFO priority, 0 the normal scheduler, as ``stewart teleop
--rt-priority``).
Per run two wall-clock sessions of
``stewart.teleop.run_teleop`` on the emulated sensor (the paper's motion, the
default limits, 1 kHz) — what ``stewart teleop --port emulated [--web]`` runs
— after one unmeasured 1 s session that warms the caches:

* view closed: the console's hooks only;
* view open: :class:`stewart.view.live.LiveView` (its server and publisher
  in their own process, niced, ``SCHED_BATCH``, a longer slice:
  docs/operator-view.md "Two processes", "Scheduling") publishing at 30 Hz
  with a page open in Debian's headless Chromium (software WebGL, 880×520,
  frame rate capped at 30 fps, nice +10, ``SCHED_BATCH``, the default slice)
  — the tests' browser.

Per session: tick lateness after the first 100 ticks (median / p99 / max),
deadline faults, the supervisor's final state; with the view the frames it
published per second and the frames the page drew per second, and the ratio
of the lateness p99 to the closed view's.  A bare ``mj_step`` of the default
model is timed in the same run.  Target (issue 13): with the view open no
deadline fault and lateness p99 ≤ 2 ms.  Wall-clock figures on a shared
machine: they vary with its load (printed).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _bench import machine_info
from bench_teleop import _bare_mj_step_us
from stewart import paper_design
from stewart.rt_priority import DEFAULT_RT_PRIORITY
from stewart.teleop import TeleopConfig, TeleopHooks, run_teleop

P99_TARGET_MS = 2.0
#: SCHED_FIFO priority of the sessions' loop (argument 3; 0 → None: the normal
#: scheduler; default the library's)
RT_PRIORITY: int | None = (int(sys.argv[3]) or None) if len(sys.argv) > 3 \
    else DEFAULT_RT_PRIORITY
# the tests' browser (Debian Chromium, niced, software WebGL, 880×520, frames
# capped at 30/s by one fair pump for every requestAnimationFrame caller):
# tests/browser_support.py, one definition for both
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _figures(res: Any) -> dict[str, Any]:
    rt = res.report["realtime"]
    late = rt["tick_lateness_after_100_ticks_ms"]
    faults = [e for e in res.events if e.is_fault]
    return {"p99": late["p99"], "median": late["median"], "max": late["max"],
            "deadline": sum(e.reason.value == "deadline-overrun" for e in faults),
            "faults": [str(e) for e in faults[:3]], "state": res.final_state.value,
            "observers": res.result.metadata.get("observers") if res.result else None,
            "scheduling": res.result.metadata.get("scheduling") if res.result else None}


def _cpu_s(pid: int) -> float:
    """CPU time process ``pid`` has used [s] (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _closed(seconds: float) -> dict[str, Any]:
    config = TeleopConfig(seconds=seconds, rt_priority=RT_PRIORITY)
    return _figures(run_teleop(config, hooks=TeleopHooks()))


def _open(seconds: float) -> dict[str, Any]:
    from browser_support import browser, open_page
    from stewart.view.live import LiveView, teleop_hooks

    view = LiveView(paper_design(), port=0)
    with tempfile.TemporaryDirectory() as tmp, browser(Path(tmp)) as b:
        page = open_page(b, view.url)
        time.sleep(3.0)
        f0, p0, t0 = page.evaluate("window.__stewartFrames"), view.published, \
            time.perf_counter()
        c0 = _cpu_s(view.pid)
        config = TeleopConfig(seconds=seconds, rt_priority=RT_PRIORITY)
        res = run_teleop(config, hooks=teleop_hooks(view, TeleopHooks()))
        dt = time.perf_counter() - t0
        out = _figures(res)
        out["view_cpu"] = (_cpu_s(view.pid) - c0) / dt
        out["page_fps"] = (page.evaluate("window.__stewartFrames") - f0) / dt
        out["published_fps"] = (view.published - p0) / dt
        out["view_sched"] = view.scheduling
    view.close()
    return out


def _print(label: str, f: dict[str, Any]) -> None:
    extra = ""
    if "page_fps" in f:
        extra = (f"; view published {f['published_fps']:.1f} frames/s, the page drew "
                 f"{f['page_fps']:.1f} frames/s; the view's process used "
                 f"{f['view_cpu'] * 100:.0f} % of a core ({f['view_sched']})")
    print(f"  {label}: tick lateness median {f['median']:.3f} ms, p99 {f['p99']:.3f} ms, "
          f"max {f['max']:.2f} ms; deadline faults {f['deadline']}; final "
          f"{f['state']}; the loop's scheduling {f['scheduling']}{extra}")
    for line in f["faults"]:
        print(f"      {line}")
    if f.get("observers"):
        print(f"      observers: {f['observers']}")


def main() -> int:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    from browser_support import CHROMIUM

    if not os.access(CHROMIUM, os.X_OK):
        print(f"bench_view: {CHROMIUM} is missing (scripts/install-system-deps.sh)")
        return 1
    from browser_support import NICE, group_nice

    print(f"bench_view: {seconds:g} s sessions, {runs} runs, emulated sensor, 1 kHz; "
          f"{machine_info()}; the browser at nice +{NICE}, its autogroup at "
          f"{group_nice():+d}")
    _closed(1.0)  # warm-up, not measured
    ok = True
    for k in range(runs):
        print(f"run {k + 1} (load {os.getloadavg()[0]:.1f}): bare mj_step of the default "
              f"model {_bare_mj_step_us():.1f} µs")
        closed = _closed(seconds)
        _print("view closed", closed)
        opened = _open(seconds)
        _print("view open (headless Chromium page)", opened)
        ratio = opened["p99"] / closed["p99"] if closed["p99"] else float("nan")
        met = opened["deadline"] == 0 and opened["p99"] <= P99_TARGET_MS
        ok = ok and met
        print(f"  lateness p99 open / closed: {ratio:.2f}; target (no deadline fault, p99 ≤ "
              f"{P99_TARGET_MS} ms with the view open): {'met' if met else 'MISSED'}; "
              f"load {os.getloadavg()[0]:.1f}, bare mj_step again {_bare_mj_step_us():.1f} µs")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
