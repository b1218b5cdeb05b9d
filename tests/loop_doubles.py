"""Test doubles for the closed loop: a small plant and a recording supervisor.

:class:`LegMassPlant` is six independent legs, each a mass ``m`` carrying a
constant load ``w`` (gravity of its share of the platform) with viscous
damping ``c``: ``m l̈ = F − w − c l̇``, integrated exactly over a step for
constant ``F`` (so its response is known in closed form).  The pose it
reports is the forward kinematics of its leg lengths.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from stewart.design import PlatformDesign
from stewart.kinematics import forward_kinematics, inverse_jacobian
from stewart.plants.base import Measurement, Plant, check_forces


class LegMassPlant(Plant):
    """Six independent mass–damper legs under a constant load (SI)."""

    name = "leg-mass double"

    def __init__(self, design: PlatformDesign, *, mass: float = 2.0, load: float = 12.7,
                 damping: float = 20.0, report_pose: bool = True) -> None:
        self.design = design
        self.mass, self.load, self.damping = mass, load, damping
        self.report_pose = report_pose
        self._t = 0.0
        self._l = design.home_lengths.copy()
        self._v = np.zeros(6)
        self._pose = design.home_pose.copy()
        self._applied = np.zeros(6)
        self.steps = 0

    @property
    def time(self) -> float:
        return self._t

    def _measure(self) -> Measurement:
        if self.report_pose:
            fk = forward_kinematics(self.design, self._l, guess=self._pose)
            self._pose = fk.pose
            twist = np.linalg.solve(inverse_jacobian(self.design, self._pose), self._v)
        else:
            twist = np.zeros(6)
        return Measurement(time=self._t, leg_lengths=self._l.copy(), leg_rates=self._v.copy(),
                           actuator_forces=self._applied.copy(), pose=self._pose.copy(),
                           twist=twist)

    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        self._t = 0.0
        self._pose = self.design.home_pose.copy()
        self._l = self.design.home_lengths.copy()
        self._v = np.zeros(6)
        self._applied = np.zeros(6)
        self.steps = 0
        return self._measure()

    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        f = check_forces(forces, self.design.actuator.force, self._t)
        # Exact solution of m v' = a − c v over dt for constant a = f − w.
        a = f - self.load
        m, c = self.mass, self.damping
        decay = math.exp(-c * dt / m)
        v_inf = a / c
        v_new = v_inf + (self._v - v_inf) * decay
        self._l = self._l + v_inf * dt + (self._v - v_inf) * (1.0 - decay) * m / c
        self._v = v_new
        self._t += dt
        self._applied = f
        self.steps += 1
        return self._measure()


class RecordingSupervisor:
    """Records every hook call in order; passes everything through unchanged
    (or replaces the reference/forces if told to)."""

    def __init__(self, *, scale_forces: float = 1.0, refuse: bool = False) -> None:
        self.calls: list[tuple[str, float]] = []
        self.events: list[Any] = []
        self.scale_forces = scale_forces
        self.refuse = refuse
        self.batch_shape: tuple[int, ...] | None = None
        self.states: list[dict[str, np.ndarray]] = []

    def start(self, t0: float, measurement: Measurement, reference_batch: Any) -> None:
        self.calls.append(("start", t0))
        self.batch_shape = reference_batch.pose.shape
        if self.refuse:
            from stewart.errors import SafetyError
            raise SafetyError("refused by the recording supervisor")
        self.events.append(_Event("armed", t0))

    # the rest of the loop's Supervisor protocol: pass-through, not recorded
    state = "RUNNING"
    controller_active = True

    def watch_controller(self, controller: Any) -> None:
        pass

    def screen_reference(self, t: Any, sample: Any) -> Any:
        return sample

    def controller_failed(self, t: float, exc: BaseException) -> None:
        raise exc

    def record_exception(self, t: float, exc: BaseException) -> None:
        self.calls.append(("record_exception", t))

    def estop(self, message: str = "") -> None:
        pass

    def filter_reference(self, t: float, measurement: Measurement, reference: Any) -> Any:
        self.calls.append(("filter_reference", t))
        return reference

    def filter_forces(self, t: float, measurement: Measurement, forces: np.ndarray,
                      controller_state: dict[str, np.ndarray]) -> np.ndarray:
        self.calls.append(("filter_forces", t))
        self.states.append(controller_state)
        return forces * self.scale_forces


class _Event:
    def __init__(self, kind: str, t: float) -> None:
        self.kind, self.t = kind, t

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "t_s": self.t}
