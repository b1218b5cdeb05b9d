"""The sensor chain: ADXL335 on an Arduino Mega 2560 -> desired platform poses.

Modules (docs/protocol.md):

* :mod:`~stewart.sensors.adxl335` — the sensor model (gravity -> volts -> counts);
* :mod:`~stewart.sensors.frames` — the wire format, incremental decoder, sequence tracking;
* :mod:`~stewart.sensors.link` — the pyserial reader (trust, silence, reconnect, rate);
* :mod:`~stewart.sensors.calibration` — six-position and ellipsoid calibration, TOML files;
* :mod:`~stewart.sensors.tilt` — eqs. (31)–(32), filtering, mapping to a desired pose;
* :mod:`~stewart.sensors.reference` — the C¹ 1 kHz reference with the validity check;
* :mod:`~stewart.sensors.emulator` — a pure-Python firmware stand-in on a pty;
* :mod:`~stewart.sensors.hil` — the real firmware on simavr, on a pty;
* :mod:`~stewart.sensors.sources` — a live session's sources (emulated, hil, a device);
* :mod:`~stewart.sensors.live` — a live session's reference, clock and link reader.

pyserial is imported only when a link is opened.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: Where each public name lives (imported on first use, see stewart._lazy).
_WHERE = {
    "Adxl335Model": ".adxl335",
    "counts_from_volts": ".adxl335",
    "gravity_from_tilt": ".adxl335",
    "Calibration": ".calibration",
    "calibrate_ellipsoid": ".calibration",
    "calibrate_six_position": ".calibration",
    "fit_ellipsoid": ".calibration",
    "fit_six_position": ".calibration",
    "nominal_calibration": ".calibration",
    "EmulatorConfig": ".emulator",
    "SensorEmulator": ".emulator",
    "paper_tilt": ".emulator",
    "FrameDecoder": ".frames",
    "SampleFrame": ".frames",
    "SequenceTracker": ".frames",
    "StatusFrame": ".frames",
    "HilConfig": ".hil",
    "HilHarness": ".hil",
    "build_hil": ".hil",
    "LinkConfig": ".link",
    "LinkEvent": ".link",
    "LinkState": ".link",
    "Sample": ".link",
    "SensorLink": ".link",
    "ReferenceConfig": ".reference",
    "SensorReference": ".reference",
    "StreamReference": ".reference",
    "PoseMapConfig": ".tilt",
    "TiltConfig": ".tilt",
    "TiltToPose": ".tilt",
    "tilt_from_gravity": ".tilt",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)

if TYPE_CHECKING:  # the eager imports, for type checkers and IDEs
    from .adxl335 import Adxl335Model, counts_from_volts, gravity_from_tilt
    from .calibration import (
        Calibration,
        calibrate_ellipsoid,
        calibrate_six_position,
        fit_ellipsoid,
        fit_six_position,
        nominal_calibration,
    )
    from .emulator import EmulatorConfig, SensorEmulator, paper_tilt
    from .frames import FrameDecoder, SampleFrame, SequenceTracker, StatusFrame
    from .hil import HilConfig, HilHarness, build_hil
    from .link import LinkConfig, LinkEvent, LinkState, Sample, SensorLink
    from .reference import ReferenceConfig, SensorReference, StreamReference
    from .tilt import PoseMapConfig, TiltConfig, TiltToPose, tilt_from_gravity

__all__ = [
    "Adxl335Model",
    "counts_from_volts",
    "gravity_from_tilt",
    "Calibration",
    "calibrate_ellipsoid",
    "calibrate_six_position",
    "fit_ellipsoid",
    "fit_six_position",
    "nominal_calibration",
    "EmulatorConfig",
    "SensorEmulator",
    "paper_tilt",
    "FrameDecoder",
    "SampleFrame",
    "SequenceTracker",
    "StatusFrame",
    "HilConfig",
    "HilHarness",
    "build_hil",
    "LinkConfig",
    "LinkEvent",
    "LinkState",
    "Sample",
    "SensorLink",
    "ReferenceConfig",
    "SensorReference",
    "StreamReference",
    "PoseMapConfig",
    "TiltConfig",
    "TiltToPose",
    "tilt_from_gravity",
]
