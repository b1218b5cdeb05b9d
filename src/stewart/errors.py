"""The exception hierarchy of ``stewart``.

Every error the toolkit raises derives from :class:`StewartError`; each subclass
also inherits the matching built-in (``ValueError`` or ``RuntimeError``) so that
callers can catch either the project's root or the usual Python category.
"""

from __future__ import annotations

__all__ = [
    "StewartError",
    "DesignError",
    "InputError",
    "UnreachablePoseError",
    "ConvergenceError",
    "SingularityError",
    "PlantDivergenceError",
    "SensorError",
    "LinkError",
    "CalibrationError",
    "SafetyError",
    "DependencyError",
]


class StewartError(Exception):
    """Root of every error raised by ``stewart``."""


class DesignError(StewartError, ValueError):
    """A platform design parameter is invalid (names the field, value and rule)."""


class InputError(StewartError, ValueError):
    """An argument has the wrong shape, is non-finite or is out of its domain."""


class UnreachablePoseError(StewartError, ValueError):
    """A pose or leg-length set violates a limit of the design."""


class ConvergenceError(StewartError, RuntimeError):
    """An iterative solver (forward kinematics, ...) did not converge."""


class SingularityError(StewartError, RuntimeError):
    """A Jacobian or mass matrix is singular at the requested configuration."""


class PlantDivergenceError(StewartError, RuntimeError):
    """A simulated plant diverged (non-finite state, solver warnings)."""


class SensorError(StewartError, RuntimeError):
    """The sensor chain produced no usable data."""


class LinkError(SensorError):
    """The serial link failed (port missing, silent, unplugged)."""


class CalibrationError(StewartError, ValueError):
    """A calibration could not be computed or does not fit the data."""


class SafetyError(StewartError, RuntimeError):
    """The safety supervisor refused an action (not armed, faulted, ...)."""


class DependencyError(StewartError, RuntimeError):
    """An optional dependency (mujoco, pyserial, matplotlib) is missing."""
