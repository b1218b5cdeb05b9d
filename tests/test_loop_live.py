"""The live tick's compiled calls (docs/architecture.md, "The live tick"):
with the stock supervisor a finite live sample goes to its leg reference in
one compiled call without the screen (which passes it as it is), and with the
compiled MuJoCo plant the tick's log row and plant step are one compiled call
(``stewart.loop_ticks.LiveTail``).  A run through them must be bitwise the
run through the Python tick — forced here by a supervisor whose
``screen_reference`` is its own and a plant that does not lend its compiled
step — including refused poses, a non-finite sample (FAULT) and an e-stop
from another thread."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from stewart.design import paper_design
from stewart.loop import LoopConfig, SimulationResult, TickSnapshot, run_closed_loop
from stewart.loop_ticks import LiveTail
from stewart.plants.mujoco import MujocoPlant
from stewart.safety import Supervisor
from stewart.trajectory import ReferenceSample

DESIGN = paper_design()


class ScreeningSupervisor(Supervisor):
    """The stock supervisor with a screen of its own (the same one): the loop
    cannot know it passes finite samples unchanged, so it takes the general path."""

    def screen_reference(self, t, sample):  # type: ignore[no-untyped-def]
        return super().screen_reference(t, sample)


class OwnStepPlant(MujocoPlant):
    """The MuJoCo plant, stepped only through its own ``step`` (the same
    compiled step inside): the loop cannot fuse the tick's tail with it."""

    def compiled_step(self):  # type: ignore[no-untyped-def]
        return None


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
          realtime: bool = False) -> tuple[SimulationResult, Supervisor, States]:
    """A supervised live run: through the compiled calls with the stock
    ``Supervisor``, through the Python tick with ``ScreeningSupervisor``."""
    sup = kind(DESIGN, stream=live.last_time)
    sup.arm()
    cfg = LoopConfig(design=DESIGN, duration=duration, plant="mujoco")
    plant = MujocoPlant(DESIGN) if kind is Supervisor else OwnStepPlant(DESIGN)
    states = States()
    r = run_closed_loop(cfg, progress=False, supervisor=sup, live_reference=live,
                        realtime=realtime, observers=[states], plant=plant)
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
        plant = MujocoPlant(DESIGN) if kind is Supervisor else OwnStepPlant(DESIGN)
        r = run_closed_loop(LoopConfig(design=DESIGN, duration=0.25, plant="mujoco"),
                            progress=False, supervisor=sup, live_reference=live,
                            observers=[states], plant=plant)
        k = int(round(at / 1e-3))
        assert states.states[k - 1] == "RUNNING"
        assert states.states[k] != "RUNNING"
        assert sup.estopped
        holder[kind.__name__] = r  # type: ignore[assignment]
    _assert_same(holder["Supervisor"], holder["ScreeningSupervisor"])  # type: ignore[arg-type]


def test_the_tail_is_taken_only_where_it_is_the_same() -> None:
    cfg = LoopConfig(design=DESIGN, duration=0.01, plant="mujoco")

    class Logs:  # what for_run reads of the loop's logs
        state_keys = ["gains", "integrators"]
        reference: dict[str, object] | None = {}

    assert LiveTail.for_run(cfg, OwnStepPlant(DESIGN), Logs()) is None
    assert LiveTail.for_run(LoopConfig(design=DESIGN, duration=0.01, plant="mujoco",
                                       substeps=2), MujocoPlant(DESIGN), Logs()) is None
    Logs.state_keys = ["gains"]
    assert LiveTail.for_run(cfg, MujocoPlant(DESIGN), Logs()) is None


def test_a_refused_force_ends_an_unsupervised_live_run_as_the_python_tick_does() -> None:
    """Unsupervised, a non-finite force reaches the plant: its step refuses it
    in the tail as in its own ``step`` — the same error, the same rows."""
    results = []
    for plant in (MujocoPlant(DESIGN), OwnStepPlant(DESIGN)):
        cfg = LoopConfig(design=DESIGN, duration=0.1, plant="mujoco")
        ctrl = cfg.controller.build(DESIGN, dt=cfg.dt)
        update = ctrl.update

        def failing(t, meas, ref, update=update):  # type: ignore[no-untyped-def]
            forces = update(t, meas, ref)
            return forces * np.nan if t >= 0.05 else forces

        ctrl.update = failing  # type: ignore[method-assign]
        results.append(run_closed_loop(cfg, progress=False, live_reference=ScriptedReference(),
                                       plant=plant, controller=ctrl))
    fast, slow = results
    assert fast.diverged_reason is not None and "t = 0.0500 s" in fast.diverged_reason
    assert fast.time.size == 50
    _assert_same(fast, slow)


def test_tick_snapshot_of_is_the_constructor() -> None:
    fields = ["t_s", "pose", "pose_desired", "leg_lengths", "leg_lengths_desired",
              "forces_commanded", "forces_applied", "gains", "state"]
    values: list[object] = [0.25, *(np.arange(6.0) + 10 * i for i in range(7)), "RUNNING"]
    a = TickSnapshot.of(*values)  # type: ignore[arg-type]
    b = TickSnapshot(**dict(zip(fields, values, strict=True)))  # type: ignore[arg-type]
    assert type(a) is TickSnapshot
    assert all(getattr(a, f) is v for f, v in zip(fields, values, strict=True))
    assert repr(a) == repr(b)
    with pytest.raises(AttributeError):
        a.t_s = 1.0  # type: ignore[misc]  # still frozen


def test_new_slotted_refuses_a_missing_field() -> None:
    from stewart._types import new_slotted, slot_setters

    with pytest.raises(ValueError):  # zip(strict=True): every field or nothing
        new_slotted(TickSnapshot, slot_setters(TickSnapshot), 0.0, np.zeros(6))
