"""Adaptive and fixed control laws against textbook cases and closed forms.

* first-order MRAC (Ioannou & Sun §4.2 / Åström & Wittenmark §5.3): plant
  ``ẏ = a y + b u``, model ``ẏ_m = −a_m y_m + b_m r``, ``u = θ_r r + θ_y y``;
  the ideal gains ``θ* = [b_m/b, −(a + a_m)/b]`` are known.  With a
  sufficiently rich ``r`` the gradient law converges to ``θ*``; with a constant
  ``r`` it does not, but the tracking error still goes to zero;
* σ-modification's closed-form equilibrium and transient;
* the mm ↔ SI conversion of the paper's law gives identical forces;
* projection, dead zone, e-modification and the integrator clamp.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart.control import (
    PID,
    ComputedTorque,
    ComputedTorqueParams,
    LegReference,
    PaperAdaptivePID,
    PaperAdaptivePIDParams,
    PaperAsPrintedAdaptive,
    PIDParams,
    RobustAdaptivePID,
    RobustAdaptivePIDParams,
    adaptive_pid_law,
    controller_params,
    gradient_law_step,
    pose_error,
    wrong_model,
)
from stewart.design import paper_design
from stewart.errors import InputError
from stewart.plants.base import Measurement
from stewart.rotations import matrix_from_euler

# ------------------------------------------------------------------ MRAC


def _mrac(r_of_t, *, T: float = 60.0, dt: float = 2e-3, gamma: float = 4.0):
    """Simulate the first-order MRAC loop; returns (θ_final, max |e| over the last 5 s)."""
    a, b, am, bm = 1.0, 2.0, 2.0, 2.0  # open-loop unstable plant
    y = ym = 0.0
    theta = np.zeros((1, 2))
    e_late = 0.0
    n = int(round(T / dt))
    for k in range(n):
        t = k * dt
        r = r_of_t(t)
        u = theta[0, 0] * r + theta[0, 1] * y
        e = y - ym
        # θ̇ = −γ sign(b) e [r, y]  (the paper's eq. 27 with the regressor of u)
        theta = gradient_law_step(theta, [math.copysign(1.0, b) * e], [r, y], gamma=gamma,
                                  dt=dt)
        # Forward Euler for both: the discrete matching gains equal the continuous θ*.
        y += dt * (a * y + b * u)
        ym += dt * (-am * ym + bm * r)
        if t > T - 5.0:
            e_late = max(e_late, abs(e))
    return theta[0], e_late


IDEAL = np.array([2.0 / 2.0, -(1.0 + 2.0) / 2.0])  # [b_m/b, −(a + a_m)/b]


def test_mrac_gains_converge_to_the_ideal_ones_with_persistent_excitation():
    theta, e_late = _mrac(lambda t: math.sin(t) + 0.5 * math.sin(2.3 * t))
    np.testing.assert_allclose(theta, IDEAL, atol=1e-3)
    assert e_late < 1e-4


def test_mrac_without_excitation_tracks_but_does_not_identify():
    theta, e_late = _mrac(lambda t: 1.0)
    assert e_late < 1e-4  # the error still goes to zero ...
    assert np.linalg.norm(theta - IDEAL) > 0.1  # ... but the gains are not θ*
    # They converge onto the line of gains that match the DC gain: θ_r + θ_y y_ss = θ_r* + θ_y*
    # with y_ss = b_m / a_m = 1.
    assert theta[0] + theta[1] == pytest.approx(IDEAL[0] + IDEAL[1], abs=1e-4)


# ------------------------------------------------------------------ σ-modification etc.


def test_sigma_modification_reaches_its_closed_form_equilibrium():
    gamma, sigma, dt = 0.5, 2.0, 1e-3
    k_ref = np.array([[-0.3, 0.1, 0.2]])
    s, xi = np.array([0.7]), np.array([[1.5, -2.0, 0.4]])
    k = np.array([[1.0, -1.0, 0.0]])
    k0 = k.copy()
    n = 2000
    for _ in range(n):
        k = gradient_law_step(k, s, xi, gamma=gamma, dt=dt, sigma=sigma, k_ref=k_ref)
    k_star = k_ref - gamma * s[0] * xi / sigma
    # discrete transient: k_n = k* + (k_0 − k*) (1 − σ Δt)^n, exactly
    np.testing.assert_allclose(k, k_star + (k0 - k_star) * (1 - sigma * dt) ** n, rtol=1e-10)
    for _ in range(20000):
        k = gradient_law_step(k, s, xi, gamma=gamma, dt=dt, sigma=sigma, k_ref=k_ref)
    np.testing.assert_allclose(k, k_star, atol=1e-12)


def test_bare_law_drifts_linearly_where_sigma_stops_it():
    k = np.zeros((1, 3))
    s, xi = np.array([1.0]), np.array([[1.0, 1.0, 1.0]])
    for _ in range(1000):
        k = gradient_law_step(k, s, xi, gamma=0.1, dt=1e-3)
    np.testing.assert_allclose(k, -0.1 * 1.0 * np.ones((1, 3)), rtol=1e-12)  # −γ s ξ t


def test_e_modification_equilibrium():
    gamma, nu, dt = 1.0, 0.5, 1e-3
    s, xi = np.array([-0.8]), np.array([[2.0, 1.0, -1.0]])
    k = np.zeros((1, 3))
    n = 5000
    for _ in range(n):
        k = gradient_law_step(k, s, xi, gamma=gamma, dt=dt, nu=nu)
    # 0 = −γ s ξ − γ ν |s| k  →  k* = −s ξ / (ν |s|), approached at the rate γ ν |s|
    k_star = -s[0] * xi / (nu * abs(s[0]))
    np.testing.assert_allclose(k, k_star * (1 - (1 - dt * gamma * nu * abs(s[0])) ** n),
                               rtol=1e-10)


def test_dead_zone_stops_adaptation_inside_and_shrinks_it_outside():
    k = np.array([[0.5, 0.5]])
    same = gradient_law_step(k, [0.01], [[3.0, 4.0]], gamma=1.0, dt=0.1, dead_zone=0.02)
    np.testing.assert_array_equal(same, k)
    moved = gradient_law_step(k, [0.05], [[3.0, 4.0]], gamma=1.0, dt=0.1, dead_zone=0.02)
    np.testing.assert_allclose(moved, k - 0.1 * 0.03 * np.array([[3.0, 4.0]]))


def test_projection_bounds_are_respected():
    rng = np.random.default_rng(3)
    k = np.zeros((6, 3))
    for _ in range(200):
        k = gradient_law_step(k, rng.normal(0, 10, 6), rng.normal(0, 10, (6, 3)), gamma=5.0,
                              dt=0.01, k_box=[np.inf, 1.5, np.inf], k_max=4.0)
        assert np.all(np.linalg.norm(k, axis=1) <= 4.0 * (1 + 1e-12))
        assert np.all(np.abs(k[:, 1]) <= 1.5)
    # ... and they bind (the unprojected law would be far outside)
    assert np.max(np.linalg.norm(k, axis=1)) == pytest.approx(4.0)


def test_gradient_law_rejects_bad_parameters():
    with pytest.raises(InputError, match="gamma must be a positive"):
        gradient_law_step(np.zeros((1, 2)), [0.0], [0.0, 0.0], gamma=-1.0, dt=1e-3)
    with pytest.raises(InputError, match="sigma must be finite and >= 0"):
        gradient_law_step(np.zeros((1, 2)), [0.0], [0.0, 0.0], gamma=1.0, dt=1e-3, sigma=-1)
    with pytest.raises(InputError, match="k_box must be > 0"):
        gradient_law_step(np.zeros((1, 2)), [0.0], [0.0, 0.0], gamma=1.0, dt=1e-3,
                          k_box=[1.0, 0.0])


# ------------------------------------------------------------------ the paper's law


def _signals(n: int, seed: int = 0):
    """Smooth synthetic leg signals around the home lengths [m, m/s]."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    w = rng.uniform(1, 5, 6)
    phase = rng.uniform(0, 2 * np.pi, 6)
    lengths_d = 0.36 + 0.03 * np.sin(w * t[:, None] + phase)
    rates_d = 0.03 * w * np.cos(w * t[:, None] + phase)
    lengths = lengths_d + 4e-3 * np.sin(3 * t[:, None] + phase) + 1e-3
    rates = rates_d + 12e-3 * np.cos(3 * t[:, None] + phase)
    return lengths, rates, lengths_d, rates_d


def _meas(lengths, rates) -> Measurement:
    z = np.zeros(6)
    return Measurement(time=0.0, leg_lengths=np.ascontiguousarray(lengths),
                       leg_rates=np.ascontiguousarray(rates), actuator_forces=z,
                       pose=np.array([0, 0, 0.3, 0, 0, 0.0]), twist=z)


def _ref(lengths_d, rates_d) -> LegReference:
    z = np.zeros(6)
    return LegReference(lengths=np.ascontiguousarray(lengths_d),
                        rates=np.ascontiguousarray(rates_d), accelerations=z,
                        pose=np.array([0, 0, 0.3, 0, 0, 0.0]), twist=z, twist_dot=z)


def test_paper_law_first_step_by_hand():
    """docs/derivations_control.md in numbers: u = kᵀξ with k₀ = −0.3 and ∫e = 0,
    then k ← k − Δt γ s ξ."""
    c = PaperAdaptivePID(dt=1e-3)
    lengths = np.full(6, 0.362)
    rates = np.full(6, 0.010)
    lengths_d = np.full(6, 0.360)  # e = 2 mm
    rates_d = np.full(6, 0.004)  # ė = 6 mm/s
    u = c.update(0.0, _meas(lengths, rates), _ref(lengths_d, rates_d)).copy()
    np.testing.assert_allclose(u, -0.3 * 2.0 - 0.3 * 6.0 + 0.0)  # [N]
    s = 2.0 + 6.0 / 10.0
    expected = np.array([-0.3, -0.3, -0.3]) - 1e-3 * 0.1 * s * np.array([2.0, 6.0, 0.0])
    np.testing.assert_allclose(c.state()["gains"], np.tile(expected, (6, 1)), rtol=1e-14)
    np.testing.assert_allclose(c.state()["integrators"], 1e-3 * 2.0)  # forward Euler [mm s]
    c.reset()
    np.testing.assert_array_equal(c.state()["gains"], -0.3)
    np.testing.assert_array_equal(c.state()["integrators"], 0.0)


def test_mm_and_si_units_give_identical_forces():
    mm = PaperAdaptivePIDParams()
    si = mm.in_units("si")
    assert si.gamma == pytest.approx(1e8) and si.k0 == pytest.approx((-300.0,) * 3)
    assert si.integrator_limit == pytest.approx(mm.integrator_limit * 1e-3)
    assert si.in_units("mm").gamma == pytest.approx(mm.gamma)
    a, b = mm.build(paper_design(), dt=1e-3), si.build(paper_design(), dt=1e-3)
    L, R, Ld, Rd = _signals(3000)
    for k in range(L.shape[0]):
        fa = a.update(k * 1e-3, _meas(L[k], R[k]), _ref(Ld[k], Rd[k]))
        fb = b.update(k * 1e-3, _meas(L[k], R[k]), _ref(Ld[k], Rd[k]))
        np.testing.assert_allclose(fa, fb, rtol=1e-9, atol=1e-12)
    # the gains moved a lot (so the check covered the adaptation), and scale by 10³
    assert np.max(np.abs(a.state()["gains"] + 0.3)) > 0.5
    np.testing.assert_allclose(b.state()["gains"], 1e3 * a.state()["gains"], rtol=1e-9)


def test_robust_unit_conversion_gives_identical_forces():
    mm = RobustAdaptivePIDParams(sigma=0.5, nu=0.2, dead_zone=0.5, k_max=2.0, kd_max=0.8)
    si = mm.in_units("si")
    assert si.nu == pytest.approx(0.2e-6) and si.dead_zone == pytest.approx(0.5e-3)
    a, b = mm.build(paper_design(), dt=1e-3), si.build(paper_design(), dt=1e-3)
    L, R, Ld, Rd = _signals(3000, seed=1)
    peak = 0.0
    for k in range(L.shape[0]):
        fa = a.update(0.0, _meas(L[k], R[k]), _ref(Ld[k], Rd[k]))
        fb = b.update(0.0, _meas(L[k], R[k]), _ref(Ld[k], Rd[k]))
        np.testing.assert_allclose(fa, fb, rtol=1e-9, atol=1e-12)
        peak = max(peak, float(np.max(np.linalg.norm(a.state()["gains"], axis=1))))
    # the projection was active (so the conversion of k_max was exercised too)
    assert peak == pytest.approx(2.0, abs=1e-12)


def test_pure_law_matches_the_controller():
    c = PaperAdaptivePID(dt=1e-3)
    k, integ = np.full((6, 3), -0.3), np.zeros(6)
    L, R, Ld, Rd = _signals(200, seed=2)
    for i in range(200):
        f = c.update(0.0, _meas(L[i], R[i]), _ref(Ld[i], Rd[i]))
        u, k, integ = adaptive_pid_law(k, integ, L[i], R[i], Ld[i], Rd[i], dt=1e-3, gamma=0.1,
                                       lam=10.0, integrator_limit=50.0)
        np.testing.assert_array_equal(u, f)
    np.testing.assert_array_equal(k, c.state()["gains"])


def test_integrator_is_clamped_against_windup():
    c = PaperAdaptivePID(PaperAdaptivePIDParams(integrator_limit=5.0), dt=1e-3)
    m, r = _meas(np.full(6, 0.37), np.zeros(6)), _ref(np.full(6, 0.36), np.zeros(6))  # e = 10 mm
    for _ in range(2000):  # unclamped ∫e would reach 20 mm s
        c.update(0.0, m, r)
    np.testing.assert_allclose(c.state()["integrators"], 5.0)


def test_gains_only_grow_in_magnitude_under_the_bare_law():
    """With ξ = [e, ė, ∫e] and s = e + ė/λ, kP and kD move by −γ Δt s e and
    −γ Δt s ė; on average over a tracking transient both only become more negative."""
    c = PaperAdaptivePID(dt=1e-3)
    L, R, Ld, Rd = _signals(3000, seed=4)
    for k in range(3000):
        c.update(0.0, _meas(L[k], R[k]), _ref(Ld[k], Rd[k]))
    g = c.state()["gains"]
    assert np.all(g[:, 0] < -0.3) and np.all(g[:, 1] < -0.3)


def test_as_printed_law_first_step_by_hand():
    c = PaperAsPrintedAdaptive(dt=1e-3)
    lengths, rates = np.full(6, 0.362), np.full(6, 0.010)
    lengths_d, rates_d = np.full(6, 0.360), np.full(6, 0.004)
    u = c.update(0.0, _meas(lengths, rates), _ref(lengths_d, rates_d)).copy()
    np.testing.assert_allclose(u, -0.3 * 2.0 - 0.3 * 6.0)  # P₀ = −0.3 on both diagonals
    V = np.concatenate([lengths, rates]) * 1e3
    P0 = np.zeros((6, 12))
    P0[np.arange(6), np.arange(6)] = -0.3
    P0[np.arange(6), 6 + np.arange(6)] = -0.3
    np.testing.assert_allclose(c.state()["gains"], P0 - 1e-3 * 0.1 * 6.0 * V[None, :])


def test_fixed_pid_is_the_law_without_adaptation():
    p = PIDParams(kp=1000.0, kd=50.0, ki=200.0)
    c = PID(p, dt=1e-3)
    m, r = _meas(np.full(6, 0.362), np.full(6, 0.01)), _ref(np.full(6, 0.36), np.zeros(6))
    u1 = c.update(0.0, m, r).copy()
    np.testing.assert_allclose(u1, -(1000 * 0.002 + 50 * 0.01))
    u2 = c.update(0.0, m, r).copy()
    np.testing.assert_allclose(u2, u1 - 200 * 1e-3 * 0.002)
    assert c.state().keys() == {"integrators"}


def test_parameter_validation_messages():
    with pytest.raises(InputError, match="lam must be a positive"):
        PaperAdaptivePIDParams(lam=0.0)
    with pytest.raises(InputError, match="units must be 'mm' or 'si'"):
        PaperAdaptivePIDParams(units="cm")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="k0 must be a finite scalar or"):
        PaperAdaptivePIDParams(k0=(1.0, 2.0))
    with pytest.raises(InputError, match="feedforward must be"):
        RobustAdaptivePIDParams(feedforward="magic")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="unknown controller 'lqr'"):
        controller_params("lqr")
    with pytest.raises(InputError, match="controller 'pid'"):
        controller_params("pid", gamma=0.1)
    with pytest.raises(InputError, match="needs a design"):
        RobustAdaptivePID(RobustAdaptivePIDParams(feedforward="gravity"), None, dt=1e-3)


# ------------------------------------------------------------------ computed torque


def test_pose_error_is_the_rotation_vector():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    for _ in range(20):
        pose = np.concatenate([rng.normal(0, 0.1, 3), rng.uniform(-0.6, 0.6, 3)])
        w = rng.normal(0, 0.4, 3)
        R = matrix_from_euler(pose[3:])
        Rd = Rotation.from_rotvec(w).as_matrix() @ R  # R_d = exp(w^) R
        euler_d = Rotation.from_matrix(Rd).as_euler("ZYX")[::-1]
        pose_d = np.concatenate([pose[:3] + rng.normal(0, 0.01, 3), euler_d])
        err = pose_error(pose, pose_d)
        np.testing.assert_allclose(err[3:], w, atol=1e-12)
        np.testing.assert_allclose(err[:3], pose_d[:3] - pose[:3], atol=1e-15)


def test_computed_torque_at_rest_on_reference_gives_the_static_forces():
    from stewart.dynamics import inverse_dynamics

    d = paper_design()
    c = ComputedTorque(ComputedTorqueParams(), d, dt=1e-3)
    z = np.zeros(6)
    home = d.home_pose.copy()
    m = Measurement(time=0.0, leg_lengths=d.home_lengths.copy(), leg_rates=z,
                    actuator_forces=z, pose=home, twist=z)
    ref = LegReference(lengths=d.home_lengths.copy(), rates=z, accelerations=z, pose=home,
                       twist=z, twist_dot=z)
    np.testing.assert_allclose(c.update(0.0, m, ref), inverse_dynamics(d, home, z, z),
                               rtol=1e-12)


def test_wrong_model_changes_only_what_it_says():
    d = paper_design()
    w = wrong_model(d)
    assert w.platform.mass == pytest.approx(1.2 * d.platform.mass)
    np.testing.assert_allclose(w.platform.inertia, 1.2 * d.platform.inertia)
    assert w.friction.prismatic == 0.0 and w.friction.base_joint == 0.0
    np.testing.assert_array_equal(w.base_joints, d.base_joints)
    assert w.lower_leg == d.lower_leg


def test_bare_law_gains_have_the_closed_form_of_a_high_gain_scheme():
    """With ė = de/dt the bare law integrates to
    ``kP(t) = kP0 − γ ∫e² − (γ/2λ)(e² − e0²)`` and
    ``kD(t) = kD0 − (γ/λ) ∫ė² − (γ/2)(e² − e0²)``: apart from a bounded term the
    P and D gains only grow in magnitude, by the error energy (docs/derivations_control.md)."""
    dt, gamma, lam, n = 1e-4, 0.1, 10.0, 30000
    c = PaperAdaptivePID(dt=dt)
    t = np.arange(n) * dt
    phase = np.linspace(0.0, 2.5, 6)
    e = 4.0 * np.sin(3.0 * t[:, None] + phase) + 1.0  # [mm]
    ed = 12.0 * np.cos(3.0 * t[:, None] + phase)  # [mm/s], exactly de/dt
    lengths_d = np.full(6, 0.36)
    for k in range(n):
        c.update(k * dt, _meas(lengths_d + 1e-3 * e[k], 1e-3 * ed[k]),
                 _ref(lengths_d, np.zeros(6)))
    g = c.state()["gains"]
    bounded = (e[-1] ** 2 - e[0] ** 2)
    k_p = -0.3 - gamma * dt * np.sum(e ** 2, axis=0) - gamma / (2 * lam) * bounded
    k_d = -0.3 - gamma / lam * dt * np.sum(ed ** 2, axis=0) - gamma / 2 * bounded
    # O(Δt) agreement (the integrals are rectangle sums) ...
    np.testing.assert_allclose(g[:, 0], k_p, rtol=1e-3)
    np.testing.assert_allclose(g[:, 1], k_d, rtol=1e-3)
    # ... and the bounded term is what makes kD non-monotonic (it is not negligible)
    assert np.max(np.abs(gamma / 2 * bounded)) > 0.3


def test_leg_reference_of_is_the_constructor() -> None:
    from stewart.control import LegReference

    rows = [np.arange(6.0) + 10 * i for i in range(6)]
    a = LegReference.of(*rows)
    b = LegReference(lengths=rows[0], rates=rows[1], accelerations=rows[2], pose=rows[3],
                     twist=rows[4], twist_dot=rows[5])
    assert type(a) is LegReference and a == b
    assert all(getattr(a, f) is r for f, r in zip(
        ("lengths", "rates", "accelerations", "pose", "twist", "twist_dot"), rows, strict=True))
    with pytest.raises(AttributeError):
        a.lengths = rows[1]  # type: ignore[misc]  # still frozen
