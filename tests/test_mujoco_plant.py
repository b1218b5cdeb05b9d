"""The MuJoCo plant: generated MJCF, posing, measurement, the rigid oracle, divergence.

Oracles used here are independent of :mod:`stewart.dynamics`: MuJoCo's own
kinematics (site positions, ``efc_J``, ``mj_jacDot``, ``mj_differentiatePos``),
MuJoCo's forward dynamics, :mod:`stewart.kinematics`, finite differences and
closed forms.  The analytic-vs-MuJoCo comparison lives in
test_dynamics_vs_mujoco.py and test_validate.py.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stewart import ActuatorLimits, Friction, PlatformDesign, cli, paper_design, save_design
from stewart.errors import InputError, PlantDivergenceError, UnreachablePoseError
from stewart.kinematics import inverse_jacobian, inverse_kinematics, leg_rates
from stewart.plants import mujoco as smj
from stewart.plants import mujoco_model as smm
from stewart.plants.base import MeasurementNoise
from stewart.rotations import geodesic_angle, matrix_from_euler
from stewart.validate import (
    CLOSURE_LIMIT_M,
    OVERRUN_LIMIT_M,
    asymmetric_test_design,
    end_stop_overrun,
    paper_reference_for,
    random_smooth_trajectory,
    track_with_leg_pd,
)

DESIGNS = ("paper", "asym")
BASE_JOINTS = ("universal", "spherical")


@pytest.fixture(scope="module")
def asym() -> PlatformDesign:
    return asymmetric_test_design()


def _design(which: str, paper: PlatformDesign, asym: PlatformDesign) -> PlatformDesign:
    return paper if which == "paper" else asym


def _states(design: PlatformDesign, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """Random states on a random smooth trajectory, with extra random rates."""
    rng = np.random.default_rng(seed)
    traj, _ = random_smooth_trajectory(design, seed)
    s = traj.sample(rng.uniform(0.0, 4.0, n))
    return (s.pose, s.twist + rng.normal(0.0, 0.2, (n, 6)),
            s.twist_dot + rng.normal(0.0, 1.0, (n, 6)))


# ---------------------------------------------------------------- generated MJCF


@pytest.mark.parametrize("which", DESIGNS)
@pytest.mark.parametrize("base_joint", BASE_JOINTS)
def test_mjcf_is_assembled_and_frames_match(which: str, base_joint: str, paper: PlatformDesign,
                                            asym: PlatformDesign) -> None:
    design = _design(which, paper, asym)
    mm = smj.compile_model(design, base_joint=base_joint)  # type: ignore[arg-type]
    m, d = mm.model, mm.data
    assert m.nv == (24 if base_joint == "universal" else 30)
    mujoco.mj_resetData(m, d)  # qpos0: the XML's own assembly
    mujoco.mj_forward(m, d)
    assert mm.closure_error() < 1e-12
    for i in range(6):
        # MuJoCo's zaxis= frame is the design's leg frame (shortest arc from z)
        np.testing.assert_allclose(d.xmat[mm.lower_bodies[i]].reshape(3, 3),
                                   design.leg_frames[i], atol=1e-14)
        np.testing.assert_allclose(d.xmat[mm.upper_bodies[i]].reshape(3, 3),
                                   design.leg_frames[i], atol=1e-14)
        np.testing.assert_allclose(d.site_xpos[mm.base_sites[i]], design.base_joints[i],
                                   atol=1e-15)
    # the platform sits at the home pose, its mass properties are the design's
    fq = mm.free_qadr
    np.testing.assert_allclose(d.qpos[fq:fq + 3], design.home_pose[:3], atol=1e-15)
    np.testing.assert_allclose(d.xmat[mm.platform_body].reshape(3, 3),
                               matrix_from_euler(design.home_pose[3:]), atol=1e-15)
    np.testing.assert_allclose(m.body_mass[mm.platform_body], design.platform.mass)
    np.testing.assert_allclose(m.body_ipos[mm.platform_body], design.platform.com, atol=1e-15)
    total = design.platform.mass + 6 * (design.lower_leg.mass + design.upper_leg.mass)
    np.testing.assert_allclose(mujoco.mj_getTotalmass(m), total, rtol=1e-14)
    # contacts off, auto-reset off, stiff constraints, damping and motors from the design
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    np.testing.assert_allclose(m.eq_solref, [[0.002, 1.0]] * 6)
    np.testing.assert_allclose(m.eq_solimp, [[0.99, 0.999, 0.0001, 0.5, 2.0]] * 6)
    slide_joints = m.dof_jntid[mm.slide_dadr]
    np.testing.assert_allclose(m.jnt_solref[slide_joints], [[0.002, 1.0]] * 6)
    lo, hi = design.stroke
    np.testing.assert_allclose(m.jnt_range[slide_joints],
                               np.column_stack([lo - design.home_lengths,
                                                hi - design.home_lengths]), atol=1e-15)
    np.testing.assert_allclose(m.dof_damping[mm.slide_dadr], design.friction.prismatic)
    base_dofs = np.setdiff1d(np.arange(m.nv), np.r_[mm.slide_dadr, mm.free_dadr + np.arange(6)])
    np.testing.assert_allclose(m.dof_damping[base_dofs], design.friction.base_joint)
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-design.actuator.force,
                                                       design.actuator.force]] * 6)
    np.testing.assert_allclose(m.actuator_forcerange, m.actuator_ctrlrange)
    np.testing.assert_allclose(m.opt.gravity, design.gravity)


def test_build_mjcf_refuses_soft_settings_mujoco_would_clamp(paper: PlatformDesign) -> None:
    with pytest.raises(InputError, match="below 2 x timestep"):
        smj.build_mjcf(paper, timestep=0.002)
    with pytest.raises(InputError, match="base_joint must be one of"):
        smj.build_mjcf(paper, base_joint="prismatic")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="dmin"):
        smj.ConstraintSettings(closure_solimp=(0.99, 1.0, 0.001, 0.5, 2.0))
    with pytest.raises(InputError, match="timestep"):
        smj.build_mjcf(paper, timestep=-1e-3)


@pytest.mark.parametrize("base_joint", BASE_JOINTS)
def test_export_mjcf_command_writes_a_loadable_model(tmp_path: Path, base_joint: str,
                                                     asym: PlatformDesign) -> None:
    design_file = save_design(asym, tmp_path / "asym.toml")
    out = tmp_path / "sub" / "model.xml"
    assert cli.main(["export-mjcf", str(out), "--design", str(design_file),
                     "--base-joint", base_joint]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nu == 6 and m.neq == 6
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    tips = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"leg{i}_tip") for i in range(6)]
    joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"platform_joint{i}")
              for i in range(6)]
    assert np.max(np.linalg.norm(d.site_xpos[tips] - d.site_xpos[joints], axis=1)) < 1e-12
    # the design went through its TOML file into the model
    platform = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "platform")
    np.testing.assert_allclose(m.body_mass[platform], asym.platform.mass)
    np.testing.assert_allclose(m.opt.gravity, asym.gravity)
    # refuses to overwrite without --force
    assert cli.main(["export-mjcf", str(out)]) == 1
    assert cli.main(["export-mjcf", str(out), "--force"]) == 0


# ---------------------------------------------------------------- posing (oracle check c)


@pytest.mark.parametrize("which", DESIGNS)
@pytest.mark.parametrize("base_joint", BASE_JOINTS)
def test_posing_closes_every_loop_at_position_velocity_acceleration(
        which: str, base_joint: str, paper: PlatformDesign, asym: PlatformDesign) -> None:
    design = _design(which, paper, asym)
    mm = smj.compile_model(design, base_joint=base_joint)  # type: ignore[arg-type]
    pose, twist, twist_dot = _states(design, 12, 5)
    js = mm.joint_state(pose, twist, twist_dot)
    m, d = mm.model, mm.data
    jac = np.zeros((3, m.nv))
    for k in range(pose.shape[0]):
        d.qpos[:] = js.qpos[k]
        d.qvel[:] = js.qvel[k]
        mujoco.mj_forward(m, d)
        assert mm.closure_error() < 1e-12
        Jc = mm.equality_jacobian()
        assert np.max(np.abs(Jc @ js.qvel[k])) < 1e-12
        jdot_qdot = np.zeros(18)
        for i in range(6):
            for site, body, sign in ((mm.tip_sites[i], mm.upper_bodies[i], 1.0),
                                     (mm.joint_sites[i], mm.platform_body, -1.0)):
                mujoco.mj_jacDot(m, d, jac, None, d.site_xpos[site], int(body))
                jdot_qdot[3 * i:3 * i + 3] += sign * (jac @ js.qvel[k])
        assert np.max(np.abs(Jc @ js.qacc[k] + jdot_qdot)) < 1e-10
        # leg lengths (joint-centre distances from MuJoCo's sites) = IK
        gap = d.site_xpos[mm.joint_sites] - d.site_xpos[mm.base_sites]
        np.testing.assert_allclose(np.linalg.norm(gap, axis=1),
                                   inverse_kinematics(design, pose[k]), atol=1e-12)


@pytest.mark.parametrize("base_joint", BASE_JOINTS)
def test_joint_state_rates_are_time_derivatives(base_joint: str,
                                                asym: PlatformDesign) -> None:
    """qvel and qacc against central differences of qpos and qvel along a trajectory
    (MuJoCo's mj_differentiatePos handles the quaternions)."""
    mm = smj.compile_model(asym, base_joint=base_joint)  # type: ignore[arg-type]
    traj, _ = random_smooth_trajectory(asym, 9)
    h = 1e-5
    for t in (0.3, 1.7, 3.1):
        s = traj.sample(np.array([t - h, t, t + h]))
        js = mm.joint_state(s.pose, s.twist, s.twist_dot)
        dq = np.zeros(mm.nv)
        mujoco.mj_differentiatePos(mm.model, dq, 2 * h, js.qpos[0], js.qpos[2])
        free_and_slides = np.r_[mm.free_dadr + np.arange(6), mm.slide_dadr]
        if base_joint == "universal":
            free_and_slides = np.r_[free_and_slides, mm.hinge_dadr.ravel()]
        np.testing.assert_allclose(dq[free_and_slides], js.qvel[1][free_and_slides],
                                   atol=1e-8)
        np.testing.assert_allclose((js.qvel[2] - js.qvel[0])[free_and_slides] / (2 * h),
                                   js.qacc[1][free_and_slides], atol=1e-5)


def test_posing_outside_the_stroke_is_refused(paper: PlatformDesign) -> None:
    mm = smj.compile_model(paper)
    with pytest.raises(UnreachablePoseError, match="outside the stroke"):
        mm.joint_state(paper.home_pose + [0, 0, 0.2, 0, 0, 0])


# ---------------------------------------------------------------- the rigid oracle (a), (b)


@pytest.mark.parametrize("base_joint", BASE_JOINTS)
def test_oracle_static_anchor_home(base_joint: str, paper: PlatformDesign) -> None:
    z = np.zeros(6)
    forces = smj.rigid_inverse_dynamics(paper, paper.home_pose, z, z,
                                        base_joint=base_joint)  # type: ignore[arg-type]
    np.testing.assert_allclose(forces, 12.706, atol=5e-4)
    light = paper.replace(lower_leg=_tiny(), upper_leg=_tiny())
    np.testing.assert_allclose(smj.rigid_inverse_dynamics(light, light.home_pose, z, z),
                               5.061, atol=5e-4)


def _tiny() -> object:
    from stewart import RigidBody

    return RigidBody(mass=1e-9, com=np.zeros(3), inertia=np.eye(3) * 1e-12)


@pytest.mark.parametrize("which", DESIGNS)
@pytest.mark.parametrize("base_joint", BASE_JOINTS)
def test_oracle_forces_reproduce_the_acceleration_in_mujoco_forward(
        which: str, base_joint: str, paper: PlatformDesign, asym: PlatformDesign) -> None:
    """Feed the oracle's forces to MuJoCo's own (soft) forward dynamics.

    The soft constraints leave an error ∝ ε = (1 − d)/d of the impedance d:
    at d = 0.9999 it is ≤ 1e-3 relative, it shrinks 10× from d = 0.999, and
    the extrapolation to ε = 0 agrees to ≤ 1e-5 relative."""
    design = _design(which, paper, asym)
    imps = (0.999, 0.9999)
    eps = [(1 - d) / d for d in imps]
    models = [smj.compile_model(design, base_joint=base_joint,  # type: ignore[arg-type]
                                constraints=smj.ConstraintSettings(
                                    closure_solimp=(d, d, 1e-4, 0.5, 2.0))) for d in imps]
    pose, twist, twist_dot = _states(design, 4, 17)
    wrench = np.array([3.0, -2.0, 5.0, 0.3, -0.2, 0.1])
    forces = smj.rigid_inverse_dynamics(design, pose, twist, twist_dot, wrench,
                                        model=models[0])
    for k in range(pose.shape[0]):
        acc = [smj.forward_twist_dot(mm, pose[k], twist[k], forces[k], wrench) for mm in models]
        scale = 1.0 + np.max(np.abs(twist_dot[k]))
        e0 = np.max(np.abs(acc[0] - twist_dot[k])) / scale
        e1 = np.max(np.abs(acc[1] - twist_dot[k])) / scale
        assert e1 <= 1e-3
        assert 7.0 < e0 / e1 < 13.0  # the error is the softness, ∝ ε
        rigid = acc[1] - (acc[1] - acc[0]) * eps[1] / (eps[1] - eps[0])
        assert np.max(np.abs(rigid - twist_dot[k])) / scale <= 1e-5


def test_oracle_is_vectorised_and_checks_inputs(paper: PlatformDesign) -> None:
    pose, twist, twist_dot = _states(paper, 6, 3)
    batch = smj.rigid_inverse_dynamics(paper, pose.reshape(2, 3, 6), twist.reshape(2, 3, 6),
                                       twist_dot.reshape(2, 3, 6))
    assert batch.shape == (2, 3, 6)
    one = smj.rigid_inverse_dynamics(paper, pose[4], twist[4], twist_dot[4])
    assert one.shape == (6,)
    np.testing.assert_allclose(batch[1, 1], one, atol=1e-12)
    # broadcasting a single state against many
    many = smj.rigid_inverse_dynamics(paper, pose, np.zeros(6), np.zeros(6))
    assert many.shape == (6, 6)
    with pytest.raises(InputError, match="twist must be finite"):
        smj.rigid_inverse_dynamics(paper, pose[0], [0, 0, np.nan, 0, 0, 0], np.zeros(6))
    with pytest.raises(InputError, match="different design"):
        smj.rigid_inverse_dynamics(paper.replace(name="x", stroke=(0.25, 0.5)), pose[0],
                                   twist[0], twist_dot[0], model=smj.compile_model(paper))


def test_platform_joint_friction_dissipates_the_relative_rotation(asym: PlatformDesign) -> None:
    """The Cs generalized force does power −Cs Σ |ω_leg − ω_p|² (ω from the hinge
    rates and the free joint, not from MuJoCo's cvel that the force uses)."""
    mm = smj.compile_model(asym)
    pose, twist, twist_dot = _states(asym, 5, 23)
    js = mm.joint_state(pose, twist, twist_dot)
    cs = asym.friction.platform_joint
    m, d = mm.model, mm.data
    for k in range(pose.shape[0]):
        d.qpos[:] = js.qpos[k]
        d.qvel[:] = js.qvel[k]
        mujoco.mj_forward(m, d)
        q = np.zeros(m.nv)
        smm.platform_joint_friction_qfrc(mm, q)
        power = 0.0
        for i in range(6):
            a, b = js.qpos[k, mm.hinge_qadr[i]]
            ad, bd = js.qvel[k, mm.hinge_dadr[i]]
            frame = asym.leg_frames[i]
            ca, sa = math.cos(a), math.sin(a)
            axis2 = frame @ np.array([0.0, ca, sa])  # F Rx(α) e_y
            w_leg = ad * frame[:, 0] + bd * axis2
            w_p = twist[k, 3:]
            power -= cs * float(np.sum((w_leg - w_p) ** 2))
        np.testing.assert_allclose(q @ js.qvel[k], power, rtol=1e-10, atol=1e-14)
        assert power < 0.0


# ---------------------------------------------------------------- the plant


@pytest.mark.parametrize("which", DESIGNS)
@pytest.mark.parametrize("base_joint", BASE_JOINTS)
def test_reset_measures_what_kinematics_predicts(which: str, base_joint: str,
                                                 paper: PlatformDesign, asym: PlatformDesign,
                                                 assert_poses_close: Callable[..., None]
                                                 ) -> None:
    design = _design(which, paper, asym)
    plant = smj.MujocoPlant(design, base_joint=base_joint)  # type: ignore[arg-type]
    pose, twist, _ = _states(design, 3, 41)
    for k in range(3):
        m = plant.reset(pose[k], twist[k])
        assert m.time == 0.0 and plant.time == 0.0
        np.testing.assert_allclose(m.leg_lengths, inverse_kinematics(design, pose[k]),
                                   atol=1e-12)
        np.testing.assert_allclose(m.leg_rates, leg_rates(design, pose[k], twist[k]),
                                   atol=1e-12)
        np.testing.assert_allclose(m.leg_rates, inverse_jacobian(design, pose[k]) @ twist[k],
                                   atol=1e-12)
        assert_poses_close(m.pose, pose[k], atol_m=1e-15, atol_rad=1e-14)
        np.testing.assert_allclose(m.twist, twist[k], atol=1e-14)  # ω back in the base frame
        np.testing.assert_array_equal(m.actuator_forces, 0.0)
        assert plant.closure_error < 1e-12


def test_measured_lengths_are_joint_centre_distances_while_moving(paper: PlatformDesign,
                                                                  assert_poses_close:
                                                                  Callable[..., None]) -> None:
    """After steps the measurement (from qpos) equals MuJoCo's refreshed sites and
    IK of the measured pose to within the (µm) closure stretch."""
    plant = smj.MujocoPlant(paper)
    ref, _ = paper_reference_for(paper)
    track_with_leg_pd(plant, ref, 0.3, measure_closure=False)
    m = plant.step(np.full(6, 13.0), 1e-3)
    d = plant.data
    mujoco.mj_kinematics(plant.model, d)
    mm = plant.mj
    own = np.linalg.norm(d.site_xpos[mm.tip_sites] - d.site_xpos[mm.base_sites], axis=1)
    np.testing.assert_allclose(m.leg_lengths, own, atol=1e-14)
    np.testing.assert_allclose(m.leg_lengths, inverse_kinematics(paper, m.pose),
                               atol=2 * plant.closure_error + 1e-12)
    R = d.xmat[mm.platform_body].reshape(3, 3)
    assert_poses_close(m.pose, np.r_[d.xpos[mm.platform_body],
                                     [math.atan2(R[2, 1], R[2, 2]),
                                      math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])),
                                      math.atan2(R[1, 0], R[0, 0])]],
                       atol_m=1e-15, atol_rad=1e-14)


@pytest.mark.parametrize("which", DESIGNS)
def test_static_forces_hold_the_platform(which: str, paper: PlatformDesign,
                                         asym: PlatformDesign) -> None:
    design = _design(which, paper, asym)
    pose = design.home_pose + np.array([0.01, -0.008, 0.02, 0.05, -0.04, 0.06])
    z = np.zeros(6)
    forces = smj.rigid_inverse_dynamics(design, pose, z, z)
    plant = smj.MujocoPlant(design)
    plant.reset(pose)
    for _ in range(1000):
        m = plant.step(forces, 1e-3)
    # the settling of the µm closure stretch seeds the (unstable, force-controlled)
    # equilibrium; over 1 s the platform stays within ~10 µm and 0.005°
    assert np.linalg.norm(m.pose[:3] - pose[:3]) < 20e-6
    assert geodesic_angle(matrix_from_euler(m.pose[3:]), matrix_from_euler(pose[3:])) < 1e-4
    assert np.max(np.abs(m.twist)) < 1e-3
    np.testing.assert_allclose(m.actuator_forces, forces, atol=1e-12)


def test_home_static_stretch_is_sub_micrometre(paper: PlatformDesign) -> None:
    z = np.zeros(6)
    forces = smj.rigid_inverse_dynamics(paper, paper.home_pose, z, z)
    plant = smj.MujocoPlant(paper)
    for _ in range(500):
        m = plant.step(forces, 1e-3)
    assert plant.closure_error < 1e-6
    assert np.linalg.norm(m.pose[:3] - paper.home_pose[:3]) < 1e-6


def test_forces_are_clipped_and_the_applied_ones_logged(paper: PlatformDesign) -> None:
    plant = smj.MujocoPlant(paper)
    cmd = np.array([500.0, -450.0, 12.0, 300.0, -299.0, 0.0])
    m = plant.step(cmd, 1e-3)
    np.testing.assert_allclose(m.actuator_forces, [300.0, -300.0, 12.0, 300.0, -299.0, 0.0])
    np.testing.assert_allclose(m.actuator_forces, plant.data.actuator_force)
    m = plant.step([20.0, 20.0, 20.0, 20.0, 20.0, 1e6], 1e-3)  # a list, through check_forces
    np.testing.assert_allclose(m.actuator_forces, [20.0] * 5 + [300.0])


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "bindings"])
def test_bad_commands_never_reach_mujoco(paper: PlatformDesign, compiled: bool) -> None:
    plant = smj.MujocoPlant(paper, compiled=compiled)
    assert plant.stepping == ("compiled" if compiled else "bindings")
    plant.step(np.full(6, 12.7), 1e-3)
    before = np.array(plant.data.ctrl)
    t = plant.time
    for bad in (np.array([1.0, 2.0, np.nan, 0.0, 0.0, 0.0]), np.full(6, np.inf)):
        with pytest.raises(InputError, match="non-finite forces never reach the plant"):
            plant.step(bad, 1e-3)
    with pytest.raises(InputError, match="shape"):
        plant.step(np.zeros(5), 1e-3)
    with pytest.raises(InputError, match="multiple of the MuJoCo timestep"):
        plant.step(np.zeros(6), 1.5e-3)
    with pytest.raises(InputError, match="multiple of the MuJoCo timestep"):
        plant.step(np.zeros(6), math.nan)
    np.testing.assert_array_equal(plant.data.ctrl, before)
    assert plant.time == t and plant.data.warning.number.sum() == 0


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "bindings"])
def test_step_takes_substeps(paper: PlatformDesign, compiled: bool) -> None:
    plant = smj.MujocoPlant(paper, compiled=compiled)
    m = plant.step(np.full(6, 12.7), 5e-3)
    assert m.time == pytest.approx(5e-3, abs=1e-15)
    fine = smj.MujocoPlant(paper)
    for _ in range(5):
        f = fine.step(np.full(6, 12.7), 1e-3)
    np.testing.assert_allclose(m.pose, f.pose, atol=1e-15)


class _NaNInjectingPlant(smj.MujocoPlant):
    """Injects a fault *inside* the simulator (a NaN velocity), past the checks."""

    def inject(self) -> None:
        self.data.qvel[self.mj.free_dadr + 3] = np.nan


class _AutoResetPlant(smj.MujocoPlant):
    """Re-enables MuJoCo's silent auto-reset to show the clock check catches it."""

    def __init__(self, design: PlatformDesign, compiled: bool = True) -> None:
        super().__init__(design, compiled=compiled)
        self.model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "bindings"])
def test_divergence_on_absurd_forces_is_loud(paper: PlatformDesign, compiled: bool,
                                            tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capfd: pytest.CaptureFixture[str],
                                            caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.chdir(tmp_path)
    absurd = paper.replace(actuator=ActuatorLimits(force=1e9), stroke=(0.36, 0.3625))
    plant = smj.MujocoPlant(absurd, compiled=compiled)
    forces = np.array([1e9, -1e9, 1e9, -1e9, 1e9, -1e9])
    times = [plant.time]
    with pytest.raises(PlantDivergenceError, match=r"mjWARN_BADQACC.*leg lengths"):
        for _ in range(50):
            times.append(plant.step(forces, 1e-3).time)
    # MuJoCo's text went to the log: nothing on stdout, no MUJOCO_LOG.TXT in the cwd
    assert "QACC" in caplog.text
    assert "QACC" not in capfd.readouterr().out
    assert list(tmp_path.iterdir()) == []
    assert np.all(np.diff(times) > 0) and plant.time >= times[-1]
    with pytest.raises(PlantDivergenceError, match="call reset"):
        plant.step(np.zeros(6), 1e-3)
    m = plant.reset()
    assert m.time == 0.0 and plant.step(np.zeros(6), 1e-3).time > 0


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "bindings"])
def test_divergence_on_non_finite_state_names_time_and_state(paper: PlatformDesign,
                                                             compiled: bool) -> None:
    plant = _NaNInjectingPlant(paper, compiled=compiled)
    for _ in range(3):
        plant.step(np.full(6, 12.7), 1e-3)
    plant.inject()
    with pytest.raises(PlantDivergenceError,
                       match=r"from t = 0\.003000 s.*mjWARN_BADQVEL.*platform position"):
        plant.step(np.full(6, 12.7), 1e-3)
    assert plant.time >= 0.003


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "bindings"])
def test_a_silent_mujoco_reset_is_caught_by_the_clock(paper: PlatformDesign,
                                                      compiled: bool) -> None:
    plant = _AutoResetPlant(paper, compiled=compiled)
    for _ in range(5):
        plant.step(np.full(6, 12.7), 1e-3)
    plant.data.qvel[0] = np.nan  # MuJoCo would reset to t = 0 and clear its warnings
    with pytest.raises(PlantDivergenceError, match="the clock went from t = 0.005000 s"):
        plant.step(np.full(6, 12.7), 1e-3)
    assert plant.time == pytest.approx(0.005)  # never backwards


def test_closure_stays_within_10um_on_the_paper_trajectory(paper: PlatformDesign) -> None:
    plant = smj.MujocoPlant(paper)
    ref, scale = paper_reference_for(paper)
    assert scale == 1.0
    run = track_with_leg_pd(plant, ref, 10.0)
    assert run.closure_error.max() <= CLOSURE_LIMIT_M
    assert np.abs(run.leg_error).max() < 1e-3  # the PD really tracks
    assert np.abs(run.forces).max() > 15.0     # and the legs are loaded


def test_end_stops_overrun_less_than_1_5_mm(paper: PlatformDesign) -> None:
    plant = smj.MujocoPlant(paper)
    for leg in range(6):
        for side in ("max", "min"):
            r = end_stop_overrun(plant, leg, side)
            assert r.overrun <= OVERRUN_LIMIT_M, (leg, side, r)
            assert abs(abs(r.impact_speed) - 0.2) < 0.02  # it really hit at 0.2 m/s
            assert abs(r.applied_force) == paper.actuator.force  # pushed at the limit
            assert 0.0 < r.steady_overrun < r.overrun


def test_default_stiffness_would_let_the_stops_give_way(paper: PlatformDesign) -> None:
    """MuJoCo's default limit softness (solref 0.02 1, solimp 0.9 0.95 0.001) lets
    the same test overrun by many mm: the stiff settings are what keep it small."""
    soft = smj.ConstraintSettings(limit_solref=(0.02, 1.0),
                                  limit_solimp=(0.9, 0.95, 0.001, 0.5, 2.0))
    plant = smj.MujocoPlant(paper, constraints=soft)
    r = end_stop_overrun(plant, 0, "max")
    assert r.overrun > 3 * OVERRUN_LIMIT_M


def test_noise_is_seeded_and_deterministic(paper: PlatformDesign) -> None:
    def run(noise: MeasurementNoise | None, seed: int = 7) -> np.ndarray:
        plant = smj.MujocoPlant(paper, noise=noise, noise_seed=seed)
        out = [plant.reset().leg_lengths]
        for _ in range(200):
            m = plant.step(np.full(6, 12.7), 1e-3)
            out.append(np.r_[m.leg_lengths, m.leg_rates])
        out.append(plant.reset().leg_lengths)
        return np.concatenate(out)

    noise = MeasurementNoise(length_std_m=1e-5, rate_std_m_s=1e-3)
    a, b = run(noise), run(noise)
    np.testing.assert_array_equal(a, b)
    clean = run(None)
    other = run(noise, seed=8)
    assert not np.array_equal(a, other)
    lengths = np.concatenate([a[6:-6].reshape(-1, 12)[:, :6].ravel()])
    rates = a[6:-6].reshape(-1, 12)[:, 6:].ravel()
    c_l = clean[6:-6].reshape(-1, 12)[:, :6].ravel()
    c_r = clean[6:-6].reshape(-1, 12)[:, 6:].ravel()
    assert np.std(lengths - c_l) == pytest.approx(1e-5, rel=0.15)
    assert np.std(rates - c_r) == pytest.approx(1e-3, rel=0.15)
    # the reset restarts the generator: first and last samples carry equal noise
    np.testing.assert_allclose(a[:6] - clean[:6], a[-6:] - clean[-6:], atol=1e-15)
    with pytest.raises(InputError, match="MeasurementNoise"):
        smj.MujocoPlant(paper, noise=object())  # type: ignore[arg-type]


def test_cs_adds_the_friction_the_oracle_assumes(paper: PlatformDesign) -> None:
    """The plant's per-step Cs torques (xfrc_applied) are the generalized force
    the oracle subtracts: equal as generalized forces at the same state."""
    plant = smj.MujocoPlant(paper.replace(friction=Friction(platform_joint=0.4)))
    pose, twist, _ = _states(paper, 1, 3)
    plant.reset(pose[0], twist[0])
    m, d = plant.model, plant.data
    mujoco.mj_step1(m, d)
    smj._cs_torque_kernel(d.cvel, plant.mj.upper_bodies, plant.mj.platform_body, 0.4,
                          d.xfrc_applied)
    from_xfrc = np.zeros(m.nv)
    for body in range(m.nbody):
        mujoco.mj_applyFT(m, d, d.xfrc_applied[body, :3].copy(), d.xfrc_applied[body, 3:].copy(),
                          d.xipos[body].copy(), body, from_xfrc)
    mm = plant.mj
    mm.data.qpos[:] = d.qpos
    mm.data.qvel[:] = d.qvel
    mujoco.mj_forward(mm.model, mm.data)
    from_oracle = np.zeros(m.nv)
    smm.platform_joint_friction_qfrc(mm, from_oracle)
    np.testing.assert_allclose(from_xfrc, from_oracle, atol=1e-15)
    assert np.max(np.abs(from_oracle)) > 1e-3


def test_reset_refuses_poses_outside_the_stroke(paper: PlatformDesign) -> None:
    plant = smj.MujocoPlant(paper)
    with pytest.raises(UnreachablePoseError, match="leg 0"):
        plant.reset(paper.home_pose + np.array([0, 0, 0.3, 0, 0, 0]))
    with pytest.raises(InputError, match="finite"):
        plant.reset(np.r_[paper.home_pose[:5], np.nan])


def test_module_helpers_cache_one_model_per_design() -> None:
    d = paper_design()
    js1 = smj.joint_state(d, d.home_pose)
    js2 = smj.joint_state(d, d.home_pose)
    np.testing.assert_array_equal(js1.qpos, js2.qpos)
    assert smm.cached_model(d, "universal") is smm.cached_model(d, "universal")


@pytest.mark.parametrize("cs", [0.0, 0.05])
def test_compiled_step_is_bitwise_the_bindings_step(paper: PlatformDesign, cs: float) -> None:
    # docs/plants.md "Compiled stepping": the same operations in the same order,
    # so every measured value and the whole MuJoCo state are bitwise equal,
    # with and without the platform-joint friction and with substeps
    design = paper.replace(friction=dataclasses.replace(paper.friction, platform_joint=cs))
    fast = smj.MujocoPlant(design)
    slow = smj.MujocoPlant(design, compiled=False)
    assert (fast.stepping, slow.stepping) == ("compiled", "bindings")
    forces = np.random.default_rng(7).normal(0.0, 150.0, (400, 6)) + 12.7
    for k, f in enumerate(forces):
        dt = 2e-3 if k % 3 == 0 else 1e-3
        a, b = fast.step(f, dt), slow.step(f, dt)
        for name in ("leg_lengths", "leg_rates", "actuator_forces", "pose", "twist"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert a.time == b.time
    for name in ("qpos", "qvel", "qacc", "ctrl", "xfrc_applied", "actuator_force"):
        np.testing.assert_array_equal(getattr(fast.data, name), getattr(slow.data, name))


def test_compiled_stepping_is_used_only_where_mujoco_cannot_error(paper: PlatformDesign) -> None:
    from stewart.plants import mjcall

    # this project's machines are Linux: the compiled step must be in use there
    assert mjcall.AVAILABLE, mjcall.UNAVAILABLE_REASON
    plant = smj.MujocoPlant(paper)
    assert mjcall.arena_is_ample(plant.model, plant.data) is None
    # a model that can make contacts could run MuJoCo's arena out (an error
    # that would end the process inside a compiled call): refused
    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom type='plane' size='1 1 .1'/><body pos='0 0 .2'>"
        "<freejoint/><geom type='sphere' size='.05'/></body></worldbody></mujoco>")
    assert "contacts" in (mjcall.arena_is_ample(m, mujoco.MjData(m)) or "")
    # an arena too small for the model's largest constraint set: refused
    chain = "".join("<body><joint type='hinge' range='-1 1'/>"
                    "<geom type='sphere' size='.05' mass='1'/>" for _ in range(20))
    small = mujoco.MjModel.from_xml_string(
        "<mujoco><size memory='64K'/><option><flag contact='disable'/></option><worldbody>"
        + chain + "</body>" * 20 + "</worldbody></mujoco>")
    assert "arena" in (mjcall.arena_is_ample(small, mujoco.MjData(small)) or "")
