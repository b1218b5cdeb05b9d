"""The live view of a running loop: the loop's side (docs/operator-view.md,
"Two processes"; docs/safety.md).

The viser server, the pages' control and the publisher run in a child
process (:mod:`stewart.view.host`, niced): in the loop's own process their
threads took the interpreter lock from the control thread and the loop lost
real time with a page open (docs/performance.md, "the operator's view, third
round").  This process keeps only

* :class:`LiveTap`, the loop's observer (:class:`stewart.loop.Observer`):
  per tick it writes the tick into the shared
  :class:`~stewart.view.shared.SnapshotBlock` (seqlock: no lock, no wait, a
  few µs of the 20 µs budget) and keeps a reference to the snapshot;
* one thread blocked in a read of the child's socket (a blocking read
  releases the lock) that carries out what the pages ask for: **E-STOP** —
  the session's own e-stop, the same call as the console's ``e``
  (:meth:`stewart.teleop.Operator.estop`, i.e. ``Supervisor.estop``), the
  page named as the source; re-arm (the token is checked in the child);
  taking control (``Supervisor.resume_control``); a lost page
  (``Supervisor.hold``, reason ``control-lost``); and the supervisor's new
  events, sent when the child asks (it sees their count in the block).

The child is reaped on every exit path (:meth:`LiveView.close`; it also
ends by itself when this process dies: its socket closes).  Its end is
never silent: it is printed, and while a page holds control it is that page
lost — the supervisor holds (docs/safety.md).  So is a child that stops
running (no liveness stamp for the heartbeat timeout).
"""

from __future__ import annotations

import contextlib
import logging
import secrets
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

from ..errors import DependencyError, InputError, StewartError
from .app import view_url
from .host import EVENTS_KEPT, HEARTBEAT_PERIOD_S
from .shared import SnapshotBlock

if TYPE_CHECKING:
    from ..design import PlatformDesign
    from ..loop import TickSnapshot
    from ..teleop import TeleopHooks, TeleopSession

_log = logging.getLogger(__name__)

__all__ = ["LiveTap", "LiveView", "HEARTBEAT_PERIOD_S", "HEARTBEAT_TIMEOUT_S", "PUBLISH_HZ",
           "VIEW_NICE", "WRITE_EVERY",
           "teleop_hooks", "ControlEvent"]

#: No heartbeat answered for this long: the page is lost [s] (docs/safety.md).
#: A closed page is lost at once (its connection closes); this covers a page
#: that hangs or a network that goes silent, and a view process that stops
#: running.  3 s: a niced headless browser rendering with software WebGL on
#: a shared 2-core machine (load ≈ 8) took 0.04–2.1 s to answer a round trip
#: (docs/operator-view.md).
HEARTBEAT_TIMEOUT_S = 3.0
#: Frames per second the view publishes (the newest tick each time).
PUBLISH_HZ = 30.0
#: The view's process runs at this niceness: below the loop, above the
#: tests' browser (``nice -n 10``), which draws what it publishes; also
#: ``SCHED_BATCH`` with a longer slice, so it never delays the loop's
#: wakeup (stewart.view.sched; docs/operator-view.md, "Scheduling").
VIEW_NICE = 5
#: The tap writes every this many ticks into the shared block (and every
#: change of state or events): 250 Hz at 1 kHz, ≥ 8 writes per frame.
WRITE_EVERY = 4
#: How long the child may take to import viser and serve [s].
START_TIMEOUT_S = 60.0
#: The command thread looks at the child's liveness stamp this often [s].
_POLL_S = 0.5


class LiveTap:
    """The loop observer of the live view (see the module doc).

    It writes every ``every``-th tick into the block, and every tick whose
    state or event count changed: the view reads it at most 30 times a
    second, so a write per tick would be 97 % overwritten unread.
    """

    def __init__(self, block: SnapshotBlock | None = None, *,
                 every: int = WRITE_EVERY) -> None:
        self.latest: TickSnapshot | None = None
        self.ticks = 0
        self.block = block
        self.every = int(every)
        #: the attached supervisor's event list (its length goes to the view)
        self.events: list[Any] | None = None
        self._k = 0
        self._state = ""
        self._n_events = -1

    def on_tick(self, snapshot: TickSnapshot) -> None:
        # the snapshot is immutable (stewart.loop.TickSnapshot): a reference
        # is a copy here; the block gets its numbers for the other process
        self.latest = snapshot
        self.ticks += 1
        block = self.block
        if block is None:
            return
        events = self.events
        n = 0 if events is None else len(events)
        self._k += 1
        if self._k >= self.every or snapshot.state != self._state or n != self._n_events:
            self._k = 0
            self._state = snapshot.state
            self._n_events = n
            block.write(snapshot, self.ticks, n)


@dataclass(frozen=True)
class ControlEvent:
    """What the page did (kept for the tests and the session's report):
    ``perf_s`` is ``time.perf_counter()`` when this process had handled it,
    ``view_perf_s`` when the view's process got it (the same system-wide
    monotonic clock; None if not stamped)."""

    perf_s: float
    client: int | None
    action: str
    detail: str = ""
    view_perf_s: float | None = None


@dataclass
class _Session:
    supervisor: Any
    estop: Callable[[str], None]
    arm: Callable[[str], None] | None


_START_ERRORS: dict[str, type[StewartError]] = {
    "InputError": InputError, "ImportError": DependencyError,
    "ModuleNotFoundError": DependencyError}


class LiveView:
    """The view of a running loop (see the module doc).

    Starts the view's process and returns once it serves (:attr:`url`).
    ``token`` None draws a fresh one (:attr:`token`); :meth:`attach` binds
    the session's supervisor and operator actions while it runs;
    ``heartbeat_timeout_s``: how long the page holding control may not answer
    before it is lost (a closed connection is lost at once); :meth:`close`
    ends the process (also a context manager).
    """

    def __init__(self, design: PlatformDesign, *, host: str = "127.0.0.1", port: int = 8080,
                 allow_remote: bool = False, title: str = "stewart live",
                 publish_hz: float = PUBLISH_HZ, token: str | None = None,
                 gain_labels: tuple[str, ...] = (),
                 heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S,
                 nice: int = VIEW_NICE) -> None:
        self.token = token if token is not None else secrets.token_hex(4)
        self.heartbeat_timeout_s = float(heartbeat_timeout_s)
        self.actions: list[ControlEvent] = []
        self.holder: int | None = None
        #: errors of the view (its publisher's, its process's end)
        self.errors: list[str] = []
        self.host = host
        self._session: _Session | None = None
        self._lock = threading.RLock()
        self._send_lock = threading.Lock()
        self._closing = False
        #: how the view's process is scheduled (stewart.view.sched.give_way)
        self.scheduling = ""
        self.block = SnapshotBlock()
        self.tap = LiveTap(self.block)
        ours, theirs = socket.socketpair()
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "stewart.view.host", str(theirs.fileno()),
                 str(self.block.fd)],
                pass_fds=(theirs.fileno(), self.block.fd), stdin=subprocess.DEVNULL)
        except BaseException:
            ours.close()
            self.block.close()
            raise
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        try:
            self.port = self._start({
                "design": design, "host": host, "port": port, "allow_remote": allow_remote,
                "title": title, "gain_labels": tuple(gain_labels), "token": self.token,
                "heartbeat_timeout_s": self.heartbeat_timeout_s,
                "publish_hz": float(publish_hz), "nice": int(nice)})
        except BaseException:
            self._closing = True
            self._reap()
            raise
        self._thread = threading.Thread(target=self._serve, name="stewart-view-commands",
                                        daemon=True)
        self._thread.start()

    def _start(self, cfg: dict[str, Any]) -> int:
        self._conn.send(cfg)
        try:
            if not self._conn.poll(START_TIMEOUT_S):
                raise StewartError(f"the live view's process did not start within "
                                   f"{START_TIMEOUT_S:.0f} s")
            kind, port, detail = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise StewartError("the live view's process ended at its start (exit code "
                               f"{self.process.poll()}); its error is printed above") from exc
        if kind != "ready":
            name, message = detail
            raise _START_ERRORS.get(name, StewartError)(message)
        self.scheduling = str(detail)
        return int(port)

    @property
    def url(self) -> str:
        return view_url(self.host, self.port)

    @property
    def pid(self) -> int:
        """The view's process."""
        return int(self.process.pid)

    @property
    def published(self) -> int:
        """Frames the view's process has published."""
        return self.block.published

    # ------------------------------------------------------------ session

    @contextlib.contextmanager
    def attach(self, supervisor: Any, *, estop: Callable[[str], None],
               arm: Callable[[str], None] | None = None) -> Iterator[None]:
        """Bind a running session: its supervisor (state, events, hold), its
        e-stop (``estop(source)``) and re-arm (``arm(source)``; None: not offered)."""
        with self._lock:
            self._session = _Session(supervisor, estop, arm)
            self.tap.events = supervisor.events
        self._send("session", arm is not None)
        try:
            yield
        finally:
            with self._lock:
                self._session = None
                self.tap.events = None
            self._send("session", None)

    def _send(self, kind: str, client: Any = None, detail: Any = "") -> None:
        with self._send_lock, contextlib.suppress(OSError, ValueError):
            self._conn.send((kind, client, detail))

    def _record(self, client: int | None, action: str, detail: str = "",
                view_perf_s: float | None = None) -> ControlEvent:
        ev = ControlEvent(time.perf_counter(), client, action, detail, view_perf_s)
        self.actions.append(ev)
        return ev

    # ------------------------------------------------------------ the child's requests

    def _serve(self) -> None:
        """The command thread: blocked in the socket's read until the child
        asks for something (or every _POLL_S, to see that it runs)."""
        conn = self._conn
        while True:
            try:
                if not conn.poll(_POLL_S):
                    self._check_alive()
                    continue
                kind, client, detail = conn.recv()
            except (EOFError, OSError):
                break
            try:
                self._handle(kind, client, detail)
            except Exception as exc:  # noqa: BLE001 - one bad request never ends the view
                _log.exception("the live view's request %r failed", kind)
                self.errors.append(f"{kind}: {type(exc).__name__}: {exc}")
        if not self._closing:
            self._ended()

    def _handle(self, kind: str, client: int | None, detail: Any) -> None:
        session = self._session
        if kind == "estop":
            source = f"browser page, client {client}" if client is not None else "browser page"
            if session is not None:
                session.estop(source)  # first: the stop, then the bookkeeping
            self._record(client, "estop", view_perf_s=float(detail))
        elif kind == "take":
            with self._lock:
                self.holder = client
            self._record(client, "take")
            if session is not None:
                session.supervisor.resume_control(
                    f"control taken by the browser page, client {client}")
        elif kind == "release":
            with self._lock:
                if self.holder == client:
                    self.holder = None
            self._record(client, "release")
        elif kind == "rearm":
            if self.holder != client or session is None or session.arm is None:
                self._record(client, "rearm-refused", "not offered or not the holder")
                return
            self._record(client, "rearm")
            session.arm(f"browser page, client {client}")
        elif kind == "lost":
            self._lost(client, str(detail))
        elif kind == "refused":
            action, _, why = str(detail).partition(": ")
            self._record(client, action, why)
        elif kind == "events?":
            self._send_events(int(client or 0), session)
        elif kind == "error":
            _log.warning("the live view's publisher: %s", detail)
            self.errors.append(str(detail))

    def _send_events(self, first: int, session: _Session | None) -> None:
        events = [] if session is None else list(session.supervisor.events)
        first = max(first, len(events) - EVENTS_KEPT)
        self._send("events", first, [e.to_dict() for e in events[first:]])

    def _lost(self, cid: int | None, why: str) -> None:
        with self._lock:
            if cid is None or self.holder != cid:
                return
            self.holder = None
        self._record(cid, "lost", why)
        session = self._session
        if session is not None:
            session.supervisor.hold(f"the browser page holding control (client {cid}) is "
                                    f"lost: {why}; holding the last valid pose")

    def _check_alive(self) -> None:
        """A view process that stopped running (no liveness stamp for the
        heartbeat timeout) cannot see its pages: the holder is lost."""
        cid = self.holder
        stamp = self.block.alive_at
        quiet = time.perf_counter() - stamp
        if cid is None or stamp <= 0.0 or quiet < self.heartbeat_timeout_s:
            return
        why = f"the live view's process has not run for {quiet * 1e3:.0f} ms"
        self._lost(cid, why)
        self._send("revoke", cid, why)

    def _ended(self) -> None:
        """The child's socket closed without close(): it crashed or was killed."""
        try:
            code = self.process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:  # its socket is gone: it cannot serve
            self.process.kill()
            code = self.process.wait(timeout=5.0)
        message = f"the live view's process ended (exit code {code})"
        self.errors.append(message)
        holder = self.holder
        print(f"stewart: {message}; the pages are gone"
              + (f" — the page holding control (client {holder}) is lost" if holder is not None
                 else "; the session goes on (the console's e-stop still works)"),
              file=sys.stderr, flush=True)
        self._lost(holder, message)

    # ------------------------------------------------------------ the end

    def _reap(self, thread: threading.Thread | None = None) -> None:
        self._send("stop")
        try:
            self.process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=5.0)
        finally:
            if thread is not None:
                thread.join(timeout=5.0)  # the child's end closed the socket: EOF
            self._conn.close()
            self.block.close()

    def close(self) -> None:
        """Stop the view's process and reap it (idempotent)."""
        if self._closing:
            return
        self._closing = True
        self.tap.block = None  # the loop may call the tap once more: it no longer writes
        self._reap(self._thread)

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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
