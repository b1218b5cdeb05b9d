"""stewart — design, control and validate a 6-DOF Stewart–Gough surgical platform.

SI units throughout the core ([m], [rad], [kg], [N], [s]); see docs/conventions.md.
The public surface is listed in ``__all__``; optional parts (MuJoCo plant,
serial sensor link, plots) import their dependency only when used.
"""

from .design import (
    ActuatorLimits,
    Friction,
    JointLimits,
    PlatformDesign,
    RigidBody,
    load_design,
    paper_design,
    save_design,
)
from .dynamics import bias, forward_dynamics, inverse_dynamics, mass_matrix
from .errors import StewartError
from .kinematics import (
    FKResult,
    forward_kinematics,
    inverse_jacobian,
    inverse_kinematics,
    leg_accelerations,
    leg_rates,
)

__version__ = "0.1.0"

__all__ = [
    "ActuatorLimits",
    "FKResult",
    "Friction",
    "JointLimits",
    "PlatformDesign",
    "RigidBody",
    "StewartError",
    "bias",
    "forward_dynamics",
    "inverse_dynamics",
    "mass_matrix",
    "forward_kinematics",
    "inverse_jacobian",
    "inverse_kinematics",
    "leg_accelerations",
    "leg_rates",
    "load_design",
    "paper_design",
    "save_design",
    "__version__",
]
