"""The operator's view on viser: replay of a saved run, and the live session's view
(docs/operator-view.md).

A :class:`ViewServer` serves one page (127.0.0.1 by default — viser's own
default is every interface; a non-local bind needs ``allow_remote`` and
prints a warning; viser's public share tunnel is never opened): the 3D scene
(:mod:`stewart.view.scene`), a state banner, the supervisor's event log and
four linked plots (leg error, applied forces, controller gains, supervisor
state) with a cursor at the shown time.  :class:`ReplayView` adds the time
slider with play/pause/speed; :mod:`stewart.view.live` feeds the same view
from a running loop and adds the e-stop and the operator's control.
"""

from __future__ import annotations

import html
import ipaddress
import math
import sys
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._types import Array
from ..errors import InputError
from .scene import geometry_for

if TYPE_CHECKING:
    from ..design import PlatformDesign
    from .runlog import RunLog

__all__ = ["ViewServer", "ReplayView", "STATE_CODES", "check_bind", "state_series",
           "banner_html", "PLOT_POINTS", "decimate", "events_html", "view_url"]

#: The supervisor's states as the numbers the state plot shows.
STATE_CODES: dict[str, int] = {"UNSUPERVISED": -1, "DISARMED": 0, "ARMED": 1, "RUNNING": 2,
                               "HOLD": 3, "SAFE_STOP": 4, "FAULT": 5}
_BANNER_COLOURS = {"RUNNING": "#2b8a3e", "ARMED": "#1971c2", "DISARMED": "#495057",
                   "HOLD": "#e67700", "SAFE_STOP": "#c92a2a", "FAULT": "#862e9c",
                   "UNSUPERVISED": "#495057"}
#: Samples per plotted curve (a plot is for people: decimated)
PLOT_POINTS = 250
_LEG_COLOURS = ("#e03131", "#2f9e44", "#1971c2", "#f08c00", "#9c36b5", "#0c8599")
_CURSOR = "#212529"


def _is_local(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_bind(host: str, allow_remote: bool) -> None:
    """Refuse a non-loopback ``host`` unless ``allow_remote``; warn when allowed
    (the page has an e-stop and, with the token, re-arm: anyone who can reach
    the port sees it)."""
    if _is_local(host):
        return
    if not allow_remote:
        raise InputError(f"--host {host} is not a loopback address: the view would be "
                         "reachable from other machines; pass --allow-remote to do that "
                         "on purpose (or use 127.0.0.1, the default)")
    print(f"warning: the view listens on {host}, reachable from other machines; anyone "
          "who reaches it can press the e-stop (control needs the token)", file=sys.stderr)


def view_url(host: str, port: int) -> str:
    """The page's address on ``host``:``port``."""
    name = f"[{host}]" if ":" in host else host
    return f"http://{name}:{port}/"


def banner_html(state: str, t_s: float, extra: str = "") -> str:
    """The state banner (a coloured bar; the state's name is its text)."""
    colour = _BANNER_COLOURS.get(state, "#495057")
    tail = f" · {html.escape(extra)}" if extra else ""
    return (f'<div id="stewart-banner" data-state="{html.escape(state)}" '
            f'style="background:{colour};color:white;padding:6px 10px;border-radius:4px;'
            f'font-weight:700;font-size:15px">{html.escape(state)}'
            f'<span style="font-weight:400"> · t = {t_s:.3f} s{tail}</span></div>')


def state_series(time_s: Array, events: Sequence[dict[str, Any]], *,
                 supervised: bool = True) -> Array:
    """The supervisor state code (:data:`STATE_CODES`) at each time [s], from the
    events' transitions (DISARMED before the first)."""
    codes = np.full(len(time_s), STATE_CODES["DISARMED" if supervised else "UNSUPERVISED"],
                    dtype=np.float64)
    for ev in events:
        to = str(ev.get("to_state", ""))
        if ev.get("from_state") == to or to not in STATE_CODES:
            continue
        try:
            t = float(ev.get("time_s", 0.0))
        except (TypeError, ValueError):
            continue
        codes[np.asarray(time_s) >= t] = STATE_CODES[to]
    return codes


def events_html(events: Sequence[dict[str, Any]], *, newest: int = 12) -> str:
    """The event log (newest first, at most ``newest`` lines)."""
    rows = []
    for ev in list(events)[-newest:][::-1]:
        a, b = ev.get("from_state"), ev.get("to_state")
        arrow = f"{a} → {b}" if a != b else f"{b}"
        try:
            t = f"{float(ev.get('time_s', 0.0)):8.3f} s"
        except (TypeError, ValueError):
            t = str(ev.get("time_s"))
        rows.append(f"{t}  {arrow}  {ev.get('reason')}: {ev.get('message')}")
    body = html.escape("\n".join(rows)) if rows else "(no events yet)"
    return ('<pre id="stewart-events" style="font-size:11px;white-space:pre-wrap;'
            f'max-height:180px;overflow:auto;margin:0">{body}</pre>')


class _Plot:
    """One uPlot chart: curves over time plus a vertical cursor line (the cursor
    is three extra samples at the cursor time, where the curves get their
    interpolated values and the cursor series goes up and down)."""

    def __init__(self, gui: Any, folder: Any, title: str, labels: Sequence[str],
                 colours: Sequence[str], unit: str) -> None:
        self.gui = gui
        self.folder = folder
        self.title = title
        self.labels = list(labels)
        self.colours = list(colours)
        self.unit = unit
        self.x = np.zeros(2)
        self.y = np.zeros((2, max(len(self.labels), 1)))
        self.handle: Any = None

    def set_data(self, x: Array, y: Array) -> None:
        """The curves: x (n,) [s], y (n, k)."""
        if x.size < 2:
            x = np.array([0.0, 1e-3]) if x.size == 0 else np.array([x[0], x[0] + 1e-3])
            y = np.zeros((2, self.y.shape[1])) if y.size == 0 else np.vstack([y[:1], y[:1]])
        self.x = np.asarray(x, dtype=np.float64)
        self.y = np.asarray(y, dtype=np.float64).reshape(self.x.size, -1)

    def _payload(self, cursor_t: float) -> tuple[Array, ...]:
        x, y = self.x, self.y
        tc = float(min(max(cursor_t, x[0]), x[-1]))
        j = int(np.searchsorted(x, tc))
        yc = np.array([np.interp(tc, x, y[:, k]) for k in range(y.shape[1])])
        xs = np.concatenate([x[:j], [tc, tc, tc], x[j:]])
        ys = np.vstack([y[:j], yc, yc, yc, y[j:]])
        finite = y[np.isfinite(y)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        if hi - lo < 1e-12:
            lo, hi = lo - 0.5, hi + 0.5
        # uPlot's autoscale breaks on NaN: the cursor runs along the bottom of
        # the range and up and down at the cursor time (three samples at tc)
        cursor = np.full(xs.size, lo)
        cursor[j + 1] = hi
        return (xs, *[ys[:, k] for k in range(ys.shape[1])], cursor)

    def show(self, cursor_t: float) -> None:
        data = self._payload(cursor_t)
        if self.handle is None:
            from viser import uplot

            series: list[uplot.Series] = [{"label": "t [s]"}]
            for k, label in enumerate(self.labels):
                series.append({"label": label, "stroke": self.colours[k % len(self.colours)],
                               "width": 1.25, "points": {"show": False}})
            series.append({"label": "cursor", "stroke": _CURSOR, "width": 1.5,
                           "points": {"show": False}})
            with self.folder:
                self.handle = self.gui.add_uplot(
                    data, tuple(series), title=f"{self.title} [{self.unit}]", aspect=2.0,
                    legend={"show": False}, scales={"x": {"time": False}},
                    axes=({"label": "t [s]"}, {}))
        else:
            self.handle.data = data


def decimate(n: int, points: int = PLOT_POINTS) -> np.ndarray:
    if n <= points:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, points).round().astype(int))


def _gain_curves(gains: Array, labels: Sequence[str]) -> tuple[Array, list[str]]:
    """The gains to plot: each column if ≤ 6, else the mean over legs of each kind."""
    if gains.shape[1] <= 6:
        return gains, list(labels)
    kinds: dict[str, list[int]] = {}
    for j, name in enumerate(labels):
        parts = name.split("_", 1)
        kinds.setdefault(parts[1] if len(parts) > 1 else name, []).append(j)
    names = list(kinds)
    return (np.column_stack([gains[:, kinds[k]].mean(axis=1) for k in names]),
            [f"mean {k}" for k in names])


class ViewServer:
    """The page: scene, banner, event log and plots (see the module doc).

    ``port`` 0 picks a free port; :attr:`url` is where to open it.
    """

    def __init__(self, design: PlatformDesign, *, host: str = "127.0.0.1", port: int = 8080,
                 allow_remote: bool = False, title: str = "stewart",
                 metadata: dict[str, Any] | None = None, gain_labels: Sequence[str] = (),
                 subtitle: str = "") -> None:
        check_bind(host, allow_remote)
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise InputError(f"port {port!r} must be an integer within 0-65535")
        import viser

        self.design = design
        self.server = server = viser.ViserServer(host=host, port=port, verbose=False,
                                                 label=title)
        self.host = host
        self.port = server.get_port()
        server.gui.configure_theme(control_width="large", show_share_button=False,
                                   show_logo=False, dark_mode=False)
        # the panel docked beside the canvas (not over it): the canvas is the 3D view alone
        server.gui.main_panel.dock_right()
        server.scene.set_up_direction("+z")
        # no environment map and no shadows: the page must render at a useful
        # rate with software WebGL (docs/operator-view.md, "performance")
        server.scene.configure_environment_map(None)
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        cam = server.initial_camera
        cam.position = (0.55, -0.75, 0.55)
        cam.look_at = (0.0, 0.0, 0.15)
        self.lock = threading.RLock()
        self.geometry = geometry_for(design, metadata)
        self.geometry.draw(server.scene)
        gui = server.gui
        if subtitle:
            gui.add_markdown(subtitle)
        self.banner = gui.add_html(banner_html("DISARMED", 0.0))
        self.controls = gui.add_folder("controls")
        self.show_robot = gui.add_checkbox("show platform", True,
                                           hint="hide the platform, legs and ghost")

        @self.show_robot.on_update
        def _(_: Any) -> None:
            with self.lock:
                self.geometry.set_robot_visible(bool(self.show_robot.value))

        with gui.add_folder("plots", expand_by_default=False) as folder:
            self.plots = {
                "error": _Plot(gui, folder, "leg error", [f"leg{i}" for i in range(6)],
                               _LEG_COLOURS, "mm"),
                "force": _Plot(gui, folder, "applied force", [f"leg{i}" for i in range(6)],
                               _LEG_COLOURS, "N"),
                "gains": _Plot(gui, folder, "controller gains", list(gain_labels) or ["none"],
                               _LEG_COLOURS, "units of the labels"),
                "state": _Plot(gui, folder, "supervisor state", ["state"], ("#495057",),
                               "0 DISARMED … 2 RUNNING, 3 HOLD, 4 SAFE_STOP, 5 FAULT"),
            }
        with gui.add_folder("events"):
            self.events = gui.add_html(events_html([]))
        self.frames = 0

    @property
    def url(self) -> str:
        """Where the page is served."""
        return view_url(self.host, self.port)

    def show_frame(self, pose: Array, pose_desired: Array, forces: Array) -> None:
        """Move the scene to one tick (batched into one websocket flush)."""
        with self.lock, self.server.atomic():
            self.geometry.show(pose, pose_desired, forces)
        self.frames += 1

    def set_plot_data(self, time_s: Array, errors_m: Array, forces_n: Array, gains: Array,
                      gain_labels: Sequence[str], states: Array) -> None:
        """The curves of the four plots (SI in; mm shown for the errors)."""
        g, names = _gain_curves(gains, gain_labels) if gains.size else \
            (np.zeros((time_s.size, 1)), ["none"])
        self.plots["gains"].labels = names
        self.plots["error"].set_data(time_s, errors_m * 1e3)
        self.plots["force"].set_data(time_s, forces_n)
        self.plots["gains"].set_data(time_s, g)
        self.plots["state"].set_data(time_s, states.reshape(-1, 1))

    def show_cursor(self, t_s: float) -> None:
        """Redraw the plots with the cursor at ``t_s`` [s]."""
        with self.lock:
            for plot in self.plots.values():
                plot.show(t_s)

    def close(self) -> None:
        """Stop serving."""
        self.server.stop()


#: the plots' cursor is redrawn at most this often [s] (each redraw resends
#: four charts' curves, the page's heaviest update)
_CURSOR_PERIOD_S = 0.5
_SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")


class ReplayView:
    """A saved run in the view: a time slider, play/pause and speed.

    The player advances the slider on the wall clock × speed at up to
    ``fps`` frames per second; the plots' cursor follows at ≤ 5 Hz (each
    redraw resends the curves), the last position always drawn.
    """

    def __init__(self, log: RunLog, design: PlatformDesign, *, host: str = "127.0.0.1",
                 port: int = 8080, allow_remote: bool = False, fps: float = 30.0) -> None:
        md = log.metadata
        subtitle = (f"**{html.escape(str(md.get('controller', '?')))}** on "
                    f"{html.escape(str(md.get('plant', '?')))} · "
                    f"{log.n} ticks logged · `{html.escape(log.source)}`")
        self.view = view = ViewServer(design, host=host, port=port, allow_remote=allow_remote,
                                      title="stewart view", metadata=md,
                                      gain_labels=log.gain_labels, subtitle=subtitle)
        self.log = log
        if log.n == 0:
            raise InputError(f"{log.source} has no logged ticks; nothing to replay")
        self.fps = float(fps)
        t = log.time
        self.states = state_series(t, log.events, supervised=bool(md.get("supervised", True)))
        idx = decimate(log.n)
        view.set_plot_data(t[idx], log.leg_errors[idx], log.forces_applied[idx],
                           log.gains[idx], log.gain_labels, self.states[idx])
        dt = float(np.median(np.diff(t))) if log.n > 1 else 1e-3
        gui = view.server.gui
        with view.controls:
            self.slider = gui.add_slider("time [s]", min=float(t[0]), max=float(t[-1]),
                                         step=max(dt, 1e-4), initial_value=float(t[0]))
            self.play = gui.add_button("play", icon=None)
            self.speed = gui.add_dropdown("speed", _SPEEDS, initial_value="1")
        self.playing = False
        self._last_cursor = 0.0
        self._cursor_pending = True
        self._cursor_at = float(t[0])
        self._event_times = np.array([float(e.get("time_s", 0.0)) for e in log.events])
        order = np.argsort(self._event_times, kind="stable")
        self._event_times = self._event_times[order]
        self.log_events = [log.events[i] for i in order]
        self._shown_events = -1
        self._banner_state = ""
        self._banner_at = 0.0
        self._stop = threading.Event()

        @self.slider.on_update
        def _(_: Any) -> None:
            self.show_time(float(self.slider.value))

        @self.play.on_click
        def _(_: Any) -> None:
            self.toggle()

        self.show_time(float(t[0]))
        view.show_cursor(float(t[0]))
        self._thread = threading.Thread(target=self._player, name="stewart-view-player",
                                        daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return self.view.url

    def index_at(self, t_s: float) -> int:
        """The logged tick shown at ``t_s`` [s] (the last at or before it)."""
        k = int(np.searchsorted(self.log.time, t_s, side="right")) - 1
        return min(max(k, 0), self.log.n - 1)

    def show_time(self, t_s: float) -> None:
        """Show the run at ``t_s`` [s]: scene, banner, events so far, cursor."""
        log = self.log
        k = self.index_at(t_s)
        view = self.view
        view.show_frame(log.pose[k], log.pose_desired[k], log.forces_applied[k])
        code = int(self.states[k])
        state = next((s for s, c in STATE_CODES.items() if c == code), "?")
        peak = float(np.max(np.abs(log.forces_applied[k])))
        now = time.perf_counter()
        # the banner's text changes every frame: redrawn at most at 5 Hz (a
        # state change at once), a page re-render less per frame
        if state != self._banner_state or now - self._banner_at >= 0.2:
            self._banner_state, self._banner_at = state, now
            view.banner.content = banner_html(state, float(log.time[k]),
                                              f"peak |force| {peak:.1f} N")
        tk = float(log.time[k])
        n_events = int(np.searchsorted(self._event_times, tk + 1e-12, side="right"))
        if n_events != self._shown_events:
            self._shown_events = n_events
            view.events.content = events_html(self.log_events[:n_events])
        # the plots' cursor follows at most every 0.5 s (each redraw resends the
        # curves); the player thread draws the last one when the slider rests
        self._cursor_at = tk
        now = time.perf_counter()
        if now - self._last_cursor >= _CURSOR_PERIOD_S:
            self._last_cursor = now
            view.show_cursor(tk)
            self._cursor_pending = False
        else:
            self._cursor_pending = True

    def toggle(self) -> None:
        """Play or pause (from the end, play starts again at the beginning)."""
        self.playing = not self.playing
        if self.playing and float(self.slider.value) >= float(self.log.time[-1]):
            self.slider.value = float(self.log.time[0])  # type: ignore[misc]
        self.play.label = "pause" if self.playing else "play"

    def _player(self) -> None:
        last = time.perf_counter()
        period = 1.0 / self.fps
        while not self._stop.wait(period):
            now = time.perf_counter()
            step, last = now - last, now
            if self._cursor_pending and now - self._last_cursor >= _CURSOR_PERIOD_S:
                self._cursor_pending = False
                self._last_cursor = now
                self.view.show_cursor(self._cursor_at)
            if not self.playing:
                continue
            speed = float(self.speed.value)
            t = float(self.slider.value) + step * speed
            t_end = float(self.log.time[-1])
            if t >= t_end:
                t = t_end
                self.playing = False
                self.play.label = "play"
            self.slider.value = t  # type: ignore[misc]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.view.close()


def finite_or(value: float, default: float) -> float:
    """``value`` if finite, else ``default``."""
    return value if math.isfinite(value) else default
