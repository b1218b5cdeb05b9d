"""Third-party models: the importer measures them, the external plant runs them.

The models (tests/models/, built by tests/vendor_models.py in styles other
than the project's own MJCF, see tests/vendor_catalogue.py) come with their
ground truth from the construction; the oracles here are that truth, the
project's own generated plant (for our own export, imported back), MuJoCo's
own kinematics, and closed forms.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stewart import Friction, SlideSprings, cli, paper_design, save_design
from stewart.errors import InputError
from stewart.plants.external import ExternalPlant
from stewart.plants.importer import ExternalModel, import_mjcf
from stewart.plants.mjcf import build_mjcf
from stewart.plants.mujoco import MujocoPlant
from stewart.rotations import matrix_from_euler
from stewart.validate import asymmetric_test_design
from vendor_catalogue import CATALOGUE, model_path
from vendor_models import END_MASS, VendorOptions, vendor_model

NAMES = tuple(CATALOGUE)


@pytest.fixture(scope="module")
def imported() -> dict[str, object]:
    return {name: import_mjcf(model_path(name)) for name in NAMES}


_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def test_committed_models_are_what_the_catalogue_builds() -> None:
    # The ground truth below is the truth of the committed files.  The text
    # between the numbers must match exactly; the numbers to 1e-12 relative,
    # because numpy's trigonometry and products round the last bit
    # differently on different CPUs (files written on an Intel Xeon differ in
    # the 16th digit when rebuilt on an AMD EPYC).
    for name, (design, options) in CATALOGUE.items():
        committed = model_path(name).read_text(encoding="utf-8")
        built = vendor_model(design, options)[0]
        assert _NUMBER.split(committed) == _NUMBER.split(built), name
        a = np.array([float(x) for x in _NUMBER.findall(committed)])
        b = np.array([float(x) for x in _NUMBER.findall(built)])
        assert a.shape == b.shape, name
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=name)


@pytest.mark.parametrize("name", NAMES)
def test_import_recovers_the_construction(name: str, imported: dict[str, object]) -> None:
    design, options = CATALOGUE[name]
    _, truth = vendor_model(design, options)
    imp = imported[name]
    d = imp.design  # type: ignore[attr-defined]
    rep = imp.report  # type: ignore[attr-defined]
    # base frame = world here; the platform frame is the plate body's own
    np.testing.assert_allclose(d.base_joints, truth.base_centres, atol=1e-9)
    R = matrix_from_euler(d.home_pose[3:])
    np.testing.assert_allclose(d.home_pose[:3] + d.platform_joints @ R.T,
                               truth.platform_centres, atol=1e-9)
    assert rep.base_body == "world" and rep.platform_body == "top_plate"
    for i, leg in enumerate(rep.legs):
        assert leg.actuator == f"drive_{i + 1}"  # numbered in the actuator order
        assert leg.base_nonconcurrency_m == pytest.approx(truth.hinge_offset, abs=1e-9)
        assert leg.platform_nonconcurrency_m < 1e-9
        assert leg.slide_misalignment_rad == pytest.approx(np.radians(options.slide_tilt_deg),
                                                           abs=1e-9)
        assert leg.sign == truth.slide_signs[i]
        assert abs(leg.newton_per_ctrl) == pytest.approx(truth.newton_per_ctrl, rel=1e-12)
        assert leg.lower_mass_kg == pytest.approx(truth.lower_mass[i], rel=1e-9)
        assert leg.upper_mass_kg == pytest.approx(truth.upper_mass[i], rel=1e-9)
        assert leg.slide_stiffness_n_per_m == options.spring[0]
    assert d.platform.mass == pytest.approx(truth.platform_mass, rel=1e-9)
    np.testing.assert_allclose(d.home_pose[:3] + R @ d.platform.com, truth.platform_com_world,
                               atol=1e-12)
    assert d.actuator.force == pytest.approx(options.force_limit, rel=1e-12)
    assert d.friction.prismatic == options.damping[0]
    assert rep.mass_spread["mass"] == pytest.approx(
        max(abs(np.array(options.leg_mass_scale) - np.mean(options.leg_mass_scale)))
        / np.mean(options.leg_mass_scale), rel=1e-6)


def test_lumped_cardan_mass_is_reported(imported: dict[str, object]) -> None:
    rep = imported["b_weld_offsets"].report  # type: ignore[attr-defined]
    opts = CATALOGUE["b_weld_offsets"][1]
    # the base cardan, and the two small bodies of the three-hinge spherical joint
    for leg in rep.legs:
        assert leg.cardan_mass_kg == pytest.approx(opts.cardan_mass + END_MASS, rel=1e-12)
        assert leg.platform_end == "3 hinges"


def test_springs_are_measured_into_the_design(imported: dict[str, object]) -> None:
    rep = imported["e_springs_2ms"].report  # type: ignore[attr-defined]
    design = imported["e_springs_2ms"].design  # type: ignore[attr-defined]
    home = design.home_lengths
    k, rest = CATALOGUE["e_springs_2ms"][1].spring  # built: 500 N/m, rest 20 mm short
    for i, leg in enumerate(rep.legs):
        assert leg.slide_spring_rest_length_m == pytest.approx(home[i] + rest, abs=1e-12)
    np.testing.assert_array_equal(design.spring.stiffness, np.full(6, k))
    np.testing.assert_allclose(design.spring.rest_length, home + rest, rtol=0, atol=1e-12)
    # the spring's 500 N/m x 20 mm = 10 N is now in the design's static forces as in the
    # model's (it was the whole difference before the design held springs)
    assert rep.static_force_difference_n <= 1e-9
    assert not any("springs" in n and "not in the analytic" in n and "rotational" not in n
                   for n in rep.notes)
    assert not imported["a_connect"].design.spring.active  # type: ignore[attr-defined]


@pytest.mark.parametrize("which,base_joint", [("paper", "universal"), ("paper", "spherical"),
                                              ("asym", "universal")])
def test_our_own_export_imports_back_to_the_same_design(tmp_path: Path, which: str,
                                                         base_joint: str) -> None:
    design = paper_design() if which == "paper" else asymmetric_test_design()
    f = tmp_path / "own.xml"
    f.write_text(build_mjcf(design, base_joint=base_joint))  # type: ignore[arg-type]
    got = import_mjcf(f).design
    np.testing.assert_allclose(got.base_joints, design.base_joints, atol=1e-9)
    np.testing.assert_allclose(got.platform_joints, design.platform_joints, atol=1e-9)
    np.testing.assert_allclose(got.home_pose, design.home_pose, atol=1e-9)
    np.testing.assert_allclose(got.gravity, design.gravity, atol=1e-12)
    for part in ("lower_leg", "upper_leg", "platform"):
        a, b = getattr(got, part), getattr(design, part)
        assert a.mass == pytest.approx(b.mass, rel=1e-9)
        np.testing.assert_allclose(a.com, b.com, atol=1e-9)
        np.testing.assert_allclose(a.inertia, b.inertia, rtol=0,
                                   atol=1e-9 * np.abs(b.inertia).max())
    assert got.stroke == pytest.approx(design.stroke, abs=1e-12)
    assert got.friction.prismatic == design.friction.prismatic
    assert got.actuator.force == design.actuator.force


def test_our_own_export_with_springs_imports_back_the_springs(tmp_path: Path) -> None:
    springs = SlideSprings(stiffness=[500.0, 320.0, 0.0, 810.0, 45.0, 1500.0],
                           rest_length=[0.30, 0.42, 0.0, 0.36, 0.25, 0.38])
    design = asymmetric_test_design().replace(spring=springs)
    f = tmp_path / "sprung.xml"
    f.write_text(build_mjcf(design))
    imported = import_mjcf(f)
    np.testing.assert_array_equal(imported.design.spring.stiffness, springs.stiffness)
    np.testing.assert_allclose(imported.design.spring.rest_length, springs.rest_length,
                               rtol=0, atol=1e-12)
    # the generated model and the design agree on the static forces, springs included
    assert imported.report.static_force_difference_n <= 1e-9


def test_external_plant_is_the_generated_plant_on_our_own_export(tmp_path: Path) -> None:
    # Cs lives outside the generated MJCF (a passive torque of MujocoPlant): set it 0
    design = asymmetric_test_design().replace(friction=Friction(platform_joint=0.0))
    f = tmp_path / "own.xml"
    f.write_text(build_mjcf(design))
    ext, gen = ExternalPlant(f), MujocoPlant(design)
    a, b = ext.reset(), gen.reset()
    for k in range(400):
        forces = 12.0 + 6.0 * np.sin(0.02 * k + np.arange(6))
        a, b = ext.step(forces, 1e-3), gen.step(forces, 1e-3)
    for field in ("leg_lengths", "leg_rates", "actuator_forces", "pose", "twist"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=1e-9,
                                   err_msg=field)
    pose = design.home_pose + np.array([0.01, -0.008, 0.02, 0.08, -0.05, 0.1])
    twist = np.array([0.02, -0.01, 0.03, 0.2, 0.1, -0.3])
    a, b = ext.reset(pose, twist), gen.reset(pose, twist)
    for field in ("leg_lengths", "leg_rates", "pose", "twist"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=1e-12,
                                   err_msg=field)


def test_closure_solve_reaches_poses_and_leg_lengths(imported: dict[str, object]) -> None:
    imp = imported["b_weld_offsets"]
    kin, design = imp.kinematics, imp.design  # type: ignore[attr-defined]
    pose = design.home_pose + np.array([0.012, -0.007, 0.025, 0.1, -0.06, 0.15])
    q = kin.solve_qpos(pose)
    d = mujoco.MjData(kin.model)
    d.qpos[:] = q
    mujoco.mj_fwdPosition(kin.model, d)
    gap_m, gap_rad = kin.closure_gaps(d)
    assert gap_m < 1e-10 and gap_rad < 1e-10
    np.testing.assert_allclose(kin.pose(d), pose, atol=1e-10)
    # the other way: the model's own forward kinematics from its encoder lengths
    lengths = kin.encoder_lengths(q)
    q2 = kin.solve_qpos_from_lengths(lengths)
    d.qpos[:] = q2
    mujoco.mj_fwdPosition(kin.model, d)
    np.testing.assert_allclose(kin.pose(d), pose, atol=1e-9)
    # velocities: the measured twist is the requested one (MuJoCo's own cvel)
    plant = ExternalPlant(imp)  # type: ignore[arg-type]
    twist = np.array([0.01, 0.02, -0.03, 0.2, -0.1, 0.05])
    m = plant.reset(pose, twist)
    np.testing.assert_allclose(m.twist, twist, atol=1e-10)
    np.testing.assert_allclose(m.pose, pose, atol=1e-10)


def test_plant_measurement_agrees_with_finite_differences(imported: dict[str, object]) -> None:
    plant = ExternalPlant(imported["c_leg1_tree"])  # type: ignore[arg-type]
    m0 = plant.reset()
    forces = np.full(6, 14.0)
    prev = m0
    for _ in range(50):
        cur = plant.step(forces, 1e-3)
        # implicitfast updates the velocity first, then q with it: Δq/h is the new rate
        np.testing.assert_allclose((cur.leg_lengths - prev.leg_lengths) / 1e-3, cur.leg_rates,
                                   atol=1e-9)
        # the pose comes from the kinematics (no free joint here): first order in h
        np.testing.assert_allclose((cur.pose[:3] - prev.pose[:3]) / 1e-3, cur.twist[:3],
                                   atol=1e-4)
        prev = cur
    np.testing.assert_allclose(cur.actuator_forces, forces, atol=1e-12)  # applied as commanded


def _edit(name: str, tmp_path: Path, old: str, new: str, count: int = 1) -> Path:
    text = model_path(name).read_text()
    assert old in text
    f = tmp_path / f"{name}_edited.xml"
    f.write_text(text.replace(old, new, count))
    return f


def test_unsupported_models_are_refused_naming_what_was_found(tmp_path: Path) -> None:
    five = _edit("a_connect", tmp_path, '    <general name="drive_6"', '    <!-- ', 1)
    five.write_text(re.sub(r"<!-- [^\n]*", "", five.read_text()))
    with pytest.raises(InputError, match="slide strut6_slide has no actuator"):
        import_mjcf(five)
    rotary = _edit("a_connect", tmp_path, 'joint="strut3_slide" gainprm',
                   'joint="strut3_u1" gainprm')
    with pytest.raises(InputError, match="leg .* is driven by the rotary actuator 'drive_3'"):
        import_mjcf(rotary)
    servo = _edit("a_connect", tmp_path, 'joint="strut2_slide" gainprm="100.0"',
                  'joint="strut2_slide" gainprm="100.0" biastype="affine" biasprm="0 -100 0"')
    with pytest.raises(InputError, match="'drive_2' on leg .* is not a force actuator.*<motor>"):
        import_mjcf(servo)
    open_loops = tmp_path / "open.xml"
    open_loops.write_text(re.sub(r"<equality>.*</equality>", "", model_path("a_connect")
                                 .read_text(), flags=re.S))
    with pytest.raises(InputError, match="cannot tell the platform|not a six-legged platform"):
        import_mjcf(open_loops)
    single = _edit("a_connect", tmp_path, '<joint name="strut4_u2" class="ujoint" axis="0 1 0"/>',
                   "")
    with pytest.raises(InputError, match="leg 3: the base end .* does not locate a joint centre"):
        import_mjcf(single)
    with pytest.raises(InputError, match="does not exist"):
        import_mjcf(tmp_path / "missing.xml")
    not_mjcf = tmp_path / "robot.xml"
    not_mjcf.write_text("<robot name='x'><link name='a'/></robot>")
    with pytest.raises(InputError, match=r"robot\.xml is not an MJCF file: .*<robot>"):
        import_mjcf(not_mjcf)
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body><joint type='hinge'/></body></worldbody>"
                      "</mujoco>")
    with pytest.raises(InputError, match=r"MuJoCo cannot load .*broken\.xml: .*"):
        import_mjcf(broken)
    with pytest.raises(InputError, match="no body named 'nope'"):
        import_mjcf(ExternalModel(path=str(model_path("a_connect")), platform_body="nope"))


@pytest.mark.parametrize("name", ["b_weld_offsets", "c_leg1_tree", "e_springs_2ms"])
def test_closed_loop_tracks_on_a_foreign_model(name: str) -> None:
    from stewart.experiments import external_config, kd_bound, supervised_run

    cfg = external_config(model_path(name), duration=10.0)
    if name == "e_springs_2ms":
        # its own 500 Hz, and the |k_D| bound scaled to that rate (docs/external-models.md)
        assert cfg.rate_hz == pytest.approx(500.0)
        assert cfg.controller.kd_max == pytest.approx(kd_bound(cfg.design, 500.0))
        assert cfg.controller.kd_max < 0.6 * 2.0
    result, sup = supervised_run(cfg)
    s = result.summary()
    assert not s["diverged"] and s["saturated_fraction"] <= 0.01
    # measured 0.84 / 0.64 / 0.77 mm (docs/external-models.md)
    assert s["leg_rms_error_last_5s_m"] <= 1e-3
    assert result.metadata["controller"] == "robust-adaptive"
    assert not [e for e in sup.events if e.is_fault]
    assert result.metadata["plant_description"]["sha256"] == \
        imported_sha(model_path(name))


def imported_sha(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_cli_import_writes_design_and_report_and_refuses_existing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "b.toml"
    assert cli.main(["import-mjcf", str(model_path("b_weld_offsets")), "--out", str(out)]) == 0
    report = json.loads((tmp_path / "b.import.json").read_text())
    assert report["worst"]["nonconcurrency_m"] == pytest.approx(0.002, abs=1e-9)
    assert report["legs"][0]["actuator"] == "drive_1"
    from stewart import load_design

    assert load_design(out).base_joints.shape == (6, 3)
    assert "non-conc." in capsys.readouterr().out
    assert cli.main(["import-mjcf", str(model_path("b_weld_offsets")), "--out", str(out)]) == 1
    assert "exists; pass --force" in capsys.readouterr().err


def test_cli_run_on_a_2ms_model_uses_its_rate_and_records_the_model(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code = cli.main(["run", "--plant", str(model_path("e_springs_2ms")), "--duration", "1",
                     "--no-progress", "--out", str(out)])
    # the default law, with the springs in its feedforward, runs at 500 Hz
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    from stewart.experiments import kd_bound

    # its |k_D| bound is scaled to the model's rate (docs/external-models.md)
    assert summary["metadata"]["controller_params"]["kd_max"] == pytest.approx(
        kd_bound(import_mjcf(model_path("e_springs_2ms")).design, 500.0))
    assert summary["metadata"]["controller_params"]["kd_max"] < 1.2
    assert summary["rate_hz"] == pytest.approx(500.0)
    assert summary["plant_model"]["sha256"] == imported_sha(model_path("e_springs_2ms"))
    assert summary["plant_model"]["timestep_s"] == pytest.approx(0.002)
    assert summary["reference_scale"] == pytest.approx(1.0)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["plant_model"]["sha256"] == summary["plant_model"]["sha256"]
    assert (out / "import_report.json").is_file()
    # a rate the model's step does not divide is refused with both numbers
    assert cli.main(["run", "--plant", str(model_path("e_springs_2ms")), "--rate", "1000",
                     "--duration", "1", "--no-progress", "--out", str(tmp_path / "r2")]) == 1
    # --plant-timestep overrides the model's step
    out3 = tmp_path / "r3"
    assert cli.main(["run", "--plant", str(model_path("e_springs_2ms")), "--plant-timestep",
                     "0.001", "--duration", "0.5", "--no-progress", "--out", str(out3)]) in (0, 3)
    s3 = json.loads((out3 / "summary.json").read_text())
    assert s3["rate_hz"] == pytest.approx(1000.0)
    assert s3["plant_model"]["timestep_s"] == pytest.approx(0.001)


def test_cli_wrong_design_on_a_foreign_model_is_refused_unless_allowed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    paper = save_design(paper_design(), tmp_path / "paper.toml")
    args = ["run", "--plant", str(model_path("f_heavy_large")), "--design", str(paper),
            "--duration", "0.3", "--no-progress"]
    assert cli.main([*args, "--out", str(tmp_path / "a")]) == 1
    err = capsys.readouterr().err
    gap = float(re.search(r"puts the legs ([0-9.]+) mm away", err).group(1))  # type: ignore[union-attr]
    assert gap > 1.0 and "--allow-model-mismatch" in err
    assert not (tmp_path / "a").exists()  # refused before anything moved or was written
    # a design 2 mm off the model's (platform joints raised): refused, then allowed
    measured = import_mjcf(model_path("a_connect")).design
    off = save_design(measured.replace(platform_joints=measured.platform_joints
                                       + np.array([0.0, 0.0, 0.002])), tmp_path / "off.toml")
    args = ["run", "--plant", str(model_path("a_connect")), "--design", str(off),
            "--duration", "0.5", "--no-progress"]
    assert cli.main([*args, "--out", str(tmp_path / "b")]) == 1
    gap = float(re.search(r"puts the legs ([0-9.]+) mm away",  # type: ignore[union-attr]
                          capsys.readouterr().err).group(1))
    assert 1.0 < gap < 2.1
    assert cli.main([*args, "--allow-model-mismatch", "--out", str(tmp_path / "c")]) in (0, 3)
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["model_mismatch_m"] * 1e3 == pytest.approx(gap, abs=1e-3)


def test_model_options_need_a_model() -> None:
    assert cli.main(["run", "--keyframe", "home", "--duration", "0.1", "--no-progress",
                     "--out", "/nonexistent/never"]) == 1


def test_vendor_truth_uses_its_options() -> None:
    # the generator's truth is computed from the construction, not from MuJoCo
    _, truth = vendor_model(paper_design(), VendorOptions(hinge_offset=0.003))
    n = (truth.platform_centres - paper_design().base_joints)
    n /= np.linalg.norm(n, axis=1)[:, None]
    np.testing.assert_allclose(truth.base_centres, paper_design().base_joints + 0.0015 * n)


def test_validation_against_the_model_itself(imported: dict[str, object], tmp_path: Path
                                             ) -> None:
    from stewart.plants.external_validation import validate_external

    ideal = validate_external(imported["a_connect"], poses=20, samples=4)  # type: ignore[arg-type]
    assert ideal.poses == 20 and ideal.kinematic_max_m < 1e-9
    assert ideal.dynamic_max_n < 1e-2  # cardans and the leg spin, not zero
    off = validate_external(imported["b_weld_offsets"], poses=20, samples=4)  # type: ignore[arg-type]
    assert off.kinematic_max_m > 1e-5  # the 2 mm offsets and 0.3° tilts show
    assert any("do not meet" in line for line in off.explain())
    assert cli.main(["validate", "--plant", str(model_path("c_leg1_tree")), "--quick",
                     "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "external_validation.json").read_text())
    assert doc["poses"] == 200 and doc["kinematic_max_m"] < 1e-9


def test_cli_compare_on_a_foreign_model(tmp_path: Path) -> None:
    assert cli.main(["compare", "--plant", str(model_path("c_leg1_tree")), "--duration", "0.3",
                     "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "comparison.json").read_text())
    assert {r["plant_kind"] for r in rows} == {"external"} and len(rows) >= 5
    assert not (tmp_path / "sensitivity.md").exists()


def test_mjdata_buffer_view_and_fast_measurement(imported: dict[str, object]) -> None:
    """The shared step's helpers (stewart.plants.mjstep): one view that really
    is the mjData arrays, and a Measurement equal to the dataclass's own."""
    from stewart.plants.base import Measurement
    from stewart.plants.mjstep import data_buffer, measurement_of_rows

    plant = ExternalPlant(imported["c_leg1_tree"])  # type: ignore[arg-type]
    d = plant.data
    names = ("qpos", "qvel", "xpos", "cvel", "actuator_force")
    buf, off = data_buffer(d, names)
    plant.step(np.full(6, 20.0), 1e-3)
    for n in names:
        a = np.asarray(getattr(d, n)).ravel()
        np.testing.assert_array_equal(buf[off[n]:off[n] + a.size], a)
    out = np.arange(30.0).reshape(5, 6)
    fast = measurement_of_rows(0.25, out)
    ref = Measurement(time=0.25, leg_lengths=out[0], leg_rates=out[1], actuator_forces=out[2],
                      pose=out[3], twist=out[4])
    assert type(fast) is Measurement and fast.time == ref.time
    for field in ("leg_lengths", "leg_rates", "actuator_forces", "pose", "twist"):
        assert getattr(fast, field) is not None
        np.testing.assert_array_equal(getattr(fast, field), getattr(ref, field))
    with pytest.raises(AttributeError):
        fast.time = 1.0  # type: ignore[misc]  # still frozen


@pytest.mark.parametrize("name", NAMES)
def test_external_compiled_step_is_bitwise_the_bindings_step(name: str) -> None:
    # docs/plants.md "Compiled stepping": one compiled call per step, the same
    # operations in the same order as through the bindings
    fast = ExternalPlant(model_path(name))
    slow = ExternalPlant(model_path(name), compiled=False)
    assert (fast.stepping, slow.stepping) == ("compiled", "bindings")
    dt = 2 * fast.timestep
    forces = np.random.default_rng(3).normal(0.0, 60.0, (150, 6))
    for f in forces:
        a, b = fast.step(f, dt), slow.step(f, dt)
        for field in ("leg_lengths", "leg_rates", "actuator_forces", "pose", "twist"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    np.testing.assert_array_equal(fast.data.qpos, slow.data.qpos)
    np.testing.assert_array_equal(fast.data.qvel, slow.data.qvel)
    with pytest.raises(InputError, match="non-finite forces never reach the plant"):
        fast.step(np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]), dt)
    np.testing.assert_array_equal(fast.data.qpos, slow.data.qpos)  # nothing stepped
