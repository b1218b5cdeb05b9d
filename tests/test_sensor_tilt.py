"""Tilt equations (eqs. 31-32), magnitude gate, filters, pose mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stewart.errors import InputError
from stewart.rotations import matrix_from_euler
from stewart.sensors.adxl335 import gravity_from_tilt
from stewart.sensors.tilt import (
    LowPassFilter,
    PoseMapConfig,
    PoseMapper,
    TiltConfig,
    TiltEstimator,
    TiltToPose,
    ZProfile,
    tilt_from_gravity,
)

EPS = 1e-6
rolls = st.floats(-math.pi + EPS, math.pi - EPS)
pitches = st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@given(rolls, pitches, st.floats(-math.pi, math.pi), st.floats(0.2, 3.0))
def test_tilt_of_generated_gravity_to_1e_9_rad(roll: float, pitch: float, yaw: float,
                                               scale: float) -> None:
    """Gravity from the rotation matrix (independent of eq. 30) at any yaw and
    any magnitude gives back roll and pitch to 1e-9 rad."""
    g = scale * matrix_from_euler([roll, pitch, yaw]).T @ np.array([0.0, 0.0, 1.0])
    r, p = tilt_from_gravity(g)
    assert abs(wrap(float(r) - roll)) < 1e-9
    assert abs(float(p) - pitch) < 1e-9


@given(rolls, pitches)
def test_eq30_matches_the_rotation_matrix(roll: float, pitch: float) -> None:
    g = gravity_from_tilt(roll, pitch)
    ref = matrix_from_euler([roll, pitch, 0.0]).T @ np.array([0.0, 0.0, 1.0])
    assert np.allclose(g, ref, atol=1e-15)


def test_tilt_is_vectorised_and_keeps_quadrants() -> None:
    roll = np.linspace(-3.1, 3.1, 50)
    pitch = np.linspace(-1.5, 1.5, 50)
    r, p = tilt_from_gravity(gravity_from_tilt(roll, pitch))
    assert r.shape == (50,) and np.allclose(r, roll, atol=1e-12) and np.allclose(p, pitch)
    with pytest.raises(InputError, match="shape"):
        tilt_from_gravity([1.0, 2.0])


def test_magnitude_gate_drops_accelerating_samples() -> None:
    est = TiltEstimator(TiltConfig(magnitude_tolerance_g=0.15))
    assert est.update(0.00, [0, 0, 1.0]) is not None
    assert est.update(0.01, [0, 0, 1.2]) is None        # 0.2 g too much
    assert est.update(0.02, [0, 0.5, 0.5]) is None      # 0.71 g
    assert est.update(0.03, [0, 0, float("nan")]) is None
    out = est.update(0.04, [0.0, 0.1, 0.9])
    assert out is not None and abs(out.magnitude_g - math.hypot(0.1, 0.9)) < 1e-12
    assert (est.accepted, est.rejected) == (2, 3)


def test_first_order_step_response_is_exact() -> None:
    f = LowPassFilter(1, cutoff_hz=5.0)
    tau = 1 / (2 * math.pi * 5.0)
    f.step(0.0, 0.0)
    dt = 0.01
    for k in range(1, 60):
        y = float(f.step(1.0, dt))
        assert abs(y - (1 - math.exp(-k * dt / tau))) < 1e-12


def test_second_order_step_is_monotone_and_slower() -> None:
    f1, f2 = LowPassFilter(1, 5.0), LowPassFilter(2, 5.0)
    f1.step(0.0, 0.0)
    f2.step(0.0, 0.0)
    prev = 0.0
    for _ in range(200):
        y1, y2 = float(f1.step(1.0, 0.01)), float(f2.step(1.0, 0.01))
        assert prev <= y2 <= y1 <= 1.0  # no overshoot, lags the first order
        prev = y2
    assert abs(prev - 1.0) < 1e-9  # unit DC gain


@pytest.mark.parametrize("kind", ["first-order", "second-order"])
def test_filter_delay_matches_its_stated_value(kind: str) -> None:
    """A 0.5 Hz tilt sine sampled at 100 Hz: measured delay = delay_s(0.01)."""
    cfg = TiltConfig(filter=kind, cutoff_hz=5.0)
    est = TiltEstimator(cfg)
    w = 2 * math.pi * 0.5
    t = np.arange(0, 8, 0.01)
    roll = math.radians(20) * np.sin(w * t)
    out = []
    for ti, ri in zip(t, roll, strict=True):
        e = est.update(float(ti), gravity_from_tilt(ri, 0.0))
        assert e is not None
        out.append(e.roll_filtered_rad)
    m = t > 2
    A = np.column_stack([np.sin(w * t[m]), np.cos(w * t[m])])
    a, b = np.linalg.lstsq(A, np.asarray(out)[m], rcond=None)[0]
    lag = -math.atan2(b, a) / w
    assert abs(lag - cfg.delay_s(0.01)) < 1e-3
    n = 1 if kind == "first-order" else 2
    assert abs(math.hypot(a, b) / math.radians(20) - (1 + (w / (2 * math.pi * 5)) ** 2)
               ** (-n / 2)) < 2e-3


def test_mapping_scale_offset_limits_and_rate() -> None:
    cfg = PoseMapConfig(roll_scale=0.5, pitch_scale=-1.0, roll_offset_rad=0.01,
                        roll_limit_rad=0.2, pitch_limit_rad=0.3, max_rate_rad_s=1.0)
    m = PoseMapper(cfg)
    pose, limited = m.map(0.0, 0.1, 0.05)
    assert np.allclose(pose, [0, 0, 0.3, 0.06, -0.05, 0]) and not limited
    pose, limited = m.map(0.01, 1.0, 0.05)  # roll 0.51 -> clip 0.2 -> rate 0.06 + 0.01
    assert limited and abs(pose[3] - 0.07) < 1e-12
    t, prev = 0.01, pose[3]
    for _ in range(100):
        t += 0.01
        pose, _ = m.map(t, 1.0, 0.05)
        assert pose[3] - prev <= 0.01 + 1e-12
        prev = pose[3]
    assert abs(pose[3] - 0.2) < 1e-12  # settles on the clip


def test_z_profile_like_eq34() -> None:
    chain = TiltToPose(mapping=PoseMapConfig(z_profile=ZProfile()))
    for t in np.arange(0.0, 2.0, 0.01):
        out = chain.update(10.0 + t, [0, 0, 1.0])  # stream time need not start at 0
        assert out is not None
        assert abs(out.pose[2] - (0.3 + 0.05 * math.sin(2 * t))) < 1e-12
        assert out.pose[0] == out.pose[1] == out.pose[5] == 0.0


def test_chain_follows_a_static_tilt() -> None:
    chain = TiltToPose()
    roll, pitch = math.radians(12), math.radians(-7)
    for k in range(300):
        out = chain.update(k * 0.01, gravity_from_tilt(roll, pitch))
    assert out is not None
    assert abs(out.pose[3] - roll) < 1e-9 and abs(out.pose[4] - pitch) < 1e-9


def test_config_validation_names_the_value() -> None:
    with pytest.raises(InputError, match="cutoff_hz 0"):
        TiltConfig(cutoff_hz=0)
    with pytest.raises(InputError, match="filter 'median'"):
        TiltConfig(filter="median")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="roll_limit_rad 2"):
        PoseMapConfig(roll_limit_rad=2.0)
    with pytest.raises(InputError, match="home_pose"):
        PoseMapConfig(home_pose=(0.0, 0.0, 0.3))
