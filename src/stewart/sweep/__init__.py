"""Studies of many closed-loop runs: study files, a Dask runner, a Parquet store, reports.

``stewart sweep run STUDY.toml --out DIR`` (docs/sweeps.md).  The names are
imported on first use, so ``import stewart.sweep`` does not import Dask,
pyarrow or matplotlib.
"""

from __future__ import annotations

from .._lazy import lazy_exports

_WHERE = {
    "Study": ".study", "StudyError": ".study", "load_study": ".study", "parse_study": ".study",
    "run_study": ".runner", "resume_study": ".runner", "execute_run": ".runner",
    "SweepStore": ".store", "read_rows": ".store",
    "write_report": ".report",
}

__all__ = sorted(_WHERE)

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
