"""The live tick's shortcut (docs/teleop.md, "The live tick"): with the stock
supervisor a finite live sample goes to its leg reference in one compiled call
without the screen (which passes it as it is).  A run through the shortcut
must be bitwise the run through the general path — forced here by a
supervisor whose ``screen_reference`` is its own — including refused poses,
a non-finite sample (FAULT) and an e-stop from another thread."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from stewart.design import paper_design
from stewart.loop import LoopConfig, SimulationResult, TickSnapshot, run_closed_loop
from stewart.safety import Supervisor
from stewart.trajectory import ReferenceSample

DESIGN = paper_design()


class ScreeningSupervisor(Supervisor):
    """The stock supervisor with a screen of its own (the same one): the loop
    cannot know it passes finite samples unchanged, so it takes the general path."""

    def screen_reference(self, t, sample):  # type: ignore[no-untyped-def]
        return super().screen_reference(t, sample)


class ScriptedReference:
    """The paper's trajectory sampled tick by tick (always fresh), with a pose
    far outside the workspace on ``bad`` ticks' window and a non-finite pose
    from ``nan_at`` [s]; ``hook(t)`` is called before each sample."""

    def __init__(self, bad: tuple[float, float] = (-1.0, -1.0), nan_at: float = np.inf,
                 hook=None) -> None:  # type: ignore[no-untyped-def]
        self.inner = LoopConfig().resolved_reference()
        self.bad, self.nan_at, self.hook = bad, nan_at, hook
        self.t = 0.0

    def sample(self, t: float) -> ReferenceSample:
        self.t = float(t)
        if self.hook is not None:
            self.hook(self.t)
        s = self.inner.sample(np.asarray(t))
        pose = np.array(s.pose, dtype=np.float64)
        if self.bad[0] <= self.t < self.bad[1]:
            pose[2] += 0.5  # far above the stroke
        if self.t >= self.nan_at:
            pose[0] = np.nan
        return ReferenceSample(pose=pose, twist=np.array(s.twist, dtype=np.float64),
                               twist_dot=np.array(s.twist_dot, dtype=np.float64))

    def last_time(self) -> float:
        return self.t


class States:
    """An observer: the supervisor's state name at each tick."""

    def __init__(self) -> None:
        self.states: list[str] = []

    def on_tick(self, snap: TickSnapshot) -> None:
        self.states.append(snap.state)


def _live(kind: type[Supervisor], live: ScriptedReference, *, duration: float = 0.3,
          realtime: bool = False, policy_clamp: bool = False
          ) -> tuple[SimulationResult, Supervisor, States]:
    sup = kind(DESIGN, stream=live.last_time)
    sup.arm()
    cfg = LoopConfig(design=DESIGN, duration=duration, plant="mujoco")
    states = States()
    r = run_closed_loop(cfg, progress=False, supervisor=sup, live_reference=live,
                        realtime=realtime, observers=[states])
    return r, sup, states


def _assert_same(a: SimulationResult, b: SimulationResult) -> None:
    names, ta = a.columns()
    names_b, tb = b.columns()
    assert names == names_b
    assert ta.shape == tb.shape
    np.testing.assert_array_equal(ta, tb)  # NaN == NaN, every bit of every column
    assert ta.tobytes() == tb.tobytes()
    for key in a.controller_state:
        assert a.controller_state[key].tobytes() == b.controller_state[key].tobytes()
    assert a.events == b.events
    assert a.diverged_reason == b.diverged_reason


@pytest.mark.parametrize("case", ["clean", "refused", "non-finite"])
def test_live_shortcut_is_the_general_path_bitwise(case: str) -> None:
    kw = {"clean": {}, "refused": {"bad": (0.10, 0.13)}, "non-finite": {"nan_at": 0.2}}[case]
    fast, sup_fast, st_fast = _live(Supervisor, ScriptedReference(**kw))
    slow, sup_slow, st_slow = _live(ScreeningSupervisor, ScriptedReference(**kw))
    _assert_same(fast, slow)
    assert st_fast.states == st_slow.states
    assert sup_fast.state == sup_slow.state
    reasons = {e["reason"] for e in fast.events}
    if case == "refused":
        assert sup_fast.counters.get("refused_ticks", 0) > 0 or \
            "reference-clamped" in reasons or "reference-refused" in reasons
    if case == "non-finite":
        assert sup_fast.state.value == "FAULT"
        assert st_fast.states[199] == "RUNNING" and st_fast.states[200] == "FAULT"


def test_live_shortcut_paced_run_is_the_general_path_bitwise() -> None:
    fast = _live(Supervisor, ScriptedReference(bad=(0.05, 0.06)), duration=0.1,
                 realtime=True)[0]
    slow = _live(ScreeningSupervisor, ScriptedReference(bad=(0.05, 0.06)), duration=0.1,
                 realtime=True)[0]
    _assert_same(fast, slow)


def test_estop_from_another_thread_lands_on_the_tick_it_was_seen() -> None:
    holder: dict[str, Supervisor] = {}
    at = 0.150

    def hook(t: float) -> None:
        if abs(t - at) < 1e-9:  # the operator's thread presses it, now, and is done
            th = threading.Thread(target=holder["sup"].estop, args=("test e-stop",))
            th.start()
            th.join()

    for kind in (Supervisor, ScreeningSupervisor):
        live = ScriptedReference(hook=hook)
        sup = kind(DESIGN, stream=live.last_time)
        holder["sup"] = sup
        sup.arm()
        states = States()
        r = run_closed_loop(LoopConfig(design=DESIGN, duration=0.25, plant="mujoco"),
                            progress=False, supervisor=sup, live_reference=live,
                            observers=[states])
        k = int(round(at / 1e-3))
        assert states.states[k - 1] == "RUNNING"
        assert states.states[k] != "RUNNING"
        assert sup.estopped
        holder[kind.__name__] = r  # type: ignore[assignment]
    _assert_same(holder["Supervisor"], holder["ScreeningSupervisor"])  # type: ignore[arg-type]
