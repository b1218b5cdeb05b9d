"""The unsupervised batch run's compiled ticks (stewart.loop_ticks) against the
Python tick they replace: bitwise the same results, the same failures, and
the Python tick wherever a run needs it."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import replace
from typing import TypeVar

import numpy as np
import pytest

from stewart import loop_ticks, paper_design
from stewart.control import PaperAdaptivePIDParams, RobustAdaptivePIDParams
from stewart.design import ActuatorLimits
from stewart.experiments import supervised_run
from stewart.loop import Disturbance, LoopConfig, SimulationResult, run_closed_loop
from stewart.plants.base import MeasurementNoise
from stewart.safety import SafetyLimits, SafetyState, Supervisor

T = TypeVar("T")

_FIELDS = ("time", "pose", "pose_desired", "twist", "leg_lengths", "leg_lengths_desired",
           "leg_rates", "leg_errors", "forces_commanded", "forces_applied")


def _twice(run: Callable[[], T], monkeypatch: pytest.MonkeyPatch) -> tuple[T, T, list[bool]]:
    """``run()`` with compiled ticks allowed and with the Python tick only, and
    whether each run used the compiled ticks."""
    used: list[bool] = []
    build = loop_ticks.CompiledTicks.for_run

    def spy(*args: object, **kwargs: object) -> object:
        made = build(*args, **kwargs)  # type: ignore[arg-type]
        used.append(made is not None)
        return made

    monkeypatch.setattr(loop_ticks.CompiledTicks, "for_run", spy)
    fast = run()
    monkeypatch.setattr(loop_ticks.CompiledTicks, "for_run",
                        lambda *a, **k: used.append(False))
    return fast, run(), used


def _both(config: LoopConfig, monkeypatch: pytest.MonkeyPatch
          ) -> tuple[SimulationResult, SimulationResult, list[bool]]:
    return _twice(lambda: run_closed_loop(config, progress=False), monkeypatch)


def _assert_bitwise(a: SimulationResult, b: SimulationResult) -> None:
    for name in _FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.controller_state.keys() == b.controller_state.keys()
    for key in a.controller_state:
        np.testing.assert_array_equal(a.controller_state[key], b.controller_state[key])
    assert a.diverged_reason == b.diverged_reason
    sa, sb = a.summary(), b.summary()
    for key in ("wall_time_s", "realtime_factor"):
        sa.pop(key, None)
        sb.pop(key, None)
    assert sa == sb


@pytest.mark.parametrize("case", ["paper", "robust-noise-latency", "disturbance-substeps"])
def test_compiled_ticks_are_bitwise_the_python_tick(case: str,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    config = LoopConfig(duration=1.2)
    if case == "robust-noise-latency":
        config = replace(config, controller=RobustAdaptivePIDParams(),
                         noise=MeasurementNoise(length_std_m=2e-5, rate_std_m_s=1e-3),
                         latency_ticks=2, seed=5, log_every=3)
    elif case == "disturbance-substeps":
        config = replace(config, disturbance=Disturbance(amplitude_n=15.0, frequency_hz=3.0),
                         rate_hz=500.0, substeps=2)
    fast, slow, used = _both(config, monkeypatch)
    assert used == [True, False]
    _assert_bitwise(fast, slow)


def test_a_controller_blow_up_fails_the_same_tick_with_the_same_error(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # gains so large that k·ξ overflows once the error grows: a non-finite force
    config = LoopConfig(duration=0.6, controller=PaperAdaptivePIDParams(
        k0=-1e306, gain_bound=float("inf")))
    fast, slow, used = _both(config, monkeypatch)
    assert used == [True, False]
    assert fast.diverged_reason is not None and "non-finite force" in fast.diverged_reason
    assert 0 < fast.time.size < config.ticks
    # 18 gains of 1e306 have a finite norm (the sum of squares would overflow)
    assert fast.summary()["gain_norm_max"] == pytest.approx(1e306 * 18 ** 0.5)
    _assert_bitwise(fast, slow)


def test_a_plant_divergence_fails_the_same_tick_with_the_same_error(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # absurd force limits on a short stroke: MuJoCo's bad-acceleration warning
    design = paper_design()
    design = design.replace(actuator=ActuatorLimits(force=1e9))
    config = LoopConfig(design=design, duration=0.6,
                        controller=PaperAdaptivePIDParams(gamma=1e6))
    fast, slow, used = _both(config, monkeypatch)
    assert used == [True, False]
    assert fast.diverged_reason is not None
    assert "PlantDivergenceError" in fast.diverged_reason
    _assert_bitwise(fast, slow)


def test_runs_that_need_python_keep_the_python_tick(monkeypatch: pytest.MonkeyPatch) -> None:
    used: list[bool] = []
    build = loop_ticks.CompiledTicks.for_run
    monkeypatch.setattr(loop_ticks.CompiledTicks, "for_run",
                        lambda *a, **k: used.append((r := build(*a, **k)) is not None) or r)
    short = LoopConfig(duration=0.05)
    # a feedforward computed per tick, and the analytic plant: not compiled
    run_closed_loop(replace(short, controller=RobustAdaptivePIDParams(feedforward="gravity")),
                    progress=False)
    run_closed_loop(replace(short, plant="model"), progress=False)
    assert used == [False, False]
    # an observer sees every tick: the Python tick, for_run not even asked
    run_closed_loop(short, progress=False, observers=[type("O", (), {
        "on_tick": lambda self, snap: None})()])
    assert used == [False, False]


def _both_supervised(config: LoopConfig, monkeypatch: pytest.MonkeyPatch
                     ) -> tuple[tuple[SimulationResult, Supervisor],
                                tuple[SimulationResult, Supervisor], list[bool]]:
    return _twice(lambda: supervised_run(config), monkeypatch)


@pytest.mark.parametrize("case", ["nothing-trips", "trips-to-safe-stop", "force-pass-fails"])
def test_supervised_compiled_ticks_are_bitwise_the_hooks(case: str,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    # the supervisor's RUNNING ticks through its fused passes inside the chunk;
    # a tick that does not pass goes back to the hooks (docs/safety.md)
    config = LoopConfig(duration=1.5)
    if case == "force-pass-fails":
        # the plant adds a force the controller did not send: the reference pass
        # passes and the force pass does not (actuator-force-mismatch), so the
        # chunk puts back what the reference pass changed and hands the tick over
        config = replace(config, disturbance=Disturbance(amplitude_n=20.0, frequency_hz=5.0))
    if case == "trips-to-safe-stop":
        # a disturbance the controller cannot follow: following error -> HOLD -> SAFE_STOP,
        # with measurement noise on the way
        config = replace(config, disturbance=Disturbance(amplitude_n=60.0, frequency_hz=5.0),
                         noise=MeasurementNoise(length_std_m=2e-5, rate_std_m_s=1e-3))
    (fast, sup_f), (slow, sup_s), used = _both_supervised(config, monkeypatch)
    assert used == [True, False]
    _assert_bitwise(fast, slow)
    assert [e.to_dict() for e in sup_f.events] == [e.to_dict() for e in sup_s.events]
    assert sup_f.state is sup_s.state
    if case == "trips-to-safe-stop":
        assert sup_f.state is SafetyState.SAFE_STOP and len(sup_f.events) > 2
    if case == "force-pass-fails":
        assert sup_f.counters.get("actuator-force-mismatch") == 1


def test_an_e_stop_from_another_thread_reaches_a_compiled_run() -> None:
    # an action from outside raises the interrupt before it waits for the lock
    # the chunk holds: the chunk ends at the next tick and the e-stop is taken
    supervised_run(LoopConfig(duration=0.05))  # compiled once, before the clock matters
    config = LoopConfig(duration=30.0)
    sup = Supervisor(config.design, SafetyLimits(loop_period=config.dt))
    moving = threading.Event()

    def press() -> None:
        while sup.state is not SafetyState.RUNNING:
            if moving.wait(0.001):
                return
        # well into the compiled chunks (the run takes seconds of wall time)
        if not moving.wait(0.25):
            sup.estop("test e-stop from a thread")

    presser = threading.Thread(target=press)
    presser.start()
    result, _ = supervised_run(config, supervisor=sup)
    moving.set()
    presser.join(timeout=10)
    assert not presser.is_alive()
    assert sup.state is SafetyState.SAFE_STOP and sup.estopped
    stop = [e for e in sup.events if "test e-stop" in e.message]
    assert stop and 0.0 < stop[0].time < config.duration  # taken during the run
    # at the tick the chunk saw it, not where the chunk would have ended: an
    # event stamped with the last tick of a 1000-tick chunk (1 in 1000 by chance)
    # is what an e-stop that waited for the chunk looks like
    assert round(stop[0].time / config.dt) % 1000 != 999
    assert result.time.size == config.ticks  # the run went on, stopped and held
