"""``stewart workspace --kind position|orientation|force``: maps, figures and data.

Writes, into ``--out`` (default ``out/workspace``):

* ``workspace_<kind>.png`` — the figure (mm / degrees / N, labelled);
* ``workspace_<kind>.json`` — the summary numbers (SI units in the keys);
* ``workspace_<kind>.npz`` — the grids (SI; ``code`` indexes ``reasons`` in the JSON);
* for ``force`` also ``force_envelope_paper.png/.json/.npz``: the leg-force
  envelope along the paper's trajectory (statics).

and prints the key numbers (volume, ranges, peak force).  The CLI speaks mm
and degrees; the library and the files speak SI.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]

_EPILOG = """examples:
  stewart workspace --kind position --out out/ws                  # volume + slices, 5 mm grid
  stewart workspace --kind position --orientation 10 0 0          # at roll 10 deg
  stewart workspace --kind orientation --position 0 0 320         # ranges at z = 320 mm
  stewart workspace --kind force --payload-kg 2 --payload-com 0 0 50
  stewart workspace --kind force --design my_design.toml --resolution 10
"""


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    """Add the ``workspace`` command to the CLI."""
    p = subparsers.add_parser(
        "workspace", help="map the position, orientation or force workspace",
        description="Map the workspace of a design: every pose on a grid is checked against "
                    "every limit (stroke, joint cones, leg clearance, singularity); the force "
                    "map solves the statics (J^-1)^T F = W over the position workspace.",
        epilog=_EPILOG, formatter_class=formatter_class)
    p.add_argument("--kind", choices=("position", "orientation", "force"), default="position",
                   help="which map")
    p.add_argument("--design", type=Path, default=None,
                   help="design TOML file (default: the paper design)")
    p.add_argument("--out", type=Path, default=Path("out/workspace"), help="output directory")
    p.add_argument("--resolution", type=float, default=None, metavar="MM",
                   help="grid spacing [mm] for position/force (default 5 for position, "
                        "10 for force)")
    p.add_argument("--orientation", type=float, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("ROLL", "PITCH", "YAW"),
                   help="fixed orientation [deg] (position/force); base orientation "
                        "(orientation)")
    p.add_argument("--position", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="position [mm] for the orientation workspace (default: home)")
    p.add_argument("--step", type=float, default=0.5, metavar="DEG",
                   help="angle step [deg] of the orientation scan and roll-pitch map")
    p.add_argument("--z-levels", type=float, nargs="+", default=None, metavar="MM",
                   help="heights [mm] of the x-y slices (default: five across the workspace)")
    p.add_argument("--payload-kg", type=float, default=1.0, metavar="KG",
                   help="tool/payload mass [kg] (force)")
    p.add_argument("--payload-com", type=float, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("X", "Y", "Z"), help="payload COM in the platform frame [mm]")
    p.add_argument("--wrench", type=float, nargs=6, default=(0.0,) * 6,
                   metavar=("FX", "FY", "FZ", "MX", "MY", "MZ"),
                   help="extra external wrench on the platform [N, N m], base frame, moment "
                        "about the platform origin")
    p.add_argument("--no-leg-weight", action="store_true",
                   help="leave the legs' own weight out of the statics")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _write(out: Path, stem: str, summary: dict[str, Any], arrays: dict[str, Any]) -> None:
    import numpy as np

    from ..workspace import REASONS

    summary = dict(summary, reasons=list(REASONS))
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n",
                                      encoding="utf-8")
    np.savez_compressed(out / f"{stem}.npz", **arrays)


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..design import load_design, paper_design
    from ..errors import InputError

    design = paper_design() if args.design is None else load_design(args.design)
    values = [*args.orientation, *args.payload_com, *args.wrench, args.payload_kg, args.step]
    if args.resolution is not None:
        values.append(args.resolution)
    if args.position is not None:
        values += list(args.position)
    if args.z_levels is not None:
        values += list(args.z_levels)
    if not all(math.isfinite(v) for v in values):
        raise InputError("every numeric option must be finite")
    if args.resolution is not None and args.resolution <= 0:
        raise InputError(f"--resolution must be > 0 mm, got {args.resolution}")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    progress = sys.stderr.isatty() and not args.no_progress
    orientation = np.radians(args.orientation)
    z_levels = None if args.z_levels is None else [z * 1e-3 for z in args.z_levels]
    if args.kind == "position":
        return _position(design, args, out, orientation, z_levels, progress)
    if args.kind == "orientation":
        return _orientation(design, args, out, orientation, progress)
    return _force(design, args, out, orientation, z_levels, progress)


def _position(design: Any, args: argparse.Namespace, out: Path, orientation: Any,
              z_levels: Any, progress: bool) -> int:
    import numpy as np

    from ..plots.workspace import plot_position_workspace
    from ..workspace import position_workspace

    h = (args.resolution if args.resolution is not None else 5.0) * 1e-3
    ws = position_workspace(design, orientation=orientation, resolution=h, z_levels=z_levels,
                            progress=progress)
    plot_position_workspace(ws, out / "workspace_position.png")
    _write(out, "workspace_position", ws.to_json_dict(), ws.arrays())
    ext = ws.extent * 1e3
    print(f"position workspace of '{design.name}' at roll/pitch/yaw "
          f"{np.round(args.orientation, 3).tolist()} deg, grid {h * 1e3:g} mm:")
    print(f"  volume   {ws.volume * 1e6:.1f} ± {ws.volume_error * 1e6:.1f} cm^3 "
          f"({ws.n_valid} valid points)")
    for a, name in enumerate("xyz"):
        print(f"  {name} range  {ext[a, 0]:.1f} … {ext[a, 1]:.1f} mm")
    limiting = {k: v for k, v in ws.limiting.items() if k != "ok"}
    print(f"  limited by (grid points): {limiting}")
    print(f"  wrote {out}/workspace_position.{{png,json,npz}}")
    return 0


def _orientation(design: Any, args: argparse.Namespace, out: Path, orientation: Any,
                 progress: bool) -> int:
    import numpy as np

    from ..plots.workspace import plot_orientation_workspace
    from ..workspace import orientation_workspace

    if args.step <= 0:
        from ..errors import InputError

        raise InputError(f"--step must be > 0 deg, got {args.step}")
    pos = None if args.position is None else np.asarray(args.position) * 1e-3
    ow = orientation_workspace(design, position=pos, orientation=orientation,
                               step=math.radians(args.step), progress=progress)
    plot_orientation_workspace(ow, out / "workspace_orientation.png")
    _write(out, "workspace_orientation", ow.to_json_dict(), ow.arrays())
    p = ow.position * 1e3
    print(f"orientation workspace of '{design.name}' at x, y, z = "
          f"{p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f} mm (each axis alone):")
    for rng in ow.ranges.values():
        print(f"  {rng.axis:5s}  {math.degrees(rng.lower):+7.2f} … "
              f"{math.degrees(rng.upper):+7.2f} deg  (limited by {rng.lower_reason} / "
              f"{rng.upper_reason})")
    print(f"  roll-pitch map: valid area {math.degrees(1) ** 2 * ow.map_area:.0f} deg^2")
    print(f"  wrote {out}/workspace_orientation.{{png,json,npz}}")
    return 0


def _force(design: Any, args: argparse.Namespace, out: Path, orientation: Any, z_levels: Any,
           progress: bool) -> int:
    import numpy as np

    from ..plots.workspace import plot_force_envelope, plot_force_workspace
    from ..trajectory import paper_reference
    from ..workspace import Payload, force_envelope, force_workspace

    h = (args.resolution if args.resolution is not None else 10.0) * 1e-3
    payload = Payload(mass=args.payload_kg, com=np.asarray(args.payload_com) * 1e-3,
                      wrench=np.asarray(args.wrench))
    legs = not args.no_leg_weight
    fw = force_workspace(design, orientation=orientation, payload=payload, include_legs=legs,
                         resolution=h, z_levels=z_levels, progress=progress)
    plot_force_workspace(fw, out / "workspace_force.png")
    _write(out, "workspace_force", fw.to_json_dict(), fw.arrays())
    t = np.linspace(0.0, 10.0, 2001)
    env = force_envelope(design, t, paper_reference(design.home_pose), payload=payload,
                         include_legs=legs)
    plot_force_envelope(env, out / "force_envelope_paper.png",
                        title="Static leg forces along the paper's trajectory (eqs. 33-34)")
    _write(out, "force_envelope_paper", env.to_json_dict(),
           {"t_s": env.times, "forces_n": env.forces})
    pk = fw.peak_pose
    print(f"force workspace of '{design.name}' (statics, payload {payload.mass:g} kg"
          f"{', legs included' if legs else ''}), grid {h * 1e3:g} mm:")
    print(f"  at home            {np.round(fw.home_forces, 3).tolist()} N")
    print(f"  peak max |F|       {fw.peak_force:.1f} N on leg {fw.peak_leg} at x, y, z = "
          f"{pk[0] * 1e3:.1f}, {pk[1] * 1e3:.1f}, {pk[2] * 1e3:.1f} mm")
    print(f"  actuator limit     {fw.force_limit:g} N; valid volume above it "
          f"{fw.over_limit_volume * 1e6:.1f} of {fw.volume * 1e6:.1f} cm^3")
    print(f"  paper trajectory   leg forces {env.minimum.min():.1f} … {env.maximum.max():.1f} N"
          f" (statics), peak |F| {env.peak_abs:.1f} N")
    print(f"  wrote {out}/workspace_force.{{png,json,npz}} and "
          f"{out}/force_envelope_paper.{{png,json,npz}}")
    return 0
