"""``stewart design show [FILE]`` and ``stewart design export FILE``.

``show`` prints the design's summary plus derived numbers (home leg lengths,
static forces at home, home margins, and whether the paper's trajectory is
valid and how much of each limit it uses).  ``export`` writes the default
design (or ``--from FILE``) as an editable TOML file.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register", "describe_design"]

_EPILOG = """examples:
  stewart design show                       # the default (paper) design
  stewart design show my_design.toml        # a design file
  stewart design export my_design.toml      # write the default as editable TOML
  stewart design export new.toml --from my_design.toml --force
"""


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``design`` command to the CLI."""
    parser = subparsers.add_parser(
        "design", help="show or export a platform design",
        description="Show a platform design with derived numbers, or export it as TOML "
                    "(SI units; the keys name their units).",
        epilog=_EPILOG, formatter_class=formatter_class)
    actions = parser.add_subparsers(dest="design_action", metavar="ACTION")
    show = actions.add_parser(
        "show", help="print a design summary and derived numbers",
        description="Print the design's summary, home leg lengths, static forces at home "
                    "and whether the paper's trajectory (eqs. 33-34) is valid on it.",
        epilog="example:\n  stewart design show my_design.toml", formatter_class=formatter_class)
    show.add_argument("file", nargs="?", type=Path, default=None,
                      help="design TOML file (default: the paper design)")
    show.set_defaults(func=_show)
    export = actions.add_parser(
        "export", help="write a design as editable TOML",
        description="Write the default design (or the one read with --from) to FILE as TOML.",
        epilog="example:\n  stewart design export my_design.toml", formatter_class=formatter_class)
    export.add_argument("file", type=Path, help="output TOML file")
    export.add_argument("--from", dest="source", type=Path, default=None,
                        help="design TOML to read instead of the default")
    export.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    export.set_defaults(func=_export)

    def _help(_args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(func=_help)


def _load(path: Path | None) -> Any:
    from ..design import load_design, paper_design

    return paper_design() if path is None else load_design(path)


def describe_design(design: Any) -> str:
    """The summary of ``design`` plus derived numbers (human text, mm/deg/N)."""
    import numpy as np

    from ..trajectory import paper_reference
    from ..workspace import (
        NO_PAYLOAD,
        Payload,
        characteristic_length,
        check_pose,
        limit_usage,
        static_leg_forces,
    )

    home = design.home_pose
    f_plat = static_leg_forces(design, home, NO_PAYLOAD, include_legs=False)
    f_legs = static_leg_forces(design, home, NO_PAYLOAD, include_legs=True)
    f_tool = static_leg_forces(design, home, Payload(), include_legs=True)
    chk = check_pose(design, home)
    lim = chk.limits
    q = lim.singularity_threshold + float(chk.margins["singularity"])
    lines = [design.summary(), "", "derived at the home pose:"]
    lines.append(f"  static force, platform only       {_forces(f_plat)}")
    lines.append(f"  static force, platform + legs     {_forces(f_legs)}")
    lines.append(f"  ... + 1 kg tool at the centre     {_forces(f_tool)}")
    lines.append(f"  singularity measure q             {q:.4f} (threshold "
                 f"{lim.singularity_threshold:g}, L = {characteristic_length(design) * 1e3:.1f}"
                 " mm)")
    lines.append(f"  home pose check                   {chk.reason()}")
    ref = paper_reference(home)
    t = np.linspace(0.0, 10.0, 5001)
    usage = limit_usage(design, ref.sample(t).pose)
    verdict = "VALID" if usage.n_invalid == 0 else "NOT valid"
    lines += ["", f"paper trajectory (eqs. 33-34, ramped in from home, 10 s): {verdict}",
              usage.summary()]
    return "\n".join(lines)


def _forces(f: Any) -> str:
    import numpy as np

    arr = np.asarray(f)
    if np.allclose(arr, arr[0], rtol=1e-9, atol=1e-9):
        return f"{arr[0]:.3f} N per leg"
    return "[" + ", ".join(f"{v:.3f}" for v in arr) + "] N"


def _show(args: argparse.Namespace) -> int:
    design = _load(args.file)
    print(describe_design(design))
    return 0


def _export(args: argparse.Namespace) -> int:
    from ..design import load_design, save_design
    from ..errors import InputError

    out: Path = args.file
    if out.exists() and not args.force:
        raise InputError(f"{out} exists; pass --force to overwrite it")
    design = _load(args.source)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_design(design, out)
    back = load_design(out)  # what we wrote must read back as the same design
    if back.replace(name=design.name) != design:
        raise InputError(f"{out} does not read back as the exported design")
    source = "the default design" if args.source is None else str(args.source)
    print(f"wrote {out} ({source}); edit it and run: stewart design show {out}")
    return 0
