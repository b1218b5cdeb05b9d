"""One module per CLI command; each defines ``register(subparsers, formatter_class)``.

The argument types shared by several commands live here.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

__all__ = ["positive_float", "sensor_rate_hz", "non_negative_int", "positive_int",
           "control_rate_hz", "MAX_CONTROL_RATE_HZ", "add_run_folder_arguments"]

#: Highest control rate the CLI accepts [Hz]: the MuJoCo plant steps at most
#: every 0.1 ms (its timestep is 1 ms by default, and a tick must hold a whole
#: number of plant steps), so faster loops would only repeat plant states.
MAX_CONTROL_RATE_HZ = 10_000.0


def positive_float(value: str) -> float:
    """argparse type: a finite number > 0 (seconds, degrees, g ...)."""
    try:
        v = float(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{value!r} is not a number") from exc
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{value} must be a finite number > 0")
    return v


def sensor_rate_hz(value: str) -> int:
    """argparse type: a sensor frame rate the firmware accepts, 1–500 Hz."""
    v = int(value)
    if not 1 <= v <= 500:
        raise argparse.ArgumentTypeError(f"rate {v} Hz must be within 1-500 Hz")
    return v


def _integer_at_least(value: str, minimum: int) -> int:
    try:
        v = int(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{value!r} is not an integer") from exc
    if v < minimum:
        raise argparse.ArgumentTypeError(f"{v} must be an integer >= {minimum}")
    return v


def positive_int(value: str) -> int:
    """argparse type: an integer ≥ 1 (jobs, counts)."""
    return _integer_at_least(value, 1)


def non_negative_int(value: str) -> int:
    """argparse type: an integer ≥ 0 (seeds)."""
    return _integer_at_least(value, 0)


def control_rate_hz(value: str) -> float:
    """argparse type: a control rate in (0, MAX_CONTROL_RATE_HZ] [Hz]."""
    v = positive_float(value)
    if v > MAX_CONTROL_RATE_HZ:
        raise argparse.ArgumentTypeError(
            f"rate {v:g} Hz is above the {MAX_CONTROL_RATE_HZ:g} Hz maximum (the plant "
            "steps at most every 0.1 ms); choose a lower --rate")
    return v


def add_run_folder_arguments(p: argparse.ArgumentParser, default: str) -> None:
    """``--out`` (a run folder written through stewart.runs.RunFolder) and ``--force``."""
    p.add_argument("--out", type=Path, default=Path(default),
                   help="the run folder (written aside and moved into place whole, with a "
                        "manifest.json; an earlier run folder there is replaced)")
    p.add_argument("--force", action="store_true",
                   help="replace --out even if it is a non-empty folder that is not a run "
                        "folder")
