"""Sweeps on a real Dask cluster: a `dask scheduler` and two `dask worker` processes on
127.0.0.1, against the serial run; a client killed half way and resumed; rerun (issue 12)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import stewart
from stewart.cli import main
from stewart.sweep.rerun import compare_row
from stewart.sweep.runner import _check_versions, run_study
from stewart.sweep.store import METRIC_COLUMNS, SweepStore, read_rows
from stewart.sweep.study import StudyError, load_study

pytest.importorskip("distributed")

SRC = Path(stewart.__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

STUDY = """
[study]
name = "tiny"
seed = 11
duration_s = 0.2
samples = 5
[plant]
kind = "mujoco"
joint_sigma_mm = 0.1
noise_length_mm = 0.01
[factors]
"controller.gamma" = { levels = [0.05, 0.2] }
"plant.payload_kg" = { distribution = "uniform", low = 0.0, high = 0.5 }
"""
N_RUNS = 10


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.pop("DASK_SCHEDULER_ADDRESS", None)
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A real scheduler and two single-threaded workers; yields the address."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = _env()
    # as on stewart's own LocalCluster: a worker death fails the task at once
    # (the client retries it), instead of the scheduler's three silent retries
    sched_env = dict(env, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0")
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=sched_env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--nworkers", "1",
                 "--no-dashboard", "--host", "127.0.0.1"], env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout="5s") as c:
                    c.wait_for_workers(2, timeout=max(1.0, deadline - time.monotonic()))
                    break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        yield address
    finally:
        for p in procs:  # all at once, then wait for each
            if p.poll() is None:
                p.terminate()
        for p in reversed(procs):
            _stop(p)


@pytest.fixture(scope="module")
def study_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("study") / "tiny.toml"
    path.write_text(STUDY, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def serial_rows(study_file: Path, tmp_path_factory: pytest.TempPathFactory
                ) -> list[dict[str, Any]]:
    """The uninterrupted reference, in this process (it also warms numba's disk cache)."""
    out = tmp_path_factory.mktemp("serial") / "sweep"
    outcome = run_study(load_study(study_file), out, serial=True, progress=False)
    assert outcome.ran == N_RUNS and not outcome.interrupted
    return list(read_rows(out).to_pylist())


def _assert_same(rows: list[dict[str, Any]], reference: list[dict[str, Any]]) -> None:
    assert [r["run_index"] for r in rows] == list(range(N_RUNS))
    for r, ref in zip(rows, reference, strict=True):
        assert compare_row(ref, r) == []
    # a real row: finished runs with metrics
    assert all(r["status"] == "ok" and r["leg_rms_error_m"] > 0 for r in rows)


def test_rows_on_a_real_cluster_equal_the_serial_run(
        scheduler: str, study_file: Path, serial_rows: list[dict[str, Any]],
        tmp_path: Path) -> None:
    out = tmp_path / "dask"
    code = main(["sweep", "run", str(study_file), "--out", str(out), "--scheduler", scheduler,
                 "--no-progress"])
    assert code == 0
    rows = read_rows(out).to_pylist()
    _assert_same(rows, serial_rows)
    workers = {r["worker"] for r in rows}
    assert all(w.startswith("tcp://127.0.0.1:") for w in workers)
    assert len(workers) == 2  # both workers ran runs
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["stewart_version"] == stewart.__version__
    assert (out / "study.toml").read_bytes() == study_file.read_bytes()
    # every metric column is in the row (and not all empty)
    assert all(m in rows[0] for m in METRIC_COLUMNS)

    # rerun: a normal run folder, identical to its row
    run = tmp_path / "run7"
    assert main(["sweep", "rerun", str(out), "7", "--out", str(run)]) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["sweep"]["run_index"] == 7
    for m in ("leg_rms_error_m", "peak_leg_force_n", "leg_rms_error_last_5s_m"):
        assert summary[m] == rows[7][m]
    assert (run / "figure7.png").stat().st_size > 0 and (run / "timeseries.csv").exists()


def test_client_killed_half_way_then_resumed(
        scheduler: str, study_file: Path, serial_rows: list[dict[str, Any]],
        tmp_path: Path) -> None:
    out = tmp_path / "killed"
    client = subprocess.Popen(
        [sys.executable, "-m", "stewart", "sweep", "run", str(study_file), "--out", str(out),
         "--scheduler", scheduler, "--no-progress", "--flush-seconds", "0"], env=_env(),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        done = 0
        while time.monotonic() < deadline and client.poll() is None:
            if (out / "sweep.json").exists():
                done = len(SweepStore(out).done_indices())
                if done >= N_RUNS // 2:
                    break
            time.sleep(0.05)
        assert client.poll() is None, client.stderr.read() if client.stderr else ""
        os.kill(client.pid, signal.SIGKILL)
        client.wait(timeout=10)
    finally:
        _stop(client)
        if client.stderr:
            client.stderr.close()
    kept = SweepStore(out).done_indices()
    assert N_RUNS // 2 <= len(kept) < N_RUNS  # killed half way, not after the end
    assert main(["sweep", "resume", str(out), "--scheduler", scheduler, "--no-progress"]) == 0
    _assert_same(read_rows(out).to_pylist(), serial_rows)


def test_resume_refuses_a_changed_study_and_a_shrinking_limit(
        study_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "limited"
    study = load_study(study_file)
    outcome = run_study(study, out, serial=True, progress=False, limit=2)
    assert outcome.ran == 2 and outcome.total == 2
    assert main(["sweep", "resume", str(out), "--serial", "--no-progress", "--limit", "1"]) == 1
    # the same limit again runs nothing; a larger one grows it
    assert main(["sweep", "resume", str(out), "--serial", "--no-progress"]) == 0
    assert len(SweepStore(out).done_indices()) == 2
    assert main(["sweep", "resume", str(out), "--serial", "--no-progress", "--limit", "3"]) == 0
    assert SweepStore(out).done_indices() == {0, 1, 2}
    assert json.loads((out / "sweep.json").read_text())["limit"] == 3
    # a study edited in the folder no longer matches its hash
    stored = out / "study.toml"
    stored.write_bytes(stored.read_bytes() + b"\n# edited\n")
    with pytest.raises(StudyError, match="no longer matches"):
        SweepStore(out).study()
    assert main(["sweep", "resume", str(out), "--serial", "--no-progress"]) == 1
    # a new run refuses the existing folder and points at resume
    assert main(["sweep", "run", str(study_file), "--out", str(out), "--serial"]) == 1


def test_resume_refuses_another_package_version(study_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "old"
    run_study(load_study(study_file), out, serial=True, progress=False, limit=1)
    meta = json.loads((out / "sweep.json").read_text())
    meta["stewart_version"] = "0.0.1"
    (out / "sweep.json").write_text(json.dumps(meta))
    with pytest.raises(stewart.errors.InputError, match=r"stewart 0\.0\.1.*this is stewart"):
        SweepStore(out).study()


def test_worker_version_mismatch_is_refused_with_both_versions(scheduler: str) -> None:
    from distributed import Client

    with Client(scheduler, timeout="10s") as client:
        assert _check_versions(client) == 2
        one = sorted(client.nthreads())[0]

        def set_version(version: str) -> None:  # sent by value (cloudpickle)
            import stewart as s

            s.__version__ = version

        # one worker whose stewart reports another version
        client.run(set_version, "9.9.9", workers=[one])
        try:
            with pytest.raises(stewart.errors.InputError,
                               match=rf"stewart {stewart.__version__}.*{one} runs 9\.9\.9"):
                _check_versions(client)
        finally:
            client.run(set_version, stewart.__version__, workers=[one])


def test_a_run_that_kills_its_worker_is_retried_once_then_recorded_as_failed(
        scheduler: str, study_file: Path, serial_rows: list[dict[str, Any]],
        tmp_path: Path) -> None:
    """Run 2 kills its worker once (the retry succeeds), run 5 every time (a failed
    row with the error); the `dask worker` nannies restart the dead workers."""
    from distributed import Client

    from stewart.sweep.runner import execute_run

    marker = tmp_path / "run2-crashed-once"

    def crashing(study: Any, index: int) -> dict[str, Any]:  # sent by value
        import os as _os

        if index == 5 or (index == 2 and not marker.exists()):
            marker.touch()
            _os._exit(17)  # the worker process dies, as on a segfault
        return execute_run(study, index)

    out = tmp_path / "crashy"
    messages: list[str] = []
    outcome = run_study(load_study(study_file), out, scheduler=scheduler, progress=False,
                        say=messages.append, task=crashing)
    rows = read_rows(out).to_pylist()
    assert [r["run_index"] for r in rows] == list(range(N_RUNS))  # nothing dropped
    failed = rows[5]
    assert failed["status"] == "failed" and "KilledWorker" in failed["error"]
    assert failed["leg_rms_error_m"] is None
    assert compare_row(serial_rows[2], rows[2]) == []  # the retry gave the real row
    # Dask cannot tell which run killed a worker: a run that was on the same
    # worker (rare: one run per worker thread) may be failed with it, never dropped
    for r, ref in zip(rows, serial_rows, strict=True):
        if r["run_index"] not in (2, 5):
            assert compare_row(ref, r) == [] or (r["status"] == "failed"
                                                  and "KilledWorker" in r["error"])
    assert outcome.failed == sum(r["status"] == "failed" for r in rows) >= 1
    assert any("run 5: failed twice" in m for m in messages)
    assert any("run 2: its worker failed" in m and "retrying" in m for m in messages)
    with Client(scheduler, timeout="10s") as c:  # the nannies brought them back
        c.wait_for_workers(2, timeout=60)
