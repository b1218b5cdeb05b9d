"""Fixed-gain leg-space PID baseline.

Per leg, ``u = −(K_P e + K_D ė + K_I ∫e) + F_ff`` with ``e = l − l_d``: the
paper's adaptive law with its adaptation switched off (``γ = 0``) and fixed,
hand-picked gains, so it runs on the same kernel (:mod:`stewart.control.adaptive`).
The optional feedforward is the model's static leg forces at the desired pose
(gravity compensation).

Default gains (SI): ``K_P = 20 000 N/m``, ``K_D = 600 N·s/m``,
``K_I = 100 000 N/(m·s)``, integrator clamped at ±5 mm·s.  ``K_P`` is 11–15×
the platform's negative leg-space gravity stiffness (≈ 1.3–1.8 kN/m, below
which a leg-space P gain cannot hold the platform); with leg-space inertias of
1.3–3 kg the loop's natural frequency is ≈ 80–120 rad/s, and ``K_D`` is ¼ of
the 1 kHz sampled-data limit ``2 m_min/Δt ≈ 2 600 N·s/m``
(docs/derivations_control.md §4, §6, §8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._types import Array
from ..checks import check_non_negative, check_positive
from ..errors import InputError
from .adaptive import (
    UNIT_SCALE,
    PaperAdaptivePID,
    PaperAdaptivePIDParams,
)
from .base import ControllerParams, LegReference

if TYPE_CHECKING:
    from ..design import PlatformDesign
    from ..plants.base import Measurement

__all__ = ["PIDParams", "PID"]


@dataclass(frozen=True, kw_only=True)
class PIDParams(ControllerParams):
    """Fixed PID gains (SI).

    Attributes
    ----------
    kp: proportional gain [N/m] ≥ 0.
    kd: derivative gain [N·s/m] ≥ 0.
    ki: integral gain [N/(m·s)] ≥ 0.
    integrator_limit: clamp on ``|∫e|`` [m·s] > 0.
    gravity_feedforward: add the model's static leg forces at the desired pose.
    model_design: the design the feedforward uses (default: the plant's).
    """

    name: ClassVar[str] = "pid"

    kp: float = 20_000.0
    kd: float = 600.0
    ki: float = 100_000.0
    integrator_limit: float = 5e-3
    gravity_feedforward: bool = False
    model_design: PlatformDesign | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        check_non_negative(self.kp, "kp", "N/m")
        check_non_negative(self.kd, "kd", "N s/m")
        check_non_negative(self.ki, "ki", "N/(m s)")
        check_positive(self.integrator_limit, "integrator_limit", "m s", allow_inf=True)

    def build(self, design: PlatformDesign, *, dt: float) -> PID:
        return PID(self, design, dt=dt)


class PID(PaperAdaptivePID):
    """Fixed-gain PID per leg (the adaptive kernel with γ = 0)."""

    name: ClassVar[str] = "pid"
    adaptive: ClassVar[bool] = False

    def __init__(self, params: PIDParams | None = None, design: PlatformDesign | None = None,
                 *, dt: float) -> None:
        p = params if params is not None else PIDParams()
        self.pid_params = p
        self._zero6 = np.zeros(6)
        model = p.model_design if p.model_design is not None else design
        self._model: PlatformDesign = model  # type: ignore[assignment]  # None only if unused
        if p.gravity_feedforward:
            if model is None:
                raise InputError("PID with gravity feedforward needs a design")
            from ..dynamics import inverse_dynamics
            self._inverse_dynamics = inverse_dynamics
        # γ is only a placeholder here: _parameters sets it to 0 (no adaptation).
        base = PaperAdaptivePIDParams(gamma=1.0, lam=1.0, k0=(-p.kp, -p.kd, -p.ki),
                                      units="si", integrator_limit=p.integrator_limit,
                                      gain_bound=math.inf)
        super().__init__(base, dt=dt)
        self.gain_bound = math.inf

    def _parameters(self) -> Array:
        p = self.params
        return np.array([UNIT_SCALE["si"], self.dt, 0.0, 1.0, p.integrator_limit,
                         0.0, 0.0, 0.0, math.inf])

    def _feedforward(self, measurement: Measurement, reference: LegReference) -> Array:
        if not self.pid_params.gravity_feedforward:
            return self._ff
        return np.asarray(self._inverse_dynamics(self._model, reference.pose, self._zero6,
                                                 self._zero6), dtype=np.float64)

    def state(self) -> dict[str, Array]:
        return {"integrators": self._integ.copy()}

    def state_labels(self) -> dict[str, list[str]]:
        return {"integrators": [f"leg{i}_integral_error_m_s" for i in range(6)]}

    def describe(self) -> dict[str, Any]:
        p = self.pid_params
        return {"name": self.name, "kp_n_per_m": p.kp, "kd_n_s_per_m": p.kd,
                "ki_n_per_m_s": p.ki, "integrator_limit_m_s": p.integrator_limit,
                "gravity_feedforward": p.gravity_feedforward}
