"""The paper's Fig. 7 from a :class:`~stewart.loop.SimulationResult`.

Four panels, as in the paper: (a) leg lengths (desired dashed, actual solid),
(b) tracking error, (c) controller parameters (the adaptive gains; the
integrator states for a fixed-gain controller), (d) the leg forces the
actuators applied (after saturation).  Lengths and errors in mm, time in s,
forces in N, gains in the controller's units (labelled).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from . import SAVE_DPI, new_figure, save_figure

if TYPE_CHECKING:
    from ..loop import SimulationResult

__all__ = ["Figure7Data", "draw_figure7", "figure7_frame", "plot_figure7", "warm_frame"]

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


def _gain_axis_label(metadata: dict[str, Any]) -> str:
    params = metadata.get("controller_params", {})
    units = params.get("units", "si")
    if metadata.get("controller") in ("paper-adaptive", "robust-adaptive"):
        if units == "mm":
            return "gain  kP [N/mm] —, kD [N·s/mm] --, kI [N/(mm·s)] ··"
        return "gain  kP [N/m] —, kD [N·s/m] --, kI [N/(m·s)] ··"
    if units == "mm":
        return "P entries [N/mm, N·s/mm]"
    return "P entries [N/m, N·s/m]"


@dataclass(frozen=True)
class Figure7Data:
    """What Fig. 7 draws, and nothing else: plain arrays and strings, so it can
    be handed to another process (:meth:`save`, :meth:`load`;
    :mod:`stewart.plots.process`) without the loop's modules.

    Arrays are SI, one row per logged tick: ``time`` [s] (n,); leg lengths
    desired and actual, tracking errors [m] and applied forces [N] (n, 6);
    ``gains`` (n, 6·k) adaptive gains or ``integrators`` (n, m) of a
    fixed-gain controller (either may have no columns).  ``gain_label`` and
    ``integrator_label`` are panel (c)'s axis labels, ``force_limit`` [N] the
    actuator limit (inf: none), ``title`` the figure's title.
    """

    time: Any
    lengths_desired: Any
    lengths: Any
    errors: Any
    forces: Any
    gains: Any
    integrators: Any
    gain_label: str
    integrator_label: str
    force_limit: float
    title: str

    def __post_init__(self) -> None:
        n = np.shape(self.time)[0]
        for name in ("lengths_desired", "lengths", "errors", "forces", "gains",
                     "integrators"):
            shape = np.shape(getattr(self, name))
            if len(shape) != 2 or shape[0] != n:
                raise InputError(f"Figure7Data.{name} must have {n} rows (one per time "
                                 f"sample) and 2 dimensions, got shape {shape}")

    @classmethod
    def from_result(cls, result: SimulationResult, *, title: str | None = None,
                    summary: dict[str, Any] | None = None) -> Figure7Data:
        """The figure's data from a run (``summary``: ``result.summary()`` if
        already computed, for the default title)."""
        md = result.metadata
        if title is None:
            s = summary if summary is not None else result.summary()
            title = (f"{md.get('controller')} on {md.get('plant')} — leg RMS error "
                     f"{1e3 * (s['leg_rms_error_m'] or 0):.2f} mm, last 5 s "
                     f"{1e3 * (s['leg_rms_error_last_5s_m'] or 0):.2f} mm"
                     + ("  [DIVERGED]" if s["diverged"] else ""))
        n = result.time.shape[0]
        gains = result.gains
        integ = result.controller_state.get("integrators")
        labels = result.controller_state_labels.get("integrators", [])
        unit = labels[0].rsplit("_", 2)[-2:] if labels else ["", ""]
        return cls(time=result.time, lengths_desired=result.leg_lengths_desired,
                   lengths=result.leg_lengths, errors=result.leg_errors,
                   forces=result.forces_applied,
                   gains=gains if gains is not None else np.zeros((n, 0)),
                   integrators=integ if integ is not None else np.zeros((n, 0)),
                   gain_label=_gain_axis_label(md),
                   integrator_label=f"integrator state [{' '.join(unit)}]",
                   force_limit=float(md.get("force_limit_n", np.inf)), title=title)

    def save(self, path: str | Path) -> Path:
        """Write the data to ``path`` (an uncompressed ``.npz``: fast to hand over)."""
        out = Path(path)
        arrays: dict[str, Any] = {f.name: np.asarray(getattr(self, f.name))
                                  for f in fields(self)}
        with out.open("wb") as fh:
            np.savez(fh, **arrays)
        return out

    @classmethod
    def load(cls, path: str | Path) -> Figure7Data:
        """Read what :meth:`save` wrote (no pickles)."""
        with np.load(Path(path), allow_pickle=False) as z:
            values: dict[str, Any] = {f.name: z[f.name] for f in fields(cls)}
        for name in ("gain_label", "integrator_label", "title"):
            values[name] = str(values[name])
        values["force_limit"] = float(values["force_limit"])
        return cls(**values)


def plot_figure7(result: SimulationResult, path: str | Path | None = None, *,
                 title: str | None = None) -> Any:
    """Draw the four panels of the paper's Fig. 7; save to ``path`` if given.

    Returns the matplotlib ``Figure``.
    """
    return draw_figure7(Figure7Data.from_result(result, title=title), path)


def figure7_frame() -> tuple[Any, Any]:
    """``(figure, axes)``: Fig. 7's figure with what does not depend on the run
    (the four panels, their fixed titles and labels, the grid, the margins).

    :func:`draw_figure7` draws the run into it; the figure process builds and
    draws it once while the parent simulates (:func:`warm_frame`), so the
    figure is ready when the data come (docs/performance.md "Start-up, round 4").
    """
    fig = new_figure(12.0, 8.5)
    axes = fig.subplots(2, 2, sharex=True)
    (ax_a, ax_b), (ax_c, ax_d) = axes
    ax_a.set_ylabel("leg length [mm]")
    ax_a.set_title("(a) leg lengths (desired dashed, actual solid)")
    ax_b.set_ylabel("tracking error l − l_d [mm]")
    ax_b.set_title("(b) tracking error")
    ax_c.set_xlabel("time [s]")
    ax_d.set_ylabel("applied leg force [N]")
    ax_d.set_xlabel("time [s]")
    ax_d.set_title("(d) leg forces applied by the actuators")
    for ax in axes.ravel():
        ax.grid(True, lw=0.3, alpha=0.6)
    # fixed margins: tight_layout draws the whole figure once more to measure it
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.065, top=0.92, wspace=0.2,
                        hspace=0.16)
    return fig, axes


def warm_frame(frame: tuple[Any, Any]) -> None:
    """Draw the empty ``frame`` (:func:`figure7_frame`) once at the PNG's
    resolution: matplotlib loads its fonts and keeps the renderer and the fixed
    texts' layouts for the real drawing (≈ 0.08 s less CPU after the data come;
    the PNG is the same bytes, tests/test_figure_process.py)."""
    fig = frame[0]
    dpi = fig.get_dpi()
    fig.set_dpi(SAVE_DPI)
    try:
        fig.canvas.draw()
    finally:
        fig.set_dpi(dpi)


def draw_figure7(data: Figure7Data, path: str | Path | None = None, *,
                 frame: tuple[Any, Any] | None = None) -> Any:
    """Draw Fig. 7 from ``data`` into ``frame`` (a fresh :func:`figure7_frame`
    unless given; each frame takes one run); save to ``path`` if given.
    Returns the ``Figure``."""
    t = data.time
    fig, axes = frame if frame is not None else figure7_frame()
    (ax_a, ax_b), (ax_c, ax_d) = axes

    for i in range(6):
        c = _LEG_COLOURS[i]
        ax_a.plot(*_envelope(t, data.lengths_desired[:, i] * 1e3), "--", color=c, lw=1.0)
        ax_a.plot(*_envelope(t, data.lengths[:, i] * 1e3), "-", color=c, lw=0.9,
                  label=f"leg {i}")
        ax_b.plot(*_envelope(t, data.errors[:, i] * 1e3), color=c, lw=0.8,
                  label=f"leg {i}")
        ax_d.plot(*_envelope(t, data.forces[:, i]), color=c, lw=0.8,
                  label=f"leg {i}")
    ax_a.legend(loc="upper right", fontsize=7, ncol=3)
    ax_b.axhline(2.0, color="0.6", lw=0.6, ls=":")
    ax_b.axhline(-2.0, color="0.6", lw=0.6, ls=":")

    gains = data.gains
    if gains.size:
        n_legs = 6
        per_leg = gains.shape[1] // n_legs
        for i in range(n_legs):
            for j in range(per_leg):
                style = _GAIN_STYLES[j] if per_leg == 3 else "-"
                ax_c.plot(*_envelope(t, gains[:, i * per_leg + j]), style,
                          color=_LEG_COLOURS[i], lw=0.8 if per_leg == 3 else 0.4)
        ax_c.set_ylabel(data.gain_label)
        ax_c.set_title("(c) controller parameters")
    else:
        integ = data.integrators
        if integ.size:
            for j in range(integ.shape[1]):
                ax_c.plot(*_envelope(t, integ[:, j]), color=_LEG_COLOURS[j % 6], lw=0.8)
            ax_c.set_ylabel(data.integrator_label)
        ax_c.set_title("(c) controller state (fixed gains: no adaptive parameters)")

    limit = data.force_limit
    peak = float(np.max(np.abs(data.forces))) if data.forces.size else 0.0
    if np.isfinite(limit) and peak > 0.8 * limit:
        ax_d.axhline(limit, color="k", lw=0.6, ls="--")
        ax_d.axhline(-limit, color="k", lw=0.6, ls="--")
    fig.suptitle(data.title)
    if path is not None:
        save_figure(fig, path, dpi=SAVE_DPI)
    return fig
