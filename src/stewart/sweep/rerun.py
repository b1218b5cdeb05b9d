"""One stored row against a fresh replay of its run (``stewart sweep rerun``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .store import VOLATILE_COLUMNS, read_rows

__all__ = ["stored_row", "compare_row", "same_value"]


def stored_row(path: str | Path, index: int) -> dict[str, Any] | None:
    """Run ``index``'s row in the sweep folder ``path`` (None if it has none yet)."""
    import pyarrow.compute as pc

    table = read_rows(path)
    hit = table.filter(pc.equal(table.column("run_index"), index)).to_pylist()
    return hit[0] if hit else None


def same_value(a: Any, b: Any) -> bool:
    """Equal, NaN equal to NaN (a replay is bit for bit, so no tolerance)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def compare_row(stored: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """The columns (all but wall time and worker) where ``new`` differs from ``stored``."""
    return [f"{k}: stored {stored.get(k)!r}, now {new.get(k)!r}"
            for k in sorted(set(stored) | set(new))
            if k not in VOLATILE_COLUMNS and not same_value(stored.get(k), new.get(k))]
