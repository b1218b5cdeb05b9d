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
from .workspace import (
    Payload,
    PoseCheck,
    WorkspaceLimits,
    bisect_to_valid,
    check_pose,
    force_envelope,
    force_workspace,
    limit_usage,
    orientation_workspace,
    position_workspace,
    require_valid,
    static_leg_forces,
)

__version__ = "0.1.0"

__all__ = [
    "ActuatorLimits",
    "FKResult",
    "Friction",
    "JointLimits",
    "Payload",
    "PlatformDesign",
    "PoseCheck",
    "RigidBody",
    "StewartError",
    "WorkspaceLimits",
    "bias",
    "bisect_to_valid",
    "check_pose",
    "force_envelope",
    "force_workspace",
    "forward_dynamics",
    "forward_kinematics",
    "inverse_dynamics",
    "inverse_jacobian",
    "inverse_kinematics",
    "leg_accelerations",
    "leg_rates",
    "limit_usage",
    "load_design",
    "mass_matrix",
    "orientation_workspace",
    "paper_design",
    "position_workspace",
    "require_valid",
    "save_design",
    "static_leg_forces",
    "__version__",
]
