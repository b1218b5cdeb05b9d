"""``stewart export-mjcf FILE``: write the MuJoCo model of a design.

The file is the exact MJCF the MuJoCo plant simulates (assembled at the home
pose, stiff closures, SI units) and opens in MuJoCo's own viewer:
``python -m mujoco.viewer --mjcf FILE``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register"]

_EPILOG = """examples:
  stewart export-mjcf out/stewart.xml                          # default design
  stewart export-mjcf out/mine.xml --design my_design.toml --base-joint spherical
  python -m mujoco.viewer --mjcf out/stewart.xml               # look at it
"""


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``export-mjcf`` command to the CLI."""
    p = subparsers.add_parser(
        "export-mjcf", help="write the MuJoCo (MJCF) model of a design",
        description="Write the MJCF model that the MuJoCo plant simulates (generated from the "
                    "design, assembled at its home pose). It loads in MuJoCo's viewer: "
                    "python -m mujoco.viewer --mjcf FILE",
        epilog=_EPILOG, formatter_class=formatter_class)
    p.add_argument("file", type=Path, help="output XML file")
    p.add_argument("--design", type=Path, default=None,
                   help="design TOML file (default: the paper design)")
    p.add_argument("--base-joint", choices=("universal", "spherical"), default="universal",
                   help="base joint model: two hinges (universal) or a ball (spherical)")
    p.add_argument("--timestep-ms", type=float, default=1.0, metavar="MS",
                   help="MuJoCo integration step [ms]")
    p.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..design import load_design, paper_design
    from ..errors import InputError
    from ..plants.mujoco import export_mjcf

    out: Path = args.file
    if out.exists() and not args.force:
        raise InputError(f"{out} exists; pass --force to overwrite it")
    design = paper_design() if args.design is None else load_design(args.design)
    out.parent.mkdir(parents=True, exist_ok=True)
    export_mjcf(design, out, base_joint=args.base_joint, timestep=args.timestep_ms * 1e-3)
    print(f"wrote {out} ({args.base_joint} base joints, {args.timestep_ms:g} ms step); "
          f"view it with: python -m mujoco.viewer --mjcf {out}")
    return 0
