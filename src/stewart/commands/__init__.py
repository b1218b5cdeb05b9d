"""One module per CLI command; each defines ``register(subparsers, formatter_class)``.

The argument types shared by several commands live here.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["positive_float", "sensor_rate_hz"]


def positive_float(value: str) -> float:
    """argparse type: a finite number > 0 (seconds, degrees, g ...)."""
    v = float(value)
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{value} must be a finite number > 0")
    return v


def sensor_rate_hz(value: str) -> int:
    """argparse type: a sensor frame rate the firmware accepts, 1–500 Hz."""
    v = int(value)
    if not 1 <= v <= 500:
        raise argparse.ArgumentTypeError(f"rate {v} Hz must be within 1-500 Hz")
    return v
