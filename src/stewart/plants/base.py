"""The plant interface: anything a controller can drive.

Both the analytic model (:mod:`stewart.plants.model`) and the independent
multibody plant (:mod:`stewart.plants.mujoco`) implement :class:`Plant`, so any
controller runs against either unchanged.  A plant owns its actuators: it
clips commanded forces to the design's actuator limit and reports the forces it
actually applied.  Nothing non-finite is accepted.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._jit import kernel
from .._types import Array
from ..checks import check_int
from ..design import PlatformDesign
from ..errors import InputError

__all__ = ["Measurement", "MeasurementNoise", "Plant", "SeededNoise", "check_forces",
           "check_noise_seed", "clip_into", "whole_steps"]


@dataclass(frozen=True, slots=True)
class Measurement:
    """What a plant reports after ``reset`` or ``step``.

    Attributes
    ----------
    time: simulation time [s].
    leg_lengths: leg lengths (joint-centre distances) [m], (6,).
    leg_rates: leg length rates [m/s], (6,).
    actuator_forces: forces the actuators applied during the last step (after
        saturation) [N], (6,); positive extends the leg.  Zero after reset.
    pose: platform pose ``[x, y, z, roll, pitch, yaw]`` [m, rad], (6,).
    twist: platform twist ``[v; ω]`` in the base frame [m/s, rad/s], (6,).
    """

    time: float
    leg_lengths: Array
    leg_rates: Array
    actuator_forces: Array
    pose: Array
    twist: Array


@dataclass(frozen=True, kw_only=True)
class MeasurementNoise:
    """Gaussian white noise on measured leg lengths and rates.

    One type for both places noise can enter: a plant's own sensors
    (``ModelPlant(..., noise=, noise_seed=)``, ``MujocoPlant(...)``) and what
    the controller sees in a closed-loop run (``LoopConfig(noise=)``, seeded by
    the run's ``seed``).  The generator's seed is deliberately not a field: the
    owner of the noise passes it, so one noise level can be reused with
    different seeds.

    Attributes
    ----------
    length_std_m: σ on each leg length [m], ≥ 0 (issue 4's robustness test: 5e-5).
    rate_std_m_s: σ on each leg rate [m/s], ≥ 0 (issue 4: 1e-3).
    """

    length_std_m: float = 0.0
    rate_std_m_s: float = 0.0

    def __post_init__(self) -> None:
        for name, unit in (("length_std_m", "m"), ("rate_std_m_s", "m/s")):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"MeasurementNoise.{name} must be finite and >= 0 [{unit}], "
                                 f"got {value}")
            object.__setattr__(self, name, value)

    @property
    def active(self) -> bool:
        """True when either σ is non-zero."""
        return self.length_std_m > 0.0 or self.rate_std_m_s > 0.0


def check_noise_seed(seed: object) -> int:
    """Validate a noise generator seed: an integer ≥ 0 (what numpy accepts)."""
    return check_int(seed, "noise_seed", minimum=0)


class SeededNoise:
    """A plant's measurement noise: the model, its seed and its generator.

    Both plants use it, so they validate alike and draw alike (lengths, then
    rates, six each per measurement): equal seeds give equal noise on either
    plant.  :meth:`restart` at every plant reset makes a run from reset a pure
    function of its inputs and the seed.
    """

    def __init__(self, noise: MeasurementNoise | None, seed: int) -> None:
        if noise is not None and not isinstance(noise, MeasurementNoise):
            raise InputError(f"noise must be a stewart.plants.base.MeasurementNoise, got "
                             f"{type(noise).__name__}")
        self.noise = noise
        self.seed = check_noise_seed(seed)
        #: True when there is noise to add (fixed: the noise model is frozen).
        self.active = noise is not None and noise.active
        self._rng = np.random.default_rng(self.seed)

    def restart(self) -> None:
        """Restart the generator from the seed."""
        self._rng = np.random.default_rng(self.seed)

    def add(self, lengths: Array, rates: Array) -> None:
        """Add the noise in place to leg ``lengths`` [m] and ``rates`` [m/s], (6,)."""
        if self.noise is None or not self.active:
            return
        lengths += self.noise.length_std_m * self._rng.standard_normal(6)
        rates += self.noise.rate_std_m_s * self._rng.standard_normal(6)


def check_forces(forces: ArrayLike, limit: float, time: float) -> Array:
    """Validate commanded forces (shape (6,), finite) and clip them to ±limit [N]."""
    f = np.asarray(forces, dtype=np.float64)
    if f.shape != (6,):
        raise InputError(f"forces must have shape (6,) [N], got {f.shape}")
    if not np.all(np.isfinite(f)):
        leg = int(np.argmin(np.isfinite(f)))
        raise InputError(
            f"leg {leg} force command is {f[leg]} at t = {time:.4f} s; non-finite forces "
            "never reach the plant (check the controller's state)"
        )
    return np.clip(f, -limit, limit)


def whole_steps(dt: object, timestep: float, what: str, hint: str = "") -> int:
    """How many steps of ``timestep`` [s] make ``dt`` [s]; InputError unless a
    positive whole number (``what`` names the timestep in the message, ``hint``
    is added to it)."""
    try:
        dtf = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InputError(f"dt must be a number of seconds, got {dt!r}") from exc
    n = round(dtf / timestep) if math.isfinite(dtf) else 0
    if n < 1 or abs(n * timestep - dtf) > 1e-9 * max(dtf, timestep):
        raise InputError(f"dt = {dt!r} s must be a positive multiple of {what} {timestep} s"
                         + hint)
    return int(n)


@kernel
def clip_into(forces: Array, limit: float, out: Array) -> bool:
    """Fast path of :func:`check_forces` for a float64 (6,) array: if all
    finite, write the forces clipped to ±``limit`` [N] into ``out`` and return
    True; otherwise write nothing and return False (the caller then lets
    ``check_forces`` raise its error).  The plants' per-step budget is a few
    µs, and this is one compiled call instead of several numpy ones."""
    for i in range(forces.shape[0]):
        if not math.isfinite(forces[i]):
            return False
    for i in range(forces.shape[0]):
        out[i] = min(max(forces[i], -limit), limit)
    return True


class Plant(abc.ABC):
    """A simulated (or remote) Stewart platform.

    Subclasses set :attr:`design` and :attr:`name` and implement
    :meth:`reset` and :meth:`step`.
    """

    design: PlatformDesign
    name: str = "plant"

    @abc.abstractmethod
    def reset(self, pose: ArrayLike | None = None,
              twist: ArrayLike | None = None) -> Measurement:
        """Put the platform at ``pose`` (default: the design's home pose) with
        ``twist`` (default: at rest), time 0, and return the measurement."""

    @abc.abstractmethod
    def step(self, forces: ArrayLike, dt: float) -> Measurement:
        """Apply leg ``forces`` [N] (clipped to the actuator limit) for ``dt`` [s],
        zero-order hold, and return the measurement at the end of the step."""

    def check_step(self, dt: float) -> None:
        """Raise :class:`~stewart.errors.InputError` if this plant cannot step by
        ``dt`` [s] (the loop asks before motion, so a bad ``--rate`` is an error
        up front, not a divergence later).  Any positive ``dt`` by default."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise InputError(f"the plant step {dt} s must be a positive number of seconds")

    @property
    @abc.abstractmethod
    def time(self) -> float:
        """Current simulation time [s]."""
