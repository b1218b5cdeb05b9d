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
import threading
import time
from collections.abc import Iterator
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
            assert np.abs(start.astype(int) - shown).max() <= 40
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


@contextlib.contextmanager
def _captured(store: dict[str, Any]) -> Iterator[Any]:
    def running(session: Any) -> Any:
        store["session"] = session
        return contextlib.nullcontext()

    yield running


@pytest.mark.realtime
def test_live_estop_token_and_lost_page(tmp_path: Path) -> None:
    from stewart.safety import SafetyState
    from stewart.teleop import TeleopConfig, TeleopHooks, run_teleop
    from stewart.view.live import LiveView, teleop_hooks

    art = artifacts_dir(tmp_path)
    lines: list[tuple[float, str]] = []
    store: dict[str, Any] = {}
    view = LiveView(paper_design(), port=0)
    with _captured(store) as capture:
        hooks = teleop_hooks(view, TeleopHooks(
            on_event=lambda text: lines.append((time.perf_counter(), text)),
            running=capture))
    # The view's paths are under test, not real time: the session runs on the
    # simulated clock (docs/teleop.md, "Simulated clock": the loop's ticks
    # drive the session, unpaced, so no tick is ever late on this shared
    # machine) with every supervisor limit at its default and a moving
    # reference (the paper's motion).  It is long enough for the page's steps
    # and is ended by the test; click → event latencies are wall time.
    cfg = TeleopConfig(seconds=600.0, motion="paper", clock="simulated", log_every=10)
    result: dict[str, Any] = {}

    def session_thread() -> None:
        try:
            result["r"] = run_teleop(cfg, hooks=hooks)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            result["error"] = exc

    thread = threading.Thread(target=session_thread, daemon=True)
    try:
        with browser(tmp_path) as b:
            page = open_page(b, view.url)
            thread.start()
            wait_for(lambda: "session" in store or "error" in result, 60, "the session")
            assert "error" not in result, result.get("error")
            session = store["session"]
            sup = session.supervisor
            # no page holds control yet: the session is not "lost"
            wait_for(lambda: view.tap.ticks > 1000, 30, "1 s of the loop")
            assert not any(e.reason.value == "control-lost" for e in sup.events)

            # ---- control needs the token
            def token_input(pg: Any) -> Any:
                # viser's label names another id than its input: the input in its row
                return pg.locator("label", has_text="token").locator(
                    "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]//input")

            token_input(page).fill("not-the-token")
            page.get_by_role("button", name="take control").click()
            wait_for(lambda: any(a.action == "take-refused" for a in view.actions), 10,
                     "the refusal")
            assert view.holder is None
            token_input(page).fill(view.token)
            page.get_by_role("button", name="take control").click()
            wait_for(lambda: view.holder is not None, 10, "control taken")

            def ensure_running() -> None:
                """RUNNING after 0.3 s of loop time.  The emulated stream of the
                simulated clock passes through a pty, whose kernel delivery
                can lag the unpaced loop on this loaded machine: the
                supervisor then holds (stream-stale) and, past its hold
                timeout, stops — its job, not this test's subject.  A stop at
                rest before a step is re-armed from the page (the operator's
                own, token-gated action), at most 3 times, and reported."""
                stopped = (SafetyState.SAFE_STOP, SafetyState.FAULT)
                for _ in range(4):
                    wait_for(lambda: sup.state is SafetyState.RUNNING or
                             (sup.state in stopped and not sup.moving), 20,
                             "RUNNING or stopped at rest")
                    if sup.state is SafetyState.RUNNING:
                        # 0.3 s of the loop, then RUNNING again (short
                        # stream-stale HOLDs in between resume by themselves)
                        k = view.tap.ticks
                        wait_for(lambda k=k: view.tap.ticks > k + 300, 20, "0.3 s")
                        wait_for(lambda: sup.state is SafetyState.RUNNING or
                                 (sup.state in stopped and not sup.moving), 20,
                                 "RUNNING or stopped at rest")
                        if sup.state is SafetyState.RUNNING:
                            return
                        continue
                    FIGURES.setdefault("stops_rearmed", []).append(
                        " | ".join(str(e) for e in sup.events[-3:]))
                    n = len(sup.events)
                    page.get_by_role("button", name="re-arm").click()
                    wait_for(lambda n=n: any(e.reason.value == "armed"
                                             for e in sup.events[n:]), 10, "re-armed")
                raise AssertionError("never RUNNING: " +
                                     " | ".join(str(e) for e in sup.events[-6:]))

            ensure_running()
            # the frame rate the view publishes and the page renders
            p0, f0, t0 = view.published, page.evaluate("window.__stewartFrames"), \
                time.perf_counter()
            time.sleep(2.0)
            dt = time.perf_counter() - t0
            FIGURES["live_published_frames_per_s"] = (view.published - p0) / dt
            FIGURES["live_browser_frames_per_s"] = \
                (page.evaluate("window.__stewartFrames") - f0) / dt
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
            t_handler = next(a.perf_s for a in view.actions if a.action == "estop")
            FIGURES["estop_state_at_click"] = state_at_click.value
            FIGURES["estop_press_to_event_ms"] = (t_event - t_press) * 1e3
            FIGURES["estop_press_to_rest_ms"] = (t_rest - t_press) * 1e3
            FIGURES["estop_press_to_handler_done_ms"] = (t_handler - t_press) * 1e3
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
                FIGURES["server_event_log_last_set"] = " ".join(
                    view.view.events.content.split())[:300]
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
            session.request_stop()
            thread.join(timeout=30)
    finally:
        if "session" in store:
            store["session"].request_stop()
        thread.join(timeout=30) if thread.is_alive() else None
        print("control actions:", view.actions)
        FIGURES["publisher_errors"] = view.errors[:5]
        view.close()
        _save_figures(art)
    res = result.get("r")
    assert res is not None, result.get("error")
    # the simulated clock's session: never late by construction (the wall-clock
    # figures with the view open are benchmarks/bench_view.py's)
    FIGURES["simulated_session_realtime_factor"] = res.report["realtime"]["realtime_factor"]
    FIGURES["live_deadline_faults"] = sum(1 for e in res.events
                                          if e.reason.value == "deadline-overrun")
    FIGURES["live_view_observer"] = res.result.metadata.get("observers") \
        if res.result is not None else None
    _save_figures(art)


def test_binds_loopback_unless_allowed(capsys: pytest.CaptureFixture[str]) -> None:
    from stewart.view.app import check_bind

    check_bind("127.0.0.1", False)
    check_bind("::1", False)
    with pytest.raises(InputError, match="--allow-remote"):
        check_bind("0.0.0.0", False)
    check_bind("0.0.0.0", True)
    assert "reachable from other machines" in capsys.readouterr().err
