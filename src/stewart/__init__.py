"""stewart — design, control and validate a 6-DOF Stewart–Gough surgical platform.

SI units throughout the core ([m], [rad], [kg], [N], [s]); see docs/conventions.md.
The public surface is listed in ``__all__``; optional parts (MuJoCo plant,
serial sensor link, plots) import their dependency only when used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._lazy import lazy_exports

__version__ = "0.1.0"

#: Where each public name lives (imported on first use, see stewart._lazy).
_WHERE = {
    "ActuatorLimits": ".design",
    "Friction": ".design",
    "JointLimits": ".design",
    "PlatformDesign": ".design",
    "RigidBody": ".design",
    "SlideSprings": ".design",
    "load_design": ".design",
    "paper_design": ".design",
    "save_design": ".design",
    "bias": ".dynamics",
    "forward_dynamics": ".dynamics",
    "inverse_dynamics": ".dynamics",
    "mass_matrix": ".dynamics",
    "StewartError": ".errors",
    "FKResult": ".kinematics",
    "forward_kinematics": ".kinematics",
    "inverse_jacobian": ".kinematics",
    "inverse_kinematics": ".kinematics",
    "leg_accelerations": ".kinematics",
    "leg_rates": ".kinematics",
    "import_mjcf": ".plants.importer",
    "Payload": ".workspace",
    "PoseCheck": ".workspace",
    "WorkspaceLimits": ".workspace",
    "bisect_to_valid": ".workspace",
    "check_pose": ".workspace",
    "force_envelope": ".workspace",
    "force_workspace": ".workspace",
    "limit_usage": ".workspace",
    "orientation_workspace": ".workspace",
    "position_workspace": ".workspace",
    "require_valid": ".workspace",
    "static_leg_forces": ".workspace",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)

if TYPE_CHECKING:  # the eager imports, for type checkers and IDEs
    from .design import (
        ActuatorLimits,
        Friction,
        JointLimits,
        PlatformDesign,
        RigidBody,
        SlideSprings,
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
    from .plants.importer import import_mjcf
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

__all__ = [
    "ActuatorLimits",
    "FKResult",
    "Friction",
    "JointLimits",
    "Payload",
    "PlatformDesign",
    "PoseCheck",
    "RigidBody",
    "SlideSprings",
    "StewartError",
    "WorkspaceLimits",
    "bias",
    "bisect_to_valid",
    "check_pose",
    "force_envelope",
    "force_workspace",
    "forward_dynamics",
    "forward_kinematics",
    "import_mjcf",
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
