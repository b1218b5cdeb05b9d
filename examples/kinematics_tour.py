"""Kinematics tour: inverse/forward kinematics, the inverse Jacobian, statics and
the pose-validity check on the paper's default design.

Run: ``python examples/kinematics_tour.py``
"""

from __future__ import annotations

import numpy as np

import stewart


def main() -> None:
    design = stewart.paper_design()
    pose = np.array([0.01, -0.02, 0.32, np.radians(10.0), np.radians(-5.0), np.radians(3.0)])

    lengths = stewart.inverse_kinematics(design, pose)
    print("leg lengths [mm]:", np.round(lengths * 1e3, 3))

    fk = stewart.forward_kinematics(design, lengths, guess=design.home_pose)
    print(f"FK from home: converged={bool(fk.converged)} after {int(fk.iterations)} iterations,"
          f" residual {float(fk.residual):.2e} m, pose error "
          f"{np.abs(fk.pose - pose).max():.2e}")

    J_inv = stewart.inverse_jacobian(design, pose)
    twist = np.array([0.0, 0.0, 0.05, 0.2, 0.0, 0.0])  # [m/s, rad/s]
    print("leg rates [mm/s]:", np.round(J_inv @ twist * 1e3, 3))

    # Statics: the legs' forces F give the wrench (J^-1)^T F on the platform.
    forces = stewart.static_leg_forces(design, design.home_pose)
    print("static leg forces at home, legs + default 1 kg tool [N]:", np.round(forces, 3))

    check = stewart.check_pose(design, pose)
    print("pose valid:", bool(check.valid))
    far = pose + np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
    print("pose 200 mm higher:", stewart.check_pose(design, far).reason())


if __name__ == "__main__":
    main()
