"""How well the measured design describes a third-party model (``stewart validate --plant``).

Two figures (docs/external-models.md):

* **kinematic residual**: the model is driven to random leg lengths within its
  stroke by its own forward kinematics (the closure solve from encoder
  lengths); at the pose the model reaches, the imported design's inverse
  kinematics is compared with the model's measured leg lengths;
* **dynamic residual**: along the default reference (the paper's motion about
  the model's home), the imported design's Newton–Euler leg forces against the
  model's rigid inverse dynamics.

On an ideal U–P–S model both are at round-off; on a non-ideal one they are
not, and :meth:`ExternalValidation.explain` names the import residuals that
account for it.  Units: SI.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import StewartError
from .importer import ImportedModel

__all__ = ["ExternalValidation", "validate_external"]


@dataclass(frozen=True, kw_only=True)
class ExternalValidation:
    """The two residuals and what the import says about them (SI units)."""

    kinematic_max_m: float
    kinematic_rms_m: float
    poses: int
    poses_failed: int
    dynamic_max_n: float
    dynamic_rms_n: float
    samples: int
    import_worst: dict[str, float | None]

    def explain(self) -> list[str]:
        """Which import residuals account for the figures."""
        def worst(key: str) -> float:
            value = self.import_worst.get(key)
            return 0.0 if value is None else float(value)

        out = []
        if worst("nonconcurrency_m") > 1e-9:
            out.append(f"joint axes that do not meet (up to {worst('nonconcurrency_m') * 1e3:.3g} "
                       "mm)")
        if worst("slide_misalignment_rad") > 1e-9:
            out.append(f"slides off the joint-to-joint line (up to "
                       f"{worst('slide_misalignment_rad') * 1e3:.3g} mrad)")
        if worst("leg_mass_spread") > 1e-9:
            out.append(f"legs of different masses (spread {worst('leg_mass_spread') * 100:.3g} %; "
                       "the design uses their mean)")
        if worst("static_force_difference_n") > 1e-6:
            out.append(f"forces the design does not hold (springs, armature; "
                       f"{worst('static_force_difference_n'):.3g} N at rest)")
        if worst("cardan_mass_kg") > 0.0:
            out.append(f"cardan bodies lumped into the leg parts (up to "
                       f"{worst('cardan_mass_kg'):.3g} kg a leg; they turn about fewer axes)")
        if worst("first_hinge_vs_leg_frame_rad") > 1e-9:
            turn = np.degrees(worst("first_hinge_vs_leg_frame_rad"))
            out.append(f"universal joints turned {turn:.3g} deg from the design's leg frame "
                       "(a different leg spin)")
        return out or ["nothing: the model is the ideal U-P-S chain the design describes"]

    def to_dict(self) -> dict[str, Any]:
        return {**{k: v for k, v in vars(self).items()}, "explained_by": self.explain()}

    def table(self) -> str:
        return "\n".join([
            f"kinematic residual  max {self.kinematic_max_m * 1e3:.4g} mm, RMS "
            f"{self.kinematic_rms_m * 1e3:.4g} mm over {self.poses} poses the model reached "
            f"({self.poses_failed} not reached)",
            f"dynamic residual    max {self.dynamic_max_n:.4g} N, RMS {self.dynamic_rms_n:.4g} N "
            f"over {self.samples} reference samples",
            "explained by        " + "; ".join(self.explain()),
        ])


def validate_external(imported: ImportedModel, *, poses: int = 200, samples: int = 60,
                      seed: int = 0) -> ExternalValidation:
    """The kinematic and dynamic residuals of ``imported`` (module docstring)."""
    from ..dynamics import inverse_dynamics
    from ..experiments import reference_about_home
    from ..kinematics import inverse_kinematics

    design, kin = imported.design, imported.kinematics
    rng = np.random.default_rng(seed)
    lo, hi = design.stroke
    home = design.home_lengths
    # leg lengths around home, within the middle half of the stroke on either side
    span = 0.5 * np.minimum(home - lo, hi - home)
    residuals: list[Any] = []
    failed = 0
    scratch = kin.data
    import mujoco

    # draw until `poses` are reached (the corners of the length box may not be)
    while len(residuals) < poses and failed < 4 * poses:
        target = home + rng.uniform(-1.0, 1.0, 6) * span
        try:
            q = kin.solve_qpos_from_lengths(target)
        except StewartError:
            failed += 1
            continue
        scratch.qpos[:] = q
        mujoco.mj_kinematics(kin.model, scratch)
        pose = kin.pose(scratch)
        residuals.append(inverse_kinematics(design, pose) - kin.encoder_lengths(q))
    res = np.abs(np.array(residuals)) if residuals else np.full((1, 6), np.nan)
    reference, _ = reference_about_home(design)
    t = np.linspace(0.0, 4.0, samples)
    s = reference.sample(t)
    f_design = inverse_dynamics(design, s.pose, s.twist, s.twist_dot)
    f_model = np.array([kin.rigid_leg_forces(s.pose[k], s.twist[k], s.twist_dot[k])[0]
                        for k in range(samples)])
    df = np.abs(f_design - f_model)
    return ExternalValidation(
        kinematic_max_m=float(np.max(res)), kinematic_rms_m=float(np.sqrt(np.mean(res ** 2))),
        poses=len(residuals), poses_failed=failed, dynamic_max_n=float(np.max(df)),
        dynamic_rms_n=float(np.sqrt(np.mean(df ** 2))), samples=samples,
        import_worst=imported.report.worst())
