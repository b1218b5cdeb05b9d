"""Newton–Euler dynamics: hand anchors, closed forms and self-consistency oracles.

The independent-engine check (MuJoCo) is in test_dynamics_vs_mujoco.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dynamics_cases import FD8, paper_samples, random_trajectory
from stewart import Friction, PlatformDesign, RigidBody, SlideSprings, paper_design
from stewart import dynamics as dy
from stewart.errors import DesignError, InputError, SingularityError
from stewart.kinematics import inverse_jacobian, leg_geometry, leg_rates
from stewart.rotations import euler_from_matrix, euler_rate_matrix, matrix_from_euler, skew

G = 9.81
NO_FRICTION = Friction(prismatic=0.0, base_joint=0.0, platform_joint=0.0)
#: slide springs unlike each other (stiffness and rest lengths per leg)
SPRINGS = SlideSprings(stiffness=[500.0, 320.0, 0.0, 810.0, 45.0, 1500.0],
                       rest_length=[0.30, 0.42, 0.0, 0.36, 0.25, 0.38])


def _pick(which: str, paper: PlatformDesign, general: PlatformDesign) -> PlatformDesign:
    """"paper", "general", or "sprung" (the general design with SPRINGS)."""
    if which == "sprung":
        return general.replace(spring=SPRINGS)
    return paper if which == "paper" else general


def _massless_legs(design: PlatformDesign) -> PlatformDesign:
    tiny = np.eye(3) * 1e-12
    return design.replace(
        lower_leg=RigidBody(mass=1e-9, com=design.lower_leg.com, inertia=tiny),
        upper_leg=RigidBody(mass=1e-9, com=design.upper_leg.com, inertia=tiny))


def _symmetric_design(base_radius: float, platform_radius: float, base_z: float,
                      half_angle_deg: float, offset_deg: float) -> PlatformDesign:
    """Three mirror-symmetric leg pairs (3-fold symmetry, mirror planes)."""
    a = np.deg2rad(half_angle_deg)
    o = np.deg2rad(offset_deg)
    base_ang = np.array([-a, a, 2 * np.pi / 3 - a, 2 * np.pi / 3 + a,
                         4 * np.pi / 3 - a, 4 * np.pi / 3 + a])
    plat_ang = np.array([-o, o, 2 * np.pi / 3 - o, 2 * np.pi / 3 + o,
                         4 * np.pi / 3 - o, 4 * np.pi / 3 + o])
    b = np.column_stack([base_radius * np.cos(base_ang), base_radius * np.sin(base_ang),
                         np.full(6, base_z)])
    p = np.column_stack([platform_radius * np.cos(plat_ang),
                         platform_radius * np.sin(plat_ang), np.zeros(6)])
    return PlatformDesign.from_points(b, p, stroke=(0.1, 0.8))


def _hand_static_force(design: PlatformDesign, pose: np.ndarray) -> float:
    """Leg force of a symmetric design at a level pose, by hand.

    Each leg is inclined by θ from the vertical (cos θ = n_z) and both parts
    have their COMs on the leg axis.  The leg's weight moment about the base
    joint, ``(m_d c_d + m_u (l − c_u)) g sin θ``, is held by a tip force
    normal to the leg of that moment over ``l``; along the leg the upper part
    adds ``m_u g cos θ``.  Vertical balance of the platform then gives
    ``F = [m_p g / 6 + m_u g cos²θ + (m_d c_d + m_u (l − c_u)) g sin²θ / l] / cos θ``.
    """
    geo = leg_geometry(design, pose)
    nz = float(geo.directions[0, 2])
    length = float(geo.lengths[0])
    md, cd = design.lower_leg.mass, float(design.lower_leg.com[2])
    mu, cu = design.upper_leg.mass, float(-design.upper_leg.com[2])
    mp = design.platform.mass
    sin2 = 1.0 - nz * nz
    return (mp * G / 6 + mu * G * nz * nz + (md * cd + mu * (length - cu)) * G * sin2 / length) / nz


# ---------------------------------------------------------------- hand anchors


def test_home_anchor_platform_and_legs(paper: PlatformDesign) -> None:
    forces = dy.inverse_dynamics(paper, paper.home_pose, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(forces, 12.706, atol=5e-4)
    np.testing.assert_allclose(forces, _hand_static_force(paper, paper.home_pose), rtol=1e-12)


def test_home_anchor_massless_legs(paper: PlatformDesign) -> None:
    light = _massless_legs(paper)
    forces = dy.inverse_dynamics(light, light.home_pose, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(forces, 5.061, atol=5e-4)
    # a sixth of the platform's weight along each leg: F n_z = m_p g / 6
    nz = leg_geometry(light, light.home_pose).directions[:, 2]
    np.testing.assert_allclose(forces * nz, paper.platform.mass * G / 6, rtol=1e-8)


@pytest.mark.parametrize("geometry", [(0.15, 0.10, -0.05, 12.5, 47.5),
                                      (0.20, 0.08, 0.0, 20.0, 40.0),
                                      (0.10, 0.10, -0.02, 10.0, 50.0)])
@pytest.mark.parametrize("height", [0.26, 0.30, 0.36])
def test_symmetric_closed_form(geometry: tuple[float, ...], height: float) -> None:
    design = _symmetric_design(*geometry)
    pose = np.array([0.0, 0.0, height, 0.0, 0.0, 0.0])
    forces = dy.inverse_dynamics(design, pose, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(forces, _hand_static_force(design, pose), rtol=1e-11)


def test_single_vertical_leg_limit() -> None:
    """A vertical leg carries its upper part and a sixth of the platform; its
    lower part's weight goes straight into the base joint.

    Six vertical legs make J⁻¹ singular (no horizontal stiffness), so the
    vertical leg is taken as the limit of a symmetric design whose legs lean
    by a small angle θ (here θ ≈ 0.33°); the remaining term is ∝ sin²θ.
    """
    # base joints under the platform joints, twisted by a hair so J⁻¹ is regular
    design = _symmetric_design(0.1, 0.1, 0.0, 15.0, 16.0)
    pose = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    nz = leg_geometry(design, pose).directions[:, 2]
    assert np.all(nz > np.cos(np.deg2rad(0.5)))
    forces = dy.inverse_dynamics(design, pose, np.zeros(6), np.zeros(6))
    vertical = design.platform.mass * G / 6 + design.upper_leg.mass * G
    np.testing.assert_allclose(forces, vertical, rtol=1e-4)
    np.testing.assert_allclose(forces, _hand_static_force(design, pose), rtol=1e-9)
    # gravity along the leg of a *lower* part does nothing (carried by the joint)
    heavy_lower = design.replace(lower_leg=RigidBody(mass=25.0, com=[0, 0, 0.125],
                                                     inertia=np.diag([0.1, 0.1, 0.01])))
    forces_heavy = dy.inverse_dynamics(heavy_lower, pose, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(forces_heavy, forces, rtol=1e-3)


def test_statics_matches_workspace_statics(paper: PlatformDesign,
                                           general_design: PlatformDesign) -> None:
    """At rest the dynamics equals the workspace module's own statics solve.

    Leg COMs on the leg axis here: with off-axis leg COMs the weight moment has
    a component along the leg, which the universal joint's cross carries only
    along ``a₁ × a₂`` (not along the leg); the dynamics (and MuJoCo,
    test_dynamics_vs_mujoco.py) handle that, the workspace statics does not yet.
    """
    from stewart import workspace

    on_axis = general_design.replace(
        lower_leg=RigidBody(mass=0.9, com=[0, 0, 0.11], inertia=general_design.lower_leg.inertia),
        upper_leg=RigidBody(mass=0.6, com=[0, 0, -0.14],
                            inertia=general_design.upper_leg.inertia))
    rng = np.random.default_rng(3)
    for design in (paper, on_axis):
        poses = design.home_pose + rng.uniform(-1, 1, (40, 6)) * [0.03, 0.03, 0.04, 0.3, 0.3,
                                                                   0.3]
        wrench = rng.normal(size=6) * [5, 5, 5, 0.5, 0.5, 0.5]
        ours = dy.inverse_dynamics(design, poses, np.zeros(6), np.zeros(6), wrench)
        theirs = workspace.static_leg_forces(design, poses,
                                             workspace.Payload(mass=0.0, wrench=wrench),
                                             include_legs=True)
        np.testing.assert_allclose(ours, theirs, atol=1e-10)


# ---------------------------------------------------------------- limits and conventions


def test_massless_legs_tend_to_platform_rigid_body(general_design: PlatformDesign) -> None:
    """Legs of 1e-9 kg: (J⁻¹)ᵀ F = platform Newton–Euler − W (statics at rest)."""
    design = _massless_legs(general_design).replace(friction=NO_FRICTION)
    traj = random_trajectory(design, 11)
    pose, twist, twist_dot = traj.sample(np.linspace(0.0, 4.0, 60))
    rng = np.random.default_rng(4)
    wrench = rng.normal(size=(60, 6))
    forces = dy.inverse_dynamics(design, pose, twist, twist_dot, wrench)
    # the platform alone, written out independently
    body = design.platform
    R = leg_geometry(design, pose).R
    rho = R @ body.com
    w, wd = twist[:, 3:], twist_dot[:, 3:]
    acc_c = twist_dot[:, :3] + np.cross(wd, rho) + np.cross(w, np.cross(w, rho))
    f = body.mass * (acc_c - design.gravity)
    Ib = R @ body.inertia @ np.swapaxes(R, -1, -2)
    m = (np.cross(rho, f) + np.einsum("kij,kj->ki", Ib, wd)
         + np.cross(w, np.einsum("kij,kj->ki", Ib, w)))
    needed = np.concatenate([f, m], axis=1) - wrench
    expected = np.linalg.solve(np.swapaxes(inverse_jacobian(design, pose), -1, -2),
                               needed[..., None])[..., 0]
    np.testing.assert_allclose(forces, expected, atol=1e-6)
    # and at rest: exactly the statics (J⁻¹)ᵀ F = W_gravity + W
    rest = dy.inverse_dynamics(design, pose, np.zeros(6), np.zeros(6), wrench)
    weight = body.mass * design.gravity
    gw = np.concatenate([np.broadcast_to(weight, rho.shape), np.cross(rho, weight)], axis=1)
    statics = np.linalg.solve(np.swapaxes(inverse_jacobian(design, pose), -1, -2),
                              (-gw - wrench)[..., None])[..., 0]
    np.testing.assert_allclose(rest, statics, atol=1e-6)


def test_task_space_convention(general_design: PlatformDesign) -> None:
    """M twist_dot + η = (J⁻¹)ᵀ F + W, and bias(wrench) = η − W."""
    traj = random_trajectory(general_design, 5)
    pose, twist, twist_dot = traj.sample(np.linspace(0.0, 3.0, 25))
    wrench = np.random.default_rng(1).normal(size=(25, 6))
    forces = dy.inverse_dynamics(general_design, pose, twist, twist_dot, wrench)
    ts = dy.task_space_dynamics(general_design, pose, twist)
    lhs = np.einsum("kij,kj->ki", ts.mass_matrix, twist_dot) + ts.bias
    rhs = np.einsum("kji,kj->ki", ts.inverse_jacobian, forces) + wrench
    np.testing.assert_allclose(lhs, rhs, atol=1e-10)
    np.testing.assert_allclose(ts.inverse_jacobian, inverse_jacobian(general_design, pose),
                               atol=1e-15)
    np.testing.assert_allclose(dy.mass_matrix(general_design, pose), ts.mass_matrix,
                               atol=1e-15)
    np.testing.assert_allclose(dy.bias(general_design, pose, twist, wrench), ts.bias - wrench,
                               atol=1e-12)


def test_forward_inverts_inverse(paper: PlatformDesign, general_design: PlatformDesign) -> None:
    rng = np.random.default_rng(8)
    for design in (paper, general_design):
        pose = design.home_pose + rng.uniform(-1, 1, (50, 6)) * [0.03, 0.03, 0.04, 0.3, 0.3,
                                                                  0.3]
        twist = rng.normal(size=(50, 6)) * [0.1, 0.1, 0.1, 0.5, 0.5, 0.5]
        twist_dot = rng.normal(size=(50, 6)) * [1, 1, 1, 5, 5, 5]
        wrench = rng.normal(size=(50, 6))
        forces = dy.inverse_dynamics(design, pose, twist, twist_dot, wrench)
        back = dy.forward_dynamics(design, pose, twist, forces, wrench)
        np.testing.assert_allclose(back, twist_dot, atol=1e-9)
        again = dy.inverse_dynamics(design, pose, twist, back, wrench)
        np.testing.assert_allclose(again, forces, atol=1e-9)


def test_mass_matrix_spd_and_equals_kinetic_energy(paper: PlatformDesign,
                                                   general_design: PlatformDesign) -> None:
    """M is symmetric positive definite over the workspace and T = ½ twistᵀ M twist."""
    from stewart import workspace

    rng = np.random.default_rng(21)
    for design in (paper, general_design):
        cand = design.home_pose + rng.uniform(-1, 1, (600, 6)) * [0.06, 0.06, 0.08, 0.5, 0.5,
                                                                   0.6]
        valid = workspace.check_pose(design, cand).valid
        poses = cand[valid]
        assert poses.shape[0] >= 50
        M = dy.mass_matrix(design, poses)
        scale = np.abs(M).max(axis=(1, 2))
        assert np.max(np.abs(M - np.swapaxes(M, 1, 2)).max(axis=(1, 2)) / scale) < 1e-12
        assert np.all(np.linalg.eigvalsh(M)[:, 0] > 0.0)
        twist = rng.normal(size=poses.shape)
        T = dy.kinetic_energy(design, poses, twist)
        np.testing.assert_allclose(T, 0.5 * np.einsum("ki,kij,kj->k", twist, M, twist),
                                   rtol=1e-11)


def test_friction_only_dissipates(general_design: PlatformDesign) -> None:
    rng = np.random.default_rng(2)
    pose = general_design.home_pose + rng.uniform(-1, 1, (200, 6)) * [0.03, 0.03, 0.04, 0.3,
                                                                       0.3, 0.3]
    twist = rng.normal(size=(200, 6)) * [0.2, 0.2, 0.2, 1, 1, 1]
    power = dy.friction_power(general_design, pose, twist)
    assert np.all(power < 0.0)
    assert np.all(dy.friction_power(general_design.replace(friction=NO_FRICTION), pose,
                                    twist) == 0.0)
    # the friction part of η does exactly that power: P = −η_friction · twist
    eta = dy.bias(general_design, pose, twist)
    eta0 = dy.bias(general_design.replace(friction=NO_FRICTION), pose, twist)
    np.testing.assert_allclose(power, -np.einsum("ki,ki->k", eta - eta0, twist), rtol=1e-10)


def test_friction_model_terms(paper: PlatformDesign) -> None:
    """Each coefficient's power term, written out: Cp l̇², Cu (α̇² + β̇²), Cs ‖ω_leg − ω_p‖²."""
    rng = np.random.default_rng(6)
    pose = paper.home_pose + rng.uniform(-1, 1, (30, 6)) * [0.03, 0.03, 0.04, 0.3, 0.3, 0.3]
    twist = rng.normal(size=(30, 6))
    ld = leg_rates(paper, pose, twist)
    motion = dy.leg_motion(paper, pose, twist)
    rel = motion.omega - twist[:, None, 3:]
    for fr, expected in (
            (Friction(prismatic=3.0, base_joint=0.0, platform_joint=0.0),
             -3.0 * (ld ** 2).sum(-1)),
            (Friction(prismatic=0.0, base_joint=0.7, platform_joint=0.0),
             -0.7 * (motion.rates ** 2).sum((-1, -2))),
            (Friction(prismatic=0.0, base_joint=0.0, platform_joint=0.4),
             -0.4 * (rel ** 2).sum((-1, -2)))):
        np.testing.assert_allclose(dy.friction_power(paper.replace(friction=fr), pose, twist),
                                   expected, rtol=1e-12)


# ---------------------------------------------------------------- power balance


def _power_residual(design: PlatformDesign, times: np.ndarray, sampler, wrench: np.ndarray
                    ) -> tuple[float, float]:
    pose, twist, twist_dot = sampler(times)
    forces = dy.inverse_dynamics(design, pose, twist, twist_dot, wrench)
    p_in = (forces * leg_rates(design, pose, twist)).sum(-1) + (wrench * twist).sum(-1)
    p_fric = dy.friction_power(design, pose, twist)
    h = 1e-3

    def energy(t: np.ndarray) -> np.ndarray:
        q, tw, _ = sampler(t)
        return dy.kinetic_energy(design, q, tw) + dy.potential_energy(design, q)

    de = sum(c * energy(times + (k - 4) * h) for k, c in enumerate(FD8) if c != 0.0) / h
    peak = float(np.max(np.abs(np.concatenate([p_in, de, p_fric]))))
    return float(np.max(np.abs(p_in + p_fric - de))), peak


@pytest.mark.parametrize("which", ["paper", "general", "sprung"])
def test_power_balance(which: str, paper: PlatformDesign,
                       general_design: PlatformDesign) -> None:
    """Σ F l̇ + P_ext + P_friction = d/dt (T + V) to ≤ 1e-6 of the peak power
    (with springs, V holds their energy ½ k (l − l_rest)²)."""
    design = _pick(which, paper, general_design)
    times = np.linspace(0.05, 4.0, 150)
    # the ramp of the paper reference is C² at 0 and 0.5 s: keep the stencil off its ends
    times = times[np.abs(times - 0.5) > 0.01]
    rng = np.random.default_rng(9)
    wrench = rng.normal(size=6) * [3, 3, 3, 0.3, 0.3, 0.3]
    resid, peak = _power_residual(design, times, paper_samples, np.zeros(6))
    assert resid <= 1e-6 * peak, (resid, peak)
    for seed in (1, 2, 3):
        traj = random_trajectory(design, seed)
        resid, peak = _power_residual(design, times, traj.sample, wrench)
        assert peak > 1.0
        assert resid <= 1e-6 * peak, (seed, resid, peak)


# ---------------------------------------------------------------- Lagrangian oracle


def _lagrangian_forces(design: PlatformDesign, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                       twist: np.ndarray) -> np.ndarray:
    """Leg forces from Lagrange's equations in the pose coordinates q = [x; Euler],
    with T, V and the Rayleigh function D = −P_friction / 2 evaluated by the
    model and differentiated numerically (polarisation for the quadratic forms,
    6th-order central differences in q).

    d/dt ∂T/∂q̇ − ∂T/∂q + ∂V/∂q + ∂D/∂q̇ = Γᵀ ((J⁻¹)ᵀ F),  twist = Γ(q) q̇.
    """
    def gamma(qq: np.ndarray) -> np.ndarray:
        out = np.zeros((6, 6))
        out[:3, :3] = np.eye(3)
        out[3:, 3:] = euler_rate_matrix(qq[3:])
        return out

    def quad(fn, qq: np.ndarray) -> np.ndarray:
        # matrix A of the quadratic form fn(qd) = ½ qdᵀ A qd, by polarisation
        eye = np.eye(6)
        batch = np.concatenate([eye, (eye[:, None, :] + eye[None, :, :]).reshape(36, 6)])
        vals = fn(qq, batch)
        diag = vals[:6]
        pair = vals[6:].reshape(6, 6)
        A = pair - diag[:, None] - diag[None, :]
        A[np.diag_indices(6)] = 2.0 * diag
        return A

    def kinetic(qq: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        return dy.kinetic_energy(design, qq, qdot @ gamma(qq).T)

    def rayleigh(qq: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        return -0.5 * dy.friction_power(design, qq, qdot @ gamma(qq).T)

    c6 = np.array([-1 / 60, 3 / 20, -3 / 4, 0.0, 3 / 4, -3 / 20, 1 / 60])
    h = 1e-3
    Mq = quad(kinetic, q)
    Mdot = sum(c * quad(kinetic, q + (j - 3) * h * qd) for j, c in enumerate(c6) if c) / h
    eye = np.eye(6)
    dTdq = np.array([sum(c * kinetic(q + (j - 3) * h * eye[i], qd[None])[0]
                         for j, c in enumerate(c6) if c) / h for i in range(6)])
    dVdq = np.array([sum(c * dy.potential_energy(design, q + (j - 3) * h * eye[i])
                         for j, c in enumerate(c6) if c) / h for i in range(6)])
    dDdqd = quad(rayleigh, q) @ qd
    generalized = Mq @ qdd + Mdot @ qd - dTdq + dVdq + dDdqd
    wrench_needed = np.linalg.solve(gamma(q).T, generalized)
    return np.linalg.solve(inverse_jacobian(design, q).T, wrench_needed)


@pytest.mark.parametrize("which", ["paper", "general", "sprung"])
def test_inverse_dynamics_matches_lagrangian(which: str, paper: PlatformDesign,
                                             general_design: PlatformDesign) -> None:
    """An independent check of the gyroscopic, Coriolis and spin terms (and,
    "sprung", of the springs' forces as the gradient of their energy)."""
    design = _pick(which, paper, general_design)
    traj = random_trajectory(design, 17)
    times = np.linspace(0.0, 4.0, 9)
    q, q1, q2 = traj.euler(times)
    pose, twist, twist_dot = traj.sample(times)
    ours = dy.inverse_dynamics(design, pose, twist, twist_dot)
    for k in range(times.size):
        lag = _lagrangian_forces(design, q[k], q1[k], q2[k], twist[k])
        np.testing.assert_allclose(ours[k], lag, atol=1e-7)


# ---------------------------------------------------------------- leg kinematics


def test_universal_joint_state_against_finite_differences(general_design: PlatformDesign
                                                          ) -> None:
    design = general_design
    traj = random_trajectory(design, 4)
    t = np.linspace(0.0, 3.0, 7)
    h = 1e-4
    pose, twist, twist_dot = traj.sample(t)
    angles, rates, accels = dy.universal_joint_state(design, pose, twist, twist_dot)
    motion = dy.leg_motion(design, pose, twist, twist_dot)
    steps = [traj.sample(t + (k - 4) * h) for k in range(9)]
    ang_s = [dy.universal_joint_state(design, *s)[0] for s in steps]
    rate_s = [dy.universal_joint_state(design, *s)[1] for s in steps]
    np.testing.assert_allclose(rates, sum(c * a for c, a in zip(FD8, ang_s, strict=True)) / h,
                               atol=1e-8)
    np.testing.assert_allclose(accels, sum(c * a for c, a in zip(FD8, rate_s, strict=True)) / h,
                               atol=1e-7)
    # the leg frame is F Rx(α) Ry(β) and its z axis is the leg direction
    ca, sa = np.cos(angles[..., 0]), np.sin(angles[..., 0])
    cb, sb = np.cos(angles[..., 1]), np.sin(angles[..., 1])
    Rx = np.zeros(angles.shape[:-1] + (3, 3))
    Rx[..., 0, 0] = 1
    Rx[..., 1, 1], Rx[..., 1, 2], Rx[..., 2, 1], Rx[..., 2, 2] = ca, -sa, sa, ca
    Ry = np.zeros_like(Rx)
    Ry[..., 1, 1] = 1
    Ry[..., 0, 0], Ry[..., 0, 2], Ry[..., 2, 0], Ry[..., 2, 2] = cb, sb, -sb, cb
    frames = design.leg_frames @ Rx @ Ry
    np.testing.assert_allclose(motion.frames, frames, atol=1e-14)
    n = leg_geometry(design, pose).directions
    np.testing.assert_allclose(frames[..., :, 2], n, atol=1e-14)
    # ω_leg from the frames' rate of change: Ṙ Rᵀ = [ω]×
    frames_s = [dy.leg_motion(design, *s).frames for s in steps]
    Rdot = sum(c * f for c, f in zip(FD8, frames_s, strict=True)) / h
    np.testing.assert_allclose(Rdot, skew(motion.omega) @ frames, atol=1e-8)
    omega_s = [dy.leg_motion(design, *s).omega for s in steps]
    np.testing.assert_allclose(motion.omega_dot,
                               sum(c * w for c, w in zip(FD8, omega_s, strict=True)) / h,
                               atol=1e-7)
    # transverse part n × ṅ plus the spin α̇ sin β along the leg
    nd = np.cross(motion.omega, n)  # ṅ = ω_leg × n
    spin = rates[..., 0] * sb
    np.testing.assert_allclose(motion.omega, np.cross(n, nd) + spin[..., None] * n, atol=1e-14)
    np.testing.assert_allclose(np.einsum("...i,...i->...", motion.omega, n), spin, atol=1e-15)
    assert np.max(np.abs(spin)) > 1e-3  # the trajectory really makes the legs spin
    # lengths block: l, l̇, l̈
    np.testing.assert_allclose(motion.lengths[..., 0], leg_geometry(design, pose).lengths,
                               atol=1e-15)
    np.testing.assert_allclose(motion.lengths[..., 1], leg_rates(design, pose, twist),
                               atol=1e-14)


def test_home_pose_has_zero_hinge_angles(paper: PlatformDesign) -> None:
    angles, rates, accels = dy.universal_joint_state(paper, paper.home_pose)
    np.testing.assert_allclose(angles, 0.0, atol=1e-14)
    assert np.all(rates == 0.0) and np.all(accels == 0.0)


# ---------------------------------------------------------------- API behaviour


def test_batch_shapes_and_broadcasting(paper: PlatformDesign) -> None:
    rng = np.random.default_rng(0)
    pose = paper.home_pose + rng.uniform(-0.02, 0.02, (2, 3, 6))
    twist = rng.normal(size=(2, 3, 6)) * 0.1
    twist_dot = rng.normal(size=(3, 6))
    forces = dy.inverse_dynamics(paper, pose, twist, twist_dot)
    assert forces.shape == (2, 3, 6)
    one = dy.inverse_dynamics(paper, pose[1, 2], twist[1, 2], twist_dot[2])
    np.testing.assert_allclose(forces[1, 2], one, atol=1e-13)
    assert dy.mass_matrix(paper, pose).shape == (2, 3, 6, 6)
    assert dy.bias(paper, pose, twist).shape == (2, 3, 6)
    assert dy.forward_dynamics(paper, pose, twist, forces).shape == (2, 3, 6)
    assert dy.kinetic_energy(paper, pose, twist).shape == (2, 3)
    assert dy.potential_energy(paper, pose).shape == (2, 3)
    assert dy.friction_power(paper, pose, twist).shape == (2, 3)
    angles, rates, accels = dy.universal_joint_state(paper, pose, twist, twist_dot)
    assert angles.shape == rates.shape == accels.shape == (2, 3, 6, 2)
    assert np.isscalar(float(dy.kinetic_energy(paper, pose[0, 0], twist[0, 0])))


def test_trajectory_leg_forces_is_the_full_dynamics(paper: PlatformDesign) -> None:
    from stewart import workspace

    times = np.linspace(0.0, 3.0, 200)
    pose, twist, twist_dot = paper_samples(times)
    forces = dy.trajectory_leg_forces(paper, pose, twist, twist_dot)
    np.testing.assert_array_equal(forces, dy.inverse_dynamics(paper, pose, twist, twist_dot))
    from stewart.trajectory import paper_reference

    env = workspace.force_envelope(paper, times, paper_reference(),
                                   forces_fn=dy.trajectory_leg_forces)
    np.testing.assert_allclose(env.maximum, forces.max(axis=0), atol=1e-12)
    statics = workspace.force_envelope(paper, times, paper_reference(),
                                       payload=workspace.Payload(mass=0.0))
    # the motion matters: the dynamic envelope is wider than the static one
    assert env.peak_abs > statics.peak_abs + 1.0


@pytest.mark.parametrize("bad, match", [
    (np.zeros(5), r"pose must have shape \(\.\.\., 6\)"),
    (np.array([0, 0, np.nan, 0, 0, 0.0]), "pose must be finite: sample 0, component 2"),
])
def test_bad_pose_rejected(paper: PlatformDesign, bad: np.ndarray, match: str) -> None:
    with pytest.raises(InputError, match=match):
        dy.inverse_dynamics(paper, bad, np.zeros(6), np.zeros(6))


def test_bad_inputs_rejected(paper: PlatformDesign) -> None:
    home = paper.home_pose
    with pytest.raises(InputError, match="twist must be finite"):
        dy.inverse_dynamics(paper, home, [0, 0, 0, np.inf, 0, 0], np.zeros(6))
    with pytest.raises(InputError, match="twist_dot must have shape"):
        dy.inverse_dynamics(paper, home, np.zeros(6), np.zeros(3))
    with pytest.raises(InputError, match="wrench must be finite"):
        dy.inverse_dynamics(paper, home, np.zeros(6), np.zeros(6), [np.nan] * 6)
    with pytest.raises(InputError, match="do not broadcast"):
        dy.inverse_dynamics(paper, np.tile(home, (3, 1)), np.zeros((2, 6)), np.zeros(6))
    with pytest.raises(InputError, match="forces must be finite"):
        dy.forward_dynamics(paper, home, np.zeros(6), [1, 2, np.nan, 4, 5, 6])


def test_universal_joint_singularity_raises(paper: PlatformDesign) -> None:
    """Leg 0 along its first hinge axis (90° from home): hinge rates undefined."""
    axis = paper.leg_frames[0][:, 0]
    position = paper.base_joints[0] + 0.3 * axis - paper.platform_joints[0]
    pose = np.concatenate([position, np.zeros(3)])
    for call in (lambda: dy.inverse_dynamics(paper, pose, np.zeros(6), np.zeros(6)),
                 lambda: dy.universal_joint_state(paper, pose),
                 lambda: dy.kinetic_energy(paper, pose, np.zeros(6)),
                 lambda: dy.forward_dynamics(paper, pose, np.zeros(6), np.zeros(6))):
        with pytest.raises(SingularityError, match="sample 0"):
            call()


def test_kinematic_singularity_raises() -> None:
    """The default design's torsion singularity (yaw = 90°, cond(J⁻¹) ≈ 5e17).

    (A design that is singular at its home pose, e.g. six vertical legs, is
    refused when it is built: tests/test_design.py.)"""
    design = paper_design()
    pose = design.home_pose.copy()
    pose[5] = np.pi / 2
    with pytest.raises(SingularityError, match="singular at sample 0"):
        dy.inverse_dynamics(design, pose, np.zeros(6), np.zeros(6))
    flat_joints = design.platform_joints
    with pytest.raises(DesignError, match="the home pose is not a valid pose: .*singularity"):
        PlatformDesign.from_points(flat_joints, flat_joints, stroke=(0.1, 0.5))


# ---------------------------------------------------------------- slide springs


def test_springs_add_k_times_stretch_to_each_leg(general_design: PlatformDesign) -> None:
    """A slide spring acts along its leg only: the leg forces change by exactly
    k (l − l_rest), at any state, and nothing else changes (M is the same)."""
    sprung = general_design.replace(spring=SPRINGS)
    traj = random_trajectory(general_design, 4)
    pose, twist, twist_dot = traj.sample(np.linspace(0.0, 3.0, 25))
    lengths = leg_geometry(general_design, pose).lengths
    expected = SPRINGS.stiffness * (lengths - SPRINGS.rest_length)
    expected[:, SPRINGS.stiffness == 0.0] = 0.0
    diff = (dy.inverse_dynamics(sprung, pose, twist, twist_dot)
            - dy.inverse_dynamics(general_design, pose, twist, twist_dot))
    assert np.max(np.abs(expected)) > 10.0
    np.testing.assert_allclose(diff, expected, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(dy.mass_matrix(sprung, pose[3]),
                                  dy.mass_matrix(general_design, pose[3]))
    dV = dy.potential_energy(sprung, pose) - dy.potential_energy(general_design, pose)
    np.testing.assert_allclose(
        dV, 0.5 * (SPRINGS.stiffness * (lengths - SPRINGS.rest_length) ** 2).sum(-1),
        rtol=1e-12, atol=1e-12)


def test_springs_potential_gradient_is_the_static_leg_force(paper: PlatformDesign) -> None:
    """Virtual work, by finite differences of the energy alone: at rest, the
    static leg forces satisfy (J⁻¹)ᵀ F = ∂V/∂x along each of six pose
    directions (positions; small rotations about the platform origin)."""
    sprung = paper.replace(spring=SPRINGS)
    pose = paper.home_pose + np.array([0.01, -0.008, 0.02, 0.05, -0.04, 0.1])
    F = dy.inverse_dynamics(sprung, pose, np.zeros(6), np.zeros(6))
    h = 1e-5

    def moved(k: int, s: float) -> np.ndarray:
        q = pose.copy()
        if k < 3:
            q[k] += s
        else:  # rotate by s about the base axis k−3 (the twist's ω)
            axis = np.zeros(3)
            axis[k - 3] = s
            q[3:] = euler_from_matrix(Rotation.from_rotvec(axis).as_matrix()
                                      @ matrix_from_euler(pose[3:]))
        return q

    grad = np.array([(dy.potential_energy(sprung, moved(k, h))
                      - dy.potential_energy(sprung, moved(k, -h))) / (2 * h) for k in range(6)])
    work = inverse_jacobian(sprung, pose).T @ F
    np.testing.assert_allclose(work, grad, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("which", ["paper", "general", "sprung"])
def test_the_inverse_pass_agrees_with_the_task_space_pass(
        which: str, paper: PlatformDesign, general_design: PlatformDesign) -> None:
    """The batch inverse kernel and the task-space/forward passes share one
    Newton–Euler core (``_leg_wrench`` and ``_platform_wrench``, which the
    inverse kernel runs over blocks of samples in SIMD lanes: docs/performance.md
    "One Newton–Euler core", "Round 8").  On random states with an external
    wrench, over several blocks and a partial one: bit for bit, the inverse
    pass's forces are ``solve6`` of (J⁻¹)ᵀ with the core's wrench through the
    compiled ``_task_wrench`` (so its in-place solve and its row plumbing add
    nothing), and its J⁻¹ is the task-space pass's; to 1e-12 of the terms'
    size, (J⁻¹)ᵀ F = M ẍ + η − W with M and η of the task-space pass (M built
    from unit accelerations at rest, η at zero acceleration: the acceleration
    terms are linear, the rest is η)."""
    from stewart.kernels import solve6

    design = _pick(which, paper, general_design)
    rng = np.random.default_rng(7)
    n = 300
    pose = design.home_pose + rng.normal(0.0, [0.01, 0.01, 0.01, 0.05, 0.05, 0.05], (n, 6))
    twist = rng.normal(0.0, 0.3, (n, 6))
    twist_dot = rng.normal(0.0, 3.0, (n, 6))
    wrench = rng.normal(0.0, 5.0, (n, 6))
    forces = dy.inverse_dynamics(design, pose, twist, twist_dot, wrench)
    ts = dy.task_space_dynamics(design, pose, twist)
    m_xdd = np.einsum("kij,kj->ki", ts.mass_matrix, twist_dot)
    residual = np.einsum("kji,kj->ki", ts.inverse_jacobian, forces) - (m_xdd + ts.bias - wrench)
    scale = np.abs(m_xdd) + np.abs(ts.bias) + np.abs(wrench)
    assert np.max(np.abs(residual) / scale.max(axis=1, keepdims=True)) < 1e-12
    args = dy._args(dy.dynamics_parameters(design))
    rotations = dy._rotations(pose)
    jinv, rhs, sol = np.empty((6, 6)), np.empty(6), np.empty(6)
    for k in range(n):
        assert dy._task_wrench(pose[k, :3].copy(), rotations[k], twist[k, :3].copy(),
                               twist[k, 3:].copy(), twist_dot[k, :3].copy(),
                               twist_dot[k, 3:].copy(), *args, jinv, rhs)
        assert np.array_equal(jinv.view(np.int64), ts.inverse_jacobian[k].view(np.int64)), k
        rhs -= wrench[k]
        assert solve6(np.ascontiguousarray(jinv.T), rhs, sol)
        assert np.array_equal(forces[k].view(np.int64), sol.view(np.int64)), k


def _lane_systems() -> tuple[np.ndarray, np.ndarray]:
    """6×6 systems that take every branch of the pivoted elimination: random
    ones, pivots tied in size (the first is taken), exact zero factors (the
    elimination skipped), a zero matrix, a singular one, one just above and one
    just below the pivot threshold (1e-13 of the largest entry)."""
    rng = np.random.default_rng(11)
    systems = [rng.normal(size=(6, 6)) for _ in range(40)]
    systems.append(np.diag([1.0, -2.0, 3.0, -4.0, 5.0, 6.0])[::-1].copy())
    tied = rng.normal(size=(6, 6))
    tied[:, 0] = [1.0, -1.0, 1.0, -1.0, 0.5, 1.0]
    systems.append(tied)
    sparse = np.eye(6) + np.triu(rng.normal(size=(6, 6)), 1)
    sparse[3, 0] = -0.0
    systems += [sparse, np.zeros((6, 6)), np.ones((6, 6))]
    for eps in (2e-13, 5e-14):
        m = np.eye(6)
        m[5, 5] = eps
        systems.append(m)
    rhs = rng.normal(size=(len(systems), 6))
    # the sparse system: a skipped elimination keeps y[5] = −0.0; not skipping
    # it would give −0.0 − (+0.0 · −1) = +0.0, a different solution bit
    rhs[-5] = [-1.0, 1.0, 1.0, 1.0, 1.0, -0.0]
    return np.array(systems), rhs


def test_the_lane_solve_is_the_in_place_solve_bit_for_bit() -> None:
    """``solve6_lanes`` (the inverse kernel's solve over a block of samples,
    written with selects so LLVM vectorises it) gives every system's solution
    bit for bit as ``solve6_in_place``, and flags exactly the systems that
    ``solve6_in_place`` calls singular (return 0)."""
    import numba

    from stewart.kernels import solve6_in_place, solve6_lanes

    @numba.njit(error_model="numpy")
    def lanes(A: np.ndarray, y: np.ndarray, x: np.ndarray, failed: np.ndarray,
              work: np.ndarray) -> None:
        solve6_lanes(A, y, x, failed, work, A.shape[2])

    systems, rhs = _lane_systems()
    n = len(systems)
    x = np.full((6, n), np.nan)
    failed = np.full(n, 7.0)
    lanes(np.ascontiguousarray(systems.transpose(1, 2, 0)), np.ascontiguousarray(rhs.T), x,
          failed, np.empty((4, n)))
    expected_failed = []
    for k in range(n):
        sol = np.empty(6)
        ok = solve6_in_place(systems[k].copy(), rhs[k].copy(), sol) != 0
        expected_failed.append(0.0 if ok else 1.0)
        if ok:
            assert np.array_equal(x[:, k].view(np.int64), sol.view(np.int64)), k
    assert failed.tolist() == expected_failed
    # of the last five (the sparse, zero, all-ones, just above and just below the
    # threshold): the zero, the all-ones and the one below
    assert expected_failed[-5:] == [0.0, 1.0, 1.0, 0.0, 1.0]


def test_the_inverse_kernel_stops_at_the_first_singular_sample_of_any_block() -> None:
    """The blocked inverse kernel returns the first failing sample, whichever
    block it is in and whatever fails later, and has written every sample
    before it (as the sample-by-sample kernel did)."""
    design = paper_design()
    n = 300
    pose = np.tile(design.home_pose, (n, 1))
    zeros = np.zeros((n, 6))
    args = dy._args(dy.dynamics_parameters(design))
    expected = dy.inverse_dynamics(design, pose, zeros, zeros)
    for bad in ([130, 70], [0], [63], [64], [299]):
        spoilt = pose.copy()
        spoilt[bad, 0] = np.nan
        out = np.full((n, 6), 7.0)
        first = dy._inverse_kernel(spoilt, zeros, zeros, zeros, *args, out)
        assert first == min(bad)
        np.testing.assert_array_equal(out[:first], expected[:first])
