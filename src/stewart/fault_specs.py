"""Fault specifications: names, ``--inject`` parsing and help (no numpy).

The light half of :mod:`stewart.faults`: what a fault is called, where it
enters (:func:`fault_kind`), how ``NAME[:LEG][@START[+DURATION]]`` parses
(:func:`parse_fault`) and the ``--inject`` option (:func:`add_inject_argument`,
:data:`FAULT_HELP`), so that ``stewart --help`` does not import the numerical
stack (docs/performance.md, start-up).  The wrappers that inject the faults
are in :mod:`stewart.faults`, which re-exports these names.

Units: SI ([s]).
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass
from typing import Literal

from .errors import InputError

__all__ = [
    "FAULT_NAMES",
    "FAULT_HELP",
    "SERIAL_FAULTS",
    "REFERENCE_FAULTS",
    "ACTUATOR_FAULTS",
    "PLANT_FAULTS",
    "FaultSpec",
    "Kind",
    "parse_fault",
    "add_inject_argument",
    "fault_kind",
]

def _is_integer(value: object) -> bool:
    """An int or a numpy integer, without importing numpy (it has __index__)."""
    if isinstance(value, int):
        return True
    return type(value).__module__ == "numpy" and hasattr(value, "__index__")


#: Every fault name, in the order of :data:`FAULT_HELP`.
FAULT_NAMES = ("sensor-dropout", "stuck-counter", "corrupt-frames", "nan-reference",
               "spike-reference", "stuck-leg", "weak-leg", "controller-divergence",
               "plant-divergence", "nan-measurement")

SERIAL_FAULTS = ("sensor-dropout", "stuck-counter", "corrupt-frames")
REFERENCE_FAULTS = ("nan-reference", "spike-reference")
ACTUATOR_FAULTS = ("stuck-leg", "weak-leg")
PLANT_FAULTS = ("plant-divergence", "nan-measurement")

#: Defaults: onset [s], duration [s] (None = until the end), leg.
_DEFAULT_START = 3.0
_DEFAULT_DURATION = {"nan-reference": 0.005, "spike-reference": 0.005}
_DEFAULT_LEG = 2

#: Help text listing every fault (for ``--help``).
FAULT_HELP = """\
fault injection: --inject NAME[:LEG][@START[+DURATION]] (repeatable; times in s of
the run, default START 3.0 s, DURATION until the end; LEG 0-5, default 2)
  sensor-dropout         serial bytes are lost (the link goes silent)
  stuck-counter          the firmware's frame counter stops (valid frames, same seq)
  corrupt-frames         bit errors in every frame (the CRC rejects them)
  nan-reference          the reference returns NaN for 5 ms
  spike-reference        the reference jumps +30 mm in z for 5 ms
  stuck-leg              actuator LEG jams at its length (a stiff brake)
  weak-leg               actuator LEG delivers half the commanded force
  controller-divergence  the bare adaptive law with gamma x 1e4 from START
  plant-divergence       the plant's state becomes non-finite (it raises)
  nan-measurement        the plant's sensors report NaN
expected reaction: HOLD within 3 stream periods, then SAFE_STOP (serial);
refused before motion (trajectory) or FAULT/refused (live reference);
SAFE_STOP within 50 ms (legs, controller); FAULT (plant).
example: --inject stuck-leg:2@3.0 --inject sensor-dropout@1.0+0.5"""

_SPEC_RE = re.compile(r"^(?P<name>[a-z-]+)(?::(?P<leg>\d+))?"
                      r"(?:@(?P<start>[0-9.eE+-]+?)(?:\+(?P<dur>[0-9.eE]+))?)?$")


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """One fault to inject.

    Attributes
    ----------
    name: one of :data:`FAULT_NAMES`.
    start: onset [s] of the run's time (≥ 0).
    duration: how long it lasts [s] (> 0), or None for the rest of the run.
    leg: the leg of ``stuck-leg``/``weak-leg`` (0–5).
    """

    name: str
    start: float = _DEFAULT_START
    duration: float | None = None
    leg: int = _DEFAULT_LEG

    def __post_init__(self) -> None:
        if self.name not in FAULT_NAMES:
            raise InputError(f"unknown fault {self.name!r}; choose one of "
                             f"{', '.join(FAULT_NAMES)}")
        start = float(self.start)
        if not (math.isfinite(start) and start >= 0.0):
            raise InputError(f"fault {self.name}: start must be a time >= 0 s, got {self.start}")
        object.__setattr__(self, "start", start)
        if self.duration is not None:
            d = float(self.duration)
            if not (math.isfinite(d) and d > 0.0):
                raise InputError(f"fault {self.name}: duration must be > 0 s, got "
                                 f"{self.duration}")
            object.__setattr__(self, "duration", d)
        if isinstance(self.leg, bool) or not _is_integer(self.leg) \
                or not 0 <= int(self.leg) <= 5:
            raise InputError(f"fault {self.name}: leg must be 0-5, got {self.leg!r}")
        object.__setattr__(self, "leg", int(self.leg))

    @property
    def end(self) -> float:
        """End of the fault [s] (inf if it lasts)."""
        return math.inf if self.duration is None else self.start + self.duration

    def active(self, t: float) -> bool:
        """True while the fault is on at time ``t`` [s]."""
        return self.start <= t < self.end

    def __str__(self) -> str:
        leg = f":{self.leg}" if self.name in ACTUATOR_FAULTS else ""
        dur = "" if self.duration is None else f"+{self.duration:g}"
        return f"{self.name}{leg}@{self.start:g}{dur}"


def parse_fault(text: str) -> FaultSpec:
    """Parse ``NAME[:LEG][@START[+DURATION]]`` (e.g. ``stuck-leg:2@3.0``,
    ``sensor-dropout@1.0+0.5``); raises :class:`InputError` naming the problem."""
    m = _SPEC_RE.match(str(text).strip())
    if m is None:
        raise InputError(f"fault spec {text!r} is not NAME[:LEG][@START[+DURATION]] "
                         f"(e.g. stuck-leg:2@3.0); names: {', '.join(FAULT_NAMES)}")
    name = m.group("name")
    if name not in FAULT_NAMES:
        raise InputError(f"unknown fault {name!r} in {text!r}; choose one of "
                         f"{', '.join(FAULT_NAMES)}")
    if m.group("leg") is not None and name not in ACTUATOR_FAULTS:
        raise InputError(f"fault {name} takes no leg (only {', '.join(ACTUATOR_FAULTS)} do)")
    try:
        start = float(m.group("start")) if m.group("start") is not None else _DEFAULT_START
        dur = float(m.group("dur")) if m.group("dur") is not None \
            else _DEFAULT_DURATION.get(name)
    except ValueError as exc:
        raise InputError(f"fault spec {text!r}: bad time ({exc})") from exc
    leg = int(m.group("leg")) if m.group("leg") is not None else _DEFAULT_LEG
    return FaultSpec(name=name, start=start, duration=dur, leg=leg)


def add_inject_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--inject NAME[:LEG][@START[+DURATION]]`` (repeatable) to ``parser``."""
    def _type(text: str) -> FaultSpec:
        try:
            return parse_fault(text)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from exc

    parser.add_argument("--inject", action="append", default=[], type=_type,
                        metavar="NAME[:LEG][@START[+DURATION]]",
                        help="inject a fault where it really happens (repeatable): "
                             + ", ".join(FAULT_NAMES) + "; see the fault list below")
    epilog = parser.epilog or ""
    if FAULT_HELP not in epilog:
        parser.epilog = (epilog + "\n\n" if epilog else "") + FAULT_HELP


Kind = Literal["serial", "reference", "actuator", "controller", "plant"]


def fault_kind(name: str) -> Kind:
    """Where a fault enters: 'serial', 'reference', 'actuator', 'controller' or 'plant'."""
    if name in SERIAL_FAULTS:
        return "serial"
    if name in REFERENCE_FAULTS:
        return "reference"
    if name in ACTUATOR_FAULTS:
        return "actuator"
    if name == "controller-divergence":
        return "controller"
    if name in PLANT_FAULTS:
        return "plant"
    raise InputError(f"unknown fault {name!r}; choose one of {', '.join(FAULT_NAMES)}")
