"""Benchmark the external plant: a third-party MJCF run as it is (public API).

Run: ``.venv/bin/python benchmarks/bench_external.py``.  Prints medians of one
``ExternalPlant.step(forces, dt)`` (force validation and clipping, the
actuator map, the model's substeps, warning/finiteness/clock checks, the
measurement of {P} in {B}) against a bare loop of ``mujoco.mj_step`` on the
same compiled model at the same substeps, paired round by round on this
shared machine, on each test model of tests/models/ (1 ms models: one
substep; the 2 ms model at 500 Hz: one; with --plant-timestep 0.5 ms at
1 kHz: two).  Target: ≤ 1.5× the bare loop.  Also the import time (warm).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from _bench import fmt, machine_info
from stewart.plants.external import ExternalPlant
from stewart.plants.importer import ExternalModel, import_mjcf

MODELS = Path(__file__).resolve().parents[1] / "tests" / "models"
STEPS = 500
REPEAT = 21


def _pair(plant: ExternalPlant, dt: float) -> tuple[float, float, float]:
    """Median time per control step of the plant and of the bare loop [s], and
    the median of their ratio over paired rounds."""
    m = plant.model
    bare = mujoco.MjData(m)
    bare.qpos[:] = plant.kin.home_qpos
    mujoco.mj_forward(m, bare)
    n = round(dt / float(m.opt.timestep))
    forces = np.array(plant.imported.report.static_forces_model_n)
    for leg, f in zip(plant.kin.legs, forces, strict=True):
        bare.ctrl[leg.actuator] = f / leg.force_per_ctrl

    def wrapped() -> None:
        for _ in range(STEPS):
            plant.step(forces, dt)

    def raw() -> None:
        for _ in range(STEPS * n):
            mujoco.mj_step(m, bare)

    wrapped(), raw()
    tp, tb = [], []
    for _ in range(REPEAT):
        plant.reset()
        t0 = time.perf_counter()
        wrapped()
        tp.append((time.perf_counter() - t0) / STEPS)
        t0 = time.perf_counter()
        raw()
        tb.append((time.perf_counter() - t0) / STEPS)
    ratio = statistics.median(a / b for a, b in zip(tp, tb, strict=True))
    return statistics.median(tp), statistics.median(tb), ratio


def main() -> int:
    print(f"# external plant — {machine_info()}")
    ok = True
    cases = [(p.stem, ExternalModel(path=str(p)), None) for p in sorted(MODELS.glob("*.xml"))]
    cases.append(("e_springs_2ms, 0.5 ms step", ExternalModel(
        path=str(MODELS / "e_springs_2ms.xml"), timestep=5e-4), 1e-3))
    for name, src, dt in cases:
        t0 = time.perf_counter()
        imported = import_mjcf(src)
        t_import = time.perf_counter() - t0
        plant = ExternalPlant(imported)
        step = dt if dt is not None else max(1e-3, float(plant.model.opt.timestep))
        tp, tb, ratio = _pair(plant, step)
        # the same step through the Python bindings (docs/plants.md, "Compiled stepping")
        _, _, ratio_bindings = _pair(ExternalPlant(imported, compiled=False), step)
        subs = round(step / float(plant.model.opt.timestep))
        met = ratio <= 1.5
        ok &= met
        print(f"  {name:<28} step {fmt(tp):>10}  bare mj_step x{subs} {fmt(tb):>10}  ratio "
              f"{ratio:.3f} ({plant.stepping}; bindings {ratio_bindings:.3f})  target <= 1.5  "
              f"{'ok' if met else 'MISSED'}  (import {fmt(t_import)}, warm)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
