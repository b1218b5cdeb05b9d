"""The safety supervisor: state machine, limits (with teeth), setpoint fuzzing,
watchdogs, e-stop, and physical outcomes on the MuJoCo plant.

Pure state-machine tests drive the supervisor with a test-double measurement
(``safety_support.Rig``); every physical claim (the platform stays inside
its limits, does not drop, stops, nothing moves until re-armed) is checked on
the real MuJoCo plant.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from safety_support import (
    DT,
    CallAt,
    Rig,
    batch_of,
    count_events,
    first_event,
    leg_reference,
    measurement_at,
)
from stewart import paper_design
from stewart.control.base import LegReference
from stewart.errors import InputError, SafetyError
from stewart.kinematics import inverse_kinematics
from stewart.loop import LoopConfig, MeasurementNoise, run_closed_loop
from stewart.rotations import geodesic_angle, matrix_from_euler
from stewart.safety import (
    TRANSITIONS,
    Reason,
    SafetyEvent,
    SafetyLimits,
    SafetyState,
    Supervisor,
    Trigger,
    events_to_json,
    print_fault,
)
from stewart.trajectory import ReferenceSample
from stewart.workspace import WorkspaceLimits, check_pose

S = SafetyState
DESIGN = paper_design()
HOME = DESIGN.home_pose.copy()


# ====================================================================== limits


def test_limits_validate_their_values() -> None:
    with pytest.raises(InputError, match="stale_periods must be in \\(1, 3\\]"):
        SafetyLimits(stale_periods=3.5)
    with pytest.raises(InputError, match="following_error must be finite and > 0"):
        SafetyLimits(following_error=-1e-3)
    with pytest.raises(InputError, match="policy must be 'refuse' or 'clamp'"):
        SafetyLimits(policy="ignore")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="hold_damping .* goes unstable"):
        SafetyLimits(hold_damping=3000.0)
    with pytest.raises(InputError, match="max_overruns must be an integer"):
        SafetyLimits(max_overruns=0)


def test_user_limits_may_only_be_tighter_than_the_design() -> None:
    with pytest.raises(InputError, match="max_leg_speed 0.6 m/s exceeds the design's"):
        Supervisor(DESIGN, SafetyLimits(max_leg_speed=0.6))
    with pytest.raises(InputError, match="max_force 301.0 N exceeds the design's"):
        Supervisor(DESIGN, SafetyLimits(max_force=301.0))
    loose = WorkspaceLimits(stroke=(0.25, 0.48), base_cone=0.4, platform_cone=0.6,
                            min_clearance=0.03)
    with pytest.raises(InputError, match="not inside the design's stroke"):
        Supervisor(DESIGN, SafetyLimits(workspace=loose))


def test_limits_change_only_while_not_moving() -> None:
    rig = Rig(DESIGN).running()
    tighter = SafetyLimits(max_leg_speed=0.3)
    with pytest.raises(SafetyError, match="only change while the platform is not moving"):
        rig.sup.set_limits(tighter)
    assert rig.sup.limits.max_leg_speed is None
    rig.sup.estop()
    with pytest.raises(SafetyError, match="not moving"):
        rig.sup.set_limits(tighter)  # still decelerating
    rig.run_until_rest()
    rig.sup.set_limits(tighter)
    assert rig.sup.limits.max_leg_speed == 0.3
    assert count_events(rig.sup, Reason.LIMITS_CHANGED) == 1
    # limits under which the held pose is invalid are refused
    narrow = WorkspaceLimits.from_design(DESIGN, position_box=((0.01, 0.02), (-0.1, 0.1),
                                                               (0.2, 0.4)))
    with pytest.raises(SafetyError, match="held pose would violate the new limits"):
        rig.sup.set_limits(SafetyLimits(workspace=narrow))
    assert rig.sup.limits.max_leg_speed == 0.3


# ====================================================================== state machine


def _drive(state: SafetyState) -> Rig:
    """A live rig in ``state`` (at rest if stopped)."""
    rig = Rig(DESIGN)
    if state is S.DISARMED:
        return rig
    if state is S.ARMED:
        rig.start()
        return rig
    rig.running()
    if state is S.RUNNING:
        return rig
    for _ in range(30):
        rig.tick(fresh=False)
    assert rig.sup.state is S.HOLD
    if state is S.HOLD:
        return rig
    if state is S.SAFE_STOP:
        for _ in range(520):
            rig.tick(fresh=False)
        assert rig.sup.state is S.SAFE_STOP
    else:
        nan = measurement_at(DESIGN, np.full(6, np.nan), rig.t)
        rig.tick(measure=nan)
        assert rig.sup.state is S.FAULT
    rig.run_until_rest()
    return rig


def _fire(rig: Rig, trigger: Trigger) -> None:
    sup = rig.sup
    if trigger is Trigger.ARM:
        sup.arm()
    elif trigger is Trigger.DISARM:
        sup.disarm()
    elif trigger is Trigger.RESET:
        sup.reset()
    elif trigger in (Trigger.START, Trigger.RESUME):
        rig.tick(fresh=True)
    elif trigger is Trigger.STALE:
        for _ in range(30):
            rig.tick(fresh=False)
    elif trigger is Trigger.HOLD_TIMEOUT:
        for _ in range(510):
            rig.tick(fresh=False)
    elif trigger is Trigger.TRIP:
        # the actuators report 40 N more than was sent (a failing actuator)
        for _ in range(8):
            sent = rig.forces[-1] if rig.forces else np.zeros(6)
            rig.tick(measure=measurement_at(DESIGN, rig.pose, rig.t + DT, forces=sent + 40.0),
                     fresh=False)
    elif trigger is Trigger.FAULT:
        rig.tick(measure=measurement_at(DESIGN, np.full(6, np.nan), rig.t + DT), fresh=False)
    elif trigger is Trigger.ESTOP:
        sup.estop()


@pytest.mark.parametrize(("state", "trigger"), sorted(TRANSITIONS, key=str))
def test_every_transition_of_the_table_happens(state: SafetyState, trigger: Trigger) -> None:
    rig = _drive(state)
    assert rig.sup.state is state
    n = len(rig.sup.events)
    _fire(rig, trigger)
    expected = TRANSITIONS[(state, trigger)]
    assert rig.sup.state is expected
    changes = [e for e in rig.sup.events[n:] if e.is_transition]
    if expected is not state:
        assert changes and changes[0].from_state is state and changes[0].to_state is expected


def test_operator_actions_outside_the_table_are_refused() -> None:
    rig = Rig(DESIGN).running()
    with pytest.raises(SafetyError, match="arm is not allowed in state RUNNING|cannot arm"):
        rig.sup.arm()
    with pytest.raises(SafetyError, match="disarm is not allowed in state RUNNING"):
        rig.sup.disarm()
    with pytest.raises(SafetyError, match="cannot reset while moving"):
        rig.sup.reset()
    fresh = Rig(DESIGN)
    with pytest.raises(SafetyError, match="not ARMED: call arm\\(\\)"):
        fresh.start(arm=False)


def test_trips_while_stopped_are_recorded_once_and_change_nothing() -> None:
    rig = _drive(S.SAFE_STOP)
    n = len(rig.sup.events)
    for _ in range(3):
        _fire(rig, Trigger.TRIP)
    assert rig.sup.state is S.SAFE_STOP
    new = rig.sup.events[n:]
    assert [e.reason for e in new] == [Reason.ACTUATOR_FORCE]
    assert not new[0].is_transition


# ====================================================================== e-stop


@pytest.mark.parametrize("state", list(SafetyState))
def test_estop_from_every_state_holds_and_nothing_restarts(state: SafetyState) -> None:
    rig = _drive(state)
    rig.sup.estop("test e-stop")
    assert rig.sup.state is (S.FAULT if state is S.FAULT else S.SAFE_STOP)
    assert rig.sup.estopped
    assert count_events(rig.sup, Reason.ESTOP) == 1
    with pytest.raises(SafetyError, match="e-stop is latched"):
        rig.sup.arm()
    rig.run_until_rest()
    held = np.array(rig.tick(fresh=False).pose)
    away = leg_reference(DESIGN, held + np.array([0.0, 0.0, 0.004, 0.0, 0.0, 0.0]))

    def still(n: int, ref: LegReference | None = None) -> None:
        for _ in range(n):
            out = rig.tick(ref if ref is not None else away)
            assert np.array_equal(out.pose, held)
            assert np.all(out.rates == 0.0)

    still(50)
    rig.sup.release_estop()
    assert rig.sup.state in (S.SAFE_STOP, S.FAULT)
    still(50)
    rig.sup.reset()
    assert rig.sup.state is S.DISARMED
    still(50)  # reset does not restart motion
    rig.sup.arm()
    assert rig.sup.state is S.ARMED
    still(50)  # armed, but the reference is not continuous with the held pose
    if state is S.DISARMED:  # never started: the fresh reference is a start()
        rig.pose = held
        rig.start(arm=False)
    back = leg_reference(DESIGN, held)
    out = rig.tick(back)
    assert rig.sup.state is S.RUNNING and out is back  # a fresh, continuous reference


def test_estop_on_the_mujoco_plant_stops_and_nothing_moves_until_rearmed() -> None:
    cfg = LoopConfig(duration=4.2, plant="mujoco")
    sup = Supervisor(cfg.design)
    sup.arm()
    from stewart.plants.mujoco import MujocoPlant

    t_e = 3.0
    plant = CallAt(MujocoPlant(cfg.design), [(t_e, sup.estop), (3.5, sup.release_estop),
                                             (3.6, sup.reset), (3.7, sup.arm)])
    r = run_closed_loop(cfg, progress=False, supervisor=sup, plant=plant)
    assert r.diverged_reason is None
    assert sup.state is S.ARMED and not sup.estopped
    assert count_events(sup, Reason.ESTOP) == 1
    stopped = first_event(sup, Reason.STOPPED)
    assert stopped.time == pytest.approx(t_e + sup.limits.stop_time, abs=2 * DT)
    assert check_pose(DESIGN, r.pose).all_valid
    rest = r.time >= t_e + sup.limits.stop_time + 0.1
    speed = np.linalg.norm(r.twist[rest, :3], axis=1)
    assert speed.max() < 5e-3  # at rest within the stop time (+0.1 s settling)
    drift = np.linalg.norm(r.pose[rest, :3] - r.pose[rest][0, :3], axis=1)
    turn = geodesic_angle(matrix_from_euler(r.pose[rest, 3:]),
                          matrix_from_euler(r.pose[rest][0, 3:]))
    assert drift.max() < 2e-4 and turn.max() < math.radians(0.05)
    # the reference kept moving (the paper's trajectory) while nothing else did
    ref_now = LoopConfig().resolved_reference().sample(r.time[rest])
    assert np.ptp(ref_now.pose[:, 3]) > 0.1
    assert np.ptp(r.pose_desired[rest], axis=0).max() == 0.0


@pytest.mark.parametrize("what", ["forces", "gains", "integrators", "time"])
def test_non_finite_values_anywhere_are_a_fault_and_never_reach_the_plant(what: str) -> None:
    rig = Rig(DESIGN, live=False).running()
    bad_state = {"gains": np.ones((6, 3)), "integrators": np.zeros(6)}
    if what == "forces":
        rig.tick(forces=np.array([10, 10, np.nan, 10, 10, 10.0]))
    elif what == "time":
        rig.t = math.nan
        rig.tick(dt=0.0)
    else:
        bad_state[what] = bad_state[what].copy()
        bad_state[what].flat[3] = np.inf
        rig.tick(state=bad_state)
    assert rig.sup.state is S.FAULT
    assert count_events(rig.sup, Reason.NON_FINITE) == 1
    assert np.all(np.isfinite(rig.forces[-1]))  # the hold controller's forces were sent
    for _ in range(5):
        rig.tick(forces=np.full(6, np.nan))
    assert all(np.all(np.isfinite(f)) for f in rig.forces)
    assert count_events(rig.sup, Reason.NON_FINITE) == 1


# ====================================================================== watchdog


@pytest.mark.parametrize("phase", [0, 3, 7, 9])
def test_silent_stream_holds_within_3_periods_and_stops_by_the_timeout(phase: int) -> None:
    rig = Rig(DESIGN).running()
    period = rig.sup.limits.stream_period
    for k in range(40):  # a 100 Hz stream: a fresh sample every 10th tick
        rig.tick(fresh=(k % 10 == 0))
    for _ in range(phase):
        rig.tick(fresh=False)
    rig.tick(fresh=True)
    last = rig.t
    hold_at = stop_at = None
    for _ in range(700):
        rig.tick(fresh=False)
        if hold_at is None and rig.sup.state is S.HOLD:
            hold_at = rig.t
        if stop_at is None and rig.sup.state is S.SAFE_STOP:
            stop_at = rig.t
    assert hold_at is not None and stop_at is not None
    assert hold_at - last <= 3 * period
    assert hold_at - last > 2 * period  # not earlier than the limit either
    assert stop_at - hold_at == pytest.approx(rig.sup.limits.hold_timeout, abs=1.5 * DT)
    assert count_events(rig.sup, Reason.STREAM_STALE) == 1
    assert count_events(rig.sup, Reason.HOLD_TIMEOUT) == 1
    # the stream returns: nothing moves until re-armed
    held = rig.outputs[-1].pose
    for _ in range(50):
        out = rig.tick(fresh=True, ref=leg_reference(DESIGN, held))
        assert np.array_equal(out.pose, held) and rig.sup.state is S.SAFE_STOP


def test_a_short_dropout_resumes_only_with_a_continuous_reference() -> None:
    rig = Rig(DESIGN).running()
    for _ in range(30):
        rig.tick(fresh=False)
    assert rig.sup.state is S.HOLD
    jumped = leg_reference(DESIGN, HOME + np.array([0.0, 0.0, 0.005, 0.0, 0.0, 0.0]))
    for _ in range(20):
        out = rig.tick(jumped, fresh=True)
        assert rig.sup.state is S.HOLD and not np.array_equal(out.pose, jumped.pose)
    back = leg_reference(DESIGN, HOME)
    assert rig.tick(back, fresh=True) is back
    assert rig.sup.state is S.RUNNING
    no_resume = Rig(DESIGN, SafetyLimits(auto_resume=False)).running()
    for _ in range(30):
        no_resume.tick(fresh=False)
    for _ in range(20):
        no_resume.tick(back, fresh=True)
    assert no_resume.sup.state is S.HOLD


def test_a_late_control_tick_is_a_missed_deadline() -> None:
    rig = Rig(DESIGN, live=False).running()
    for _ in range(3):
        rig.tick(dt=1.6 * DT)
    assert rig.sup.state is S.SAFE_STOP
    ev = first_event(rig.sup, Reason.DEADLINE)
    assert ev.values["interval_s"] == pytest.approx(1.6 * DT)
    wall = [0.0]
    timed = Supervisor(DESIGN, SafetyLimits(wall_deadline=2e-3), clock=lambda: wall[0])
    rig2 = Rig(DESIGN, live=False)
    rig2.sup = timed
    rig2.running()
    for _ in range(3):
        wall[0] += 1e-3
        rig2.tick()
    assert timed.state is S.RUNNING
    for _ in range(3):
        wall[0] += 5e-3  # the wall clock says the loop took 5 ms per tick
        rig2.tick()
    assert timed.state is S.SAFE_STOP and count_events(timed, Reason.DEADLINE) == 1


def test_a_live_run_without_a_watchdog_is_refused() -> None:
    sup = Supervisor(DESIGN)
    sup.arm()
    from safety_support import one_sample
    with pytest.raises(SafetyError, match="live reference needs a watchdog"):
        sup.start(0.0, measurement_at(DESIGN, HOME), one_sample(HOME))


def test_malformed_or_misplaced_trajectories_are_refused_before_motion() -> None:
    from stewart.trajectory import ReferenceSample

    sup = Supervisor(DESIGN)
    sup.arm()
    m = measurement_at(DESIGN, HOME)
    bad = ReferenceSample(pose=np.tile(HOME, (5, 1)), twist=np.zeros((4, 6)),
                          twist_dot=np.zeros((5, 6)))
    with pytest.raises(SafetyError, match="of one shape"):
        sup.start(0.0, m, bad)
    away = batch_of(HOME + np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0]), 3)
    with pytest.raises(SafetyError, match=r"sample 0 \(t = 0.000 s\): leg \d desired length "
                                          r"jumps"):
        sup.start(0.0, m, away)  # does not start where the platform is
    hard = replace(batch_of(HOME, 3), twist_dot=np.tile([0, 0, 200.0, 0, 0, 0], (3, 1)))
    with pytest.raises(SafetyError, match="desired acceleration .* exceeds the limit"):
        sup.start(0.0, m, hard)
    assert count_events(sup, Reason.TRAJECTORY_REFUSED) == 3 and sup.state is S.ARMED
    # a trajectory that needs more force than the (user's) limit: the inverse dynamics
    weak = Supervisor(DESIGN, SafetyLimits(max_force=40.0))
    weak.arm()
    heavy = replace(batch_of(HOME, 3), twist_dot=np.tile([0, 0, 30.0, 0, 0, 0], (3, 1)))
    with pytest.raises(SafetyError, match=r"leg \d needs .* N \(inverse dynamics\), beyond "
                                          r"the force limit 40.0 N"):
        weak.start(0.0, m, heavy)
    assert weak.state is S.ARMED


def test_start_screens_the_leg_rows_the_caller_gives_as_it_screens_its_own() -> None:
    """``start(legs=...)`` (what run_closed_loop passes): the same decisions and
    the same kept lengths as computing them, every row screened."""
    from stewart.kinematics import leg_accelerations, leg_rates

    m = measurement_at(DESIGN, HOME)
    n = 50
    t = np.arange(n) * DT
    pose = np.tile(HOME, (n, 1))
    pose[:, 2] += 0.002 * np.sin(2.0 * t)
    twist = np.zeros((n, 6))
    twist[:, 2] = 0.004 * np.cos(2.0 * t)
    twist_dot = np.zeros((n, 6))
    twist_dot[:, 2] = -0.008 * np.sin(2.0 * t)
    batch = ReferenceSample(pose=pose, twist=twist, twist_dot=twist_dot)
    legs = (inverse_kinematics(DESIGN, pose), leg_rates(DESIGN, pose, twist),
            leg_accelerations(DESIGN, pose, twist, twist_dot))
    own, given = Supervisor(DESIGN), Supervisor(DESIGN)
    own.arm()
    given.arm()
    own.start(0.0, m, batch)
    given.start(0.0, m, batch, legs=legs)
    assert own.state is given.state is S.RUNNING
    assert np.array_equal(own._run.batch_lengths, given._run.batch_lengths)
    assert given._run.batch_lengths is not legs[0]  # a copy: what was screened stays
    # lengths that do not match the poses' inverse kinematics: refused at that row
    off = legs[0].copy()
    off[17, 3] += 1e-3
    for bad, match in (((off, legs[1], legs[2]), r"sample 17 \(t = 0.017 s\): leg 3"),
                       ((legs[0][:-1], legs[1], legs[2]), r"must each be numbers of shape"),
                       ((legs[0], legs[1], [[0.0], [0.0, 1.0]]), r"must each be numbers")):
        sup = Supervisor(DESIGN)
        sup.arm()
        with pytest.raises(SafetyError, match=match):
            sup.start(0.0, m, batch, legs=bad)
        assert sup.state is S.ARMED and count_events(sup, Reason.TRAJECTORY_REFUSED) == 1


# ====================================================================== SAFE_STOP


def test_safe_stop_decelerates_along_the_measured_motion_in_the_stop_time() -> None:
    rig = Rig(DESIGN, live=False).running()
    v = np.array([0.05, -0.02, 0.03, 0.0, 0.0, 0.2])  # m/s and rad/s (yaw)
    moving = measurement_at(DESIGN, HOME, rig.t + DT)
    moving = replace(moving, twist=v)
    rig.tick(measure=moving)
    rig.sup.estop()  # the stop starts from the last measured state
    poses = [rig.tick().pose for _ in range(int(rig.sup.limits.stop_time / DT) + 30)]
    P = np.array([HOME] + poses)
    T = rig.sup.limits.stop_time
    n = int(round(T / DT))
    vel = np.diff(P, axis=0) / DT
    assert np.allclose(vel[0], v * (1 - 0.5 / n), atol=1e-9)  # starts at the measured speed
    assert np.all(np.abs(vel[n:]) < 1e-12)  # at rest after exactly the stop time
    travelled = P[-1] - P[0]
    assert np.allclose(travelled, v * T / 2, atol=1e-12)  # linear ramp: distance v0 T / 2
    assert check_pose(DESIGN, P).all_valid


def test_safe_stop_near_the_boundary_is_shortened_to_stay_valid() -> None:
    ws = WorkspaceLimits.from_design(DESIGN, position_box=((-0.1, 0.003), (-0.1, 0.1),
                                                           (0.2, 0.4)))
    rig = Rig(DESIGN, SafetyLimits(workspace=ws), live=False,
              pose=HOME + np.array([0.002, 0, 0, 0, 0, 0])).running()
    moving = replace(measurement_at(DESIGN, rig.pose, rig.t + DT),
                     twist=np.array([0.1, 0, 0, 0, 0, 0]))  # 5 mm to go, 1 mm of room
    rig.tick(measure=moving)
    rig.sup.estop()
    poses = np.array([rig.tick().pose for _ in range(150)])
    assert check_pose(DESIGN, poses, ws).all_valid
    assert poses[-1, 0] == pytest.approx(0.003, abs=2e-5)  # stops at the boundary


# ====================================================================== per-tick screen


def _workspace_for_fuzz() -> WorkspaceLimits:
    # tighter than the design so that walks from home meet every constraint first
    # somewhere (from home, 400 random rays end on each of the eight)
    return WorkspaceLimits.from_design(
        DESIGN, position_box=((-0.035, 0.035), (-0.035, 0.035), (0.25, 0.36)),
        max_tilt=math.radians(25.0), singularity_threshold=0.38, min_clearance=0.042,
        base_cone=math.radians(15.0), platform_cone=math.radians(38.0), stroke=(0.31, 0.41))


def _oracle_ok(L: np.ndarray, Ld: np.ndarray, Ldd: np.ndarray, P: np.ndarray, T: np.ndarray,
               D: np.ndarray, prev_pose: np.ndarray, prev_len: np.ndarray, n: np.ndarray,
               lim: SafetyLimits, ws: WorkspaceLimits) -> np.ndarray:
    """The limits re-implemented independently (vectorised numpy) for N references:
    True where a reference may reach the controller unchanged."""
    with np.errstate(over="ignore", invalid="ignore"):
        return _oracle_ok_inner(L, Ld, Ldd, P, T, D, prev_pose, prev_len, n, lim, ws)


def _oracle_ok_inner(L: np.ndarray, Ld: np.ndarray, Ldd: np.ndarray, P: np.ndarray,
                     T: np.ndarray, D: np.ndarray, prev_pose: np.ndarray, prev_len: np.ndarray,
                     n: np.ndarray, lim: SafetyLimits, ws: WorkspaceLimits) -> np.ndarray:
    finite = np.all(np.isfinite(np.concatenate([L, Ld, Ldd, P, T, D], axis=1)), axis=1)
    ok = finite.copy()
    Pf = np.where(finite[:, None], P, HOME)
    Lf = np.where(finite[:, None], L, inverse_kinematics(DESIGN, HOME))
    lo, hi = ws.stroke
    ok &= np.all((Lf >= lo) & (Lf <= hi), axis=1)
    ok &= np.max(np.abs(inverse_kinematics(DESIGN, Pf) - Lf), axis=1) <= \
        lim.consistency_tolerance
    ok &= np.max(np.abs(Ld), axis=1) <= lim.leg_speed(DESIGN)
    ok &= np.max(np.abs(Ldd), axis=1) <= lim.max_leg_acceleration
    m = np.minimum(n, 3).astype(float)
    ok &= np.max(np.abs(Lf - prev_len), axis=1) <= lim.max_leg_step * m
    ok &= np.linalg.norm(Pf[:, :3] - prev_pose[:, :3], axis=1) <= lim.max_translation_step * m
    ang = geodesic_angle(matrix_from_euler(prev_pose[:, 3:]), matrix_from_euler(Pf[:, 3:]))
    ok &= ang <= lim.max_rotation_step * m
    ok &= check_pose(DESIGN, Pf, ws).valid
    return ok


def _new_running(pose: np.ndarray, lim: SafetyLimits, t: float) -> Supervisor:
    sup = Supervisor(DESIGN, lim)
    sup.arm()
    sup.start(t, measurement_at(DESIGN, pose, t), batch_of(pose))
    return sup


def test_fuzz_1e5_setpoints_nothing_outside_the_limits_reaches_the_controller() -> None:
    """10⁵ setpoints — walks into every limit, bisected points just inside and
    just outside the workspace boundary, jitter, huge values, NaN/±inf, leg
    speeds, accelerations and length inconsistencies around their limits:
    every output is valid, and the supervisor passes a setpoint unchanged (the
    very same object) exactly when the independent oracle says it is valid."""
    rng = np.random.default_rng(20240611)
    ws = _workspace_for_fuzz()
    lim = SafetyLimits(workspace=ws, max_leg_speed=0.4, following_error=1.0,
                       rate_following_error=None,
                       force_tracking_tolerance=1e9)
    N = 100_000
    kinds = ("walk",) * 36 + ("jitter",) * 8 + ("huge",) * 4 + ("speed",) * 4 + \
        ("accel",) * 4 + ("inconsistent",) * 4 + ("edge",) * 6 + ("nonfinite",)
    kind_of = rng.integers(len(kinds), size=N)
    u6 = rng.normal(size=(N, 6))
    scale = rng.uniform(0.2, 1.3, N)
    jit = 10.0 ** rng.uniform(-9, -2, N)
    which = rng.integers(6, size=(N, 2))
    sign = rng.choice([-1.0, 1.0], size=(N, 2))
    mag = rng.uniform(-12, -3, N)
    rates_all = rng.uniform(-0.3, 0.3, (N, 6))
    accs_all = rng.uniform(-50, 50, (N, 6))
    twist_all = rng.normal(0, 0.05, (N, 6))
    tdot_all = rng.normal(0, 0.5, (N, 6))
    rec = {k: np.empty((N, 6)) for k in ("L", "Ld", "Ldd", "P", "T", "D", "prevP", "prevL",
                                         "out")}
    n_since = np.empty(N, dtype=np.int64)
    passed = np.zeros(N, dtype=bool)
    t = 0.0
    acc_pose = HOME.copy()
    acc_len = inverse_kinematics(DESIGN, acc_pose)
    sup = _new_running(acc_pose, lim, t)
    since = 1
    direction = np.zeros(6)
    walk_left = 0
    last_refused: np.ndarray | None = None
    forces = np.full(6, 10.0)
    meas = measurement_at(DESIGN, acc_pose, t, forces=forces)
    for k in range(N):
        kind = kinds[kind_of[k]]
        pose = acc_pose.copy()
        if kind == "walk":
            if walk_left <= 0:
                w = rng.uniform(0, 1)  # share of the step that is rotation
                direction = np.concatenate([u6[k, :3] / np.linalg.norm(u6[k, :3]) * 1e-3 * (1 - w),
                                            u6[k, 3:] / np.linalg.norm(u6[k, 3:]) * 1e-2 * w])
                walk_left = int(rng.integers(50, 400))
            walk_left -= 1
            pose = acc_pose + direction * scale[k]
        elif kind == "jitter":
            pose = acc_pose + u6[k] * jit[k]
        elif kind == "edge" and last_refused is not None:
            # a point within 1e-7 of the segment's length just inside or just outside
            # the workspace between the last accepted pose and the last refused one
            seg = last_refused - acc_pose
            lo_s, hi_s = 0.0, 1.0
            for _ in range(4):
                s_grid = np.linspace(lo_s, hi_s, 33)
                valid = check_pose(DESIGN, acc_pose + s_grid[:, None] * seg, ws).valid
                if valid.all():
                    lo_s = hi_s = 1.0
                    break
                j = int(np.argmax(~valid))
                lo_s, hi_s = float(s_grid[j - 1]), float(s_grid[j])
            pose = acc_pose + (lo_s if sign[k, 0] > 0 else hi_s) * seg
        lengths = inverse_kinematics(DESIGN, pose)
        rates, accs = rates_all[k].copy(), accs_all[k].copy()
        twist, twist_dot = twist_all[k].copy(), tdot_all[k].copy()
        i, j = int(which[k, 0]), int(which[k, 1])
        if kind == "huge":
            [pose, rates, accs, lengths, twist, twist_dot][j][i] = sign[k, 0] * 10.0 ** (
                3 + 297 * (mag[k] + 12) / 9)
        elif kind == "nonfinite":
            [pose, rates, accs, lengths, twist, twist_dot][j][i] = (np.nan, np.inf, -np.inf)[
                j % 3]
        elif kind == "speed":
            rates[i] = sign[k, 0] * lim.leg_speed(DESIGN) * (1 + sign[k, 1] * 10.0 ** mag[k])
        elif kind == "accel":
            accs[i] = sign[k, 0] * lim.max_leg_acceleration * (1 + sign[k, 1] * 10.0 ** mag[k])
        elif kind == "inconsistent":
            lengths[i] += sign[k, 0] * lim.consistency_tolerance * (
                1 + sign[k, 1] * 10.0 ** (mag[k] / 2))
        ref = LegReference(lengths=lengths, rates=rates, accelerations=accs, pose=pose,
                           twist=twist, twist_dot=twist_dot)
        for key, arr in (("L", lengths), ("Ld", rates), ("Ldd", accs), ("P", pose),
                         ("T", twist), ("D", twist_dot), ("prevP", acc_pose),
                         ("prevL", acc_len)):
            rec[key][k] = arr
        n_since[k] = since
        t += DT
        out = sup.filter_reference(t, meas, ref)
        sup.filter_forces(t, meas, forces, {})
        rec["out"][k] = out.pose
        if out is ref:
            passed[k] = True
            acc_pose, acc_len, since = np.array(pose), np.array(lengths), 1
            meas = measurement_at(DESIGN, acc_pose, t, forces=forces)
            continue
        # refused: the output is the last accepted pose, held at rest
        assert np.array_equal(out.pose, acc_pose) and not np.any(out.rates)
        assert not np.any(out.accelerations) and not np.any(out.twist)
        if sup.state is S.FAULT:  # only a non-finite reference is a fault
            assert kind == "nonfinite", kind
            sup = _new_running(acc_pose, lim, t)
            since = 1
        else:
            since += 1
        if kind in ("walk", "jitter", "edge") and np.all(np.isfinite(pose)):
            last_refused = np.array(pose)
    expected = _oracle_ok(rec["L"], rec["Ld"], rec["Ldd"], rec["P"], rec["T"], rec["D"],
                          rec["prevP"], rec["prevL"], n_since, lim, ws)
    wrong = np.flatnonzero(expected != passed)
    assert wrong.size == 0, (f"{wrong.size} decisions differ from the oracle, e.g. "
                             f"{[(int(k), kinds[kind_of[k]], bool(passed[k])) for k in wrong[:5]]}")
    assert np.all(np.isfinite(rec["out"]))
    assert check_pose(DESIGN, rec["out"], ws).all_valid  # nothing outside reached the controller
    refused_poses = rec["P"][~passed & np.all(np.isfinite(rec["P"]), axis=1)]
    refused_reasons = set(np.unique(check_pose(DESIGN, refused_poses, ws).reasons).tolist())
    assert set(ws.active) <= refused_reasons, sorted(set(ws.active) - refused_reasons)
    for kind in set(kinds):  # every kind of setpoint was both passed and refused (or faulted)
        sel = np.array([kinds[i] == kind for i in kind_of])
        assert passed[sel].any() or kind in ("huge", "nonfinite"), kind
        assert (~passed[sel]).any(), kind
    assert 0.2 * N < passed.sum() < 0.8 * N, passed.sum()


def test_clamped_references_are_valid_and_on_the_segment() -> None:
    ws = _workspace_for_fuzz()
    lim = SafetyLimits(workspace=ws, policy="clamp", following_error=1.0,
                       rate_following_error=None)
    rig = Rig(DESIGN, lim, live=False).running()
    rng = np.random.default_rng(3)
    clamped = 0
    for _ in range(3000):
        prev = np.array(rig.outputs[-1].pose)
        target = prev + rng.normal(size=6) * np.array([4e-3, 4e-3, 4e-3, 0.04, 0.04, 0.04])
        ref = leg_reference(DESIGN, target)
        out = rig.tick(ref)
        assert rig.sup.state is S.RUNNING
        assert check_pose(DESIGN, out.pose, ws).all_valid
        ok = rig.sup.check_reference(out, leg_reference(DESIGN, prev))
        assert ok.ok, ok.message
        if out is not ref:
            clamped += 1
            d_out, d_req = out.pose - prev, target - prev
            s = float(d_out @ d_req / (d_req @ d_req))
            assert -1e-12 <= s < 1.0
            assert np.allclose(d_out, s * d_req, atol=1e-12)  # on the segment towards it
        rig.pose = np.array(out.pose)
    assert clamped > 300
    assert count_events(rig.sup, Reason.REFERENCE_CLAMPED) == 1  # logged once, counted
    assert rig.sup.counters["refused_ticks"] == clamped


# ====================================================================== teeth


def _boundary(name: str, ws: WorkspaceLimits, direction: np.ndarray,
              eta: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Poses just inside and just outside constraint ``name`` along ``direction``."""
    def margin(s: float) -> float:
        return float(check_pose(DESIGN, HOME + s * direction, ws).margins[name])
    lo, hi = 0.0, 1.0
    assert margin(lo) > 0 > margin(hi), (name, margin(lo), margin(hi))
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(mid) > 0 else (lo, mid)
    p_in, p_out = HOME + (lo - eta) * direction, HOME + (hi + eta) * direction
    chk_in = check_pose(DESIGN, p_in, ws)
    assert chk_in.all_valid, chk_in.reason()
    assert str(check_pose(DESIGN, p_out, ws).reasons) == name
    return p_in, p_out


_EPS = 1e-6  # how much each limit is weakened

_WS_CASES = {
    # constraint: (tight user limits, direction from home, weakened limits)
    "stroke_max": ({"stroke": (0.26, 0.42)}, [0, 0, 0.2, 0, 0, 0],
                   {"stroke": (0.26, 0.42 + _EPS)}),
    "stroke_min": ({"stroke": (0.35, 0.48)}, [0, 0, -0.2, 0, 0, 0],
                   {"stroke": (0.35 - _EPS, 0.48)}),
    "base_cone": ({"base_cone": math.radians(6)}, [0.2, 0.05, 0, 0, 0, 0],
                  {"base_cone": math.radians(6) + _EPS}),
    "platform_cone": ({"platform_cone": math.radians(36)}, [0, 0, 0, 0.9, 0, 0],
                      {"platform_cone": math.radians(36) + _EPS}),
    "clearance": ({"min_clearance": 0.042}, [0, 0, 0, -0.99, 0, 0],
                  {"min_clearance": 0.042 - _EPS}),
    "singularity": ({"singularity_threshold": 0.40}, [0, 0, 0, 0, 0, -1.2],
                    {"singularity_threshold": 0.40 - _EPS}),
    "position_box": ({"position_box": ((-0.1, 0.1), (-0.1, 0.02), (0.2, 0.4))},
                     [0, 0.2, 0, 0, 0, 0],
                     {"position_box": ((-0.1, 0.1), (-0.1, 0.02 + _EPS), (0.2, 0.4))}),
    "tilt": ({"max_tilt": math.radians(10)}, [0, 0, 0, 0, 0.6, 0],
             {"max_tilt": math.radians(10) + _EPS}),
}


@pytest.mark.parametrize("name", sorted(_WS_CASES))
def test_each_workspace_limit_has_teeth(name: str) -> None:
    tight_kw, direction, loose_kw = _WS_CASES[name]
    tight = WorkspaceLimits.from_design(DESIGN, **tight_kw)
    loose = WorkspaceLimits.from_design(DESIGN, **loose_kw)
    p_in, p_out = _boundary(name, tight, np.asarray(direction, dtype=float))
    ref_in, ref_out = leg_reference(DESIGN, p_in), leg_reference(DESIGN, p_out)
    for ws, passes in ((tight, False), (loose, True)):
        rig = Rig(DESIGN, SafetyLimits(workspace=ws), live=False, pose=p_in).running()
        assert rig.tick(ref_in) is ref_in  # just inside: passes bit-identically
        out = rig.tick(ref_out)
        assert (out is ref_out) is passes, (name, ws)
        if not passes:
            assert np.array_equal(out.pose, p_in)
            ev = first_event(rig.sup, Reason.REFERENCE_REFUSED)
            # the stroke is already a per-tick check; the rest need the full check
            assert ev.values["check"] in (f"workspace:{name}", name)


def _rest(pose: np.ndarray) -> LegReference:
    return leg_reference(DESIGN, pose)


def _with(ref: LegReference, **arrays: np.ndarray) -> LegReference:
    return replace(ref, **arrays)


def _tick_case(name: str, lim: SafetyLimits, weak: SafetyLimits) -> None:
    """A reference just beyond limit ``name`` is refused; with the limit weakened
    by ε it passes (bit-identically)."""
    base = HOME.copy()
    ref0 = _rest(base)
    g = 1.0 + 1e-9  # just beyond the limit
    if name == "speed":
        r = ref0.rates.copy()
        r[2] = lim.leg_speed(DESIGN) * g
        probe = _with(ref0, rates=r)
    elif name == "acceleration":
        a = ref0.accelerations.copy()
        a[4] = -lim.max_leg_acceleration * g
        probe = _with(ref0, accelerations=a)
    elif name == "inconsistent":
        ln = ref0.lengths.copy()
        ln[1] += lim.consistency_tolerance * (1 + 1e-3)
        probe = _with(ref0, lengths=ln)
    elif name == "leg_step":
        # move along x until the largest leg-length change is exactly the step (bisection)
        lo, hi = 0.0, 0.01
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            d = np.max(np.abs(inverse_kinematics(DESIGN, base + [mid, 0, 0, 0, 0, 0])
                              - ref0.lengths))
            lo, hi = (mid, hi) if d <= lim.max_leg_step else (lo, mid)
        probe = _rest(base + [hi * g, 0, 0, 0, 0, 0])
    elif name == "translation_step":
        probe = _rest(base + np.array([0.6, 0.8, 0.0, 0, 0, 0]) * lim.max_translation_step * g)
    elif name == "rotation_step":
        probe = _rest(base + np.array([0, 0, 0, 0, 0, lim.max_rotation_step * g]))
    else:
        raise AssertionError(name)
    for limits, passes in ((lim, False), (weak, True)):
        rig = Rig(DESIGN, limits, live=False).running()
        out = rig.tick(probe)
        assert (out is probe) is passes, (name, limits)
        if not passes:
            assert first_event(rig.sup, Reason.REFERENCE_REFUSED).values["check"] == name


_BIG = {"max_leg_step": 0.01, "max_translation_step": 0.01, "max_rotation_step": 0.1}
_TICK_CASES = {
    "speed": ({"max_leg_speed": 0.4}, {"max_leg_speed": 0.4 * (1 + _EPS)}),
    "acceleration": ({"max_leg_acceleration": 80.0},
                     {"max_leg_acceleration": 80.0 * (1 + _EPS)}),
    "inconsistent": ({"consistency_tolerance": 1e-6},
                     {"consistency_tolerance": 1e-6 * 1.01}),
    "leg_step": ({**_BIG, "max_leg_step": 1e-3}, {**_BIG, "max_leg_step": 1e-3 * (1 + _EPS)}),
    "translation_step": ({**_BIG, "max_translation_step": 1e-3},
                         {**_BIG, "max_translation_step": 1e-3 * (1 + _EPS)}),
    "rotation_step": ({**_BIG, "max_rotation_step": 0.01},
                      {**_BIG, "max_rotation_step": 0.01 * (1 + _EPS)}),
}


@pytest.mark.parametrize("name", sorted(_TICK_CASES))
def test_each_per_tick_limit_has_teeth(name: str) -> None:
    tight, weak = _TICK_CASES[name]
    _tick_case(name, SafetyLimits(**tight), SafetyLimits(**weak))


def _force_limit(lim: SafetyLimits) -> tuple[bool, bool]:
    rig = Rig(DESIGN, lim, live=False).running()
    F = np.full(6, 10.0)
    F[3] = 200.0 * (1 + 1e-9)
    clipped = False
    for _ in range(int(round(SafetyLimits().force_saturation_time / DT)) + 1):
        m = measurement_at(DESIGN, HOME, rig.t + DT, forces=rig.forces[-1])
        rig.tick(measure=m, forces=F)
        clipped |= bool(rig.forces[-1][3] < F[3]) and rig.sup.state is S.RUNNING
    return rig.sup.state is S.SAFE_STOP, clipped


def _gain_limit(lim: SafetyLimits) -> bool:
    rig = Rig(DESIGN, lim, live=False).running()
    gains = np.zeros((6, 3))
    gains[5] = np.array([3.0, 4.0, 0.0]) / 5.0 * 10.0 * (1 + 1e-9)
    rig.tick(state={"gains": gains, "integrators": np.zeros(6)})
    return rig.sup.state is S.SAFE_STOP


def _following(lim: SafetyLimits, ticks: int, level: float) -> bool:
    rig = Rig(DESIGN, lim, live=False).running()
    for _ in range(ticks):
        ln = inverse_kinematics(DESIGN, HOME)
        ln[0] += level
        rig.tick(measure=measurement_at(DESIGN, HOME, rig.t + DT, lengths=ln,
                                        forces=rig.forces[-1]))
    return rig.sup.state is S.SAFE_STOP


def _tracking(lim: SafetyLimits) -> bool:
    rig = Rig(DESIGN, lim, live=False).running()
    for _ in range(7):
        sent = rig.forces[-1]
        applied = sent.copy()
        applied[2] -= (3.0 + 0.1 * abs(sent[2])) * (1 + 1e-6)
        rig.tick(measure=measurement_at(DESIGN, HOME, rig.t + DT, forces=applied))
    return rig.sup.state is S.SAFE_STOP


def _stale(lim: SafetyLimits, silent_ticks: int) -> bool:
    rig = Rig(DESIGN, lim).running()
    for _ in range(silent_ticks):
        rig.tick(fresh=False)
    return rig.sup.state is S.HOLD


def _hold_timeout(lim: SafetyLimits, ticks: int) -> bool:
    rig = Rig(DESIGN, lim).running()
    while rig.sup.state is not S.HOLD:
        rig.tick(fresh=False)
    for _ in range(ticks):  # held for ticks × 1 ms
        rig.tick(fresh=False)
    return rig.sup.state is S.SAFE_STOP


def _deadline(lim: SafetyLimits) -> bool:
    rig = Rig(DESIGN, lim, live=False).running()
    for _ in range(3):
        rig.tick(dt=1.5 * DT * (1 + 1e-6))
    return rig.sup.state is S.SAFE_STOP


_MONITOR_CASES = {
    "force": lambda w: _force_limit(SafetyLimits(max_force=200.0 * (1 + 1e-6 * w)))[0],
    "force_clip": lambda w: _force_limit(SafetyLimits(max_force=200.0 * (1 + 1e-6 * w)))[1],
    "gain_norm": lambda w: _gain_limit(SafetyLimits(max_gain_norm=10.0 * (1 + 1e-6 * w))),
    "following_error": lambda w: _following(SafetyLimits(following_error=8e-3 * (1 + _EPS * w)),
                                            7, 8e-3 * (1 + 1e-9)),
    "following_time": lambda w: _following(SafetyLimits(following_time=5e-3 + w * 1e-3),
                                           6, 9e-3),
    "force_tracking": lambda w: _tracking(SafetyLimits(force_tracking_tolerance=3.0
                                                       * (1 + 1e-3 * w))),
    # silence of 26 ms against 25.5 ms (acts) and 26.5 ms (weakened by 1 ms)
    "stale_periods": lambda w: _stale(SafetyLimits(stale_periods=2.55 + 0.1 * w), 26),
    # held 501 ms against 500.5 ms and 501.5 ms
    "hold_timeout": lambda w: _hold_timeout(SafetyLimits(hold_timeout=0.5005 + 1e-3 * w),
                                            501),
    "deadline": lambda w: _deadline(SafetyLimits(deadline_periods=1.5 * (1 + 1e-3 * w))),
}


@pytest.mark.parametrize("name", sorted(_MONITOR_CASES))
def test_each_monitor_has_teeth(name: str) -> None:
    """Just beyond the limit the monitor acts; weakened by a small ε it does not."""
    case = _MONITOR_CASES[name]
    assert case(0) is True
    assert case(1) is False


# ====================================================================== event log


def test_events_are_recorded_once_and_serialise() -> None:
    printed: list[SafetyEvent] = []
    rig = Rig(DESIGN)
    rig.sup.on_event = printed.append
    rig.running()
    spike = leg_reference(DESIGN, HOME + np.array([0, 0, 0.02, 0, 0, 0]))
    for _ in range(2):  # two refusal episodes, 5 ticks each
        for _ in range(5):
            rig.tick(spike)
        rig.tick()
    assert count_events(rig.sup, Reason.REFERENCE_REFUSED) == 1
    assert rig.sup.counters["refused_ticks"] == 10
    for _ in range(40):
        rig.tick(fresh=False)
    assert count_events(rig.sup, Reason.STREAM_STALE) == 1
    assert printed == rig.sup.events
    d = rig.sup.events[-1].to_dict()
    assert d["from_state"] == "RUNNING" and d["to_state"] == "HOLD"
    assert d["reason"] == "stream-stale" and d["values"]["silence_s"] > 0.025
    text = json.dumps([e.to_dict() for e in rig.sup.events])
    assert "NaN" not in text and "Infinity" not in text


def test_events_to_json_writes_the_log(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    rig = Rig(DESIGN).running()
    rig.sup.estop("operator pressed stop")
    print_fault(rig.sup.events[-1])
    assert "e-stop: operator pressed stop" in capsys.readouterr().err
    path = rig.sup.events_to_json(tmp_path / "events.json")
    back = json.loads(path.read_text())
    assert [e["reason"] for e in back] == [e.reason.value for e in rig.sup.events]
    path2 = events_to_json([e.to_dict() for e in rig.sup.events], tmp_path / "e2.json")
    assert json.loads(path2.read_text()) == back


# ====================================================================== closed loop


def test_the_paper_experiment_passes_the_supervisor_untouched() -> None:
    """No false alarm on the default experiment: every reference reaches the
    controller bit-identically and no fault is recorded."""
    cfg = LoopConfig(duration=10.0, plant="mujoco")
    ctrl = cfg.controller.build(cfg.design, dt=cfg.dt)
    sup = Supervisor(cfg.design, controller=ctrl)
    sup.arm()
    r = run_closed_loop(cfg, progress=False, supervisor=sup, controller=ctrl)
    assert r.diverged_reason is None and sup.state is S.RUNNING
    assert [e.reason for e in sup.events] == [Reason.ARMED, Reason.STARTED]
    ref = cfg.resolved_reference().sample(r.time)
    assert np.array_equal(r.pose_desired, ref.pose)
    assert [e["reason"] for e in r.events] == ["armed", "started"]


def test_the_bare_adaptive_law_under_noise_is_stopped_before_it_leaves_the_workspace() -> None:
    """A long noisy run of the bare law (docs/derivations_control.md: its gains drift under noise)
    leaves the workspace without the supervisor; with it, it is stopped first."""
    noise = MeasurementNoise(length_std_m=5e-5, rate_std_m_s=1.5e-3)
    cfg = LoopConfig(duration=26.0, plant="mujoco", noise=noise, seed=1)
    free = run_closed_loop(cfg, progress=False)
    valid = check_pose(DESIGN, free.pose).valid
    assert not valid.all()  # the hazard is real
    t_out = float(free.time[np.argmax(~valid)])
    ctrl = cfg.controller.build(cfg.design, dt=cfg.dt)
    sup = Supervisor(cfg.design, controller=ctrl)
    sup.arm()
    r = run_closed_loop(cfg, progress=False, supervisor=sup, controller=ctrl)
    trips = [e for e in sup.events if e.reason in (Reason.GAIN_LIMIT, Reason.FORCE_LIMIT)]
    assert len(trips) == 1 and trips[0].to_state is S.SAFE_STOP
    assert trips[0].time < t_out
    assert check_pose(DESIGN, r.pose).all_valid  # never left the workspace
    after = r.time > trips[0].time + 0.3
    assert np.linalg.norm(r.twist[after, :3], axis=1).max() < 5e-3  # held at rest


def test_rate_following_limits_are_validated() -> None:
    with pytest.raises(InputError, match="rate_following_error must be finite and > 0"):
        SafetyLimits(rate_following_error=-0.01)
    with pytest.raises(InputError, match=r"rate_following_time must be finite and > 0 \[s\]"):
        SafetyLimits(rate_following_time=0.0)
    assert SafetyLimits(rate_following_error=None).rate_following_error is None


def test_a_lost_operator_page_holds_without_auto_resume_until_control_is_back() -> None:
    """Supervisor.hold (the live view's lost page, docs/operator-view.md): RUNNING →
    HOLD at the last valid pose; a fresh, continuous stream does not resume it
    until resume_control; not running: nothing to hold."""
    rig = Rig(DESIGN).running()
    for _ in range(5):
        rig.tick()
    assert rig.sup.hold("the page holding control is lost") is True
    ev = first_event(rig.sup, Reason.CONTROL_LOST)
    assert (ev.from_state, ev.to_state) == (S.RUNNING, S.HOLD) and ev.is_fault
    back = leg_reference(DESIGN, HOME)
    for _ in range(100):  # 0.1 s of fresh, continuous samples: still held
        out = rig.tick(back, fresh=True)
        assert rig.sup.state is S.HOLD and out is not back
    rig.sup.resume_control("control taken again")
    assert count_events(rig.sup, Reason.CONTROL_RESUMED) == 1
    assert rig.tick(back, fresh=True) is back and rig.sup.state is S.RUNNING
    # held too long: the hold timeout stops the platform as for a silent stream
    assert rig.sup.hold("lost again") is True
    for _ in range(int(rig.sup.limits.hold_timeout / DT) + 5):
        rig.tick(back, fresh=True)
    assert rig.sup.state is S.SAFE_STOP
    assert rig.sup.hold("not running") is False
