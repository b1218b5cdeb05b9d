"""The supervisor's fused RUNNING passes (stewart.safety.fused) decide exactly as
its general path, and a pass that does not pass changes nothing; the one
persistence timer and the deadline rule they share (stewart.safety.tickstate).

The general path is the reference here: with the fast paths switched off
every tick goes through it, and the same runs must give the same arrays and
the same events, bit for bit, whether nothing trips or a monitor trips."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from stewart.experiments import supervised_run
from stewart.loop import LoopConfig
from stewart.safety import SafetyLimits, Supervisor
from stewart.safety import tickstate as ts
from stewart.safety.fused import PASSED, running_reference
from stewart.safety.ticks import ForcePath, ReferencePath
from stewart.safety.tickstate import TickState, deadline_step, timer_step

_RESULT_ARRAYS = ("time", "pose", "pose_desired", "leg_lengths", "leg_lengths_desired",
                  "leg_rates", "leg_rates_desired", "forces_commanded", "forces_applied")

#: Runs that pass untouched, and runs in which each timed monitor trips.
_CASES: dict[str, dict[str, Any]] = {
    "untouched": {},
    "following-error": {"following_error": 2e-4, "following_time": 5e-3},
    "rate-following-error": {"rate_following_error": 1e-3, "rate_following_time": 5e-3},
    "force-limit": {"max_force": 36.6, "force_saturation_time": 1e-4,
                    "rate_following_error": None, "following_error": 0.05},
    "deadline-overrun": {"loop_period": 5e-4},
}


def _run(case: str, fast: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[Any, Supervisor]:
    cfg = LoopConfig(duration=0.4, ramp_time=0.1)
    with monkeypatch.context() as mp:
        if not fast:
            mp.setattr(ReferencePath, "fast", lambda self, *a: None)
            mp.setattr(ForcePath, "fast", lambda self, *a: None)
        kwargs = {"loop_period": cfg.dt, **_CASES[case]}
        sup = Supervisor(cfg.design, SafetyLimits(**kwargs))
        result, sup = supervised_run(replace(cfg), supervisor=sup)
    return result, sup


@pytest.mark.parametrize("case", list(_CASES))
def test_the_fused_passes_decide_as_the_general_path(case: str,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    fast, sup_fast = _run(case, True, monkeypatch)
    slow, sup_slow = _run(case, False, monkeypatch)
    if case != "untouched":  # the case exercises its monitor
        assert any(ev.reason.value == case for ev in sup_fast.events), \
            [ev.reason.value for ev in sup_fast.events]
    assert [ev.to_dict() for ev in sup_fast.events] == [ev.to_dict() for ev in sup_slow.events]
    assert sup_fast.state is sup_slow.state
    for name in _RESULT_ARRAYS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    for key, arr in fast.controller_state.items():
        np.testing.assert_array_equal(arr, slow.controller_state[key], err_msg=key)


def _fused_args(st: TickState, t: float, meas_lengths: np.ndarray,
                ref_lengths: np.ndarray) -> tuple[Any, ...]:
    z = np.zeros(6)
    pose = np.zeros(6)
    return (st.v, t, t - 1e-3, 1, math.nan, 0.0, meas_lengths, z, pose, z, z, ref_lengths,
            z, z, pose, z, z, pose, ref_lengths, np.zeros((0, 6)), 0)


def test_a_fused_pass_that_trips_changes_nothing() -> None:
    """The following monitor trips inside the pass: the timers, the deadline's
    counters and the checked pose stay as they were, and the pass says no."""
    st = TickState()
    v = st.v
    # the monitors' parameters: a 1 mm following limit held for 2 ms, 1 ms ticks
    v[ts.FOLLOW_LIMIT], v[ts.FOLLOW_TIME], v[ts.TAU], v[ts.RATE_LIMIT] = 1e-3, 2e-3, 0.0, math.nan
    v[ts.PERIOD], v[ts.DEADLINE_PERIODS], v[ts.MAX_OVERRUNS] = 1e-3, 1.5, 3
    # the screen passes anything finite here (no stroke, step or consistency limit)
    v[ts.PAR:ts.PAR + 2] = (-math.inf, math.inf)
    v[ts.PAR + 2:ts.PAR + 8] = math.inf
    ref = np.full(6, 0.5)
    off = ref + 5e-3  # 5 mm following error on every leg
    v[ts.T_FOLLOW] = 0.010  # held since 10 ms
    v[ts.OVERRUNS] = 1.0
    before = v[ts.MUT:ts.MUT_END].copy()
    assert running_reference(*_fused_args(st, 0.0125, off, ref)) == 1
    np.testing.assert_array_equal(v[ts.MUT:ts.MUT_END], before)
    # the same tick, with the condition not held long enough yet, passes and
    # keeps its onset; the tick interval was in time, so the overruns reset
    v[ts.T_FOLLOW] = 0.0115
    assert running_reference(*_fused_args(st, 0.0125, off, ref)) == PASSED
    assert v[ts.T_FOLLOW] == 0.0115 and v[ts.OVERRUNS] == 0.0
    # no error: the timer clears
    assert running_reference(*_fused_args(st, 0.0135, ref, ref)) == PASSED
    assert math.isnan(v[ts.T_FOLLOW])


def test_timer_step_is_the_one_persistence_rule() -> None:
    v = TickState().v
    slot = ts.T_SATURATION
    assert not timer_step(v, slot, 1.0, True, 0.003, False)  # not timed while inactive
    assert math.isnan(v[slot])
    assert not timer_step(v, slot, 1.000, True, 0.003, True)
    assert v[slot] == 1.0  # the onset: the first active tick it holds
    assert not timer_step(v, slot, 1.002, True, 0.003, True)
    assert timer_step(v, slot, 1.003 - 5e-13, True, 0.003, True)  # within 1e-12 s
    assert not timer_step(v, slot, 1.004, False, 0.003, True)
    assert math.isnan(v[slot])  # cleared at the first tick it does not hold
    assert timer_step(v, slot, 2.0, True, 0.0, True)  # duration 0: at once


def test_deadline_step_counts_overruns_and_names_each_limit() -> None:
    v = TickState().v
    v[ts.PERIOD], v[ts.DEADLINE_PERIODS], v[ts.MAX_OVERRUNS] = 1e-3, 1.5, 3
    assert deadline_step(v, 0.0, math.nan, True, math.nan) == 0  # first tick
    assert deadline_step(v, 0.002, 0.0, True, math.nan) == 0 and v[ts.OVERRUNS] == 1
    assert deadline_step(v, 0.003, 0.002, True, math.nan) == 0 and v[ts.OVERRUNS] == 0
    assert deadline_step(v, 0.005, 0.003, False, math.nan) == 0  # not running: not timed
    for k in range(1, 3):
        assert deadline_step(v, 0.003 + 2e-3 * k, 0.001 + 2e-3 * k, True, math.nan) == 0
    assert deadline_step(v, 0.009, 0.007, True, math.nan) == ts.DEADLINE_INTERVAL
    assert deadline_step(v, 0.0095, 0.0060, True, math.nan) & ts.DEADLINE_INTERVAL  # > 3 T
    assert deadline_step(v, 0.001, 0.002, True, math.nan) == ts.DEADLINE_BACKWARDS
    # the wall clock: anchored at the first tick, late once, then slow ticks
    v[ts.MAX_LATENESS], v[ts.WALL_DEADLINE] = 0.1, 0.02
    v[ts.OVERRUNS] = 0.0
    assert deadline_step(v, 0.0, math.nan, True, 10.0) == 0 and v[ts.ANCHOR] == 10.0
    # 0.2 s later: 199 ms late (told once) and the first slow tick (> 20 ms)
    assert deadline_step(v, 0.001, 0.0, True, 10.2) == ts.DEADLINE_LATENESS
    assert v[ts.DOUT + 1] == pytest.approx(0.199) and v[ts.WALL_OVERRUNS] == 1
    assert deadline_step(v, 0.002, 0.001, True, 10.23) == 0  # the second slow tick
    assert deadline_step(v, 0.003, 0.002, True, 10.26) == ts.DEADLINE_WALL  # the third
    assert v[ts.DOUT + 2] == pytest.approx(0.03)
    assert deadline_step(v, 0.004, 0.003, True, 10.261) == 0 and v[ts.WALL_OVERRUNS] == 0


# ---------------------------------------------------------------- what the batch proves

def _moving_rows(n: int, step: float) -> tuple[Any, np.ndarray, np.ndarray]:
    """The paper design and a validated-looking trajectory: poses moving along
    x by ``step`` [m] per 1 ms tick, and their leg lengths [m]."""
    from stewart.design import paper_design
    from stewart.kinematics import inverse_kinematics

    design = paper_design()
    P = np.tile(np.asarray(design.home_pose, dtype=np.float64), (n, 1))
    P[:, 0] += step * np.arange(n)
    return design, P, inverse_kinematics(design, P)


def _lengths(design: Any, pose: np.ndarray) -> np.ndarray:
    from stewart.kinematics import inverse_kinematics

    return inverse_kinematics(design, pose)


def _screen_state(design: Any) -> TickState:
    """A tick state with the default limits' screen (real joints and steps)
    and monitors that pass anything (no following or deadline trip)."""
    from stewart.safety.monitors import ReferenceScreen
    from stewart.workspace import WorkspaceLimits

    st = TickState()
    ReferenceScreen(design, SafetyLimits(loop_period=1e-3), WorkspaceLimits.from_design(design),
                    st)
    v = st.v
    v[ts.FOLLOW_LIMIT], v[ts.FOLLOW_TIME], v[ts.TAU], v[ts.RATE_LIMIT] = 1.0, 1.0, 0.0, math.nan
    v[ts.PERIOD], v[ts.DEADLINE_PERIODS], v[ts.MAX_OVERRUNS] = 1e-3, 1.5, 3
    return st


def _tick(st: TickState, k: int, pose: np.ndarray, lengths: np.ndarray,
          last_pose: np.ndarray, last_lengths: np.ndarray, P: np.ndarray,
          proof: np.ndarray, since_ok: int = 1) -> int:
    """One fused reference pass at tick ``k`` (the measurement on the reference)."""
    from stewart.safety.fused import running_batch_reference

    z = np.zeros(6)
    t = k * 1e-3
    return running_batch_reference(st.v, t, t - 1e-3, since_ok, math.nan, 0.0, lengths, z,
                                   pose, z, z, lengths, z, z, pose, z, z, last_pose,
                                   last_lengths, P, proof, 0)


def test_the_batch_proof_covers_only_the_rows_it_validated() -> None:
    """The fused pass skips the pose-only checks (consistency, translation and
    rotation steps) only for the validated row k after row k − 1 with the
    lengths the validation kept; any other reference gets every check."""
    design, P, L = _moving_rows(6, 0.5e-3)
    st = _screen_state(design)
    k = 3
    # the validated row after the validated row: passes (with and without the proof)
    assert _tick(st, k, P[k], L[k], P[k - 1], L[k - 1], P, L) == PASSED
    assert _tick(st, k, P[k], L[k], P[k - 1], L[k - 1], P, np.zeros((0, 6))) == PASSED
    # the validated pose with lengths the validation did not see: inconsistent
    bad = L[k].copy()
    bad[2] += 1e-3
    assert _tick(st, k, P[k], bad, P[k - 1], L[k - 1], P, L) == 1
    # the validated row after a pose that is not row k − 1 (0.6 mm behind it):
    # the step from there, 1.1 mm, is beyond the 1 mm limit
    behind = P[k - 1].copy()
    behind[0] -= 0.6e-3
    assert _tick(st, k, P[k], L[k], behind, _lengths(design, behind), P, L) == 1
    # no kept lengths (a live or unvalidated reference): the corrupt lengths trip
    assert _tick(st, k, P[k], bad, P[k - 1], L[k - 1], P, np.zeros((0, 6))) == 1
    assert _tick(st, k, P[k], bad, P[k - 1], L[k - 1], np.zeros((0, 6)),
                 np.zeros((0, 6))) == 1
    # kept lengths of another trajectory (another row count): nothing is proven
    assert _tick(st, k, P[k], bad, P[k - 1], L[k - 1], P, L[:-1]) == 1
    # row 0 has no validated row before it
    bad0 = L[0].copy()
    bad0[1] -= 1e-3
    assert _tick(st, 0, P[0], bad0, P[0], L[0], P, L) == 1


def test_the_skip_is_taken_on_a_proven_row() -> None:
    """The mechanism the test above guards: on a proven row the consistency
    check is not recomputed, so kept lengths that were never checked against
    the poses (here: corrupted on purpose) would be believed — which is why
    only the validator's own lengths are kept (Supervisor.start) and why any
    limits change drops them."""
    design, P, L = _moving_rows(6, 0.5e-3)
    st = _screen_state(design)
    k = 3
    lie = L.copy()
    lie[k, 2] += 1e-4  # within the 1 mm leg step, far beyond the 1 µm consistency tolerance
    assert _tick(st, k, P[k], lie[k], P[k - 1], lie[k - 1], P, lie) == PASSED
    # with two ticks' steps allowed (a refused tick before) nothing is skipped
    assert _tick(st, k, P[k], lie[k], P[k - 1], lie[k - 1], P, lie, since_ok=2) == 1


def _refused(sup: Supervisor) -> str:
    """The check named by the last REFERENCE_REFUSED event."""
    refused = [ev for ev in sup.events if ev.reason.value == "reference-refused"]
    assert refused, [ev.reason.value for ev in sup.events]
    return str(refused[-1].values["check"])


def test_a_supervised_trajectory_still_refuses_what_the_batch_did_not_prove() -> None:
    """Through the public hooks, on a started (validated) trajectory: a tick
    reference with the validated pose but corrupt lengths, and one with a
    pose off the trajectory outside the workspace, are refused; so is a live
    reference's bad pose (nothing is proven for it)."""
    from safety_support import leg_reference, measurement_at, one_sample
    from stewart.safety import SafetyState
    from stewart.trajectory import ReferenceSample
    from stewart.workspace import WorkspaceLimits

    design, P, _ = _moving_rows(50, 0.5e-3)
    T = np.zeros_like(P)
    T[:, 0] = 0.5  # [m/s]: 0.5 mm per 1 ms tick
    home = np.asarray(design.home_pose, dtype=np.float64)
    # y within ±0.5 mm of home: the trajectory (along x) is inside
    box = ((-1.0, 1.0), (home[1] - 5e-4, home[1] + 5e-4), (-1.0, 1.0))
    limits = SafetyLimits(loop_period=1e-3,
                          workspace=WorkspaceLimits.from_design(design, position_box=box))

    def started(k_end: int) -> Supervisor:
        sup = Supervisor(design, limits)
        sup.arm()
        sup.start(0.0, measurement_at(design, home),
                  ReferenceSample(pose=P, twist=T, twist_dot=np.zeros_like(P)))
        for k in range(k_end):
            ref = leg_reference(design, P[k], T[k])
            m = measurement_at(design, P[k], k * 1e-3)
            assert sup.filter_reference(k * 1e-3, m, ref) is ref
            sup.filter_forces(k * 1e-3, m, np.zeros(6), {})
        assert sup.state is SafetyState.RUNNING
        return sup

    m10 = measurement_at(design, P[10], 10e-3)
    sup = started(10)
    ref = leg_reference(design, P[10], T[10])
    # 0.1 mm: within the leg step, so only the consistency check can catch it
    corrupt = replace(ref, lengths=ref.lengths + np.array([0, 0, 1e-4, 0, 0, 0]))
    assert sup.filter_reference(10e-3, m10, corrupt) is not corrupt
    assert _refused(sup) == "inconsistent"

    sup = started(10)
    off = P[10].copy()
    off[1] += 0.8e-3  # within every step limit, outside the box
    bad = leg_reference(design, off, T[10])
    assert sup.filter_reference(10e-3, m10, bad) is not bad
    assert _refused(sup).startswith("workspace:")

    # a live reference creeping out of the box, 0.4 mm per tick
    live_t = [0.0]
    sup = Supervisor(design, limits, stream=lambda: live_t[0])
    sup.arm()
    sup.start(0.0, measurement_at(design, home), one_sample(home))
    pose = home.copy()
    outs = []
    for k in range(1, 6):
        live_t[0] = k * 1e-3
        pose[1] = home[1] + 0.4e-3 * max(k - 2, 0)
        ref = leg_reference(design, pose)
        m = measurement_at(design, home, k * 1e-3)
        outs.append(sup.filter_reference(k * 1e-3, m, ref) is ref)
        sup.filter_forces(k * 1e-3, m, np.zeros(6), {})
    assert outs == [True, True, True, False, False]  # 0.8 mm out: refused
    assert _refused(sup).startswith("workspace:")


#: Slots a fused pass may write that no later tick reads before writing them:
#: its outputs and its scratch (tickstate's layout).
_OUTPUT_OR_SCRATCH = (set(range(ts.SOUT, ts.SOUT + 5)) | set(range(ts.MOUT, ts.MOUT + 6))
                      | set(range(ts.FOUT, ts.FOUT + 3)) | set(range(ts.SAVE, ts.TAU))
                      | set(range(ts.DOUT, ts.DOUT + 3)) | set(range(ts.TRUSTED, ts.SIZE)))


def test_the_passes_change_only_the_tick_slots_their_outputs_and_scratch() -> None:
    """What the compiled ticks save before a supervised tick and put back when
    it goes to the Python hooks (``tickstate.TICK`` … ``TICK_END``) is every
    slot a pass changes that is not an output or scratch: with a deadline
    overrun counted, a following error held, a fresh pose checked and the
    forces sent, nothing else moves."""
    from stewart.safety.fused import running_batch_reference, running_forces

    design, P, L = _moving_rows(6, 0.5e-3)
    st = _screen_state(design)
    v = st.v
    v[ts.FOLLOW_LIMIT] = 1e-4
    v[ts.FORCE_LIMIT], v[ts.TRACK_TOL], v[ts.TRACK_FRAC] = 1e3, 1e3, 0.0
    v[ts.SATURATION_TIME] = v[ts.TRACKING_TIME] = 1.0
    v[ts.GAIN_BOUND] = math.inf
    before = v.copy()
    z = np.zeros(6)
    k = 3
    off = L[k] + 1e-3  # held following error: the timer starts
    # 2.5 periods since the last tick: an overrun is counted; a fresh pose: checked
    code = running_batch_reference(v, k * 1e-3, (k - 2.5) * 1e-3, 1, math.nan, 0.0, off, z,
                                   P[k], z, z, L[k], z, z, P[k], z, z, P[k - 1], L[k - 1],
                                   np.zeros((0, 6)), np.zeros((0, 6)), 0)
    assert code == PASSED
    assert v[ts.OVERRUNS] == 1.0 and v[ts.T_FOLLOW] == k * 1e-3
    np.testing.assert_array_equal(v[ts.CHECKED:ts.CHECKED + 6], P[k])
    forces = np.full(6, 12.5)
    assert running_forces(v, forces, forces, forces, np.zeros((6, 3)), np.zeros(6)) == PASSED
    np.testing.assert_array_equal(v[ts.SENT:ts.SENT + 6], forces)
    changed = {int(i) for i in np.flatnonzero(~((v == before) | (np.isnan(v) & np.isnan(before))))}
    assert changed, "the passes changed nothing: the test does not exercise them"
    outside = changed - set(range(ts.TICK, ts.TICK_END)) - _OUTPUT_OR_SCRATCH
    assert not outside, f"slots a pass changed that the compiled ticks do not restore: {outside}"


def _rows_only_screen() -> Any:
    """The batch screen as it was before round 8: the checks row by row over
    the whole trajectory (``_screen_rows``), compiled."""
    import numba

    from stewart.kernels import rotation_into
    from stewart.safety.monitors import SCREEN_WORK, _screen_rows

    @numba.njit(error_model="numpy")
    def rows_only(L: np.ndarray, Ld: np.ndarray, Ldd: np.ndarray, P: np.ndarray,
                  T: np.ndarray, D: np.ndarray, pose0: np.ndarray, len0: np.ndarray,
                  b: np.ndarray, p: np.ndarray, par: np.ndarray, out: np.ndarray) -> int:
        work = np.empty(SCREEN_WORK)
        rotation_into(pose0[3], pose0[4], pose0[5], work[51:60].reshape((3, 3)))
        code = _screen_rows(L, Ld, Ldd, P, T, D, 0, P.shape[0], pose0, len0, b, p, par, out,
                            work)
        if code == 0:
            out[4] = -1.0
        return code

    return rows_only


def _spoiled(rng: np.random.Generator, design: Any, arrays: list[np.ndarray]) -> None:
    """One to three random faults in a trajectory's arrays (L, Ld, Ldd, P, T, D):
    a non-finite value, a length off its pose, a fast or jerky leg, or a pose
    that jumps (its lengths recomputed, so that only the steps are wrong)."""
    L, Ld, Ldd, P, T, D = arrays
    n = P.shape[0]
    for _ in range(int(rng.integers(1, 4))):
        r = int(rng.choice([0, 1, 62, 63, 64, 65, 127, 128, n - 1, int(rng.integers(n))]))
        i = int(rng.integers(6))
        kind = int(rng.integers(7))
        if kind == 0:
            arrays[int(rng.integers(6))][r, i] = rng.choice([np.nan, np.inf, -np.inf])
        elif kind == 1:
            L[r, i] *= 1.0 + rng.choice([1e-7, 1e-5, 1e-3, 0.3, -0.3])
        elif kind == 2:
            Ld[r, i] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-2, 1)
        elif kind == 3:
            Ldd[r, i] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(0, 3)
        else:
            axes = slice(0, 3) if kind == 4 else slice(3, 6)
            P[r, axes] += rng.normal(0.0, 2e-3 if kind == 4 else 5e-3, 3)
            if np.all(np.isfinite(P[r])):
                L[r] = _lengths(design, P[r])


def test_the_blocked_batch_screen_is_the_row_by_row_screen() -> None:
    """``screen_batch`` (round 8: every check of a block of 64 rows in SIMD
    lanes first, the row-by-row checks only over a block where some row fails)
    returns the same code and leaves the same ``out`` — value, limit, leg,
    trusted flag, row — bit for bit as the checks row by row over the whole
    trajectory, on 300 random spoilt trajectories of 300 rows (faults at a
    block's edges among others); every code comes up."""
    from stewart.kinematics import leg_accelerations, leg_rates
    from stewart.safety.monitors import ReferenceScreen, screen_batch
    from stewart.trajectory import paper_reference
    from stewart.workspace import WorkspaceLimits

    design = _moving_rows(1, 0.0)[0]
    screen = ReferenceScreen(design, SafetyLimits(loop_period=1e-3),
                             WorkspaceLimits.from_design(design), TickState())
    par = screen.set_steps(1).copy()
    rows_only = _rows_only_screen()
    s = paper_reference().sample(0.3 + np.arange(300) * 1e-3)
    base = [_lengths(design, s.pose), leg_rates(design, s.pose, s.twist),
            leg_accelerations(design, s.pose, s.twist, s.twist_dot), s.pose, s.twist,
            s.twist_dot]
    pose0 = s.pose[0] - [1e-4, 0, 0, 0, 0, 0]
    len0 = _lengths(design, pose0)
    rng = np.random.default_rng(8)
    seen = set()
    for case in range(300):
        arrays = [np.array(a) for a in base]
        if case:
            _spoiled(rng, design, arrays)
        outs = [np.full(5, 7.0), np.full(5, 7.0)]
        codes = [f(*arrays, pose0, len0, screen.base, screen.plat, par, out)
                 for f, out in zip((screen_batch, rows_only), outs, strict=True)]
        assert codes[0] == codes[1], case
        assert np.array_equal(outs[0].view(np.int64), outs[1].view(np.int64)), (case, outs)
        seen.add(codes[0])
    assert seen == set(range(10)), seen
