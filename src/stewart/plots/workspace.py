"""Figures of workspace maps (:mod:`stewart.workspace`).

* :func:`plot_position_workspace` — x–y slices at several heights and an x–z
  slice, coloured by the constraint that limits each point;
* :func:`plot_orientation_workspace` — the roll–pitch map and the roll, pitch
  and yaw ranges;
* :func:`plot_force_workspace` — max |F| over the same slices, with the
  actuator-limit contour;
* :func:`plot_force_envelope` — leg forces along a trajectory with their
  per-leg range and the actuator limit.

Axes are in mm and degrees (labelled); colour bars carry their units.  Each
function returns the ``Figure`` and writes it to ``path`` if given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._types import Array
from ..workspace import (
    REASONS,
    ForceEnvelope,
    ForceWorkspace,
    OrientationWorkspace,
    PlaneSlice,
    PositionWorkspace,
)
from . import new_figure, save_figure

__all__ = [
    "plot_position_workspace",
    "plot_orientation_workspace",
    "plot_force_workspace",
    "plot_force_envelope",
    "REASON_COLOURS",
]

#: Colour of each reason code on the categorical maps.
REASON_COLOURS = {
    "ok": "#66bd63",
    "non_finite": "#000000",
    "stroke_min": "#4575b4",
    "stroke_max": "#91bfdb",
    "base_cone": "#fdae61",
    "platform_cone": "#d73027",
    "clearance": "#8c510a",
    "singularity": "#762a83",
    "position_box": "#fee090",
    "tilt": "#c2a5cf",
}

_LABELS = {
    "ok": "valid",
    "non_finite": "non-finite",
    "stroke_min": "leg too short",
    "stroke_max": "leg too long",
    "base_cone": "base joint cone",
    "platform_cone": "platform joint cone",
    "clearance": "legs collide",
    "singularity": "near singular",
    "position_box": "outside box",
    "tilt": "tilt limit",
}


def _edges(centres: Array) -> Array:
    if centres.size == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    h = float(centres[1] - centres[0])
    return np.concatenate([centres - 0.5 * h, [centres[-1] + 0.5 * h]])


def _categorical(codes: Sequence[NDArray[np.int64]]) -> tuple[Any, Any, list[int]]:
    from matplotlib.colors import BoundaryNorm, ListedColormap

    present = sorted({int(c) for arr in codes for c in np.unique(arr)} | {0})
    cmap = ListedColormap([REASON_COLOURS[REASONS[c]] for c in present])
    norm = BoundaryNorm(np.arange(len(present) + 1) - 0.5, len(present))
    return cmap, norm, present


def _remap(code: NDArray[np.int64], present: list[int]) -> NDArray[np.int64]:
    lut = np.zeros(len(REASONS), dtype=np.int64)
    lut[present] = np.arange(len(present))
    return lut[code]


def _code_colorbar(fig: Any, mappable: Any, axes: Any, present: list[int]) -> None:
    cb = fig.colorbar(mappable, ax=axes, ticks=np.arange(len(present)), shrink=0.9)
    cb.ax.set_yticklabels([_LABELS[REASONS[c]] for c in present])
    cb.set_label("limiting constraint (first violated)")


def _label_slice(ax: Any, s: PlaneSlice) -> None:
    """Axis labels [mm], title and equal aspect of one slice's panel."""
    if s.plane == "xy":
        xl, yl, title = "x [mm]", "y [mm]", f"x–y slice at z = {s.level * 1e3:.1f} mm"
    else:
        xl, yl, title = "x [mm]", "z [mm]", f"x–z slice at y = {s.level * 1e3:.1f} mm"
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")


def _slice_figure(n: int) -> tuple[Any, Any]:
    """A figure with a grid of ``n`` slice panels (at most 3 a row; spare panels
    hidden) and its axes, flat."""
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = new_figure(4.2 * cols + 1.5, 3.8 * rows, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes


def _finish(fig: Any, path: str | Path | None) -> Any:
    if path is not None:
        save_figure(fig, path)
    return fig


def _orientation_text(ori: Array) -> str:
    r, p, y = np.degrees(ori)
    return f"roll {r:.1f}°, pitch {p:.1f}°, yaw {y:.1f}°"


def plot_position_workspace(ws: PositionWorkspace, path: str | Path | None = None) -> Any:
    """Slices of a position workspace, coloured by the limiting constraint."""
    slices = ws.slices
    fig, axes = _slice_figure(len(slices))
    cmap, norm, present = _categorical([s.code for s in slices])
    mappable = None
    for ax, s in zip(axes, slices, strict=False):
        mappable = ax.pcolormesh(_edges(s.u) * 1e3, _edges(s.v) * 1e3,
                                 _remap(s.code, present).T, cmap=cmap, norm=norm,
                                 shading="flat")
        _label_slice(ax, s)
    if mappable is not None:
        _code_colorbar(fig, mappable, axes[: len(slices)].tolist(), present)
    fig.suptitle(
        f"Position workspace at {_orientation_text(ws.orientation)}: "
        f"{ws.volume * 1e6:.0f} ± {ws.volume_error * 1e6:.0f} cm³ "
        f"(grid {ws.resolution * 1e3:g} mm)")
    return _finish(fig, path)


def plot_orientation_workspace(ow: OrientationWorkspace, path: str | Path | None = None
                               ) -> Any:
    """Roll–pitch map (limiting constraint) and the per-axis rotation ranges."""
    fig = new_figure(12.0, 5.0, layout="constrained")
    ax_map, ax_bar = fig.subplots(1, 2, width_ratios=[1.3, 1.0])
    cmap, norm, present = _categorical([ow.code])
    deg_r = np.degrees(ow.roll)
    deg_p = np.degrees(ow.pitch)
    m = ax_map.pcolormesh(_edges(deg_r), _edges(deg_p), _remap(ow.code, present).T,
                          cmap=cmap, norm=norm, shading="flat")
    for name, style in (("roll", "-"), ("pitch", "--")):
        rng = ow.ranges[name]
        lo, hi = math.degrees(rng.lower), math.degrees(rng.upper)
        if name == "roll":
            ax_map.plot([lo, hi], [0, 0], "k" + style, lw=1.5, label="roll range (pitch 0)")
        else:
            ax_map.plot([0, 0], [lo, hi], "k" + style, lw=1.5, label="pitch range (roll 0)")
    ax_map.set_xlabel("roll offset [deg]")
    ax_map.set_ylabel("pitch offset [deg]")
    ax_map.set_aspect("equal")
    ax_map.legend(loc="lower left", fontsize=8)
    yaw = math.degrees(float(ow.orientation[2]))
    ax_map.set_title(f"roll–pitch map, yaw {yaw:.1f}°", fontsize=10)
    _code_colorbar(fig, m, ax_map, present)
    names = ["roll", "pitch", "yaw"]
    for k, name in enumerate(names):
        rng = ow.ranges[name]
        lo, hi = math.degrees(rng.lower), math.degrees(rng.upper)
        ax_bar.barh(k, hi - lo, left=lo, color="#66bd63", edgecolor="k")
        ax_bar.text(lo, k + 0.3, f"{lo:.1f}° ({_LABELS.get(rng.lower_reason, rng.lower_reason)})",
                    ha="left", va="bottom", fontsize=8)
        ax_bar.text(hi, k - 0.3, f"{hi:.1f}° ({_LABELS.get(rng.upper_reason, rng.upper_reason)})",
                    ha="right", va="top", fontsize=8)
    ax_bar.axvline(0.0, color="k", lw=0.8)
    ax_bar.set_yticks(range(3), names)
    ax_bar.set_ylim(-0.8, 2.8)
    ax_bar.set_xlabel("rotation offset, each axis alone [deg]")
    ax_bar.set_title("rotation ranges", fontsize=10)
    pos = ow.position * 1e3
    fig.suptitle(f"Orientation workspace at x, y, z = {pos[0]:.1f}, {pos[1]:.1f}, "
                 f"{pos[2]:.1f} mm about {_orientation_text(ow.orientation)}")
    return _finish(fig, path)


def plot_force_workspace(fw: ForceWorkspace, path: str | Path | None = None) -> Any:
    """max |F| on the workspace slices, with the actuator-limit contour (red)."""
    slices = fw.slices
    fig, axes = _slice_figure(len(slices))
    values = [s.value for s in slices if s.value is not None]
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.array([])
    vmin = float(finite.min()) if finite.size else 0.0
    vmax = float(finite.max()) if finite.size else 1.0
    limit = fw.force_limit
    mappable = None
    for ax, s in zip(axes, slices, strict=False):
        assert s.value is not None
        data = np.ma.masked_invalid(s.value.T)
        ax.set_facecolor("#d9d9d9")  # invalid poses: grey
        mappable = ax.pcolormesh(_edges(s.u) * 1e3, _edges(s.v) * 1e3, data, cmap="viridis",
                                 vmin=vmin, vmax=max(vmax, vmin + 1e-9), shading="flat")
        fin = s.value[np.isfinite(s.value)]
        if fin.size and fin.min() < limit < fin.max():
            ax.contour(s.u * 1e3, s.v * 1e3, np.nan_to_num(s.value.T, nan=0.0),
                       levels=[limit], colors="red", linewidths=1.5)
        _label_slice(ax, s)
    if mappable is not None:
        cb = fig.colorbar(mappable, ax=axes[: len(slices)].tolist(), shrink=0.9)
        cb.set_label("max |F| over the legs [N]")
    reached = "exceeded (red contour)" if fw.peak_force > limit else "not reached"
    what = "platform + payload + legs" if fw.include_legs else "platform + payload"
    fig.suptitle(
        f"Static leg forces ({what}, payload {fw.payload.mass:g} kg) at "
        f"{_orientation_text(fw.orientation)}: peak {fw.peak_force:.1f} N; "
        f"actuator limit {limit:g} N {reached}; grey = pose invalid")
    return _finish(fig, path)


def plot_force_envelope(env: ForceEnvelope, path: str | Path | None = None,
                        title: str = "Leg forces along the trajectory") -> Any:
    """Leg forces vs time with the per-leg range and the actuator limit."""
    fig = new_figure(10.0, 5.0, layout="constrained")
    ax, ax_rng = fig.subplots(1, 2, width_ratios=[3.0, 1.0])
    for i in range(6):
        ax.plot(env.times, env.forces[:, i], lw=1.0, label=f"leg {i}")
    lim = env.force_limit
    top = max(float(np.max(np.abs(env.forces))) * 1.1, 1.0)
    if top > 0.5 * lim:
        for sgn in (-1, 1):
            ax.axhline(sgn * lim, color="red", ls="--", lw=1.0)
        ax.text(env.times[0], lim, f" actuator limit ±{lim:g} N", color="red", va="bottom",
                fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("leg force [N] (> 0 extends)")
    ax.legend(ncol=3, fontsize=8)
    ax.set_title(f"{env.method}; peak |F| {env.peak_abs:.1f} N (leg {env.peak_leg}, "
                 f"t = {env.peak_time:.2f} s)", fontsize=10)
    legs = np.arange(6)
    ax_rng.bar(legs, env.maximum - env.minimum, bottom=env.minimum, color="#91bfdb",
               edgecolor="k")
    ax_rng.set_xticks(legs)
    ax_rng.set_xlabel("leg")
    ax_rng.set_ylabel("force range [N]")
    ax_rng.set_title("per-leg min … max", fontsize=10)
    fig.suptitle(title)
    return _finish(fig, path)
