"""``stewart import-mjcf MODEL --out DESIGN.toml``: measure a third-party MJCF model.

Reads a MuJoCo model the project did not write (a CAD export, another lab's
file), finds its platform and legs from the topology and the actuators (not
the names; legs numbered in the model's actuator order), measures the joint
centres, mass properties, friction and limits after ``mj_forward``, and writes:

* ``DESIGN.toml``: the measured design (``stewart run --design`` reads it;
  ``stewart run --plant MODEL`` measures the same design itself);
* ``DESIGN.import.json`` beside it: how far each leg is from an ideal U-P-S
  leg (non-concurrency of the axes at each end, slide tilt, lumped cardan
  mass, slide springs), the leg mass spread, the model's static leg forces
  against the analytic model's, the encoder lengths against the design's
  inverse kinematics, the closures' stretch under load, and what the analytic
  model does not hold.

The same report is printed as a table.  Existing files are refused without
``--force``.  Exit code 0; 1 if the model cannot be read as a six-legged
platform (the message says what was found).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from . import positive_float

__all__ = ["register", "add_model_arguments", "external_model_from_args", "report_path",
           "write_import_report"]

_EPILOG = """examples:
  stewart import-mjcf tests/models/b_weld_offsets.xml --out out/b.toml   # + out/b.import.json
  stewart import-mjcf lab_robot.xml --out lab.toml --platform-body top --keyframe home
  stewart run --plant tests/models/b_weld_offsets.xml     # the closed loop against it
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
    g.add_argument("--plant-timestep", type=positive_float, default=None, metavar="S",
                   help="replace the model's own timestep [s] (recorded in the summary)")


def external_model_from_args(path: Path, args: argparse.Namespace) -> Any:
    """The :class:`~stewart.plants.importer.ExternalModel` the options describe."""
    from ..plants.importer import ExternalModel

    stroke = None if args.stroke_mm is None else (args.stroke_mm[0] * 1e-3,
                                                  args.stroke_mm[1] * 1e-3)
    return ExternalModel(path=str(path), platform_body=args.platform_body,
                         keyframe=args.keyframe, actuator_force_n=args.force_limit_n,
                         actuator_speed_m_s=args.speed_limit_m_s, stroke_m=stroke,
                         timestep=getattr(args, "plant_timestep", None))


def model_arguments_given(args: argparse.Namespace) -> list[str]:
    """The third-party model options set on the command line."""
    names = ("platform_body", "keyframe", "force_limit_n", "speed_limit_m_s", "stroke_mm",
             "plant_timestep")
    return [f"--{n.replace('_', '-')}" for n in names if getattr(args, n, None) is not None]


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``import-mjcf`` command to the CLI."""
    p = subparsers.add_parser(
        "import-mjcf", help="measure a third-party MJCF model: design.toml + a report",
        description=__doc__, epilog=_EPILOG, formatter_class=formatter_class)
    p.add_argument("model", type=Path, help="the MJCF (.xml) file")
    p.add_argument("--out", type=Path, default=Path("design.toml"), metavar="DESIGN.toml",
                   help="the measured design; the report goes beside it as "
                        "DESIGN.import.json")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    add_model_arguments(p)
    p.set_defaults(func=_run)


def write_import_report(report: Any, path: Path) -> Path:
    """``import_report.json`` of an :class:`~stewart.plants.importer.ImportReport`."""
    path.write_text(json.dumps(report.to_dict(), indent=2, allow_nan=False) + "\n",
                    encoding="utf-8")
    return path


def report_path(design_path: Path) -> Path:
    """Where the import report goes beside a design file: ``NAME.import.json``."""
    return design_path.with_name(design_path.stem + ".import.json")


def _run(args: argparse.Namespace) -> int:
    from ..design import design_to_toml
    from ..plants.importer import import_mjcf
    from ..runs import check_output_file, output_file

    out: Path = args.out
    # both outputs checked before any work
    check_output_file(out, force=args.force)
    check_output_file(report_path(out), force=args.force)
    imported = import_mjcf(external_model_from_args(args.model, args))
    with output_file(out, force=args.force) as tmp:
        tmp.write_text(design_to_toml(imported.design), encoding="utf-8")
    with output_file(report_path(out), force=args.force) as tmp:
        write_import_report(imported.report, tmp)
    print(imported.report.format())
    print(imported.design.summary())
    print(f"wrote {out}, {report_path(out)}")
    return 0
