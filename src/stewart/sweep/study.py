"""Study files: many closed-loop runs described by one TOML file (docs/sweeps.md).

A study is the nominal experiment (``[study]``, ``[controller]``,
``[reference]``, ``[plant]``) plus its factors (``[factors]``): each factor
names one setting (``"controller.gamma"``, ``"plant.payload_kg"``) and gives
either grid ``levels`` or a Monte-Carlo ``distribution``.  The runs are the
full factorial of the grid factors, each crossed with the same Monte-Carlo
sample of ``[study] samples`` points (Latin hypercube, Sobol' or plain random
via :mod:`scipy.stats.qmc`)::

    run_index = grid_index * samples + sample_index   (last grid factor fastest)

so every controller of a robustness study meets the same uncertain plants.
Run ``i``'s seeds come from ``SeedSequence(study seed, spawn_key=(i,))`` — the
``i``-th child of ``SeedSequence(seed).spawn`` — so a run's result does not
depend on which worker ran it, nor on how many runs the study has.

Everything is checked when the file is read: unknown keys (naming the key
and the file), wrong kinds, values out of range, and every run's settings
(a Monte-Carlo draw outside a setting's range names the factor and the draw).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import check_value_kind, kind_name
from ..errors import InputError, StewartError

__all__ = ["StudyError", "Factor", "Study", "load_study", "parse_study", "CONTROLLER_KINDS",
           "PLANT_KINDS", "SETTINGS", "build_config", "controller_params", "perturbation_from"]


class StudyError(InputError):
    """A study file that cannot be used: names the file, the key and what to do."""


#: Controller kinds and the ``[controller]`` keys each accepts:
#: key -> (parameter field, file value kind, scale from the file's unit to the field's).
CONTROLLER_KINDS: dict[str, dict[str, tuple[str, Any, float]]] = {
    "paper-adaptive": {
        "gamma": ("gamma", "num", 1.0),
        "lam_per_s": ("lam", "num", 1.0),
        "k0_n_per_mm": ("k0", "num", 1.0),
        "integrator_limit_mm_s": ("integrator_limit", "num", 1.0),
    },
    "robust-adaptive": {
        "gamma": ("gamma", "num", 1.0),
        "lam_per_s": ("lam", "num", 1.0),
        "k0_n_per_mm": ("k0", "num", 1.0),
        "integrator_limit_mm_s": ("integrator_limit", "num", 1.0),
        "sigma_per_s": ("sigma", "num", 1.0),
        "nu": ("nu", "num", 1.0),
        "dead_zone_mm": ("dead_zone", "num", 1.0),
        "k_max": ("k_max", "num", 1.0),
        "kd_max_n_s_per_mm": ("kd_max", "num", 1.0),
        "feedforward": ("feedforward", "str", 1.0),
    },
    "pid": {
        "kp_n_per_m": ("kp", "num", 1.0),
        "kd_n_s_per_m": ("kd", "num", 1.0),
        "ki_n_per_m_s": ("ki", "num", 1.0),
        "gravity_feedforward": ("gravity_feedforward", "bool", 1.0),
    },
}

#: ``[plant]`` uncertainty keys -> (PlantPerturbation / loop field, kind, scale to SI).
_UNCERTAINTY: dict[str, tuple[str, Any, float]] = {
    "platform_mass_scale": ("platform_mass_scale", "num", 1.0),
    "leg_mass_scale": ("leg_mass_scale", "num", 1.0),
    "platform_com_offset_x_mm": ("com_x", "num", 1e-3),
    "platform_com_offset_y_mm": ("com_y", "num", 1e-3),
    "platform_com_offset_z_mm": ("com_z", "num", 1e-3),
    "payload_kg": ("payload_kg", "num", 1.0),
    "prismatic_friction_scale": ("prismatic_friction_scale", "num", 1.0),
    "joint_friction_scale": ("joint_friction_scale", "num", 1.0),
    "joint_sigma_mm": ("joint_sigma_m", "num", 1e-3),
    "force_limit_n": ("force_limit_n", "num", 1.0),
    "noise_length_mm": ("noise_length_m", "num", 1e-3),
    "noise_rate_mm_s": ("noise_rate_m_s", "num", 1e-3),
    "latency_ticks": ("latency_ticks", "int", 1.0),
}

#: Plant kinds and the uncertainty keys each supports.  An external MJCF plant
#: (a later issue) adds its kind here with the keys it can apply through
#: ``MjSpec``; a key it cannot apply is refused with a message naming the kind.
PLANT_KINDS: dict[str, frozenset[str]] = {
    "mujoco": frozenset(_UNCERTAINTY),
    "model": frozenset(_UNCERTAINTY),
}

#: Every settable key outside the controller: section -> key -> (kind, check).
SETTINGS: dict[str, dict[str, Any]] = {
    "study": {"name": "str", "seed": "int", "duration_s": "num", "rate_hz": "num",
              "samples": "int", "sampler": "str", "supervise": "bool"},
    "reference": {"amplitude_scale": "num", "frequency_scale": "num", "ramp_s": "num"},
    "plant": {"kind": "str", **{k: v[1] for k, v in _UNCERTAINTY.items()}},
}

_DEFAULTS: dict[str, Any] = {
    "study.name": "study", "study.seed": 0, "study.duration_s": 10.0, "study.rate_hz": 1000.0,
    "study.samples": 1, "study.sampler": "lhs", "study.supervise": False,
    "reference.amplitude_scale": 1.0, "reference.frequency_scale": 1.0, "reference.ramp_s": 0.5,
    "plant.kind": "mujoco", "controller.kind": "paper-adaptive",
}

SAMPLERS = ("lhs", "sobol", "random")
DISTRIBUTIONS: dict[str, tuple[str, ...]] = {
    "uniform": ("low", "high"), "normal": ("mean", "std"), "log-uniform": ("low", "high")}

#: The sampler's own seed stream (kept apart from the runs' spawn children).
_SAMPLER_KEY = 0x5357


def _check_kind(value: Any, kind: str, where: str) -> None:
    if kind == "bool":
        if not isinstance(value, bool):
            raise StudyError(f"{where} must be true or false, got {value!r} ({kind_name(value)})")
        return
    check_value_kind(value, kind, where, error=StudyError)


@dataclass(frozen=True)
class Factor:
    """One varied setting: grid ``levels``, or a ``distribution`` with its parameters."""

    key: str
    levels: tuple[Any, ...] = ()
    distribution: str | None = None
    params: tuple[tuple[str, float], ...] = ()
    #: an integer setting (latency_ticks) takes each draw rounded down
    integer: bool = False

    @property
    def is_grid(self) -> bool:
        return self.distribution is None

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map uniform draws ``u`` in [0, 1) to this distribution."""
        from scipy import stats

        p = dict(self.params)
        if self.distribution == "uniform":
            return p["low"] + u * (p["high"] - p["low"])
        if self.distribution == "log-uniform":
            lo, hi = math.log(p["low"]), math.log(p["high"])
            return np.exp(lo + u * (hi - lo))
        # the open interval: a Sobol' point can be exactly 0
        return np.asarray(stats.norm.ppf(np.clip(u, 1e-12, 1 - 1e-12), p["mean"], p["std"]))


@dataclass(frozen=True)
class Study:
    """A parsed, validated study (picklable; workers build each run from it).

    ``settings``: the nominal value of every key, by ``"section.key"``;
    ``factors``: the varied keys, grid factors first in file order;
    ``samples``: the Monte-Carlo sample, (samples, MC factors) in factor units;
    ``source``: the file's name (for messages), ``text``: its bytes as read.
    """

    settings: Mapping[str, Any]
    factors: tuple[Factor, ...]
    samples: np.ndarray
    source: str = "<study>"
    text: bytes = field(default=b"", repr=False)

    @property
    def name(self) -> str:
        return str(self.settings["study.name"])

    @property
    def seed(self) -> int:
        return int(self.settings["study.seed"])

    @property
    def grid_factors(self) -> tuple[Factor, ...]:
        return tuple(f for f in self.factors if f.is_grid)

    @property
    def mc_factors(self) -> tuple[Factor, ...]:
        return tuple(f for f in self.factors if not f.is_grid)

    @property
    def n_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def n_grid(self) -> int:
        return math.prod(len(f.levels) for f in self.grid_factors)

    @property
    def n_runs(self) -> int:
        return self.n_grid * self.n_samples

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text).hexdigest()

    def factor_values(self, index: int) -> dict[str, Any]:
        """The factors' values of run ``index`` (file units), by factor key."""
        if not 0 <= index < self.n_runs:
            raise StudyError(f"run index {index} is outside the study {self.source} "
                             f"(0 … {self.n_runs - 1}); see `stewart sweep report`")
        grid, sample = divmod(index, self.n_samples)
        out: dict[str, Any] = {}
        sizes = [len(f.levels) for f in self.grid_factors]
        for f, size, in zip(reversed(self.grid_factors), reversed(sizes), strict=True):
            grid, k = divmod(grid, size)
            out[f.key] = f.levels[k]
        mc = {f.key: float(self.samples[sample, j]) for j, f in enumerate(self.mc_factors)}
        return {f.key: (out | mc)[f.key] for f in self.factors}

    def run_settings(self, index: int) -> dict[str, Any]:
        """Every setting of run ``index`` (the nominal ones with its factor values)."""
        return {**self.settings, **self.factor_values(index)}

    def run_seeds(self, index: int) -> tuple[int, int]:
        """(measurement-noise seed, joint-tolerance seed) of run ``index``."""
        ss = np.random.SeedSequence(self.seed, spawn_key=(index,))
        a, b = ss.generate_state(2)
        return int(a), int(b)

    def build(self, index: int) -> Any:
        """Run ``index`` as a :class:`~stewart.loop.LoopConfig` (plant perturbed, the
        controller on the nominal design)."""
        return build_config(self.run_settings(index), self.run_seeds(index),
                            f"{self.source}, run {index}")


def build_config(s: Mapping[str, Any], seeds: tuple[int, int], where: str) -> Any:
    """A :class:`~stewart.loop.LoopConfig` from a run's settings (raises StudyError)."""
    from ..design import paper_design
    from ..loop import LoopConfig
    from ..plants.base import MeasurementNoise
    from ..trajectory import PaperTrajectory, RampedReference

    try:
        design = paper_design()
        perturbation = perturbation_from(s)
        check_scalars(s)
        a, f = float(s["reference.amplitude_scale"]), float(s["reference.frequency_scale"])
        inner = PaperTrajectory(roll_amplitude=a * math.pi / 6, z_amplitude=a * 0.05,
                                angular_frequency=f * 2.0)
        reference = RampedReference(inner=inner, start=np.asarray(design.home_pose),
                                    ramp_time=float(s["reference.ramp_s"]))
        noise = MeasurementNoise(length_std_m=1e-3 * float(s.get("plant.noise_length_mm", 0.0)),
                                 rate_std_m_s=1e-3 * float(s.get("plant.noise_rate_mm_s", 0.0)))
        return LoopConfig(
            design=design, controller=controller_params(s, where), reference=reference,
            plant=s["plant.kind"],
            plant_design=None if perturbation.is_nominal else perturbation.apply(design, seeds[1]),
            duration=s["study.duration_s"], rate_hz=s["study.rate_hz"],
            ramp_time=s["reference.ramp_s"], seed=seeds[0], noise=noise,
            latency_ticks=int(s.get("plant.latency_ticks", 0)))
    except StudyError:
        raise
    except StewartError as exc:
        raise StudyError(f"{where}: {exc}") from exc


def perturbation_from(s: Mapping[str, Any]) -> Any:
    """The :class:`~stewart.plants.uncertainty.PlantPerturbation` of a run's settings."""
    from ..plants.uncertainty import PlantPerturbation

    return PlantPerturbation(
        platform_mass_scale=s.get("plant.platform_mass_scale", 1.0),
        leg_mass_scale=s.get("plant.leg_mass_scale", 1.0),
        platform_com_offset_m=(_mm(s, "plant.platform_com_offset_x_mm"),
                               _mm(s, "plant.platform_com_offset_y_mm"),
                               _mm(s, "plant.platform_com_offset_z_mm")),
        payload_kg=s.get("plant.payload_kg", 0.0),
        prismatic_friction_scale=s.get("plant.prismatic_friction_scale", 1.0),
        joint_friction_scale=s.get("plant.joint_friction_scale", 1.0),
        joint_sigma_m=1e-3 * float(s.get("plant.joint_sigma_mm", 0.0)),
        force_limit_n=s.get("plant.force_limit_n"))


def _mm(s: Mapping[str, Any], key: str) -> float:
    return 1e-3 * float(s.get(key, 0.0))


def check_scalars(s: Mapping[str, Any]) -> None:
    """The settings no parameter object checks (noise, latency, reference scales)."""
    for key in ("plant.noise_length_mm", "plant.noise_rate_mm_s"):
        v = float(s.get(key, 0.0))
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"{key} must be finite and >= 0, got {v}")
    for key in ("reference.amplitude_scale", "reference.frequency_scale"):
        v = float(s[key])
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{key} must be a positive number, got {v}")
    lat = s.get("plant.latency_ticks", 0)
    if lat < 0:
        raise InputError(f"plant.latency_ticks must be an integer >= 0 [ticks], got {lat}")


def controller_params(s: Mapping[str, Any], where: str) -> Any:
    """The controller's parameter object from the ``controller.*`` settings."""
    from ..control import PaperAdaptivePIDParams, PIDParams, RobustAdaptivePIDParams

    kind = s["controller.kind"]
    if kind not in CONTROLLER_KINDS:
        raise StudyError(f"{where}: controller.kind must be one of "
                         f"{sorted(CONTROLLER_KINDS)}, got {kind!r}")
    cls = {"paper-adaptive": PaperAdaptivePIDParams, "robust-adaptive": RobustAdaptivePIDParams,
           "pid": PIDParams}[kind]
    keys = CONTROLLER_KINDS[kind]
    kwargs = {keys[k.split(".", 1)[1]][0]: v for k, v in s.items()
              if k.startswith("controller.") and k.split(".", 1)[1] in keys}
    try:
        params = cls(**kwargs)
    except StewartError as exc:
        raise StudyError(f"{where}: controller {kind}: {exc}") from exc
    return params


# ------------------------------------------------------------------ parsing


def load_study(path: str | Path) -> Study:
    """Read and validate a study file (raises :class:`StudyError`)."""
    src = Path(path)
    try:
        raw = src.read_bytes()
    except FileNotFoundError as exc:
        raise StudyError(f"study file {src} does not exist") from exc
    except IsADirectoryError as exc:
        raise StudyError(f"study file {src} is a directory; give a .toml file") from exc
    return parse_study(raw, source=str(src))


def parse_study(raw: bytes, *, source: str = "<study>") -> Study:
    """Validate a study from the file's bytes; ``source`` names it in messages."""
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise StudyError(f"study file {source} is not UTF-8 text (byte {exc.start})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"study file {source} is not valid TOML: {exc}") from exc
    allowed = {"study", "controller", "reference", "plant", "factors"}
    for key in doc:
        if key not in allowed:
            raise StudyError(f"{source}: unknown section or key {key!r}; the sections are "
                             f"{sorted(allowed)} (docs/sweeps.md)")
        if not isinstance(doc[key], dict):
            raise StudyError(f"{source}: {key} must be a table ([{key}]), got "
                             f"{kind_name(doc[key])}")
    settings: dict[str, Any] = dict(_DEFAULTS)
    for section in ("study", "reference", "plant"):
        for key, value in doc.get(section, {}).items():
            kinds = SETTINGS[section]
            if key not in kinds:
                raise StudyError(f"{source}: unknown key {section}.{key}; [{section}] takes "
                                 f"{sorted(kinds)} (docs/sweeps.md)")
            _check_kind(value, kinds[key], f"{source}: {section}.{key}")
            settings[f"{section}.{key}"] = value
    factor_docs = doc.get("factors", {})
    kinds_used = _controller_kinds(doc.get("controller", {}), factor_docs, source)
    ctrl_keys: dict[str, Any] = {}
    for kind in kinds_used:
        ctrl_keys.update({k: v[1] for k, v in CONTROLLER_KINDS[kind].items()})
    for key, value in doc.get("controller", {}).items():
        if key == "kind":
            settings["controller.kind"] = value
            continue
        if key not in ctrl_keys:
            raise StudyError(f"{source}: unknown key controller.{key} for controller kind(s) "
                             f"{sorted(kinds_used)}; they take {sorted(ctrl_keys)}")
        _check_kind(value, ctrl_keys[key], f"{source}: controller.{key}")
        settings[f"controller.{key}"] = value
    _check_study_values(settings, source)
    factors = tuple(_parse_factor(k, v, source, ctrl_keys, settings)
                    for k, v in factor_docs.items())
    factors = tuple(f for f in factors if f.is_grid) + tuple(f for f in factors if not f.is_grid)
    samples = _draw(factors, settings, source)
    study = Study(settings=settings, factors=factors, samples=samples, source=source, text=raw)
    _check_runs(study)
    return study


def _controller_kinds(ctrl: Mapping[str, Any], factors: Mapping[str, Any],
                      source: str) -> list[str]:
    kind = ctrl.get("kind", _DEFAULTS["controller.kind"])
    _check_kind(kind, "str", f"{source}: controller.kind")
    kinds = [kind]
    spec = factors.get("controller.kind")
    if isinstance(spec, dict) and isinstance(spec.get("levels"), list):
        kinds = list(spec["levels"])
    for k in kinds:
        if k not in CONTROLLER_KINDS:
            raise StudyError(f"{source}: controller kind {k!r} is not one of "
                             f"{sorted(CONTROLLER_KINDS)}")
    return kinds


def _check_study_values(s: dict[str, Any], source: str) -> None:
    for key, unit in (("study.duration_s", "s"), ("study.rate_hz", "Hz"),
                      ("reference.ramp_s", "s")):
        v = float(s[key])
        if not (math.isfinite(v) and v > 0):
            raise StudyError(f"{source}: {key} must be a positive number [{unit}], got {s[key]}")
    if s["study.seed"] < 0:
        raise StudyError(f"{source}: study.seed must be an integer >= 0, got {s['study.seed']}")
    if s["study.samples"] < 1:
        raise StudyError(f"{source}: study.samples must be >= 1 (Monte-Carlo points), got "
                         f"{s['study.samples']}")
    if s["study.sampler"] not in SAMPLERS:
        raise StudyError(f"{source}: study.sampler must be one of {list(SAMPLERS)}, got "
                         f"{s['study.sampler']!r}")
    kind = s["plant.kind"]
    if kind not in PLANT_KINDS:
        raise StudyError(f"{source}: plant.kind must be one of {sorted(PLANT_KINDS)}, got "
                         f"{kind!r} (an external MJCF plant is not supported yet)")


def _parse_factor(key: str, spec: Any, source: str, ctrl_keys: Mapping[str, Any],
                  settings: Mapping[str, Any]) -> Factor:
    where = f"{source}: factors.\"{key}\""
    section, _, name = key.partition(".")
    if section == "controller":
        kinds = dict(ctrl_keys, kind="str")
    elif section in ("reference", "plant"):
        kinds = {k: v for k, v in SETTINGS[section].items() if k != "kind"}
    else:
        kinds = {}
    if name not in kinds:
        raise StudyError(f"{where}: unknown factor {key!r}; a factor is a 'controller.*', "
                         "'reference.*' or 'plant.*' setting (docs/sweeps.md)")
    if section == "plant" and name not in PLANT_KINDS[settings["plant.kind"]]:
        raise StudyError(f"{where}: plant kind {settings['plant.kind']!r} cannot apply {key}")
    if not isinstance(spec, dict):
        raise StudyError(f"{where} must be a table ({{ levels = [...] }} or "
                         f"{{ distribution = ..., ... }}), got {kind_name(spec)}")
    if "levels" in spec:
        extra = set(spec) - {"levels"}
        if extra:
            raise StudyError(f"{where}: unknown key(s) {sorted(extra)} beside 'levels'")
        levels = spec["levels"]
        if not isinstance(levels, list) or not levels:
            raise StudyError(f"{where}: levels must be a non-empty list, got {levels!r}")
        for k, v in enumerate(levels):
            _check_kind(v, kinds[name], f"{where}.levels[{k}]")
        if len(set(map(repr, levels))) != len(levels):
            raise StudyError(f"{where}: levels repeat a value: {levels!r}")
        return Factor(key=key, levels=tuple(levels))
    dist = spec.get("distribution")
    if dist is None:
        raise StudyError(f"{where}: give 'levels' (grid) or 'distribution' (Monte Carlo: "
                         f"{sorted(DISTRIBUTIONS)})")
    if dist not in DISTRIBUTIONS:
        raise StudyError(f"{where}: distribution must be one of {sorted(DISTRIBUTIONS)}, "
                         f"got {dist!r}")
    if kinds[name] not in ("num", "int"):
        raise StudyError(f"{where}: {key} takes {kinds[name]} values; only numbers can have "
                         "a distribution (give levels)")
    need = DISTRIBUTIONS[dist]
    extra = set(spec) - {"distribution", *need}
    if extra:
        raise StudyError(f"{where}: unknown key(s) {sorted(extra)} for a {dist} distribution "
                         f"(it takes {list(need)})")
    params: dict[str, float] = {}
    for p in need:
        if p not in spec:
            raise StudyError(f"{where}: a {dist} distribution needs {p!r}")
        _check_kind(spec[p], "num", f"{where}.{p}")
        params[p] = float(spec[p])
        if not math.isfinite(params[p]):
            raise StudyError(f"{where}.{p} must be finite, got {spec[p]}")
    if dist in ("uniform", "log-uniform") and not params["low"] < params["high"]:
        raise StudyError(f"{where}: low {params['low']} must be < high {params['high']}")
    if dist == "log-uniform" and params["low"] <= 0:
        raise StudyError(f"{where}: a log-uniform distribution needs low > 0, got "
                         f"{params['low']}")
    if dist == "normal" and params["std"] <= 0:
        raise StudyError(f"{where}: std must be > 0, got {params['std']}")
    return Factor(key=key, distribution=dist, params=tuple(params.items()),
                  integer=kinds[name] == "int")


def _draw(factors: tuple[Factor, ...], settings: Mapping[str, Any], source: str) -> np.ndarray:
    mc = [f for f in factors if not f.is_grid]
    n = int(settings["study.samples"])
    if not mc:
        if n != 1:
            raise StudyError(f"{source}: study.samples = {n} but no factor has a "
                             "distribution; drop samples or give a factor a distribution")
        return np.zeros((1, 0))
    from scipy.stats import qmc

    rng = np.random.default_rng(np.random.SeedSequence([_SAMPLER_KEY, int(settings["study.seed"])]))
    sampler = settings["study.sampler"]
    if sampler == "lhs":
        u = qmc.LatinHypercube(d=len(mc), seed=rng).random(n)
    elif sampler == "sobol":
        if n & (n - 1):
            raise StudyError(f"{source}: a Sobol' sample needs a power of 2 samples for its "
                             f"balance properties, got {n} (try {1 << n.bit_length()})")
        u = qmc.Sobol(d=len(mc), scramble=True, seed=rng).random(n)
    else:
        u = rng.random((n, len(mc)))
    cols = [f.from_unit(u[:, j]) for j, f in enumerate(mc)]
    return np.column_stack([np.floor(c) if f.integer else c for f, c in zip(mc, cols,
                                                                                strict=True)])


def _check_runs(study: Study) -> None:
    """Build every distinct setting (grid cell × sample) once: a bad value or draw is
    an error now, naming the factor, not a failed row later."""
    seen: set[tuple[Any, ...]] = set()
    grid_levels = [f.levels for f in study.grid_factors]
    ctrl_cells = {}
    for combo in itertools.product(*grid_levels):
        values = dict(zip((f.key for f in study.grid_factors), combo, strict=True))
        key = tuple(sorted((k, repr(v)) for k, v in values.items() if k.startswith("controller")))
        if key not in seen:
            seen.add(key)
            ctrl_cells[key] = values
            where = f"{study.source}: factors " + ", ".join(
                f"{k} = {v!r}" for k, v in values.items()) if values else study.source
            controller_params({**study.settings, **values}, where)
    for j in range(study.n_samples):
        for combo in itertools.product(*grid_levels):
            values = dict(zip((f.key for f in study.grid_factors), combo, strict=True))
            values.update({f.key: float(study.samples[j, k])
                           for k, f in enumerate(study.mc_factors)})
            s = {**study.settings, **values}
            named = ", ".join(f"{k} = {v!r}" for k, v in values.items()
                              if not k.startswith("controller"))
            try:
                perturbation_from(s)
                check_scalars(s)
            except StewartError as exc:
                raise StudyError(f"{study.source}: sample {j} ({named}): {exc}; narrow the "
                                 "factor's distribution or range") from exc

