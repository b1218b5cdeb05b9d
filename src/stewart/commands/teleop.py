"""``stewart teleop``: the accelerometer drives the simulated robot, live.

The sensor (``--port``: the emulator by default, the real firmware on
simavr, or a real Arduino Mega + ADXL335) streams its tilt; the platform
(MuJoCo at 1 kHz, paced to the wall clock) follows it through the safety
supervisor.  A status line on stderr shows time, the link, desired and actual
roll/pitch, the largest leg error and force, and the supervisor's state;
supervisor and link events are printed as they happen.  At the end (after
``--seconds`` or Ctrl-C) ``figure7.png``, ``timeseries.csv``,
``summary.json``, ``events.json`` and ``sensor.csv`` are written to ``--out``.
See docs/teleop.md.

Exit code: 0 done (also after Ctrl-C, the normal end; a run that diverged is
a result, see summary.json); 1 an error (e.g. the port cannot be opened); 2 a
usage error; 3 the supervisor stopped the platform (SAFE_STOP or FAULT at the
end).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import math
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, TextIO

from . import add_run_folder_arguments, positive_float, sensor_rate_hz
from .view import add_live_view_arguments, open_live_view

if TYPE_CHECKING:
    from ..sensors.link import LinkStatus
    from ..teleop import StatusSnapshot, TeleopHooks, TeleopSession

__all__ = ["register", "TeleopConsole", "Printer", "status_line"]

EPILOG = """\
examples:
  stewart teleop --seconds 10                         # the emulated sensor (paper's roll)
  stewart teleop --port hil --seconds 10              # the real firmware on simavr
  stewart teleop --port /dev/ttyACM0 --calibration cal.toml
  stewart teleop --motion cone --controller paper-adaptive --out out/cone
  stewart teleop --feedforward inverse-dynamics       # robust adaptive + model feedforward
  stewart teleop --inject sensor-dropout@1.5 --seconds 3   # HOLD, then SAFE_STOP (exit 3)
  stewart teleop --simulated-clock --inject sensor-dropout@1.5 --seconds 3  # same, unpaced
  stewart teleop --seconds 60 --mcap out/teleop.mcap --mcap-every 10   # MCAP at 100 Hz
  stewart teleop --web                                # + the live view, E-STOP in the page
  stewart teleop --web --rt-priority 0                # the loop at normal priority
status line: t [s] | link state, frame rate [Hz], frames lost, bad frames (CRC) |
  roll, pitch desired/actual [deg] | max |leg error| [mm] | max |force| [N] (both since
  the last line) | supervisor state | how late the last tick ran [ms]
operator commands (on a terminal; type the letter, then Enter): e = software e-stop,
  a = arm again after a stop (the platform re-engages from the pose it holds), q = quit
exit code: 0 done (also after Ctrl-C; a diverged run is a result), 1 error, 2 usage error,
  3 stopped by the supervisor"""


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``teleop`` command to the CLI."""
    from ..fault_specs import add_inject_argument
    from ..rt_priority import add_rt_priority_argument
    from .run import add_controller_arguments, add_plant_arguments
    from .sensor import PORT_HELP

    p = subparsers.add_parser(
        "teleop", help="teleoperate the simulated robot with the accelerometer, in real time",
        description=__doc__, epilog=EPILOG, formatter_class=formatter_class)
    p.add_argument("--port", default="emulated", help=PORT_HELP)
    p.add_argument("--seconds", type=positive_float, default=None, metavar="S",
                   help="stop after S seconds (none: run until Ctrl-C, at most --max-seconds)")
    p.add_argument("--max-seconds", type=positive_float, default=3600.0, metavar="S",
                   help="longest open-ended session [s]")
    p.add_argument("--calibration", default=None, metavar="FILE",
                   help="calibration TOML from `stewart calibrate` (none: ADXL335 datasheet "
                        "values, errors of several degrees)")
    add_controller_arguments(p, default="robust-adaptive")
    p.add_argument("--feedforward", choices=("none", "gravity", "inverse-dynamics"),
                   default="none",
                   help="robust-adaptive only: add the design's gravity or full inverse-"
                        "dynamics leg forces at the desired state (then kP(0) defaults to "
                        "-2 N/mm, see docs/derivations_control.md)")
    add_plant_arguments(p)
    p.add_argument("--design", type=Path, default=None, help="platform design TOML")
    add_run_folder_arguments(p, "out/teleop")
    p.add_argument("--rate", type=sensor_rate_hz, default=None, metavar="HZ",
                   help="set the firmware's sample rate, 1-500 Hz (none: leave it; it boots "
                        "at 100 Hz)")
    p.add_argument("--motion", choices=("paper", "cone", "still"), default="paper",
                   help="what a simulated sensor (emulated, hil) does: the paper's roll "
                        "π/6 sin 2t, a 15° cone at 2 rad/s, or level")
    p.add_argument("--limit-deg", type=positive_float, default=30.0, metavar="DEG",
                   help="clip desired roll and pitch to ±DEG degrees")
    p.add_argument("--engage-s", type=positive_float, default=1.0, metavar="S",
                   help="blend from the home pose to the sensor over S seconds at the start")
    p.add_argument("--latency-margin-ms", type=float, default=10.0, metavar="MS",
                   help="the reference runs 2 frame periods + MS behind the stream; a sample "
                        "later than that makes it stop and restart (a kink)")
    p.add_argument("--reader", choices=("thread", "poll"), default="thread",
                   help="read the link in its own thread, or poll it once per tick")
    p.add_argument("--simulated-clock", action="store_true",
                   help="run on a simulated clock: the loop's ticks drive the session and "
                        "the emulated sensor, unpaced (a dry run of the session's logic that "
                        "no load can make late; needs --port emulated; docs/teleop.md)")
    add_rt_priority_argument(p)
    p.add_argument("--quiet", action="store_true", help="no status line and no event lines")
    add_inject_argument(p)
    from ..view.mcap_cli import add_mcap_arguments

    add_mcap_arguments(p)
    add_live_view_arguments(p)
    p.set_defaults(func=_teleop)


def _teleop(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..runs import RunFolder
    from ..sensors.calibration import Calibration
    from ..teleop import TeleopConfig, run_teleop
    from .run import (
        controller_from_args,
        design_from_args,
        exit_code,
        model_rate_hz,
        plant_from_args,
    )

    # every output path is checked before any work (README, "run folders")
    folder = RunFolder(args.out, command=getattr(args, "argv", ["stewart", *sys.argv[1:]]),
                       force=args.force)
    from ..view.mcap_cli import check_mcap_target

    check_mcap_target(args.mcap, force=args.force, run_dir=args.out)
    plant, plant_options, imported = plant_from_args(args)
    design = design_from_args(args, imported)
    control_hz = model_rate_hz(imported, "teleop") or 1000.0
    calibration = Calibration.load(args.calibration) if args.calibration else None
    if calibration is None and args.port not in ("emulated", "hil"):
        print("warning: no --calibration: using ADXL335 datasheet values (errors of several "
              "degrees; run `stewart calibrate` first)", file=sys.stderr)
    limit = math.radians(args.limit_deg)
    controller = controller_from_args(args, design)
    if args.feedforward != "none":
        if args.controller != "robust-adaptive":
            raise InputError(f"--feedforward applies to robust-adaptive, not to "
                             f"{args.controller}")
        from dataclasses import replace

        changes: dict[str, Any] = {"feedforward": args.feedforward}
        if args.k0 is None:
            # with the weight fed forward the gains no longer grow past the
            # platform's negative gravity stiffness by themselves (docs/derivations_control.md)
            scale = 1e3 if args.units == "si" else 1.0
            changes["k0"] = (-2.0 * scale, -0.3 * scale, -0.3 * scale)
        controller = replace(controller, **changes)
    config = TeleopConfig(port=args.port, seconds=args.seconds, max_seconds=args.max_seconds,
                          calibration=calibration, calibration_source=args.calibration,
                          controller=controller, plant=plant, plant_options=plant_options,
                          rate_hz=control_hz,
                          design=design, sensor_rate_hz=args.rate, motion=args.motion,
                          roll_limit_rad=limit, pitch_limit_rad=limit,
                          engage_time_s=args.engage_s, injections=tuple(args.inject),
                          latency_margin_s=args.latency_margin_ms * 1e-3,
                          reader=args.reader,
                          clock="simulated" if args.simulated_clock else "wall",
                          rt_priority=args.rt_priority)
    if args.seconds is None:
        print("stewart teleop: running until Ctrl-C", file=sys.stderr)
    use_stdin = not args.quiet and bool(getattr(sys.stdin, "isatty", lambda: False)())
    with folder as run, open_live_view(args, design, config.controller) as view:
        with TeleopConsole(sys.stderr, interval_s=config.status_interval_s,
                           enabled=not args.quiet, stdin=use_stdin) as front:
            hooks = front.hooks()
            if view is not None:
                from ..view.live import teleop_hooks

                hooks = teleop_hooks(view, hooks)
            session = run_teleop(config, out_dir=run.path, hooks=hooks)
        if session.result is None:
            run.status = "failed" if session.refused else "interrupted"
        code = _report(session, config, Path(args.out), exit_code)
    if args.mcap is not None and session.result is not None:
        from ..view.mcap_cli import describe, write_checked_mcap
        from ..view.runlog import RunLog

        log = RunLog.from_result(session.result, events=[e.to_dict() for e in session.events])
        written = write_checked_mcap(log, args.mcap, every=args.mcap_every, force=args.force,
                                     metadata={"command": "stewart teleop",
                                               "run_dir": args.out})
        print(f"  {describe(written)}")
    return code


def _report(session: Any, config: Any, out: Path, exit_code: Any) -> int:
    """Print what the session did; the exit code (README, "exit codes")."""
    rep = session.report
    print(f"stewart teleop: {config.controller.name} on the {config.plant} plant, sensor "
          f"{rep['source']['kind']} ({rep['source']['device']}) at "
          f"{rep['source']['sensor_rate_hz']:.2f} Hz")
    if session.result is None:
        print(f"  no motion: {session.refused or 'interrupted before the loop started'}")
        print(f"  wrote {', '.join(str(out / p.name) for p in session.paths.values())}")
        return 3 if session.refused else 130
    summary = session.result.summary()
    _print_summary(summary, rep)
    faults = [e for e in session.events if e.is_fault]
    print(f"  supervisor: final state {session.final_state.value}, {len(session.events)} "
          f"events, {len(faults)} faults")
    print(f"  wrote {', '.join(str(out / p.name) for p in session.paths.values())}, "
          f"{out / 'manifest.json'}")
    code = exit_code(failed=session.result.diverged_reason is not None,
                     stopped=session.stopped, diverged=bool(summary["diverged"]))
    if code == 3:
        print("stewart teleop: the supervisor STOPPED the platform (see the events above); "
              "exit code 3", file=sys.stderr)
    elif summary["diverged"]:
        print("stewart teleop: the run DIVERGED", file=sys.stderr)
    return code


def _print_summary(summary: dict[str, Any], rep: dict[str, Any]) -> None:
    """The loop's summary table, then the real-time, sensor and tracking figures."""
    from .run import format_summary

    rt = rep["realtime"]
    print(format_summary(summary))
    late = rt["tick_lateness_after_100_ticks_ms"]
    print(f"  real time: factor {rt['realtime_factor']:.4f}, tick lateness median "
          f"{late['median']:.2f} ms, p99 {late['p99']:.2f} ms, max {late['max']:.2f} ms; "
          f"loop scheduling {rt.get('scheduling') or 'off'}")
    sens = rep["sensor"]
    print(f"  sensor: {sens['samples']} samples, {sens['frames_lost']} lost, "
          f"{sens['frames_rejected_crc']} bad, {sens['gated']} gated; knots {sens['knots']}")
    track = rep.get("tracking", {})
    if "desired_vs_truth" in track:
        d = track["desired_vs_truth"]
        print(f"  desired vs the simulated sensor: roll lag {d['roll_lag_ms']:.1f} ms, "
              f"residual {d['roll_residual_deg']:.2f} deg")
    if "actual_minus_desired_deg" in track:
        a = track["actual_minus_desired_deg"]
        print(f"  actual vs desired: roll RMS {a['roll_rms']:.3f} deg (max {a['roll_max']:.3f}), "
              f"pitch RMS {a['pitch_rms']:.3f} deg (max {a['pitch_max']:.3f})")


# ====================================================================== the console


class TeleopConsole:
    """The terminal front end of a session (:class:`stewart.teleop.TeleopHooks`).

    Event lines and the status line go to ``stream`` through a :class:`Printer`
    thread (``enabled=False``: nothing is printed); with ``stdin`` the operator's
    lines are read from stdin into the session's command queue; while the loop
    runs, the first Ctrl-C stops it at the next tick boundary and a second one
    interrupts.  Use it as a context manager around the session.
    """

    def __init__(self, stream: TextIO, *, interval_s: float, enabled: bool,
                 stdin: bool) -> None:
        self.printer = Printer(stream, interval_s=interval_s, enabled=enabled,
                               status=self._status, tick=self._tick)
        self.commands: queue.SimpleQueue[str] | None = queue.SimpleQueue() if stdin else None
        self._session: TeleopSession | None = None
        self._rate_mark: tuple[int, float] | None = None
        self._frame_rate: float | None = None

    def hooks(self) -> TeleopHooks:
        """The hooks that connect a session to this console."""
        from ..teleop import TeleopHooks

        return TeleopHooks(on_event=self.printer.event, commands=self.commands,
                           running=self.running)

    def __enter__(self) -> TeleopConsole:
        self.printer.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.printer.stop()

    @contextlib.contextmanager
    def running(self, session: TeleopSession) -> Iterator[None]:
        """Around the session's loop: follow it, read stdin, handle Ctrl-C."""
        from ..teleop import OPERATOR_HELP

        self._session = session
        if self.commands is not None:
            self.printer.event(OPERATOR_HELP)
            threading.Thread(target=_stdin_lines, args=(self.commands,), daemon=True,
                             name="stewart-teleop-console").start()
        try:
            with _sigint_stops(session, self.printer):
                yield
        finally:
            # the loop is over: no more status lines (events still print, at exit)
            self.printer.stop()

    def _status(self) -> str | None:
        s = self._session
        if s is None:
            return None
        link = s.link_status
        return status_line(s.status, link,
                           self._frame_rate if self._frame_rate is not None else link.rate_hz)

    def _tick(self) -> None:
        # the measured frame rate over the last second (the printer's thread)
        s = self._session
        if s is None:
            return
        n, t = s.samples_received, time.monotonic()
        if self._rate_mark is None:
            self._rate_mark = (n, t)
            return
        n0, t0 = self._rate_mark
        if t - t0 >= 1.0:
            self._frame_rate = (n - n0) / (t - t0)
            self._rate_mark = (n, t)


def _stdin_lines(commands: queue.SimpleQueue[str]) -> None:
    """Queue stdin lines as operator commands (a daemon thread; ends with stdin)."""
    try:
        for line in sys.stdin:
            commands.put(line)
    except (OSError, ValueError):
        pass


@contextlib.contextmanager
def _sigint_stops(session: TeleopSession, printer: Printer) -> Iterator[None]:
    """First Ctrl-C: stop at the next tick boundary; a second one interrupts."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: FrameType | None) -> None:
        if session.stop_requested or not session.started:
            raise KeyboardInterrupt
        session.request_stop()
        printer.event("stewart teleop: stopping at the next tick (Ctrl-C again to abort)")

    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _deg(x: float) -> str:
    return f"{math.degrees(x):+6.1f}"


class Printer:
    """Prints events as they happen and the status line (on ``stream``, stderr for
    the command).

    On a terminal the status line is redrawn in place every
    ``interval_s``; otherwise a plain line is printed every second.  Events
    (supervisor and link) are printed on their own lines as they arrive.
    """

    def __init__(self, stream: TextIO, *, interval_s: float, enabled: bool,
                 status: Callable[[], str | None], tick: Callable[[], None]) -> None:
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.interval_s = interval_s if self.tty else 1.0
        self.enabled = enabled
        self._status = status
        self._tick = tick
        self._events: collections.deque[str] = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._drawn = False
        self.lines = 0

    def event(self, text: str) -> None:
        self._events.append(text)
        self._wake.set()

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):
            pass

    def _flush_events(self) -> None:
        while self._events:
            text = self._events.popleft()
            if self.enabled:
                prefix = "\r\x1b[K" if self.tty and self._drawn else ""
                self._write(prefix + text + "\n")
                self._drawn = False
                self.lines += 1

    def _draw(self) -> None:
        line = self._status()
        if line is None or not self.enabled:
            return
        if self.tty:
            self._write("\r\x1b[K" + line)
            self._drawn = True
        else:
            self._write(line + "\n")
        self.lines += 1

    def _run(self) -> None:
        next_draw = time.monotonic() + self.interval_s
        while not self._stop.is_set():
            self._wake.wait(timeout=max(0.0, min(0.05, next_draw - time.monotonic())))
            self._wake.clear()
            self._tick()
            self._flush_events()
            if time.monotonic() >= next_draw:
                self._draw()
                next_draw += self.interval_s
                if next_draw < time.monotonic():
                    next_draw = time.monotonic() + self.interval_s
        self._flush_events()
        if self.tty and self._drawn and self.enabled:
            self._write("\n")
            self._drawn = False

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="stewart-teleop-status",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        else:
            self._flush_events()


def status_line(snap: StatusSnapshot | None, link: LinkStatus, rate_hz: float) -> str | None:
    """The status line (docs/teleop.md, "The status line"); None before the
    loop's first snapshot."""
    if snap is None:
        return None
    seq = link.sequence
    return (f"t {snap.t_s:7.2f} s | link {link.state.value} {rate_hz:5.1f} Hz lost {seq.lost} "
            f"bad {link.decoder.rejected} | roll {_deg(snap.desired[0])}/{_deg(snap.actual[0])}"
            f" pitch {_deg(snap.desired[1])}/{_deg(snap.actual[1])} deg (desired/actual) | "
            f"max|e| {snap.max_error_m * 1e3:5.2f} mm | max|F| {snap.max_force_n:5.1f} N | "
            f"{snap.state} | late {snap.lateness_s * 1e3:4.1f} ms")
