"""Real assemblies of a general 6-6 platform, near-singular ones included, and
guesses near them: the cases of docs/kinematics.md's FK figures.

An assembly is a pose ``x*`` and its leg lengths ``l(x*)`` (so it is a real
assembly by construction).  Near-singular ones are found by walking from a
random pose along a random direction to the first sign change of ``det J⁻¹``
(bisected to the singular point), then back to where ``cond(J⁻¹)`` (2-norm,
unscaled) equals a target drawn log-uniformly in [10, 10⁶].  A guess is the
assembly moved by at most 1 cm (uniform in the ball) and turned by at most
0.01 rad (uniform angle about a random axis, in the base frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stewart import PlatformDesign, inverse_jacobian, inverse_kinematics, paper_design
from stewart.errors import DesignError
from stewart.rotations import euler_from_matrix, matrix_from_euler, matrix_from_rotation_vector

#: Box around the home pose the walks start in [m, m, m, rad, rad, rad].
_START_BOX = np.array([0.05, 0.05, 0.05, 0.6, 0.6, 1.5])
#: Walk length per unit of the walk parameter: 5 cm and 0.5 rad.
_WALK = np.array([0.05, 0.05, 0.05, 0.5, 0.5, 0.5])


@dataclass(frozen=True)
class FKCases:
    """``assemblies`` (n, 6) [m, rad] with their ``lengths`` (n, 6) [m] and
    ``cond`` (n); ``guesses`` (n, k, 6) [m, rad]."""

    assemblies: np.ndarray
    lengths: np.ndarray
    cond: np.ndarray
    guesses: np.ndarray


def perturbed_design(seed: int, scale_m: float = 0.02) -> PlatformDesign:
    """A random general 6-6 platform: the paper's joints each moved up to
    ``scale_m`` [m] per axis (``from_points``); the first seed from ``seed`` on
    whose home pose is valid (the design refuses others)."""
    ref = paper_design()
    while True:
        rng = np.random.default_rng(seed)
        try:
            return PlatformDesign.from_points(
                ref.base_joints + rng.uniform(-scale_m, scale_m, (6, 3)),
                ref.platform_joints + rng.uniform(-scale_m, scale_m, (6, 3)),
                name=f"perturbed paper layout (seed {seed})")
        except DesignError:
            seed += 1


def _det(design: PlatformDesign, poses: np.ndarray) -> np.ndarray:
    return np.asarray(np.linalg.det(inverse_jacobian(design, poses)))


def _cond(design: PlatformDesign, poses: np.ndarray) -> np.ndarray:
    return np.asarray(np.linalg.cond(inverse_jacobian(design, poses)))


def near_singular_assemblies(design: PlatformDesign, n: int, rng: np.random.Generator,
                             max_cond: float = 1e6) -> tuple[np.ndarray, np.ndarray]:
    """``n`` assemblies (n, 6) with cond(J⁻¹) log-uniform in [10, max_cond], and
    their cond (n)."""
    found: list[np.ndarray] = []
    while sum(len(f) for f in found) < n:
        m = 4 * n
        start = design.home_pose + rng.uniform(-1, 1, (m, 6)) * _START_BOX
        d = rng.normal(size=(m, 6))
        d *= _WALK / np.linalg.norm(d, axis=1, keepdims=True)
        s = np.linspace(0.0, 1.0, 201)
        dets = _det(design, start[:, None, :] + s[None, :, None] * d[:, None, :])
        change = np.sign(dets[:, 1:]) != np.sign(dets[:, :1])
        has = np.any(change, axis=1)
        first = np.argmax(change, axis=1)
        start, d, first = start[has], d[has], first[has]
        lo, hi = s[first], s[first + 1]
        side = np.sign(_det(design, start + lo[:, None] * d))
        for _ in range(60):  # bisect to the singular point along each walk
            mid = 0.5 * (lo + hi)
            same = np.sign(_det(design, start + mid[:, None] * d)) == side
            lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
        kappa = 10.0 ** rng.uniform(1.0, np.log10(max_cond), len(lo))
        ok = _cond(design, start) < kappa
        start, d, kappa, a, b = start[ok], d[ok], kappa[ok], np.zeros(ok.sum()), lo[ok]
        for _ in range(60):  # bisect to cond(J⁻¹) = kappa between the start and it
            mid = 0.5 * (a + b)
            below = _cond(design, start + mid[:, None] * d) < kappa
            a, b = np.where(below, mid, a), np.where(below, b, mid)
        found.append(start + a[:, None] * d)
    poses = np.concatenate(found)[:n]
    return poses, _cond(design, poses)


def guesses_near(poses: np.ndarray, k: int, rng: np.random.Generator,
                 radius_m: float = 0.01, radius_rad: float = 0.01) -> np.ndarray:
    """``k`` guesses (n, k, 6) within ``radius_m`` [m] and ``radius_rad`` [rad]
    (geodesic) of each pose."""
    out = np.empty((len(poses), k, 6))
    for i, pose in enumerate(poses):
        R = matrix_from_euler(pose[3:])
        for j in range(k):
            u = rng.normal(size=3)
            w = rng.normal(size=3)
            out[i, j, :3] = pose[:3] + u / np.linalg.norm(u) * radius_m * rng.uniform() ** (1 / 3)
            turn = w / np.linalg.norm(w) * radius_rad * rng.uniform()
            out[i, j, 3:] = euler_from_matrix(matrix_from_rotation_vector(turn) @ R)
    return out


def fk_cases(design: PlatformDesign, n: int, k: int, seed: int) -> FKCases:
    """``n`` near-singular assemblies of ``design`` with ``k`` guesses each."""
    rng = np.random.default_rng(seed)
    poses, cond = near_singular_assemblies(design, n, rng)
    return FKCases(assemblies=poses, lengths=inverse_kinematics(design, poses), cond=cond,
                   guesses=guesses_near(poses, k, rng))


def visible(design: PlatformDesign, guesses: np.ndarray, poses: np.ndarray,
            samples: int = 401) -> np.ndarray:
    """True where ``det J⁻¹`` keeps one sign on the straight pose segment from
    each guess (m, 6) to its pose (m, 6), sampled at ``samples`` points."""
    s = np.linspace(0.0, 1.0, samples)
    seg = guesses[:, None, :] + s[None, :, None] * (poses - guesses)[:, None, :]
    signs = np.sign(_det(design, seg))
    return np.asarray(np.all(signs == signs[:, :1], axis=1))


def det_sign(design: PlatformDesign, poses: np.ndarray) -> np.ndarray:
    """Sign of ``det J⁻¹`` at each pose (m, 6)."""
    return np.sign(_det(design, poses))
