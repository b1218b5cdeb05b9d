"""The live view's own process: the viser server, the pages' control and the
publisher (docs/operator-view.md, "Two processes").

``python -m stewart.view.host SOCKET_FD BLOCK_FD`` is started by
:class:`stewart.view.live.LiveView` (never by hand).  It runs beside the
control loop's process, giving way to the loop on the CPU (niced, SCHED_BATCH,
a longer slice: :mod:`stewart.view.sched`), the way a sensor device runs in
:mod:`stewart.sensors.device`: the server's asyncio thread, its websocket
work, msgpack encoding of the scene and plots and the publisher would
otherwise take the interpreter lock from the control thread (up to a 5 ms
switch interval each time; docs/performance.md, "the operator's view, third
round").  The loop's process keeps only the tap (it writes the newest tick
into the shared :class:`~stewart.view.shared.SnapshotBlock`) and one thread
that carries out what the pages ask for.

Child → parent messages (pickled tuples ``(kind, client, detail)``):
``estop``, ``take``, ``release``, ``rearm``, ``lost``, ``refused``
(``detail`` "action: why"), ``events?`` (``client`` = events held),
``error``.  Parent → child: ``session`` (re-arm offered: True/False; None:
no session), ``events`` (first index, event dicts), ``revoke`` (the parent
declared the holder lost), ``stop``.  The child ignores Ctrl-C (the parent
owns its life) and ends when told, or when the connection closes (the
parent died).
"""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import secrets
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from .app import STATE_CODES, ViewServer, banner_html, decimate, events_html
from .sched import give_way
from .shared import Frame, SnapshotBlock

_log = logging.getLogger(__name__)

__all__ = ["LiveHost", "Publisher", "HEARTBEAT_PERIOD_S", "LAG_S", "HISTORY_S", "EVENTS_KEPT",
           "main"]

#: The pages are asked for a round trip (the heartbeat) this often [s].
HEARTBEAT_PERIOD_S = 0.5
#: A page that has not answered a round trip for this long lags: one frame
#: per this period until it answers again [s].
LAG_S = 1.0
#: The plots show this much of the loop's time [s].
HISTORY_S = 10.0
#: The child stamps the shared block this often [s].
ALIVE_PERIOD_S = 0.25
#: The newest supervisor events the child keeps (the page shows 12).
EVENTS_KEPT = 50


class _Link:
    """The child's end of the connection; sends from any thread, one at a time."""

    def __init__(self, conn: Connection) -> None:
        self.conn = conn
        self._lock = threading.Lock()

    def send(self, kind: str, client: int | None = None, detail: Any = "") -> None:
        with self._lock, contextlib.suppress(OSError, ValueError):
            self.conn.send((kind, client, detail))


@dataclass
class _ClientPanel:
    token: Any
    take: Any
    rearm: Any
    release: Any
    status: Any
    extra: list[Any] = field(default_factory=list)


class LiveHost:
    """The view of a running loop in the child (see the module doc).

    ``cfg``: the parent's settings (design, host, port, allow_remote, title,
    gain_labels, token, heartbeat_timeout_s, publish_hz).
    """

    def __init__(self, cfg: dict[str, Any], block: SnapshotBlock, link: _Link) -> None:
        self.view = view = ViewServer(
            cfg["design"], host=cfg["host"], port=cfg["port"],
            allow_remote=cfg["allow_remote"], title=cfg["title"],
            gain_labels=cfg["gain_labels"],
            subtitle="**live session** · E-STOP works from every page; control needs "
                     "the console's token")
        self.block = block
        self.link = link
        self.token: str = cfg["token"]
        self.heartbeat_timeout_s = float(cfg["heartbeat_timeout_s"])
        self.holder: int | None = None
        #: re-arm offered by the attached session (None: no session attached)
        self.arm_offered: bool | None = None
        #: the newest of the supervisor's events as dicts (as the parent sent
        #: them), and how many it has recorded in all
        self.events: list[dict[str, Any]] = []
        self.events_count = 0
        self.events_asked = False
        self.heartbeat_at = 0.0
        self.answered_at: dict[int, float] = {}
        self._panels: dict[int, _ClientPanel] = {}
        self._lock = threading.RLock()
        self.stop = threading.Event()
        server = view.server
        with view.controls:
            estop = server.gui.add_button(
                "E-STOP", color="red", hint="software e-stop: SAFE_STOP, latched (every page)")

        # A coroutine handler: viser awaits it on its own event loop as soon
        # as the click's message is decoded (a plain function would wait for a
        # worker of its thread pool); it only writes to the parent's socket,
        # whose thread calls the session's e-stop (docs/operator-view.md,
        # "E-STOP latency").
        @estop.on_click
        async def _(event: Any) -> None:
            cid = getattr(event, "client_id", None)
            self.link.send("estop", None if cid is None else int(cid), time.perf_counter())

        server.on_client_connect(self._connected)
        server.on_client_disconnect(self._disconnected)
        self.publisher = Publisher(self, cfg["gain_labels"], float(cfg["publish_hz"]))
        self._threads = [threading.Thread(target=self.publisher.run, daemon=True,
                                          name="stewart-view-publish"),
                         threading.Thread(target=self._watch, daemon=True,
                                          name="stewart-view-watchdog"),
                         threading.Thread(target=self._alive, daemon=True,
                                          name="stewart-view-alive")]
        for t in self._threads:
            t.start()

    # ------------------------------------------------------------ the parent

    def on_message(self, kind: str, client: Any, detail: Any) -> None:
        """A message of the parent (the child's main thread)."""
        if kind == "session":
            with self._lock:
                self.arm_offered = client
                self.events, self.events_count = [], 0
                self.events_asked = False
        elif kind == "events":
            with self._lock:
                # ``client``: the index of the first event sent (the parent
                # sends the newest EVENTS_KEPT at most)
                kept = self.events + list(detail) if client == self.events_count \
                    else list(detail)
                self.events = kept[-EVENTS_KEPT:]
                self.events_count = int(client) + len(detail)
                self.events_asked = False
        elif kind == "revoke":
            with self._lock:
                if self.holder not in (client, None):
                    return  # another page has taken control since
                self.holder = None
            self._set_panel(int(client), f"**control lost** ({detail}) · watching", False)

    def ask_events(self, n_events: int) -> None:
        """Ask the parent for the events after those held, if the loop has
        recorded more (one request at a time)."""
        with self._lock:
            if n_events > self.events_count and not self.events_asked:
                self.events_asked = True
                self.link.send("events?", self.events_count)

    # ------------------------------------------------------------ clients

    def _connected(self, client: Any) -> None:
        gui = client.gui
        cid = int(client.client_id)
        with gui.add_folder("operator control"):
            status = gui.add_markdown("watching · type the console's token to take control")
            token = gui.add_text("token", "", hint="printed on the console at the start")
            take = gui.add_button("take control")
            rearm = gui.add_button("re-arm", disabled=True,
                                   hint="release the e-stop and arm again, at rest")
            release = gui.add_button("release control", disabled=True)
        panel = _ClientPanel(token, take, rearm, release, status)
        with self._lock:
            self._panels[cid] = panel

        @take.on_click
        def _(_: Any) -> None:
            self._take(cid, str(panel.token.value))

        @rearm.on_click
        def _(_: Any) -> None:
            self._rearm(cid)

        @release.on_click
        def _(_: Any) -> None:
            self._release(cid)

    def _set_panel(self, cid: int, text: str, holding: bool) -> None:
        panel = self._panels.get(cid)
        if panel is None:
            return
        panel.status.content = text
        panel.rearm.disabled = not holding
        panel.release.disabled = not holding
        panel.take.disabled = holding

    def _take(self, cid: int, token: str) -> None:
        if not secrets.compare_digest(token.strip().encode(), self.token.encode()):
            self.link.send("refused", cid, "take-refused: wrong token")
            self._set_panel(cid, "**wrong token** · watching", False)
            return
        with self._lock:
            holder = self.holder
            if holder is not None and holder != cid and holder in self._panels:
                self.link.send("refused", cid, f"take-refused: client {holder} holds control")
                self._set_panel(cid, f"client {holder} holds control · watching", False)
                return
            self.holder = cid
            self.heartbeat_at = time.perf_counter()
        self.link.send("take", cid)
        self._set_panel(cid, f"**you hold control** (client {cid})", True)

    def _release(self, cid: int) -> None:
        with self._lock:
            if self.holder != cid:
                return
            self.holder = None
        self.link.send("release", cid)
        self._set_panel(cid, "watching · control released", False)

    def _rearm(self, cid: int) -> None:
        if self.holder != cid:
            self.link.send("refused", cid, "rearm-refused: does not hold control")
            return
        if not self.arm_offered:
            self._set_panel(cid, "**re-arm is not offered** by this session (a trajectory "
                                 "run needs a new start)", True)
            self.link.send("refused", cid, "rearm-refused: not offered")
            return
        self.link.send("rearm", cid)

    def _disconnected(self, client: Any) -> None:
        cid = int(client.client_id)
        with self._lock:
            self._panels.pop(cid, None)
        self.answered_at.pop(cid, None)
        if self.holder == cid:
            self._lost(cid, "its connection closed")

    def _lost(self, cid: int, why: str) -> None:
        with self._lock:
            if self.holder != cid:
                return
            self.holder = None
        self.link.send("lost", cid, why)
        # a page that is still there (a late heartbeat) may take control again
        self._set_panel(cid, f"**control lost** ({why}) · watching", False)

    def _watch(self) -> None:
        """Round trips to every page (the heartbeat, and the publisher's
        measure of a lagging page); the page holding control is lost once its
        connection closed or no answer came back for ``heartbeat_timeout_s``."""
        server = self.view.server
        while not self.stop.wait(HEARTBEAT_PERIOD_S):
            for page, client in list(server.get_clients().items()):
                self.answered_at.setdefault(page, time.perf_counter())
                with contextlib.suppress(TimeoutError, RuntimeError):
                    client.local_storage.get_item("stewart-heartbeat",
                                                  timeout=HEARTBEAT_PERIOD_S * 4)
                    self.answered_at[page] = time.perf_counter()
                    if self.holder == page:
                        self.heartbeat_at = self.answered_at[page]
            cid = self.holder
            if cid is None:
                continue
            if server.get_clients().get(cid) is None:
                self._lost(cid, "it is no longer connected")
            elif time.perf_counter() - self.heartbeat_at >= self.heartbeat_timeout_s:
                self._lost(cid, f"no heartbeat for {self.heartbeat_timeout_s * 1e3:.0f} ms")

    def _alive(self) -> None:
        """The liveness stamp the loop's process watches (a view process that
        stops running is a lost page there), and the end of the view once
        the loop's process is gone (its socket's EOF says so too)."""
        parent = os.getppid()
        while not self.stop.wait(ALIVE_PERIOD_S):
            self.block.stamp()
            if os.getppid() != parent:
                os._exit(0)

    def close(self) -> None:
        """Stop publishing and serving."""
        self.stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self.view.close()


class Publisher:
    """The frames: the newest tick at ``publish_hz`` on absolute deadlines
    (ticks in between are dropped; a frame more than one period late is
    dropped, never caught up in a burst), the banner, the event log, the
    plots (the last :data:`HISTORY_S` of the loop, 250 points) at 1 Hz."""

    def __init__(self, host: LiveHost, gain_labels: tuple[str, ...], publish_hz: float) -> None:
        self.host = host
        self.gain_labels = tuple(gain_labels)
        self.period = 1.0 / publish_hz
        self.published = 0
        self.history: collections.deque[Frame] = collections.deque(
            maxlen=int(HISTORY_S * publish_hz) + 10)
        self._lag_frame_at = 0.0

    def run(self) -> None:
        """The publisher thread: one failing frame is logged, never the end of the view."""
        while not self.host.stop.is_set():
            try:
                self._loop()
            except Exception as exc:  # noqa: BLE001 - the view must outlive a bad frame
                _log.exception("the live view's publisher failed; restarting it")
                self.host.link.send("error", None, f"{type(exc).__name__}: {exc}")
                self.host.stop.wait(0.1)

    def _loop(self) -> None:
        host, view, block = self.host, self.host.view, self.host.block
        last_ticks, shown_events, next_plot = -1, -1, 0.0
        deadline = time.perf_counter()
        while not host.stop.is_set():
            deadline += self.period
            now = time.perf_counter()
            if deadline > now:
                host.stop.wait(deadline - now)
            elif now - deadline > self.period:
                deadline = now  # more than a frame late: drop the missed ones
            frame = block.read()
            if frame is None:
                continue
            host.ask_events(frame.n_events)
            if host.events_count != shown_events:
                shown_events = host.events_count
                view.events.content = events_html(host.events[-12:])
            if frame.ticks == last_ticks:
                continue
            last_ticks = frame.ticks
            self._remember(frame)
            if self._pages_lag():
                continue  # a page has not answered lately: drop this frame
            view.show_frame(frame.pose, frame.pose_desired, frame.forces_applied)
            self.published += 1
            block.set_published(self.published)
            holder = host.holder
            view.banner.content = banner_html(
                frame.state, frame.t_s,
                f"holder: client {holder}" if holder is not None else "no page holds control")
            now = time.perf_counter()
            if now >= next_plot and len(self.history) >= 2:
                next_plot = now + 1.0
                self._plots(frame)

    def _remember(self, frame: Frame) -> None:
        hist = self.history
        if hist and frame.t_s < hist[-1].t_s:
            hist.clear()  # a new session
        hist.append(frame)
        while hist and hist[0].t_s < frame.t_s - HISTORY_S:
            hist.popleft()

    def _pages_lag(self) -> bool:
        """True while a connected page has not answered a round trip for
        LAG_S: the publisher then sends at most one frame per LAG_S, so a
        page slower than the publisher gets fewer frames, not an ever longer
        queue of stale ones (measured without this: 5 s behind)."""
        now = time.perf_counter()
        answered = dict(self.host.answered_at)
        lagging = any(now - answered.get(cid, now) > LAG_S
                      for cid in list(self.host.view.server.get_clients()))
        if not lagging:
            return False
        if now - self._lag_frame_at >= LAG_S:
            self._lag_frame_at = now
            return False
        return True

    def _plots(self, frame: Frame) -> None:
        full = list(self.history)
        hist = [full[i] for i in decimate(len(full))]
        t = np.array([s.t_s for s in hist])
        err = np.array([s.leg_lengths - s.leg_lengths_desired for s in hist])
        force = np.array([s.forces_applied for s in hist])
        k = hist[-1].gains.size if hist[-1].gains is not None else 0
        gains = np.array([s.gains if s.gains is not None and s.gains.size == k
                          else np.zeros(k) for s in hist]).reshape(len(hist), k)
        labels = self.gain_labels if len(self.gain_labels) == k else \
            tuple(f"gain{j}" for j in range(k))
        states = np.array([STATE_CODES.get(s.state, -1) for s in hist], dtype=np.float64)
        self.host.view.set_plot_data(t, err, force, gains, labels, states)
        self.host.view.show_cursor(frame.t_s)


def main(argv: list[str]) -> int:
    """The child of :class:`stewart.view.live.LiveView`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(int(argv[0]))
    block = SnapshotBlock(int(argv[1]))
    cfg = conn.recv()
    # before any thread starts: viser's and ours inherit it (docs/operator-view.md,
    # "Scheduling")
    scheduling = give_way(int(cfg["nice"]))
    link = _Link(conn)
    try:
        host = LiveHost(cfg, block, link)
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises
        link.send("failed", None, (type(exc).__name__, str(exc)))
        return 1
    link.send("ready", host.view.port, scheduling)
    try:
        while True:
            try:
                kind, client, detail = conn.recv()
            except (EOFError, OSError):
                break  # the parent is gone
            if kind == "stop":
                break
            host.on_message(kind, client, detail)
    finally:
        host.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
