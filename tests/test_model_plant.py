"""The analytic plant: RK4 of the Newton–Euler model, end-stops, noise, divergence."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics_cases import random_trajectory
from stewart import Friction, PlatformDesign
from stewart import dynamics as dy
from stewart.errors import InputError, PlantDivergenceError
from stewart.kinematics import inverse_kinematics, leg_rates
from stewart.plants import Plant
from stewart.plants.base import MeasurementNoise
from stewart.plants.model import ModelPlant
from stewart.workspace import Payload, static_leg_forces

NO_FRICTION = Friction(prismatic=0.0, base_joint=0.0, platform_joint=0.0)


def test_is_a_plant_and_reports_state(paper: PlatformDesign) -> None:
    plant = ModelPlant(paper)
    assert isinstance(plant, Plant)
    meas = plant.reset()
    assert meas.time == 0.0
    np.testing.assert_allclose(meas.pose, paper.home_pose, atol=1e-15)
    np.testing.assert_allclose(meas.leg_lengths, paper.home_lengths, atol=1e-15)
    assert np.all(meas.leg_rates == 0.0) and np.all(meas.actuator_forces == 0.0)


def test_holds_at_rest_under_static_forces(paper: PlatformDesign) -> None:
    plant = ModelPlant(paper)
    plant.reset()
    hold = static_leg_forces(paper, paper.home_pose, Payload(mass=0.0))
    for _ in range(200):
        meas = plant.step(hold, 1e-3)
    assert meas.time == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(meas.pose, paper.home_pose, atol=1e-10)
    np.testing.assert_allclose(meas.actuator_forces, hold, atol=0)


def test_energy_conserved_without_friction(general_design: PlatformDesign) -> None:
    """Constant forces F₀ are conservative (potential −Σ F₀ l): T + V − Σ F₀ l stays put."""
    design = general_design.replace(friction=NO_FRICTION)
    hold = dy.inverse_dynamics(design, design.home_pose, np.zeros(6), np.zeros(6))
    twist0 = np.array([0.05, -0.03, 0.04, 0.2, -0.3, 0.25])
    plant = ModelPlant(design)
    plant.reset(twist=twist0)

    def energy() -> float:
        p, t = plant.pose, plant.twist
        return float(dy.kinetic_energy(design, p, t) + dy.potential_energy(design, p)
                     - hold @ inverse_kinematics(design, p))

    e0 = energy()
    kinetic0 = float(dy.kinetic_energy(design, design.home_pose, twist0))
    drift = 0.0
    for _ in range(400):
        plant.step(hold, 1e-3)
        drift = max(drift, abs(energy() - e0))
    assert np.linalg.norm(plant.pose - design.home_pose) > 1e-3  # it really moved
    assert drift < 1e-9 * max(1.0, kinetic0) and drift < 1e-9


def test_friction_dissipates_energy(paper: PlatformDesign) -> None:
    hold = dy.inverse_dynamics(paper, paper.home_pose, np.zeros(6), np.zeros(6))
    plant = ModelPlant(paper)
    plant.reset(twist=[0.05, -0.03, 0.04, 0.2, -0.3, 0.25])

    def energy() -> float:
        p, t = plant.pose, plant.twist
        return float(dy.kinetic_energy(paper, p, t) + dy.potential_energy(paper, p)
                     - hold @ inverse_kinematics(paper, p))

    last = energy()
    for _ in range(100):
        plant.step(hold, 1e-3)
        now = energy()
        assert now < last
        last = now


def test_feedforward_reproduces_trajectory(general_design: PlatformDesign) -> None:
    """Forces from the inverse dynamics at the mid-points of each hold replay the
    motion open loop over a short horizon (the model is consistent with itself)."""
    design = general_design
    traj = random_trajectory(design, 12)
    dt = 1e-3
    t0 = traj.sample(np.array([0.0]))
    plant = ModelPlant(design)
    plant.reset(t0[0][0], t0[1][0])
    n = 200
    mids = (np.arange(n) + 0.5) * dt
    forces = dy.inverse_dynamics(design, *traj.sample(mids))
    for k in range(n):
        meas = plant.step(forces[k], dt)
    pose_end = traj.sample(np.array([n * dt]))[0][0]
    err = np.abs(meas.pose - pose_end)
    assert np.max(err[:3]) < 2e-6 and np.max(err[3:]) < 2e-5


def test_internal_step_converges(general_design: PlatformDesign) -> None:
    """The default internal step agrees with a 10× finer one."""
    traj = random_trajectory(general_design, 13)
    s = traj.sample(np.array([0.0]))
    forces = dy.inverse_dynamics(general_design, *traj.sample(np.arange(100) * 1e-3 + 5e-4))
    ends = []
    for h in (2.5e-4, 2.5e-5):
        plant = ModelPlant(general_design, internal_step=h)
        plant.reset(s[0][0], s[1][0])
        for f in forces:
            meas = plant.step(f, 1e-3)
        ends.append(meas.pose)
    assert np.max(np.abs(ends[0] - ends[1])) < 1e-10


def test_forces_are_clipped_and_reported(paper: PlatformDesign) -> None:
    plant = ModelPlant(paper)
    plant.reset()
    meas = plant.step([1000, -1000, 10, 20, 30, 299.0], 1e-3)
    np.testing.assert_array_equal(meas.actuator_forces, [300, -300, 10, 20, 30, 299.0])


@pytest.mark.parametrize("direction", [+1, -1])
def test_end_stop_overrun(paper: PlatformDesign, direction: int) -> None:
    """All legs arriving at a stroke end at 0.2 m/s under the full actuator force:
    overrun ≤ 1.5 mm, and the stop pushes back out."""
    lo, hi = paper.stroke
    limit = paper.actuator.force
    # pure heave of the symmetric design: all legs have the same length and rate
    z = np.linspace(0.15, 0.5, 20001)
    poses = np.zeros((z.size, 6))
    poses[:, 2] = z
    lengths = inverse_kinematics(paper, poses)[:, 0]
    target = hi - 1e-3 if direction > 0 else lo + 1e-3
    z0 = float(np.interp(target, lengths, z))
    pose0 = np.array([0.0, 0.0, z0, 0.0, 0.0, 0.0])
    rate_per_vz = leg_rates(paper, pose0, [0, 0, 1.0, 0, 0, 0])[0]
    plant = ModelPlant(paper)
    meas = plant.reset(pose0, [0, 0, direction * 0.2 / rate_per_vz, 0, 0, 0])
    np.testing.assert_allclose(meas.leg_rates, direction * 0.2, rtol=1e-9)
    worst = 0.0
    for _ in range(60):
        meas = plant.step(np.full(6, direction * 2 * limit), 1e-3)
        over = meas.leg_lengths - hi if direction > 0 else lo - meas.leg_lengths
        worst = max(worst, float(np.max(over)))
    np.testing.assert_allclose(meas.actuator_forces, direction * limit)
    assert 0.0 < worst <= 1.5e-3
    # pressed into the stop at rest: the penetration is force / stiffness
    assert np.max(np.abs(meas.leg_rates)) < 1e-3
    assert np.max(np.abs(over)) < 2 * limit / plant.stop_stiffness


def test_noise_is_seeded_and_has_the_stated_sigma(paper: PlatformDesign) -> None:
    noise = MeasurementNoise(length_std_m=1e-4, rate_std_m_s=2e-3)
    hold = static_leg_forces(paper, paper.home_pose, Payload(mass=0.0))
    runs = []
    for seed in (7, 7, 8):
        plant = ModelPlant(paper, noise=noise, noise_seed=seed)
        plant.reset()
        runs.append(np.array([plant.step(hold, 1e-3).leg_lengths for _ in range(300)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    residual = runs[0] - paper.home_lengths
    assert abs(residual.std() / noise.length_std_m - 1.0) < 0.1
    # reset restarts the noise stream: the run is a pure function of the seed
    plant = ModelPlant(paper, noise=noise, noise_seed=7)
    first = [plant.step(hold, 1e-3).leg_rates for _ in range(5)]
    plant.reset()
    again = [plant.step(hold, 1e-3).leg_rates for _ in range(5)]
    np.testing.assert_array_equal(first, again)
    # the noise is on the measurement only: the state is untouched
    np.testing.assert_allclose(plant.pose, paper.home_pose, atol=1e-10)


def test_divergence_is_detected_and_time_never_goes_back(paper: PlatformDesign) -> None:
    """A far too stiff stop for the step size makes RK4 blow up."""
    plant = ModelPlant(paper, internal_step=5e-3, stop_stiffness=1e10, stop_damping=0.0)
    meas = plant.reset()
    times = [meas.time]
    with pytest.raises(PlantDivergenceError, match=r"diverged at t = \d+\.\d+ s"):
        for _ in range(2000):
            meas = plant.step(np.full(6, 300.0), 5e-3)
            times.append(meas.time)
    assert np.all(np.diff(times) > 0)
    assert plant.time >= times[-1]
    assert np.all(np.isfinite(plant.pose)) and np.all(np.isfinite(plant.twist))
    with pytest.raises(PlantDivergenceError, match="call reset"):
        plant.step(np.zeros(6), 1e-3)
    assert plant.time >= times[-1]
    assert plant.reset().time == 0.0
    plant.step(np.zeros(6), 1e-3)


def test_bad_arguments_rejected(paper: PlatformDesign) -> None:
    plant = ModelPlant(paper)
    with pytest.raises(InputError, match="leg 2 force command is nan"):
        plant.step([0, 0, np.nan, 0, 0, 0], 1e-3)
    with pytest.raises(InputError, match="dt must be a finite step > 0 s"):
        plant.step(np.zeros(6), 0.0)
    with pytest.raises(InputError, match="internal_step must be"):
        ModelPlant(paper, internal_step=-1.0)
    with pytest.raises(InputError, match="stop_stiffness must be"):
        ModelPlant(paper, stop_stiffness=0.0)
    with pytest.raises(InputError, match=r"length_std_m must be finite and >= 0 \[m\], got -1"):
        MeasurementNoise(length_std_m=-1.0)
    for bad_seed in (-1, 1.5, True):
        with pytest.raises(InputError, match="noise_seed must be an integer >= 0"):
            ModelPlant(paper, noise_seed=bad_seed)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="reset twist must be a finite"):
        plant.reset(twist=[0, 0, np.inf, 0, 0, 0])
    with pytest.raises(InputError, match="pose must be finite"):
        plant.reset(pose=[0, 0, np.nan, 0, 0, 0])
    with pytest.raises(InputError, match="wrench must be a finite"):
        ModelPlant(paper, wrench=[1, 2, 3])


def test_external_wrench_is_applied(paper: PlatformDesign) -> None:
    wrench = np.array([2.0, -1.0, 5.0, 0.1, 0.2, -0.1])
    hold = dy.inverse_dynamics(paper, paper.home_pose, np.zeros(6), np.zeros(6), wrench)
    plant = ModelPlant(paper, wrench=wrench)
    for _ in range(100):
        meas = plant.step(hold, 1e-3)
    np.testing.assert_allclose(meas.pose, paper.home_pose, atol=1e-10)
