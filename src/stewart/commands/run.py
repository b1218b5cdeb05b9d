"""``stewart run``: the main job — the paper's experiment by default.

Paper design, eqs. 33–34 ramped in from home, MuJoCo plant, the
paper-faithful adaptive PID (docs/derivations_control.md), 10 s at 1 kHz.  Writes
``figure7.png``, ``timeseries.csv`` and ``summary.json`` to ``--out`` and
prints a summary table.

The run goes through the safety supervisor (stewart.safety,
``stewart.experiments.supervised_run``), as a surgical robot's main job
should: it checks the whole trajectory before motion and every tick during
it, and stops the platform (exit code 3) when anything goes wrong; its events
are printed as they happen and saved to ``events.json``.  On a valid
trajectory it changes nothing (the run is bit-identical to the bare one;
docs/performance.md gives its cost per tick).  ``--no-supervise`` runs the
paper's bare loop (nothing between reference and controller; the plant still
clips forces to the actuator limit and refuses non-finite ones), so a
diverging law runs to its end and the run reports it; ``--supervise`` is
accepted as an alias of the default.
``--inject NAME[@time]`` injects a fault where it really happens
(stewart.faults).

Exit code: 0 done (a run that diverged is a result: ``diverged`` in
summary.json, and a line on stderr); 1 an error; 2 a usage error; 3 the
supervisor stopped the platform (SAFE_STOP or FAULT at the end) or refused the
trajectory before motion; 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import InputError
from . import (
    MAX_CONTROL_RATE_HZ,
    add_run_folder_arguments,
    control_rate_hz,
    non_negative_int,
    positive_float,
)

if TYPE_CHECKING:
    pass

__all__ = ["register", "build_config", "format_summary", "add_controller_arguments",
           "external_default_controller",
           "add_plant_arguments", "controller_from_args", "plant_from_args", "exit_code",
           "CONTROLLERS"]

CONTROLLERS = ("paper-adaptive", "paper-as-printed", "robust-adaptive", "pid",
               "computed-torque")

EPILOG = """\
examples:
  stewart run                                  # the paper's experiment -> out/run/
  stewart run --lam 5 --out out/lam5           # λ = 5 1/s
  stewart run --plant model --controller pid   # fixed PID on the analytic model
  stewart run --units si --gamma 1e8 --k0 -300 # the same law in SI units
  stewart run --reference recorded.csv         # a pose file (t_s, x_m, ..., yaw_rad)
  stewart run --no-supervise --out out/bare   # the paper's bare loop (no supervisor)
  stewart run --inject stuck-leg:2@2 --duration 3   # SAFE_STOP, exit code 3
  stewart run --controller paper-as-printed   # the supervisor stops the law as printed (3)
  stewart run --no-supervise --controller paper-as-printed   # bare: it diverges (exit 0)
  stewart run --plant tests/models/b_weld_offsets.xml   # against a third-party model
  stewart run --mcap out/run.mcap              # also MCAP (ROS 2 messages, docs/logs.md)
  stewart run --web                            # in real time, with the live view + E-STOP
exit code: 0 done (a diverged run is a result: see summary.json), 1 error, 2 usage error,
  3 stopped by the supervisor, 130 interrupted
"""


def add_controller_arguments(p: argparse.ArgumentParser, *,
                             default: str | None = "paper-adaptive") -> None:
    """Add --controller, --gamma, --lam, --k0, --units and --model-error to ``p``
    (shared by ``stewart run`` and ``stewart teleop``; ``default=None``: the
    paper-faithful law, or :data:`EXTERNAL_DEFAULT` on a third-party model)."""
    p.add_argument("--controller", choices=CONTROLLERS, default=default,
                   help="the leg-force controller (docs/derivations_control.md; default: "
                        "paper-adaptive, or on a third-party model robust-adaptive with the "
                        "measured design's gravity fed forward, docs/external-models.md)")
    p.add_argument("--gamma", type=float, default=None,
                   help="adaptation gain γ (in --units; default 0.1 in mm, 1e8 in SI)")
    p.add_argument("--lam", type=float, default=None, help="λ of s = e + ė/λ [1/s] (10)")
    p.add_argument("--k0", type=float, default=None,
                   help="initial gains (in --units; default -0.3 in mm, -300 in SI)")
    p.add_argument("--units", choices=("mm", "si"), default="mm",
                   help="unit system of the adaptive law's γ and k")
    p.add_argument("--model-error", action="store_true",
                   help="computed torque / feedforward with a wrong model "
                        "(+20 %% platform mass, no friction)")


def add_plant_arguments(p: argparse.ArgumentParser) -> None:
    """Add --plant and the third-party model options (``stewart run`` and ``teleop``)."""
    from .import_mjcf import add_model_arguments

    p.add_argument("--plant", default="mujoco", metavar="{mujoco,model,MODEL.xml}",
                   help="'mujoco': the independent multibody plant generated from the "
                        "design; 'model': the analytic model; a path to an MJCF file: that "
                        "third-party model as it is (its measured design is the design "
                        "unless --design is given; see stewart import-mjcf)")
    p.add_argument("--allow-model-mismatch", action="store_true",
                   help="with an MJCF --plant and --design: run even if the design's leg "
                        "lengths at the model's home differ from the model's by more than 1 mm")
    add_model_arguments(p)


def register(subparsers: Any, formatter_class: type[argparse.HelpFormatter]) -> None:
    p = subparsers.add_parser(
        "run", help="run the paper's experiment (or a variant) and write figure7.png",
        description=__doc__, epilog=EPILOG, formatter_class=formatter_class)
    add_run_folder_arguments(p, "out/run")
    add_plant_arguments(p)
    add_controller_arguments(p, default=None)
    p.add_argument("--duration", type=positive_float, default=None,
                   help="simulated time [s] (10; a reference file's length by default)")
    p.add_argument("--rate", type=control_rate_hz, default=None,
                   help=f"control rate [Hz] (at most {MAX_CONTROL_RATE_HZ:g}; the MuJoCo "
                        "plant's timestep must divide the period; default 1000, or a "
                        "third-party model's own rate when its timestep is longer than 1 ms)")
    p.add_argument("--reference", default="paper",
                   help="'paper' (eqs. 33-34) or a CSV file with t_s and pose columns")
    p.add_argument("--design", type=Path, default=None,
                   help="platform design TOML (with an MJCF --plant: the controller's design, "
                        "for a model-error study)")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="seed of the measurement noise (an integer >= 0)")
    p.add_argument("--noise-length-mm", type=float, default=0.0,
                   help="σ of the leg-length measurement noise [mm]")
    p.add_argument("--noise-rate-mm-s", type=float, default=0.0,
                   help="σ of the leg-rate measurement noise [mm/s]")
    p.add_argument("--disturbance-n", type=float, default=0.0,
                   help="amplitude of a 0.5 Hz force disturbance on every leg [N]")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    sup = p.add_mutually_exclusive_group()
    sup.add_argument("--no-supervise", dest="supervise", action="store_false",
                     help="the paper's bare loop: no safety supervisor between reference, "
                          "controller and plant (not with --inject)")
    sup.add_argument("--supervise", dest="supervise", action="store_true",
                     help="through the safety supervisor (the default; kept as an alias)")
    p.set_defaults(supervise=True)
    from ..fault_specs import add_inject_argument

    add_inject_argument(p)
    from ..view.mcap_cli import add_mcap_arguments

    add_mcap_arguments(p)
    from .view import add_live_view_arguments

    add_live_view_arguments(p)
    from ..rt_priority import add_rt_priority_argument

    add_rt_priority_argument(p)  # used with --web, the one paced run
    p.set_defaults(func=_run)


def exit_code(*, failed: bool, stopped: bool, diverged: bool) -> int:
    """The exit code of ``stewart run`` and ``stewart teleop`` (README, "exit codes").

    3 if the supervisor stopped the platform (SAFE_STOP or FAULT at the end —
    a plant divergence in a supervised run is a FAULT — or a trajectory
    refused before motion); otherwise 0: a run that diverged (``failed``: a
    plant divergence ended it; ``diverged``: gains or saturation) is a result,
    reported in the summary and on stderr, not an error.  Errors are 1, usage
    errors 2, an interrupt 130 (``stewart.cli``).
    """
    del failed, diverged  # results, not errors: the summary says so
    return 3 if stopped else 0


def controller_from_args(args: argparse.Namespace, design: Any) -> Any:
    """The controller parameters that --controller, --gamma, --lam, --k0,
    --units and --model-error describe."""
    return _controller(args, design)


def _controller(args: argparse.Namespace, design: Any) -> Any:
    from ..control import (
        ComputedTorqueParams,
        PaperAdaptivePIDParams,
        PaperAsPrintedParams,
        PIDParams,
        RobustAdaptivePIDParams,
        wrong_model,
    )

    name = args.controller
    model = wrong_model(design) if args.model_error else None
    adaptive = name in ("paper-adaptive", "robust-adaptive", "paper-as-printed")
    if not adaptive:
        given = [f"--{n}" for n in ("gamma", "lam", "k0") if getattr(args, n) is not None]
        if given:
            raise InputError(f"{', '.join(given)} apply to the adaptive controllers, not "
                             f"to {name}")
    if name == "pid":
        return PIDParams(gravity_feedforward=args.model_error, model_design=model)
    if name == "computed-torque":
        return ComputedTorqueParams(model_design=model)
    if name == "paper-as-printed":
        if args.lam is not None:
            raise InputError("--lam does not exist in the law as printed (eqs. 8-9)")
        base = PaperAsPrintedParams(units=args.units)
        scale = 1e3 if args.units == "si" else 1.0
        return PaperAsPrintedParams(
            units=args.units,
            gamma=args.gamma if args.gamma is not None else base.gamma * scale ** 3,
            p0=args.k0 if args.k0 is not None else base.p0 * scale,
            gain_bound=base.gain_bound * scale)
    cls = PaperAdaptivePIDParams if name == "paper-adaptive" else RobustAdaptivePIDParams
    extra: dict[str, Any] = {}
    if name == "robust-adaptive" and model is not None:
        extra = {"feedforward": "gravity", "model_design": model}
    defaults = cls(**extra).in_units(args.units)
    changes: dict[str, Any] = {}
    if args.gamma is not None:
        changes["gamma"] = args.gamma
    if args.lam is not None:
        changes["lam"] = args.lam
    if args.k0 is not None:
        changes["k0"] = args.k0
    from dataclasses import replace
    return replace(defaults, **changes)


def external_default_controller(robust: Any, args: argparse.Namespace, design: Any,
                                rate_hz: float) -> Any:
    """The default law on a third-party model: the robust adaptive PID with the
    design's static leg forces (gravity, slide springs) fed forward, kP(0) =
    −2 N/mm unless --k0 says otherwise, and |k_D| bounded 23 % below the
    sampled-data limit at ``rate_hz`` (the paper's bare law crosses that limit
    at 500 Hz: docs/derivations_control.md §6; measured in
    docs/external-models.md)."""
    from dataclasses import replace

    from ..experiments import kd_bound

    unit = 1e3 if args.units == "si" else 1.0  # kd_bound is in N s/mm
    changes: dict[str, Any] = {"feedforward": "gravity",
                               "kd_max": min(robust.kd_max, kd_bound(design, rate_hz) * unit)}
    if args.k0 is None:
        scale = 1e3 if args.units == "si" else 1.0
        changes["k0"] = (-2.0 * scale, -0.3 * scale, -0.3 * scale)
    return replace(robust, **changes)


def build_config(args: argparse.Namespace) -> Any:
    """The :class:`~stewart.loop.LoopConfig` the command line describes."""
    from ..loop import Disturbance, LoopConfig, MeasurementNoise
    from ..trajectory import RampedReference, TabulatedReference

    plant, plant_options, imported = plant_from_args(args)
    design = design_from_args(args, imported)
    external_default = args.controller is None and imported is not None
    if args.controller is None:
        args.controller = "robust-adaptive" if imported is not None else "paper-adaptive"
    duration = args.duration
    reference = None
    if imported is not None and args.reference == "paper":
        from ..experiments import reference_about_home

        reference, _ = reference_about_home(imported.design)
    if args.reference != "paper":
        table = TabulatedReference.from_csv(args.reference)
        reference = RampedReference(inner=table, start=design.home_pose, ramp_time=0.5)
        if duration is None:
            duration = table.duration
        elif duration > table.duration + 1e-9:
            raise InputError(f"the reference file {args.reference} spans 0–"
                             f"{table.duration:g} s but the run's --duration is {duration:g} s; "
                             "give --duration <= the file's span or a longer file (a "
                             "reference is never extended silently)")
    if duration is None:
        duration = 10.0
    for flag, value in (("--noise-length-mm", args.noise_length_mm),
                        ("--noise-rate-mm-s", args.noise_rate_mm_s),
                        ("--disturbance-n", args.disturbance_n)):
        if not (math.isfinite(value) and value >= 0.0):
            raise InputError(f"{flag} must be finite and >= 0, got {value}")
    controller = _controller(args, design)
    rate_hz = control_rate(args, imported)
    if external_default:
        controller = external_default_controller(controller, args, design, rate_hz)
    return LoopConfig(
        design=design, controller=controller, reference=reference,
        plant=plant, plant_options=plant_options, duration=duration,
        rate_hz=rate_hz, seed=args.seed,
        noise=MeasurementNoise(length_std_m=args.noise_length_mm * 1e-3,
                               rate_std_m_s=args.noise_rate_mm_s * 1e-3),
        disturbance=Disturbance(amplitude_n=args.disturbance_n, frequency_hz=0.5))


#: Largest difference [m] between a --design's and the model's home leg lengths
#: that runs without --allow-model-mismatch.
MODEL_MISMATCH_LIMIT_M = 1e-3


def plant_from_args(args: argparse.Namespace) -> tuple[Any, dict[str, Any], Any]:
    """The plant kind, its options and (for an MJCF ``--plant``) the imported
    model (:class:`~stewart.plants.importer.ImportedModel`, else None) that
    --plant and the model options describe (shared with ``stewart teleop``)."""
    from .import_mjcf import external_model_from_args, model_arguments_given

    plant = getattr(args, "plant", None) or "mujoco"
    if plant in ("mujoco", "model"):
        given = model_arguments_given(args)
        if given:
            raise InputError(f"{', '.join(given)} describe a third-party model; give its "
                             "MJCF file as --plant MODEL.xml")
        return plant, {}, None
    path = Path(plant)
    if path.suffix.lower() != ".xml" and not path.is_file():
        raise InputError(f"--plant {plant!r} is neither 'mujoco', 'model' nor an MJCF "
                         "(.xml) file")
    from ..plants.importer import import_mjcf

    src = external_model_from_args(path, args)
    return "external", {"model": src}, import_mjcf(src)


def model_mismatch(design: Any, imported: Any) -> float:
    """max |IK of ``design`` at the model's home − the model's home leg lengths| [m]."""
    import numpy as np

    from ..kinematics import inverse_kinematics

    lengths = inverse_kinematics(design, imported.design.home_pose)
    return float(np.max(np.abs(lengths - imported.design.home_lengths)))


def design_from_args(args: argparse.Namespace, imported: Any) -> Any:
    """The controller's design: --design, else the imported model's measured
    one, else the paper's.  With both a model and --design, a design whose leg
    lengths at the model's home differ from the model's by more than 1 mm is
    refused unless --allow-model-mismatch (shared with ``stewart teleop``)."""
    from ..design import load_design, paper_design

    if args.design is None:
        return imported.design if imported is not None else paper_design()
    design = load_design(args.design)
    if imported is not None:
        gap = model_mismatch(design, imported)
        if gap > MODEL_MISMATCH_LIMIT_M and not args.allow_model_mismatch:
            raise InputError(
                f"the design {args.design} puts the legs {gap * 1e3:.3f} mm away from the "
                f"model's own lengths at its home (limit {MODEL_MISMATCH_LIMIT_M * 1e3:g} mm); "
                "nothing moved. Pass --allow-model-mismatch to study that model error")
    return design


def model_rate_hz(imported: Any, command: str) -> float | None:
    """An imported model's own rate [Hz] when its timestep is longer than the
    default 1 ms control period (said on stderr), else None."""
    if imported is None:
        return None
    ts = float(imported.model.opt.timestep)
    if ts <= 1e-3 * (1.0 + 1e-9):
        return None
    print(f"stewart {command}: the model's timestep is {ts * 1e3:g} ms: the control rate is "
          f"its own {1.0 / ts:g} Hz (--plant-timestep to change)", file=sys.stderr)
    return 1.0 / ts


def control_rate(args: argparse.Namespace, imported: Any) -> float:
    """The control rate [Hz]: --rate, else the model's own (:func:`model_rate_hz`),
    else 1 kHz."""
    if args.rate is not None:
        return float(args.rate)
    return model_rate_hz(imported, args.command) or 1000.0


def _fmt(value: Any, scale: float = 1.0, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "never" if unit == "s" else "—"
    if isinstance(value, bool):
        return "YES" if value else "no"
    return f"{float(value) * scale:.{digits}f} {unit}".rstrip()


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as an aligned two-column table (mm, degrees, N, s)."""
    rows = [
        ("plant", str(summary["plant"])),
        ("controller", str(summary["controller"])),
        ("simulated / rate", f"{summary['simulated_s']:.3f} s at {summary['rate_hz']:g} Hz"),
        ("leg RMS error (whole run)", _fmt(summary["leg_rms_error_m"], 1e3, "mm")),
        ("leg RMS error, first 2 s", _fmt(summary["leg_rms_error_first_2s_m"], 1e3, "mm")),
        ("leg RMS error, last 5 s", _fmt(summary["leg_rms_error_last_5s_m"], 1e3, "mm")),
        ("max |leg error|", _fmt(summary["leg_max_abs_error_m"], 1e3, "mm")),
        ("pose RMS position error", _fmt(summary["pose_rms_position_error_m"], 1e3, "mm")),
        ("pose RMS orientation error",
         _fmt(summary["pose_rms_orientation_error_rad"], 180.0 / math.pi, "deg")),
        ("peak applied leg force", _fmt(summary["peak_leg_force_n"], 1.0, "N", 2)),
        ("saturated ticks", _fmt(summary["saturated_fraction"], 100.0, "%", 2)),
        ("tracking settles (≤ 2 mm)", _fmt(summary["tracking_settling_time_s"], 1.0, "s")),
        ("gains settle (5 %)", _fmt(summary["parameter_settling_time_s"], 1.0, "s")
         if summary["parameter_settling_time_s"] is not None else "not adaptive"
         if "gain_norm_final" not in summary else "never"),
        ("diverged", _fmt(summary["diverged"])),
        ("wall time", f"{summary['wall_time_s']:.2f} s "
                      f"({summary['realtime_factor'] or 0:.0f}x real time)"),
    ]
    width = max(len(r[0]) for r in rows)
    lines = [f"  {name:<{width}}  {value}" for name, value in rows]
    for reason in summary.get("diverged_reasons", []):
        lines.append(f"  {'':<{width}}  - {reason}")
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    from ..runs import RunFolder

    # every output path is checked before any work (README, "run folders")
    folder = RunFolder(args.out, command=getattr(args, "argv", ["stewart", *sys.argv[1:]]),
                       force=args.force)
    from ..view.mcap_cli import check_mcap_target

    check_mcap_target(args.mcap, force=args.force, run_dir=args.out)
    from ..plots.process import FigureProcess

    # matplotlib loads in a child beside the simulation (docs/performance.md);
    # the child is reaped on every way out of these blocks, before the folder
    # is swapped in or discarded
    with FigureProcess() as figure:
        if args.plant != "model":
            _import_mujoco_without_gl()
        config = build_config(args)
        if args.inject and not args.supervise:
            raise InputError("--inject needs the supervisor (faults are injected to show what "
                             "it does); drop --no-supervise")
        if args.web and not args.supervise:
            raise InputError("--web needs the supervisor (its E-STOP is the supervisor's); "
                             "drop --no-supervise")
        from .view import open_live_view

        with folder as run, contextlib.closing(figure), \
                open_live_view(args, config.design, config.controller) as view:
            args.live_view = view
            return _run_into(args, config, run, figure)


def _import_mujoco_without_gl() -> None:
    """Import MuJoCo without its OpenGL back end, which a run never uses.

    MuJoCo's import otherwise imports ``glfw``, and that finds its library by
    starting a Python process per candidate to ask its version (≈ 30 ms of
    the run's start-up, 20 ms of CPU in the child: docs/performance.md
    "Start-up, round 4").  ``MUJOCO_GL`` is set only for the import and only
    if the user did not set it, so child processes see the environment as it
    was.  An ImportError is left to the plant, which says what to install.
    """
    if "mujoco" in sys.modules or "MUJOCO_GL" in os.environ:
        return
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco  # noqa: F401
    except ImportError:
        pass
    finally:
        del os.environ["MUJOCO_GL"]


def _run_into(args: argparse.Namespace, config: Any, run: Any, figure: Any) -> int:
    """Simulate, then write every output into ``run.path`` (a RunFolder's); Fig. 7
    is drawn by ``figure`` (a :class:`~stewart.plots.process.FigureProcess`)
    while the time series and the summary are written."""
    from ..loop import make_plant, run_closed_loop
    from ..plots.figure7 import Figure7Data

    out: Path = run.path
    sup = None
    plant = make_plant(config)
    imported = getattr(plant, "imported", None)
    extra: dict[str, Any] = {}
    if imported is not None:  # a third-party model: what was measured goes with the run
        from .import_mjcf import write_import_report

        write_import_report(imported.report, out / "import_report.json")
        extra = _external_summary(config, plant, imported)
        run.extra["plant_model"] = extra["plant_model"]
    if args.supervise:
        result, sup = _run_supervised(config, args, out, plant)
        if result is None:
            run.status = "failed"  # refused before motion: the events say why
            return 3
    else:
        result = run_closed_loop(config, progress=not args.no_progress, plant=plant)
    interrupted = bool(result.metadata.get("interrupted"))
    if sup is not None:
        extra["supervisor"] = sup.summary()
    summary = result.summary()
    figure.submit(Figure7Data.from_result(result, summary=summary), out / "figure7.png")
    paths = result.save(out, extra=extra or None)
    figure.wait()  # raises if the figure was not drawn: the folder is then discarded
    print(f"stewart run: {config.controller.name} on the {config.plant} plant, "
          f"design '{config.design.name}'")
    print(format_summary(summary))
    final: Path = args.out
    written = ", ".join(str(final / p.name) for p in (out / "figure7.png", paths["timeseries"],
                                                        paths["summary"]))
    stopped = False
    if sup is not None:
        from ..safety import SafetyState

        sup.events_to_json(out / "events.json")
        written += f", {final / 'events.json'}"
        faults = [e for e in sup.events if e.is_fault]
        stopped = sup.state in (SafetyState.SAFE_STOP, SafetyState.FAULT)
        print(f"  supervisor: final state {sup.state.value}, {len(sup.events)} events, "
              f"{len(faults)} faults" + (f"; first: {faults[0].reason.value} at "
                                         f"t = {faults[0].time:.4f} s" if faults else ""))
    if imported is not None:
        written += f", {final / 'import_report.json'}"
    print(f"  wrote {written}, {final / 'manifest.json'}")
    if args.mcap is not None:
        _write_mcap(args, result, sup)
    if interrupted:
        run.status = "interrupted"
        print(f"stewart run: interrupted at t = {summary['simulated_s']:.3f} s; the partial "
              f"run is saved in {final}, marked interrupted", file=sys.stderr)
        return 130
    code = exit_code(failed=result.diverged_reason is not None, stopped=stopped,
                     diverged=bool(summary["diverged"]))
    if code == 3:
        print("stewart run: the supervisor STOPPED the platform (see the events above); "
              "exit code 3", file=sys.stderr)
    elif summary["diverged"]:
        print("stewart run: the run DIVERGED (see the reasons above)", file=sys.stderr)
    return code


def _external_summary(config: Any, plant: Any, imported: Any) -> dict[str, Any]:
    """What summary.json says about a third-party model: its file, the
    reference scale, the import's worst residuals, the model mismatch."""
    from ..trajectory import PaperAboutHome

    inner = getattr(config.reference, "inner", None)
    return {
        "plant_model": {"file": Path(imported.report.path).name, **plant.describe()},
        "reference_scale": inner.scale if isinstance(inner, PaperAboutHome) else None,
        "import_worst": imported.report.worst(),
        "model_mismatch_m": model_mismatch(config.design, imported),
        "control_rate_hz": config.rate_hz,
    }


def _write_mcap(args: argparse.Namespace, result: Any, sup: Any) -> None:
    """The run as MCAP (``--mcap``), with the supervisor's events (docs/logs.md)."""
    from ..view.mcap_cli import describe, write_checked_mcap
    from ..view.runlog import RunLog

    events = None if sup is None else [e.to_dict() for e in sup.events]
    written = write_checked_mcap(RunLog.from_result(result, events=events), args.mcap,
                                 every=args.mcap_every, force=args.force,
                                 metadata={"command": "stewart run", "run_dir": args.out})
    print(f"  {describe(written)}")


def _run_supervised(config: Any, args: argparse.Namespace, out: Path, plant: Any
                    ) -> tuple[Any, Any]:
    """Run ``config`` through an armed supervisor with the injected faults.

    Returns (result, supervisor); result is None if the supervisor refused the
    trajectory before motion (its events are then saved to OUT/events.json).
    """
    from ..errors import SafetyError
    from ..experiments import supervised_run
    from ..safety import SafetyLimits, Supervisor, event_printer

    design = config.design
    controller = config.controller.build(design, dt=config.dt)
    reference = config.resolved_reference()
    if args.inject:  # the fault module and its frame codec only for faults (≈ 10 ms)
        from ..faults import apply_injections

        injected = apply_injections(args.inject, dt=config.dt, plant=plant,
                                    controller=controller, reference=reference)
        for line in injected.describe():
            print(f"stewart run: {line}", file=sys.stderr)
        plant, reference = injected.plant, injected.reference
        if injected.controller is not None:
            controller = injected.controller
    sup = Supervisor(design, SafetyLimits(loop_period=config.dt),
                     on_event=event_printer(sys.stderr, only_faults=False))
    view = getattr(args, "live_view", None)
    attached = contextlib.nullcontext() if view is None else view.attach(
        sup, estop=lambda source: sup.estop(f"operator e-stop ({source})"))
    try:
        with attached:
            result, _ = supervised_run(
                config, supervisor=sup, plant=plant, controller=controller,
                reference=reference,
                progress=not args.no_progress and view is None, realtime=view is not None,
                observers=() if view is None else (view.tap,), rt_priority=args.rt_priority)
    except SafetyError as exc:
        sup.events_to_json(out / "events.json")
        print(f"stewart run: {exc}; nothing moved (events in "
              f"{Path(args.out) / 'events.json'}); exit code 3", file=sys.stderr)
        return None, sup
    return result, sup
