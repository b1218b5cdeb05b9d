"""The paced loop's optional real-time scheduling (stewart.rt_priority)."""

from __future__ import annotations

import logging
import os

import pytest

from stewart.errors import InputError
from stewart.loop import LoopConfig, run_closed_loop
from stewart.rt_priority import check_rt_priority, real_time_priority
from stewart.teleop import TeleopConfig


class _Policy:
    """Observer: the scheduling policy of the loop's thread during the run."""

    def __init__(self) -> None:
        self.seen: set[int] = set()

    def on_tick(self, snapshot: object) -> None:
        self.seen.add(os.sched_getscheduler(0))


def test_the_paced_loop_runs_at_fifo_and_gives_it_back(caplog: pytest.LogCaptureFixture) -> None:
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    probe = _Policy()
    result = run_closed_loop(LoopConfig(duration=0.05), progress=False, realtime=True,
                             observers=[probe], rt_priority=10)
    sched = result.metadata["scheduling"]
    if sched.startswith("refused"):
        # a machine that does not allow it: the normal scheduler, and it says so
        assert probe.seen == {before[0]} and "normal priority" in caplog.text
    else:
        assert sched == "SCHED_FIFO 10" and probe.seen == {os.SCHED_FIFO}
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_off_by_default_and_only_when_paced() -> None:
    probe = _Policy()
    res = run_closed_loop(LoopConfig(duration=0.02), progress=False, realtime=True,
                          observers=[probe])
    assert res.metadata["scheduling"] == "off" and os.SCHED_FIFO not in probe.seen
    unpaced = run_closed_loop(LoopConfig(duration=0.02), progress=False, rt_priority=10)
    assert "scheduling" not in unpaced.metadata  # a batch run is never given it


@pytest.mark.parametrize("bad", [0, 50, 99, -1, 1.5, True, "10"])
def test_priorities_outside_1_to_49_are_refused(bad: object) -> None:
    with pytest.raises(InputError, match="1..49"):
        check_rt_priority(bad)
    with pytest.raises(InputError, match="rt_priority"):
        TeleopConfig(rt_priority=bad)  # type: ignore[arg-type]
    with pytest.raises(InputError), real_time_priority(bad):  # type: ignore[arg-type]
        pass


def test_a_refused_request_leaves_the_thread_as_it_was(monkeypatch: pytest.MonkeyPatch,
                                                       caplog: pytest.LogCaptureFixture) -> None:
    def refuse(*args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with caplog.at_level(logging.WARNING), real_time_priority(5) as what:
        assert what.startswith("refused: Operation not permitted")
    assert "normal priority" in caplog.text
