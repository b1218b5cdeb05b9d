"""PlatformDesign and its parts: validation, derived quantities, TOML I/O."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from stewart import (
    ActuatorLimits,
    Friction,
    JointLimits,
    PlatformDesign,
    RigidBody,
    SlideSprings,
    load_design,
    paper_design,
    save_design,
)
from stewart.design import design_from_dict, design_to_toml
from stewart.errors import DesignError
from stewart.rotations import matrix_from_euler

# ------------------------------------------------------------------ RigidBody


def test_rigid_body_accepts_diagonal_shorthand() -> None:
    body = RigidBody(mass=2.0, com=[0.0, 0.0, 0.1], inertia=[0.02, 0.03, 0.04])
    np.testing.assert_array_equal(body.inertia, np.diag([0.02, 0.03, 0.04]))
    assert not body.inertia.flags.writeable and not body.com.flags.writeable


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass": "heavy"}, r"mass must be a number \[kg\]"),
        ({"mass": math.nan}, r"mass must be finite \[kg\]"),
        ({"mass": 0.0}, r"mass must be > 0 kg, got 0.0 kg"),
        ({"mass": -1.0}, r"mass must be > 0 kg"),
        ({"mass": 1.0, "com": [0.0, 0.0]}, r"com \[m\] must have shape \(3,\), got shape \(2,\)"),
        ({"mass": 1.0, "com": [0.0, np.inf, 0.0]}, r"com \[m\] must be finite"),
        ({"mass": 1.0, "inertia": [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]}, r"must be symmetric"),
        ({"mass": 1.0, "inertia": [1.0, 1.0, -0.1]}, r"must be positive definite"),
        ({"mass": 1.0, "inertia": [1.0, 1.0, 2.5]}, r"break the triangle inequality"),
        ({"mass": 1.0, "inertia": np.eye(2)}, r"inertia \[kg m\^2\] must have shape \(3, 3\)"),
    ],
)
def test_rigid_body_rejects(kwargs: dict, match: str) -> None:
    with pytest.raises(DesignError, match=match):
        RigidBody(**kwargs)


def test_rigid_body_is_frozen_and_compares_by_value() -> None:
    a = RigidBody(mass=1.0, inertia=[0.01, 0.01, 0.01])
    b = RigidBody(mass=1.0, inertia=[0.01, 0.01, 0.01])
    assert a == b and a != RigidBody(mass=1.0, inertia=[0.01, 0.01, 0.011])
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.mass = 2.0  # type: ignore[misc]


# ------------------------------------------------------------------ small limits


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: Friction(prismatic=-1.0), r"friction.prismatic must be >= 0 N s/m, got -1.0"),
        (lambda: Friction(base_joint=math.inf), r"friction.base_joint must be finite"),
        (lambda: Friction(platform_joint="x"), r"friction.platform_joint must be a number"),
        (lambda: ActuatorLimits(force=0.0), r"actuator.force must be > 0 N, got 0.0"),
        (lambda: ActuatorLimits(speed=-0.5), r"actuator.speed must be > 0 m/s"),
        (lambda: JointLimits(base_cone=0.0), r"joint_limits.base_cone must be in \(0, pi/2\]"),
        (lambda: JointLimits(platform_cone=2.0), r"platform_cone must be in \(0, pi/2\] rad, "
                                                 r"got 2.0 rad \(114.592 deg\)"),
    ],
)
def test_limit_objects_reject(factory: Callable[[], object], match: str) -> None:
    with pytest.raises(DesignError, match=match):
        factory()


# ------------------------------------------------------------------ PlatformDesign validation


def _points(paper: PlatformDesign) -> tuple[np.ndarray, np.ndarray]:
    return paper.base_joints.copy(), paper.platform_joints.copy()


def test_design_rejects_bad_joint_arrays(paper: PlatformDesign) -> None:
    b, p = _points(paper)
    with pytest.raises(DesignError, match=r"base_joints \[m\] must have shape \(6, 3\)"):
        PlatformDesign.from_points(b[:5], p)
    bad = p.copy()
    bad[2, 1] = np.nan
    with pytest.raises(DesignError, match=r"platform_joints \[m\] must be finite"):
        PlatformDesign.from_points(b, bad)
    dup = b.copy()
    dup[4] = dup[1]
    with pytest.raises(DesignError, match=r"base_joints must be six distinct points: joints 1 "
                                          r"and 4"):
        PlatformDesign.from_points(dup, p)
    with pytest.raises(DesignError, match=r"base_joints \[m\] must be numeric"):
        PlatformDesign(base_joints=[["a"] * 3] * 6, platform_joints=p)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("stroke", "match"),
    [
        ((0.48, 0.26), r"stroke must satisfy 0 < l_min < l_max"),
        ((0.3, 0.3), r"stroke must satisfy 0 < l_min < l_max"),
        ((-0.1, 0.5), r"stroke must satisfy 0 < l_min < l_max .*got \(-0.1, 0.5\)"),
        ((0.2, math.inf), r"stroke must satisfy"),
        ((0.2,), r"stroke must be \(l_min, l_max\) in m"),
        ("long", r"stroke must be \(l_min, l_max\) in m"),
    ],
)
def test_design_rejects_bad_stroke(paper: PlatformDesign, stroke: object, match: str) -> None:
    with pytest.raises(DesignError, match=match):
        PlatformDesign.from_points(*_points(paper), stroke=stroke)


def test_design_rejects_home_outside_stroke(paper: PlatformDesign) -> None:
    # home legs are 0.3611 m long: a stroke ending at 0.35 m cannot hold them
    with pytest.raises(DesignError, match=r"leg 0 length at the home pose is 0.3611 m, outside "
                                          r"the stroke \[0.2000, 0.3500\] m; move the joints"):
        PlatformDesign.from_points(*_points(paper), stroke=(0.2, 0.35))


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"leg_diameter": -0.01}, r"leg_diameter must be >= 0 m, got -0.01"),
        ({"leg_diameter": math.nan}, r"leg_diameter must be finite \[m\]"),
        ({"home_pose": [0, 0, 0.3, 0, math.pi / 2, 0]}, r"pitch 90.000 deg is at the Euler "
                                                        r"singularity"),
        ({"home_pose": [0, 0, 0.3]}, r"home_pose \[m, rad\] must have shape \(6,\)"),
        ({"gravity": [0, 0, np.nan]}, r"gravity \[m/s\^2\] must be finite"),
        ({"lower_leg": "steel"}, r"lower_leg must be a RigidBody, got str"),
        ({"friction": ActuatorLimits()}, r"friction must be a Friction, got ActuatorLimits"),
        ({"wheels": 4}, r"unknown design field\(s\): \['wheels'\]"),
    ],
)
def test_design_rejects_bad_fields(paper: PlatformDesign, overrides: dict, match: str) -> None:
    with pytest.raises(DesignError, match=match):
        PlatformDesign.from_points(*_points(paper), **overrides)


def test_from_points_applies_overrides(paper: PlatformDesign) -> None:
    b, p = _points(paper)
    d = PlatformDesign.from_points(b.tolist(), p.tolist(), stroke=(0.25, 0.5),
                                   leg_diameter=0.02, actuator=ActuatorLimits(force=120.0),
                                   name="mine")
    assert d.stroke == (0.25, 0.5) and d.leg_diameter == 0.02
    assert d.actuator.force == 120.0 and d.name == "mine"
    np.testing.assert_array_equal(d.base_joints, b)
    # fields not overridden keep their defaults
    assert d.platform == paper.platform and d.friction == paper.friction


def test_replace_validates_again(paper: PlatformDesign) -> None:
    assert paper.replace(leg_diameter=0.02).leg_diameter == 0.02
    with pytest.raises(DesignError, match="leg_diameter must be >= 0 m"):
        paper.replace(leg_diameter=-1.0)


def test_design_is_frozen(paper: PlatformDesign) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper.stroke = (0.1, 0.2)  # type: ignore[misc]
    assert not paper.base_joints.flags.writeable
    assert not paper.home_directions.flags.writeable


# ------------------------------------------------------------------ derived quantities


def test_derived_home_geometry(general_design: PlatformDesign) -> None:
    d = general_design
    R = matrix_from_euler(d.home_pose[3:])
    for i in range(6):
        leg = d.home_pose[:3] + R @ d.platform_joints[i] - d.base_joints[i]
        assert d.home_lengths[i] == pytest.approx(np.linalg.norm(leg), abs=1e-15)
        np.testing.assert_allclose(d.home_directions[i], leg / np.linalg.norm(leg), atol=1e-15)
        np.testing.assert_allclose(d.home_directions_platform[i], R.T @ d.home_directions[i],
                                   atol=1e-15)
        F = d.leg_frames[i]
        np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-14)
        assert np.linalg.det(F) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(F[:, 2], d.home_directions[i], atol=1e-14)


def test_paper_design_matches_table_one_and_design_notes(paper: PlatformDesign) -> None:
    # Table I with the inertia-axis remap (x was the symmetry axis), docs/conventions.md layout
    assert paper.platform.mass == 3.0 and paper.base.mass == 6.5
    np.testing.assert_array_equal(paper.platform.inertia, np.diag([0.062, 0.062, 0.012]))
    np.testing.assert_array_equal(paper.base.inertia, np.diag([0.027, 0.027, 0.054]))
    assert (paper.lower_leg.mass, paper.upper_leg.mass) == (1.0, 0.75)
    np.testing.assert_array_equal(paper.lower_leg.inertia, np.diag([0.003, 0.003, 0.00012]))
    np.testing.assert_array_equal(paper.upper_leg.inertia, np.diag([0.002, 0.002, 0.0001]))
    np.testing.assert_array_equal(paper.lower_leg.com, [0, 0, 0.125])
    np.testing.assert_array_equal(paper.upper_leg.com, [0, 0, -0.125])
    assert paper.stroke == (0.26, 0.48)
    np.testing.assert_allclose(paper.base_joints[:, 2], -0.05)
    np.testing.assert_allclose(paper.platform_joints[:, 2], 0.0)
    np.testing.assert_allclose(np.linalg.norm(paper.base_joints[:, :2], axis=1), 0.15)
    np.testing.assert_allclose(np.linalg.norm(paper.platform_joints[:, :2], axis=1), 0.10)
    base_deg = np.degrees(np.arctan2(paper.base_joints[:, 1], paper.base_joints[:, 0]))
    plat_deg = np.degrees(np.arctan2(paper.platform_joints[:, 1], paper.platform_joints[:, 0]))
    np.testing.assert_allclose(np.mod(base_deg, 360),
                               np.mod([-12.5, 12.5, 107.5, 132.5, 227.5, 252.5], 360), atol=1e-9)
    np.testing.assert_allclose(np.mod(plat_deg, 360),
                               np.mod([-47.5, 47.5, 72.5, 167.5, 192.5, 287.5], 360), atol=1e-9)
    # docs/conventions.md/§4 defaults the paper does not give
    assert paper.leg_diameter == 0.03
    assert paper.actuator.force == 300.0 and paper.actuator.speed == 0.5
    assert math.degrees(paper.joint_limits.base_cone) == pytest.approx(25.0)
    assert math.degrees(paper.joint_limits.platform_cone) == pytest.approx(40.0)
    assert (paper.friction.prismatic, paper.friction.base_joint,
            paper.friction.platform_joint) == (20.0, 0.05, 0.05)
    np.testing.assert_array_equal(paper.home_pose, [0, 0, 0.3, 0, 0, 0])
    np.testing.assert_allclose(paper.home_lengths, 0.3611, atol=5e-5)


def test_summary_reports_the_design_in_mm_and_deg(paper: PlatformDesign) -> None:
    d = paper.replace(stroke=(0.25, 0.5), name="summary test")
    text = d.summary()
    assert "design: summary test" in text
    assert "250.0 … 500.0 mm" in text
    assert f"{d.home_lengths[0] * 1e3:.2f}" in text
    assert "base 25.0 deg, platform 40.0 deg" in text
    assert len([ln for ln in text.splitlines() if ln.strip()[:1].isdigit()]) == 6


# ------------------------------------------------------------------ TOML


@pytest.mark.parametrize("which", ["paper", "general_design"])
def test_toml_round_trip(which: str, request: pytest.FixtureRequest, tmp_path: Path) -> None:
    design = request.getfixturevalue(which)
    path = save_design(design, tmp_path / "d.toml")
    back = load_design(path)
    # The home orientation is stored in degrees (for people); deg -> rad may
    # differ from the original by an ulp, everything else is exact.
    np.testing.assert_allclose(back.home_pose, design.home_pose, rtol=0, atol=1e-15)
    assert back.replace(home_pose=design.home_pose) == design
    assert back.name == design.name
    text = path.read_text()
    for key in ("base_joints_m", "stroke_m", "home_orientation_deg", "actuator_force_n",
                "inertia_kg_m2"):
        assert key in text  # units are part of every key


# ------------------------------------------------------------------ slide springs

_SPRINGS = SlideSprings(stiffness=[500.0, 0.0, 250.5, 500.0, 1e3, 3.0],
                        rest_length=[0.34, 0.0, 0.35, 0.30, 0.4, 0.36])


def test_slide_springs_default_off_and_broadcast_a_number(paper: PlatformDesign) -> None:
    assert not paper.spring.active
    assert np.array_equal(paper.spring.stiffness, np.zeros(6))
    s = SlideSprings(stiffness=500.0, rest_length=0.34)
    assert s.active
    assert np.array_equal(s.stiffness, np.full(6, 500.0))
    assert np.array_equal(s.rest_length, np.full(6, 0.34))
    with pytest.raises(ValueError):
        s.stiffness[0] = 1.0  # frozen arrays


@pytest.mark.parametrize("kwargs, match", [
    ({"stiffness": [1.0, 1.0, -2.0, 1.0, 1.0, 1.0]}, r"spring.stiffness of leg 2 must be >= 0"),
    ({"rest_length": -0.1}, r"spring.rest_length of leg 0 must be >= 0 m"),
    ({"stiffness": [1.0, 2.0]}, r"spring.stiffness \[N/m\] must have shape \(6,\)"),
    ({"stiffness": np.nan}, r"spring.stiffness \[N/m\] must be finite"),
])
def test_slide_springs_reject(kwargs: dict, match: str) -> None:
    with pytest.raises(DesignError, match=match):
        SlideSprings(**kwargs)


def test_design_rejects_a_spring_that_is_not_slide_springs(paper: PlatformDesign) -> None:
    with pytest.raises(DesignError, match="spring must be a SlideSprings"):
        paper.replace(spring=500.0)


def test_toml_round_trip_with_springs(paper: PlatformDesign, tmp_path: Path) -> None:
    design = paper.replace(spring=_SPRINGS)
    text = design_to_toml(design)
    assert "[spring]" in text and "stiffness_n_per_m" in text and "rest_length_m" in text
    back = load_design(save_design(design, tmp_path / "s.toml"))
    assert back.spring == _SPRINGS
    assert "slide springs" in design.summary()
    # a design without springs writes no [spring] table (older files stay as they were)
    assert "[spring]" not in design_to_toml(paper)
    bad = tmp_path / "bad.toml"
    bad.write_text("[spring]\nstiffness_n_per_m = [1, 2, 3]\n")
    with pytest.raises(DesignError, match=r"spring.stiffness_n_per_m"):
        load_design(bad)
    bad.write_text("[spring]\nstiffness = [1, 2, 3, 4, 5, 6]\n")
    with pytest.raises(DesignError, match=r"unknown key\(s\) \['stiffness'\] in \[spring\]"):
        load_design(bad)


def test_toml_partial_file_takes_defaults(tmp_path: Path) -> None:
    path = tmp_path / "partial.toml"
    path.write_text('name = "short"\n[geometry]\nstroke_m = [0.25, 0.47]\n'
                    '[limits]\nactuator_force_n = 150.0\n')
    d = load_design(path)
    ref = paper_design()
    assert d.stroke == (0.25, 0.47) and d.actuator.force == 150.0 and d.name == "short"
    np.testing.assert_array_equal(d.base_joints, ref.base_joints)
    assert d.platform == ref.platform


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('colour = "red"\n', r"unknown key\(s\) \['colour'\] in \[top level\]"),
        ('[geometry]\nstroke_mm = [260, 480]\n', r"unknown key\(s\) \['stroke_mm'\] in "
                                                 r"\[geometry\]; allowed:"),
        ('[limits]\nforce = 3\n', r"unknown key\(s\) \['force'\] in \[limits\]"),
        ('[platform]\nmass_kg = 3.0\ninertia = [1, 1, 1]\n', r"unknown key\(s\) \['inertia'\] "
                                                              r"in \[platform\]"),
        ('[platform]\nmass_kg = 3.0\n', r"\[platform\] needs key 'inertia_kg_m2'"),
        ('[platform]\nmass_kg = -3.0\ninertia_kg_m2 = [0.1, 0.1, 0.1]\n',
         r"\[platform\] mass must be > 0 kg"),
        ('[geometry]\nstroke_m = [0.5, 0.2]\n', r"bad.toml: stroke must satisfy"),
        ('[geometry\n', r"is not valid TOML"),
    ],
)
def test_toml_errors(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(DesignError, match=match):
        load_design(path)


def test_toml_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DesignError, match=r"nope.toml does not exist"):
        load_design(tmp_path / "nope.toml")


def test_design_from_dict_matches_toml_text(paper: PlatformDesign) -> None:
    import tomllib

    doc = tomllib.loads(design_to_toml(paper))
    assert design_from_dict(doc) == paper


# ---------------------------------------------------------------- strict design files

_STRICT_CASES = [
    (lambda t: t.replace("mass_kg = 3.0", "mass_kg = true", 1),
     r"platform\.mass_kg must be a number, got True \(a bool\)"),
    (lambda t: t.replace("mass_kg = 3.0", 'mass_kg = "3"', 1),
     r"platform\.mass_kg must be a number, got '3' \(a string\)"),
    (lambda t: t.replace("[platform]", "platform = 3\n[platform_x]", 1),
     r"\[platform\] must be a table, got 3 \(a number\)|unknown key"),
    (lambda t: t.replace("stroke_m = [", "stroke_m = [1.0, ", 1),
     r"geometry\.stroke_m must be a list of 2 numbers"),
]


@pytest.mark.parametrize("edit, message", _STRICT_CASES)
def test_design_files_are_read_strictly_with_the_key_path(tmp_path: Path, edit, message) -> None:
    good = tmp_path / "good.toml"
    save_design(paper_design(), good)
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(good.read_text()))
    with pytest.raises(DesignError, match=message) as info:
        load_design(bad)
    assert str(bad) in str(info.value)


def test_binary_and_directory_design_files_get_clear_messages(tmp_path: Path) -> None:
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00junk")
    with pytest.raises(DesignError, match="is not UTF-8 text"):
        load_design(binary)
    with pytest.raises(DesignError, match="is a directory"):
        load_design(tmp_path)


# ---------------------------------------------------------------- the home pose is a valid pose

def test_home_below_the_base_plate_is_refused(paper: PlatformDesign) -> None:
    # Mirrored below the base: every leg length is in the stroke and the cones
    # (measured from the home directions) are trivially met, so only the
    # explicit check catches it; on main before this check it was "valid".
    home = paper.home_pose.copy()
    home[2] = -home[2]
    with pytest.raises(DesignError, match=r"leg 0 points downwards at the home pose: its "
                                          r"platform joint is \d+\.\d mm below its base joint "
                                          r"\(home z = -\d+\.\d mm\)"):
        paper.replace(home_pose=home)


def test_home_with_crossing_legs_is_refused(paper: PlatformDesign) -> None:
    # legs too thick for their spacing: the clearance limit fails at home itself
    with pytest.raises(DesignError, match=r"the home pose is not a valid pose: .*clearance"):
        paper.replace(leg_diameter=0.2)


def test_design_files_hold_home_to_the_default_singularity_threshold(
        paper: PlatformDesign, tmp_path: Path) -> None:
    # Nearly vertical legs (base joints under the platform joints, offset by
    # 1°): a design object (q above the 0.01 floor), but a file describing it
    # is refused, since q at home is below the default threshold 0.1.
    def ring(radius: float, z: float, half: float) -> np.ndarray:
        ang = np.deg2rad([a + s for a in (0.0, 120.0, 240.0) for s in (-half, half)])
        return np.column_stack([radius * np.cos(ang), radius * np.sin(ang), np.full(6, z)])

    weak = PlatformDesign.from_points(ring(0.1, 0.0, 15.0), ring(0.1, 0.0, 16.0),
                                      stroke=(0.1, 0.8))
    path = tmp_path / "weak.toml"
    save_design(weak, path)
    with pytest.raises(DesignError, match=rf"{path}: the home pose is not a valid pose: .*"
                                          r"singularity"):
        load_design(path)
