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

import math
from typing import Any, NoReturn

import numpy as np

from .._types import Array
from ..errors import PlantDivergenceError
from .mujoco_model import WARNING_NAMES, MujocoModel

__all__ = ["DivergenceMonitor", "STATUS_OK", "STATUS_WARNED", "STATUS_NON_FINITE"]

#: Status codes of a compiled check (the plant's measurement kernel): all well,
#: a MuJoCo warning counter is nonzero, the state is non-finite.
STATUS_OK, STATUS_WARNED, STATUS_NON_FINITE = 0, 1, 2


class DivergenceMonitor:
    """Watches one ``MjData`` of a :class:`~stewart.plants.mujoco_model.MujocoModel`.

    Parameters
    ----------
    mj: the compiled model (for the addresses used in the state text).
    data: the ``mujoco.MjData`` being stepped.
    home_lengths: the design's home leg lengths [m], (6,) (leg length = home
        length + slide offset).

    Each check either returns or raises :class:`~stewart.errors.PlantDivergenceError`;
    after a raise :attr:`diverged` holds what happened until :meth:`clear`.
    """

    def __init__(self, mj: MujocoModel, data: Any, home_lengths: Array) -> None:
        self.mj = mj
        self.data = data
        self.warnings = data.warning.number  # live view of the counters
        self._home = home_lengths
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
        q = np.asarray(d.qpos)
        fq = self.mj.free_qadr
        lengths = self._home + q[self.mj.slide_qadr]
        with np.errstate(all="ignore"):
            pos_mm = np.round(q[fq:fq + 3] * 1e3, 3).tolist()
            len_mm = np.round(lengths * 1e3, 3).tolist()
            speed = float(np.max(np.abs(d.qvel))) if np.all(np.isfinite(d.qvel)) else math.nan
        quat = np.round(q[fq + 3:fq + 7], 6).tolist()
        return (f"platform position {pos_mm} mm, quaternion {quat}, leg lengths {len_mm} mm, "
                f"max |qvel| {speed:.3g}, commanded forces "
                f"{np.round(np.asarray(d.ctrl), 3).tolist()} N")

    def _fail_warning(self, t0: float) -> NoReturn:
        d = self.data
        parts = []
        for k, count in enumerate(self.warnings.tolist()):
            if count:
                name = WARNING_NAMES[k] if k < len(WARNING_NAMES) else f"warning {k}"
                parts.append(f"{name} x{count} (info {int(d.warning[k].lastinfo)})")
        self.fail("MuJoCo warning " + ", ".join(parts), t0)
