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
import contextlib
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["register", "add_web_arguments", "design_for_run", "add_live_view_arguments",
           "open_live_view"]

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


def add_live_view_arguments(p: argparse.ArgumentParser) -> None:
    """``--web`` and its ``--web-host``/``--web-port``/``--web-allow-remote``
    (``stewart run`` and ``stewart teleop``)."""
    p.add_argument("--web", action="store_true",
                   help="serve the live view (3D, plots, events, E-STOP; control with the "
                        "printed token) while the session runs (docs/operator-view.md)")
    add_web_arguments(p, prefix="web-")


@contextlib.contextmanager
def open_live_view(args: argparse.Namespace, design: Any, controller: Any
                   ) -> Iterator[Any]:
    """The :class:`~stewart.view.live.LiveView` of ``--web`` (None without it),
    its URL and token printed; closed at the end of the session."""
    if not getattr(args, "web", False):
        yield None
        return
    from ..view.live import HEARTBEAT_TIMEOUT_S, LiveView

    try:
        labels = tuple(controller.build(design, dt=1e-3).state_labels().get("gains", []))
    except Exception:  # noqa: BLE001 - the labels are cosmetic; the plot numbers them
        labels = ()
    view = LiveView(design, host=args.web_host, port=args.web_port,
                    allow_remote=args.web_allow_remote, gain_labels=labels)
    print(f"stewart: live view at {view.url}  control token: {view.token}  (E-STOP works "
          "without it; the page holding control is lost after "
          f"{HEARTBEAT_TIMEOUT_S * 1e3:.0f} ms without a heartbeat -> HOLD)",
          file=sys.stderr, flush=True)
    try:
        yield view
    finally:
        view.close()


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
