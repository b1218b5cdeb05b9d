"""Issue 4 acceptance on the real plants (MuJoCo and the analytic model).

The default experiment: paper design, eqs. 33–34 ramped in from home over
0.5 s, plant at rest at home, 10 s at 1 kHz (docs/experiment.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from stewart.control import (
    ComputedTorqueParams,
    PaperAdaptivePIDParams,
    PaperAsPrintedParams,
    RobustAdaptivePIDParams,
    wrong_model,
)
from stewart.design import paper_design
from stewart.experiments import paper_config, paper_experiment, supervised_run
from stewart.loop import Disturbance, MeasurementNoise, SimulationResult
from stewart.safety import SafetyState

DESIGN = paper_design()
_cache: dict[tuple[str, float], SimulationResult] = {}


def _paper(plant: str, lam: float) -> SimulationResult:
    key = (plant, lam)
    if key not in _cache:
        _cache[key] = paper_experiment(paper_config(
            plant=plant, controller=PaperAdaptivePIDParams(lam=lam)))
    return _cache[key]


def _assert_tracks(s: dict) -> None:
    assert not s["diverged"], s["diverged_reasons"]
    assert s["tracking_settling_time_s"] is not None and s["tracking_settling_time_s"] <= 3.0
    assert s["leg_rms_error_last_5s_m"] <= 1e-3
    assert s["leg_rms_error_last_5s_m"] <= 0.5 * s["leg_rms_error_first_2s_m"]
    assert s["saturated_fraction"] == 0.0


@pytest.mark.parametrize("lam", [10.0, 5.0, 20.0])
def test_paper_faithful_law_tracks_on_mujoco(lam):
    r = _paper("mujoco", lam)
    s = r.summary()
    _assert_tracks(s)
    assert s["plant"] == "mujoco" and s["controller"] == "paper-adaptive"
    assert r.time.size == 10_000
    # the platform really followed the paper's roll of ±30° (not a trivial pass)
    assert np.max(r.pose[:, 3]) > np.deg2rad(29.0)


def test_the_supervised_run_is_the_same_experiment():
    """``supervised_run`` (``stewart run --supervise``): on the paper's (valid)
    trajectory every tick passes the supervisor untouched, so every logged
    array is bit-identical to the bare run the figures above come from."""
    bare = _paper("mujoco", 10.0)
    supervised, sup = supervised_run(paper_config())
    assert sup.state is SafetyState.RUNNING
    assert [e.reason.value for e in sup.events] == ["armed", "started"]
    for name in ("time", "pose", "leg_lengths", "forces_commanded", "forces_applied", "gains"):
        np.testing.assert_array_equal(getattr(supervised, name), getattr(bare, name), name)


@pytest.mark.parametrize("lam", [10.0, 20.0])
def test_model_plant_agrees_with_mujoco(lam):
    mj, model = _paper("mujoco", lam), _paper("model", lam)
    s_mj, s_model = mj.summary(), model.summary()
    _assert_tracks(s_model)
    assert abs(s_model["leg_rms_error_m"] - s_mj["leg_rms_error_m"]) \
        <= 0.2 * s_mj["leg_rms_error_m"]
    peak = s_mj["peak_leg_force_n"]
    diff = np.sqrt(np.mean((mj.forces_applied - model.forces_applied) ** 2))
    assert diff <= 0.05 * peak


def _kd_stability_limit() -> float:
    """``2 m_min / Δt`` [N·s/mm]: a leg-space D gain beyond it makes the sampled
    loop unstable in the mode of least leg-space inertia ``m_min`` (the smallest
    eigenvalue of ``Jᵀ M J`` along the trajectory)."""
    from stewart.dynamics import mass_matrix
    from stewart.kinematics import inverse_jacobian
    from stewart.trajectory import paper_reference

    ref = paper_reference(DESIGN.home_pose).sample(np.linspace(0.0, 10.0, 1001))
    J = np.linalg.inv(inverse_jacobian(DESIGN, ref.pose))
    M_leg = np.swapaxes(J, -1, -2) @ mass_matrix(DESIGN, ref.pose) @ J
    m_min = float(np.min(np.linalg.eigvalsh(0.5 * (M_leg + np.swapaxes(M_leg, -1, -2)))))
    return 2.0 * m_min / 1e-3 / 1e3


def test_lambda_5_crosses_the_sampled_data_stability_limit():
    """λ = 5 drives |kD| transiently past 2 m_min/Δt ≈ 2.6 N·s/mm: the rigid
    model plant diverges, and so does MuJoCo at a 0.5 ms step; MuJoCo at its
    default 1 ms step survives only through its integrator's numerical damping.
    (Why issue 4's "λ = 5 agrees on the model plant" cannot hold for the law as
    docs/derivations_control.md specifies it; the robust variant's kD projection prevents it.)"""
    limit = _kd_stability_limit()
    assert 2.5 < limit < 2.7
    mj = _paper("mujoco", 5.0)
    assert mj.gains is not None
    kd_peak = float(np.max(np.abs(mj.gains.reshape(-1, 6, 3)[:, :, 1])))
    assert kd_peak > limit
    assert _paper("model", 5.0).summary()["diverged"]
    fine = paper_experiment(paper_config(plant_options={"timestep": 5e-4},
                                         controller=PaperAdaptivePIDParams(lam=5.0)))
    assert fine.summary()["diverged"]


def test_robust_adaptive_tracks_like_the_paper_law():
    r = paper_experiment(paper_config(controller=RobustAdaptivePIDParams()))
    _assert_tracks(r.summary())


#: Stated bound for the robust law's gains under noise and disturbance: every
#: leg's gain vector norm ‖[kP, kD, kI]‖ ≤ 8 (N/mm, N·s/mm, N/(mm·s)) — below the
#: projection radius k_max = 10, so it is the σ-modification that holds kP and
#: kI — and |kD| ≤ kd_max = 2 N·s/mm (the projection; the 1 kHz loop is
#: unstable beyond ≈ 2.6 N·s/mm).
ROBUST_LEG_GAIN_BOUND = 8.0


def _noisy(duration: float, controller, plant: str = "mujoco") -> SimulationResult:
    cfg = paper_config(plant=plant, controller=controller, duration=duration, seed=11,
                       noise=MeasurementNoise(length_std_m=5e-5, rate_std_m_s=1e-3),
                       disturbance=Disturbance(amplitude_n=2.0, frequency_hz=0.5),
                       log_every=10)
    return paper_experiment(cfg)


def _check_noise_outcome(duration: float) -> None:
    bare = _noisy(duration, PaperAdaptivePIDParams())
    robust = _noisy(duration, RobustAdaptivePIDParams())
    g_bare = bare.gains
    g_rob = robust.gains
    assert g_bare is not None and g_rob is not None
    i10 = int(np.searchsorted(bare.time, 10.0))
    norm_bare = np.linalg.norm(g_bare, axis=1)
    # the bare law's gains drift: ≥ 10× their norm at the end of the paper's 10 s
    assert norm_bare[-1] >= 10.0 * norm_bare[i10]
    assert bare.summary()["diverged"]
    # the robust law's stay below the stated bound, and it keeps tracking
    legs = g_rob.reshape(len(g_rob), 6, 3)
    assert np.max(np.linalg.norm(legs, axis=2)) <= ROBUST_LEG_GAIN_BOUND
    assert np.max(np.abs(legs[:, :, 1])) <= 2.0 + 1e-12
    s = robust.summary()
    assert not s["diverged"], s["diverged_reasons"]
    assert s["leg_rms_error_last_5s_m"] <= 1e-3


def test_noise_and_disturbance_bare_law_drifts_robust_stays_bounded_60s():
    _check_noise_outcome(60.0)


@pytest.mark.slow
def test_noise_and_disturbance_bare_law_drifts_robust_stays_bounded_600s():
    _check_noise_outcome(600.0)


def test_computed_torque_perfect_and_wrong_model():
    perfect = paper_experiment(paper_config(controller=ComputedTorqueParams())).summary()
    assert not perfect["diverged"]
    assert perfect["leg_rms_error_m"] <= 1e-4
    wrong = paper_experiment(paper_config(
        controller=ComputedTorqueParams(model_design=wrong_model(DESIGN)))).summary()
    assert not wrong["diverged"]
    assert wrong["leg_rms_error_m"] <= 1e-3
    # the model error is visible (the perfect-model figure is not a fluke of the metric)
    assert wrong["leg_rms_error_m"] > 10 * perfect["leg_rms_error_m"]


def test_the_law_as_printed_diverges():
    s = paper_experiment(paper_config(controller=PaperAsPrintedParams(), duration=3.0)).summary()
    assert s["diverged"]
    assert s["leg_rms_error_m"] > 10e-3
