"""The paced loop's optional real-time scheduling (stewart.rt_priority)."""

from __future__ import annotations

import argparse
import logging
import os
import subprocess
import sys

import pytest

from stewart.errors import InputError
from stewart.loop import LoopConfig, run_closed_loop
from stewart.rt_priority import (
    DEFAULT_RT_PRIORITY,
    add_rt_priority_argument,
    check_rt_priority,
    real_time_priority,
)
from stewart.teleop import TeleopConfig


class _Policy:
    """Observer: the scheduling policy of the loop's thread during the run."""

    def __init__(self) -> None:
        self.seen: set[int] = set()

    def on_tick(self, snapshot: object) -> None:
        # the policy without its SCHED_RESET_ON_FORK flag
        self.seen.add(os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0))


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


def test_a_process_started_at_real_time_priority_does_not_inherit_it() -> None:
    probe = [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"]
    with real_time_priority(10) as sched:
        here = os.sched_getscheduler(0)
        child = int(subprocess.run(probe, capture_output=True, text=True,
                                   check=True).stdout)
    if sched.startswith("refused"):  # a machine that does not grant it: nothing changed
        assert here == os.SCHED_OTHER
    else:
        assert sched == "SCHED_FIFO 10"
        assert here == os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
    assert child == os.SCHED_OTHER  # the loop's real-time priority stays with the loop


def test_asked_for_by_default_when_paced_and_never_for_a_batch_run() -> None:
    probe = _Policy()
    res = run_closed_loop(LoopConfig(duration=0.02), progress=False, realtime=True,
                          observers=[probe])
    sched = res.metadata["scheduling"]
    assert DEFAULT_RT_PRIORITY == 10 and TeleopConfig().rt_priority == DEFAULT_RT_PRIORITY
    if os.geteuid() == 0:  # root may: the paced loop ran at SCHED_FIFO 10
        assert sched == "SCHED_FIFO 10" and probe.seen == {os.SCHED_FIFO}
    else:
        assert sched.startswith(("SCHED_FIFO 10", "refused: "))
    batch = _Policy()
    unpaced = run_closed_loop(LoopConfig(duration=0.02), progress=False, observers=[batch])
    assert "scheduling" not in unpaced.metadata  # a batch run is never given it
    assert os.SCHED_FIFO not in batch.seen


def test_none_is_the_normal_scheduler() -> None:
    probe = _Policy()
    res = run_closed_loop(LoopConfig(duration=0.02), progress=False, realtime=True,
                          observers=[probe], rt_priority=None)
    assert res.metadata["scheduling"] == "off" and os.SCHED_FIFO not in probe.seen


def test_the_cli_option_takes_0_as_off_and_refuses_other_values() -> None:
    parser = argparse.ArgumentParser()
    add_rt_priority_argument(parser)
    assert parser.parse_args([]).rt_priority == DEFAULT_RT_PRIORITY
    assert parser.parse_args(["--rt-priority", "0"]).rt_priority is None
    assert parser.parse_args(["--rt-priority", "49"]).rt_priority == 49
    for bad in ("50", "-1", "1.5", "ten"):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(["--rt-priority", bad])
        assert exc.value.code == 2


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
