"""``stewart validate``: the cross-validation table, its JSON and its exit code."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stewart import cli, save_design
from stewart import dynamics as dy
from stewart.plants import mujoco as smj
from stewart.validate import (
    ID_TOLERANCE_N,
    asymmetric_test_design,
    paper_reference_for,
    random_smooth_trajectory,
    run_validation,
)

EXPECTED = {
    # name: (threshold, unit)
    "oracle_posing": (1e-12, "m"),
    "oracle_forward": (1e-5, "rel"),
    "anchor_home_12.706N": (5e-4, "N"),
    "anchor_vertical_leg": (1e-8, "N"),
    "anchor_leg_weight": (1e-6, "N"),
    "id_paper": (1e-6, "N"),
    "id_random": (1e-6, "N"),
    "id_paper_asym": (1e-6, "N"),
    "id_random_asym": (1e-6, "N"),
    "power_balance": (1e-6, "rel"),
    "massless_legs_statics": (1e-6, "N"),
    "open_loop_drift_0.2s": (0.1, "mm"),
    "open_loop_drift_1s": (None, "mm"),
    "closure_pd_paper": (10.0, "um"),
    "end_stop_overrun": (1.5, "mm"),
}


def test_validate_quick_passes_and_writes_json(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["validate", "--quick", "--out", str(tmp_path), "--no-progress"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "ALL CHECKS PASSED" in printed
    doc = json.loads((tmp_path / "validation.json").read_text())
    assert doc["passed"] is True and doc["quick"] is True
    rows = {c["name"]: c for c in doc["checks"]}
    assert set(rows) == set(EXPECTED)
    for name, (threshold, unit) in EXPECTED.items():
        row = rows[name]
        assert row["passed"], row
        assert row["unit"] == unit and row["threshold"] == threshold, row
        assert row["samples"] > 0
        assert row["value"] is not None and row["value"] >= 0.0
        if threshold is not None:
            assert row["value"] <= threshold
        assert name in printed
    # a report-only row (no threshold) prints as "report", never as "pass"
    for line in printed.splitlines():
        name = line.split(" ", 1)[0]
        if name in EXPECTED:
            assert line.rstrip().endswith("report" if EXPECTED[name][0] is None else "pass"), line
    # the acceptance figures themselves, not just the pass flags
    assert rows["id_random_asym"]["value"] <= ID_TOLERANCE_N
    assert rows["closure_pd_paper"]["value"] <= 10.0
    assert rows["end_stop_overrun"]["samples"] == 12
    drift = rows["open_loop_drift_0.2s"]["details"]
    assert drift["position_mm_at_1s"] > drift["position_mm_at_0.2s"]
    # the MuJoCo/model gap is MuJoCo's first-order step error: halving the step halves it
    assert 1.6 < drift["mujoco_timestep_ratio_1ms_over_0.5ms_at_0.2s"] < 2.4


def test_validate_runs_on_a_users_design_file(tmp_path: Path) -> None:
    design_file = save_design(asymmetric_test_design().replace(name="user design"),
                              tmp_path / "mine.toml")
    code = cli.main(["validate", "--quick", "--design", str(design_file), "--out",
                     str(tmp_path / "out"), "--no-progress"])
    doc = json.loads((tmp_path / "out" / "validation.json").read_text())
    assert code == 0, [c for c in doc["checks"] if not c["passed"]]
    assert doc["design"] == "user design"
    rows = {c["name"]: c for c in doc["checks"]}
    assert rows["id_paper"]["design"] == "user design"
    assert rows["anchor_home_12.706N"]["design"].startswith("paper")


def test_validate_fails_loudly_when_the_model_is_wrong(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """A 2 µN error in the analytic model must turn the table red and the exit code 1."""
    real = dy.inverse_dynamics

    def slightly_wrong(*args: object, **kwargs: object) -> np.ndarray:
        return real(*args, **kwargs) + 2e-6  # type: ignore[arg-type]

    monkeypatch.setattr(dy, "inverse_dynamics", slightly_wrong)
    code = cli.main(["validate", "--quick", "--out", str(tmp_path), "--no-progress"])
    assert code == 1
    doc = json.loads((tmp_path / "validation.json").read_text())
    failed = {c["name"] for c in doc["checks"] if not c["passed"]}
    assert {"id_paper", "id_random", "id_paper_asym", "id_random_asym"} <= failed
    assert doc["passed"] is False


def test_asymmetric_design_has_teeth() -> None:
    """Ignoring its COM offsets or products of inertia changes the forces by far
    more than the 1e-6 N tolerance, so the asymmetric checks can fail."""
    d = asymmetric_test_design()
    traj, _ = random_smooth_trajectory(d, 3)
    s = traj.sample(np.linspace(0.0, 4.0, 40))
    base = smj.rigid_inverse_dynamics(d, s.pose, s.twist, s.twist_dot)
    from stewart import RigidBody

    for part in ("platform", "lower_leg", "upper_leg"):
        body = getattr(d, part)
        on_axis = RigidBody(mass=body.mass, com=[0.0, 0.0, body.com[2]],
                            inertia=np.diag(np.diag(body.inertia)))
        other = smj.rigid_inverse_dynamics(d.replace(**{part: on_axis}), s.pose, s.twist,
                                           s.twist_dot)
        assert np.max(np.abs(other - base)) > 1e-3, part


def test_paper_reference_for_the_default_design_is_the_papers() -> None:
    from stewart import paper_design
    from stewart.trajectory import paper_reference

    d = paper_design()
    ref, scale = paper_reference_for(d)
    t = np.linspace(0.0, 10.0, 101)
    assert scale == 1.0
    np.testing.assert_array_equal(ref.sample(t).pose, paper_reference(d.home_pose).sample(t).pose)


@pytest.mark.slow
def test_full_validation_passes() -> None:
    report = run_validation(quick=False, progress=False)
    assert report.passed, report.table()


def test_validate_refuses_a_singular_design_with_a_message(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # base joints exactly under the platform joints: six vertical legs, J⁻¹
    # singular at home (on main this ended in numpy's LinAlgError)
    import tomllib

    import tomli_w

    from stewart.design import design_to_toml, paper_design

    doc = tomllib.loads(design_to_toml(paper_design()))
    ang = np.deg2rad([a + s for a in (0.0, 120.0, 240.0) for s in (-15.0, 15.0)])
    ring = np.column_stack([0.1 * np.cos(ang), 0.1 * np.sin(ang), np.zeros(6)]).tolist()
    doc["geometry"].update(base_joints_m=ring, platform_joints_m=ring, stroke_m=[0.1, 0.8])
    path = tmp_path / "singular.toml"
    path.write_bytes(tomli_w.dumps(doc).encode())
    code = cli.main(["validate", "--quick", "--design", str(path), "--out",
                     str(tmp_path / "v"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1
    assert f"{path}: the home pose is not a valid pose" in err and "singularity" in err
    assert "Traceback" not in err
