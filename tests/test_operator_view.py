"""The operator's view in a real browser (docs/operator-view.md): headless Debian
Chromium with software WebGL, driven by playwright.

* replay: the 3D canvas alone shows the platform (compared with the same view
  with the platform hidden); moving the time slider moves the platform;
* live (an emulated teleop session on the simulated clock, default limits):
  the E-STOP button ends in
  SAFE_STOP through the supervisor's own e-stop, the event log names the
  browser as the source, nothing moves afterwards; control needs the token;
  closing the page that holds control during motion → HOLD.

Measured figures (click → supervisor event, click → rest, frame rates, tick
lateness) are written to ``view-figures.json`` in the artifacts folder
(``$STEWART_VIEW_ARTIFACTS``, e.g. docs/images) for docs/operator-view.md;
they are reported, not asserted (speed is not a test's verdict here).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from browser_support import (
    artifacts_dir,
    browser,
    open_page,
    require_chromium,
    settled_canvas,
    wait_for,
)
from stewart import paper_design
from stewart.cli import main
from stewart.errors import InputError

FIGURES: dict[str, Any] = {}


def _save_figures(folder: Path) -> None:
    path = folder / "view-figures.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    old.update(FIGURES)
    path.write_text(json.dumps(old, indent=2) + "\n")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    require_chromium()
    out = tmp_path_factory.mktemp("view") / "run"
    assert main(["run", "--plant", "model", "--duration", "1.5", "--out", str(out),
                 "--no-progress"]) == 0
    return out


def _robot_mask(shown: np.ndarray, hidden: np.ndarray) -> np.ndarray:
    return np.abs(shown.astype(int) - hidden.astype(int)).max(axis=2) > 40


def test_replay_shows_the_platform_and_the_slider_moves_it(run_dir: Path,
                                                          tmp_path: Path) -> None:
    from stewart.view.app import ReplayView
    from stewart.view.runlog import load_run

    art = artifacts_dir(tmp_path)
    view = ReplayView(load_run(run_dir), paper_design(), port=0)
    try:
        with browser(tmp_path) as b:
            page = open_page(b, view.url)
            shown = settled_canvas(page)
            page.screenshot(path=str(art / "operator-view-replay.png"))
            box = page.get_by_text("show platform")
            box.click()  # the page's own checkbox hides the platform, legs and ghost
            wait_for(lambda: view.view.show_robot.value is False, 10, "the checkbox")
            hidden = settled_canvas(page, differs_from=shown)
            mask = _robot_mask(shown, hidden)
            h, w = mask.shape
            frac = float(mask.mean())
            assert frac > 0.01, f"the platform covers only {frac:.4f} of the canvas"
            ys, xs = np.nonzero(mask)
            # the robot is drawn in the middle of the canvas, not a panel edge
            assert 0.15 * w < xs.mean() < 0.85 * w and 0.1 * h < ys.mean() < 0.9 * h
            page.get_by_text("show platform").click()
            wait_for(lambda: view.view.show_robot.value is True, 10, "the checkbox")
            start = settled_canvas(page, differs_from=hidden)
            # the robot is back where it was: at most a few stray pixels differ
            # (WebGL's blending of the translucent ghost, antialiasing), far
            # fewer than the robot's own area (one of its six legs is several per cent of it)
            back = _robot_mask(start, shown)
            assert back.mean() < 0.02 * frac, \
                f"{back.mean():.5f} of the canvas differs after showing the robot again"
            # the page's slider: focus its thumb, End = the last logged tick
            slider = page.get_by_role("slider").first
            slider.focus()
            page.keyboard.press("End")
            t_end = float(view.log.time[-1])
            wait_for(lambda: abs(float(view.slider.value) - t_end) < 1e-9, 10,
                     "the slider at the end")
            end = settled_canvas(page, differs_from=start)
            page.screenshot(path=str(art / "operator-view-replay-end.png"))
            y0, y1 = ys.min(), ys.max() + 1
            x0, x1 = xs.min(), xs.max() + 1
            region = np.abs(end[y0:y1, x0:x1].astype(int) - start[y0:y1, x0:x1]).max(axis=2)
            moved = float((region > 40).mean())
            assert moved > 0.02, f"only {moved:.4f} of the platform's region changed"
            # scrubbing: drag the slider's thumb across its track for ~3 s
            track = page.locator(".mantine-Slider-root").first.bounding_box()
            assert track is not None
            y = track["y"] + track["height"] / 2
            page.mouse.move(track["x"] + track["width"] - 2, y)
            page.mouse.down()
            frames0 = view.view.frames
            raf0 = page.evaluate("window.__stewartFrames")
            t0 = time.perf_counter()
            for k in range(90):
                page.mouse.move(track["x"] + track["width"] * (1 - (k + 1) / 90), y)
                time.sleep(0.03)
            dt = time.perf_counter() - t0
            page.mouse.up()
            frames = view.view.frames - frames0
            FIGURES["scrub_server_frames_per_s"] = frames / dt
            FIGURES["scrub_browser_frames_per_s"] = \
                (page.evaluate("window.__stewartFrames") - raf0) / dt
            FIGURES["scrub_duration_s"] = dt
            assert frames >= 2, "dragging the slider did not move the view"
            assert float(view.slider.value) < 0.2 * t_end
    finally:
        view.close()
        _save_figures(art)


def _token_input(pg: Any) -> Any:
    # viser's label names another id than its input: the input in its row
    return pg.locator("label", has_text="token").locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]//input")


def _take_control(page: Any, view: Any) -> None:
    _token_input(page).fill(view.token)
    page.get_by_role("button", name="take control").click()
    wait_for(lambda: view.holder is not None, 10, "control taken")


def _ensure_running(page: Any, view: Any, sup: Any) -> None:
    """RUNNING after 0.3 s of loop time.  The emulated stream of the
    simulated clock passes through a pty, whose kernel delivery can lag the
    unpaced loop on this loaded machine: the supervisor then holds
    (stream-stale) and, past its hold timeout, stops — its job, not this
    test's subject.  A stop at rest before a step is re-armed from the page
    (the operator's own, token-gated action), at most 3 times, and reported."""
    from stewart.safety import SafetyState

    stopped = (SafetyState.SAFE_STOP, SafetyState.FAULT)

    def settled() -> bool:
        return sup.state is SafetyState.RUNNING or (sup.state in stopped and not sup.moving)

    for _ in range(4):
        wait_for(settled, 20, "RUNNING or stopped at rest")
        if sup.state is SafetyState.RUNNING:
            # 0.3 s of the loop, then RUNNING again (short stream-stale HOLDs
            # in between resume by themselves)
            k = view.tap.ticks
            wait_for(lambda k=k: view.tap.ticks > k + 300, 20, "0.3 s")
            wait_for(settled, 20, "RUNNING or stopped at rest")
            if sup.state is SafetyState.RUNNING:
                return
            continue
        FIGURES.setdefault("stops_rearmed", []).append(
            " | ".join(str(e) for e in sup.events[-3:]))
        n = len(sup.events)
        page.get_by_role("button", name="re-arm").click()
        wait_for(lambda n=n: any(e.reason.value == "armed" for e in sup.events[n:]), 10,
                 "re-armed")
    raise AssertionError("never RUNNING: " + " | ".join(str(e) for e in sup.events[-6:]))


@contextlib.contextmanager
def _captured(store: dict[str, Any]) -> Iterator[Any]:
    def running(session: Any) -> Any:
        store["session"] = session
        return contextlib.nullcontext()

    yield running


class _LiveSession:
    """An emulated teleop session bound to ``view``, in a thread.

    The view's paths are under test, not real time: the session runs on the
    simulated clock (docs/teleop.md, "Simulated clock": the loop's ticks
    drive the session, unpaced, so no tick is ever late on this shared
    machine) with every supervisor limit at its default and a moving
    reference (the paper's motion).  It is long enough for the page's steps
    and is ended by the test; click → event latencies are wall time."""

    def __init__(self, view: Any, on_event: Any = None) -> None:
        from stewart.teleop import TeleopConfig, TeleopHooks, run_teleop
        from stewart.view.live import teleop_hooks

        self.store: dict[str, Any] = {}
        self.result: dict[str, Any] = {}
        with _captured(self.store) as capture:
            extra = {} if on_event is None else {"on_event": on_event}
            hooks = teleop_hooks(view, TeleopHooks(running=capture, **extra))
        cfg = TeleopConfig(seconds=600.0, motion="paper", clock="simulated", log_every=10)

        def main() -> None:
            try:
                self.result["r"] = run_teleop(cfg, hooks=hooks)
            except BaseException as exc:  # noqa: BLE001 - reported by the test
                self.result["error"] = exc

        self.thread = threading.Thread(target=main, daemon=True)

    def start(self) -> Any:
        """Start it; returns the running TeleopSession."""
        self.thread.start()
        wait_for(lambda: "session" in self.store or "error" in self.result, 60, "the session")
        assert "error" not in self.result, self.result.get("error")
        return self.store["session"]

    def stop(self) -> None:
        if "session" in self.store:
            self.store["session"].request_stop()
        if self.thread.is_alive():
            self.thread.join(timeout=30)


@pytest.mark.realtime
def test_live_estop_token_and_lost_page(tmp_path: Path) -> None:
    from stewart.safety import SafetyState
    from stewart.view.live import LiveView

    art = artifacts_dir(tmp_path)
    lines: list[tuple[float, str]] = []
    view = LiveView(paper_design(), port=0)
    live = _LiveSession(view, on_event=lambda text: lines.append((time.perf_counter(), text)))
    try:
        with browser(tmp_path) as b:
            page = open_page(b, view.url)
            session = live.start()
            sup = session.supervisor
            # no page holds control yet: the session is not "lost"
            wait_for(lambda: view.tap.ticks > 1000, 30, "1 s of the loop")
            assert not any(e.reason.value == "control-lost" for e in sup.events)

            # ---- control needs the token
            _token_input(page).fill("not-the-token")
            page.get_by_role("button", name="take control").click()
            wait_for(lambda: any(a.action == "take-refused" for a in view.actions), 10,
                     "the refusal")
            assert view.holder is None
            _take_control(page, view)

            def ensure_running() -> None:
                _ensure_running(page, view, sup)

            ensure_running()
            # the frame rate the view publishes and the page renders
            # (the server's count and the clock read together: a page.evaluate
            # between them takes up to ~0.3 s on the niced page)
            f0, tf0 = page.evaluate("window.__stewartFrames"), time.perf_counter()
            p0, t0 = view.published, time.perf_counter()
            time.sleep(2.0)
            p1, t1 = view.published, time.perf_counter()
            FIGURES["live_published_frames_per_s"] = (p1 - p0) / (t1 - t0)
            f1 = page.evaluate("window.__stewartFrames")
            FIGURES["live_browser_frames_per_s"] = (f1 - f0) / (time.perf_counter() - tf0)
            page.screenshot(path=str(art / "operator-view-live.png"))

            # ---- E-STOP: the supervisor's own e-stop, the page named as its source
            ensure_running()
            n_lines = len(lines)
            state_at_click = sup.state
            t_click = time.perf_counter()
            page.get_by_role("button", name="E-STOP").click()
            wait_for(lambda: any("operator e-stop (browser page" in text
                                 for _, text in lines[n_lines:]), 5, "the e-stop event")
            t_event = next(t for t, text in lines[n_lines:]
                           if "operator e-stop (browser page" in text)
            t_rest = wait_for(lambda: not sup.moving, 5, "rest after the e-stop", 0.001)
            # the press on the page (its pointerdown, epoch ms) on the perf clock
            press_ms = page.evaluate("window.__stewartPressEpochMs")
            t_press = t_click if press_ms is None else \
                press_ms / 1e3 - (time.time() - time.perf_counter())
            estop_action = next(a for a in view.actions if a.action == "estop")
            t_handler = estop_action.perf_s
            FIGURES["estop_state_at_click"] = state_at_click.value
            FIGURES["estop_press_to_event_ms"] = (t_event - t_press) * 1e3
            FIGURES["estop_press_to_rest_ms"] = (t_rest - t_press) * 1e3
            FIGURES["estop_press_to_handler_done_ms"] = (t_handler - t_press) * 1e3
            # the view's process got the click → the loop's process had stopped
            FIGURES["estop_press_to_view_process_ms"] = \
                (estop_action.view_perf_s - t_press) * 1e3
            FIGURES["estop_view_process_to_handler_done_ms"] = \
                (t_handler - estop_action.view_perf_s) * 1e3
            FIGURES["estop_playwright_click_call_to_press_ms"] = (t_press - t_click) * 1e3
            FIGURES["estop_playwright_click_call_to_event_ms"] = (t_event - t_click) * 1e3
            assert sup.state in (SafetyState.SAFE_STOP, SafetyState.FAULT)
            estops = [e for e in sup.events if e.reason.value == "e-stop"]
            assert estops and "browser page, client" in estops[-1].message
            # the stop itself on the session's (loop) clock: e-stop → at rest
            k_stop = sup.events.index(estops[-1])
            rest_ev = next((e for e in sup.events[k_stop:] if e.reason.value == "stopped"),
                           None)
            FIGURES["estop_event_to_rest_loop_ms"] = None if rest_ev is None else \
                (rest_ev.time - estops[-1].time) * 1e3
            banner = page.locator("#stewart-banner").inner_text()
            FIGURES["page_banner_at_estop_event"] = banner
            FIGURES["loop_t_at_estop_event_s"] = float(view.tap.latest.t_s)
            def page_log() -> str:
                text = " ".join(page.locator("#stewart-events").inner_text().split())
                FIGURES["page_event_log_last_seen"] = text[:300]
                return text

            t_log = wait_for(lambda: "operator e-stop (browser page" in page_log(), 30,
                             "the event in the page's log")
            FIGURES["estop_click_to_page_log_ms"] = (t_log - t_click) * 1e3
            # nothing moves: after 0.5 s of the loop's clock for the plant to
            # settle from the stop (the e-stop lands mid-motion at up to
            # ≈ 0.5 rad of roll), over the next 0.5 s of the loop and of the wall
            k = view.tap.ticks
            wait_for(lambda: view.tap.ticks > k + 500, 20, "0.5 s of the loop")
            held, k = np.array(view.tap.latest.pose), view.tap.ticks
            time.sleep(0.5)
            wait_for(lambda: view.tap.ticks > k + 500, 20, "0.5 s of the loop")
            drift = np.abs(np.array(view.tap.latest.pose) - held)
            FIGURES["after_estop_drift_mm_mrad"] = [float(drift[:3].max() * 1e3),
                                                    float(drift[3:].max() * 1e3)]
            assert drift[:3].max() < 1e-4 and drift[3:].max() < 1e-3  # nothing moves
            page.screenshot(path=str(art / "operator-view-estop.png"))
            # ---- re-arm from the page that holds control, then lose that page
            n_events = len(sup.events)
            page.get_by_role("button", name="re-arm").click()
            wait_for(lambda: any(e.reason.value == "armed" for e in sup.events[n_events:]),
                     10, "re-armed")
            ensure_running()
            # ---- the page holding control goes away during motion -> HOLD
            t_close = time.perf_counter()
            page.close()
            wait_for(lambda: any(e.reason.value == "control-lost" for e in sup.events),
                     5.0, "HOLD on the closed page")
            FIGURES["page_close_to_hold_ms"] = (time.perf_counter() - t_close) * 1e3
            lost = next(e for e in sup.events if e.reason.value == "control-lost")
            assert lost.from_state is SafetyState.RUNNING
            assert lost.to_state is SafetyState.HOLD
            assert "browser page holding control" in lost.message
            live.stop()
    finally:
        live.stop()
        print("control actions:", view.actions)
        FIGURES["publisher_errors"] = view.errors[:5]
        view.close()
        _save_figures(art)
    assert view.process.returncode == 0  # the view's process ended when asked, reaped
    res = live.result.get("r")
    assert res is not None, live.result.get("error")
    # the simulated clock's session: never late by construction (the wall-clock
    # figures with the view open are benchmarks/bench_view.py's)
    FIGURES["simulated_session_realtime_factor"] = res.report["realtime"]["realtime_factor"]
    FIGURES["live_deadline_faults"] = sum(1 for e in res.events
                                          if e.reason.value == "deadline-overrun")
    FIGURES["live_view_observer"] = res.result.metadata.get("observers") \
        if res.result is not None else None
    _save_figures(art)


def _socket_inodes(pid: int | str) -> set[str]:
    """The inodes of the sockets process ``pid`` holds open."""
    out = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                out.add(target[8:-1])
    return out


def _listening_inode(port: int) -> str:
    """The inode of the TCP socket listening on ``port`` (Linux /proc/net)."""
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for row in Path(table).read_text().splitlines()[1:]:
            f = row.split()
            if int(f[1].rsplit(":", 1)[1], 16) == port and f[3] == "0A":  # LISTEN
                return f[9]
    raise AssertionError(f"nothing listens on port {port}")


def _view_children() -> list[int]:
    """Processes of ours running the view's host (stewart.view.host)."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (proc / "cmdline").read_bytes()
            if ppid == os.getpid() and b"stewart.view.host" in cmd:
                found.append(int(proc.name))
    return found


def test_live_view_runs_in_a_child_and_its_crash_holds(tmp_path: Path) -> None:
    """The server, the pages' control and the publisher run in a child
    process (docs/operator-view.md, "Two processes"): the port it serves is
    the child's socket, none of its threads is ours.  Stopped (SIGSTOP) or
    killed while RUNNING with a page in control, the session holds (the page
    is lost, docs/safety.md) and says why, and no process is left behind."""
    from stewart.safety import SafetyState
    from stewart.view.live import LiveView

    lines: list[str] = []
    view = LiveView(paper_design(), port=0)
    live = _LiveSession(view, on_event=lines.append)
    try:
        assert view.pid != os.getpid() and view.process.poll() is None
        assert _view_children() == [view.pid]
        inode = _listening_inode(view.port)
        assert inode in _socket_inodes(view.pid)
        assert inode not in _socket_inodes("self")
        assert not any(t.name.startswith("stewart-view-publish") for t in threading.enumerate())
        with browser(tmp_path) as b:
            page = open_page(b, view.url)
            session = live.start()
            sup = session.supervisor
            _take_control(page, view)
            _ensure_running(page, view, sup)
            assert view.published > 0  # the child publishes the loop's ticks
            # a view process that stops running (stopped here) is a lost page too
            os.kill(view.pid, signal.SIGSTOP)
            try:
                wait_for(lambda: any(e.reason.value == "control-lost" for e in sup.events),
                         view.heartbeat_timeout_s + 3.0, "HOLD on the stopped view")
            finally:
                os.kill(view.pid, signal.SIGCONT)
            stalled = next(e for e in sup.events if e.reason.value == "control-lost")
            assert "live view's process has not run for" in stalled.message
            assert stalled.to_state is SafetyState.HOLD and view.holder is None
            # it runs again: control taken again, re-armed from the page, RUNNING
            _take_control(page, view)
            holder = view.holder
            _ensure_running(page, view, sup)
            n_events = len(sup.events)
            os.kill(view.pid, signal.SIGKILL)
            wait_for(lambda: any(e.reason.value == "control-lost"
                                 for e in sup.events[n_events:]), 5.0, "HOLD on the killed view")
            lost = next(e for e in sup.events[n_events:] if e.reason.value == "control-lost")
            assert lost.from_state is SafetyState.RUNNING
            assert lost.to_state is SafetyState.HOLD
            assert f"client {holder}" in lost.message
            assert "live view's process ended (exit code -9)" in lost.message
            assert view.process.returncode == -9  # reaped by the session
            assert any("process ended" in e for e in view.errors)
            assert view.holder is None
            live.stop()
    finally:
        live.stop()
        view.close()
    assert _view_children() == []
    res = live.result.get("r")
    assert res is not None, live.result.get("error")


def test_the_shared_block_hands_over_whole_ticks_only() -> None:
    """The tap's seqlock block (stewart.view.shared): a complete tick reads
    back as written; one caught mid-write (odd counter) is never read."""
    from stewart.loop import TickSnapshot
    from stewart.view.live import LiveTap
    from stewart.view.shared import SnapshotBlock

    rng = np.random.default_rng(3)
    block = SnapshotBlock()
    try:
        tap = LiveTap(block, every=1)
        assert block.read() is None  # nothing written yet
        snaps = [TickSnapshot(t_s=0.001 * k, pose=rng.normal(size=6),
                              pose_desired=rng.normal(size=6), leg_lengths=rng.normal(size=6),
                              leg_lengths_desired=rng.normal(size=6),
                              forces_commanded=rng.normal(size=6),
                              forces_applied=rng.normal(size=6),
                              gains=rng.normal(size=(6, 3)) if k else None,
                              state="RUNNING" if k else "ARMED") for k in range(2)]
        tap.events = ["e1", "e2", "e3"]
        for snap in snaps:
            tap.on_tick(snap)
            frame = block.read()
            assert frame is not None and frame.ticks == tap.ticks
            assert frame.t_s == snap.t_s and frame.state == snap.state
            assert frame.n_events == 3
            assert (frame.gains is None) == (snap.gains is None)
            for name in ("pose", "pose_desired", "leg_lengths", "leg_lengths_desired",
                         "forces_applied"):
                assert np.array_equal(getattr(frame, name), getattr(snap, name)), name
        assert snaps[0].gains is None and frame.gains is not None
        assert np.array_equal(frame.gains, np.ravel(snaps[1].gains))
        # every 4th tick, and every change of state or events
        sparse = LiveTap(block, every=4)
        sparse.events = []
        seen = []
        for k in range(12):
            if k == 6:
                sparse.events.append("e")
            state = "HOLD" if k >= 9 else "RUNNING"
            sparse.on_tick(replace(snaps[1], t_s=float(k), state=state))
            seen.append(block.read().t_s)  # type: ignore[union-attr]
        assert seen == [0, 0, 0, 0, 4, 4, 6, 6, 6, 9, 9, 9]
        # a writer stopped between its two counter stores: the reader gives up
        raw = np.frombuffer(block._mm, np.int64, 1, 0)  # noqa: SLF001 - the test's probe
        raw[0] += 1
        assert block.read(tries=5) is None
        raw[0] += 1
        assert block.read() is not None
    finally:
        block.close()


def test_binds_loopback_unless_allowed(capsys: pytest.CaptureFixture[str]) -> None:
    from stewart.view.app import check_bind

    check_bind("127.0.0.1", False)
    check_bind("::1", False)
    with pytest.raises(InputError, match="--allow-remote"):
        check_bind("0.0.0.0", False)
    check_bind("0.0.0.0", True)
    assert "reachable from other machines" in capsys.readouterr().err


def _sched_of(pid: int, tid: int) -> tuple[int, int, int | None]:
    """(policy, nice, slice [ns] or None) of thread ``tid`` of ``pid`` (Linux /proc)."""
    stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
    rows = Path(f"/proc/{pid}/task/{tid}/sched").read_text().splitlines()
    sl = [int(r.split()[-1]) for r in rows if r.startswith("se.slice")]
    return int(stat[38]), int(stat[16]), sl[0] if sl else None


def test_the_view_process_gives_way_to_the_loop() -> None:
    """Every thread of the view's process, viser's included, runs
    SCHED_BATCH at the view's nice and, where the kernel has custom slices,
    the longer slice (docs/operator-view.md, "Scheduling"); the script form
    (the tests' browser wrapper) starts a command the same way."""
    import subprocess
    import sys

    from stewart.view import sched
    from stewart.view.live import VIEW_NICE, LiveView

    batch = 3  # SCHED_BATCH
    with LiveView(paper_design(), port=0) as view:
        assert view.scheduling.startswith("SCHED_BATCH"), view.scheduling
        tids = [int(t) for t in os.listdir(f"/proc/{view.pid}/task")]
        assert len(tids) > 3  # viser's threads and the publisher's, not only the main one
        for tid in tids:
            policy, nice, sl = _sched_of(view.pid, tid)
            assert (policy, nice) == (batch, VIEW_NICE), (tid, policy, nice)
            if "slice" in view.scheduling.split("(")[0]:
                assert sl == round(sched.SLICE_S * 1e9), (tid, sl)
    out = subprocess.run([sys.executable, sched.__file__, "7", "--", "cat", "/proc/self/stat"],
                         capture_output=True, text=True, check=True).stdout
    fields = out.rsplit(")", 1)[1].split()
    assert (int(fields[38]), int(fields[16])) == (batch, 7)
