"""Validate before move: the whole precomputed trajectory is checked in one
batch by ``Supervisor.start`` before anything moves (docs/safety.md, "What is
checked, and when"): finite, every pose against the workspace, the per-tick
checks along it (leg speeds, accelerations, steps; the first row against
where the platform is) and the inverse-dynamics forces it needs."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._types import Array
from ..control.base import LegReference
from ..design import PlatformDesign
from ..errors import StewartError
from ..kernels import all_finite
from ..kinematics import inverse_kinematics, leg_accelerations, leg_rates
from ..trajectory import ReferenceSample
from ..workspace import check_pose
from .limits import SafetyLimits
from .monitors import ReferenceScreen

__all__ = ["Refusal", "BatchValidator"]

#: Why a trajectory is refused: the message and its values (JSON-friendly).
Refusal = tuple[str, dict[str, Any]]


class BatchValidator:
    """The batch check of :meth:`~stewart.safety.Supervisor.start` (uses the
    supervisor's ``screen`` for its limits and the per-tick kernel)."""

    def __init__(self, design: PlatformDesign, screen: ReferenceScreen) -> None:
        self.design = design
        self.screen = screen

    @staticmethod
    def rows(batch: ReferenceSample) -> tuple[Array, Array, Array, bool] | str:
        """Copies of pose, twist, twist_dot as (N, 6) rows and whether it is one
        live sample; or what is wrong with their shapes."""
        # copies: what was validated must be what is compared against later
        pose = np.array(batch.pose, dtype=np.float64)
        twist = np.array(batch.twist, dtype=np.float64)
        twist_dot = np.array(batch.twist_dot, dtype=np.float64)
        shapes = (pose.shape, twist.shape, twist_dot.shape)
        if pose.ndim not in (1, 2) or any(sh != pose.shape or sh[-1:] != (6,)
                                           for sh in shapes):
            return (f"the reference must be pose, twist and twist_dot of one shape (6,) "
                    f"or (N, 6), got {shapes}")
        return (pose.reshape(-1, 6), twist.reshape(-1, 6), twist_dot.reshape(-1, 6),
                pose.ndim == 1)

    @staticmethod
    def leg_rows(legs: tuple[Any, Any, Any], n: int) -> tuple[Array, Array, Array] | str:
        """Copies of the caller's leg lengths, rates and accelerations of ``n``
        rows as (n, 6) float64 (what was screened must be what the per-tick
        screen later takes as proven); or what is wrong with their shapes."""
        want = (f"the leg lengths, rates and accelerations given with the trajectory "
                f"must each be numbers of shape ({n}, 6)")
        try:
            arrays = tuple(np.array(a, dtype=np.float64) for a in legs)
        except (TypeError, ValueError) as exc:
            return f"{want} ({exc})"
        if len(arrays) != 3 or any(a.shape != (n, 6) for a in arrays):
            return f"{want}, got {[a.shape for a in arrays]}"
        lengths, rates, accs = arrays
        return lengths, rates, accs

    @staticmethod
    def non_finite_sample(t: Array, parts: list[Array]) -> Refusal:
        """The first sample of a trajectory (times ``t``) with a non-finite value."""
        bad = ~np.all(np.isfinite(np.concatenate(parts, axis=-1)), axis=-1)
        k = int(np.argmax(bad.reshape(-1)))
        tk = float(t.reshape(-1)[k])
        msg = (f"sample {k} (t = {tk:.3f} s): the reference is not finite "
               f"(pose {parts[0].reshape(-1, 6)[k].tolist()}); a non-finite reference is "
               "never executed")
        return msg, {"sample": k, "t_s": tk, "check": "non_finite"}

    def check(self, t0: float, P: Array, T: Array, D: Array, here: LegReference,
              limits: SafetyLimits, legs: tuple[Array, Array, Array] | None = None
              ) -> Refusal | Array:
        """Why the trajectory (rows from ``t0`` [s] at the loop period, starting
        from the platform at ``here``) is refused, or, if it passes, the leg
        lengths (N, 6) [m] it was checked with (what the per-tick screen may
        take as proven, docs/safety.md).

        ``legs``: the rows' leg lengths [m], rates [m/s] and accelerations
        [m/s²] as the caller computed them for its controller (copies of
        :meth:`rows`' kind), screened instead of computed again; None:
        computed here (docs/safety.md, "What the batch proves and what is
        still checked per tick")."""
        dt = limits.loop_period

        def when(k: int) -> str:
            return f"sample {k} (t = {t0 + k * dt:.3f} s)"

        if not (P.shape == T.shape == D.shape and P.shape[0] >= 1):
            return (f"pose, twist and twist_dot must have the same shape (N, 6), got "
                    f"{P.shape}, {T.shape}, {D.shape}", {})
        for name, arr in (("pose", P), ("twist", T), ("twist_dot", D)):
            if not all_finite(arr):
                k = int(np.argmax(~np.all(np.isfinite(arr), axis=1)))
                return (f"{when(k)}: {name} is not finite ({arr[k].tolist()}); a non-finite "
                        "reference is never executed",
                        {"sample": k, "t_s": t0 + k * dt, "check": "non_finite"})
        chk = check_pose(self.design, P, self.screen.workspace)
        if not chk.all_valid:
            k = int(np.argmax(~chk.valid))
            return (f"{when(k)}: {chk.reason(k)}",
                    {"sample": k, "t_s": t0 + k * dt, "check": f"workspace:{chk.reasons[k]}"})
        if legs is None:
            lengths = inverse_kinematics(self.design, P)
            rates = leg_rates(self.design, P, T)
            accs = leg_accelerations(self.design, P, T, D)
        else:
            lengths, rates, accs = legs
        screen = self.screen
        code = screen.batch(lengths, rates, accs, P, T, D, here.pose, here.lengths)
        if code != 0:
            info = screen.info
            k = int(info[4])
            res = screen.describe(code, float(info[0]), float(info[1]), int(info[2]))
            return (f"{when(k)}: {res.message}",
                    {"sample": k, "t_s": t0 + k * dt, "check": res.check,
                     "value": res.value, "limit": res.limit, "leg": res.leg})
        problem = self._check_forces(t0, P, T, D, limits)
        return lengths if problem is None else problem

    def _check_forces(self, t0: float, P: Array, T: Array, D: Array,
                      limits: SafetyLimits) -> Refusal | None:
        """The inverse-dynamics forces along the trajectory against the force limit."""
        from ..dynamics import inverse_dynamics

        dt = limits.loop_period
        force = limits.force(self.design)
        try:
            F = inverse_dynamics(self.design, P, T, D)
        except StewartError as exc:
            return (f"the inverse dynamics along the trajectory failed: {exc}", {})
        over = np.abs(F) > force
        if np.any(over):
            k, leg = (int(v) for v in np.argwhere(over)[0])
            return (f"sample {k} (t = {t0 + k * dt:.3f} s): leg {leg} needs {F[k, leg]:.1f} N "
                    f"(inverse dynamics), beyond the force limit {force:.1f} N; slow the "
                    "trajectory down",
                    {"sample": k, "t_s": t0 + k * dt, "check": "force", "leg": leg,
                     "value": float(F[k, leg]), "limit": force})
        return None
