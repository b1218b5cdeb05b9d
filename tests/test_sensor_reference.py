"""The C¹ 1 kHz reference: continuity, delay, twist conversion, validity, staleness."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stewart.errors import InputError
from stewart.rotations import matrix_from_euler
from stewart.sensors.adxl335 import Adxl335Model, gravity_from_tilt
from stewart.sensors.reference import ReferenceConfig, SensorReference, StreamReference
from stewart.sensors.tilt import TiltConfig, TiltToPose

HOME = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
T = 0.01  # input period


def drive(ref: SensorReference, knots: np.ndarray, t_end: float, *, t0: float = 0.0,
          dt: float = 0.001, latency: float = 0.0):
    """Push knot k at its arrival time t0 + k T + latency while sampling at 1 kHz."""
    out_t, out = [], []
    k = 0
    t = t0
    while t <= t_end + 1e-12:
        while k < len(knots) and t0 + k * T + latency <= t + 1e-12:
            ref.push(t0 + k * T, knots[k])
            k += 1
        out_t.append(t)
        out.append(ref.sample(t))
        t += dt
    return np.array(out_t), out


def poses_of(samples) -> np.ndarray:
    return np.stack([s.pose for s in samples])


def random_knots(rng: np.random.Generator, n: int, step: float = 0.004) -> np.ndarray:
    walk = np.cumsum(rng.normal(scale=step, size=(n, 6)), axis=0)
    walk[:, :3] *= 0.05  # metres move less than radians
    return HOME + walk


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31))
def test_output_is_c1_across_every_knot(seed: int) -> None:
    """Pose and twist are continuous at the knots (twist_dot may jump there)."""
    rng = np.random.default_rng(seed)
    knots = random_knots(rng, 30, step=0.02)
    ref = SensorReference(ReferenceConfig(max_rate=(10.0,) * 6))
    for k in range(30):
        ref.push(k * T, knots[k])
    eps = 1e-9
    jumps_acc = 0.0
    for k in range(1, 27):
        t = k * T + ref.config.delay_s
        a, b = ref.sample(t - eps), ref.sample(t + eps)
        speed = float(np.abs(a.twist).max() + np.abs(b.twist).max())
        assert np.all(np.abs(a.pose - b.pose) <= 3 * speed * eps + 1e-13)
        bound = (np.abs(a.twist_dot) + np.abs(b.twist_dot)) * eps * 1.1 + 1e-12
        assert np.all(np.abs(a.twist - b.twist) <= bound)
        jumps_acc = max(jumps_acc, float(np.abs(a.twist_dot - b.twist_dot).max()))
    assert jumps_acc > 1.0  # only C¹: twist_dot does jump, twist does not
    assert ref.last_info is not None and ref.last_info.hold_knots == 0


def test_twist_is_the_derivative_of_the_pose_in_the_base_frame() -> None:
    """v = dp/dt; skew(ω) = Ṙ Rᵀ from the rotation matrices (an independent oracle)."""
    rng = np.random.default_rng(3)
    knots = random_knots(rng, 40, step=0.02)
    ref = SensorReference(ReferenceConfig(max_rate=(10.0,) * 6))
    for k in range(40):
        ref.push(k * T, knots[k])
    h = 1e-6
    for t in np.linspace(0.06, 0.35, 23):
        s = ref.sample(t)
        sp, sm = ref.sample(t + h), ref.sample(t - h)
        assert np.allclose((sp.pose[:3] - sm.pose[:3]) / (2 * h), s.twist[:3], atol=1e-6)
        R = matrix_from_euler(s.pose[3:])
        Rdot = (matrix_from_euler(sp.pose[3:]) - matrix_from_euler(sm.pose[3:])) / (2 * h)
        W = Rdot @ R.T
        omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
        assert np.allclose(omega, s.twist[3:], atol=1e-5)
        # twist_dot = d(twist)/dt inside a segment (one-sided away from knots)
        if abs((t - ref.config.delay_s) / T - round((t - ref.config.delay_s) / T)) > 0.01:
            assert np.allclose((sp.twist - sm.twist) / (2 * h), s.twist_dot, atol=1e-3)


def test_fixed_delay_is_exact_on_a_ramp() -> None:
    """Linear input: the monotone Hermite curve reproduces it, delayed by delay_s."""
    cfg = ReferenceConfig()
    assert cfg.delay_s == pytest.approx(2 * T + 0.005)
    knots = np.array([HOME + np.array([0.001, 0, 0.0005, 0.01, -0.005, 0.002]) * k
                      for k in range(100)])
    ref = SensorReference(cfg)
    t, out = drive(ref, knots, 0.9, latency=0.003)
    rate = np.array([0.001, 0, 0.0005, 0.01, -0.005, 0.002]) / T
    m = t > 0.2
    expect = HOME + rate * (t[m, None] - cfg.delay_s)
    assert np.allclose(poses_of(out)[m], expect, atol=1e-12)
    # no hold knots were needed: every knot arrived within the margin
    assert ref.last_info is not None and ref.last_info.hold_knots == 0
    assert not ref.last_info.stale


def test_monotone_between_knots_no_overshoot() -> None:
    """A step in the stream: the curve stays within the knots' range."""
    knots = np.array([HOME + (0.2 if k >= 10 else 0.0) * np.array([0, 0, 0, 1, 0, 0])
                      for k in range(40)])
    ref = SensorReference(ReferenceConfig(max_rate=(10.0,) * 6))
    _, out = drive(ref, knots, 0.45)
    roll = poses_of(out)[:, 3]
    assert roll.min() >= -1e-15 and roll.max() <= 0.2 + 1e-15
    assert np.all(np.diff(roll) >= -1e-15)


def test_rate_limit_on_knots() -> None:
    ref = SensorReference(ReferenceConfig(max_rate=(0.2, 0.2, 0.2, 2.0, 2.0, 2.0)))
    target = HOME + np.array([0, 0, 0, 0.5, 0, 0])
    results = [ref.push(k * T, target) for k in range(40)]
    rolls = [r.pose[3] for r in results]
    assert results[0].action == "rate-limited"
    assert np.allclose(np.diff(rolls[:20]), 2.0 * T)  # 2 rad/s
    assert rolls[-1] == pytest.approx(0.5) and results[-1].action == "accepted"


def box_validator(limit: float):
    calls: list[np.ndarray] = []

    def validate(pose: np.ndarray) -> bool:
        calls.append(pose.copy())
        return bool(abs(pose[3]) <= limit and abs(pose[4]) <= limit)

    return validate, calls


@pytest.mark.parametrize("policy", ["hold", "clamp"])
def test_invalid_requests_are_never_passed_on(policy: str) -> None:
    validate, calls = box_validator(0.25)
    ref = SensorReference(ReferenceConfig(invalid_policy=policy, max_rate=(10.0,) * 6),
                          validate=validate)
    w = 2 * math.pi * 0.5
    knots = np.array([HOME + np.array([0, 0, 0, 0.4 * math.sin(w * k * T), 0, 0])
                      for k in range(200)])
    t, out = drive(ref, knots, 1.9)
    roll = poses_of(out)[:, 3]
    # every output pose is valid (the box is convex and the curve monotone)
    assert np.all(np.abs(roll) <= 0.25 + 1e-12)
    assert ref.counts["clamped" if policy == "clamp" else "held"] > 0
    assert all(validate(np.asarray(s.pose)) for s in out)
    if policy == "clamp":  # clamped knots sit on the boundary (bisection precision)
        assert roll.max() > 0.25 - 1e-4
    else:  # held knots repeat the last valid one, inside the box
        assert roll.max() <= 0.25
    assert len(calls) > len(knots)


def test_clamp_is_bisection_along_the_segment() -> None:
    validate, _ = box_validator(0.1)
    ref = SensorReference(ReferenceConfig(invalid_policy="clamp", max_rate=(100.0,) * 6,
                                          bisection_steps=30), validate=validate)
    ref.push(0.0, HOME)
    res = ref.push(T, HOME + np.array([0.01, 0, 0, 0.3, 0.05, 0]))
    assert res.action == "clamped"
    assert res.fraction == pytest.approx(1 / 3, abs=1e-8)
    assert np.allclose(res.pose, HOME + res.fraction * np.array([0.01, 0, 0, 0.3, 0.05, 0]))
    assert validate(res.pose)


def test_invalid_initial_pose_and_bad_input_are_refused() -> None:
    validate, _ = box_validator(0.1)
    with pytest.raises(InputError, match="initial_pose .* fails the validator"):
        SensorReference(ReferenceConfig(initial_pose=(0, 0, 0.3, 0.5, 0, 0)), validate=validate)
    ref = SensorReference()
    with pytest.raises(InputError, match="6 values"):
        ref.push(0.0, [0, 0, 0.3])
    res = ref.push(0.0, [0, 0, float("nan"), 0, 0, 0])
    assert res.action == "held" and np.all(np.isfinite(res.pose))
    with pytest.raises(InputError, match="one finite time"):
        ref.sample([0.0, 0.1])


def test_stream_stop_comes_to_rest_smoothly_and_resumes_without_a_jump() -> None:
    w = 2 * math.pi * 0.5
    knots = np.array([HOME + np.array([0, 0, 0, 0.3 * math.sin(w * k * T), 0, 0])
                      for k in range(50)])
    ref = SensorReference()
    t, out = drive(ref, knots, 0.8)  # the stream stops at 0.49 s
    roll = poses_of(out)[:, 3]
    rate = np.stack([s.twist for s in out])[:, 3]
    info = ref.last_info
    assert info is not None and info.stale and info.hold_knots > 0
    assert abs(rate[-1]) < 1e-12  # at rest
    after_stop = t > 0.49 + ref.config.delay_s - T
    assert np.all(np.abs(np.diff(rate[after_stop])) < 0.02)  # braking, no velocity jump
    # the stream comes back late: the curve continues from where it is
    before = ref.sample(0.8).pose.copy()
    ref.push(0.5, knots[-1] + np.array([0, 0, 0, 0.01, 0, 0]))
    after = ref.sample(0.8).pose
    assert np.allclose(before, after, atol=1e-15)
    assert abs(roll[-1] - knots[-1][3]) < 1e-12


def test_chain_lag_for_a_slow_sine() -> None:
    """Exact 100 Hz gravity samples through tilt filter + reference: the lag is
    the filter's delay_s(T) + the reference's delay_s."""
    chain = StreamReference(tilt_to_pose=TiltToPose(tilt=TiltConfig()))
    w = 2 * math.pi * 0.5
    amp = math.radians(20)
    model = Adxl335Model()
    t = 0.0
    ts, roll = [], []
    k = 0
    while t < 8.0:
        while k * T <= t + 1e-12:
            g = gravity_from_tilt(amp * math.sin(w * k * T), 0.0)
            counts = model.expected_counts(g)  # noise-free, unquantised
            chain.ingest([type("S", (), {"t_s": k * T, "counts": counts})()])
            k += 1
        ts.append(t)
        roll.append(chain.sample(t).pose[3])
        t += 0.001
    tt, rr = np.array(ts), np.array(roll)
    m = tt > 3
    A = np.column_stack([np.sin(w * tt[m]), np.cos(w * tt[m])])
    a, b = np.linalg.lstsq(A, rr[m], rcond=None)[0]
    lag = -math.atan2(b, a) / w
    expected = chain.tilt_to_pose.tilt.delay_s(T) + chain.reference.config.delay_s
    assert abs(lag - expected) < 1e-3, (lag, expected)
    assert 0.045 < lag < 0.058


def test_cli_record_replays_as_a_tabulated_reference(tmp_path) -> None:
    """`stewart record` writes what `stewart run --reference FILE` reads."""
    from stewart.cli import main
    from stewart.commands.sensor import RECORD_COLUMNS
    from stewart.trajectory import POSE_COLUMNS, TabulatedReference

    out = tmp_path / "tilt.csv"
    assert main(["record", "--out", str(out), "--seconds", "0.6", "--z-profile"]) == 0
    text = out.read_text().splitlines()
    assert text[0].startswith("# stewart sensor recording")
    header = next(line for line in text if not line.startswith("#"))
    assert tuple(header.split(",")) == RECORD_COLUMNS
    assert set(POSE_COLUMNS) <= set(RECORD_COLUMNS)
    ref = TabulatedReference.from_csv(out)
    assert ref.times[0] == 0.0 and 0.4 < ref.duration < 0.7
    assert np.all(np.abs(ref.poses[:, 3:5]) <= math.radians(30) + 1e-9)
    assert np.allclose(ref.poses[:, 2], 0.3 + 0.05 * np.sin(2 * ref.times), atol=1e-6)
    s = ref.sample(0.3)
    assert s.pose.shape == (6,) and np.all(np.isfinite(s.twist))


def test_with_the_workspace_check_of_the_paper_design() -> None:
    """The real validator: a tilt the platform cannot reach is clamped to the
    workspace boundary, and every 1 kHz output pose is inside it."""
    from stewart.design import paper_design
    from stewart.workspace import check_pose

    design = paper_design()

    def validate(pose: np.ndarray) -> bool:
        return bool(np.all(check_pose(design, pose).valid))

    ref = SensorReference(ReferenceConfig(max_rate=(0.2, 0.2, 0.2, 4.0, 4.0, 4.0)),
                          validate=validate)
    w = 2 * math.pi * 0.5
    knots = np.array([HOME + np.array([0, 0, 0, 1.2 * math.sin(w * k * T), 0, 0])
                      for k in range(150)])  # ±69° roll: far outside
    _, out = drive(ref, knots, 1.4)
    assert ref.counts["clamped"] >= 1 and ref.counts["clamped"] + ref.counts["held"] > 10
    roll = poses_of(out)[:, 3]
    assert roll.max() > math.radians(30)  # it does use the reachable range
    assert all(validate(s.pose) for s in out[::5])
