"""The paper's Fig. 7 from a :class:`~stewart.loop.SimulationResult`.

Four panels, as in the paper: (a) leg lengths (desired dashed, actual solid),
(b) tracking error, (c) controller parameters (the adaptive gains; the
integrator states for a fixed-gain controller), (d) the leg forces the
actuators applied (after saturation).  Lengths and errors in mm, time in s,
forces in N, gains in the controller's units (labelled).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import new_figure, save_figure

if TYPE_CHECKING:
    from ..loop import SimulationResult

__all__ = ["plot_figure7"]

_LEG_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
_GAIN_STYLES = ("-", "--", ":")
#: Samples per line kept for drawing: about two per pixel column of a panel
#: (the figure is 12 in × 120 dpi wide, two panels across).
_DRAW_POINTS = 1600


def _envelope(t: Any, y: Any, points: int = _DRAW_POINTS) -> tuple[Any, Any]:
    """``(t, y)`` decimated for drawing without losing what a reader looks for:
    each of ``points // 2`` buckets keeps its minimum and its maximum (in time
    order), so spikes, chatter bands and the envelope survive while a 10 s run
    at 1 kHz draws 10× fewer vertices (docs/performance.md, start-up)."""
    n = t.shape[0]
    if n <= points:
        return t, y
    size = -(-n // (points // 2))  # samples per bucket (ceil)
    buckets = -(-n // size)
    padded = np.concatenate([y, np.full(buckets * size - n, y[-1])]).reshape(buckets, size)
    base = np.arange(buckets) * size
    i_lo = np.minimum(base + np.argmin(padded, axis=1), n - 1)
    i_hi = np.minimum(base + np.argmax(padded, axis=1), n - 1)
    order = np.column_stack([np.minimum(i_lo, i_hi), np.maximum(i_lo, i_hi)]).ravel()
    return t[order], y[order]


def _gain_axis_label(result: SimulationResult) -> str:
    params = result.metadata.get("controller_params", {})
    units = params.get("units", "si")
    if result.metadata.get("controller") in ("paper-adaptive", "robust-adaptive"):
        if units == "mm":
            return "gain  kP [N/mm] —, kD [N·s/mm] --, kI [N/(mm·s)] ··"
        return "gain  kP [N/m] —, kD [N·s/m] --, kI [N/(m·s)] ··"
    if units == "mm":
        return "P entries [N/mm, N·s/mm]"
    return "P entries [N/m, N·s/m]"


def plot_figure7(result: SimulationResult, path: str | Path | None = None, *,
                 title: str | None = None) -> Any:
    """Draw the four panels of the paper's Fig. 7; save to ``path`` if given.

    Returns the matplotlib ``Figure``.
    """
    t = result.time
    fig = new_figure(12.0, 8.5)
    axes = fig.subplots(2, 2, sharex=True)
    (ax_a, ax_b), (ax_c, ax_d) = axes

    for i in range(6):
        c = _LEG_COLOURS[i]
        ax_a.plot(*_envelope(t, result.leg_lengths_desired[:, i] * 1e3), "--", color=c, lw=1.0)
        ax_a.plot(*_envelope(t, result.leg_lengths[:, i] * 1e3), "-", color=c, lw=0.9,
                  label=f"leg {i}")
        ax_b.plot(*_envelope(t, result.leg_errors[:, i] * 1e3), color=c, lw=0.8,
                  label=f"leg {i}")
        ax_d.plot(*_envelope(t, result.forces_applied[:, i]), color=c, lw=0.8,
                  label=f"leg {i}")
    ax_a.set_ylabel("leg length [mm]")
    ax_a.set_title("(a) leg lengths (desired dashed, actual solid)")
    ax_a.legend(loc="upper right", fontsize=7, ncol=3)
    ax_b.set_ylabel("tracking error l − l_d [mm]")
    ax_b.set_title("(b) tracking error")
    ax_b.axhline(2.0, color="0.6", lw=0.6, ls=":")
    ax_b.axhline(-2.0, color="0.6", lw=0.6, ls=":")

    gains = result.gains
    if gains is not None and gains.size:
        n_legs = 6
        per_leg = gains.shape[1] // n_legs
        for i in range(n_legs):
            for j in range(per_leg):
                style = _GAIN_STYLES[j] if per_leg == 3 else "-"
                ax_c.plot(*_envelope(t, gains[:, i * per_leg + j]), style,
                          color=_LEG_COLOURS[i], lw=0.8 if per_leg == 3 else 0.4)
        ax_c.set_ylabel(_gain_axis_label(result))
        ax_c.set_title("(c) controller parameters")
    else:
        integ = result.controller_state.get("integrators")
        if integ is not None and integ.size:
            labels = result.controller_state_labels.get("integrators", [])
            unit = labels[0].rsplit("_", 2)[-2:] if labels else ["", ""]
            for j in range(integ.shape[1]):
                ax_c.plot(*_envelope(t, integ[:, j]), color=_LEG_COLOURS[j % 6], lw=0.8)
            ax_c.set_ylabel(f"integrator state [{' '.join(unit)}]")
        ax_c.set_title("(c) controller state (fixed gains: no adaptive parameters)")
    ax_c.set_xlabel("time [s]")

    limit = float(result.metadata.get("force_limit_n", np.inf))
    peak = float(np.max(np.abs(result.forces_applied))) if result.forces_applied.size else 0.0
    if np.isfinite(limit) and peak > 0.8 * limit:
        ax_d.axhline(limit, color="k", lw=0.6, ls="--")
        ax_d.axhline(-limit, color="k", lw=0.6, ls="--")
    ax_d.set_ylabel("applied leg force [N]")
    ax_d.set_xlabel("time [s]")
    ax_d.set_title("(d) leg forces applied by the actuators")
    for ax in axes.ravel():
        ax.grid(True, lw=0.3, alpha=0.6)
    md = result.metadata
    summary = result.summary()
    head = title or (f"{md.get('controller')} on {md.get('plant')} — leg RMS error "
                     f"{1e3 * (summary['leg_rms_error_m'] or 0):.2f} mm, last 5 s "
                     f"{1e3 * (summary['leg_rms_error_last_5s_m'] or 0):.2f} mm"
                     + ("  [DIVERGED]" if summary["diverged"] else ""))
    fig.suptitle(head)
    # fixed margins: tight_layout draws the whole figure once more to measure it
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.065, top=0.92, wspace=0.2,
                        hspace=0.16)
    if path is not None:
        save_figure(fig, path)
    return fig
