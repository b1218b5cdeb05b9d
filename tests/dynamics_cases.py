"""Shared cases for the dynamics tests: smooth trajectories with exact derivatives.

A trajectory is a sum of two sinusoids per pose coordinate (all six move),
defined in Euler coordinates so that its first two derivatives are exact; the
twist and its derivative follow from :func:`stewart.trajectory.twist_from_pose_derivatives`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stewart import PlatformDesign
from stewart._types import Array
from stewart.trajectory import paper_reference, twist_from_pose_derivatives

#: Amplitudes of the random trajectories [m, m, m, rad, rad, rad]: inside the
#: default workspace around home, large enough that every coordinate matters.
AMPLITUDES = np.array([0.02, 0.02, 0.03, 0.15, 0.15, 0.20])

#: Central-difference weights (8th order) for a first derivative, step h.
FD8 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])


@dataclass(frozen=True)
class SmoothTrajectory:
    """A smooth pose curve ``q(t)`` in Euler coordinates with exact derivatives."""

    center: Array
    amplitude: Array
    freqs: Array   # (6, 2) [rad/s]
    phases: Array  # (6, 2) [rad]

    def euler(self, t: Array) -> tuple[Array, Array, Array]:
        """Pose, pose rate, pose acceleration at times ``t`` (..., 6)."""
        tt = np.asarray(t, dtype=np.float64)[..., None]
        w, ph = self.freqs, self.phases
        weights = np.array([0.6, 0.4])
        q = self.center.copy() + 0.0 * tt
        q1 = 0.0 * q
        q2 = 0.0 * q
        for j in range(2):
            s = np.sin(w[:, j] * tt + ph[:, j])
            c = np.cos(w[:, j] * tt + ph[:, j])
            q = q + self.amplitude * weights[j] * s
            q1 = q1 + self.amplitude * weights[j] * w[:, j] * c
            q2 = q2 - self.amplitude * weights[j] * w[:, j] ** 2 * s
        return q, q1, q2

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        """Pose [m, rad], twist [m/s, rad/s], twist derivative [m/s², rad/s²]."""
        q, q1, q2 = self.euler(t)
        twist, twist_dot = twist_from_pose_derivatives(q, q1, q2)
        return q, twist, twist_dot


def random_trajectory(design: PlatformDesign, seed: int, *, scale: float = 1.0,
                      fmax: float = 3.0) -> SmoothTrajectory:
    """A seeded random smooth trajectory around the design's home pose."""
    rng = np.random.default_rng(seed)
    return SmoothTrajectory(center=np.array(design.home_pose, dtype=np.float64),
                            amplitude=scale * AMPLITUDES,
                            freqs=rng.uniform(0.5, fmax, (6, 2)),
                            phases=rng.uniform(0.0, 2 * np.pi, (6, 2)))


def paper_samples(times: Array) -> tuple[Array, Array, Array]:
    """The paper's experiment reference (ramped eqs. 33–34) at ``times``."""
    s = paper_reference().sample(times)
    return s.pose, s.twist, s.twist_dot
