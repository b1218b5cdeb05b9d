"""The live view of a running loop: snapshots in, frames out, the browser's e-stop
and the operator's control (docs/operator-view.md, docs/safety.md).

* :class:`LiveTap` is the loop's observer (:class:`stewart.loop.Observer`):
  per tick it keeps a reference to the tick's immutable
  :class:`~stewart.loop.TickSnapshot` (and every 10th in a bounded history) —
  well inside the 20 µs budget; it never copies, waits or locks.
* :class:`LiveView` publishes from its own thread at ``publish_hz`` (≥ 30):
  the newest snapshot only (frames in between are dropped), the state
  banner, the supervisor's new events, and the plots (last 10 s, 250 points) at 1 Hz.
  The control loop never waits for it or for a browser.
* The **E-STOP** button (every page) calls the session's own e-stop — the
  same call as the console's ``e`` (:meth:`stewart.teleop.Operator.estop`,
  i.e. ``Supervisor.estop``) — with the page named as the source.
* Control (re-arm, resume after a lost page) needs the session's token,
  printed on the console and typed into the page; one page holds control,
  the others watch (and can e-stop).
* Heartbeat watchdog: the page that holds control answers a round trip every
  :data:`HEARTBEAT_PERIOD_S`; no answer for :data:`HEARTBEAT_TIMEOUT_S`, or
  its connection closed, and it is lost: during motion the supervisor goes to
  HOLD (:meth:`stewart.safety.Supervisor.hold`; its hold timeout then stops
  the platform unless a page takes control again).  A session that no page
  has taken control of is not lost.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import secrets
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from .app import STATE_CODES, ViewServer, _decimate, banner_html, events_html

if TYPE_CHECKING:
    from ..design import PlatformDesign
    from ..loop import TickSnapshot
    from ..teleop import TeleopHooks, TeleopSession

_log = logging.getLogger(__name__)

__all__ = ["LiveTap", "LiveView", "HEARTBEAT_PERIOD_S", "HEARTBEAT_TIMEOUT_S",
           "PUBLISH_HZ", "teleop_hooks", "ControlEvent"]

#: The page holding control is asked for a heartbeat at least this often [s].
HEARTBEAT_PERIOD_S = 0.5
#: No heartbeat answered for this long: the page is lost [s] (docs/safety.md).
#: A closed page is lost at once (its connection closes); this covers a page
#: that hangs or a network that goes silent.  3 s: a niced headless browser
#: rendering with software WebGL on this shared 2-core machine (load ≈ 8)
#: took 0.04–2.1 s to answer a round trip (docs/operator-view.md).
HEARTBEAT_TIMEOUT_S = 3.0
#: Frames per second the view publishes (the newest snapshot each time).
PUBLISH_HZ = 30.0
#: Every n-th tick goes into the plots' history; its length [entries].
_HISTORY_EVERY = 10
#: a page that has not answered a round trip for this long lags: one frame per
#: this period until it answers again [s]
_LAG_S = 1.0
_HISTORY_LEN = 1000


class LiveTap:
    """The loop observer of the live view (see the module doc)."""

    def __init__(self) -> None:
        self.latest: TickSnapshot | None = None
        self.ticks = 0
        self.history: collections.deque[TickSnapshot] = collections.deque(maxlen=_HISTORY_LEN)
        self._k = 0

    def on_tick(self, snapshot: TickSnapshot) -> None:
        # the snapshot is immutable and its arrays are the tick's own
        # (stewart.loop.TickSnapshot): a reference is a copy
        self.latest = snapshot
        self.ticks += 1
        self._k += 1
        if self._k >= _HISTORY_EVERY:
            self._k = 0
            self.history.append(snapshot)


@dataclass(frozen=True)
class ControlEvent:
    """What the page did (kept for the tests and the session's report):
    ``perf_s`` is ``time.perf_counter()`` when the server handled it."""

    perf_s: float
    client: int | None
    action: str
    detail: str = ""


@dataclass
class _Session:
    supervisor: Any
    estop: Callable[[str], None]
    arm: Callable[[str], None] | None


@dataclass
class _ClientPanel:
    token: Any
    take: Any
    rearm: Any
    release: Any
    status: Any
    extra: list[Any] = field(default_factory=list)


class LiveView:
    """The view of a running loop (see the module doc).

    ``token`` None draws a fresh one (:attr:`token`); :meth:`attach` binds the
    session's supervisor and operator actions while it runs;
    ``heartbeat_timeout_s``: how long the page holding control may not answer
    before it is lost (a closed connection is lost at once).
    """

    def __init__(self, design: PlatformDesign, *, host: str = "127.0.0.1", port: int = 8080,
                 allow_remote: bool = False, title: str = "stewart live",
                 publish_hz: float = PUBLISH_HZ, token: str | None = None,
                 gain_labels: tuple[str, ...] = (),
                 heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S) -> None:
        self.view = view = ViewServer(design, host=host, port=port, allow_remote=allow_remote,
                                      title=title, gain_labels=gain_labels,
                                      subtitle="**live session** · E-STOP works from every "
                                               "page; control needs the console's token")
        self.tap = LiveTap()
        self.token = token if token is not None else secrets.token_hex(4)
        self.publish_hz = float(publish_hz)
        self.heartbeat_timeout_s = float(heartbeat_timeout_s)
        self.actions: list[ControlEvent] = []
        self.holder: int | None = None
        self._heartbeat_at = 0.0
        self._answered_at: dict[int, float] = {}
        self._lag_frame_at = 0.0
        self._session: _Session | None = None
        self._panels: dict[int, _ClientPanel] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self.published = 0
        #: errors of the publisher (logged; it restarts)
        self.errors: list[str] = []
        self._gain_labels = gain_labels
        server = view.server
        with view.controls:
            self.estop_button = server.gui.add_button(
                "E-STOP", color="red", hint="software e-stop: SAFE_STOP, latched (every page)")

        # A coroutine handler: viser awaits it on its own event loop as soon as
        # the click's message is decoded, where a plain function would wait for
        # a worker of its thread pool (one more thread hand-off, each one a GIL
        # acquisition behind the control loop).  Supervisor.estop only takes
        # the supervisor's short lock, so calling it here never stalls the
        # server (docs/operator-view.md, "E-STOP latency").
        @self.estop_button.on_click
        async def _(event: Any) -> None:
            self.estop(getattr(event, "client_id", None))

        server.on_client_connect(self._connected)
        server.on_client_disconnect(self._disconnected)
        self._publisher = threading.Thread(target=self._publish, name="stewart-view-publish",
                                           daemon=True)
        self._watchdog = threading.Thread(target=self._watch, name="stewart-view-watchdog",
                                          daemon=True)
        self._publisher.start()
        self._watchdog.start()

    @property
    def url(self) -> str:
        return self.view.url

    # ------------------------------------------------------------ session

    @contextlib.contextmanager
    def attach(self, supervisor: Any, *, estop: Callable[[str], None],
               arm: Callable[[str], None] | None = None) -> Iterator[None]:
        """Bind a running session: its supervisor (state, events, hold), its
        e-stop (``estop(source)``) and re-arm (``arm(source)``; None: not offered)."""
        with self._lock:
            self._session = _Session(supervisor, estop, arm)
        try:
            yield
        finally:
            with self._lock:
                self._session = None

    def _record(self, client: int | None, action: str, detail: str = "") -> ControlEvent:
        ev = ControlEvent(time.perf_counter(), client, action, detail)
        self.actions.append(ev)
        return ev

    def estop(self, client: int | None) -> None:
        """The E-STOP button (any page, no token)."""
        source = f"browser page, client {client}" if client is not None else "browser page"
        session = self._session
        if session is not None:
            session.estop(source)  # first: the stop, then the bookkeeping
        self._record(client, "estop")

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
            self._record(cid, "take-refused", "wrong token")
            self._set_panel(cid, "**wrong token** · watching", False)
            return
        with self._lock:
            holder = self.holder
            if holder is not None and holder != cid and holder in self._panels:
                self._record(cid, "take-refused", f"client {holder} holds control")
                self._set_panel(cid, f"client {holder} holds control · watching", False)
                return
            self.holder = cid
            self._heartbeat_at = time.perf_counter()
        self._record(cid, "take")
        self._set_panel(cid, f"**you hold control** (client {cid})", True)
        session = self._session
        if session is not None:
            session.supervisor.resume_control(f"control taken by the browser page, client {cid}")

    def _release(self, cid: int) -> None:
        with self._lock:
            if self.holder != cid:
                return
            self.holder = None
        self._record(cid, "release")
        self._set_panel(cid, "watching · control released", False)

    def _rearm(self, cid: int) -> None:
        session = self._session
        if self.holder != cid:
            self._record(cid, "rearm-refused", "does not hold control")
            return
        if session is None or session.arm is None:
            self._set_panel(cid, "**re-arm is not offered** by this session (a trajectory "
                                 "run needs a new start)", True)
            self._record(cid, "rearm-refused", "not offered")
            return
        self._record(cid, "rearm")
        session.arm(f"browser page, client {cid}")

    def _disconnected(self, client: Any) -> None:
        cid = int(client.client_id)
        with self._lock:
            self._panels.pop(cid, None)
        self._answered_at.pop(cid, None)
        if self.holder == cid:
            self._lost(cid, "its connection closed")

    def _lost(self, cid: int, why: str) -> None:
        with self._lock:
            if self.holder != cid:
                return
            self.holder = None
        self._record(cid, "lost", why)
        session = self._session
        if session is not None:
            session.supervisor.hold(f"the browser page holding control (client {cid}) is "
                                    f"lost: {why}; holding the last valid pose")

    def _watch(self) -> None:
        """Round trips to every page (the heartbeat, and the publisher's
        measure of a lagging page); the page holding control is lost once its
        connection closed or no answer came back for ``heartbeat_timeout_s``."""
        while not self._stop.wait(HEARTBEAT_PERIOD_S):
            for page, client in list(self.view.server.get_clients().items()):
                self._answered_at.setdefault(page, time.perf_counter())
                with contextlib.suppress(TimeoutError, RuntimeError):
                    client.local_storage.get_item("stewart-heartbeat",
                                                  timeout=HEARTBEAT_PERIOD_S * 4)
                    self._answered_at[page] = time.perf_counter()
                    if self.holder == page:
                        self._heartbeat_at = self._answered_at[page]
            holder = self.holder
            if holder is None:
                continue
            cid = holder
            if self.view.server.get_clients().get(cid) is None:
                self._lost(cid, "it is no longer connected")
                continue
            timeout = self.heartbeat_timeout_s
            if time.perf_counter() - self._heartbeat_at >= timeout:
                self._lost(cid, f"no heartbeat for {timeout * 1e3:.0f} ms")

    # ------------------------------------------------------------ publishing

    def _publish(self) -> None:
        """The publisher thread: one failing frame is logged, never the end of the view."""
        while not self._stop.is_set():
            try:
                self._publish_loop()
            except Exception as exc:  # noqa: BLE001 - the view must outlive a bad frame
                _log.exception("the live view's publisher failed; restarting it")
                self.errors.append(f"{type(exc).__name__}: {exc}")
                self._stop.wait(0.1)

    def _publish_loop(self) -> None:
        period = 1.0 / self.publish_hz
        view = self.view
        last: Any = None
        shown_events = -1
        next_plot = 0.0
        next_frame = time.perf_counter()
        while not self._stop.is_set():
            next_frame += period
            delay = next_frame - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_frame = time.perf_counter()  # late: drop, never catch up
            snap = self.tap.latest
            session = self._session
            if self._pages_lag():
                continue  # a page has not answered lately: drop this frame
            if snap is not None and snap is not last:
                last = snap
                view.show_frame(snap.pose, snap.pose_desired, snap.forces_applied)
                self.published += 1
                view.banner.content = banner_html(snap.state, snap.t_s,
                                                  f"holder: client {self.holder}"
                                                  if self.holder is not None else
                                                  "no page holds control")
            if session is not None:
                events = session.supervisor.events
                n = len(events)
                if n != shown_events:
                    shown_events = n
                    view.events.content = events_html([e.to_dict() for e in events[-12:]])
            now = time.perf_counter()
            if now >= next_plot and len(self.tap.history) >= 2:
                next_plot = now + 1.0
                self._plots(snap)

    def _pages_lag(self) -> bool:
        """True while a connected page has not answered a round trip for
        _LAG_S: the publisher then sends at most one frame per _LAG_S, so a
        page slower than the publisher gets fewer frames, not an ever longer
        queue of stale ones (measured without this: 5 s behind)."""
        now = time.perf_counter()
        answered = dict(self._answered_at)
        lagging = any(now - answered.get(cid, now) > _LAG_S
                      for cid in list(self.view.server.get_clients()))
        if not lagging:
            return False
        if now - self._lag_frame_at >= _LAG_S:
            self._lag_frame_at = now
            return False
        return True

    def _plots(self, snap: Any) -> None:
        full = list(self.tap.history)
        # decimated like the replay's curves: each update resends four charts
        hist = [full[i] for i in _decimate(len(full))]
        t = np.array([s.t_s for s in hist])
        err = np.array([s.leg_lengths - s.leg_lengths_desired for s in hist])
        force = np.array([s.forces_applied for s in hist])
        g0 = hist[-1].gains
        gains = np.array([np.ravel(s.gains) if s.gains is not None else np.zeros(0)
                          for s in hist]) if g0 is not None else np.zeros((len(hist), 0))
        labels = self._gain_labels if len(self._gain_labels) == gains.shape[1] else \
            tuple(f"gain{j}" for j in range(gains.shape[1]))
        states = np.array([STATE_CODES.get(s.state, -1) for s in hist], dtype=np.float64)
        self.view.set_plot_data(t, err, force, gains, labels, states)
        self.view.show_cursor(float(snap.t_s) if snap is not None else float(t[-1]))

    def close(self) -> None:
        """Stop publishing and serving."""
        self._stop.set()
        self._publisher.join(timeout=2.0)
        self._watchdog.join(timeout=2.0)
        self.view.close()


def teleop_hooks(view: LiveView, hooks: TeleopHooks) -> TeleopHooks:
    """``hooks`` with the live view: its observer in the loop and, while the
    session runs, the session's supervisor and operator bound to the page."""
    inner = hooks.running

    @contextlib.contextmanager
    def running(session: TeleopSession) -> Iterator[None]:
        with contextlib.ExitStack() as stack:
            if inner is not None:
                stack.enter_context(inner(session))
            stack.enter_context(view.attach(session.supervisor, estop=session.operator.estop,
                                            arm=session.operator.arm))
            yield

    return replace(hooks, running=running, observers=(*hooks.observers, view.tap))
