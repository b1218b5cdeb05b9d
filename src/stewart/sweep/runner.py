"""Run a study's runs on Dask distributed (or in this process) into a sweep folder.

* **Where**: a ``LocalCluster`` by default (one single-threaded worker process
  per core, no dashboard unless asked), or an existing scheduler
  (``scheduler="tcp://HOST:PORT"``, also ``DASK_SCHEDULER_ADDRESS``), the same
  client code either way.  Before anything is submitted every worker's stewart
  version must equal the client's.
* **What a task is**: :func:`execute_run` — the study (sent with each task) and a
  run index in, one row out.  A run is a pure function of the two (its seeds
  come from the index, :mod:`stewart.sweep.study`), so a row does not depend
  on the worker.  A run that raises is a row with ``status = "error"``; a run
  whose worker dies is submitted once more, and if it fails again it is a row
  with ``status = "failed"`` and the error — never dropped.
* **Results**: rows are flushed to a new Parquet part every few seconds
  (:class:`~stewart.sweep.store.SweepStore`), so a killed client loses at most
  the unflushed rows, which ``resume`` runs again.
* **Ctrl-C** stops submitting, cancels the runs in flight (they are not
  rows: ``resume`` runs them), writes every finished row and returns.

docs/sweeps.md has the user's view.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError, StewartError
from .store import METRIC_COLUMNS, SweepStore
from .study import Study

__all__ = ["DaskMap", "SweepOutcome", "execute_run", "simulate", "run_study", "resume_study",
           "worker_versions", "FLUSH_SECONDS"]

#: Rows are written to a new part at least this often while runs finish [s].
FLUSH_SECONDS = 2.0
#: ... or when this many rows wait.
FLUSH_ROWS = 256


@dataclass(frozen=True)
class SweepOutcome:
    """What one ``run``/``resume`` did: the folder, the counts, how it ended."""

    path: Path
    total: int
    done_before: int
    ran: int
    failed: int
    errors: int
    diverged: int
    interrupted: bool
    cancelled: tuple[int, ...] = ()
    wall_s: float = 0.0


# ------------------------------------------------------------------ one run


def simulate(study: Study, index: int) -> tuple[Any, Any, Any]:
    """Run ``index`` of ``study``: ``(config, SimulationResult, supervisor or None)``."""
    from ..loop import run_closed_loop

    config = study.build(index)
    if study.settings["study.supervise"]:
        from ..experiments import supervised_run

        result, sup = supervised_run(config)
        return config, result, sup
    return config, run_closed_loop(config, progress=False), None


def _worker_name() -> str:
    if "distributed" in sys.modules:
        from distributed import get_worker

        try:
            return str(get_worker().address)
        except ValueError:  # not inside a worker
            pass
    return f"local:{os.getpid()}"


def _value(v: Any) -> Any:
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    return float(v)


def row_from_summary(study: Study, index: int, summary: Mapping[str, Any] | None,
                     *, first_fault: str | None = None, status: str | None = None,
                     error: str | None = None, wall: float | None = None) -> dict[str, Any]:
    """The store's row of run ``index`` (factor values, every metric, the outcome)."""
    noise_seed, joint_seed = study.run_seeds(index)
    row: dict[str, Any] = {"run_index": index,
                           **{k: _value(v) for k, v in study.factor_values(index).items()},
                           "noise_seed": noise_seed, "joint_seed": joint_seed,
                           "worker": _worker_name(), "wall_time_s": wall,
                           "error": error, "first_fault": first_fault}
    s = summary or {}
    for m in METRIC_COLUMNS:
        v = s.get(m)
        row[m] = None if v is None else float(v)
    row["diverged"] = bool(s.get("diverged", False)) if summary is not None else None
    reasons = s.get("diverged_reasons") or []
    row["diverged_reasons"] = "; ".join(map(str, reasons)) if reasons else None
    row["plant"] = s.get("plant")
    row["controller"] = s.get("controller")
    row["status"] = status or ("diverged" if row["diverged"] else "ok")
    return row


def first_fault(sup: Any) -> str | None:
    """The supervisor's first fault or stop, as ``"reason at t = … s: message"``."""
    if sup is None:
        return None
    for ev in sup.events:
        if getattr(ev, "is_fault", False) or ev.to_state.value in ("SAFE_STOP", "FAULT"):
            return f"{ev.reason.value} at t = {float(ev.time):.4f} s: {ev.message}"
    return None


def execute_run(study: Study, index: int) -> dict[str, Any]:
    """One run → its row (the task every worker runs; never raises for a run's own error)."""
    t0 = time.perf_counter()
    try:
        _, result, sup = simulate(study, index)
    except StewartError as exc:  # refused before motion, a bad configuration
        return row_from_summary(study, index, None, status="error",
                                error=f"{type(exc).__name__}: {exc}",
                                wall=time.perf_counter() - t0)
    summary = result.summary()
    return row_from_summary(study, index, summary, first_fault=first_fault(sup),
                            wall=float(result.wall_time_s))


def _failed_row(study: Study, index: int, error: str) -> dict[str, Any]:
    row = row_from_summary(study, index, None, status="failed", error=error)
    row["worker"] = None
    return row


# ------------------------------------------------------------------ Dask


def _stewart_version() -> str:
    from .. import __version__

    return __version__


def worker_versions(client: Any) -> dict[str, str]:
    """Every worker's stewart version, by worker address."""
    return dict(client.run(_stewart_version))


def _check_versions(client: Any) -> int:
    from .. import __version__

    versions = worker_versions(client)
    if not versions:
        raise InputError(f"the Dask cluster at {client.scheduler.address} has no workers; "
                         "start some (`dask worker ADDRESS`) and try again")
    bad = {w: v for w, v in versions.items() if v != __version__}
    if bad:
        listed = ", ".join(f"{w} runs {v}" for w, v in sorted(bad.items()))
        raise InputError(f"every Dask worker must run this client's stewart {__version__}, "
                         f"but {listed}; install the same version on every worker")
    return len(versions)


class _Cluster:
    """A Dask client on a new LocalCluster or an existing scheduler (closed on exit)."""

    def __init__(self, scheduler: str | None, workers: int | None, dashboard: bool) -> None:
        self.scheduler = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
        self.workers = workers
        self.dashboard = dashboard
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Any:
        import logging

        try:
            import dask
            from distributed import Client, LocalCluster
        except ModuleNotFoundError as exc:
            from ..errors import DependencyError

            raise DependencyError(f"sweeps run on Dask distributed, which is not installed "
                                  f"({exc}); pip install 'stewart[sweep]', or pass --serial"
                                  ) from exc

        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout="20s")
            except OSError as exc:
                raise InputError(f"cannot reach the Dask scheduler {self.scheduler}: {exc}; "
                                 "check the address (tcp://HOST:PORT) and that it runs") from exc
            return self.client
        n = self.workers or os.cpu_count() or 1
        # One failure per task on our own cluster: the client retries a run
        # whose worker died itself, once (an existing cluster keeps its own
        # setting, which a client cannot change).
        with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                        dashboard_address=":8787" if self.dashboard else None,
                                        silence_logs=logging.ERROR)
        self.client = Client(self.cluster)
        return self.client

    def __exit__(self, *exc: Any) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


class DaskMap:
    """``executor.map`` over Dask: the one engine for many runs.

    ``with DaskMap(workers=2) as ex: ex.map(fn, items)`` runs ``fn`` on each
    item on a new LocalCluster (or ``scheduler``) and returns the results in
    order — what :func:`stewart.experiments.compare_controllers` takes as its
    ``executor`` (``stewart compare --jobs N``).
    """

    def __init__(self, *, workers: int | None = None, scheduler: str | None = None) -> None:
        self._cluster = _Cluster(scheduler, workers, dashboard=False)
        self.client: Any = None

    def __enter__(self) -> DaskMap:
        self.client = self._cluster.__enter__()
        _check_versions(self.client)
        return self

    def __exit__(self, *exc: Any) -> None:
        self._cluster.__exit__(*exc)

    def map(self, fn: Callable[[Any], Any], items: Any) -> Iterator[Any]:
        futures = self.client.map(fn, list(items), pure=False)
        return iter(self.client.gather(futures))


# ------------------------------------------------------------------ the driver


class _Writer:
    """Buffers finished rows and flushes them as parts; counts outcomes."""

    def __init__(self, store: SweepStore, study: Study, bar: Any, flush_s: float) -> None:
        self.store, self.study, self.bar, self.flush_s = store, study, bar, flush_s
        self.buffer: list[dict[str, Any]] = []
        self.last = time.monotonic()
        self.ran = self.failed = self.errors = self.diverged = 0

    def add(self, row: dict[str, Any]) -> None:
        self.buffer.append(row)
        self.ran += 1
        self.failed += row["status"] == "failed"
        self.errors += row["status"] == "error"
        self.diverged += row["status"] == "diverged"
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed + self.errors, diverged=self.diverged,
                                 refresh=False)
        if len(self.buffer) >= FLUSH_ROWS or time.monotonic() - self.last >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        self.store.write_part(self.study, self.buffer)
        self.buffer = []
        self.last = time.monotonic()


def _serial(study: Study, todo: Sequence[int], writer: _Writer, task: Task) -> None:
    for index in todo:
        writer.add(task(study, index))


#: What a worker runs for one index: ``(study, index) -> row``.
Task = Callable[[Study, int], dict[str, Any]]


def _failure(fut: Any) -> str:
    """What ended a future that did not finish (an error, or a cancel by the cluster)."""
    if fut.status == "cancelled":
        return "cancelled by the cluster (its worker or its data was lost)"
    try:
        exc = fut.exception()
    except Exception as err:  # noqa: BLE001 - whatever the future says is the reason
        exc = err
    return f"{type(exc).__name__}: {exc}"


def _distributed(client: Any, study: Study, todo: Sequence[int], writer: _Writer,
                 say: Callable[[str], None], task: Task) -> tuple[int, ...]:
    """Submit ``todo`` with a bounded window; returns the runs cancelled by Ctrl-C."""
    from distributed import as_completed

    # One run in flight per *live* worker thread: a run queued behind one that
    # kills its worker would die with it (and count against its own retry).
    # While a dead worker's nanny restarts it, the survivors have fewer
    # threads than runs in flight would be, and the scheduler would queue a
    # run (often the retry) behind the one that kills: so the window is the
    # cluster's thread count at each submission (a scheduler round trip of
    # milliseconds against runs of seconds), at least one so that a cluster
    # with no worker yet still has a run waiting on the scheduler.
    # The study goes with every task (a few kB), not scattered once: scattered
    # data dies with the workers that hold it, and a run's retry must not
    # depend on which workers survived.
    pending: Iterator[int] = iter(todo)
    retries: list[int] = []  # runs whose worker died once, before new ones
    inflight: dict[str, tuple[int, int, Any]] = {}
    queue = as_completed()
    token = f"{os.getpid()}-{time.time_ns()}"

    def submit(index: int, attempt: int) -> None:
        fut = client.submit(task, study, index, key=f"stewart-run-{index}-{attempt}-"
                            f"{token}", pure=False, retries=0)
        inflight[fut.key] = (index, attempt, fut)
        queue.add(fut)

    def fill() -> None:
        window = max(sum(client.nthreads().values()), 1)
        while len(inflight) < window:
            if retries:
                # dropped once submitted: a Ctrl-C in between still lists it
                submit(retries[0], 1)
                del retries[0]
                continue
            index = next(pending, None)
            if index is None:
                return
            submit(index, 0)

    try:
        fill()
        for fut in queue:
            index, attempt, _ = inflight.pop(fut.key)
            if fut.status == "finished":
                writer.add(fut.result())
            else:
                error = _failure(fut)
                if attempt == 0:
                    say(f"run {index}: its worker failed ({error}); retrying it once")
                    retries.append(index)
                else:
                    say(f"run {index}: failed twice ({error}); recorded as failed")
                    writer.add(_failed_row(study, index, error))
            fill()
    except KeyboardInterrupt:
        cancelled = tuple(sorted({i for i, _, _ in inflight.values()} | set(retries)))
        client.cancel([f for _, _, f in inflight.values()], force=True)
        return cancelled
    return ()


def _drive(store: SweepStore, study: Study, limit: int | None, *, serial: bool,
           scheduler: str | None, workers: int | None, dashboard: bool, progress: bool,
           say: Callable[[str], None], flush_s: float, task: Task) -> SweepOutcome:
    total = study.n_runs if limit is None else min(limit, study.n_runs)
    done = store.done_indices()
    todo = [i for i in range(total) if i not in done]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=len(done & set(range(total))), unit="run",
                   file=sys.stderr, desc=study.name, smoothing=0.1, dynamic_ncols=True)
    writer = _Writer(store, study, bar, flush_s)
    t0 = time.perf_counter()
    interrupted = False
    cancelled: tuple[int, ...] = ()
    try:
        if not todo:
            pass
        elif serial:
            try:
                _serial(study, todo, writer, task)
            except KeyboardInterrupt:
                interrupted = True
        else:
            with _Cluster(scheduler, workers, dashboard) as client:
                n = _check_versions(client)
                say(f"{len(todo)} runs on {n} Dask worker(s) at {client.scheduler.address}")
                try:
                    cancelled = _distributed(client, study, todo, writer, say, task)
                except KeyboardInterrupt:
                    cancelled = ()
                interrupted = bool(cancelled) or writer.ran < len(todo)
    finally:
        writer.flush()
        if bar is not None:
            bar.close()
    if interrupted:
        what = (f"cancelled the {len(cancelled)} run(s) in flight "
                f"({', '.join(map(str, cancelled[:10]))}{' …' if len(cancelled) > 10 else ''})"
                if cancelled else "no run was in flight")
        say(f"stopped: {writer.ran} finished run(s) kept, {what}; "
            f"continue with `stewart sweep resume {store.path}`")
    return SweepOutcome(path=store.path, total=total, done_before=len(done), ran=writer.ran,
                        failed=writer.failed, errors=writer.errors, diverged=writer.diverged,
                        interrupted=interrupted, cancelled=cancelled,
                        wall_s=time.perf_counter() - t0)


def _say(message: str) -> None:
    print(f"stewart sweep: {message}", file=sys.stderr, flush=True)


def run_study(study: Study, out: str | Path, *, limit: int | None = None,
              scheduler: str | None = None, workers: int | None = None,
              dashboard: bool = False, serial: bool = False, progress: bool = True,
              say: Callable[[str], None] = _say,
              flush_seconds: float = FLUSH_SECONDS, task: Task = execute_run) -> SweepOutcome:
    """Run ``study`` (its first ``limit`` runs) into the new sweep folder ``out``.

    ``serial`` runs in this process without Dask; otherwise ``scheduler``
    (``tcp://HOST:PORT``, default ``$DASK_SCHEDULER_ADDRESS``) or a new
    ``LocalCluster`` of ``workers`` processes (default one per core).
    """
    if limit is not None and limit < 1:
        raise InputError(f"--limit must be a positive number of runs, got {limit}")
    store = SweepStore.create(out, study, limit=limit)
    try:
        return _drive(store, study, limit, serial=serial, scheduler=scheduler, workers=workers,
                      dashboard=dashboard, progress=progress, say=say,
                      flush_s=flush_seconds, task=task)
    finally:
        store.unlock()


def resume_study(out: str | Path, *, limit: int | None = None, scheduler: str | None = None,
                 workers: int | None = None, dashboard: bool = False, serial: bool = False,
                 progress: bool = True, say: Callable[[str], None] = _say,
                 flush_seconds: float = FLUSH_SECONDS, task: Task = execute_run
                 ) -> SweepOutcome:
    """Continue the sweep in ``out``: run every run below the limit that has no row.

    Refuses when the stored study no longer matches its hash or the package
    version differs; ``limit`` (default: the stored one) may only grow it.
    """
    store = SweepStore(out)
    meta = store.meta()
    store.lock()
    try:
        study = store.study()
        stored = meta.get("limit")
        if limit is not None:
            if limit < 1:
                raise InputError(f"--limit must be a positive number of runs, got {limit}")
            current = study.n_runs if stored is None else min(int(stored), study.n_runs)
            if limit < current:
                raise InputError(f"--limit {limit} would shrink the stored limit {current} of "
                                 f"{out}; a resume may only grow it (or drop --limit)")
            meta["limit"] = limit
            store.write_meta(meta)
        else:
            limit = None if stored is None else int(stored)
        return _drive(store, study, limit, serial=serial, scheduler=scheduler, workers=workers,
                      dashboard=dashboard, progress=progress, say=say,
                      flush_s=flush_seconds, task=task)
    finally:
        store.unlock()
