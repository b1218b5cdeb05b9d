"""The controller comparison figure (``stewart compare``).

Grouped bars, one group per controller, one bar per plant: leg RMS error over
the whole run and over its last 5 s [mm, log scale], peak applied force [N]
and the tracking settling time [s] (hatched "never" bars where it does not
settle).  Diverged runs are marked "div.".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import new_figure, save_figure

__all__ = ["plot_comparison"]

_PLANT_COLOURS = {"mujoco": "#1f77b4", "model": "#ff7f0e"}


def plot_comparison(rows: Sequence[Mapping[str, Any]], path: str | Path | None = None,
                    *, duration_s: float | None = None) -> Any:
    """Draw the comparison of ``rows`` (from :func:`stewart.experiments.compare_controllers`).

    Returns the matplotlib ``Figure``; saves it to ``path`` if given.
    """
    labels: list[str] = []
    plants: list[str] = []
    for r in rows:
        if r["label"] not in labels:
            labels.append(str(r["label"]))
        if r["plant_kind"] not in plants:
            plants.append(str(r["plant_kind"]))
    table = {(r["label"], r["plant_kind"]): r for r in rows}
    fig = new_figure(13.0, 8.0)
    axes = fig.subplots(2, 2)
    panels = (
        (axes[0, 0], "leg_rms_error_m", 1e3, "leg RMS error, whole run [mm]", True),
        (axes[0, 1], "leg_rms_error_last_5s_m", 1e3, "leg RMS error, last 5 s [mm]", True),
        (axes[1, 0], "peak_leg_force_n", 1.0, "peak applied leg force [N]", False),
        (axes[1, 1], "tracking_settling_time_s", 1.0,
         "tracking settles (|e| ≤ 2 mm for good) [s]", False),
    )
    x = np.arange(len(labels))
    width = 0.8 / max(1, len(plants))
    horizon = duration_s if duration_s is not None else max(
        (float(r.get("duration_s") or 0.0) for r in rows), default=10.0)
    for ax, key, scale, ylabel, log in panels:
        for j, plant in enumerate(plants):
            vals, never = [], []
            for label in labels:
                v = table.get((label, plant), {}).get(key)
                if v is None or not math.isfinite(float(v)):
                    vals.append(horizon if key == "tracking_settling_time_s" else np.nan)
                    never.append(True)
                else:
                    vals.append(float(v) * scale)
                    never.append(False)
            bars = ax.bar(x + (j - (len(plants) - 1) / 2) * width, vals, width,
                          label=plant, color=_PLANT_COLOURS.get(plant, f"C{j}"))
            for bar, nv, label in zip(bars, never, labels, strict=True):
                row = table.get((label, plant), {})
                if nv:
                    bar.set_hatch("//")
                    bar.set_alpha(0.4)
                if row.get("diverged"):
                    ax.annotate("div.", (bar.get_x() + bar.get_width() / 2, bar.get_height()),
                                ha="center", va="bottom", color="red", fontsize=7)
        ax.set_xticks(x)
        ax.set_xticklabels(labels, rotation=20, ha="right", fontsize=8)
        ax.set_ylabel(ylabel)
        if log:
            ax.set_yscale("log")
        ax.grid(True, axis="y", lw=0.3, alpha=0.6)
    axes[0, 0].legend(title="plant", fontsize=8)
    fig.suptitle("controllers on the paper's experiment (div. = diverged; hatched = never settles)")
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
