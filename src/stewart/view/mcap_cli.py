"""The ``--mcap FILE`` / ``--mcap-every N`` options shared by ``stewart run``,
``stewart teleop`` and ``stewart export`` (docs/logs.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import InputError

if TYPE_CHECKING:
    from .mcap_export import McapWritten
    from .runlog import RunLog

__all__ = ["add_mcap_arguments", "check_mcap_target", "write_checked_mcap"]


def add_mcap_arguments(p: argparse.ArgumentParser, *, required: bool = False) -> None:
    """Add ``--mcap FILE`` and ``--mcap-every N`` to ``p``."""
    from ..commands import positive_int

    p.add_argument("--mcap", type=Path, default=None, required=required, metavar="FILE",
                   help="also write the run as MCAP with ROS 2 messages (Foxglove, "
                        "Lichtblick, ros2 bag; docs/logs.md)")
    p.add_argument("--mcap-every", type=positive_int, default=1, metavar="N",
                   help="keep every N-th logged tick in the MCAP file (events all)")


def check_mcap_target(path: Path | None, *, force: bool = False,
                      run_dir: Path | None = None) -> None:
    """Check ``--mcap`` before any work: a writable file name, not inside the
    run folder (which is swapped into place whole, docs/architecture.md)."""
    if path is None:
        return
    from ..runs import check_output_file

    check_output_file(path, force=force)
    if run_dir is not None:
        inside = Path(path).resolve()
        folder = Path(run_dir).resolve()
        if folder == inside.parent or folder in inside.parents:
            raise InputError(f"--mcap {path} is inside the run folder {run_dir}, which is "
                             "replaced whole at the end of the run; write it next to the "
                             "folder (or run stewart export later)")


def write_checked_mcap(log: RunLog, path: Path, *, every: int, force: bool = False,
                       metadata: dict[str, Any] | None = None) -> McapWritten:
    """Write ``log`` to ``path`` through :func:`stewart.runs.output_file`
    (checked, written aside, moved into place)."""
    from ..runs import output_file
    from .mcap_export import write_mcap

    with output_file(path, force=force) as tmp:
        written = write_mcap(log, tmp, every=every,
                             metadata={k: str(v) for k, v in (metadata or {}).items()})
    return type(written)(path=Path(path), counts=written.counts, rows=written.rows,
                         every=written.every)


def describe(written: McapWritten) -> str:
    """One line: the file and its message counts."""
    counts = ", ".join(f"{t} {n}" for t, n in written.counts.items())
    return (f"wrote {written.path} (MCAP, ROS 2 messages; every {written.every}. logged "
            f"tick: {counts})")
