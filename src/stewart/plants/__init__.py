"""Plants: the analytic model and the independent MuJoCo multibody plant.

``stewart.plants.mujoco`` imports MuJoCo; import it explicitly when needed.
"""

from .base import Measurement, MeasurementNoise, Plant, check_forces

__all__ = ["Measurement", "MeasurementNoise", "Plant", "check_forces"]
