"""The key acceptance check: our Newton–Euler inverse dynamics against an
independent engine — the rigid inverse dynamics of the MuJoCo model
(docs/plants.md: ``[B J_cᵀ][F; λ] = M q̈ + bias − passive``), ≤ 1e-6 N.

Both sides get exact velocities and accelerations.  Trajectories: the paper's
(roll and heave only) and random smooth ones in which all six coordinates move;
designs: the default and an asymmetric one with offset COMs and a full
platform inertia, with friction on (Cp, Cu, Cs) and an external wrench, and
that one again with slide springs (MuJoCo's ``stiffness``/``springref``).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dynamics_cases import paper_samples, random_trajectory
from stewart import Friction, PlatformDesign, SlideSprings
from stewart import dynamics as dy
from stewart.kinematics import leg_geometry, leg_rates
from stewart.plants import mujoco as smj

TOL_N = 1e-6
SPRINGS = SlideSprings(stiffness=[500.0, 320.0, 0.0, 810.0, 45.0, 1500.0],
                       rest_length=[0.30, 0.42, 0.0, 0.36, 0.25, 0.38])


def _designs(paper: PlatformDesign, general: PlatformDesign) -> dict[str, PlatformDesign]:
    return {
        "paper": paper,
        # asymmetric, offset COMs, full inertia, and friction unlike the defaults
        # (stroke widened so the paper trajectory stays posable on this geometry)
        "general": general.replace(friction=Friction(prismatic=35.0, base_joint=0.12,
                                                     platform_joint=0.08),
                                   stroke=(0.22, 0.52)),
        "sprung": general.replace(friction=Friction(prismatic=35.0, base_joint=0.12,
                                                    platform_joint=0.08),
                                  stroke=(0.22, 0.52), spring=SPRINGS),
    }


@pytest.mark.parametrize("which", ["paper", "general", "sprung"])
def test_paper_trajectory_agrees_with_mujoco(which: str, paper: PlatformDesign,
                                             general_design: PlatformDesign) -> None:
    design = _designs(paper, general_design)[which]
    times = np.linspace(0.0, 10.0, 161)
    pose, twist, twist_dot = paper_samples(times)
    ours = dy.inverse_dynamics(design, pose, twist, twist_dot)
    theirs = smj.rigid_inverse_dynamics(design, pose, twist, twist_dot)
    assert np.max(np.abs(ours)) > 5.0
    assert np.max(np.abs(ours - theirs)) <= TOL_N


@pytest.mark.parametrize("which", ["paper", "general", "sprung"])
@pytest.mark.parametrize("seed", [1, 2])
def test_random_trajectories_agree_with_mujoco(which: str, seed: int, paper: PlatformDesign,
                                               general_design: PlatformDesign) -> None:
    design = _designs(paper, general_design)[which]
    traj = random_trajectory(design, seed)
    times = np.linspace(0.0, 6.0, 121)
    pose, twist, twist_dot = traj.sample(times)
    # every coordinate really moves
    assert np.all(np.ptp(pose, axis=0) > 0.5 * traj.amplitude)
    wrench = np.random.default_rng(seed).normal(size=(times.size, 6)) * [4, 4, 4, .4, .4, .4]
    ours = dy.inverse_dynamics(design, pose, twist, twist_dot, wrench)
    theirs = smj.rigid_inverse_dynamics(design, pose, twist, twist_dot, wrench)
    assert np.max(np.abs(ours - theirs)) <= TOL_N


def test_fast_motion_agrees_with_mujoco(general_design: PlatformDesign) -> None:
    """Large velocities make the gyroscopic and spin terms dominate."""
    traj = random_trajectory(general_design, 7, scale=0.8, fmax=25.0)
    pose, twist, twist_dot = traj.sample(np.linspace(0.0, 2.0, 81))
    ours = dy.inverse_dynamics(general_design, pose, twist, twist_dot)
    theirs = smj.rigid_inverse_dynamics(general_design, pose, twist, twist_dot)
    assert np.max(np.abs(ours)) > 40.0
    assert np.max(np.abs(ours - theirs)) <= TOL_N


def test_leg_frames_and_rates_match_mujoco(general_design: PlatformDesign) -> None:
    """Posing MuJoCo with our universal-joint state reproduces our leg frames,
    leg angular velocities (spin included) and closes every loop."""
    design = general_design
    model = smj.compile_model(design)
    traj = random_trajectory(design, 3)
    pose, twist, twist_dot = traj.sample(np.linspace(0.0, 3.0, 13))
    motion = dy.leg_motion(design, pose, twist, twist_dot)
    js = model.joint_state(pose, twist, twist_dot)
    m, d = model.model, model.data
    # MuJoCo's own pose of the model uses the same hinge convention
    np.testing.assert_allclose(js.qpos[:, model.hinge_qadr], motion.angles, atol=1e-13)
    np.testing.assert_allclose(js.qvel[:, model.hinge_dadr], motion.rates, atol=1e-12)
    np.testing.assert_allclose(js.qacc[:, model.hinge_dadr], motion.accels, atol=1e-11)
    for k in range(pose.shape[0]):
        qpos = js.qpos[k].copy()
        qvel = js.qvel[k].copy()
        qpos[model.hinge_qadr] = motion.angles[k]
        qvel[model.hinge_dadr] = motion.rates[k]
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(m, d)
        assert model.closure_error() < 1e-12
        for i in range(6):
            for body in (model.lower_bodies[i], model.upper_bodies[i]):
                np.testing.assert_allclose(d.xmat[body].reshape(3, 3), motion.frames[k, i],
                                           atol=1e-13)
                np.testing.assert_allclose(d.cvel[body, :3], motion.omega[k, i], atol=1e-12)


def test_generated_model_carries_the_springs_as_mujoco_passive_forces(
        general_design: PlatformDesign) -> None:
    """MuJoCo's own spring, read back: at random states of the generated model
    the slides' ``qfrc_passive`` is −k (l − l_rest) − Cp l̇ with l the joint-to-
    joint length, and the compiled stiffness and reference are the design's."""
    design = _designs(general_design, general_design)["sprung"]
    model = smj.compile_model(design)
    m, d = model.model, model.data
    slides = [int(m.dof_jntid[k]) for k in model.slide_dadr]
    np.testing.assert_array_equal(m.jnt_stiffness[slides], SPRINGS.stiffness)
    traj = random_trajectory(design, 5)
    pose, twist, _ = traj.sample(np.linspace(0.0, 3.0, 7))
    lengths = leg_geometry(design, pose).lengths
    rates = leg_rates(design, pose, twist)
    js = model.joint_state(pose, twist)
    for k in range(pose.shape[0]):
        d.qpos[:] = js.qpos[k]
        d.qvel[:] = js.qvel[k]
        mujoco.mj_forward(m, d)
        expected = (-SPRINGS.stiffness * (lengths[k] - SPRINGS.rest_length)
                    - design.friction.prismatic * rates[k])
        expected[SPRINGS.stiffness == 0.0] = -design.friction.prismatic * rates[k][
            SPRINGS.stiffness == 0.0]
        np.testing.assert_allclose(d.qfrc_passive[model.slide_dadr], expected, atol=1e-9)
    # and the spring force is really there (not only damping)
    assert np.max(np.abs(SPRINGS.stiffness * (lengths - SPRINGS.rest_length))) > 10.0
