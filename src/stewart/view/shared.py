"""The newest tick, handed from the control loop's process to the view's
process through shared memory (docs/operator-view.md, "Two processes").

One writer (the loop's :class:`~stewart.view.live.LiveTap`, on the control
thread), one reader (the view's publisher, ≤ 30 times a second).  The writer
never waits and takes no lock: it is a *seqlock* — the sequence counter is
odd while a tick is being written and even once it is complete; the reader
copies the block and keeps the copy only if the counter was even and the
same before and after (else it tries again, and after a few tries shows the
previous frame).  Each counter store is one aligned 8-byte store; x86-64
keeps stores and loads in order, so a kept copy is never torn there.  On a
weakly ordered CPU a torn copy could in principle pass the check: the view
would then draw one mixed frame — it is a display, nothing reads it back
into the loop.

The block lives in an anonymous memory file (``memfd``; a deleted temporary
file where there is none) whose descriptor the child inherits: no name in
``/dev/shm`` to leak when a process is killed.  A second, separate cache
line holds what the view writes back: the frames it published and a
liveness stamp (its ``time.perf_counter()``; the loop's process watches it,
docs/safety.md "operator's page lost").
"""

from __future__ import annotations

import mmap
import os
import tempfile
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._types import Array
from .app import STATE_CODES

if TYPE_CHECKING:
    from ..loop import TickSnapshot

__all__ = ["SnapshotBlock", "Frame", "GAINS_MAX"]

#: Gains carried per tick at most [values] (the adaptive PID has 18).
GAINS_MAX = 96
# int64 header: sequence, ticks, state code, events recorded, gains carried
_H = 8
# float64 data: t, then pose, pose_desired, leg_lengths, leg_lengths_desired,
# forces_applied (6 each), then the gains
_D = 1 + 5 * 6 + GAINS_MAX
# float64 slots the view writes back (own cache line): published, alive stamp
_C = 8
_SIZE = 8 * (_H + _D) + 64 + 8 * _C
_STATE_NAMES = {code: name for name, code in STATE_CODES.items()}


@dataclass(frozen=True)
class Frame:
    """One tick as the view reads it (SI units; see TickSnapshot)."""

    ticks: int
    t_s: float
    state: str
    n_events: int
    pose: Array
    pose_desired: Array
    leg_lengths: Array
    leg_lengths_desired: Array
    forces_applied: Array
    gains: Array | None


def _anonymous_file() -> int:
    if hasattr(os, "memfd_create"):
        return os.memfd_create("stewart-view", 0)
    with tempfile.TemporaryFile() as f:  # unlinked at once: only the descriptor stays
        return os.dup(f.fileno())


class SnapshotBlock:
    """The shared block (see the module doc).  ``SnapshotBlock()`` creates it
    (:attr:`fd` to pass to the child); ``SnapshotBlock(fd)`` maps an inherited one."""

    def __init__(self, fd: int | None = None) -> None:
        if fd is None:
            fd = _anonymous_file()
            os.ftruncate(fd, _SIZE)
        self.fd = fd
        self._mm = mmap.mmap(fd, _SIZE)
        self._h = np.frombuffer(self._mm, np.int64, _H, 0)
        self._d = np.frombuffer(self._mm, np.float64, _D, 8 * _H)
        self._c = np.frombuffer(self._mm, np.float64, _C, 8 * (_H + _D) + 64)
        self._seq = int(self._h[0])

    # ------------------------------------------------------------ the loop's side

    def write(self, snap: TickSnapshot, ticks: int, n_events: int) -> None:
        """Publish ``snap`` (the control thread; a few µs, never waits)."""
        h, d = self._h, self._d
        seq = self._seq + 1
        h[0] = seq  # odd: being written
        d[0] = snap.t_s
        d[1:7] = snap.pose
        d[7:13] = snap.pose_desired
        d[13:19] = snap.leg_lengths
        d[19:25] = snap.leg_lengths_desired
        d[25:31] = snap.forces_applied
        g = snap.gains
        n = -1
        if g is not None:
            flat = g.reshape(-1)
            n = min(flat.size, GAINS_MAX)
            d[31:31 + n] = flat[:n]
        h[1] = ticks
        h[2] = STATE_CODES.get(snap.state, -2)
        h[3] = n_events
        h[4] = n
        self._seq = seq + 1
        h[0] = seq + 1  # even: complete

    @property
    def published(self) -> int:
        """Frames the view has published (written by the view)."""
        return int(self._c[0])

    @property
    def alive_at(self) -> float:
        """The view's last liveness stamp (``time.perf_counter()`` [s]; 0 before its first)."""
        return float(self._c[1])

    # ------------------------------------------------------------ the view's side

    def read(self, tries: int = 50) -> Frame | None:
        """The newest complete tick (None before the first, or if the writer
        kept the block busy for every try)."""
        h, d = self._h, self._d
        for _ in range(tries):
            s1 = int(h[0])
            if s1 == 0:
                return None
            if s1 & 1:
                time.sleep(0)
                continue
            head = h.copy()
            data = d.copy()
            if int(h[0]) != s1:
                continue
            n = int(head[4])
            return Frame(ticks=int(head[1]), t_s=float(data[0]),
                         state=_STATE_NAMES.get(int(head[2]), "?"), n_events=int(head[3]),
                         pose=data[1:7], pose_desired=data[7:13], leg_lengths=data[13:19],
                         leg_lengths_desired=data[19:25], forces_applied=data[25:31],
                         gains=None if n < 0 else data[31:31 + n])
        return None

    def set_published(self, published: int) -> None:
        """The view: its frame count."""
        self._c[0] = published

    def stamp(self) -> None:
        """The view: its liveness stamp (now)."""
        self._c[1] = time.perf_counter()

    def close(self) -> None:
        """Close the descriptor (idempotent).  The mapping itself stays until
        the block is garbage (a late write of the tap lands in it harmlessly)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1
