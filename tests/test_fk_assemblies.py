"""Forward kinematics near singularities of a general 6-6 platform
(``PlatformDesign.from_points``): from guesses within 1 cm / 0.01 rad of real
assemblies with cond(J⁻¹) up to 10⁶ it converges, and to the assembly the
guess's own branch reaches (the policy of docs/kinematics.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from fk_cases import FKCases, det_sign, fk_cases, perturbed_design, visible
from stewart import PlatformDesign, forward_kinematics, inverse_jacobian, inverse_kinematics
from stewart.fk_tracking import det6, euler_jacobian_into
from stewart.fk_tracking import det_sign as det_sign_kernel
from stewart.kernels import legs_into, solve6_sign
from stewart.kinematics import FK_CONVERGED, FK_OTHER_SIDE, FK_TURNING_POINT
from stewart.rotations import geodesic_angle, matrix_from_euler

#: A result within these of the assembly [m], [rad] is that assembly: the
#: solves here land within 4e-8 m / 3e-7 rad of it, and the nearest other
#: assembly any of them found was 2.7e-6 m / 6.7e-6 rad away (docs/kinematics.md).
SAME_M = 1e-6
SAME_RAD = 1e-6


@dataclass(frozen=True)
class Outcome:
    """Per case (flattened over assemblies × guesses)."""

    status: np.ndarray
    residual: np.ndarray
    same: np.ndarray        # landed on the assembly the guess was made from
    visible: np.ndarray     # det J⁻¹ keeps its sign from the guess to that assembly
    kept_side: np.ndarray   # the result has the guess's sign of det J⁻¹
    cond: np.ndarray
    offset_m: np.ndarray    # distance of the result from that assembly [m]
    offset_rad: np.ndarray  # and its rotation from it [rad]

    def counts(self) -> dict[str, int]:
        return {"cases": len(self.same), "converged": int(np.sum(self.residual <= 1e-10)),
                "same": int(self.same.sum()), "visible": int(self.visible.sum()),
                "same_visible": int(np.sum(self.same & self.visible)),
                "kept_side": int(self.kept_side.sum()),
                "other_side": int(np.sum(self.status == FK_OTHER_SIDE)),
                "turning_point": int(np.sum(self.status == FK_TURNING_POINT))}


def _solve(design: PlatformDesign, cases: FKCases, method: str) -> Outcome:
    k = cases.guesses.shape[1]
    want = np.repeat(cases.assemblies, k, axis=0)
    guesses = cases.guesses.reshape(-1, 6)
    lengths = np.repeat(cases.lengths, k, axis=0)
    fk = forward_kinematics(design, lengths, guess=guesses, method=method)
    # the reported residual is the true one
    true = np.max(np.abs(inverse_kinematics(design, fk.pose) - lengths), axis=1)
    np.testing.assert_allclose(fk.residual, true, rtol=1e-6, atol=1e-15)
    dp = np.linalg.norm(fk.pose[:, :3] - want[:, :3], axis=1)
    dr = geodesic_angle(matrix_from_euler(fk.pose[:, 3:]), matrix_from_euler(want[:, 3:]))
    return Outcome(status=fk.status, residual=fk.residual,
                   same=(dp <= SAME_M) & (dr <= SAME_RAD) & fk.converged,
                   visible=visible(design, guesses, want),
                   kept_side=det_sign(design, fk.pose) == det_sign(design, guesses),
                   cond=np.repeat(cases.cond, k), offset_m=dp, offset_rad=dr)


def _check_policy(out: Outcome) -> None:
    c = out.counts()
    assert np.all(out.cond <= 1e6 * (1 + 1e-9))
    # every case converges to 1e-10 m
    assert c["converged"] == c["cases"], c
    # where the guess sees its assembly across no singularity, FK lands on it
    assert c["same_visible"] == c["visible"], c
    # status 0: on the guess's side of det J⁻¹ = 0; status 5: said to be across
    assert np.all(out.kept_side[out.status == FK_CONVERGED])
    assert not np.any(out.kept_side[out.status == FK_OTHER_SIDE])
    assert set(np.unique(out.status)) <= {FK_CONVERGED, FK_OTHER_SIDE}
    # "same" is unambiguous: every other result is another assembly, at least
    # twice the tolerance away
    other = ~out.same
    assert np.all((out.offset_m[other] > 2 * SAME_M) | (out.offset_rad[other] > 2 * SAME_RAD))


@pytest.fixture(scope="module")
def cases(general_design: PlatformDesign) -> FKCases:
    """200 cases: 40 assemblies of the general design (a ``from_points``
    6-6 platform, tests/conftest.py), 5 guesses each."""
    return fk_cases(general_design, n=40, k=5, seed=11)


def test_cases_are_real_and_near_singular(general_design: PlatformDesign,
                                          cases: FKCases) -> None:
    design = general_design
    np.testing.assert_allclose(inverse_kinematics(design, cases.assemblies), cases.lengths,
                               atol=0)
    assert np.sum(cases.cond >= 1e4) >= 15 and cases.cond.max() >= 2e5
    d = cases.guesses - cases.assemblies[:, None, :]
    assert np.max(np.linalg.norm(d[..., :3], axis=-1)) <= 0.01
    turn = geodesic_angle(matrix_from_euler(cases.guesses[..., 3:]),
                          matrix_from_euler(cases.assemblies[:, None, 3:]))
    assert np.max(turn) <= 0.01 + 1e-12


def test_fk_lands_on_the_guess_branch_near_singularities(general_design: PlatformDesign,
                                                         cases: FKCases) -> None:
    out = _solve(general_design, cases, "auto")
    _check_policy(out)
    # the guesses across det J⁻¹ = 0 from their assembly are a real share here
    assert out.counts()["visible"] <= 0.9 * out.counts()["cases"]


def test_newton_alone_lands_on_neighbouring_assemblies(general_design: PlatformDesign,
                                                       cases: FKCases) -> None:
    # what the tracker fixes: from guesses that see their assembly across no
    # singularity, plain Newton still jumps to a neighbour in some cases
    out = _solve(general_design, cases, "newton")
    c = out.counts()
    assert c["same_visible"] < c["visible"], c
    tracked = _solve(general_design, cases, "track").counts()
    assert tracked["same_visible"] == tracked["visible"], tracked


def test_turning_point_is_reported(general_design: PlatformDesign) -> None:
    # the tracker alone on a case whose branch folds says so (status 4) and
    # returns the guess; auto keeps Newton's pose across det J⁻¹ = 0 (status 5)
    # (seed 31's cases hold one: found by a search over seeds 0-39, the only
    # fold among their 8000 cases)
    design = general_design
    big = fk_cases(design, n=40, k=5, seed=31)
    lengths = np.repeat(big.lengths, 5, axis=0)
    guesses = big.guesses.reshape(-1, 6)
    tr = forward_kinematics(design, lengths, guess=guesses, method="track")
    folds = np.nonzero(tr.status == FK_TURNING_POINT)[0]
    assert len(folds) >= 1
    np.testing.assert_array_equal(tr.pose[folds], guesses[folds])
    assert not np.any(tr.converged[folds])
    auto = forward_kinematics(design, lengths[folds], guess=guesses[folds])
    assert np.all(auto.converged) and np.all(auto.status == FK_OTHER_SIDE)
    assert not np.any(det_sign(design, auto.pose) == det_sign(design, guesses[folds]))
    assert "across a singularity" in auto.message()


@pytest.mark.slow
def test_fk_near_singularities_sweep(general_design: PlatformDesign) -> None:
    # 1800 cases; the counts are those of docs/kinematics.md
    out = _solve(general_design, fk_cases(general_design, n=300, k=6, seed=2026), "auto")
    _check_policy(out)
    print(out.counts())
    # and on two more general platforms (900 cases each)
    for seed in (100, 101):
        design = perturbed_design(seed)
        out = _solve(design, fk_cases(design, n=150, k=6, seed=seed), "auto")
        _check_policy(out)
        print(design.name, out.counts())


def test_det_signs_agree_with_numpy(general_design: PlatformDesign) -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        M = rng.normal(size=(6, 6))
        rhs = rng.normal(size=6)
        x = np.empty(6)
        assert solve6_sign(M, rhs, x) == np.sign(np.linalg.det(M))
        np.testing.assert_allclose(x, np.linalg.solve(M, rhs), rtol=1e-9, atol=1e-12)
        J = M.copy()
        assert det6(J) == pytest.approx(np.linalg.det(M), rel=1e-9)
    assert solve6_sign(np.ones((6, 6)), np.ones(6), np.empty(6)) == 0
    # det A (Euler-angle columns) = det J⁻¹ · cos(pitch): the sign Newton reads
    # off its first factorisation is det J⁻¹'s (docs/kinematics.md)
    d = general_design
    for pose in d.home_pose + rng.uniform(-1, 1, (50, 6)) * [0.05, 0.05, 0.05, 1.0, 2.0, 3.0]:
        R, r, n, lengths, A = (np.empty((3, 3)), np.empty((6, 3)), np.empty((6, 3)),
                               np.empty(6), np.empty((6, 6)))
        legs_into(pose, d.base_joints, d.platform_joints, R, r, n, lengths)
        euler_jacobian_into(pose, r, n, A)
        jinv = inverse_jacobian(d, pose)
        assert np.linalg.det(A) == pytest.approx(np.linalg.det(jinv) * np.cos(pose[4]),
                                                 rel=1e-9)
        assert det_sign_kernel(r, n, np.empty((6, 6))) == np.sign(np.linalg.det(jinv))


def test_a_tolerance_below_round_off_is_not_a_turning_point(paper: PlatformDesign) -> None:
    # tol = 1e-300: only an exactly zero residual meets it; the others stop at
    # round-off and must say "iteration limit" (1), never "turning point" (4)
    rng = np.random.default_rng(0)
    targets = paper.home_pose + rng.uniform(-1, 1, (40, 6)) * [0.03, 0.03, 0.03, 0.2, 0.2, 0.2]
    lengths = inverse_kinematics(paper, targets)
    for method in ("newton", "track", "auto"):
        fk = forward_kinematics(paper, lengths, guess=targets + 0.003, tol=1e-300,
                                method=method)
        assert set(np.unique(fk.status)) <= {0, 1}, method
        assert np.sum(fk.status == 1) >= 1, method
        assert np.all(fk.converged == (fk.residual == 0.0)), method
        assert np.max(fk.residual) < 1e-15 and np.max(np.abs(fk.pose - targets)) < 1e-12
