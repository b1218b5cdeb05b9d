"""``stewart view RUN_DIR``: a saved run in the browser (docs/operator-view.md).

The platform, legs and joints in 3D (from the design), the desired pose as a
translucent ghost, each leg coloured by its force against the limit, a time
slider with play/pause/speed, and linked plots (leg error, applied forces,
controller gains, supervisor state) with a cursor at the slider's time.
Served on 127.0.0.1 (``--host`` to change; a non-local address needs
``--allow-remote``); the URL is printed.  Runs until Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["register", "add_web_arguments", "design_for_run"]

_EPILOG = """examples:
  stewart view out/run                        # then open the printed URL
  stewart view out/teleop --port 8090
  stewart view out/run --design my_design.toml   # a run of another design
live view of a running session: stewart teleop --web, stewart run --web
"""


def add_web_arguments(p: argparse.ArgumentParser, *, prefix: str = "") -> None:
    """``--host``/``--port``/``--allow-remote`` (``prefix`` "web-" for run/teleop)."""
    p.add_argument(f"--{prefix}host", default="127.0.0.1",
                   help="address to serve the view on (loopback by default)")
    p.add_argument(f"--{prefix}port", type=int, default=8080,
                   help="port of the view (0: any free port; taken: the next free one)")
    p.add_argument(f"--{prefix}allow-remote", action="store_true",
                   help="allow a non-loopback --host (prints a warning)")


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``view`` command to the CLI."""
    p = subparsers.add_parser(
        "view", help="replay a saved run in the browser (3D view, plots, time slider)",
        description=__doc__, epilog=_EPILOG, formatter_class=formatter_class)
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder")
    p.add_argument("--design", type=Path, default=None,
                   help="the run's design TOML (default: the paper design; a run folder "
                        "names its design but does not hold it)")
    add_web_arguments(p)
    p.set_defaults(func=_run)


def design_for_run(path: Path | None, metadata: dict[str, Any]) -> Any:
    """The design to draw: ``--design``, else the paper's if the run used it."""
    from ..design import load_design, paper_design
    from ..errors import InputError

    if path is not None:
        return load_design(path)
    design = paper_design()
    named = metadata.get("design")
    if named not in (None, design.name):
        raise InputError(f"the run used the design {named!r}, not the paper's; give its "
                         "TOML with --design")
    return design


def _run(args: argparse.Namespace) -> int:
    from ..view.app import ReplayView
    from ..view.runlog import load_run

    log = load_run(args.run_dir)
    design = design_for_run(args.design, log.metadata)
    view = ReplayView(log, design, host=args.host, port=args.port,
                      allow_remote=args.allow_remote)
    print(f"stewart view: {args.run_dir} ({log.n} ticks) at {view.url}  (Ctrl-C to stop)",
          flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("stewart view: stopped", file=sys.stderr)
    finally:
        view.close()
    return 0
