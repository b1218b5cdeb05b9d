"""Named experiments, each a pure function of a frozen configuration.

* :func:`paper_experiment` — the paper's Fig. 7: paper design, eqs. 33–34
  ramped in from home (docs/experiment.md), the paper-faithful adaptive PID
  (docs/derivations_control.md), 10 s on the MuJoCo plant at 1 kHz;
* :func:`supervised_run` — any configuration through the armed safety
  supervisor, as ``stewart run --supervise`` runs it;
* :func:`external_config` — the same experiments against a third-party
  MJCF model run as it is (its measured design, the external plant);
* :func:`compare_controllers` — every controller on both plants;
* :func:`sensitivity_study` — the paper-faithful law over a grid of ``γ`` and
  ``λ`` (the sensitivity analysis the paper names as its future work).

The runs are independent: pass ``executor`` (e.g. a
``concurrent.futures.ProcessPoolExecutor``) to map them over processes; every
job is a picklable :class:`~stewart.loop.LoopConfig`.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .control import (
    ComputedTorqueParams,
    ControllerParams,
    PaperAdaptivePIDParams,
    PaperAsPrintedParams,
    PIDParams,
    RobustAdaptivePIDParams,
    wrong_model,
)
from .design import PlatformDesign
from .loop import LoopConfig, SimulationResult, make_plant, run_closed_loop
from .rt_priority import DEFAULT_RT_PRIORITY

if TYPE_CHECKING:
    from .control.base import Controller
    from .plants.base import Plant
    from .safety import Supervisor

__all__ = [
    "paper_config",
    "paper_experiment",
    "supervised_run",
    "external_config",
    "reference_about_home",
    "MIN_REFERENCE_SCALE",
    "default_controllers",
    "compare_controllers",
    "sensitivity_study",
    "SENSITIVITY_GAMMAS",
    "SENSITIVITY_LAMS",
    "rows_to_csv",
    "rows_to_markdown",
    "TABLE_COLUMNS",
    "SENSITIVITY_COLUMNS",
]

#: γ values of the sensitivity study (mm–N–s units; the paper's 0.1 in the middle).
SENSITIVITY_GAMMAS = (0.03, 0.1, 0.3)
#: λ values [1/s] of the sensitivity study (docs/derivations_control.md's 10 in the middle).
SENSITIVITY_LAMS = (5.0, 10.0, 20.0)


def paper_config(**overrides: Any) -> LoopConfig:
    """The paper's experiment as a :class:`LoopConfig` (any field overridable).

    Defaults: :func:`stewart.paper_design`, the ramped eqs. 33–34 reference,
    MuJoCo plant, :class:`PaperAdaptivePIDParams` (γ = 0.1, λ = 10 s⁻¹,
    k₀ = −0.3, mm–N–s), 10 s at 1 kHz, seed 0, no noise, no disturbance.
    """
    return LoopConfig(**overrides)


def paper_experiment(config: LoopConfig | None = None, *, progress: bool = False
                     ) -> SimulationResult:
    """Run the paper's experiment (or the given variant of it)."""
    return run_closed_loop(config if config is not None else paper_config(), progress=progress)


def supervised_run(config: LoopConfig | None = None, *, supervisor: Supervisor | None = None,
                   plant: Plant | None = None, controller: Controller | None = None,
                   reference: Any = None, progress: bool = False,
                   realtime: bool = False, observers: Sequence[Any] = (),
                   rt_priority: int | None = DEFAULT_RT_PRIORITY
                   ) -> tuple[SimulationResult, Supervisor]:
    """Run ``config`` (default the paper's experiment) through an armed supervisor.

    This is what ``stewart run`` does by default: the loop hands the
    supervisor the reference before any kinematics and guards the controller
    with it; the supervisor checks the whole trajectory before motion and every
    tick during it, and stops the platform (SAFE_STOP / FAULT) when anything goes
    wrong.  On a valid trajectory with a well-behaved controller it changes
    nothing: the result is bit-identical to ``run_closed_loop(config)``.

    ``plant``, ``controller`` and ``reference`` replace the ones ``config``
    describes (fault injection wraps them); ``supervisor`` defaults to
    ``Supervisor(config.design)`` with the default limits at the run's control
    period — pass your own to choose the limits or to read its events after a
    refusal.  ``realtime``, ``observers`` and ``rt_priority`` are
    :func:`~stewart.loop.run_closed_loop`'s.

    Returns ``(result, supervisor)``.  Raises :class:`~stewart.errors.SafetyError`
    if the trajectory is refused before motion (nothing moved; the
    supervisor's events say which sample and which limit).
    """
    from .safety import SafetyLimits, Supervisor

    cfg = config if config is not None else paper_config()
    # the supervisor's tick deadline is the run's own control period
    sup = supervisor if supervisor is not None else \
        Supervisor(cfg.design, SafetyLimits(loop_period=cfg.dt))
    the_plant = plant if plant is not None else make_plant(cfg)
    inner = controller if controller is not None else cfg.controller.build(cfg.design,
                                                                           dt=cfg.dt)
    run_cfg = cfg if reference is None else replace(cfg, reference=reference)
    sup.arm()
    # the loop does the wiring: it screens the reference before any kinematics
    # (a non-finite one is refused before motion) and guards the controller
    result = run_closed_loop(run_cfg, progress=progress, supervisor=sup, plant=the_plant,
                             controller=inner, realtime=realtime, observers=observers,
                             rt_priority=rt_priority)
    return result, sup


#: Smallest common amplitude factor of :func:`reference_about_home`.
MIN_REFERENCE_SCALE = 0.3


def reference_about_home(design: PlatformDesign, *, ramp_time: float = 0.5
                         ) -> tuple[Any, float]:
    """The paper's experiment for a robot with its own home: eqs. (33)–(34)
    about ``design.home_pose`` (:class:`~stewart.trajectory.PaperAboutHome`),
    ramped in from home, at the largest common amplitude factor in
    [0.3, 1] for which one period passes the design's pose-validity check
    (:func:`stewart.workspace.check_pose`), to 1e-3 by bisection.

    Returns ``(reference, scale)``.  Raises UnreachablePoseError if even 0.3
    leaves the workspace (the message names the first invalid pose).
    """
    import numpy as np

    from .errors import UnreachablePoseError
    from .trajectory import PaperAboutHome, RampedReference
    from .workspace import check_pose

    home = tuple(float(v) for v in design.home_pose)
    t = np.linspace(0.0, math.pi, 361)  # one period of sin 2t

    def check(scale: float) -> Any:
        return check_pose(design, PaperAboutHome(home=home, scale=scale).sample(t).pose)

    lo, hi = MIN_REFERENCE_SCALE, 1.0
    if not check(hi).all_valid:
        first = check(lo)
        if not first.all_valid:
            raise UnreachablePoseError(
                f"the paper's motion about this robot's home leaves its workspace even at "
                f"{lo:g} of its amplitudes: {first.reason()}")
        while hi - lo > 1e-3:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if check(mid).all_valid else (lo, mid)
    else:
        lo = hi
    inner = PaperAboutHome(home=home, scale=lo)
    return RampedReference(inner=inner, start=design.home_pose, ramp_time=ramp_time), lo


def external_config(model: Any, **overrides: Any) -> LoopConfig:
    """A :class:`LoopConfig` that runs against a third-party MJCF model as it is.

    ``model`` is an :class:`~stewart.plants.importer.ExternalModel` or a file
    path.  The model is imported (:func:`stewart.plants.importer.import_mjcf`)
    and its *measured* design becomes the configuration's design, so the
    reference, the controller and the supervisor work with what the model
    really is; pass ``design=`` to give the controller another one (a model
    error study).  The default reference is :func:`reference_about_home` of
    the measured design; the default controller the robust adaptive PID with
    the design's gravity fed forward and kP(0) = −2 N/mm; the default rate 1 kHz,
    or the model's own when its timestep is longer than 1 ms.  Any other field of
    :class:`LoopConfig` may be overridden; ``plant_options`` are added to the
    plant's (``noise=``, ``noise_seed=``).
    """
    from .plants.importer import ExternalModel, import_mjcf

    src = model if isinstance(model, ExternalModel) else ExternalModel(path=str(model))
    imported = import_mjcf(src)
    measured = imported.design
    timestep = float(imported.model.opt.timestep)
    if "rate_hz" not in overrides and timestep > 1e-3 * (1.0 + 1e-9):
        overrides["rate_hz"] = 1.0 / timestep  # docs/external-models.md, "Rates"
    design = overrides.pop("design", None)
    if design is None:
        design = measured
    if "reference" not in overrides:
        overrides["reference"] = reference_about_home(measured)[0]
    if "controller" not in overrides:
        # the default law on a foreign model (docs/external-models.md): the paper's
        # bare law crosses the sampled-data k_D limit 2 m_min/Δt (docs/
        # derivations_control.md §6) within 0.1–0.2 s at 500 Hz, so the robust
        # variant with its |k_D| bound kept 23 % below that limit at this rate, and
        # the design's static forces (gravity and slide springs) fed forward
        rate = float(overrides.get("rate_hz", 1000.0))
        overrides["controller"] = RobustAdaptivePIDParams(
            feedforward="gravity", k0=(-2.0, -0.3, -0.3),
            kd_max=min(RobustAdaptivePIDParams().kd_max, kd_bound(design, rate)))
    options = {**dict(overrides.pop("plant_options", {})), "model": src}
    return LoopConfig(design=design, plant="external", plant_options=options, **overrides)


def least_leg_inertia(design: PlatformDesign) -> float:
    """The least leg-space inertia ``m_min`` [kg] at home: the smallest
    eigenvalue of ``M_l = Jᵀ M J`` (docs/derivations_control.md §2)."""
    from .dynamics import mass_matrix
    from .kinematics import inverse_jacobian

    J = np.linalg.inv(inverse_jacobian(design, design.home_pose))
    Ml = J.T @ mass_matrix(design, design.home_pose) @ J
    return float(np.linalg.eigvalsh(0.5 * (Ml + Ml.T))[0])


def kd_bound(design: PlatformDesign, rate_hz: float) -> float:
    """The robust law's ``|k_D|`` bound [N·s/mm] 23 % below the sampled-data
    limit ``2 m_min/Δt`` of docs/derivations_control.md §6 at ``rate_hz`` (the
    margin of the 1 kHz default 2 N·s/mm on the paper's design)."""
    return 0.77 * 2.0 * least_leg_inertia(design) * rate_hz * 1e-3


def default_controllers(design: PlatformDesign) -> dict[str, ControllerParams]:
    """Every controller with its default settings, by label.

    ``computed-torque (wrong model)`` uses a model with +20 % platform mass and
    no friction (:func:`stewart.control.wrong_model`).
    """
    return {
        "paper-adaptive": PaperAdaptivePIDParams(),
        "paper-as-printed": PaperAsPrintedParams(),
        "robust-adaptive": RobustAdaptivePIDParams(),
        "pid": PIDParams(),
        "computed-torque": ComputedTorqueParams(),
        "computed-torque (wrong model)": ComputedTorqueParams(model_design=wrong_model(design)),
    }


def _summary_job(config: LoopConfig) -> dict[str, Any]:
    """One run → its summary (module level, so process pools can pickle it)."""
    return run_closed_loop(config, progress=False).summary()


def _map(configs: Sequence[LoopConfig], executor: Executor | None) -> list[dict[str, Any]]:
    if executor is None:
        return [_summary_job(c) for c in configs]
    return list(executor.map(_summary_job, configs))


def compare_controllers(base: LoopConfig | None = None, *,
                        controllers: Mapping[str, ControllerParams] | None = None,
                        plants: Iterable[str] = ("mujoco", "model"),
                        executor: Executor | None = None) -> list[dict[str, Any]]:
    """Every controller on every plant, all else as in ``base``.

    Returns one row per (controller, plant): ``{"label", "plant_kind", ...summary}``.
    """
    cfg = base if base is not None else paper_config()
    ctrls = dict(controllers) if controllers is not None else default_controllers(cfg.design)
    jobs: list[tuple[str, str, LoopConfig]] = []
    for plant in plants:
        for label, params in ctrls.items():
            jobs.append((label, plant, replace(cfg, controller=params, plant=plant)))  # type: ignore[arg-type]
    summaries = _map([j[2] for j in jobs], executor)
    return [{"label": label, "plant_kind": plant, **s}
            for (label, plant, _), s in zip(jobs, summaries, strict=True)]


def sensitivity_study(base: LoopConfig | None = None, *,
                      gammas: Sequence[float] = SENSITIVITY_GAMMAS,
                      lams: Sequence[float] = SENSITIVITY_LAMS,
                      executor: Executor | None = None) -> list[dict[str, Any]]:
    """The paper-faithful law over ``γ × λ`` (mm–N–s; k₀ as in ``base`` or −0.3).

    Returns one row per pair: ``{"gamma", "lam", ...summary}``.
    """
    cfg = base if base is not None else paper_config()
    template = cfg.controller if isinstance(cfg.controller, PaperAdaptivePIDParams) \
        and not isinstance(cfg.controller, RobustAdaptivePIDParams) else PaperAdaptivePIDParams()
    template = template.in_units("mm")
    pairs = [(float(g), float(lam)) for g in gammas for lam in lams]
    configs = [replace(cfg, controller=replace(template, gamma=g, lam=lam)) for g, lam in pairs]
    summaries = _map(configs, executor)
    return [{"gamma": g, "lam": lam, **s} for (g, lam), s in zip(pairs, summaries, strict=True)]


# ------------------------------------------------------------------ tables


def _cell(value: Any, scale: float = 1.0, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | float):
        v = float(value) * scale
        if not math.isfinite(v):
            return str(v)
        return f"{v:.{digits}g}" if abs(v) >= 1e4 or (v != 0 and abs(v) < 1e-3) \
            else f"{v:.{digits}f}"
    return str(value)


#: (column title, summary key, scale) of the printed comparison tables.
TABLE_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("leg RMS [mm]", "leg_rms_error_m", 1e3),
    ("RMS first 2 s [mm]", "leg_rms_error_first_2s_m", 1e3),
    ("RMS last 5 s [mm]", "leg_rms_error_last_5s_m", 1e3),
    ("pos. RMS [mm]", "pose_rms_position_error_m", 1e3),
    ("orient. RMS [deg]", "pose_rms_orientation_error_rad", 180.0 / math.pi),
    ("peak force [N]", "peak_leg_force_n", 1.0),
    ("saturated [%]", "saturated_fraction", 100.0),
    ("tracking settles [s]", "tracking_settling_time_s", 1.0),
    ("gains settle [s]", "parameter_settling_time_s", 1.0),
    ("diverged", "diverged", 1.0),
)

#: The sensitivity table's columns: errors, peak |kD|, forces, saturation, settling.
SENSITIVITY_COLUMNS: tuple[tuple[str, str, float], ...] = (
    TABLE_COLUMNS[:3] + (("peak abs kD [N·s/mm]", "kd_abs_max", 1.0),) + TABLE_COLUMNS[5:])


def rows_to_markdown(rows: Sequence[Mapping[str, Any]], keys: Sequence[str],
                     columns: Sequence[tuple[str, str, float]] = TABLE_COLUMNS) -> str:
    """A Markdown table: the ``keys`` columns as they are, then ``columns``."""
    head = list(keys) + [c[0] for c in columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [_cell(row.get(k)) for k in keys]
        cells += [_cell(row.get(key), scale) for _, key, scale in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def rows_to_csv(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Write rows (summaries) to CSV, SI units as in summary.json; lists as text."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for row in rows:
        for k in row:
            if k not in keys:
                keys.append(k)
    with out.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("; ".join(map(str, v)) if isinstance(v, list) else v)
                             for k, v in row.items()})
    return out
