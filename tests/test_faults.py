"""Fault injection: each fault enters where it really happens, is detected by
the real chain, has its physical outcome checked on the MuJoCo plant, and is
logged once (stewart.faults, stewart.safety)."""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import pytest

from safety_support import (
    CallAt,
    LinkedReference,
    SimClock,
    SimFirmwarePort,
    count_events,
    first_event,
)
from stewart import paper_design
from stewart.control.adaptive import PaperAdaptivePIDParams, RobustAdaptivePIDParams
from stewart.errors import InputError, PlantDivergenceError, SafetyError
from stewart.faults import (
    FAULT_HELP,
    FAULT_NAMES,
    ByteStreamFault,
    DivergentAdaptivePID,
    DivergingPlant,
    FaultSpec,
    FaultyActuatorPlant,
    FaultyReference,
    add_inject_argument,
    apply_injections,
    fault_kind,
    faulty_opener,
    parse_fault,
)
from stewart.kinematics import inverse_kinematics, leg_rates
from stewart.loop import LoopConfig, MeasurementNoise, run_closed_loop
from stewart.plants.mujoco import MujocoPlant
from stewart.rotations import geodesic_angle, matrix_from_euler
from stewart.safety import Reason, SafetyLimits, SafetyState, Supervisor
from stewart.sensors.calibration import nominal_calibration
from stewart.sensors.frames import (
    FrameDecoder,
    SampleFrame,
    SequenceTracker,
    SeqVerdict,
    encode_sample,
)
from stewart.sensors.link import LinkConfig, SensorLink, open_serial
from stewart.sensors.reference import ReferenceConfig, SensorReference, StreamReference
from stewart.trajectory import PaperTrajectory, RampedReference, ReferenceSample
from stewart.workspace import check_pose

S = SafetyState
DESIGN = paper_design()
DT = 1e-3


# ====================================================================== specs


def test_fault_specs_parse_with_defaults_and_clear_errors() -> None:
    s = parse_fault("stuck-leg:4@2.5")
    assert (s.name, s.leg, s.start, s.duration) == ("stuck-leg", 4, 2.5, None)
    s = parse_fault("sensor-dropout@1.0+0.5")
    assert (s.start, s.duration, s.end) == (1.0, 0.5, 1.5)
    assert s.active(1.0) and s.active(1.49) and not s.active(1.5) and not s.active(0.99)
    s = parse_fault("nan-reference")
    assert (s.start, s.duration) == (3.0, 0.005)
    assert str(parse_fault("weak-leg:1@3")) == "weak-leg:1@3"
    with pytest.raises(InputError, match="unknown fault 'bogus'"):
        parse_fault("bogus@1")
    with pytest.raises(InputError, match="takes no leg"):
        parse_fault("sensor-dropout:2@1")
    with pytest.raises(InputError, match="leg must be 0-5"):
        parse_fault("stuck-leg:7@1")
    with pytest.raises(InputError, match="start must be a time >= 0 s"):
        parse_fault("weak-leg@-1")
    with pytest.raises(InputError, match="is not NAME"):
        parse_fault("weak leg")
    with pytest.raises(InputError, match="duration must be > 0 s"):
        FaultSpec(name="sensor-dropout", duration=0.0)


def test_inject_argument_lists_every_fault_in_help() -> None:
    p = argparse.ArgumentParser(prog="stewart run",
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_inject_argument(p)
    args = p.parse_args(["--inject", "weak-leg:3@2", "--inject", "stuck-counter@1+0.2"])
    assert [str(s) for s in args.inject] == ["weak-leg:3@2", "stuck-counter@1+0.2"]
    text = p.format_help()
    for name in FAULT_NAMES:
        assert name in text and name in FAULT_HELP
    with pytest.raises(SystemExit):
        p.parse_args(["--inject", "stuck-leg:9"])
    assert {fault_kind(n) for n in FAULT_NAMES} == {"serial", "reference", "actuator",
                                                     "controller", "plant"}


def test_apply_injections_wraps_where_the_fault_happens() -> None:
    plant = MujocoPlant(DESIGN)
    cfg = LoopConfig()
    ctrl = cfg.controller.build(DESIGN, dt=cfg.dt)
    inj = apply_injections(["stuck-leg:1@2", "nan-reference@4", "controller-divergence@5"],
                           dt=cfg.dt, plant=plant, controller=ctrl,
                           reference=cfg.resolved_reference())
    assert isinstance(inj.plant, FaultyActuatorPlant) and inj.plant.inner is plant
    assert isinstance(inj.reference, FaultyReference)
    assert isinstance(inj.controller, DivergentAdaptivePID)
    assert len(inj.describe()) == 3 and "plant actuators" in inj.describe()[0]
    with pytest.raises(InputError, match="needs a sensor stream"):
        apply_injections(["sensor-dropout@1"], dt=cfg.dt, plant=plant)
    with pytest.raises(InputError, match="needs a plant"):
        apply_injections(["weak-leg@1"], dt=cfg.dt)


# ====================================================================== serial bytes


def _frames(n: int, seq0: int = 0) -> list[bytes]:
    return [encode_sample((seq0 + k) & 0xFFFF, (5400 + k, 5410 + 2 * k, 8700 - k))
            for k in range(n)]


def _stream_through(fault: ByteStreamFault, frames: list[bytes], rate: float = 100.0,
                    seed: int = 0) -> tuple[list[SampleFrame], FrameDecoder, list[bytes]]:
    """Frame k is read at k / rate [s] in chunks split at random places."""
    rng = np.random.default_rng(seed)
    dec = FrameDecoder()
    out: list[SampleFrame] = []
    raw_out: list[bytes] = []
    for k, fr in enumerate(frames):
        cut = int(rng.integers(0, len(fr) + 1))
        for part in (fr[:cut], fr[cut:]):
            data = fault.feed(part, k / rate)
            raw_out.append(data)
            out.extend(f for f in dec.feed(data) if isinstance(f, SampleFrame))
    out.extend(f for f in dec.feed(fault.feed(b"", 1e9)) if isinstance(f, SampleFrame))
    return out, dec, raw_out


def test_sensor_dropout_loses_the_bytes_of_its_window_only() -> None:
    frames = _frames(100)
    got, dec, raw = _stream_through(ByteStreamFault(FaultSpec(name="sensor-dropout",
                                                              start=0.3, duration=0.25)), frames)
    assert [f.seq for f in got] == list(range(30)) + list(range(55, 100))
    assert b"".join(raw[:60]) == b"".join(frames[:30])  # untouched before the window
    assert dec.stats.rejected == 0


def test_stuck_counter_sends_valid_frames_with_a_frozen_sequence_number() -> None:
    frames = _frames(100, seq0=65500)  # across the 16-bit wrap
    got, dec, _ = _stream_through(ByteStreamFault(FaultSpec(name="stuck-counter", start=0.3,
                                                            duration=0.25)), frames)
    assert len(got) == 100 and dec.stats.rejected == 0  # the CRC is valid
    seqs = [f.seq for f in got]
    frozen = (65500 + 29) & 0xFFFF
    assert seqs[30:55] == [frozen] * 25
    assert seqs[55:] == [(65500 + k) & 0xFFFF for k in range(55, 100)]
    assert [f.raw for f in got[30:55]] == [(5400 + k, 5410 + 2 * k, 8700 - k)
                                           for k in range(30, 55)]  # the data still changes
    tracker = SequenceTracker()
    verdicts = [tracker.update(s) for s in seqs]
    assert all(v is SeqVerdict.DUPLICATE for v in verdicts[30:55])


def test_corrupt_frames_are_all_rejected_by_the_crc() -> None:
    frames = _frames(200)
    fault = ByteStreamFault(FaultSpec(name="corrupt-frames", start=0.5, duration=1.0), seed=4)
    got, dec, _ = _stream_through(fault, frames)
    assert [f.seq for f in got] == list(range(50)) + list(range(150, 200))
    assert fault.frames_rewritten == 100 and dec.stats.rejected >= 100


@pytest.mark.realtime
def test_dropout_on_the_emulator_pty_makes_the_real_link_silent() -> None:
    """The port wrapper on a real pty (pyserial) read by the real link, in real time."""
    from stewart.sensors.emulator import EmulatorConfig, SensorEmulator

    spec = FaultSpec(name="sensor-dropout", start=0.5, duration=0.5)
    t0 = time.monotonic()

    def clock() -> float:
        return time.monotonic() - t0

    with SensorEmulator(EmulatorConfig(rate_hz=100)) as emu:
        link = SensorLink(LinkConfig(port=emu.port),
                          opener=faulty_opener(lambda c: open_serial(c.port), spec, clock=clock))
        got: list[float] = []
        with link:
            while clock() < 1.6:
                got.extend(clock() for _ in link.poll().samples)
    kinds = [e.kind for e in link.events]
    assert "silent" in kinds and "resumed" in kinds
    silent = next(e for e in link.events if e.kind == "silent").t_s - t0
    assert 0.5 < silent < 0.5 + 0.2  # real time: loose bound (the exact one is simulated)
    assert not [t for t in got if 0.55 < t < 0.98]
    assert [t for t in got if t > 1.1] and [t for t in got if t < 0.5]


# ====================================================================== sensor chain


def _sensor_run(spec: FaultSpec, duration: float, actions: list[tuple[float, str]] = ()):  # type: ignore[no-untyped-def, assignment]
    """The paper platform teleoperated by the (simulated) firmware through the
    faulty byte stream, the real link, calibration, tilt and SensorReference."""
    clock = SimClock()
    fw = SimFirmwarePort(clock, tilt=lambda t: (math.radians(8.0) * math.sin(math.pi * t), 0.0))
    link = SensorLink(LinkConfig(port="sim://firmware"),
                      opener=faulty_opener(lambda c: fw, spec, clock=clock), clock=clock)
    link.open()
    sup = Supervisor(DESIGN)
    stream = StreamReference(calibration=nominal_calibration(),
                             reference=SensorReference(ReferenceConfig(),
                                                       validate=sup.validate_pose))
    live = LinkedReference(link, stream, clock)
    sup.watch_stream(live)
    sup.arm()
    cfg = LoopConfig(duration=duration, plant="mujoco")
    plant = CallAt(MujocoPlant(DESIGN), [(t, getattr(sup, name)) for t, name in actions])
    ctrl = cfg.controller.build(DESIGN, dt=cfg.dt)  # the loop guards it with sup
    r = run_closed_loop(cfg, progress=False, supervisor=sup, live_reference=live, plant=plant,
                        controller=ctrl)
    assert r.diverged_reason is None
    return r, sup, link


def _assert_no_drop(r, t0: float, t1: float, pose: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    """From ``t0`` the platform goes to the held ``pose`` without overshoot and never
    sinks below where it was and where it is held (0.5 mm tolerance)."""
    sel = (r.time >= t0) & (r.time <= t1)
    d = np.linalg.norm(r.pose[sel, :3] - pose[:3], axis=1)
    assert d.max() <= d[0] + 5e-4, f"moved away from the held pose by {d.max() * 1e3:.3f} mm"
    floor = min(float(r.pose[sel][0, 2]), float(pose[2])) - 5e-4
    assert r.pose[sel, 2].min() >= floor, "the platform sank"


def _assert_held(r, t0: float, t1: float, pose: np.ndarray, tol_m: float, tol_rad: float
                 ) -> None:  # type: ignore[no-untyped-def]
    sel = (r.time >= t0) & (r.time <= t1)
    d = np.linalg.norm(r.pose[sel, :3] - pose[:3], axis=1)
    a = geodesic_angle(matrix_from_euler(r.pose[sel, 3:]), matrix_from_euler(pose[3:]))
    assert d.max() < tol_m, f"moved {d.max() * 1e3:.3f} mm between {t0} and {t1} s"
    assert a.max() < tol_rad, f"turned {math.degrees(a.max()):.3f} deg between {t0} and {t1} s"


def test_sensor_dropout_holds_stops_and_nothing_moves_until_rearmed() -> None:
    spec = FaultSpec(name="sensor-dropout", start=1.0, duration=1.0)
    r, sup, link = _sensor_run(spec, 4.5, [(2.6, "arm")])
    period = sup.limits.stream_period
    hold = first_event(sup, Reason.STREAM_STALE)
    stop = first_event(sup, Reason.HOLD_TIMEOUT)
    assert hold.to_state is S.HOLD and hold.time - spec.start <= 3 * period
    assert hold.values["silence_s"] <= 3 * period  # since the last sample that arrived
    assert stop.time - hold.time == pytest.approx(sup.limits.hold_timeout, abs=2 * DT)
    assert count_events(sup, Reason.STREAM_STALE) == 1
    assert count_events(sup, Reason.HOLD_TIMEOUT) == 1
    assert any(e.kind == "silent" for e in link.events)  # the link saw it too
    assert check_pose(DESIGN, r.pose).all_valid
    held = np.asarray(first_event(sup, Reason.STOPPED).values["pose_m_rad"], dtype=float)
    # does not drop: from the hold to the re-arming it goes to the held pose and stays
    _assert_no_drop(r, hold.time, 2.6, held)
    # the sensor is back at 2.0 s: nothing moves until re-armed at 2.6 s
    _assert_held(r, stop.time + 0.15, 2.6, held, 2e-4, math.radians(0.05))
    sel = (r.time > 2.0) & (r.time < 2.6)
    assert np.ptp(r.pose_desired[sel], axis=0).max() == 0.0
    # re-armed: motion resumes only once the fresh reference meets the held pose
    resumed = [e for e in sup.events if e.reason is Reason.STARTED and e.time > 2.6]
    assert len(resumed) == 1 and sup.state is S.RUNNING
    later = r.time > resumed[0].time + 0.3
    assert np.ptp(r.pose[later, 3]) > math.radians(2.0)


@pytest.mark.parametrize("name", ["stuck-counter", "corrupt-frames"])
def test_stuck_counter_and_corrupt_frames_hold_within_3_periods(name: str) -> None:
    spec = FaultSpec(name=name, start=1.0, duration=0.8)
    r, sup, link = _sensor_run(spec, 2.2)
    hold = first_event(sup, Reason.STREAM_STALE)
    assert hold.time - spec.start <= 3 * sup.limits.stream_period
    assert count_events(sup, Reason.STREAM_STALE) == 1
    assert sup.state is S.SAFE_STOP and count_events(sup, Reason.HOLD_TIMEOUT) == 1
    st = link.status
    if name == "stuck-counter":
        assert st.decoder.rejected == 0 and st.sequence.duplicates >= 70  # valid, repeated
    else:
        assert st.decoder.rejected >= 70  # the CRC caught them
    assert check_pose(DESIGN, r.pose).all_valid
    held = np.asarray(first_event(sup, Reason.STOPPED).values["pose_m_rad"], dtype=float)
    _assert_no_drop(r, hold.time, 2.2, held)
    _assert_held(r, first_event(sup, Reason.STOPPED).time + 0.05, 2.2, held, 2e-4,
                 math.radians(0.05))


# ====================================================================== reference


class _Steps(CallAt):
    """Counts plant steps."""


@pytest.mark.parametrize("name", ["nan-reference", "spike-reference"])
def test_a_bad_trajectory_is_refused_before_motion(name: str) -> None:
    spec = FaultSpec(name=name, start=3.0, duration=0.005)
    sup = Supervisor(DESIGN)
    faulty = FaultyReference(LoopConfig().resolved_reference(), spec)
    cfg = LoopConfig(duration=5.0, plant="mujoco", reference=faulty)  # the loop screens it
    sup.arm()
    plant = _Steps(MujocoPlant(DESIGN), [])
    with pytest.raises(SafetyError, match=r"refused before motion: sample 3000 \(t = 3\.000 s\)"):
        run_closed_loop(cfg, progress=False, supervisor=sup, plant=plant)
    assert plant.steps == 0  # nothing moved
    assert count_events(sup, Reason.TRAJECTORY_REFUSED) == 1
    ev = first_event(sup, Reason.TRAJECTORY_REFUSED)
    assert ev.values["sample"] == 3000
    assert ev.values["check"] == ("non_finite" if name == "nan-reference" else "leg_step")
    assert sup.state is S.ARMED  # still stopped; a corrected trajectory may be started


class _AlwaysFresh:
    """A smooth live reference (the paper's trajectory sampled tick by tick) whose
    samples are always fresh (the watchdog is tested with the sensor chain)."""

    def __init__(self) -> None:
        self.inner = LoopConfig().resolved_reference()
        self.t = 0.0

    def sample(self, t: float) -> ReferenceSample:
        self.t = float(t)
        s = self.inner.sample(np.asarray(t))
        return ReferenceSample(pose=np.asarray(s.pose), twist=np.asarray(s.twist),
                               twist_dot=np.asarray(s.twist_dot))

    def last_time(self) -> float:
        return self.t


def _live_run(spec: FaultSpec, duration: float):  # type: ignore[no-untyped-def]
    clean = _AlwaysFresh()
    sup = Supervisor(DESIGN, stream=clean.last_time)
    live = FaultyReference(clean, spec)  # the loop screens it with sup
    sup.arm()
    cfg = LoopConfig(duration=duration, plant="mujoco")
    ctrl = cfg.controller.build(DESIGN, dt=cfg.dt)  # the loop guards it with sup
    r = run_closed_loop(cfg, progress=False, supervisor=sup, live_reference=live,
                        controller=ctrl)
    assert r.diverged_reason is None and live.injected == 5
    return r, sup, clean


def test_a_spike_in_a_live_reference_never_reaches_the_controller() -> None:
    spec = FaultSpec(name="spike-reference", start=3.0, duration=0.005)
    r, sup, clean = _live_run(spec, 3.5)
    assert count_events(sup, Reason.REFERENCE_REFUSED) == 1 and sup.state is S.RUNNING
    assert sup.counters["refused_ticks"] == 5
    ev = first_event(sup, Reason.REFERENCE_REFUSED)
    assert ev.time == pytest.approx(3.0, abs=DT) and ev.values["check"] == "leg_step"
    truth = clean.inner.sample(r.time).pose
    # what reached the controller never jumped: within the 5 ms hold of the true path
    assert np.abs(r.pose_desired[:, 2] - truth[:, 2]).max() < 1e-3
    assert np.abs(r.pose[:, 2] - truth[:, 2]).max() < 6e-3  # the plant did not jump either
    assert check_pose(DESIGN, r.pose).all_valid


def test_a_nan_in_a_live_reference_is_a_fault_and_the_platform_holds() -> None:
    spec = FaultSpec(name="nan-reference", start=3.0, duration=0.005)
    r, sup, _ = _live_run(spec, 3.8)
    ev = first_event(sup, Reason.NON_FINITE)
    assert ev.to_state is S.FAULT and ev.time == pytest.approx(3.0, abs=DT)
    assert count_events(sup, Reason.NON_FINITE) == 1 and sup.state is S.FAULT
    assert np.all(np.isfinite(r.pose_desired)) and np.all(np.isfinite(r.forces_commanded))
    assert check_pose(DESIGN, r.pose).all_valid
    held = np.asarray(first_event(sup, Reason.STOPPED).values["pose_m_rad"], dtype=float)
    _assert_held(r, 3.2, 3.8, held, 3e-4, math.radians(0.05))


# ====================================================================== actuators


def _paper_run(plant_fault: FaultSpec | None, duration: float, controller=None):  # type: ignore[no-untyped-def]
    cfg = LoopConfig(duration=duration, plant="mujoco")
    plant = MujocoPlant(DESIGN)
    wrapped = FaultyActuatorPlant(plant, plant_fault) if plant_fault is not None else plant
    ctrl = controller if controller is not None else cfg.controller.build(DESIGN, dt=cfg.dt)
    sup = Supervisor(DESIGN)
    sup.arm()
    r = run_closed_loop(cfg, progress=False, supervisor=sup, plant=wrapped, controller=ctrl)
    assert r.diverged_reason is None
    return r, sup, cfg


@pytest.mark.parametrize("onset", [3.0, 4.2])
def test_a_stuck_leg_is_stopped_within_50_ms_inside_the_workspace(onset: float) -> None:
    spec = FaultSpec(name="stuck-leg", start=onset, leg=2)
    r, sup, cfg = _paper_run(spec, onset + 0.9)
    # the leg stops following; whichever monitor sees it first stops the platform
    # (the following error, the rate lag, or the controller saturating against it)
    trips = [e for e in sup.events if e.to_state is S.SAFE_STOP and e.is_transition]
    assert len(trips) == 1
    trip = trips[0]
    assert trip.reason in (Reason.FOLLOWING_ERROR, Reason.RATE_FOLLOWING_ERROR,
                           Reason.FORCE_LIMIT)
    assert trip.values["leg"] == 2
    assert 0.0 < trip.time - onset <= 0.050
    assert count_events(sup, trip.reason) == 1
    assert check_pose(DESIGN, r.pose).all_valid
    k0 = int(np.searchsorted(r.time, onset))
    assert np.ptp(r.leg_lengths[k0:, 2]) < 3e-3  # the leg really is jammed
    # the extra following error against the undisturbed path stays within the bound
    clean = inverse_kinematics(DESIGN, cfg.resolved_reference().sample(r.time).pose)
    kt = int(np.searchsorted(r.time, trip.time))
    lim = sup.limits
    bound = lim.following_error + lim.leg_speed(DESIGN) * lim.following_time
    assert np.abs(r.leg_lengths[k0:kt + 1, 2] - clean[k0:kt + 1, 2]).max() <= bound
    # stopped, not dropped: the other legs settle against the jammed one
    rest = r.time > r.time[-1] - 0.2
    assert np.linalg.norm(r.twist[rest, :3], axis=1).max() < 2e-3


@pytest.mark.parametrize("onset", [3.0, 4.2])
def test_a_weak_leg_is_stopped_within_50_ms_inside_the_workspace(onset: float) -> None:
    spec = FaultSpec(name="weak-leg", start=onset, leg=2)
    r, sup, _ = _paper_run(spec, onset + 0.8)
    trip = first_event(sup, Reason.ACTUATOR_FORCE)
    assert trip.to_state is S.SAFE_STOP and trip.values["leg"] == 2
    assert 0.0 < trip.time - onset <= 0.050
    assert count_events(sup, Reason.ACTUATOR_FORCE) == 1
    k = int(np.searchsorted(r.time, onset)) + 1  # applied during the tick after the onset
    assert r.forces_applied[k, 2] == pytest.approx(0.5 * r.forces_commanded[k, 2], rel=1e-9)
    assert check_pose(DESIGN, r.pose).all_valid
    # held by the half-strength leg: it settles more slowly, but settles
    rest = r.time > r.time[-1] - 0.1
    assert np.linalg.norm(r.twist[rest, :3], axis=1).max() < 5e-3


def test_controller_divergence_is_stopped_before_the_platform_leaves_the_workspace() -> None:
    spec = FaultSpec(name="controller-divergence", start=3.0)
    ctrl = DivergentAdaptivePID(spec, dt=DT)
    r, sup, _ = _paper_run(None, 3.8, controller=ctrl)
    trips = [e for e in sup.events if e.reason in (Reason.GAIN_LIMIT, Reason.FORCE_LIMIT)]
    assert len(trips) == 1 and trips[0].to_state is S.SAFE_STOP
    assert trips[0].time - 3.0 <= 0.050
    assert check_pose(DESIGN, r.pose).all_valid
    g = r.controller_state["gains"]
    assert np.all(np.isfinite(g))
    after = r.time > trips[0].time + 2 * DT
    assert np.ptp(g[after], axis=0).max() == 0.0  # frozen once the supervisor took over
    rest = r.time > trips[0].time + sup.limits.stop_time + 0.2
    assert np.linalg.norm(r.twist[rest, :3], axis=1).max() < 5e-3


# ====================================================================== plant


def test_plant_divergence_is_detected_by_the_plant_and_recorded_as_a_fault() -> None:
    spec = FaultSpec(name="plant-divergence", start=3.0)
    plant = DivergingPlant(MujocoPlant(DESIGN), spec)
    sup = Supervisor(DESIGN)
    sup.arm()
    cfg = LoopConfig(duration=3.5, plant="mujoco")
    r = run_closed_loop(cfg, progress=False, supervisor=sup, plant=plant)
    assert r.diverged_reason is not None and "PlantDivergenceError" in r.diverged_reason
    assert r.time[-1] == pytest.approx(3.0, abs=2 * DT)  # the run ended at the fault
    F = np.array(plant.forces_received)
    assert np.all(np.isfinite(F)) and np.abs(F).max() <= DESIGN.actuator.force
    # the loop's handler recorded it with the supervisor: one FAULT event ...
    assert sup.state is S.FAULT and count_events(sup, Reason.PLANT_ERROR) == 1
    assert any(e.get("reason") == Reason.PLANT_ERROR.value for e in r.events)
    # ... and recording the same fault again does not log it twice
    sup.record_exception(r.time[-1], PlantDivergenceError(r.diverged_reason))
    assert count_events(sup, Reason.PLANT_ERROR) == 1


def test_nan_measurements_fault_and_the_platform_does_not_drop() -> None:
    spec = FaultSpec(name="nan-measurement", start=3.0)
    plant = DivergingPlant(MujocoPlant(DESIGN), spec)
    sup = Supervisor(DESIGN, SafetyLimits())
    sup.arm()
    cfg = LoopConfig(duration=3.8, plant="mujoco")
    ctrl = cfg.controller.build(DESIGN, dt=cfg.dt)  # the loop guards it with sup
    r = run_closed_loop(cfg, progress=False, supervisor=sup, plant=plant, controller=ctrl)
    assert r.diverged_reason is None
    ev = first_event(sup, Reason.NON_FINITE)
    assert ev.to_state is S.FAULT and ev.time == pytest.approx(3.0 + DT, abs=2 * DT)
    assert count_events(sup, Reason.NON_FINITE) == 1
    assert np.all(np.isfinite(r.forces_commanded))
    true = np.array(plant.true_poses)
    assert check_pose(DESIGN, true).all_valid
    # without sensors the hold is open loop (the stop plan's inverse dynamics):
    # it still must not drop
    k = int(round(ev.time / DT))
    drift = np.linalg.norm(true[k:, :3] - true[k, :3], axis=1)
    assert drift.max() < 0.02
    assert true[-1, 2] > true[k, 2] - 0.01


def test_an_error_in_the_controller_becomes_a_fault_not_a_crash() -> None:
    class Broken(DivergentAdaptivePID):
        def update(self, t, measurement, reference):  # type: ignore[no-untyped-def]
            if t >= 1.0:
                raise InputError("controller state is not finite")
            return super().update(t, measurement, reference)

    ctrl = Broken(FaultSpec(name="controller-divergence", start=100.0), dt=DT)
    r, sup, _ = _paper_run(None, 1.5, controller=ctrl)
    ev = first_event(sup, Reason.INTERNAL_ERROR)
    assert ev.to_state is S.FAULT and ev.time == pytest.approx(1.0, abs=DT)
    assert check_pose(DESIGN, r.pose).all_valid
    assert "InputError" in ev.values["exception"]


# ====================================================================== slow stuck leg


_SLOW_ONSET = math.pi  # ω t = 2π: the scaled paper trajectory moves fastest, at home


def _slow_reference(leg_speed: float, leg: int = 2) -> RampedReference:
    """The paper's trajectory scaled so that ``leg`` moves at ``leg_speed`` [m/s] at
    the onset (teleop-like slow motion; at ω t = 2π the pose is home, the rates
    are linear in the scale)."""
    base = PaperTrajectory()
    s0 = base.sample(np.array(_SLOW_ONSET))
    k = leg_speed / abs(float(leg_rates(DESIGN, s0.pose, s0.twist)[leg]))
    inner = PaperTrajectory(roll_amplitude=base.roll_amplitude * k,
                            z_amplitude=base.z_amplitude * k)
    return RampedReference(inner=inner, start=DESIGN.home_pose, ramp_time=0.5)


def _slow_stuck_run(leg_speed: float, limits: SafetyLimits | None = None,
                    noise: MeasurementNoise | None = None):  # type: ignore[no-untyped-def]
    cfg = LoopConfig(duration=_SLOW_ONSET + 0.25, plant="mujoco",
                     controller=RobustAdaptivePIDParams(), reference=_slow_reference(leg_speed),
                     noise=noise if noise is not None else MeasurementNoise())
    plant = FaultyActuatorPlant(MujocoPlant(DESIGN),
                                FaultSpec(name="stuck-leg", start=_SLOW_ONSET, leg=2))
    sup = Supervisor(DESIGN, limits)
    ctrl = cfg.controller.build(DESIGN, dt=cfg.dt)  # the loop guards it with sup
    sup.arm()
    r = run_closed_loop(cfg, progress=False, supervisor=sup, plant=plant, controller=ctrl)
    assert r.diverged_reason is None
    k0 = int(np.searchsorted(r.time, _SLOW_ONSET))
    assert abs(r.leg_rates_desired[k0, 2]) == pytest.approx(leg_speed, rel=1e-3)
    trips = [e for e in sup.events if e.to_state is S.SAFE_STOP and e.is_transition]
    return r, sup, trips


@pytest.mark.parametrize("leg_speed", [0.040, 0.055, 0.098])
def test_a_stuck_leg_on_a_slow_reference_is_stopped_within_50_ms(leg_speed: float) -> None:
    # the robust law does not saturate against the jammed leg and the position
    # error grows only at the reference speed: the rate lag sees it
    noise = MeasurementNoise(length_std_m=5e-5, rate_std_m_s=1e-3)
    r, sup, trips = _slow_stuck_run(leg_speed, noise=noise)
    assert len(trips) == 1
    trip = trips[0]
    assert trip.reason is Reason.RATE_FOLLOWING_ERROR and trip.values["leg"] == 2
    assert 0.0 < trip.time - _SLOW_ONSET <= 0.050
    assert count_events(sup, Reason.RATE_FOLLOWING_ERROR) == 1
    lim = sup.limits
    assert trip.values["limit_m_s"] == lim.rate_following_error
    assert trip.values["rate_lag_m_s"] > lim.rate_following_error
    assert abs(trip.values["rate_error_m_s"]) >= trip.values["rate_lag_m_s"]
    assert check_pose(DESIGN, r.pose).all_valid
    k0 = int(np.searchsorted(r.time, _SLOW_ONSET))
    assert np.ptp(r.leg_lengths[k0:, 2]) < 3e-3  # really jammed
    # extra error against the undisturbed path: at most the reference speed
    # times the detection time
    kt = int(np.searchsorted(r.time, trip.time))
    extra = np.abs(r.leg_lengths[kt, 2] - r.leg_lengths_desired[kt, 2])
    assert extra <= leg_speed * 0.050 + 2e-3


@pytest.mark.parametrize("rate_limit", [None, 0.040 + 1e-3])
def test_the_rate_following_limit_has_teeth(rate_limit: float | None) -> None:
    # disabled, or relaxed just past the reference speed: only the position
    # error is left, and it needs far longer than 50 ms on a 40 mm/s reference
    _, sup, trips = _slow_stuck_run(0.040, SafetyLimits(rate_following_error=rate_limit))
    assert len(trips) == 1
    assert trips[0].reason is not Reason.RATE_FOLLOWING_ERROR
    assert trips[0].time - _SLOW_ONSET > 0.050
    assert count_events(sup, Reason.RATE_FOLLOWING_ERROR) == 0


@pytest.mark.parametrize("law", [PaperAdaptivePIDParams, RobustAdaptivePIDParams])
def test_no_rate_following_trip_over_the_paper_trajectory_with_noise(law) -> None:  # type: ignore[no-untyped-def]
    noise = MeasurementNoise(length_std_m=5e-5, rate_std_m_s=1e-3)
    cfg = LoopConfig(duration=10.0, plant="mujoco", controller=law(), noise=noise, seed=1)
    sup = Supervisor(DESIGN)
    ctrl = cfg.controller.build(DESIGN, dt=cfg.dt)  # the loop guards it with sup
    sup.arm()
    r = run_closed_loop(cfg, progress=False, supervisor=sup, controller=ctrl)
    assert [e.reason for e in sup.events] == [Reason.ARMED, Reason.STARTED]
    assert sup.state is S.RUNNING
    assert r.time[-1] == pytest.approx(10.0, abs=2e-3)
