"""The operator's view: replay and live 3D view (viser), MCAP logs (docs/operator-view.md,
docs/logs.md).

``runlog`` reads a run folder back; ``mcap_export`` writes it as MCAP with ROS 2
messages; ``scene`` draws the platform; ``app`` is the viser server (replay and
live); ``live`` is the loop's side of a live view (the observer, the pages'
commands: e-stop, re-arm, lost page), ``host`` the live view's own process
(the server, the token and heartbeat, the publisher) and ``shared`` the tick
handed between them.  viser is imported only when a view opens (for a live
view: in its process).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

_WHERE = {
    "RunLog": ".runlog",
    "load_run": ".runlog",
    "write_mcap": ".mcap_export",
    "McapWritten": ".mcap_export",
    "TOPICS": ".mcap_export",
    "ReplayView": ".app",
    "ViewServer": ".app",
    "LiveView": ".live",
    "LiveTap": ".live",
    "teleop_hooks": ".live",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)

if TYPE_CHECKING:  # the eager imports, for type checkers and IDEs
    from .app import ReplayView, ViewServer
    from .live import LiveTap, LiveView, teleop_hooks
    from .mcap_export import TOPICS, McapWritten, write_mcap
    from .runlog import RunLog, load_run

__all__ = ["RunLog", "load_run", "write_mcap", "McapWritten", "TOPICS", "ReplayView",
           "ViewServer", "LiveView", "LiveTap", "teleop_hooks"]
