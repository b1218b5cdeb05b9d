"""Figures from workspace maps and results (matplotlib, imported only here).

Figures are built on matplotlib's object API with the Agg canvas
(:func:`new_figure`), never through ``pyplot``: no global figure state, no
interactive backend, safe in tests, servers and threads.  Units on the axes
are millimetres and degrees, always labelled; the data stay SI.

Modules: :mod:`stewart.plots.workspace` (position, orientation and force
workspaces, leg-force envelopes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import DependencyError

__all__ = ["PNG_COMPRESS_LEVEL", "SAVE_DPI", "matplotlib_classes", "new_figure", "save_figure"]


def matplotlib_classes() -> tuple[Any, Any]:
    """``(Figure, FigureCanvasAgg)``, importing matplotlib (≈ 0.4 s the first time).

    Raises :class:`DependencyError` if matplotlib is not installed
    (``pip install 'stewart[plots]'``).
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - matplotlib is a dev dependency
        raise DependencyError(
            "figures need matplotlib: pip install 'stewart[plots]'"
        ) from exc
    return Figure, FigureCanvasAgg


def new_figure(width: float = 8.0, height: float = 6.0, **kwargs: Any) -> Any:
    """A matplotlib ``Figure`` [inches] attached to an Agg canvas.

    Raises :class:`DependencyError` if matplotlib is not installed
    (``pip install 'stewart[plots]'``).
    """
    figure, canvas = matplotlib_classes()
    fig = figure(figsize=(width, height), **kwargs)
    canvas(fig)
    return fig


#: zlib level of the PNGs written: 1 instead of PIL's 6 writes Fig. 7 in
#: ≈ 0.1 s less for a file ≈ 7 % larger, the same pixels (docs/performance.md).
PNG_COMPRESS_LEVEL = 1
#: Resolution [dots per inch] of the figures written.
SAVE_DPI = 120


def save_figure(fig: Any, path: str | Path, dpi: int = SAVE_DPI) -> Path:
    """Write ``fig`` to ``path`` (PNG unless the suffix says otherwise); returns the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    png = out.suffix.lower() in (".png", "")
    fig.savefig(out, dpi=dpi,
                **({"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if png else {}))
    return out
