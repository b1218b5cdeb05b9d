"""The paper's experiment in a few lines: the paper-faithful adaptive PID tracks
eqs. (33)-(34) on the independent MuJoCo plant; prints the summary metrics.

Run: ``python examples/paper_experiment.py [duration_s]`` (default 10 s).
"""

from __future__ import annotations

import sys

from stewart.experiments import paper_config, paper_experiment


def main(duration: float = 10.0) -> None:
    result = paper_experiment(paper_config(duration=duration, plant="mujoco"))
    summary = result.summary()
    for key in ("plant", "controller", "leg_rms_error_first_2s_m", "leg_rms_error_last_5s_m",
                "tracking_settling_time_s", "peak_leg_force_n", "diverged"):
        print(f"{key:28s} {summary[key]}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0)
