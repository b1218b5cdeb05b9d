"""Study files (stewart.sweep.study), uncertain plants and control latency (issue 12)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stewart.control import PIDParams
from stewart.design import paper_design
from stewart.errors import InputError, StewartError
from stewart.loop import LoopConfig, make_plant, run_closed_loop
from stewart.plants.uncertainty import PlantPerturbation
from stewart.sweep.study import StudyError, load_study, parse_study

BASE = """
[study]
name = "t"
seed = 7
duration_s = 0.2
"""


def _parse(text: str) -> Any:
    return parse_study(text.encode(), source="my-study.toml")


def _error(text: str) -> str:
    with pytest.raises(StudyError) as info:
        _parse(text)
    msg = str(info.value)
    assert "my-study.toml" in msg, msg
    return msg


# ------------------------------------------------------------------ mistakes


@pytest.mark.parametrize(("text", "expected"), [
    ("[study\nname = 1", "not valid TOML"),
    (BASE + "[studdy]\nseed = 1\n", "'studdy'"),
    (BASE + "wobble = 3\n", "study.wobble"),
    ("[study]\nduration_s = \"ten\"\n", "study.duration_s must be a number"),
    ("[study]\nduration_s = -1.0\n", "study.duration_s must be a positive number"),
    ("[study]\nseed = 1.5\n", "study.seed must be an integer"),
    ("[study]\nsupervise = 1\n", "study.supervise must be true or false"),
    ("[study]\nsampler = \"halton\"\n", "study.sampler must be one of"),
    (BASE + "[plant]\nkind = \"adams\"\n", "plant.kind must be one of"),
    (BASE + "[plant]\npayload_g = 3\n", "plant.payload_g"),
    (BASE + "[controller]\nkind = \"fuzzy\"\n", "'fuzzy'"),
    (BASE + "[controller]\nsigma_per_s = 0.1\n", "controller.sigma_per_s"),
    (BASE + "[controller]\ngamma = -0.1\n", "gamma"),
    (BASE + "[factors]\n\"plant.colour\" = { levels = [1] }\n", "unknown factor"),
    (BASE + "[factors]\n\"controller.gamma\" = 0.1\n", "must be a table"),
    (BASE + "[factors]\n\"controller.gamma\" = { levels = [] }\n", "non-empty list"),
    (BASE + "[factors]\n\"controller.gamma\" = { levels = [0.1, 0.1] }\n", "repeat"),
    (BASE + "[factors]\n\"controller.gamma\" = { levels = [\"a\"] }\n", "must be a number"),
    (BASE + "[factors]\n\"controller.gamma\" = { levels = [0.1], step = 2 }\n", "'step'"),
    (BASE + "[factors]\n\"controller.gamma\" = { low = 0.1 }\n", "give 'levels'"),
    (BASE + "samples = 4\n[factors]\n\"plant.payload_kg\" = { distribution = \"beta\", "
     "low = 0, high = 1 }\n", "distribution must be one of"),
    (BASE + "samples = 4\n[factors]\n\"plant.payload_kg\" = { distribution = \"uniform\", "
     "low = 1, high = 0 }\n", "must be < high"),
    (BASE + "samples = 4\n[factors]\n\"plant.payload_kg\" = { distribution = \"uniform\", "
     "low = 0 }\n", "needs 'high'"),
    (BASE + "samples = 4\n[factors]\n\"plant.payload_kg\" = { distribution = \"normal\", "
     "mean = 0, std = 0 }\n", "std must be > 0"),
    (BASE + "samples = 4\n[factors]\n\"plant.payload_kg\" = { distribution = \"log-uniform\", "
     "low = 0, high = 1 }\n", "low > 0"),
    (BASE + "samples = 4\n[factors]\n\"plant.payload_kg\" = { distribution = \"uniform\", "
     "low = 0, high = 1, mean = 3 }\n", "'mean'"),
    (BASE + "samples = 4\n[factors]\n\"controller.kind\" = { distribution = \"uniform\", "
     "low = 0, high = 1 }\n", "only numbers can have a distribution"),
    (BASE + "samples = 4\n", "no factor has a distribution"),
    (BASE + "samples = 6\nsampler = \"sobol\"\n[factors]\n\"plant.payload_kg\" = "
     "{ distribution = \"uniform\", low = 0, high = 1 }\n", "power of 2"),
    # a draw outside the setting's range names the sample and the factor
    (BASE + "samples = 64\n[factors]\n\"plant.platform_mass_scale\" = "
     "{ distribution = \"normal\", mean = 1.0, std = 1.0 }\n", "plant.platform_mass_scale"),
    (BASE + "[plant]\nlatency_ticks = 1.5\n", "latency_ticks must be an integer"),
    (BASE + "[factors]\n\"plant.latency_ticks\" = { levels = [0, -2] }\n",
     "latency_ticks must be an integer >= 0"),
])
def test_each_kind_of_mistake_is_named(text: str, expected: str) -> None:
    msg = _error(text)
    assert expected in msg, msg


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(StudyError, match="does not exist"):
        load_study(tmp_path / "nope.toml")
    with pytest.raises(StudyError, match="is a directory"):
        load_study(tmp_path)


# ------------------------------------------------------------------ the runs


GRID_MC = BASE + """
samples = 3
sampler = "lhs"
[controller]
kind = "paper-adaptive"
lam_per_s = 12.0
[plant]
joint_sigma_mm = 0.2
[factors]
"controller.gamma" = { levels = [0.05, 0.1] }
"controller.kind" = { levels = ["paper-adaptive", "robust-adaptive"] }
"plant.payload_kg" = { distribution = "uniform", low = 0.0, high = 0.5 }
"plant.noise_length_mm" = { distribution = "log-uniform", low = 0.001, high = 0.1 }
"""


def test_grid_times_monte_carlo_layout_and_seeds() -> None:
    study = _parse(GRID_MC)
    assert study.n_runs == 2 * 2 * 3
    assert [f.key for f in study.factors] == ["controller.gamma", "controller.kind",
                                              "plant.payload_kg", "plant.noise_length_mm"]
    # last grid factor fastest, the sample innermost, and the same plants in every cell
    v = [study.factor_values(i) for i in range(study.n_runs)]
    assert [x["controller.gamma"] for x in v[::3]] == [0.05, 0.05, 0.1, 0.1]
    assert [x["controller.kind"] for x in v[::3]] == ["paper-adaptive", "robust-adaptive"] * 2
    assert [x["plant.payload_kg"] for x in v[:3]] == [x["plant.payload_kg"] for x in v[9:]]
    # a Latin hypercube: one draw per third of each range
    pay = sorted(x["plant.payload_kg"] for x in v[:3])
    assert [int(p // (0.5 / 3)) for p in pay] == [0, 1, 2]
    noise = np.array([x["plant.noise_length_mm"] for x in v[:3]])
    assert np.all((noise >= 0.001) & (noise <= 0.1))
    # run i's seeds are SeedSequence(seed).spawn(...)[i]'s, whatever the study's size
    child = np.random.SeedSequence(7).spawn(12)[5]
    assert study.run_seeds(5) == tuple(int(x) for x in child.generate_state(2))
    with pytest.raises(StudyError, match="outside the study"):
        study.factor_values(12)


def test_controller_keys_apply_to_the_kinds_that_have_them() -> None:
    study = _parse(GRID_MC.replace('lam_per_s = 12.0', 'lam_per_s = 12.0\nsigma_per_s = 0.02'))
    paper, robust = study.build(0).controller, study.build(3).controller
    assert paper.name == "paper-adaptive" and paper.lam == 12.0
    assert robust.name == "robust-adaptive" and robust.lam == 12.0 and robust.sigma == 0.02


def test_uncertainty_goes_to_the_plant_only() -> None:
    study = _parse(GRID_MC.replace("[plant]", "[plant]\nlatency_ticks = 2\nforce_limit_n = 250"))
    cfg = study.build(4)
    nominal = paper_design()
    assert cfg.design == nominal  # the controller keeps the nominal design
    true = cfg.plant_design
    assert true is not None and cfg.true_plant_design is true
    payload = study.factor_values(4)["plant.payload_kg"]
    assert true.platform.mass == pytest.approx(nominal.platform.mass + payload)
    assert true.actuator.force == 250.0
    assert cfg.latency_ticks == 2
    assert cfg.noise.length_std_m == pytest.approx(1e-3 * study.factor_values(4)
                                                   ["plant.noise_length_mm"])
    assert make_plant(cfg).design is true
    # the joint draws come from the run's own seed: the same run, the same plant
    again = study.build(4).plant_design
    assert again is not None
    np.testing.assert_array_equal(again.base_joints, true.base_joints)
    other = study.build(5).plant_design
    assert other is not None and not np.array_equal(other.base_joints, true.base_joints)


# ------------------------------------------------------------------ PlantPerturbation


def test_perturbation_fields() -> None:
    d = paper_design()
    p = PlantPerturbation(platform_mass_scale=1.2, leg_mass_scale=0.5, payload_kg=1.0,
                          platform_com_offset_m=(0.01, 0.0, 0.0), prismatic_friction_scale=2.0,
                          joint_friction_scale=0.0, joint_sigma_m=1e-3, force_limit_n=120.0)
    t = p.apply(d, seed=11)
    m_p = 1.2 * d.platform.mass
    assert t.platform.mass == pytest.approx(m_p + 1.0)
    # the payload at the origin pulls the merged COM towards it
    assert t.platform.com[0] == pytest.approx(0.01 * m_p / (m_p + 1.0))
    assert t.lower_leg.mass == pytest.approx(0.5 * d.lower_leg.mass)
    assert t.friction.prismatic == pytest.approx(2 * d.friction.prismatic)
    assert t.friction.base_joint == 0.0
    assert t.actuator.force == 120.0
    dev = np.r_[(t.base_joints - d.base_joints).ravel(),
                (t.platform_joints - d.platform_joints).ravel()]
    assert 0.5e-3 < float(np.std(dev)) < 1.5e-3
    np.testing.assert_array_equal(p.apply(d, seed=11).base_joints, t.base_joints)
    assert PlantPerturbation().apply(d) == d


@pytest.mark.parametrize("kwargs", [{"platform_mass_scale": 0.0}, {"payload_kg": -1.0},
                                    {"joint_sigma_m": float("nan")}, {"force_limit_n": 0.0},
                                    {"platform_com_offset_m": (0.0, 0.0)}])
def test_perturbation_is_validated(kwargs: dict[str, Any]) -> None:
    with pytest.raises(InputError):
        PlantPerturbation(**kwargs)


def test_loop_config_checks_the_new_fields() -> None:
    with pytest.raises(InputError, match="plant_design"):
        LoopConfig(plant_design="paper")  # type: ignore[arg-type]
    for bad in (-1, 1.5, True):
        with pytest.raises(InputError, match="latency_ticks"):
            LoopConfig(latency_ticks=bad)  # type: ignore[arg-type]


# ------------------------------------------------------------------ latency


class _Seen:
    """Wraps a controller and keeps the measurement times it was given."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.times: list[float] = []

    def update(self, t: float, meas: Any, ref: Any) -> Any:
        self.times.append(float(meas.time))
        return self.inner.update(t, meas, ref)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


@pytest.mark.parametrize("latency", [0, 3])
def test_latency_delays_what_the_controller_sees(latency: int) -> None:
    cfg = LoopConfig(plant="mujoco", duration=0.02, controller=PIDParams(),
                     latency_ticks=latency)
    seen = _Seen(cfg.controller.build(cfg.design, dt=cfg.dt))
    result = run_closed_loop(cfg, progress=False, controller=seen)  # type: ignore[arg-type]
    ticks = np.arange(cfg.ticks) * cfg.dt
    expected = np.maximum(ticks - latency * cfg.dt, 0.0)
    np.testing.assert_allclose(seen.times, expected, atol=1e-12)
    assert result.metadata["latency_ticks"] == latency


def test_latency_changes_the_run_and_zero_changes_nothing() -> None:
    base = LoopConfig(plant="mujoco", duration=0.3)
    a = run_closed_loop(base, progress=False)
    b = run_closed_loop(LoopConfig(plant="mujoco", duration=0.3, latency_ticks=0),
                        progress=False)
    c = run_closed_loop(LoopConfig(plant="mujoco", duration=0.3, latency_ticks=5),
                        progress=False)
    np.testing.assert_array_equal(a.leg_errors, b.leg_errors)
    assert not np.array_equal(a.leg_errors, c.leg_errors)


def test_perturbed_plant_run_reports_its_own_force_limit() -> None:
    true = PlantPerturbation(force_limit_n=50.0).apply(paper_design())
    r = run_closed_loop(LoopConfig(plant="mujoco", duration=0.05, plant_design=true),
                        progress=False)
    assert r.metadata["force_limit_n"] == 50.0 and r.metadata["plant_design_perturbed"]
    assert float(np.max(np.abs(r.forces_applied))) <= 50.0 + 1e-9


def test_a_study_error_is_a_stewart_error() -> None:
    assert issubclass(StudyError, StewartError)


# ------------------------------------------------------------------ reports


def test_report_ranks_factors_and_lists_the_worst(tmp_path: Path) -> None:
    from stewart.sweep.report import main_effects, sensitivity_ranking, write_report
    from stewart.sweep.runner import run_study

    text = BASE + """samples = 4
[factors]
"controller.gamma" = { levels = [0.05, 0.5] }
"controller.lam_per_s" = { levels = [5.0, 10.0] }
"plant.payload_kg" = { distribution = "uniform", low = 0.0, high = 0.5 }
"""
    path = tmp_path / "s.toml"
    path.write_text(text)
    out = tmp_path / "sweep"
    run_study(load_study(path), out, serial=True, progress=False)
    written = write_report(out)
    assert {p.name for p in written} == {"heatmaps.png", "distributions.png", "report.md"}
    md = (out / "report.md").read_text()
    for part in ("## Stable region", "## The 10 worst runs", "First-order sensitivity",
                 "stewart sweep rerun"):
        assert part in md
    # 16 runs, the worst-10 table has 10 rows
    table = md.split("## The 10 worst runs")[1]
    assert sum(line.startswith("| ") and line[2].isdigit() for line in table.splitlines()) == 10

    # the ranking finds a planted linear dependence, and ignores noise
    rng = np.random.default_rng(0)
    rows = [{"a": float(a), "b": float(b), "y": float(3 * a + 0.1 * b)}
            for a, b in rng.random((50, 2))]
    ranked, r2 = sensitivity_ranking(rows, ["a", "b"], "y")
    assert [f for f, _, _ in ranked] == ["a", "b"] and r2 == pytest.approx(1.0)
    assert ranked[0][1] > 0.95
    grid = [{"g": g, "h": h, "y": float(10 * g + h)} for g in (0, 1) for h in (0, 1)]
    effects = dict(main_effects(grid, ["g", "h"], "y"))
    assert effects["g"] == pytest.approx(100 / 101) and effects["h"] == pytest.approx(1 / 101)
