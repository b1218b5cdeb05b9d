"""An uncertain plant: the true design a plant is built from, perturbed from the nominal one.

A controller is designed for the nominal :class:`~stewart.design.PlatformDesign`;
the platform it drives is never exactly that.  :class:`PlantPerturbation`
describes how the true platform differs (every field SI, validated on
construction) and :meth:`PlantPerturbation.apply` returns the perturbed
design, which goes to :class:`~stewart.loop.LoopConfig` as ``plant_design``:
the plant is built from it while the controller, the reference check and the
kinematics keep the nominal ``design`` (docs/sweeps.md, "plant uncertainty").

The joint-position tolerance is random: each of the 36 joint coordinates
(6 base + 6 platform joints × 3) gets an independent ``N(0, σ²)`` offset drawn
from the seed given to :meth:`~PlantPerturbation.apply` (a study passes each
run's own seed, so a run is reproducible alone).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..checks import check_finite, check_int, check_non_negative, check_positive
from ..design import ActuatorLimits, Friction, PlatformDesign, RigidBody

__all__ = ["PlantPerturbation"]


@dataclass(frozen=True, kw_only=True)
class PlantPerturbation:
    """How the true plant differs from the nominal design (SI units).

    Attributes
    ----------
    platform_mass_scale: factor on the platform's mass and inertia (> 0).
    leg_mass_scale: factor on both leg parts' masses and inertias (> 0).
    platform_com_offset_m: shift of the platform's COM in {P} [m], (3,).
    payload_kg: a point mass at the platform frame's origin [kg] ≥ 0 (a tool
        the controller does not know about), merged into the platform body.
    prismatic_friction_scale: factor on the legs' viscous friction Cp (≥ 0).
    joint_friction_scale: factor on the base and platform joints' friction
        Cu, Cs (≥ 0).
    joint_sigma_m: σ [m] ≥ 0 of the position error of every joint centre,
        each coordinate drawn independently from the seed.
    force_limit_n: the true actuators' force limit [N] > 0 (None: the design's).
    """

    platform_mass_scale: float = 1.0
    leg_mass_scale: float = 1.0
    platform_com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    payload_kg: float = 0.0
    prismatic_friction_scale: float = 1.0
    joint_friction_scale: float = 1.0
    joint_sigma_m: float = 0.0
    force_limit_n: float | None = field(default=None)

    def __post_init__(self) -> None:
        for name in ("platform_mass_scale", "leg_mass_scale"):
            object.__setattr__(self, name, check_positive(getattr(self, name), name, "-"))
        for name, unit in (("payload_kg", "kg"), ("prismatic_friction_scale", "-"),
                           ("joint_friction_scale", "-"), ("joint_sigma_m", "m")):
            object.__setattr__(self, name, check_non_negative(getattr(self, name), name, unit))
        off = tuple(self.platform_com_offset_m)
        if len(off) != 3:
            from ..errors import InputError
            raise InputError(f"platform_com_offset_m must be 3 numbers [m], got {off!r}")
        object.__setattr__(self, "platform_com_offset_m", tuple(
            check_finite(v, f"platform_com_offset_m[{k}]", "m") for k, v in enumerate(off)))
        if self.force_limit_n is not None:
            object.__setattr__(self, "force_limit_n",
                               check_positive(self.force_limit_n, "force_limit_n", "N"))

    @property
    def is_nominal(self) -> bool:
        """True when :meth:`apply` returns the design unchanged."""
        return self == PlantPerturbation()

    def apply(self, design: PlatformDesign, seed: int = 0) -> PlatformDesign:
        """The perturbed design (a new, validated :class:`PlatformDesign`).

        ``seed`` (an integer ≥ 0) draws the joint-position errors; the 36 draws
        are made even when σ = 0, so that a run's other random streams never
        depend on the tolerance.
        """
        rng = np.random.default_rng(check_int(seed, "seed", minimum=0))
        offsets = rng.standard_normal((2, 6, 3)) * self.joint_sigma_m
        p = design.platform
        ps = self.platform_mass_scale
        m_p = p.mass * ps
        c_p = np.asarray(p.com) + np.asarray(self.platform_com_offset_m)
        m_t = self.payload_kg
        m = m_p + m_t
        com = c_p * (m_p / m)  # the payload sits at the platform origin
        # parallel-axis theorem about the merged COM (the payload a point mass)
        inertia = np.asarray(p.inertia) * ps
        for mass, at in ((m_p, c_p), (m_t, np.zeros(3))):
            d = at - com
            inertia = inertia + mass * (float(d @ d) * np.eye(3) - np.outer(d, d))
        platform = RigidBody(mass=m, com=com, inertia=inertia)

        def scaled(body: RigidBody, s: float) -> RigidBody:
            return RigidBody(mass=body.mass * s, com=body.com, inertia=np.asarray(body.inertia) * s)

        f = design.friction
        friction = Friction(prismatic=f.prismatic * self.prismatic_friction_scale,
                            base_joint=f.base_joint * self.joint_friction_scale,
                            platform_joint=f.platform_joint * self.joint_friction_scale)
        actuator = design.actuator if self.force_limit_n is None else \
            dataclasses.replace(design.actuator, force=self.force_limit_n)
        assert isinstance(actuator, ActuatorLimits)
        name = design.name if self.is_nominal else f"{design.name} (perturbed)"
        return design.replace(
            base_joints=np.asarray(design.base_joints) + offsets[0],
            platform_joints=np.asarray(design.platform_joints) + offsets[1],
            platform=platform, lower_leg=scaled(design.lower_leg, self.leg_mass_scale),
            upper_leg=scaled(design.upper_leg, self.leg_mass_scale),
            friction=friction, actuator=actuator, name=name)
