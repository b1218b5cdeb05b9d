"""Fig. 7 drawn in a child process (stewart.plots.process): the same PNG as in
the parent, failures surface as errors that discard the run, and the child is
reaped on every path."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stewart.cli import main
from stewart.errors import InputError
from stewart.plots import process as fp
from stewart.plots.figure7 import Figure7Data, draw_figure7, figure7_frame, warm_frame
from stewart.runs import MANIFEST

RUN = ["run", "--duration", "0.3", "--no-progress"]


def _data(n: int = 300, *, gains: int = 18) -> Figure7Data:
    t = np.arange(n) * 1e-3
    wave = np.sin(2 * np.pi * t[:, None] * np.arange(1, 7))
    return Figure7Data(time=t, lengths_desired=0.3 + 0.01 * wave,
                       lengths=0.3 + 0.011 * wave, errors=0.001 * wave, forces=20.0 * wave,
                       gains=np.cos(t[:, None] * np.arange(gains)),
                       integrators=np.zeros((n, 0)), gain_label="gain [N/mm]",
                       integrator_label="", force_limit=21.0, title="a test run")


def _gone(pid: int) -> bool:
    """True if no process ``pid`` exists (it was reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.fixture
def children(monkeypatch: pytest.MonkeyPatch) -> list[fp.FigureProcess]:
    """Every FigureProcess the code under test starts."""
    made: list[fp.FigureProcess] = []
    init = fp.FigureProcess.__init__

    def record(self: fp.FigureProcess, *, child: bool | None = None) -> None:
        init(self, child=True if child is None else child)  # whatever the machine's load
        made.append(self)
        self.started_pid = self.pid  # type: ignore[attr-defined]

    monkeypatch.setattr(fp.FigureProcess, "__init__", record)
    return made


def test_figure7_data_round_trips_through_its_file(tmp_path: Path) -> None:
    data = _data()
    back = Figure7Data.load(data.save(tmp_path / "d.npz"))
    for name in ("time", "lengths_desired", "lengths", "errors", "forces", "gains",
                 "integrators"):
        assert np.array_equal(getattr(back, name), getattr(data, name)), name
    assert (back.title, back.gain_label, back.force_limit) == ("a test run", "gain [N/mm]",
                                                                21.0)


def test_figure7_data_refuses_arrays_of_other_lengths() -> None:
    with pytest.raises(InputError, match="forces must have 300 rows"):
        Figure7Data(**{**_data().__dict__, "forces": np.zeros((299, 6))})


def test_the_child_draws_the_same_png_as_the_parent(tmp_path: Path) -> None:
    data = _data()
    draw_figure7(data, tmp_path / "parent.png")
    with fp.FigureProcess(child=True) as figure:
        assert figure.pid is not None
        pid = figure.pid
        figure.submit(data, tmp_path / "child.png")
        figure.wait()
    assert _gone(pid)
    assert (tmp_path / "child.png").read_bytes() == (tmp_path / "parent.png").read_bytes()
    assert not (tmp_path / fp.HAND_OVER).exists()  # the hand-over file is removed


def test_a_child_that_cannot_draw_raises_with_its_traceback(tmp_path: Path) -> None:
    with fp.FigureProcess(child=True) as figure:
        pid = figure.pid
        assert pid is not None
        (tmp_path / "figure7.png").mkdir()  # savefig cannot write a folder
        figure.submit(_data(), tmp_path / "figure7.png")
        with pytest.raises(RuntimeError,
                           match="(?s)figure process failed.*IsADirectoryError.*Traceback"):
            figure.wait()
    assert _gone(pid) and not (tmp_path / fp.HAND_OVER).exists()


def test_a_child_that_died_before_the_request_is_an_error(tmp_path: Path) -> None:
    with fp.FigureProcess(child=True) as figure:
        pid = figure.pid
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)  # dead, not yet reaped
        figure.submit(_data(), tmp_path / "figure7.png")  # its stdin is closed: no error yet
        with pytest.raises(RuntimeError, match="exited with code -9 without drawing"):
            figure.wait()
    assert _gone(pid) and not (tmp_path / "figure7.png").exists()


def test_waiting_without_a_request_reaps_the_child_at_once() -> None:
    figure = fp.FigureProcess(child=True)
    pid = figure.pid
    assert pid is not None
    figure.wait()  # nothing asked: no figure, no error, no child left
    assert figure.pid is None and _gone(pid)


def test_a_stewart_error_in_the_child_is_a_figure_process_error(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch
                                                                ) -> None:
    data = _data()

    def bad_save(self: Figure7Data, path: str | Path) -> Path:
        # arrays of other lengths: the child's Figure7Data refuses them (InputError)
        np.savez(path, **{**{k: np.asarray(v) for k, v in self.__dict__.items()},
                          "forces": np.zeros((3, 6))})
        return Path(path)

    monkeypatch.setattr(Figure7Data, "save", bad_save)
    with fp.FigureProcess(child=True) as figure, pytest.raises(fp.FigureProcessError,
                                                     match="forces must have"):
        figure.submit(data, tmp_path / "figure7.png")
        figure.wait()


def test_a_child_only_where_a_second_core_is_free(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    loadavg = tmp_path / "loadavg"
    monkeypatch.setattr(fp, "LOADAVG", loadavg)
    monkeypatch.setattr(fp.os, "sched_getaffinity", lambda pid: {0, 1})
    loadavg.write_text("1.90 1.20 0.80 1/321 4567\n")  # only this process runnable
    assert fp.second_core_free()
    loadavg.write_text("0.10 0.20 0.30 2/321 4567\n")  # another task runs now
    assert not fp.second_core_free()  # both cores busy: a child would not draw sooner
    loadavg.unlink()  # no /proc: the 1-minute average decides
    monkeypatch.setattr(fp.os, "getloadavg", lambda: (0.9, 0.0, 0.0))
    assert fp.second_core_free()
    monkeypatch.setattr(fp.os, "getloadavg", lambda: (1.6, 0.0, 0.0))
    assert not fp.second_core_free()
    monkeypatch.setattr(fp.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    monkeypatch.setattr(fp.os, "sched_getaffinity", lambda pid: {0})
    assert not fp.second_core_free()  # one core
    with fp.FigureProcess() as figure:
        assert figure.pid is None


@pytest.mark.parametrize("why", ["no interpreter", "no free core"])
def test_without_a_child_the_figure_is_drawn_in_this_process(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, why: str) -> None:
    if why == "no interpreter":
        monkeypatch.setattr(fp.sys, "executable", "")
    else:
        monkeypatch.setattr(fp, "second_core_free", lambda: False)
    with fp.FigureProcess(child=True if why == "no interpreter" else None) as figure:
        assert figure.pid is None
        figure.submit(_data(), tmp_path / "figure7.png")
        figure.wait()
    draw_figure7(_data(), tmp_path / "parent.png")
    assert (tmp_path / "figure7.png").read_bytes() == (tmp_path / "parent.png").read_bytes()


def test_a_figure_that_fails_in_the_child_fails_the_run_and_keeps_the_old_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        children: list[Any]) -> None:
    out = tmp_path / "run"
    assert main([*RUN, "--out", str(out)]) == 0
    before = json.loads((out / MANIFEST).read_text())

    def corrupt(self: Figure7Data, path: str | Path) -> Path:
        Path(path).write_bytes(b"not an npz")
        return Path(path)

    monkeypatch.setattr(Figure7Data, "save", corrupt)
    assert main([*RUN, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "internal error" in err and "figure process failed" in Path(
        err.split("the traceback is in ")[1].split(" — ")[0]).read_text()
    assert json.loads((out / MANIFEST).read_text()) == before  # the previous run stays
    assert not list(tmp_path.glob(".run.tmp-*"))
    assert len(children) == 2 and all(_gone(c.started_pid) for c in children)


def test_the_child_is_reaped_when_the_run_fails_before_motion(
        tmp_path: Path, children: list[Any]) -> None:
    assert main([*RUN, "--noise-length-mm", "-1", "--out", str(tmp_path / "r")]) == 1
    assert len(children) == 1 and _gone(children[0].started_pid)
    assert not (tmp_path / "r").exists()


def test_a_run_writes_the_figure_and_leaves_no_hand_over_file(
        tmp_path: Path, children: list[Any]) -> None:
    out = tmp_path / "run"
    assert main([*RUN, "--no-supervise", "--out", str(out)]) == 0
    files = {f["path"] for f in json.loads((out / MANIFEST).read_text())["files"]}
    assert files == {"figure7.png", "timeseries.csv", "summary.json"}
    assert (out / "figure7.png").read_bytes()[:4] == b"\x89PNG"
    assert len(children) == 1 and _gone(children[0].started_pid)


@pytest.mark.parametrize("gains", [18, 0])
def test_a_warmed_frame_draws_the_same_png_as_a_fresh_one(tmp_path: Path, gains: int) -> None:
    """The child draws into a frame it drew once empty (warm_frame): the same
    bytes as a figure drawn from scratch, for adaptive gains and for a
    fixed-gain controller's integrators (panel (c) labelled after the data)."""
    data = _data(gains=gains)
    if not gains:
        data = Figure7Data(**{**data.__dict__, "integrators": np.ones((300, 3)),
                              "integrator_label": "integrator state [N s]"})
    draw_figure7(data, tmp_path / "fresh.png")
    frame = figure7_frame()
    warm_frame(frame)
    fig = draw_figure7(data, tmp_path / "warm.png", frame=frame)
    assert fig is frame[0]
    fresh = (tmp_path / "fresh.png").read_bytes()
    assert fresh[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "warm.png").read_bytes() == fresh
