"""``stewart import-mjcf MODEL``: measure a third-party MJCF model of a platform.

Reads a MuJoCo model the project did not write (a CAD export, another lab's
file), finds its legs and platform from the topology (not the names),
measures the joint centres, mass properties, friction and limits after
``mj_forward``, and writes the run folder ``--out`` with:

* ``design.toml``: the measured design (``stewart run --design`` reads it, and
  ``stewart run --mjcf MODEL`` uses it by default);
* ``import_report.json``: how far each leg is from an ideal U-P-S leg (axis
  offsets, slide tilt), the mass spread, the model's static leg forces against
  the analytic model's, the encoder lengths against the design's inverse
  kinematics, the closures' stretch under load, and what the analytic model
  does not hold;
* ``manifest.json``.

The same report is printed.  Exit code 0; 1 if the model cannot be read as a
six-legged platform (the message says what was found).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from . import positive_float

__all__ = ["register", "add_model_arguments", "external_model_from_args"]

_EPILOG = """examples:
  stewart import-mjcf examples/models/hexapod_cardan.xml --out out/import
  stewart import-mjcf lab_robot.xml --platform-body top --force-limit-n 250
  stewart run --mjcf examples/models/hexapod_cardan.xml       # the closed loop against it
exit code: 0 imported, 1 an error (not a six-legged platform, unreadable file, ...), 2 usage
"""


def add_model_arguments(p: argparse.ArgumentParser) -> None:
    """The options that say what a third-party model does not (shared with ``stewart run``)."""
    g = p.add_argument_group("third-party model (MJCF)")
    g.add_argument("--platform-body", default=None, metavar="NAME",
                   help="a body of the moving platform, if the topology does not tell")
    g.add_argument("--keyframe", default=None, metavar="NAME",
                   help="the model's keyframe that is its home (default: qpos0)")
    g.add_argument("--force-limit-n", type=positive_float, default=None, metavar="N",
                   help="leg force limit [N] when the actuators give none")
    g.add_argument("--speed-limit-m-s", type=positive_float, default=None, metavar="M_S",
                   help="leg speed limit [m/s] (MuJoCo models carry none; default 0.5)")
    g.add_argument("--stroke-mm", type=positive_float, nargs=2, default=None,
                   metavar=("MIN", "MAX"), help="leg length range [mm] for slides without a range")


def external_model_from_args(path: Path, args: argparse.Namespace) -> Any:
    """The :class:`~stewart.plants.importer.ExternalModel` the options describe."""
    from ..plants.importer import ExternalModel

    stroke = None if args.stroke_mm is None else (args.stroke_mm[0] * 1e-3,
                                                  args.stroke_mm[1] * 1e-3)
    return ExternalModel(path=str(path), platform_body=args.platform_body,
                         keyframe=args.keyframe, actuator_force_n=args.force_limit_n,
                         actuator_speed_m_s=args.speed_limit_m_s, stroke_m=stroke)


def model_arguments_given(args: argparse.Namespace) -> list[str]:
    """The third-party model options set on the command line."""
    names = ("platform_body", "keyframe", "force_limit_n", "speed_limit_m_s", "stroke_mm")
    return [f"--{n.replace('_', '-')}" for n in names if getattr(args, n, None) is not None]


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``import-mjcf`` command to the CLI."""
    p = subparsers.add_parser(
        "import-mjcf", help="measure a third-party MJCF model: design.toml + a report",
        description=__doc__, epilog=_EPILOG, formatter_class=formatter_class)
    p.add_argument("model", type=Path, help="the MJCF (.xml) file")
    p.add_argument("--out", type=Path, default=Path("out/import"),
                   help="the run folder for design.toml and import_report.json")
    p.add_argument("--force", action="store_true",
                   help="replace --out even if it is a non-empty folder that is not a run folder")
    add_model_arguments(p)
    p.set_defaults(func=_run)


def write_import_report(report: Any, path: Path) -> Path:
    """``import_report.json`` of an :class:`~stewart.plants.importer.ImportReport`."""
    path.write_text(json.dumps(report.to_dict(), indent=2, allow_nan=False) + "\n",
                    encoding="utf-8")
    return path


def _run(args: argparse.Namespace) -> int:
    from ..design import save_design
    from ..plants.importer import import_mjcf
    from ..runs import RunFolder

    folder = RunFolder(args.out, command=getattr(args, "argv", ["stewart", *sys.argv[1:]]),
                       force=args.force)
    src = external_model_from_args(args.model, args)
    if not args.model.is_file():
        raise InputError(f"the model file {args.model} does not exist (or is not a file)")
    imported = import_mjcf(src)
    with folder as run:
        save_design(imported.design, run.path / "design.toml")
        write_import_report(imported.report, run.path / "import_report.json")
    print(imported.report.format())
    print(imported.design.summary())
    final: Path = args.out
    print(f"wrote {final / 'design.toml'}, {final / 'import_report.json'}, "
          f"{final / 'manifest.json'}")
    return 0
