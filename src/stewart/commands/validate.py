"""``stewart validate``: cross-validate the analytic dynamics against MuJoCo.

Runs every check of :mod:`stewart.validate`, prints the table (check, design,
measured value, threshold, samples, pass/fail), writes
``OUT/validation.json`` and exits 1 if any check fails.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register"]

_EPILOG = """examples:
  stewart validate                              # default design, full sample counts
  stewart validate --quick --out out/validate   # ~10x faster, same thresholds
  stewart validate --design my_design.toml      # a design of your own
  stewart validate --plant tests/models/b_weld_offsets.xml   # a third-party model
"""


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``validate`` command to the CLI."""
    p = subparsers.add_parser(
        "validate", help="cross-validate the dynamics against the MuJoCo plant",
        description="Check the Newton-Euler model against the rigid inverse dynamics of the "
                    "independent MuJoCo model (<= 1e-6 N), hand anchors, the power balance, "
                    "the massless-leg limit, the open-loop drift between the two plants, the "
                    "MuJoCo loop closure (<= 10 um) and end-stop overrun (<= 1.5 mm). Prints "
                    "a table, writes validation.json, exits 1 if a check fails.",
        epilog=_EPILOG, formatter_class=formatter_class)
    p.add_argument("--design", type=Path, default=None,
                   help="design TOML file (default: the paper design)")
    p.add_argument("--out", type=Path, default=Path("out/validate"),
                   help="output directory for validation.json")
    p.add_argument("--plant", default=None, metavar="MODEL.xml",
                   help="validate the design measured from this third-party MJCF model against "
                        "the model itself: leg lengths at >= 200 poses the model reaches, and "
                        "leg forces along the reference (writes external_validation.json)")
    p.add_argument("--quick", action="store_true",
                   help="fewer samples and shorter runs (same thresholds)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run_external(args: argparse.Namespace) -> int:
    import json

    from ..plants.external_validation import validate_external
    from ..plants.importer import import_mjcf
    from ..runs import output_file

    imported = import_mjcf(args.plant)
    result = validate_external(imported, poses=200, samples=20 if args.quick else 60)
    print(imported.report.format())
    print(result.table())
    with output_file(Path(args.out) / "external_validation.json", force=True) as tmp:
        tmp.write_text(json.dumps({"model": imported.report.path,
                                   "sha256": imported.report.sha256, **result.to_dict()},
                                  indent=2) + "\n", encoding="utf-8")
    print(f"wrote {Path(args.out) / 'external_validation.json'}")
    return 0


def _run(args: argparse.Namespace) -> int:
    if args.plant is not None:
        return _run_external(args)
    from ..design import load_design, paper_design
    from ..validate import run_validation, write_report

    design = paper_design() if args.design is None else load_design(args.design)
    report = run_validation(design, quick=args.quick,
                            progress=False if args.no_progress else None)
    print(report.table())
    path = write_report(report, args.out)
    print(f"wrote {path}")
    return 0 if report.passed else 1
