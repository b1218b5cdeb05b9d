"""Hardware-in-the-loop without hardware: the real firmware on simavr.

:func:`build_hil` compiles the firmware (``firmware/adxl335_stream``, avr-gcc)
and the harness (``hil/stewart_hil.c``, gcc + libsimavr) with their
Makefiles.  :class:`HilHarness` starts the harness, which loads the firmware
ELF into an emulated ATmega2560 at 16 MHz with AREF = 3.3 V and exposes UART0
as a pty (:attr:`HilHarness.pty_path`) for the ordinary
:class:`~stewart.sensors.link.SensorLink`.  The wrapper drives the ADC pins
with integer millivolts from the ADXL335 model for a tilt function of
*emulated* time, ``voltage_step_s`` apart, over the harness's control channel
(docs/protocol.md, "HIL harness").

Two modes:

* fast (default, tests): :meth:`HilHarness.advance` emulates a stretch of
  time as fast as simavr can (≈ 60× real time here) and returns the frames the
  firmware sent, each stamped with the emulated time of its last byte
  (:class:`TimedFrame`) — the host's view, minus USB latency;
* ``realtime=True`` (live use, ``--port hil``): a feeder thread keeps the
  harness supplied and the harness paces emulated time to the wall clock.

Needs the Debian packages gcc-avr, avr-libc, binutils-avr, simavr,
libsimavr-dev, libelf-dev, pkg-config, gcc and make (``scripts/install-system-
deps.sh``); :func:`missing_hil_tools` says which are missing.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..errors import DependencyError, InputError, SensorError
from .adxl335 import Adxl335Model, gravity_from_tilt
from .emulator import F_CPU_HZ, TiltFunction, paper_tilt
from .frames import Frame, FrameDecoder

__all__ = [
    "HilArtifacts",
    "HilConfig",
    "HilHarness",
    "TimedFrame",
    "build_hil",
    "build_as_arduino_ide",
    "missing_arduino_core",
    "ARDUINO_CORE_PACKAGE",
    "ARDUINO_AVR_DIR",
    "missing_hil_tools",
    "repo_root",
    "HIL_PACKAGES",
]

#: Debian packages the HIL needs.
HIL_PACKAGES = ("gcc-avr", "avr-libc", "binutils-avr", "simavr", "libsimavr-dev",
                "libelf-dev", "pkg-config", "gcc", "make")

#: Debian package with the Arduino AVR core (``make arduino`` builds the sketch with it).
ARDUINO_CORE_PACKAGE = "arduino-core-avr"
#: Where that package puts the core (the ``ARDUINO_AVR`` of the firmware Makefile).
ARDUINO_AVR_DIR = Path("/usr/share/arduino/hardware/arduino/avr")

#: specific force [g] in the sensor frame (3,) as a function of emulated time [s]
AccelFunction = Callable[[float], ArrayLike]


def repo_root() -> Path:
    """The source checkout holding ``firmware/`` and ``hil/``.

    ``STEWART_REPO`` overrides; otherwise the tree this package is in (an
    editable install).  Raises :class:`DependencyError` if neither has them.
    """
    env = os.environ.get("STEWART_REPO")
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parents[3])
    for c in candidates:
        if (c / "firmware" / "adxl335_stream" / "Makefile").is_file() and \
                (c / "hil" / "stewart_hil.c").is_file():
            return c
    raise DependencyError(
        "the HIL needs the source checkout (firmware/ and hil/); set STEWART_REPO to it or "
        "install stewart editable (pip install -e .) from the repository"
    )


def missing_hil_tools() -> list[str]:
    """Debian packages whose tools or headers are missing (empty if all present)."""
    missing: list[str] = []
    checks = [("gcc-avr", shutil.which("avr-gcc") is not None),
              ("binutils-avr", shutil.which("avr-objcopy") is not None),
              ("avr-libc", Path("/usr/lib/avr/include/avr/io.h").is_file()),
              ("libsimavr-dev", Path("/usr/include/simavr/sim_avr.h").is_file()),
              ("libelf-dev", Path("/usr/include/libelf.h").is_file()
               or Path("/usr/include/gelf.h").is_file()),
              ("gcc", shutil.which("gcc") is not None),
              ("make", shutil.which("make") is not None)]
    for pkg, ok in checks:
        if not ok:
            missing.append(pkg)
    return missing


@dataclass(frozen=True, kw_only=True)
class HilArtifacts:
    """Paths of the built firmware ELF and harness executable."""

    elf: Path
    harness: Path


def missing_arduino_core() -> list[str]:
    """``[ARDUINO_CORE_PACKAGE]`` if the Arduino AVR core is missing, else ``[]``."""
    present = (ARDUINO_AVR_DIR / "cores" / "arduino" / "Arduino.h").is_file()
    return [] if present else [ARDUINO_CORE_PACKAGE]


def _make(directory: Path, what: str, build_dir: Path | None,
          target: str | None = None) -> None:
    cmd = ["make", "-C", str(directory)]
    if target is not None:
        cmd.append(target)
    if build_dir is not None:
        cmd.append(f"BUILD={build_dir}")
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    except FileNotFoundError as exc:
        raise DependencyError("make is missing; sudo apt-get install make") from exc
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
        raise SensorError(f"building the {what} failed ({' '.join(cmd)}):\n{tail}")


def build_hil(root: Path | None = None, *, build_dir: Path | None = None) -> HilArtifacts:
    """Build firmware and harness with their Makefiles (quick when up to date).

    ``build_dir``: build into ``build_dir/firmware`` and ``build_dir/hil``
    instead of the source trees' ``build/`` (a fresh directory forces a full
    build from source).  Raises :class:`DependencyError` naming the Debian
    packages when the toolchain is missing, :class:`SensorError` when a build
    fails.
    """
    missing = missing_hil_tools()
    if missing:
        raise DependencyError(
            "the simavr HIL needs the Debian packages " + " ".join(missing)
            + f": sudo apt-get install {' '.join(missing)} (or run scripts/install-system-deps.sh"
            " as root)"
        )
    base = root or repo_root()
    fw_dir = base / "firmware" / "adxl335_stream"
    hil_dir = base / "hil"
    fw_build = None if build_dir is None else Path(build_dir).resolve() / "firmware"
    hil_build = None if build_dir is None else Path(build_dir).resolve() / "hil"
    _make(fw_dir, "firmware", fw_build)
    _make(hil_dir, "HIL harness", hil_build)
    arts = HilArtifacts(elf=(fw_build or fw_dir / "build") / "adxl335_stream.elf",
                        harness=(hil_build or hil_dir / "build") / "stewart_hil")
    for p in (arts.elf, arts.harness):
        if not p.is_file():
            raise SensorError(f"the build did not produce {p}")
    return arts


def build_as_arduino_ide(root: Path | None = None, *, build_dir: Path | None = None) -> Path:
    """Build the firmware folder as the Arduino IDE builds the sketch; return the ELF.

    ``make arduino`` in ``firmware/adxl335_stream`` (the IDE's platform.txt
    recipes for the Mega 2560 against Debian's Arduino AVR core; its comment
    lists the one deviation).  The ELF runs on the HIL like the Makefile's.
    ``build_dir``: build into ``build_dir/firmware/arduino``.  Raises
    :class:`DependencyError` naming the Debian packages when the toolchain or
    the core is missing, :class:`SensorError` when the build fails.
    """
    missing = [p for p in missing_hil_tools() if p in ("gcc-avr", "binutils-avr", "avr-libc",
                                                        "make")] + missing_arduino_core()
    if missing:
        raise DependencyError(
            "building the sketch as the Arduino IDE does needs the Debian packages "
            + " ".join(missing) + f": sudo apt-get install {' '.join(missing)}"
        )
    fw_dir = (root or repo_root()) / "firmware" / "adxl335_stream"
    fw_build = None if build_dir is None else Path(build_dir).resolve() / "firmware"
    _make(fw_dir, "sketch as the Arduino IDE builds it", fw_build, target="arduino")
    elf = (fw_build or fw_dir / "build") / "arduino" / "adxl335_stream.ino.elf"
    if not elf.is_file():
        raise SensorError(f"the build did not produce {elf}")
    return elf


@dataclass(frozen=True, kw_only=True, slots=True)
class TimedFrame:
    """A frame as the firmware sent it: emulated time of its last byte [s],
    the cycle, and the decoded frame."""

    t_s: float
    cycle: int
    frame: Frame


@dataclass(frozen=True, kw_only=True)
class HilConfig:
    """Settings of a :class:`HilHarness`.

    Attributes
    ----------
    model: the ADXL335 part whose voltages drive ADC0..2.
    tilt: roll/pitch [rad] of the sensor vs emulated time [s] (ignored if
        ``accel`` is given).
    accel: specific force [g] (3,) vs emulated time [s].
    seed: noise seed; None = noise-free voltages.
    voltage_step_s: emulated time between voltage updates [s].
    realtime: pace to the wall clock (live use) instead of running flat out.
    trace_uart: stamp every UART byte with its cycle (needed by
        :meth:`HilHarness.advance`; off in realtime mode).
    aref_mv: AREF of the emulated board [mV] (the 3.3 V rail).
    """

    model: Adxl335Model = field(default_factory=Adxl335Model)
    tilt: TiltFunction = paper_tilt
    accel: AccelFunction | None = None
    seed: int | None = 0
    voltage_step_s: float = 0.001
    realtime: bool = False
    trace_uart: bool = True
    aref_mv: int = 3300

    def __post_init__(self) -> None:
        if not 1e-5 <= self.voltage_step_s <= 0.1:
            raise InputError(f"voltage_step_s {self.voltage_step_s} must be within 10 µs-0.1 s")
        if not 1000 <= self.aref_mv <= 5000:
            raise InputError(f"aref_mv {self.aref_mv} must be within 1000-5000 mV")
        if abs(self.aref_mv - 1000 * self.model.supply_v) > 1:
            raise InputError(
                f"aref_mv {self.aref_mv} differs from the sensor supply "
                f"{self.model.supply_v * 1000:.0f} mV: the wiring is ratiometric (AREF on the "
                "sensor's 3.3 V rail)"
            )


class HilHarness:
    """The simavr harness as a subprocess (see the module doc)."""

    def __init__(self, config: HilConfig | None = None, *,
                 artifacts: HilArtifacts | None = None) -> None:
        self.config = config or HilConfig()
        self._arts = artifacts
        self._proc: subprocess.Popen[str] | None = None
        self._stderr: IO[str] | None = None
        self._pty = ""
        self._freq = F_CPU_HZ
        self._cycle = 0       # emulated cycle reached (last AT)
        self._fed_cycle = -1  # last cycle a V line was sent for
        self._run_sent = 0    # last RUN cycle sent
        self._rng = np.random.default_rng(self.config.seed) if self.config.seed is not None \
            else None
        self._tilt: TiltFunction = self.config.tilt
        self._accel: AccelFunction | None = self.config.accel
        self._decoder = FrameDecoder()
        self.frames: list[TimedFrame] = []
        self._feeder: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()

    # ---- life cycle ----
    def __enter__(self) -> HilHarness:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def pty_path(self) -> str:
        """The pty the firmware's UART0 is on (open it with SensorLink)."""
        if not self._pty:
            raise InputError("the HIL harness is not started; call start() first")
        return self._pty

    @property
    def frequency_hz(self) -> int:
        """Emulated CPU clock [Hz]."""
        return self._freq

    @property
    def emulated_time_s(self) -> float:
        """Emulated time reached [s]."""
        return self._cycle / self._freq

    def clock(self) -> float:
        """Emulated time [s]; pass as ``clock=`` to SensorLink in fast mode."""
        return self.emulated_time_s

    def start(self) -> None:
        """Build if needed, start the harness and wait for its pty."""
        if self._proc is not None:
            return
        arts = self._arts or build_hil()
        self._arts = arts
        cmd = [str(arts.harness), f"--aref-mv={self.config.aref_mv}"]
        if self.config.realtime:
            cmd.append("--realtime")
        if self.config.trace_uart and not self.config.realtime:
            cmd.append("--trace-uart")
        cmd.append(str(arts.elf))
        self._stderr = tempfile.TemporaryFile(mode="w+", encoding="utf-8")
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=self._stderr, text=True, bufsize=1)
        try:
            line = self._readline()
            parts = line.split()
            if len(parts) != 3 or parts[0] != "READY":
                raise SensorError(f"the HIL harness did not start: {line!r}; "
                                  f"{self._stderr_tail()}")
            self._pty = parts[1]
            self._freq = int(parts[2])
            if self.config.realtime:
                self._stop.clear()
                self._feeder = threading.Thread(target=self._feed_realtime, daemon=True,
                                                name="stewart-hil-feeder")
                self._feeder.start()
        except BaseException:
            # `with HilHarness(...)` never reaches __exit__ when start() raises:
            # reap the harness here, or it outlives its owner
            self.stop()
            raise

    def stop(self) -> None:
        """Stop the harness (idempotent)."""
        self._stop.set()
        proc, self._proc = self._proc, None
        if proc is not None:
            try:
                if proc.stdin is not None:
                    proc.stdin.write("QUIT\n")
                    proc.stdin.flush()
                    proc.stdin.close()
            except (BrokenPipeError, OSError, ValueError):
                pass
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=3.0)
        if self._feeder is not None:
            # it sees EOF on the harness's stdout and ends; only then close that pipe
            self._feeder.join(timeout=3.0)
            self._feeder = None
        if proc is not None and proc.stdout is not None:
            proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def _stderr_tail(self) -> str:
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        text = self._stderr.read().strip()
        return "harness stderr: " + (text[-800:] if text else "(empty)")

    def _readline(self, proc: subprocess.Popen[str] | None = None) -> str:
        proc = proc or self._proc
        if proc is None or proc.stdout is None:
            raise SensorError("the HIL harness is not running")
        try:
            line = proc.stdout.readline()
        except ValueError as exc:  # closed by stop()
            raise SensorError("the HIL harness was stopped") from exc
        if not line:
            code = proc.poll()
            raise SensorError(f"the HIL harness exited (code {code}); {self._stderr_tail()}")
        return line.rstrip("\n")

    def _send(self, text: str, proc: subprocess.Popen[str] | None = None) -> None:
        proc = proc or self._proc
        if proc is None or proc.stdin is None:
            raise SensorError("the HIL harness is not running")
        try:
            proc.stdin.write(text)
            proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError) as exc:
            raise SensorError(f"the HIL harness stopped: {exc}; {self._stderr_tail()}") from exc

    # ---- inputs ----
    def set_tilt(self, tilt: TiltFunction) -> None:
        """Use ``tilt`` (roll, pitch [rad] vs emulated time [s]) from now on."""
        with self._lock:
            self._tilt = tilt
            self._accel = None

    def set_accel(self, accel: AccelFunction) -> None:
        """Use ``accel`` (specific force [g] (3,) vs emulated time [s]) from now on."""
        with self._lock:
            self._accel = accel

    def millivolts_at(self, t_s: float) -> tuple[int, int, int]:
        """Integer millivolts on ADC0..2 at emulated time ``t_s`` [s] (with noise)."""
        with self._lock:
            accel = self._accel
            tilt = self._tilt
        g: Array
        if accel is not None:
            g = np.asarray(accel(t_s), dtype=np.float64)
        else:
            roll, pitch = tilt(t_s)
            g = gravity_from_tilt(roll, pitch)
        v = self.config.model.volts_from_accel(g, self._rng)
        mv = np.clip(np.rint(v * 1000.0), 0, self.config.aref_mv).astype(int)
        return int(mv[0]), int(mv[1]), int(mv[2])

    def _voltage_lines(self, end_cycle: int) -> str:
        step = max(1, int(round(self.config.voltage_step_s * self._freq)))
        c = 0 if self._fed_cycle < 0 else self._fed_cycle + step
        out = []
        while c <= end_cycle:
            mv = self.millivolts_at(c / self._freq)
            out.append(f"V {c} {mv[0]} {mv[1]} {mv[2]}\n")
            self._fed_cycle = c
            c += step
        return "".join(out)

    # ---- fast mode ----
    def advance(self, duration_s: float) -> list[TimedFrame]:
        """Emulate ``duration_s`` [s] more (rounded to whole CPU cycles, at
        least one: a caller that advances "up to" a time that falls between two
        cycles must not be left in place, looping); return the frames completed
        in it.

        Works in sub-chunks of at most 2000 voltage updates, so neither pipe to
        the harness ever holds much (no deadlock, no queue overflow).
        """
        if self.config.realtime:
            raise InputError("advance() is for fast mode; this harness runs in realtime")
        if not duration_s > 0 or not math.isfinite(duration_s):
            raise InputError(f"duration_s {duration_s} must be a finite time > 0 s")
        end = self._cycle + max(1, int(round(duration_s * self._freq)))
        step = max(1, int(round(self.config.voltage_step_s * self._freq)))
        new: list[TimedFrame] = []
        while self._cycle < end:
            stop = min(end, self._cycle + 2000 * step)
            new.extend(self._advance_to(stop))
        self.frames.extend(new)
        return new

    def _advance_to(self, end: int) -> list[TimedFrame]:
        self._run_sent = end
        self._send(self._voltage_lines(end) + f"RUN {end}\n")
        new: list[TimedFrame] = []
        while True:
            line = self._readline()
            if line.startswith("T "):
                _, cyc, byte = line.split()
                for fr in self._decoder.feed(bytes((int(byte),))):
                    c = int(cyc)
                    new.append(TimedFrame(t_s=c / self._freq, cycle=c, frame=fr))
            elif line.startswith("AT "):
                self._cycle = int(line.split()[1])
                return new
            elif line.startswith("ERR "):
                raise SensorError(f"the HIL harness refused a command: {line[4:]}")

    # ---- realtime mode ----
    def _feed_realtime(self) -> None:
        proc = self._proc
        chunk = max(1, int(0.01 * self._freq))
        outstanding = 0
        try:
            while not self._stop.is_set():
                while outstanding < 3:
                    end = self._run_sent + chunk
                    self._run_sent = end
                    self._send(self._voltage_lines(end) + f"RUN {end}\n", proc)
                    outstanding += 1
                line = self._readline(proc)
                if line.startswith("AT "):
                    self._cycle = int(line.split()[1])
                    outstanding -= 1
        except SensorError:
            if not self._stop.is_set():
                raise
