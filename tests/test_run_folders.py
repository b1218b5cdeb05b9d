"""Run folders (stewart.runs): checked first, written aside, swapped in whole,
a manifest, a lock; Ctrl-C saves the partial run marked interrupted."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from stewart.cli import main
from stewart.runs import MANIFEST, OutputError, RunFolder, recover

RUN = ["run", "--duration", "0.2", "--no-progress"]


def _manifest(folder: Path) -> dict:
    return json.loads((folder / MANIFEST).read_text())


def test_a_run_folder_has_a_manifest_with_every_file_and_its_sha256(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main([*RUN, "--out", str(out)]) == 0
    doc = _manifest(out)
    assert doc["status"] == "complete" and doc["command"][:2] == ["stewart", "run"]
    names = {f["path"] for f in doc["files"]}
    assert names == {"figure7.png", "timeseries.csv", "summary.json", "events.json"}
    import hashlib
    for f in doc["files"]:
        assert hashlib.sha256((out / f["path"]).read_bytes()).hexdigest() == f["sha256"]
    assert not list(tmp_path.glob(".run.tmp-*")) and not list(tmp_path.glob(".run.old-*"))


def test_an_old_run_folder_is_replaced_whole(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main([*RUN, "--out", str(out)]) == 0
    (out / "stale.txt").write_text("from an earlier run\n")
    assert main([*RUN, "--no-supervise", "--out", str(out)]) == 0
    assert not (out / "stale.txt").exists()
    assert not (out / "events.json").exists()  # the bare run writes none: no stale one


@pytest.mark.parametrize("force", [False, True])
def test_a_non_empty_folder_that_is_not_a_run_is_refused_without_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], force: bool) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious\n")
    code = main([*RUN, "--out", str(out), *(["--force"] if force else [])])
    if force:
        assert code == 0 and not (out / "thesis.tex").exists() and (out / MANIFEST).exists()
    else:
        assert code == 1
        assert "is not a stewart run folder" in capsys.readouterr().err
        assert (out / "thesis.tex").read_text() == "precious\n"


def test_bad_output_paths_fail_before_any_work(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    afile = tmp_path / "a-file"
    afile.write_text("x")
    t0 = time.perf_counter()
    assert main([*RUN, "--out", str(afile)]) == 1
    assert "is a file, not a folder" in capsys.readouterr().err
    assert main([*RUN, "--out", str(afile / "sub")]) == 1
    assert "is a file, so the folder" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 1.0  # no simulation ran


def test_two_runs_into_one_folder_cannot_interleave(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with RunFolder(out, command=["test"]) as first:
        (first.path / "a.txt").write_text("first")
        with pytest.raises(OutputError, match="another stewart run is writing"):
            RunFolder(out, command=["test"]).__enter__()
    assert (out / "a.txt").read_text() == "first"


def test_an_error_while_writing_leaves_the_previous_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with RunFolder(out, command=["one"]) as run:
        (run.path / "a.txt").write_text("one")
    with pytest.raises(RuntimeError), RunFolder(out, command=["two"]) as run:
        (run.path / "a.txt").write_text("two, half")
        raise RuntimeError("disk full")
    assert (out / "a.txt").read_text() == "one" and _manifest(out)["command"] == ["one"]
    assert not list(tmp_path.glob(".run.tmp-*"))


def test_a_kill_between_the_two_renames_is_recovered_on_the_next_start(
        tmp_path: Path) -> None:
    """Without renameat2 the old folder is moved aside, then the new one in: a
    process killed between the two leaves the old one aside, and the next run
    folder on that path puts it back before anything else."""
    out = tmp_path / "run"
    with RunFolder(out, command=["old"]) as run:
        (run.path / "a.txt").write_text("old")
    code = f"""
import os, stewart.runs as r
r._exchange = lambda a, b: False
f = r.RunFolder({str(out)!r}, command=["new"])
f.between_renames = lambda: os._exit(9)
with f as run:
    (run.path / "a.txt").write_text("new")
"""
    proc = subprocess.run([sys.executable, "-c", code], check=False)
    assert proc.returncode == 9
    assert not out.exists() and list(tmp_path.glob(".run.old-*"))  # killed half way
    done = recover(out)
    assert any("restored the previous" in d for d in done)
    assert (out / "a.txt").read_text() == "old" and _manifest(out)["command"] == ["old"]


def test_ctrl_c_during_a_run_saves_it_marked_interrupted_exit_130(
        tmp_path: Path, spawn: Callable[..., subprocess.Popen]) -> None:
    out = tmp_path / "run"
    proc = spawn([sys.executable, "-m", "stewart", "run", "--duration", "60",
                             "--no-progress", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if "motion starts" in line:
            break
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60.0)
    assert proc.returncode == 130, err
    assert "interrupted at t =" in err
    doc = _manifest(out)
    assert doc["status"] == "interrupted"
    # the figure is drawn by a child the terminal's Ctrl-C does not reach: it is saved
    assert {"figure7.png", "timeseries.csv"} <= {f["path"] for f in doc["files"]}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metadata"]["interrupted"] is True and 0.0 < summary["simulated_s"] < 60.0
