"""``stewart export RUN_DIR --mcap FILE``: a saved run as MCAP with ROS 2 messages.

Reads a run folder (the ``--out`` of ``stewart run`` or ``stewart teleop``, or
one row of a sweep) and writes the legs as ``sensor_msgs/msg/JointState``, the
actual and desired platform poses as ``geometry_msgs/msg/PoseStamped``, the
transforms base → platform as ``tf2_msgs/msg/TFMessage`` and the supervisor's
events as ``rcl_interfaces/msg/Log``; stamps on the run's clock (t = 0 at the
Unix epoch).  Open it in Foxglove or Lichtblick (docs/logs.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register"]

_EPILOG = """examples:
  stewart export out/run --mcap out/run.mcap                  # every logged tick
  stewart export out/teleop --mcap out/teleop.mcap --mcap-every 10   # 1 kHz -> 100 Hz
"""


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``export`` command to the CLI."""
    from ..view.mcap_cli import add_mcap_arguments

    p = subparsers.add_parser(
        "export", help="write a saved run as MCAP (ROS 2 messages) for Foxglove/Lichtblick",
        description=__doc__, epilog=_EPILOG, formatter_class=formatter_class)
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder")
    add_mcap_arguments(p, required=True)
    p.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..view.mcap_cli import check_mcap_target, describe, write_checked_mcap
    from ..view.runlog import load_run

    check_mcap_target(args.mcap, force=args.force)
    log = load_run(args.run_dir)
    written = write_checked_mcap(log, args.mcap, every=args.mcap_every, force=args.force)
    print(f"stewart export: {describe(written)}")
    return 0
