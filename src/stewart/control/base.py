"""The controller interface and the per-tick reference it tracks.

A controller maps ``(t, measurement, reference)`` to six leg forces [N].  Its
control law is a pure function (a numba kernel or a numpy expression of the
arguments and the explicit state); the class around it holds only that state
(gains, integrators), exposes it through :meth:`Controller.state` so the loop
can log it every tick and the safety supervisor can watch it, and puts it back
to its initial value with :meth:`Controller.reset`.

Every controller is built from a frozen parameter object (``...Params``) with a
``build(design)`` method, so an experiment stays a pure function of a frozen,
picklable configuration (docs/architecture.md).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._types import Array, new_slotted, slot_setters

if TYPE_CHECKING:
    from ..design import PlatformDesign
    from ..plants.base import Measurement

__all__ = ["LegReference", "Controller", "ControllerParams"]


@dataclass(frozen=True, slots=True)
class LegReference:
    """The desired state at one control tick, in leg space and in task space.

    The loop fills it from the reference trajectory through
    :func:`stewart.kinematics.inverse_kinematics`, :func:`~stewart.kinematics.leg_rates`
    and :func:`~stewart.kinematics.leg_accelerations`; the safety supervisor
    may replace it (HOLD, clamp) before the controller sees it.  The arrays
    are read-only views of the precomputed trajectory: copy them to modify.

    Attributes
    ----------
    lengths: desired leg lengths ``l_d`` [m], (6,).
    rates: desired leg rates ``l̇_d = J⁻¹(x_d) t_d`` [m/s], (6,).
    accelerations: desired leg accelerations ``l̈_d`` [m/s^2], (6,).
    pose: desired platform pose ``[x, y, z, roll, pitch, yaw]`` [m, rad], (6,).
    twist: desired twist ``[v; ω]`` in the base frame [m/s, rad/s], (6,).
    twist_dot: desired ``[v̇; ω̇]`` in the base frame [m/s^2, rad/s^2], (6,).
    """

    lengths: Array
    rates: Array
    accelerations: Array
    pose: Array
    twist: Array
    twist_dot: Array

    @classmethod
    def of(cls, lengths: Array, rates: Array, accelerations: Array, pose: Array,
           twist: Array, twist_dot: Array) -> LegReference:
        """The same object as ``LegReference(lengths=..., ...)`` (the loop
        makes one per tick: :func:`stewart._types.new_slotted`)."""
        return new_slotted(cls, _REFERENCE_SETTERS, lengths, rates, accelerations, pose, twist,
                           twist_dot)


_REFERENCE_SETTERS = slot_setters(LegReference)


class Controller(abc.ABC):
    """A leg-force controller.

    Subclasses implement :meth:`reset`, :meth:`update` and :meth:`state`, and
    set :attr:`name`, :attr:`adaptive` (whether its gains change online) and
    :attr:`gain_bound` (the magnitude beyond which a run counts as diverged,
    in the units of :meth:`state`'s ``"gains"``; ``inf`` if not adaptive).
    """

    name: ClassVar[str] = "controller"
    adaptive: ClassVar[bool] = False
    gain_bound: float = float("inf")

    @abc.abstractmethod
    def reset(self) -> None:
        """Return every internal state (gains, integrators) to its initial value."""

    @abc.abstractmethod
    def update(self, t: float, measurement: Measurement, reference: LegReference) -> Array:
        """Leg forces [N], (6,), for time ``t`` [s] (positive extends the leg).

        May exceed the actuator limit: the plant clips and reports the forces
        it applied.  The returned array may be reused by the next call; copy
        it to keep it.
        """

    @abc.abstractmethod
    def state(self) -> dict[str, Array]:
        """The explicit internal state (copies): e.g. ``"gains"``, ``"integrators"``."""

    def state_labels(self) -> dict[str, list[str]]:
        """Column labels (with units) for each flattened entry of :meth:`state`."""
        return {key: [f"{key}_{j}" for j in range(np.asarray(value).size)]
                for key, value in self.state().items()}

    def describe(self) -> dict[str, Any]:
        """Parameters worth recording with a run (JSON-serialisable)."""
        return {"name": self.name}


class ControllerParams(abc.ABC):
    """Frozen parameter object of a controller; ``build`` makes the controller."""

    name: ClassVar[str] = "controller"

    @abc.abstractmethod
    def build(self, design: PlatformDesign, *, dt: float) -> Controller:
        """A fresh controller for ``design`` at control period ``dt`` [s]
        (its state at the initial value)."""
