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
