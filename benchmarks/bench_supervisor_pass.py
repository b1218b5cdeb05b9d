"""Benchmark the supervisor's fused per-tick passes alone, hot and with the
caches disturbed as a plant step disturbs them (issue 9; docs/performance.md,
"Round 6: the Euler terms in the body frame").

Run: ``.venv/bin/python benchmarks/bench_supervisor_pass.py``.

The arguments of ``running_batch_reference`` and ``running_forces`` are
captured at tick 20 of a real supervised run of the default experiment (with
one tick of latency, so that every tick goes through the Python hooks and
the hooks' compiled calls can be recorded), then each pass is called 100 000
times from a compiled loop on copies of that tick's state: the same inputs,
the same branch (the validated row after the validated row: the proven
screen).  Then again with a buffer of 64 KB or 256 KB written between calls
(one store per 64-byte line; the buffer's own time is measured alone and
subtracted), which evicts the supervisor's data and code from the caches
as the MuJoCo step between two ticks of the loop does.  Thread CPU time;
ratios to a bare ``mj_step`` of the default model measured in the same run.
"""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numba
import numpy as np

from _bench import machine_info
from stewart import loop, paper_design
from stewart.experiments import supervised_run
from stewart.plants.mujoco import MujocoPlant
from stewart.safety import fused
from stewart.safety import ticks as safety_ticks

N_HOT = 100_000
N_EVICT = 20_000


def _capture(tick: int) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """(state, args) of both passes as the hooks called them at ``tick``."""
    calls: dict[str, list[tuple[Any, ...]]] = {"ref": [], "forces": []}
    inner_ref, inner_forces = safety_ticks.running_batch_reference, safety_ticks.running_forces

    def copy(x: Any) -> Any:
        return np.array(x, copy=True) if isinstance(x, np.ndarray) else x

    def ref(st: np.ndarray, *args: Any) -> int:
        calls["ref"].append((st.copy(), *map(copy, args)))
        return int(inner_ref(st, *args))

    def forces(st: np.ndarray, *args: Any) -> int:
        calls["forces"].append((st.copy(), *map(copy, args)))
        return int(inner_forces(st, *args))

    safety_ticks.running_batch_reference = ref  # type: ignore[assignment]
    safety_ticks.running_forces = forces  # type: ignore[assignment]
    try:
        supervised_run(loop.LoopConfig(duration=0.05, latency_ticks=1))
    finally:
        safety_ticks.running_batch_reference = inner_ref
        safety_ticks.running_forces = inner_forces
    return calls["ref"][tick], calls["forces"][tick]


@numba.njit
def _ref_calls(n: int, buf: np.ndarray, evict: bool, call: bool, args: Any) -> int:
    codes = 0
    for _ in range(n):
        if evict:
            for j in range(0, buf.shape[0], 8):
                buf[j] += 1.0
        if call:
            codes += fused.running_batch_reference(*args)
    return codes


@numba.njit
def _force_calls(n: int, args: Any) -> int:
    codes = 0
    for _ in range(n):
        codes += fused.running_forces(*args)
    return codes


def _cpu(fn: Any) -> float:
    t0 = time.thread_time()
    fn()
    return time.thread_time() - t0


def _bare_step() -> tuple[float, str]:
    """A bare ``mj_step`` [s] of the default model, and what memory it works on."""
    plant = MujocoPlant(paper_design())
    m, d = plant.model, plant.data
    d.ctrl[:] = 12.7
    for _ in range(200):
        mujoco.mj_step(m, d)
    sizes = f"mjModel {m.nbuffer / 1024:.0f} KB, mjData arena reserved {m.narena / 1024:.0f} KB"
    return _cpu(lambda: [mujoco.mj_step(m, d) for _ in range(5000)]) / 5000, sizes


def main() -> int:
    print(f"machine: {machine_info()}; clock thread_time")
    (ref_state, *ref_args), (f_state, *f_args) = _capture(20)
    empty = np.zeros(8)
    ref_tuple = (ref_state.copy(), *ref_args)
    f_tuple = (f_state.copy(), *f_args)
    codes = _ref_calls(10, empty, False, True, ref_tuple)
    fcodes = _force_calls(10, f_tuple)
    print(f"captured tick 20: reference pass code {codes}, force pass code {fcodes} (0 = passed)")
    step, sizes = _bare_step()
    print(f"bare mj_step {step * 1e6:.2f} µs; the model's memory {sizes}")
    hot = np.median([_cpu(lambda: _ref_calls(N_HOT, empty, False, True, ref_tuple))
                     for _ in range(3)]) / N_HOT
    fhot = np.median([_cpu(lambda: _force_calls(N_HOT, f_tuple)) for _ in range(3)]) / N_HOT
    print(f"running_batch_reference, hot               {hot * 1e9:5.0f} ns  "
          f"({hot / step:.1%} of mj_step)")
    print(f"running_forces, hot                        {fhot * 1e9:5.0f} ns  ({fhot / step:.1%})")
    for kb in (64, 256):
        buf = np.zeros(kb * 128)
        _ref_calls(10, buf, True, True, ref_tuple)

        def timed(call: bool, buf: np.ndarray = buf) -> float:
            return float(np.median([_cpu(lambda: _ref_calls(N_EVICT, buf, True, call, ref_tuple))
                                    for _ in range(3)]))

        per = (timed(True) - timed(False)) / N_EVICT
        print(f"running_batch_reference, {kb:4d} KB between calls {per * 1e9:5.0f} ns  "
              f"({per / step:.1%})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
