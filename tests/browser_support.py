"""Headless Chromium for the operator-view tests (docs/operator-view.md, "tests").

Debian's ``/usr/bin/chromium`` (scripts/install-system-deps.sh) driven by
playwright with the system executable (playwright's own browser download
cannot work offline), software WebGL (SwiftShader), a small viewport, the
page's frame rate capped (``requestAnimationFrame`` throttled) and the
browser niced: it is a heavy neighbour of the control loop on 2 cores.
Under CI (``CI=true``) a missing browser fails, never skips.
"""

from __future__ import annotations

import os
import shutil
import stat
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from stewart.view import sched

CHROMIUM = "/usr/bin/chromium"
VIEWPORT = {"width": 880, "height": 520}
#: the page's animation-frame cap [frames/s]
FPS_CAP = 30
NICE = 10
#: the nice of the browser's autogroup (``$STEWART_BROWSER_GROUP_NICE``)
GROUP_NICE = 0
FLAGS = ["--use-angle=swiftshader", "--use-gl=angle", "--enable-unsafe-swiftshader",
         "--ignore-gpu-blocklist", "--disable-dev-shm-usage", "--mute-audio",
         "--disable-background-networking", "--no-first-run"]

# caps the page's animation frames at FPS_CAP, counts them, and stamps the
# last pointer press.  The cap is one pump for every requestAnimationFrame
# caller: the callbacks pending at a capped frame all run in it, like a slower
# display.  (A per-callback throttle with a shared "last frame" time starves
# every caller but the first: viser's render loop lost to another rAF user,
# its message queue -- drained in that loop -- stopped, and the page's event
# log and banner fell seconds to minutes behind while frames were counted;
# docs/operator-view.md, "the stale event log".)
_INIT_SCRIPT = """
(() => {
  const raf = window.requestAnimationFrame.bind(window);
  const minGap = 1000 / __FPS__ - 1;
  let last = -Infinity, pending = new Map(), nextId = 1, scheduled = false;
  window.__stewartFrames = 0;
  const pump = (ts) => {
    if (ts - last < minGap) { raf(pump); return; }
    last = ts; scheduled = false;
    const run = pending; pending = new Map();
    window.__stewartFrames++;
    for (const cb of run.values()) {
      try { cb(ts); } catch (e) { setTimeout(() => { throw e; }); }
    }
  };
  window.requestAnimationFrame = (cb) => {
    const id = nextId++;
    pending.set(id, cb);
    if (!scheduled) { scheduled = true; raf(pump); }
    return id;
  };
  window.cancelAnimationFrame = (id) => { pending.delete(id); };
  // the moment of the last press on the page [ms since the epoch]: a click's
  // latency counts from here, not from when playwright starts its checks
  window.__stewartPressEpochMs = null;
  document.addEventListener("pointerdown", (e) => {
    window.__stewartPressEpochMs = performance.timeOrigin + e.timeStamp;
  }, true);
})();
""".replace("__FPS__", str(FPS_CAP))


def require_chromium() -> str:
    """The browser's path; a missing one fails under CI and skips elsewhere
    (conftest's rule for Debian packages)."""
    from conftest import _require_debian_packages

    missing = [] if os.access(CHROMIUM, os.X_OK) else ["chromium"]
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("(and pip: playwright)")
    _require_debian_packages(missing, "the browser tests (docs/operator-view.md)")
    return CHROMIUM


def group_nice() -> int:
    """The browser's autogroup nice: ``$STEWART_BROWSER_GROUP_NICE`` or GROUP_NICE."""
    return int(os.environ.get("STEWART_BROWSER_GROUP_NICE", GROUP_NICE))


def _niced_wrapper(folder: Path) -> Path:
    """The browser at nice NICE and ``SCHED_BATCH`` (``stewart/view/sched.py``
    run as a script), and kept there: Chromium raises its
    own GPU and browser processes to nice -8 and its visible renderer to 0
    (display-critical threads) wherever it may — as root it may (measured:
    the "niced" page's processes ran at -8 and 0, above the control loop;
    docs/operator-view.md, "Measured", third round).  Without
    ``CAP_SYS_NICE`` (dropped from the bounding set by util-linux
    ``setpriv``, so root's exec cannot regain it) it cannot lower a nice
    value, and every process of the browser stays at +NICE or below.  Its
    autogroup gets :func:`group_nice` (below)."""
    path = folder / "chromium-niced"
    # nice and SCHED_BATCH (its wakeups never preempt the loop), the default
    # slice (docs/operator-view.md, "Scheduling"); run as a script: no
    # import of the package in the browser's start
    give_way = Path(sched.__file__).resolve()
    setpriv = shutil.which("setpriv")
    keep = f"{setpriv} --bounding-set -sys_nice --inh-caps -sys_nice " \
        if setpriv is not None and os.geteuid() == 0 else ""
    # playwright starts the browser in a session of its own, hence in an
    # autogroup of its own where the kernel has one (sched_autogroup): nice
    # values then only rank the browser's processes among themselves, and
    # the group competes with the control loop's as an equal.  Its session
    # leader (this script) sets the group's nice, GROUP_NICE: 0 by default,
    # like a desktop browser in a session of its own (+10 starved the page
    # at load 7-9: its canvas never came within 60 s; +5 left it 1-2
    # frames/s at load 10); never another's group.
    group = (f'sid=$(cut -d" " -f6 /proc/$$/stat)\n'
             f'if [ "$sid" = "$$" ] && [ -w /proc/$$/autogroup ]; then\n'
             f'  echo {group_nice()} > /proc/$$/autogroup 2>/dev/null\nfi\n')
    path.write_text(f'#!/bin/sh\n{group}exec {keep}{sys.executable} {give_way} {NICE} -- '
                    f'{CHROMIUM} "$@"\n')
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


@contextmanager
def browser(folder: Path) -> Iterator[Any]:
    """A headless, niced Chromium (playwright ``Browser``)."""
    require_chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(_niced_wrapper(folder)), headless=True,
                              args=FLAGS)
        try:
            yield b
        finally:
            b.close()


def open_page(b: Any, url: str) -> Any:
    """A page on ``url`` with the 3D canvas up and the software-WebGL notice closed."""
    page = b.new_page(viewport=VIEWPORT)
    page.add_init_script(_INIT_SCRIPT)
    page.goto(url)
    page.wait_for_selector("canvas", timeout=60_000)
    # viser's notice about software WebGL covers part of the canvas
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        notice = page.get_by_text("Software WebGL rendering detected")
        if notice.count():
            close = page.locator(".mantine-Notification-closeButton")
            if close.count():
                close.first.click()
            break
        time.sleep(0.2)
    return page


def canvas_image(page: Any, path: Path | None = None) -> np.ndarray:
    """A screenshot of the 3D canvas alone as an (h, w, 3) uint8 array."""
    import io

    from matplotlib.image import imread

    png = page.locator("canvas").first.screenshot(timeout=60_000)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(png)
    img = imread(io.BytesIO(png), format="png")
    return (np.asarray(img)[..., :3] * 255).astype(np.uint8)


def settled_canvas(page: Any, *, tries: int = 40, path: Path | None = None,
                   differs_from: np.ndarray | None = None) -> np.ndarray:
    """The canvas once two screenshots in a row agree (the scene has rendered);
    with ``differs_from``, only once it has changed from that image (a change
    asked for has reached the page)."""
    prev = canvas_image(page)
    for _ in range(tries):
        time.sleep(0.3)
        img = canvas_image(page)
        same = img.shape == prev.shape and np.abs(img.astype(int) - prev).max() <= 2
        changed = differs_from is None or img.shape != differs_from.shape or \
            np.abs(img.astype(int) - differs_from).max() > 40
        if same and changed and img.std() > 1.0:
            if path is not None:
                canvas_image(page, path)
            return img
        prev = img
    raise AssertionError("the canvas never settled (or never changed) after "
                         f"{tries} screenshots")


def wait_for(cond: Callable[[], bool], timeout_s: float, what: str,
             poll_s: float = 0.01) -> float:
    """Wait until ``cond()``; returns ``time.perf_counter()`` when it held."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return time.perf_counter()
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def artifacts_dir(tmp: Path) -> Path:
    """Where screenshots and measured figures go: ``$STEWART_VIEW_ARTIFACTS``
    (docs/images when the docs are refreshed) or a temporary folder."""
    env = os.environ.get("STEWART_VIEW_ARTIFACTS")
    out = Path(env) if env else tmp
    out.mkdir(parents=True, exist_ok=True)
    return out
