"""A custom design from joint points, checked against the independent MuJoCo model:
the analytic Newton-Euler forces along a trajectory equal the rigid inverse
dynamics of the generated MJCF.

Run: ``python examples/custom_design_dynamics.py``
"""

from __future__ import annotations

import numpy as np

import stewart
from stewart.plants.mujoco import rigid_inverse_dynamics
from stewart.trajectory import paper_reference


def main() -> None:
    angles_b = np.radians([-15.0, 15.0, 105.0, 135.0, 225.0, 255.0])
    angles_p = np.radians([-45.0, 45.0, 75.0, 165.0, 195.0, 285.0])
    base = np.column_stack([0.16 * np.cos(angles_b), 0.16 * np.sin(angles_b), np.full(6, -0.05)])
    platform = np.column_stack([0.09 * np.cos(angles_p), 0.09 * np.sin(angles_p), np.zeros(6)])
    design = stewart.PlatformDesign.from_points(base, platform, name="example")

    t = np.linspace(0.0, 2.0, 201)
    ref = paper_reference(design.home_pose).sample(t)
    analytic = stewart.inverse_dynamics(design, ref.pose, ref.twist, ref.twist_dot)
    oracle = rigid_inverse_dynamics(design, ref.pose, ref.twist, ref.twist_dot)
    print(f"peak leg force {np.abs(analytic).max():.3f} N; "
          f"max |analytic - MuJoCo| = {np.abs(analytic - oracle).max():.2e} N")


if __name__ == "__main__":
    main()
