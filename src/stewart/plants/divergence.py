"""Divergence checks of the MuJoCo plant: one place that knows when the
simulation is no longer valid and how to say so (docs/plants.md).

The simulation is invalid when MuJoCo raised a warning (its counters in
``mjData.warning``), when ``qpos``, ``qvel`` or ``qacc`` is non-finite, or
when the clock did not advance (MuJoCo's silent auto-reset, disabled in the
model, would set it back to 0).  Any of these raises
:class:`~stewart.errors.PlantDivergenceError` naming the time and the state,
and the plant then refuses to step until it is reset (the idea of dm_control's
``Physics.check_invalid_state``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any, NoReturn

import mujoco
import numpy as np

from .._types import Array
from ..errors import PlantDivergenceError
from .mujoco_model import WARNING_NAMES

__all__ = ["DivergenceMonitor", "STATUS_OK", "STATUS_WARNED", "STATUS_NON_FINITE",
           "route_mujoco_warnings"]

_log = logging.getLogger("stewart.plants.mujoco")


def _log_mujoco_warning(message: str) -> None:
    _log.warning("MuJoCo: %s", message)


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warning texts to the ``stewart.plants.mujoco`` logger
    instead of stdout and ``MUJOCO_LOG.TXT`` in the working directory.

    Process-wide (MuJoCo has one warning handler), so it leaves a handler
    that someone else installed alone.  The warning counters the plants
    check are kept by MuJoCo whatever the handler; MuJoCo calls the handler
    with the interpreter lock taken, also from inside a compiled step."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_log_mujoco_warning)

#: Status codes of a compiled check (the plant's measurement kernel): all well,
#: a MuJoCo warning counter is nonzero, the state is non-finite.
STATUS_OK, STATUS_WARNED, STATUS_NON_FINITE = 0, 1, 2


class DivergenceMonitor:
    """Watches one ``MjData`` of a MuJoCo plant (generated or external).

    Parameters
    ----------
    data: the ``mujoco.MjData`` being stepped.
    platform_state: returns the platform position [m] (3,), its orientation
        quaternion ``[w, x, y, z]``, the leg lengths [m] (6,) and the commanded
        leg forces [N] (6,) of ``data``'s state, for the error message (each
        plant knows where they are in its model).

    Each check either returns or raises :class:`~stewart.errors.PlantDivergenceError`;
    after a raise :attr:`diverged` holds what happened until :meth:`clear`.
    """

    def __init__(self, data: Any,
                 platform_state: Callable[[], tuple[Array, Array, Array, Array]]) -> None:
        route_mujoco_warnings()
        self.data = data
        self.warnings = data.warning.number  # live view of the counters
        self._platform_state = platform_state
        self.diverged: str | None = None

    def clear(self) -> None:
        """Forget an earlier divergence (the plant was reset)."""
        self.diverged = None

    def require_healthy(self) -> None:
        """Refuse to go on after a divergence until :meth:`clear`."""
        if self.diverged is not None:
            raise PlantDivergenceError(f"the MuJoCo plant diverged earlier ({self.diverged}); "
                                       "call reset() before stepping again")

    def check_warnings(self, t0: float) -> None:
        """Raise if a MuJoCo warning counter is nonzero (step from ``t0`` [s])."""
        if self.warnings.any():
            self._fail_warning(t0)

    def check_clock(self, t0: float, t1: float) -> None:
        """Raise unless the time went forward from ``t0`` to ``t1`` [s]."""
        if not t1 > t0:
            self.fail(f"the clock went from t = {t0:.6f} s to t = {t1:.6f} s (MuJoCo reset "
                      "the state?)", t0)

    def check_status(self, status: int, t0: float) -> None:
        """Raise for a nonzero status of a compiled check (``STATUS_*``)."""
        if status:
            if status == STATUS_WARNED:
                self._fail_warning(t0)
            self.fail("non-finite state (qpos, qvel or qacc)", t0)

    def fail(self, what: str, t0: float) -> NoReturn:
        """Record the divergence and raise with ``what``, the time and the state."""
        msg = (f"MuJoCo plant diverged in the step from t = {t0:.6f} s (MuJoCo time "
               f"{float(self.data.time):.6f} s): {what}; state: {self.state_text()}. "
               "Lower the forces or the gains, or check the design")
        self.diverged = f"at t = {t0:.6f} s: {what}"
        raise PlantDivergenceError(msg)

    def state_text(self) -> str:
        """The platform position [mm], quaternion, leg lengths [mm], max |qvel|
        and commanded forces [N], for the error message."""
        d = self.data
        position, quat, lengths, forces = self._platform_state()
        with np.errstate(all="ignore"):
            pos_mm = np.round(np.asarray(position) * 1e3, 3).tolist()
            len_mm = np.round(np.asarray(lengths) * 1e3, 3).tolist()
            speed = float(np.max(np.abs(d.qvel))) if np.all(np.isfinite(d.qvel)) else math.nan
        quat = np.round(np.asarray(quat), 6).tolist()
        return (f"platform position {pos_mm} mm, quaternion {quat}, leg lengths {len_mm} mm, "
                f"max |qvel| {speed:.3g}, commanded forces "
                f"{np.round(np.asarray(forces), 3).tolist()} N")

    def _fail_warning(self, t0: float) -> NoReturn:
        d = self.data
        parts = []
        for k, count in enumerate(self.warnings.tolist()):
            if count:
                name = WARNING_NAMES[k] if k < len(WARNING_NAMES) else f"warning {k}"
                parts.append(f"{name} x{count} (info {int(d.warning[k].lastinfo)})")
        self.fail("MuJoCo warning " + ", ".join(parts), t0)
