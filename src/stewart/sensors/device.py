"""A simulated sensor device in a child process of its own.

A device is not a thread of the host: the pure-Python firmware emulator
(:class:`~stewart.sensors.emulator.SensorEmulator`) wakes every ≤ 2 ms, and
the HIL harness's feeder (:class:`~stewart.sensors.hil.HilHarness`) computes
ADC voltages every 10 ms of emulated time.  In the process of a 1 kHz control
loop either one competes for the interpreter lock; on the slower machines of
our kind that doubled a bare ``mj_step``'s median and cost ticks of 2–5 ms
(docs/performance.md, "live teleoperation").  :class:`DeviceProcess` runs the
device in ``python -m stewart.sensors.device`` instead, as the real board is
another computer: the host only opens the pty it reports.

The parent talks to the child over a socket pair (pickled requests): ``call``
a method, ``get`` an attribute.  The child ignores Ctrl-C (the parent owns
its life) and stops when asked or when the connection closes (the parent
died).  Arguments and results must be picklable (a tilt function must be a
module-level function such as :func:`~stewart.sensors.emulator.paper_tilt`).
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
from multiprocessing.connection import Connection
from typing import Any, Literal

from ..errors import SensorError

__all__ = ["DeviceKind", "DeviceProcess"]

#: What the child runs: the firmware emulator or the HIL harness.
DeviceKind = Literal["emulator", "hil"]

#: How long a child may take to start its device and report it [s] (the HIL
#: harness may build the firmware and the harness first).
START_TIMEOUT_S = 120.0


class DeviceProcess:
    """A :class:`SensorEmulator` or :class:`HilHarness` in a child process.

    ``DeviceProcess("emulator", EmulatorConfig(...))``; :meth:`start` returns
    once the device runs; :meth:`call` and :meth:`get` reach it; :meth:`stop`
    ends it (idempotent).  Errors raised in the child come back as
    :class:`SensorError` with the child's message.
    """

    def __init__(self, kind: DeviceKind, config: Any) -> None:
        if kind not in ("emulator", "hil"):
            raise SensorError(f"device kind {kind!r} must be 'emulator' or 'hil'")
        self.kind: DeviceKind = kind
        self.config = config
        self._child: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return self._conn is not None

    def start(self) -> None:
        """Start the child and its device (raises :class:`SensorError` if it fails)."""
        if self._child is not None:
            return
        ours, theirs = socket.socketpair()
        try:
            self._child = subprocess.Popen(
                [sys.executable, "-m", "stewart.sensors.device", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        try:
            self._conn.send((self.kind, self.config))
            self._reply(START_TIMEOUT_S)
        except BaseException:
            # any failure (also OSError, Ctrl-C) before the caller owns the
            # child: reap it here, since `with` never reaches __exit__
            self.stop()
            raise

    def _reply(self, timeout_s: float) -> Any:
        conn = self._conn
        if conn is None:
            raise SensorError(f"the {self.kind} process is not running; call start() first")
        try:
            if not conn.poll(timeout_s):
                raise SensorError(f"the {self.kind} process did not answer within "
                                  f"{timeout_s:.0f} s")
            ok, value = conn.recv()
        except (EOFError, OSError) as exc:
            code = self._child.poll() if self._child is not None else None
            raise SensorError(f"the {self.kind} process ended (exit code {code})") from exc
        if not ok:
            raise SensorError(f"the {self.kind} process failed: {value}")
        return value

    def call(self, method: str, *args: Any, timeout_s: float = 10.0) -> Any:
        """``device.method(*args)`` in the child; returns its result."""
        if self._conn is None:
            raise SensorError(f"the {self.kind} process is not running; call start() first")
        self._conn.send(("call", method, args))
        return self._reply(timeout_s)

    def get(self, attribute: str, *, timeout_s: float = 10.0) -> Any:
        """``device.attribute`` in the child."""
        if self._conn is None:
            raise SensorError(f"the {self.kind} process is not running; call start() first")
        self._conn.send(("get", attribute, ()))
        return self._reply(timeout_s)

    def stop(self) -> None:
        """Stop the device and the child (idempotent)."""
        conn, child = self._conn, self._child
        self._conn = self._child = None
        if conn is not None:
            try:
                conn.send(("stop", "", ()))
            except OSError:
                pass
            conn.close()
        if child is not None:
            try:
                child.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait(timeout=5.0)

    def __enter__(self) -> DeviceProcess:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _make_device(kind: DeviceKind, config: Any) -> Any:
    if kind == "emulator":
        from .emulator import SensorEmulator
        return SensorEmulator(config)
    from .hil import HilHarness
    return HilHarness(config)


def _serve(conn: Connection) -> None:
    """The child: run the device, answer requests until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    kind, config = conn.recv()
    try:
        device = _make_device(kind, config)
        device.start()
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises
        conn.send((False, f"{type(exc).__name__}: {exc}"))
        return
    conn.send((True, None))
    try:
        while True:
            try:
                what, name, args = conn.recv()
            except (EOFError, OSError):
                return
            if what == "stop":
                return
            try:
                value = getattr(device, name)
                reply = (True, value(*args) if what == "call" else value)
            except Exception as exc:  # noqa: BLE001 - reported to the parent
                reply = (False, f"{type(exc).__name__}: {exc}")
            conn.send(reply)
    finally:
        device.stop()


if __name__ == "__main__":  # the child of DeviceProcess.start
    _serve(Connection(int(sys.argv[1])))
