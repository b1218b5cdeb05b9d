"""Calibration on simulated ADXL335 data: offsets within 5 mg, scales within 0.5 %.

The simulated parts have zero-g offsets up to ±150 mV (X, Y) and ±300 mV (Z),
sensitivity errors up to ±5 %, cross-axis terms up to ±1 %, the datasheet
noise, ADC transition noise (0.3 counts RMS), 10-bit truncation and the
firmware's 16x oversampling; the poses are misaligned by up to 2°.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from stewart.errors import CalibrationError, InputError
from stewart.rotations import matrix_from_euler
from stewart.sensors.adxl335 import ADC_BITS, Adxl335Model, gravity_from_tilt
from stewart.sensors.calibration import (
    POSE_TILTS,
    SIX_POSES,
    Calibration,
    StillnessConfig,
    calibrate_ellipsoid,
    calibrate_six_position,
    fit_ellipsoid,
    fit_six_position,
    nominal_calibration,
    orientation_tilt,
)
from stewart.sensors.tilt import tilt_from_gravity

AXIS_UP = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
           "+z": (0, 0, 1), "-z": (0, 0, -1)}


def true_offset_counts(model: Adxl335Model) -> np.ndarray:
    """Mean reading at 0 g (the -0.5 is the mean of the ADC's truncation)."""
    return model.zero_g_v / model.supply_v * 2**ADC_BITS - 0.5


def true_gain_counts(model: Adxl335Model) -> np.ndarray:
    """counts - offset = K a, K (3, 3) [counts/g]."""
    return model.sensitivity_at_supply_v_per_g / model.supply_v * 2**ADC_BITS * model.gain_matrix


def misaligned(g: np.ndarray, rng: np.random.Generator, max_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = math.radians(rng.uniform(0, max_deg))
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k
    return R @ g


def reading(model: Adxl335Model, g, rng, frames: int = 100) -> np.ndarray:
    per_frame = model.sample_counts(np.broadcast_to(np.asarray(g, float), (frames, 3)), rng,
                                    oversample=16, adc_noise_counts=0.3)
    return per_frame.mean(axis=0)


def check_offsets_and_scales(cal: Calibration, model: Adxl335Model) -> tuple[float, float]:
    K = true_gain_counts(model)
    sens = np.diag(K)
    off_err_g = np.abs(cal.offset_counts - true_offset_counts(model)) / sens
    scale_err = np.abs(cal.sensitivity_counts_per_g / sens - 1.0)
    assert np.all(off_err_g < 0.005), f"offset errors {off_err_g * 1e3} mg"
    assert np.all(scale_err < 0.005), f"scale errors {scale_err * 100} %"
    return float(off_err_g.max()), float(scale_err.max())


@pytest.mark.parametrize("seed", range(12))
def test_six_position_recovers_offsets_and_scales(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = Adxl335Model.random_part(rng)
    readings = {p: reading(model, misaligned(np.array(AXIS_UP[p], float), rng, 2.0), rng)
                for p in SIX_POSES}
    cal = fit_six_position(readings)
    check_offsets_and_scales(cal, model)
    assert cal.method == "six-position" and cal.readings == 6


def random_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("seed", range(8))
def test_ellipsoid_recovers_offsets_and_scales(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    model = Adxl335Model.random_part(rng)
    dirs = random_directions(rng, 24)
    data = np.stack([reading(model, g, rng, frames=50) for g in dirs])
    cal = fit_ellipsoid(data)
    check_offsets_and_scales(cal, model)
    assert cal.residual_g < 0.002


def test_ellipsoid_corrects_cross_axis_where_six_position_cannot() -> None:
    """With a symmetric (observable) cross-axis matrix the ellipsoid fit removes
    it; the per-axis six-position fit leaves its error in the tilt."""
    rng = np.random.default_rng(5)
    cross = np.array([[0, 0.01, -0.008], [0.01, 0, 0.009], [-0.008, 0.009, 0]])
    model = Adxl335Model(offset_v=np.array([0.1, -0.12, 0.2]),
                         scale_error=np.array([0.04, -0.03, 0.05]), cross_axis=cross)
    six = fit_six_position({p: reading(model, AXIS_UP[p], rng) for p in SIX_POSES})
    ell = fit_ellipsoid(np.stack([reading(model, g, rng, 50) for g in random_directions(rng, 30)]))
    roll = rng.uniform(-math.radians(45), math.radians(45), 200)
    pitch = rng.uniform(-math.radians(45), math.radians(45), 200)
    counts = model.sample_counts(gravity_from_tilt(roll, pitch), rng, adc_noise_counts=0.3)
    errs = {}
    for name, cal in (("six", six), ("ellipsoid", ell)):
        r, p = tilt_from_gravity(cal.accel_from_counts(counts))
        errs[name] = math.degrees(max(np.abs(r - roll).max(), np.abs(p - pitch).max()))
    assert errs["ellipsoid"] < 0.25
    assert errs["six"] > errs["ellipsoid"]


def _worst_tilt_error_deg(cal: Calibration, model: Adxl335Model,
                          rng: np.random.Generator) -> float:
    roll = rng.uniform(-math.radians(45), math.radians(45), 200)
    pitch = rng.uniform(-math.radians(45), math.radians(45), 200)
    counts = model.sample_counts(gravity_from_tilt(roll, pitch), rng, adc_noise_counts=0.3)
    r, p = tilt_from_gravity(cal.accel_from_counts(counts))
    return math.degrees(max(np.abs(r - roll).max(), np.abs(p - pitch).max()))


@pytest.mark.parametrize("seed", range(8))
def test_six_position_full_matrix_recovers_the_whole_gain(seed: int) -> None:
    """Square poses (≤ 0.2° off): the full fit recovers K including its
    cross-axis terms (asymmetric ones too, which the ellipsoid cannot see), so
    the tilt error is far below the per-axis fit's on the same readings."""
    rng = np.random.default_rng(300 + seed)
    model = Adxl335Model.random_part(rng)
    readings = {p: reading(model, misaligned(np.array(AXIS_UP[p], float), rng, 0.2), rng)
                for p in SIX_POSES}
    full = fit_six_position(readings, full_matrix=True)
    per_axis = fit_six_position(readings)
    assert full.method == "six-position-full" and full.readings == 6
    check_offsets_and_scales(full, model)
    K = true_gain_counts(model)
    K_fit = np.linalg.inv(full.matrix_g_per_count)
    assert np.max(np.abs(K_fit - K)) < 0.003 * np.min(np.diag(K)), K_fit - K
    err_full = _worst_tilt_error_deg(full, model, rng)
    err_axis = _worst_tilt_error_deg(per_axis, model, rng)
    # single frames at up to 45°: quantisation and noise alone give ≈ 0.2–0.25°
    assert err_full < 0.4
    assert err_full < 0.5 * err_axis


def test_six_position_full_matrix_refuses_a_tilted_pose() -> None:
    rng = np.random.default_rng(7)
    model = Adxl335Model.random_part(rng)
    readings = {p: reading(model, AXIS_UP[p], rng) for p in SIX_POSES}
    tilted = dict(readings)
    tilted["+x"] = reading(model, matrix_from_euler(np.array([0.0, math.radians(3.0), 0.0]))
                           @ np.array([1.0, 0.0, 0.0]), rng)
    # 3° -> sin 3° / 3 = 17.4 mg from the mean offset
    with pytest.raises(CalibrationError, match=r"±X poses' midpoint is 1[6-9]\.\d mg from "
                                               r"the offset.*limit 6\.0 mg.*per-axis"):
        fit_six_position(tilted, full_matrix=True)
    fit_six_position(tilted)  # the per-axis fit tolerates it (scale error 1 - cos 3°)
    with pytest.raises(InputError, match="max_midpoint_spread_g must be finite and > 0"):
        fit_six_position(readings, full_matrix=True, max_midpoint_spread_g=0.0)


def test_nominal_calibration_of_a_nominal_part() -> None:
    model = Adxl335Model()
    cal = nominal_calibration()
    rng = np.random.default_rng(0)
    for pose, g in AXIS_UP.items():
        a = cal.accel_from_counts(reading(model, g, rng))
        assert np.allclose(a, g, atol=0.01), pose
    assert cal.method == "nominal"
    assert np.allclose(cal.sensitivity_counts_per_g, 102.4)


def test_toml_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    model = Adxl335Model.random_part(rng)
    cal = fit_ellipsoid(np.stack([reading(model, g, rng, 20) for g in random_directions(rng, 20)]),
                        note="board #3")
    path = cal.save(tmp_path / "sub" / "cal.toml")
    text = path.read_text()
    assert "method = \"ellipsoid\"" in text and "residual_g" in text and "created" in text
    back = Calibration.load(path)
    assert np.array_equal(back.offset_counts, cal.offset_counts)
    assert np.array_equal(back.matrix_g_per_count, cal.matrix_g_per_count)
    assert (back.method, back.created, back.residual_g, back.readings, back.note) == \
        (cal.method, cal.created, cal.residual_g, cal.readings, cal.note)


def test_bad_calibration_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="does not exist.*stewart calibrate --out"):
        Calibration.load(tmp_path / "missing.toml")
    with pytest.raises(CalibrationError, match="no \\[calibration\\] table"):
        Calibration.from_toml("x = 1")
    with pytest.raises(CalibrationError, match="format_version"):
        Calibration.from_toml("[calibration]\nformat_version = 7\n")
    good = nominal_calibration().to_toml()
    with pytest.raises(CalibrationError, match="missing keys"):
        Calibration.from_toml(good.replace("method = \"nominal\"", ""))
    with pytest.raises(CalibrationError, match="determinant"):
        Calibration(offset_counts=np.full(3, 512.0), matrix_g_per_count=-np.eye(3) / 100,
                    method="nominal")
    with pytest.raises(CalibrationError, match="outside 20..400"):
        Calibration(offset_counts=np.full(3, 512.0), matrix_g_per_count=np.eye(3),
                    method="nominal")


def test_ellipsoid_needs_each_axis_up_and_down() -> None:
    rng = np.random.default_rng(2)
    model = Adxl335Model()
    dirs = random_directions(rng, 40)
    dirs[:, 2] = np.abs(dirs[:, 2]) + 0.6  # Z never points down
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    with pytest.raises(CalibrationError, match="Z axis both up and down"):
        fit_ellipsoid(np.stack([reading(model, g, rng, 20) for g in dirs]))
    with pytest.raises(CalibrationError, match="at least 12"):
        fit_ellipsoid(np.zeros((5, 3)))


# ---- the guided procedures, with a simulated user and sensor ----

@dataclass
class Pt:
    t_s: float
    counts: np.ndarray


class SimulatedBench:
    """A sensor that a simulated user moves: after each move it wobbles for
    ``wobble_s`` (the hand letting go), then rests."""

    def __init__(self, model: Adxl335Model, seed: int, rate_hz: float = 100.0,
                 wobble_s: float = 0.8) -> None:
        self.model = model
        self.rng = np.random.default_rng(seed)
        self.t = 0.0
        self.dt = 1.0 / rate_hz
        self.g = np.array([0.0, 0.0, 1.0])
        self.wobble_s = wobble_s
        self.wobble_until = 0.0
        self.log: list[str] = []

    def clock(self) -> float:
        return self.t

    def place(self, roll: float, pitch: float) -> None:
        self.g = gravity_from_tilt(roll, pitch)
        self.wobble_until = self.t + self.wobble_s

    def samples(self):
        while True:
            self.t += self.dt
            g = self.g
            if self.t < self.wobble_until:
                g = g + self.rng.normal(scale=0.1, size=3)
            yield Pt(self.t, self.model.sample_counts(g, self.rng, adc_noise_counts=0.3))


def test_guided_six_position_with_a_careful_user() -> None:
    model = Adxl335Model.random_part(np.random.default_rng(42))
    bench = SimulatedBench(model, seed=1)
    prompts: list[str] = []
    starts: list[float] = []

    def on_pose(name: str) -> None:
        bench.place(*POSE_TILTS[name])
        starts.append(bench.t)

    cal = calibrate_six_position(bench.samples(), prompt=prompts.append, confirm=lambda s: None,
                                 clock=bench.clock, on_pose=on_pose)
    check_offsets_and_scales(cal, model)
    assert sum("accepted" in p for p in prompts) == 6
    assert not any("rejected" in p for p in prompts)
    # each pose took the wobble, the settle time and the still window
    assert bench.t > 6 * (0.8 + 1.5)


def test_guided_six_position_rejects_wrong_and_tilted_poses() -> None:
    model = Adxl335Model.random_part(np.random.default_rng(43))
    bench = SimulatedBench(model, seed=2)
    prompts: list[str] = []
    asked: list[str] = []

    def on_pose(name: str) -> None:
        asked.append(name)
        roll, pitch = POSE_TILTS[name]
        if name == "+x" and asked.count("+x") == 1:
            roll, pitch = POSE_TILTS["+y"]  # the user mixes up the axes once
        if name == "-y" and asked.count("-y") == 1:
            pitch += math.radians(25)  # ... and rests -y on a slope once
        bench.place(roll, pitch)

    cal = calibrate_six_position(bench.samples(), prompt=prompts.append, confirm=lambda s: None,
                                 clock=bench.clock, on_pose=on_pose)
    rejected = [p for p in prompts if p.startswith("rejected")]
    assert len(rejected) == 2
    assert "pose +x: axis X reads" in rejected[0]
    assert "axis Y: axis X changed by" in rejected[1] and "redo both" in rejected[1]
    assert asked == ["+z", "-z", "+x", "+x", "-x", "+y", "-y", "+y", "-y"]
    check_offsets_and_scales(cal, model)


def test_guided_six_position_gives_up_after_max_attempts() -> None:
    bench = SimulatedBench(Adxl335Model(), seed=3, wobble_s=0.1)
    with pytest.raises(CalibrationError, match="pose \\+z was rejected 2 times"):
        calibrate_six_position(bench.samples(), prompt=lambda s: None, confirm=lambda s: None,
                               clock=bench.clock, max_attempts=2,
                               on_pose=lambda name: bench.place(math.pi / 2, 0.0))


def test_waiting_for_stillness_times_out() -> None:
    bench = SimulatedBench(Adxl335Model(), seed=4, wobble_s=1e9)
    with pytest.raises(CalibrationError, match="did not keep still.*within 3 s"):
        calibrate_six_position(bench.samples(), prompt=lambda s: None, confirm=lambda s: None,
                               clock=bench.clock, stillness=StillnessConfig(timeout_s=3.0),
                               on_pose=lambda name: bench.place(*POSE_TILTS[name]))


def test_guided_ellipsoid() -> None:
    rng = np.random.default_rng(44)
    model = Adxl335Model.random_part(rng)
    bench = SimulatedBench(model, seed=5)
    cal = calibrate_ellipsoid(bench.samples(), orientations=16, prompt=lambda s: None,
                              confirm=lambda s: None, clock=bench.clock,
                              on_pose=lambda k: bench.place(*orientation_tilt(k)))
    check_offsets_and_scales(cal, model)
    assert cal.readings == 16


def test_orientation_spread_covers_the_sphere() -> None:
    g = np.stack([gravity_from_tilt(*orientation_tilt(k)) for k in range(20)])
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0)
    assert np.all(g.max(axis=0) > 0.99) and np.all(g.min(axis=0) < -0.99)
    # POSE_TILTS put the named axis up: R^T e_z of the matrix convention
    for name, (roll, pitch) in POSE_TILTS.items():
        up = matrix_from_euler([roll, pitch, 0.3]).T @ np.array([0, 0, 1.0])
        assert np.allclose(up, AXIS_UP[name], atol=1e-12), name


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("aref_v = 3.3", "aref_v = true"),
     r"calibration\.aref_v must be a number, got True \(a bool\)"),
    (lambda t: t.replace("aref_v = 3.3", 'aref_v = "3.3"'),
     r"calibration\.aref_v must be a number, got '3.3' \(a string\)"),
    (lambda t: t.replace("readings = 0", "readings = 1.5"),
     r"calibration\.readings must be an integer"),
    (lambda t: t.replace("aref_v = 3.3", "aref_v = 3.3\naref = 5.0"),
     r"unknown key\(s\) \['aref'\]"),
    (lambda t: t.replace("offset_counts = [", "offset_counts = [1.0, "),
     r"calibration\.offset_counts must be a list of 3 numbers"),
])
def test_calibration_files_are_read_strictly(tmp_path, edit, message) -> None:
    from stewart.errors import CalibrationError
    from stewart.sensors.calibration import Calibration, nominal_calibration

    bad = tmp_path / "cal.toml"
    bad.write_text(edit(nominal_calibration().to_toml()))
    with pytest.raises(CalibrationError, match=message):
        Calibration.load(bad)


def test_binary_and_directory_calibration_files_get_clear_messages(tmp_path) -> None:
    from stewart.errors import CalibrationError
    from stewart.sensors.calibration import Calibration

    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\x00junk")
    with pytest.raises(CalibrationError, match="is not UTF-8 text"):
        Calibration.load(binary)
    with pytest.raises(CalibrationError, match="is a directory"):
        Calibration.load(tmp_path)
