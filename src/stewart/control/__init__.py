"""Leg-force controllers: the paper's adaptive PID, its robust variant, baselines.

Each controller is built from a frozen parameter object (picklable, so an
experiment is a pure function of its configuration):

========================  ===============================  ==========================
name                      parameters                       controller
========================  ===============================  ==========================
``paper-adaptive``        :class:`PaperAdaptivePIDParams`  docs/derivations_control.md, the default
``paper-as-printed``      :class:`PaperAsPrintedParams`    eqs. (8)–(9) as printed
``robust-adaptive``       :class:`RobustAdaptivePIDParams` σ-mod., projection, FF
``pid``                   :class:`PIDParams`               fixed gains
``computed-torque``       :class:`ComputedTorqueParams`    inverse dynamics + PD
========================  ===============================  ==========================
"""

from __future__ import annotations

from typing import Any

from ..errors import InputError
from .adaptive import (
    PaperAdaptivePID,
    PaperAdaptivePIDParams,
    PaperAsPrintedAdaptive,
    PaperAsPrintedParams,
    RobustAdaptivePID,
    RobustAdaptivePIDParams,
    adaptive_pid_law,
    gradient_law_step,
)
from .base import Controller, ControllerParams, LegReference
from .computed_torque import ComputedTorque, ComputedTorqueParams, pose_error, wrong_model
from .pid import PID, PIDParams

__all__ = [
    "LegReference",
    "Controller",
    "ControllerParams",
    "PaperAdaptivePID",
    "PaperAdaptivePIDParams",
    "PaperAsPrintedAdaptive",
    "PaperAsPrintedParams",
    "RobustAdaptivePID",
    "RobustAdaptivePIDParams",
    "PID",
    "PIDParams",
    "ComputedTorque",
    "ComputedTorqueParams",
    "CONTROLLER_PARAMS",
    "controller_params",
    "gradient_law_step",
    "adaptive_pid_law",
    "pose_error",
    "wrong_model",
]

#: Parameter class of each controller, by CLI name.
CONTROLLER_PARAMS: dict[str, type[ControllerParams]] = {
    "paper-adaptive": PaperAdaptivePIDParams,
    "paper-as-printed": PaperAsPrintedParams,
    "robust-adaptive": RobustAdaptivePIDParams,
    "pid": PIDParams,
    "computed-torque": ComputedTorqueParams,
}


def controller_params(name: str, **params: Any) -> ControllerParams:
    """The parameter object of controller ``name`` with ``params`` set.

    >>> controller_params("paper-adaptive", lam=5.0).lam
    5.0
    """
    try:
        cls = CONTROLLER_PARAMS[name]
    except KeyError:
        raise InputError(f"unknown controller {name!r}; choose one of "
                         f"{', '.join(CONTROLLER_PARAMS)}") from None
    try:
        return cls(**params)
    except TypeError as exc:
        raise InputError(f"controller {name!r}: {exc}") from exc
