"""CLI: ``stewart sensor dump``, ``stewart record``, ``stewart calibrate``.

``--port`` takes ``emulated`` (default: the pure-Python emulator), ``hil``
(the real firmware on simavr, paced to the wall clock) or a device path /
pyserial URL (``/dev/ttyACM0``, ``socket://host:port``).  Degrees appear only
in human-readable output, labelled; files and JSON use radians.

:func:`sensor_session` opens any of these and is meant for other commands too
(``stewart teleop``).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported where used: `stewart --help` must not load numpy
    from ..sensors.adxl335 import Adxl335Model
    from ..sensors.calibration import Calibration
    from ..sensors.link import LinkEvent, SensorLink

from . import positive_float, sensor_rate_hz

__all__ = ["register", "sensor_session", "SensorSession",  # noqa: F822
           "EMULATED_PART", "RECORD_COLUMNS", "load_calibration"]  # is lazy (__getattr__)


#: Columns of ``stewart record`` files (units in the names).
RECORD_COLUMNS = ("t_s", "seq", "sensor_roll_rad", "sensor_pitch_rad",
                  "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")

PORT_HELP = ("'emulated' (pure-Python emulator), 'hil' (real firmware on simavr), a device "
             "path such as /dev/ttyACM0, or a pyserial URL such as socket://host:4000")


@dataclass
class SensorSession:
    """An open sensor: the link, and for simulated sensors a way to move them.

    move(roll, pitch) [rad] holds the simulated sensor in that tilt (None for
    real hardware); kind is "emulated", "hil" or "serial".
    """

    link: SensorLink
    kind: str
    move: Callable[[float, float], None] | None


def __getattr__(name: str) -> Any:
    # EMULATED_PART is public here; importing it loads numpy, so only on use
    if name == "EMULATED_PART":
        from ..sensors.emulator import EMULATED_PART
        return EMULATED_PART
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@contextlib.contextmanager
def sensor_session(port: str, *, rate_hz: int | None = None,
                   model: Adxl335Model | None = None,
                   trust_timeout_s: float = 5.0) -> Iterator[SensorSession]:
    """Open ``port`` (see :data:`PORT_HELP`), wait for a trusted stream, set the rate.

    ``model`` is the simulated part (default the emulated breakout,
    :data:`stewart.sensors.emulator.EMULATED_PART`).  Yields a
    :class:`SensorSession`; stops the emulator / harness on exit.
    """
    from ..sensors.emulator import EMULATED_PART
    from ..sensors.link import LinkConfig, SensorLink

    model = EMULATED_PART if model is None else model
    with contextlib.ExitStack() as stack:
        move: Callable[[float, float], None] | None = None
        if port == "emulated":
            from ..sensors.emulator import EmulatorConfig, SensorEmulator

            emu = SensorEmulator(EmulatorConfig(model=model))
            emu.start()
            stack.callback(emu.stop)
            device, kind = emu.port, "emulated"

            def move_emu(roll: float, pitch: float) -> None:
                emu.set_tilt(lambda _t: (roll, pitch))

            move = move_emu
        elif port == "hil":
            from ..sensors.hil import HilConfig, HilHarness

            harness = HilHarness(HilConfig(model=model, realtime=True, trace_uart=False))
            harness.start()
            stack.callback(harness.stop)
            device, kind = harness.pty_path, "hil"

            def move_hil(roll: float, pitch: float) -> None:
                harness.set_tilt(lambda _t: (roll, pitch))

            move = move_hil
        else:
            device, kind = port, "serial"
        link = SensorLink(LinkConfig(port=device))
        link.open()
        stack.callback(link.close)
        link.read_samples(1, timeout_s=trust_timeout_s)
        if rate_hz is not None:
            link.set_rate(rate_hz)
        yield SensorSession(link=link, kind=kind, move=move)


def load_calibration(path: str | None) -> Calibration:
    """The calibration in ``path``, or the datasheet one when None."""
    from ..sensors.calibration import Calibration, nominal_calibration

    return Calibration.load(path) if path else nominal_calibration()


def _print_event(ev: LinkEvent) -> None:
    print(f"# link {ev.kind}: {ev.message}", file=sys.stderr, flush=True)


# ---- dump ----
def _cmd_dump(args: argparse.Namespace) -> int:
    from ..sensors.tilt import tilt_from_gravity

    cal = load_calibration(args.calibration)
    with sensor_session(args.port, rate_hz=args.rate) as sess:
        t0: float | None = None
        try:
            for s in sess.link.iter_samples(duration_s=args.seconds, on_event=_print_event):
                if t0 is None:
                    t0 = s.t_s
                accel = cal.accel_from_counts(s.counts)
                roll, pitch = tilt_from_gravity(accel)
                if args.json:
                    rec = {"seq": s.seq, "t_s": round(s.t_s - t0, 6),
                           "counts": [round(float(c), 4) for c in s.counts],
                           "accel_g": [round(float(a), 5) for a in accel],
                           "roll_rad": round(float(roll), 6),
                           "pitch_rad": round(float(pitch), 6)}
                    print(json.dumps(rec), flush=True)
                else:
                    print(f"seq {s.seq:5d}  t {s.t_s - t0:8.3f} s  counts "
                          f"{s.counts[0]:7.2f} {s.counts[1]:7.2f} {s.counts[2]:7.2f}  "
                          f"accel [g] {accel[0]:+.3f} {accel[1]:+.3f} {accel[2]:+.3f}  "
                          f"roll {math.degrees(float(roll)):+7.2f} deg  "
                          f"pitch {math.degrees(float(pitch)):+7.2f} deg", flush=True)
        except (KeyboardInterrupt, BrokenPipeError):
            pass  # Ctrl-C, or the reader of our stdout (e.g. `head`) is done
    return 0


# ---- record ----
def _cmd_record(args: argparse.Namespace) -> int:
    from ..runs import output_file
    from ..sensors.tilt import PoseMapConfig, TiltConfig, TiltToPose, ZProfile

    out = Path(args.out)
    # checked before the sensor is opened; written aside, moved into place at the end
    with output_file(out, force=args.force) as tmp:
        cal = load_calibration(args.calibration)
        limit = math.radians(args.limit_deg)
        mapping = PoseMapConfig(roll_limit_rad=limit, pitch_limit_rad=limit,
                                z_profile=ZProfile() if args.z_profile else None)
        gate = args.gate_g
        if gate is None:
            # uncalibrated zero-g offsets move |a| by up to ~0.5 g: a tight gate would
            # reject everything
            gate = 0.15 if args.calibration else 0.5
        if not args.calibration:
            print("warning: no --calibration: using ADXL335 datasheet values (errors of several "
                  "degrees; run `stewart calibrate` first)", file=sys.stderr)
        chain = TiltToPose(tilt=TiltConfig(magnitude_tolerance_g=gate), mapping=mapping)
        rows = 0
        with sensor_session(args.port, rate_hz=args.rate) as sess, \
                tmp.open("w", newline="", encoding="utf-8") as fh:
            fh.write("# stewart sensor recording, format 1\n"
                     f"# port {args.port}; calibration {cal.method}"
                     f"{' (' + args.calibration + ')' if args.calibration else ''}; "
                     f"rate {sess.link.rate_hz:.2f} Hz\n"
                     "# t_s: time since the first sample [s]; seq: firmware sequence number\n"
                     "# sensor_roll_rad, sensor_pitch_rad: measured tilt, eqs. 31-32, unfiltered\n"
                     "# x_m..yaw_rad: desired platform pose [m, rad] (filtered, limited); "
                     "replay: stewart run --reference FILE\n")
            writer = csv.writer(fh)
            writer.writerow(RECORD_COLUMNS)
            t0: float | None = None
            t_first: float | None = None
            try:
                for s in sess.link.iter_samples(duration_s=args.seconds, on_event=_print_event):
                    if t0 is None:
                        t0 = s.t_s
                    accel = cal.accel_from_counts(s.counts)
                    desired = chain.update(s.t_s - t0, accel)
                    if desired is None:
                        continue
                    if t_first is None:  # a replayed file must start at 0 s
                        t_first = desired.t_s
                    tilt = desired.tilt
                    writer.writerow([f"{desired.t_s - t_first:.6f}", s.seq,
                                     f"{tilt.roll_rad:.7f}", f"{tilt.pitch_rad:.7f}",
                                     *(f"{v:.7f}" for v in desired.pose)])
                    rows += 1
            except KeyboardInterrupt:
                pass
    print(f"recorded {rows} samples to {out} "
          f"({chain.estimator.rejected} rejected by the magnitude gate)", file=sys.stderr)
    return 0 if rows else 1


# ---- calibrate ----
def _cmd_calibrate(args: argparse.Namespace) -> int:
    import numpy as np

    from ..runs import output_file
    from ..sensors.calibration import (
        POSE_TILTS,
        StillnessConfig,
        calibrate_ellipsoid,
        calibrate_six_position,
        orientation_tilt,
    )

    # checked before the calibration poses; written aside, moved into place at the end
    with output_file(args.out, force=args.force) as tmp, \
            sensor_session(args.port, rate_hz=args.rate) as sess:
        samples = sess.link.iter_samples(on_event=_print_event)
        simulated = sess.move is not None

        def confirm(text: str) -> None:
            if simulated:
                print(text + "  [simulated sensor: placed automatically]", flush=True)
            else:
                input(text + " ")

        note = f"port {args.port}"
        still = StillnessConfig(window_s=args.window_s, average_s=args.average_s)
        if args.method in ("six-position", "six-position-full"):
            def place_pose(pose: str) -> None:
                if sess.move is not None:
                    sess.move(*POSE_TILTS[pose])

            cal = calibrate_six_position(samples, confirm=confirm, note=note,
                                         on_pose=place_pose, stillness=still,
                                         full_matrix=args.method == "six-position-full")
        else:
            def place_k(k: int) -> None:
                if sess.move is not None:
                    sess.move(*orientation_tilt(k))

            cal = calibrate_ellipsoid(samples, orientations=args.orientations, confirm=confirm,
                                      note=note, on_pose=place_k, stillness=still)
        cal.save(tmp)
    path = Path(args.out)
    sens = cal.sensitivity_counts_per_g
    print(f"saved {cal.method} calibration to {path}: offsets "
          f"{np.array2string(cal.offset_counts, precision=2)} counts, sensitivities "
          f"{np.array2string(sens, precision=2)} counts/g, residual "
          f"{cal.residual_g * 1e3:.2f} mg")
    return 0


# ---- registration ----
def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", default="emulated", help=PORT_HELP)
    p.add_argument("--rate", type=sensor_rate_hz, default=None, metavar="HZ",
                   help="set the firmware's sample rate, 1-500 Hz (none: leave it; the "
                        "firmware boots at 100 Hz)")


def _add_stream_options(p: argparse.ArgumentParser) -> None:
    """--seconds and --calibration, shared by the commands that read a stream."""
    p.add_argument("--seconds", type=positive_float, default=None, metavar="S",
                   help="stop after S seconds (none: run until Ctrl-C)")
    p.add_argument("--calibration", default=None, metavar="FILE",
                   help="calibration TOML (none: ADXL335 datasheet values)")


def _add_dump(sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str,
              fmt: type[argparse.HelpFormatter]) -> None:
    p = sub.add_parser(
        name, help="print decoded frames and tilt", formatter_class=fmt,
        description="Print every trusted sample: sequence number, time, counts, "
                    "acceleration [g] and tilt. Runs until Ctrl-C unless --seconds is given.",
        epilog="examples:\n"
               "  stewart sensor dump --seconds 2                  # the emulator\n"
               "  stewart sensor dump --port /dev/ttyACM0 --json --calibration cal.toml\n"
               "JSON lines have the fields seq, t_s [s], counts [ADC counts], accel_g [g],\n"
               "roll_rad, pitch_rad [rad].")
    _add_common(p)
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    _add_stream_options(p)
    p.set_defaults(func=_cmd_dump)


def _add_record(sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str,
                fmt: type[argparse.HelpFormatter]) -> None:
    p = sub.add_parser(
        name, help="record tilt and desired poses to a CSV file", formatter_class=fmt,
        description="Record the sensor stream as a CSV (docs/protocol.md, 'Recording files') "
                    "with the measured tilt and the desired platform pose, which "
                    "`stewart run --reference FILE` replays.",
        epilog="example:\n"
               "  stewart record --port /dev/ttyACM0 --calibration cal.toml --out tilt.csv "
               "--seconds 20\n"
               "  stewart record --out demo.csv --seconds 10      # the emulator")
    _add_common(p)
    p.add_argument("--out", required=True, metavar="FILE", help="CSV file to write")
    p.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    _add_stream_options(p)
    p.add_argument("--limit-deg", type=positive_float, default=30.0, metavar="DEG",
                   help="clip desired roll and pitch to ±DEG degrees")
    p.add_argument("--gate-g", type=positive_float, default=None, metavar="G",
                   help="drop samples whose |a| differs from 1 g by more than G (none: 0.15 g "
                        "with a calibration, 0.5 g without)")
    p.add_argument("--z-profile", action="store_true",
                   help="desired z from the paper's eq. 34 (0.3 + 0.05 sin 2t m) instead of "
                        "the home height")
    p.set_defaults(func=_cmd_record)


def _add_calibrate(sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str,
                   fmt: type[argparse.HelpFormatter]) -> None:
    p = sub.add_parser(
        name, help="calibrate the accelerometer (guided)", formatter_class=fmt,
        description="Guided calibration: six static poses (each axis up and down) or an "
                    "ellipsoid fit over many static orientations. Prompts for each pose, "
                    "waits until the sensor is still and checks the pose. With --port "
                    "emulated/hil the simulated sensor is placed automatically.",
        epilog="examples:\n"
               "  stewart calibrate --port /dev/ttyACM0 --out cal.toml\n"
               "  stewart calibrate --port /dev/ttyACM0 --method ellipsoid --out cal.toml\n"
               "  stewart calibrate --port /dev/ttyACM0 --method six-position-full "
               "--out cal.toml   # square poses (a cube)\n"
               "  stewart calibrate --out cal.toml                 # the emulator")
    _add_common(p)
    p.add_argument("--out", required=True, metavar="FILE", help="calibration TOML to write")
    p.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    p.add_argument("--method", choices=("six-position", "six-position-full", "ellipsoid"),
                   default="six-position",
                   help="six-position: per-axis offset and scale, tolerant of tilted poses; "
                        "six-position-full: the full 3x3 matrix (cross-axis too) from the same "
                        "six poses, which must be square (a cube or fixture); ellipsoid: full "
                        "symmetric matrix from many orientations")
    p.add_argument("--orientations", type=int, default=14, metavar="N",
                   help="orientations for the ellipsoid method (>= 12)")
    p.add_argument("--window-s", type=positive_float, default=0.5, metavar="S",
                   help="the sensor counts as still after S seconds without motion")
    p.add_argument("--average-s", type=positive_float, default=1.0, metavar="S",
                   help="then average each pose over S more seconds")
    p.set_defaults(func=_cmd_calibrate)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
             formatter_class: type[argparse.HelpFormatter] = argparse.RawDescriptionHelpFormatter
             ) -> None:
    """Add ``sensor {dump,record,calibrate}``, ``record`` and ``calibrate``."""
    sensor = subparsers.add_parser(
        "sensor", help="the ADXL335 sensor: dump, record, calibrate",
        formatter_class=formatter_class,
        description="Read the ADXL335 on the Arduino Mega (or the emulator / simavr HIL).",
        epilog="examples:\n"
               "  stewart sensor dump --seconds 2\n"
               "  stewart sensor dump --port hil --json --seconds 1\n"
               "  stewart sensor calibrate --port /dev/ttyACM0 --out cal.toml")
    ssub = sensor.add_subparsers(dest="sensor_command", metavar="SUBCOMMAND")
    _add_dump(ssub, "dump", formatter_class)
    _add_record(ssub, "record", formatter_class)
    _add_calibrate(ssub, "calibrate", formatter_class)

    def _sensor_help(args: argparse.Namespace) -> int:
        sensor.print_help()
        return 2

    sensor.set_defaults(func=_sensor_help)
    _add_record(subparsers, "record", formatter_class)
    _add_calibrate(subparsers, "calibrate", formatter_class)

