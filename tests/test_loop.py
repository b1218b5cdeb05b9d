"""The closed-loop runner: determinism, ramp-in, saturation logging, summary
definitions on a synthetic result with known answers, files, supervisor hook."""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest

from loop_doubles import LegMassPlant, RecordingSupervisor
from stewart.control import Controller, LegReference, PaperAdaptivePIDParams, PIDParams
from stewart.design import paper_design
from stewart.errors import InputError, PlantDivergenceError, SafetyError, UnreachablePoseError
from stewart.kinematics import inverse_kinematics
from stewart.loop import (
    Disturbance,
    LoopConfig,
    MeasurementNoise,
    SimulationResult,
    _write_csv,
    run_closed_loop,
)
from stewart.trajectory import PaperTrajectory, RampedReference, ReferenceSample

DESIGN = paper_design()


def _config(**kw) -> LoopConfig:
    base = dict(design=DESIGN, plant="model", duration=1.0)
    base.update(kw)
    return LoopConfig(**base)


def _run(cfg: LoopConfig, **kw) -> SimulationResult:
    plant = kw.pop("plant", None) or LegMassPlant(DESIGN, report_pose=False)
    return run_closed_loop(cfg, plant=plant, progress=False, **kw)


class ConstantForce(Controller):
    """Commands the same force on every leg (to test saturation)."""

    name = "constant"

    def __init__(self, force: float) -> None:
        self.force = np.full(6, force)

    def reset(self) -> None:
        pass

    def update(self, t, measurement, reference):
        return self.force

    def state(self):
        return {}


# ------------------------------------------------------------------ config


def test_config_is_picklable_and_validated():
    cfg = _config(controller=PaperAdaptivePIDParams(lam=5.0), seed=3,
                  noise=MeasurementNoise(length_std_m=1e-5))
    back = pickle.loads(pickle.dumps(cfg))
    assert back.controller == cfg.controller and back.seed == 3 and back.design == DESIGN
    assert cfg.ticks == 1000 and cfg.dt == pytest.approx(1e-3)
    with pytest.raises(InputError,
                       match="plant must be 'mujoco', 'model' or 'external', got 'adams'"):
        _config(plant="adams")
    with pytest.raises(InputError, match="rate_hz must be a positive"):
        _config(rate_hz=0.0)
    with pytest.raises(InputError, match="substeps must be an integer >= 1"):
        _config(substeps=0)
    with pytest.raises(InputError, match="controller must be a controller parameter object"):
        _config(controller="pid")
    with pytest.raises(InputError, match="MeasurementNoise.rate_std_m_s must be finite and >= 0"):
        MeasurementNoise(rate_std_m_s=-1.0)
    with pytest.raises(InputError, match="phases_rad must be six"):
        Disturbance(amplitude_n=1.0, phases_rad=(0.0,))


# ------------------------------------------------------------------ determinism, ramp


def test_same_seed_same_run_other_seed_other_run():
    noisy = dict(noise=MeasurementNoise(length_std_m=5e-5, rate_std_m_s=1e-3), duration=0.5)
    a = _run(_config(seed=7, **noisy))
    b = _run(_config(seed=7, **noisy))
    c = _run(_config(seed=8, **noisy))
    np.testing.assert_array_equal(a.forces_commanded, b.forces_commanded)
    np.testing.assert_array_equal(a.leg_lengths, b.leg_lengths)
    np.testing.assert_array_equal(a.controller_state["gains"], b.controller_state["gains"])
    assert np.max(np.abs(a.forces_commanded - c.forces_commanded)) > 1e-3


def test_noise_reaches_only_the_controller():
    noisy = _run(_config(noise=MeasurementNoise(length_std_m=1e-4), duration=0.2))
    clean = _run(_config(duration=0.2))
    # the logged lengths are the plant's true state: the first tick is the exact home pose
    np.testing.assert_allclose(noisy.leg_lengths[0], DESIGN.home_lengths, rtol=0, atol=1e-15)
    # ... while the first command already differs (the controller saw the noise)
    assert np.max(np.abs(noisy.forces_commanded[0] - clean.forces_commanded[0])) > 1e-3


def test_default_reference_is_the_paper_trajectory_ramped_in_from_home():
    r = _run(_config(duration=1.0))
    paper = PaperTrajectory().sample(r.time)
    np.testing.assert_allclose(r.pose_desired[0], DESIGN.home_pose, atol=1e-15)
    np.testing.assert_allclose(r.leg_rates_desired[0], 0.0, atol=1e-15)  # starts at rest
    after = r.time >= 0.5
    np.testing.assert_allclose(r.pose_desired[after], paper.pose[after], atol=1e-15)
    np.testing.assert_allclose(r.leg_lengths_desired, inverse_kinematics(DESIGN, r.pose_desired),
                               atol=1e-15)
    # the ramp is smooth: the desired leg rates change by at most (peak leg
    # acceleration ≈ 1.7 m/s²) × Δt per tick, never by a step (the unramped
    # paper reference would ask for ≈ 0.19 m/s at t = 0)
    assert np.max(np.abs(np.diff(r.leg_rates_desired, axis=0))) < 2.5e-3


def test_zero_order_hold_and_substeps():
    plant = LegMassPlant(DESIGN, report_pose=False)
    r = run_closed_loop(_config(duration=0.05, substeps=4), plant=plant, progress=False)
    assert plant.steps == 50 * 4
    assert r.time.size == 50 and r.time[1] == pytest.approx(1e-3)


def test_log_decimation_keeps_every_nth_tick():
    full = _run(_config(duration=0.1))
    dec = _run(_config(duration=0.1, log_every=10))
    assert dec.time.size == 10
    np.testing.assert_array_equal(dec.leg_lengths, full.leg_lengths[::10])
    np.testing.assert_array_equal(dec.forces_applied, full.forces_applied[::10])


# ------------------------------------------------------------------ saturation


def test_saturation_logs_commanded_and_applied_forces():
    r = run_closed_loop(_config(duration=0.02), plant=LegMassPlant(DESIGN, report_pose=False),
                        controller=ConstantForce(1000.0), progress=False)
    np.testing.assert_array_equal(r.forces_commanded, 1000.0)
    np.testing.assert_array_equal(r.forces_applied, DESIGN.actuator.force)
    s = r.summary()
    assert s["saturated_fraction"] == 1.0 and s["peak_leg_force_n"] == DESIGN.actuator.force
    assert s["diverged"] and "saturated on 100.00 % of ticks" in s["diverged_reasons"][0]


def test_disturbance_is_added_at_the_plant_input():
    d = Disturbance(amplitude_n=2.0, frequency_hz=0.5, phases_rad=(0, 1, 2, 3, 4, 5))
    r = run_closed_loop(_config(duration=0.3, disturbance=d),
                        plant=LegMassPlant(DESIGN, report_pose=False),
                        controller=ConstantForce(10.0), progress=False)
    np.testing.assert_allclose(r.forces_applied, 10.0 + d.forces(r.time), atol=1e-12)
    np.testing.assert_array_equal(r.forces_commanded, 10.0)


# ------------------------------------------------------------------ failures


class ExplodingPlant(LegMassPlant):
    def step(self, forces, dt):
        if self.time >= 0.25 - 1e-12:
            raise PlantDivergenceError("simulated blow-up")
        return super().step(forces, dt)


def test_plant_divergence_ends_the_run_and_marks_it():
    r = _run(_config(duration=1.0), plant=ExplodingPlant(DESIGN, report_pose=False))
    assert r.time.size == 250 and r.time[-1] == pytest.approx(0.249)
    s = r.summary()
    assert s["diverged"]
    assert r.diverged_reason is not None and "simulated blow-up" in r.diverged_reason
    assert "t = 0.2500 s" in r.diverged_reason


def test_trajectory_beyond_the_stroke_is_refused_before_motion():
    big = RampedReference(inner=PaperTrajectory(z_amplitude=0.2), start=DESIGN.home_pose)
    plant = LegMassPlant(DESIGN, report_pose=False)
    with pytest.raises(UnreachablePoseError, match=r"leg \d desired length .* beyond the stroke"):
        run_closed_loop(_config(reference=big), plant=plant, progress=False)
    assert plant.steps == 0


def test_the_bare_run_validates_the_whole_trajectory_before_motion():
    """Without a supervisor too, every pose gets the full validity check (not only
    the stroke): roll 0.75 rad keeps every leg in its stroke but tilts a
    platform joint past its cone; the run is refused at its first such pose."""
    tilted = RampedReference(inner=PaperTrajectory(roll_amplitude=0.75), start=DESIGN.home_pose)
    plant = LegMassPlant(DESIGN, report_pose=False)
    refused = r"refused before motion: at t = 0\.528 s pose 528: leg 5 platform joint"
    with pytest.raises(UnreachablePoseError, match=refused):
        run_closed_loop(_config(reference=tilted, duration=2.0), plant=plant, progress=False)
    assert plant.steps == 0
    # the paper's own trajectory passes unchanged
    run_closed_loop(_config(duration=0.05), plant=LegMassPlant(DESIGN, report_pose=False),
                    progress=False)


# ------------------------------------------------------------------ supervisor, live reference


def test_supervisor_hook_called_in_order():
    sup = RecordingSupervisor(scale_forces=0.5)
    r = _run(_config(duration=0.01), supervisor=sup)
    bare = _run(_config(duration=0.01))
    assert sup.calls[0] == ("start", 0.0)
    assert sup.batch_shape == (10, 6)  # the whole precomputed trajectory, before motion
    ticks = sup.calls[1:]
    assert [c[0] for c in ticks] == ["filter_reference", "filter_forces"] * 10
    np.testing.assert_allclose([c[1] for c in ticks[::2]], np.arange(10) * 1e-3)
    assert set(sup.states[0]) == {"gains", "integrators"}
    # the supervisor's forces are the ones sent: half of the controller's
    np.testing.assert_allclose(r.forces_applied, r.forces_commanded)
    np.testing.assert_allclose(r.forces_commanded[:2], 0.5 * bare.forces_commanded[:2])
    const = run_closed_loop(_config(duration=0.01), plant=LegMassPlant(DESIGN, report_pose=False),
                            controller=ConstantForce(10.0), progress=False,
                            supervisor=RecordingSupervisor(scale_forces=0.5))
    np.testing.assert_array_equal(const.forces_commanded, 5.0)
    assert r.events == [{"kind": "armed", "t_s": 0.0}]
    assert r.metadata["supervised"] is True


def test_supervisor_may_refuse_to_start():
    plant = LegMassPlant(DESIGN, report_pose=False)
    with pytest.raises(SafetyError, match="refused"):
        _run(_config(), supervisor=RecordingSupervisor(refuse=True), plant=plant)
    assert plant.steps == 0


class HoldReference:
    """A live reference: home pose lifted by 5 mm, at rest."""

    def __init__(self) -> None:
        self.times: list[float] = []

    def sample(self, t: float) -> ReferenceSample:
        self.times.append(t)
        pose = DESIGN.home_pose + np.array([0, 0, 0.005, 0, 0, 0])
        return ReferenceSample(pose=pose, twist=np.zeros(6), twist_dot=np.zeros(6))


def test_live_reference_is_sampled_every_tick():
    live = HoldReference()
    r = _run(_config(duration=0.05, controller=PIDParams()), live_reference=live)
    np.testing.assert_allclose(live.times, np.arange(50) * 1e-3)
    np.testing.assert_allclose(r.pose_desired, np.tile(live.sample(0).pose, (50, 1)))
    np.testing.assert_allclose(r.leg_lengths_desired[0],
                               inverse_kinematics(DESIGN, live.sample(0).pose))


def test_realtime_pacing_follows_the_wall_clock():
    r = _run(_config(duration=0.2), realtime=True)
    assert r.wall_time_s >= 0.19


# ------------------------------------------------------------------ summary definitions


def _synthetic(*, n: int = 1000, dt: float = 0.01, adaptive: bool = True) -> SimulationResult:
    """A 10 s result with known errors, gains and forces."""
    t = np.arange(n) * dt
    lengths_d = np.full((n, 6), 0.36)
    err = np.where(t[:, None] < 3.0, 4e-3, 1e-3) * np.ones((n, 6))
    err[150, 2] = -5e-3  # last excursion above 2 mm before 3 s
    pose_d = np.tile([0, 0, 0.3, 0, 0, 0.0], (n, 1))
    pose = pose_d.copy()
    pose[:, 0] += 3e-3  # 3 mm of position error
    pose[:, 3] += 0.02  # 0.02 rad of roll error
    gains = np.zeros((n, 2))
    gains[:, 0] = np.where(t < 4.0, -1.0 - t, -5.0)  # settles at 4 s
    gains[:, 1] = -2.0
    forces = np.full((n, 6), 10.0)
    forces[:5, 1] = 300.0  # 5 saturated ticks (0.5 %)
    forces[700, 4] = -50.0
    z = np.zeros((n, 6))
    return SimulationResult(
        time=t, pose=pose, pose_desired=pose_d, twist=z, twist_desired=z,
        leg_lengths=lengths_d + err, leg_lengths_desired=lengths_d, leg_rates=z,
        leg_rates_desired=z, leg_errors=err, forces_commanded=forces, forces_applied=forces,
        controller_state={"gains": gains}, controller_state_labels={"gains": ["a", "b"]},
        events=[], diverged_reason=None, wall_time_s=0.5,
        metadata={"plant": "synthetic", "controller": "test", "rate_hz": 100.0, "dt_s": dt,
                  "log_every": 1, "duration_s": 10.0, "force_limit_n": 300.0,
                  "adaptive": adaptive, "gain_bound": 50.0})


def test_summary_definitions_on_a_known_result():
    s = _synthetic().summary()
    # whole run: 3 s at 4 mm, 7 s at 1 mm, one sample at 5 mm instead of 4
    e2 = (300 * 6 * 16e-6 - 16e-6 + 25e-6 + 700 * 6 * 1e-6) / 6000
    assert s["leg_rms_error_m"] == pytest.approx(math.sqrt(e2), rel=1e-12)
    first = (200 * 6 * 16e-6 - 16e-6 + 25e-6) / 1200
    assert s["leg_rms_error_first_2s_m"] == pytest.approx(math.sqrt(first), rel=1e-12)
    assert s["leg_rms_error_last_5s_m"] == pytest.approx(1e-3, rel=1e-12)
    assert s["tracking_settling_time_s"] == pytest.approx(3.0)
    # |k − (−5)| ≤ 5 % of max |k| = 0.25 from t = 3.75 s on (sampling: ±1 tick)
    assert s["parameter_settling_time_s"] == pytest.approx(3.755, abs=0.006)
    assert s["pose_rms_position_error_m"] == pytest.approx(3e-3)
    assert s["pose_rms_orientation_error_rad"] == pytest.approx(0.02, rel=1e-9)
    assert s["peak_leg_force_n"] == 300.0
    assert s["saturated_fraction"] == pytest.approx(0.005)
    assert s["diverged"] is False
    assert s["duration_s"] == 10.0 and s["rate_hz"] == 100.0 and s["plant"] == "synthetic"
    assert s["wall_time_s"] == 0.5


def test_summary_flags_divergence_and_non_adaptive():
    r = _synthetic(adaptive=False)
    s = r.summary()
    assert s["parameter_settling_time_s"] is None
    bad = _synthetic()
    bad.controller_state["gains"][-1, 0] = -80.0  # beyond gain_bound = 50
    sb = bad.summary()
    assert sb["diverged"] and "exceeds the bound 50" in sb["diverged_reasons"][0]
    assert sb["tracking_settling_time_s"] == pytest.approx(3.0)
    never = _synthetic()
    never.leg_errors[-1, 0] = 3e-3
    assert never.summary()["tracking_settling_time_s"] is None
    nan = _synthetic()
    nan.leg_lengths[10, 0] = np.nan
    assert "non-finite state in the log" in nan.summary()["diverged_reasons"]


def test_save_writes_the_time_series_and_the_summary(tmp_path):
    r = _run(_config(duration=0.1))
    paths = r.save(tmp_path / "out")
    header = paths["timeseries"].read_text().splitlines()[0].split(",")
    for col in ("t_s", "x_desired_m", "roll_rad", "leg0_length_m", "leg5_length_desired_m",
                "leg3_error_m", "leg0_force_commanded_N", "leg2_force_applied_N",
                "leg0_kP_N_per_mm", "leg5_integral_error_mm_s"):
        assert col in header, col
    data = np.loadtxt(paths["timeseries"], delimiter=",", skiprows=1)
    assert data.shape == (100, len(header))
    np.testing.assert_allclose(data[:, header.index("leg1_length_m")], r.leg_lengths[:, 1],
                               rtol=1e-9)
    doc = json.loads(paths["summary"].read_text())
    for key in ("plant", "controller", "duration_s", "rate_hz", "leg_rms_error_m",
                "leg_rms_error_first_2s_m", "leg_rms_error_last_5s_m",
                "pose_rms_position_error_m", "pose_rms_orientation_error_rad",
                "peak_leg_force_n", "saturated_fraction", "tracking_settling_time_s",
                "parameter_settling_time_s", "diverged", "wall_time_s"):
        assert key in doc, key
    assert doc["metadata"]["controller_params"]["gamma"] == 0.1


def _savetxt(path, names, data):
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    return path.read_bytes()


@pytest.mark.parametrize("duration", [0.1, 0.7, 1.0])  # a block's rows 500: partial, one and two
def test_the_time_series_is_what_savetxt_writes_byte_for_byte(tmp_path, duration):
    r = _run(_config(duration=duration))
    names, data = r.columns()
    written = r.save(tmp_path / "out")["timeseries"].read_bytes()
    assert data.shape[0] == round(duration * 1000)
    assert written == _savetxt(tmp_path / "savetxt.csv", names, data)


def test_the_csv_writer_formats_every_value_as_savetxt(tmp_path):
    rng = np.random.default_rng(3)
    data = rng.standard_normal((1203, 7)) * 10.0 ** rng.integers(-12, 12, (1203, 7))
    data[3, 4], data[5, 6], data[7, 0], data[600, 1] = np.nan, np.inf, -0.0, -np.inf
    names = [f"c{j}" for j in range(7)]
    _write_csv(tmp_path / "ours.csv", names, data)
    assert (tmp_path / "ours.csv").read_bytes() == _savetxt(tmp_path / "np.csv", names, data)
    _write_csv(tmp_path / "empty.csv", names, np.zeros((0, 7)))
    assert (tmp_path / "empty.csv").read_text() == "c0,c1,c2,c3,c4,c5,c6\n"


def test_leg_reference_is_read_only():
    seen: list[LegReference] = []

    class Spy(RecordingSupervisor):
        def filter_reference(self, t, measurement, reference):
            seen.append(reference)
            return reference

    _run(_config(duration=0.002), supervisor=Spy())
    with pytest.raises(ValueError, match="read-only"):
        seen[0].lengths[0] = 1.0


# ------------------------------------------------------------------ observers


def test_observers_see_every_tick_and_a_failing_one_is_detached(caplog):
    """on_tick(TickSnapshot) after every plant step; an observer that raises is
    logged and detached, the run goes on; calls and timings are in the metadata."""
    from stewart.loop import TickSnapshot

    seen: list[TickSnapshot] = []

    class Probe:
        def on_tick(self, snap: TickSnapshot) -> None:
            seen.append(snap)

    class Broken:
        def __init__(self) -> None:
            self.calls = 0

        def on_tick(self, snap: TickSnapshot) -> None:
            self.calls += 1
            if self.calls == 3:
                raise RuntimeError("observer bug")

    broken = Broken()
    r = run_closed_loop(_config(duration=0.01), plant=LegMassPlant(DESIGN, report_pose=False),
                        progress=False, observers=[Probe(), broken])
    assert r.time.size == 10 and len(seen) == 10 and broken.calls == 3
    np.testing.assert_allclose([s.t_s for s in seen], r.time)
    np.testing.assert_array_equal(np.array([s.forces_commanded for s in seen]),
                                  r.forces_commanded)
    np.testing.assert_array_equal(np.array([s.leg_lengths_desired for s in seen]),
                                  r.leg_lengths_desired)
    assert all(s.state == "UNSUPERVISED" and s.gains is not None for s in seen)
    stats = {st["observer"]: st for st in r.metadata["observers"]}
    assert stats["Probe"]["calls"] == 10 and stats["Probe"]["detached"] is None
    assert stats["Broken"]["calls"] == 2 and "observer bug" in stats["Broken"]["detached"]
    assert "observer Broken raised" in caplog.text
    assert r.metadata["observer_budget_s"] == 20e-6
