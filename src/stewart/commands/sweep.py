"""``stewart sweep``: studies of many runs on Dask, resumable, with reports.

``sweep run STUDY.toml --out DIR`` runs a study file (docs/sweeps.md) on a
Dask ``LocalCluster`` (one single-threaded worker per core) or on an existing
cluster (``--scheduler tcp://HOST:PORT`` or ``$DASK_SCHEDULER_ADDRESS``) and
writes one Parquet row per run into DIR as runs finish.  ``sweep resume DIR``
continues a stopped or killed sweep (no lost, no duplicated rows);
``sweep report DIR`` writes figures and ``report.md`` into DIR; ``sweep rerun
DIR INDEX --out RUN`` replays one run as a normal run folder.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from . import non_negative_int, positive_int

__all__ = ["register"]

EPILOG = """\
examples:
  stewart sweep run studies/paper-sensitivity.toml --out out/sens --limit 4
  stewart sweep resume out/sens                   # after Ctrl-C or a kill
  stewart sweep run studies/robustness.toml --out out/rob --scheduler tcp://10.0.0.5:8786
  stewart sweep report out/sens
  stewart sweep rerun out/sens 17 --out out/run17

exit codes: 0 done, 1 error, 2 usage error, 130 stopped by Ctrl-C (rows kept).
"""


def _add_engine(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="use this Dask scheduler (default $DASK_SCHEDULER_ADDRESS, else a "
                        "new LocalCluster)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--dashboard", action="store_true",
                   help="serve the LocalCluster's Dask dashboard on :8787")
    p.add_argument("--serial", action="store_true",
                   help="run in this process, without Dask (debugging, tiny studies)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--flush-seconds", type=float, default=2.0,
                   help="write finished rows as a new Parquet part at least this often [s] "
                        "(what a killed client can lose; 0: every row)")


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    p = subparsers.add_parser("sweep", help="studies of many runs on Dask: run, resume, "
                              "report, rerun", description=__doc__, epilog=EPILOG,
                              formatter_class=formatter_class)
    sub = p.add_subparsers(dest="sweep_command", metavar="SUBCOMMAND")

    r = sub.add_parser("run", help="run a study file into a new sweep folder",
                       description=__doc__, epilog=EPILOG, formatter_class=formatter_class)
    r.add_argument("study", type=Path, help="the study file (TOML, docs/sweeps.md)")
    r.add_argument("--out", type=Path, required=True, help="the new sweep folder")
    r.add_argument("--limit", type=positive_int, default=None,
                   help="run only the first N runs (resume may grow it)")
    _add_engine(r)
    r.set_defaults(func=_cmd_run)

    s = sub.add_parser("resume", help="continue a sweep folder", epilog=EPILOG,
                       formatter_class=formatter_class)
    s.add_argument("dir", type=Path, help="the sweep folder")
    s.add_argument("--limit", type=positive_int, default=None,
                   help="grow the stored limit to N runs")
    _add_engine(s)
    s.set_defaults(func=_cmd_resume)

    rep = sub.add_parser("report", help="figures and report.md into the sweep folder",
                         epilog=EPILOG, formatter_class=formatter_class)
    rep.add_argument("dir", type=Path, help="the sweep folder")
    rep.add_argument("--markdown", type=Path, default=None, metavar="FILE.md",
                     help="also write the report to FILE.md, its figures copied beside it")
    rep.set_defaults(func=_cmd_report)

    rr = sub.add_parser("rerun", help="replay one run as a normal run folder", epilog=EPILOG,
                        formatter_class=formatter_class)
    rr.add_argument("dir", type=Path, help="the sweep folder")
    rr.add_argument("index", type=non_negative_int, help="the run's run_index")
    rr.add_argument("--out", type=Path, required=True, help="the run folder to write")
    rr.add_argument("--force", action="store_true", help="replace an existing run folder")
    rr.set_defaults(func=_cmd_rerun)

    def _help(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=_help)


def _engine(args: argparse.Namespace) -> dict[str, Any]:
    return {"scheduler": args.scheduler, "workers": args.workers, "dashboard": args.dashboard,
            "serial": args.serial, "progress": not args.no_progress,
            "flush_seconds": max(0.0, args.flush_seconds)}


def _finish(outcome: Any) -> int:
    print(f"stewart sweep: {outcome.done_before + outcome.ran} of {outcome.total} runs in "
          f"{outcome.path} ({outcome.ran} now in {outcome.wall_s:.1f} s: "
          f"{outcome.diverged} diverged, {outcome.errors} refused/errored, "
          f"{outcome.failed} failed)")
    return 130 if outcome.interrupted else 0


def _cmd_run(args: argparse.Namespace) -> int:
    from ..sweep.runner import run_study
    from ..sweep.study import load_study

    study = load_study(args.study)
    print(f"stewart sweep: study {study.name!r} from {args.study}: {study.n_runs} runs "
          f"({study.n_grid} grid cells × {study.n_samples} samples)"
          + (f", limited to {min(args.limit, study.n_runs)}" if args.limit else ""))
    return _finish(run_study(study, args.out, limit=args.limit, **_engine(args)))


def _cmd_resume(args: argparse.Namespace) -> int:
    from ..sweep.runner import resume_study

    return _finish(resume_study(args.dir, limit=args.limit, **_engine(args)))


def _cmd_report(args: argparse.Namespace) -> int:
    from ..sweep.report import write_report

    paths = write_report(args.dir, markdown=args.markdown)
    print(f"stewart sweep report: wrote {', '.join(str(p) for p in paths)}")
    return 0


def _cmd_rerun(args: argparse.Namespace) -> int:
    from ..plots.figure7 import plot_figure7
    from ..runs import RunFolder
    from ..sweep.rerun import compare_row, stored_row
    from ..sweep.runner import first_fault, row_from_summary, simulate
    from ..sweep.store import SweepStore

    folder = RunFolder(args.out, command=getattr(args, "argv", ["stewart", *sys.argv[1:]]),
                       force=args.force)
    store = SweepStore(args.dir)
    study = store.study()
    row = stored_row(args.dir, args.index)
    with folder as run:
        config, result, sup = simulate(study, args.index)
        extra: dict[str, Any] = {"sweep": {"dir": str(args.dir), "run_index": args.index,
                                           "study_sha256": study.sha256,
                                           "factors": study.factor_values(args.index)}}
        if sup is not None:
            extra["supervisor"] = sup.summary()
        result.save(run.path, extra=extra)
        plot_figure7(result, run.path / "figure7.png")
        new = row_from_summary(study, args.index, result.summary(), first_fault=first_fault(sup))
    diffs = compare_row(row, new) if row is not None else None
    print(f"stewart sweep rerun: run {args.index} of {args.dir} -> {args.out} "
          f"({config.controller.name} on {config.plant})")
    if diffs is None:
        print("  the store has no row for this run yet (run or resume the sweep first)")
    elif diffs:
        print("  DIFFERS from its row: " + "; ".join(diffs))
        return 1
    else:
        print("  identical to its row (all but wall time and worker)")
    return 0
