"""Benchmark the MuJoCo plant (public API, validation on).

Run: ``.venv/bin/python benchmarks/bench_mujoco.py``.  Prints medians of:

* one ``MujocoPlant.step(forces, 1e-3)`` (force validation and clipping, one
  MuJoCo step, warning/finiteness/clock checks, the measurement) against a
  bare ``mujoco.mj_step`` of the same model, both with ``Cs = 0`` — target
  ≤ 1.5× — and the wrapper with the default ``Cs = 0.05 N m s/rad`` (the
  platform-joint friction splits the step into ``mj_step1``/``mj_step2``
  with the torques in between), at rest and along the paper trajectory;
* ``rigid_inverse_dynamics`` per sample (10 000 paper-trajectory samples);
* model generation and compilation, and ``reset``.

"warm" = median over repeats after a first call; "cold" = first call in a
fresh process (numba kernels loaded from the on-disk cache).
"""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np

import stewart
from _bench import cold_seconds, fmt, machine_info, median_seconds, report
from stewart import dynamics as dy
from stewart.plants import mujoco as smj
from stewart.trajectory import paper_reference

STEPS = 500
REPEAT = 31


def _paired(blocks: dict[str, object], repeat: int = REPEAT
            ) -> tuple[dict[str, float], dict[str, float], dict[str, list[float]]]:
    """Run the blocks (each STEPS steps) interleaved, ``repeat`` rounds.

    Returns the median time per step of each block [s] and the median over
    rounds of each block's time relative to the first block: pairing the
    blocks round by round keeps the ratio honest on a shared, loaded machine.
    """
    fns = list(blocks.items())
    for _, fn in fns:
        assert callable(fn)
        fn()  # warm
    times: dict[str, list[float]] = {k: [] for k in blocks}
    for _ in range(repeat):
        for name, fn in fns:
            assert callable(fn)
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) / STEPS)
    first = fns[0][0]
    medians = {k: statistics.median(v) for k, v in times.items()}
    ratios = {k: statistics.median(x / y for x, y in zip(v, times[first], strict=True))
              for k, v in times.items()}
    return medians, ratios, times


def main() -> None:
    print(f"machine: {machine_info()}; MuJoCo {mujoco.__version__}")
    paper = stewart.paper_design()
    no_cs = paper.replace(friction=stewart.Friction(platform_joint=0.0))
    z = np.zeros(6)
    hold = smj.rigid_inverse_dynamics(paper, paper.home_pose, z, z)
    ref = paper_reference(paper.home_pose)
    s = ref.sample(np.arange(STEPS) * 1e-3 + 0.6)
    traj_forces = np.ascontiguousarray(dy.inverse_dynamics(paper, s.pose, s.twist, s.twist_dot))

    print("\nMuJoCo plant step, dt = 1 ms (one MuJoCo step), warm medians; bare and "
          "wrapper blocks interleaved")
    plants = {"Cs = 0": smj.MujocoPlant(no_cs), "Cs = 0.05": smj.MujocoPlant(paper)}

    def wrapper_rest(plant: smj.MujocoPlant) -> object:
        def run() -> None:
            plant.reset()
            for _ in range(STEPS):
                plant.step(hold, 1e-3)
        return run

    def bare_rest(plant: smj.MujocoPlant) -> object:
        m, d = plant.model, plant.data

        def run() -> None:
            plant.reset()
            d.ctrl[:] = hold
            for _ in range(STEPS):
                mujoco.mj_step(m, d)
        return run

    def wrapper_traj(plant: smj.MujocoPlant) -> object:
        def run() -> None:
            plant.reset(s.pose[0], s.twist[0])
            for k in range(STEPS):
                plant.step(traj_forces[k], 1e-3)
        return run

    def bare_traj(plant: smj.MujocoPlant) -> object:
        m, d = plant.model, plant.data

        def run() -> None:
            plant.reset(s.pose[0], s.twist[0])
            ctrl = d.ctrl
            for k in range(STEPS):
                ctrl[:] = traj_forces[k]  # the bare loop must set its forces too
                mujoco.mj_step(m, d)
        return run

    ok = True
    for bare_fn, wrap_fn, what in (
            (bare_rest, wrapper_rest, "holding at home (static forces)"),
            (bare_traj, wrapper_traj, "along the paper trajectory (feed-forward)")):
        med, ratio, raw = _paired({"bare": bare_fn(plants["Cs = 0"]),
                              "Cs = 0": wrap_fn(plants["Cs = 0"]),
                              "Cs = 0.05": wrap_fn(plants["Cs = 0.05"])})
        print(f" {what}:")
        report("bare mj_step (Cs = 0)", med["bare"])
        print(f"  {'MujocoPlant.step (Cs = 0)':<52s} {fmt(med['Cs = 0']):>10s}   "
              f"{ratio['Cs = 0']:.2f}x bare (target <= 1.50x)  "
              f"{'ok' if ratio['Cs = 0'] <= 1.5 else 'MISSED'}")
        ok &= ratio["Cs = 0"] <= 1.5
        print(f"  {'MujocoPlant.step (Cs = 0.05, the default)':<52s} "
              f"{fmt(med['Cs = 0.05']):>10s}   {ratio['Cs = 0.05']:.2f}x bare")
        # paired within each round, so load changes between rounds cancel
        added = statistics.median(a - b for a, b in zip(raw["Cs = 0.05"], raw["Cs = 0"],
                                                        strict=True))
        print(f"  {'what Cs adds (step1/step2 split + torque kernel)':<52s} "
              f"{fmt(added):>10s}   {added / med['bare']:+.2f}x bare")

    print("\nrigid inverse dynamics (the oracle), warm")
    big = ref.sample(np.linspace(0.0, 10.0, 10_000))
    t0 = time.perf_counter()
    smj.rigid_inverse_dynamics(paper, big.pose, big.twist, big.twist_dot)
    per = (time.perf_counter() - t0) / 10_000
    report("rigid_inverse_dynamics, per sample (10 000 samples)", per)
    report("rigid_inverse_dynamics, 1 state",
           median_seconds(lambda: smj.rigid_inverse_dynamics(paper, big.pose[5], big.twist[5],
                                                             big.twist_dot[5]),
                          number=200, repeat=7))

    print("\nmodel set-up, warm")
    report("build_mjcf (XML text)", median_seconds(lambda: smj.build_mjcf(paper), number=20,
                                                    repeat=5))
    report("MujocoPlant(design) (build + compile + reset)",
           median_seconds(lambda: smj.MujocoPlant(paper), number=5, repeat=5))
    plant = smj.MujocoPlant(paper)
    report("MujocoPlant.reset(pose, twist)",
           median_seconds(lambda: plant.reset(s.pose[10], s.twist[10]), number=200, repeat=7))

    imp, first = cold_seconds(
        "import numpy as np\nimport stewart\nfrom stewart.plants import mujoco as smj\n"
        "p = smj.MujocoPlant(stewart.paper_design())",
        "p.step(np.full(6, 12.7), 1e-3)")
    print("\ncold (fresh process)")
    report("import + MujocoPlant(paper_design())", imp)
    report("first MujocoPlant.step", first)
    print("\nall targets met" if ok else "\nTARGET MISSED")


if __name__ == "__main__":
    main()
