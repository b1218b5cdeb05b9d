"""Newton–Euler dynamics of the 6-UPS platform with two-part legs (paper §II).

The model (derived term by term in docs/derivations.md, Part A):

* six legs, each a **lower part** (body frame origin at the base joint ``b_i``)
  and an **upper part** (origin at the platform joint, sliding along the leg);
  both share the leg's orientation ``R_leg = F_i Rx(α) Ry(β)``, where ``F_i``
  is ``design.leg_frames[i]`` and ``(α, β)`` are the universal joint's hinge
  angles (first about the leg frame's x, then about the rotated y);
* the leg's angular velocity is ``ω_leg = α̇ a₁ + β̇ a₂`` (``a₁ = F_i e_x``,
  ``a₂ = F_i Rx(α) e_y``) — it includes the spin ``α̇ sin β`` about the leg
  axis that the universal joint imposes (docs/plants.md);
* the platform: mass, COM (possibly away from the platform origin) and
  inertia; gravity ``design.gravity``; an external wrench ``W = [f; m]`` (base
  frame, moment about the platform origin);
* viscous friction: ``−Cp l̇`` on the slide, ``−Cu α̇`` and ``−Cu β̇`` as
  generalised forces of the two base hinges (exactly MuJoCo's hinge damping),
  ``∓Cs (ω_leg − ω_p)`` as equal and opposite torques on the upper part and
  the platform;
* slide springs (``design.spring``): ``−k_i (l_i − l_rest,i)`` along leg i on
  the upper part (the actuator carries ``+k_i (l_i − l_rest,i)``), the spring's
  energy ``½ k_i (l_i − l_rest,i)²`` in the potential energy.

Conventions (docs/conventions.md): pose ``[x, y, z, roll, pitch, yaw]`` [m, rad];
twist ``[v; ω]`` of the platform origin in the base frame [m/s, rad/s];
``twist_dot = [v̇; ω̇]`` [m/s², rad/s²]; forces [N], positive extends.

Task-space form (the paper's eq. 6 with its transpose restored)::

    M(pose) · twist_dot + η(pose, twist) = (J⁻¹)ᵀ F + W

``M`` [kg, kg m, kg m²] is symmetric positive definite; ``η`` [N, N m] holds
gravity, the velocity (Coriolis, centripetal, gyroscopic) terms, friction and
the slide springs.

All per-sample work runs in numba kernels (docs/performance.md), one implementation each;
the public functions validate their inputs (shape, finiteness) and broadcast
over leading batch dimensions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._jit import inline_kernel, kernel
from ._types import Array
from .checks import as_batch, check_six, raise_non_finite
from .design import PlatformDesign
from .errors import InputError, SingularityError
from .kernels import all_finite, leg_vector_of, rotation_into, solve6, solve6_lanes

__all__ = [
    "inverse_dynamics",
    "trajectory_leg_forces",
    "mass_matrix",
    "bias",
    "task_space_dynamics",
    "forward_dynamics",
    "kinetic_energy",
    "potential_energy",
    "friction_power",
    "universal_joint_state",
    "leg_motion",
    "LegMotion",
    "TaskSpaceDynamics",
    "DynamicsParameters",
    "dynamics_parameters",
    "forward_one_kernel",
    "scratch_arrays",
]

#: |cos β| of a universal joint below this is its singularity (the leg lies
#: along the first hinge axis, 90° from home): the hinge rates are undefined.
UJOINT_SINGULAR_COS = 1e-9


# ====================================================================== parameters

@dataclass(frozen=True)
class DynamicsParameters:
    """Contiguous arrays the kernels take (built once per design, see
    :func:`dynamics_parameters`).

    Attributes
    ----------
    base_joints: ``b_i`` [m], (6, 3).
    platform_joints: ``p_i`` in {P} [m], (6, 3).
    leg_frames: ``F_i`` (home leg frames, columns = axes in {B}), (6, 3, 3).
    masses: lower part, upper part, platform [kg], (3,).
    coms: their COMs in their own frames [m], (3, 3).
    inertias: their inertias about the COM in their own frames [kg m²], (3, 3, 3).
    gravity: [m/s²], (3,).
    friction: ``[Cp, Cu, Cs, k_1..k_6, l_rest,1..l_rest,6]`` [N s/m, N m s/rad,
        N m s/rad, N/m, m], (15,): the viscous friction, then the slide springs
        (the kernels read the springs only from a 15-array, so a 3-array of
        zeros switches friction and springs off together).
    """

    base_joints: Array
    platform_joints: Array
    leg_frames: Array
    masses: Array
    coms: Array
    inertias: Array
    gravity: Array
    friction: Array


def dynamics_parameters(design: PlatformDesign) -> DynamicsParameters:
    """Pack a design's mass properties, geometry and friction for the kernels."""
    cached = _PARAM_CACHE.get(id(design))
    if cached is not None and cached[0] is design:
        return cached[1]
    bodies = (design.lower_leg, design.upper_leg, design.platform)
    params = DynamicsParameters(
        base_joints=np.ascontiguousarray(design.base_joints, dtype=np.float64),
        platform_joints=np.ascontiguousarray(design.platform_joints, dtype=np.float64),
        leg_frames=np.ascontiguousarray(design.leg_frames, dtype=np.float64),
        masses=np.array([b.mass for b in bodies], dtype=np.float64),
        coms=np.ascontiguousarray(np.stack([b.com for b in bodies]), dtype=np.float64),
        inertias=np.ascontiguousarray(np.stack([b.inertia for b in bodies]), dtype=np.float64),
        gravity=np.ascontiguousarray(design.gravity, dtype=np.float64),
        friction=np.concatenate([[design.friction.prismatic, design.friction.base_joint,
                                  design.friction.platform_joint],
                                 design.spring.stiffness, design.spring.rest_length]
                                ).astype(np.float64),
    )
    # Designs are frozen, so the packed arrays stay valid; keep a few (keyed by
    # identity, holding the design so the id cannot be reused while cached).
    if len(_PARAM_CACHE) > 32:
        _PARAM_CACHE.clear()
    _PARAM_CACHE[id(design)] = (design, params)
    return params


_PARAM_CACHE: dict[int, tuple[PlatformDesign, DynamicsParameters]] = {}


# ====================================================================== kernels

_Vec3 = tuple[float, float, float]
#: What :func:`_leg_state` returns: a flag and 35 floats (see there).
_LegState = tuple[bool, float, float, float, float, float, float, float, float, float, float,
                  float, float, float, float, float, float, float, float, float, float, float,
                  float, float, float, float, float, float, float, float, float, float, float,
                  float, float, float]
_Vec6 = tuple[float, float, float, float, float, float]
_Mat33 = tuple[float, float, float, float, float, float, float, float, float]


@inline_kernel
def _accel3(w0: float, w1: float, w2: float, wd0: float, wd1: float, wd2: float, r0: float,
            r1: float, r2: float, b0: float, b1: float, b2: float) -> _Vec3:
    """b + ω̇ × r + ω × (ω × r) on scalars (:func:`~stewart.kernels.body_accel_into`'s
    operations): the acceleration [m/s²] of a point at r [m] from a reference
    point accelerating at b on a body turning at ω [rad/s] with ω̇ [rad/s²]."""
    c0 = w1 * r2 - w2 * r1
    c1 = w2 * r0 - w0 * r2
    c2 = w0 * r1 - w1 * r0
    return (b0 + wd1 * r2 - wd2 * r1 + w1 * c2 - w2 * c1,
            b1 + wd2 * r0 - wd0 * r2 + w2 * c0 - w0 * c2,
            b2 + wd0 * r1 - wd1 * r0 + w0 * c1 - w1 * c0)


@inline_kernel
def _mat33(A: Array) -> _Mat33:
    """The nine entries of a 3×3 array, row by row."""
    return (A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2], A[2, 0], A[2, 1], A[2, 2])


@inline_kernel
def _rotate3(Rl: _Mat33, c: Array) -> _Vec3:
    """Rl · c, the three entries (``Rl`` as nine scalars, row by row)."""
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = Rl
    return (R00 * c[0] + R01 * c[1] + R02 * c[2],
            R10 * c[0] + R11 * c[1] + R12 * c[2],
            R20 * c[0] + R21 * c[1] + R22 * c[2])


@inline_kernel
def _leg_frame(F: Array, sa: float, ca: float, sb: float, cb: float) -> _Mat33:
    """The leg frame ``Rl = F Rx(α) Ry(β)`` as nine scalars, row by row, from
    the home leg frame ``F`` and the hinge angles' sines and cosines."""
    A00, A01, A02 = cb, 0.0, sb
    A10, A11, A12 = sa * sb, ca, -sa * cb
    A20, A21, A22 = -ca * sb, sa, ca * cb
    return (F[0, 0] * A00 + F[0, 1] * A10 + F[0, 2] * A20,
            F[0, 0] * A01 + F[0, 1] * A11 + F[0, 2] * A21,
            F[0, 0] * A02 + F[0, 1] * A12 + F[0, 2] * A22,
            F[1, 0] * A00 + F[1, 1] * A10 + F[1, 2] * A20,
            F[1, 0] * A01 + F[1, 1] * A11 + F[1, 2] * A21,
            F[1, 0] * A02 + F[1, 1] * A12 + F[1, 2] * A22,
            F[2, 0] * A00 + F[2, 1] * A10 + F[2, 2] * A20,
            F[2, 0] * A01 + F[2, 1] * A11 + F[2, 2] * A21,
            F[2, 0] * A02 + F[2, 1] * A12 + F[2, 2] * A22)


@inline_kernel
def _leg_state(bi: Array, F: Array, pi: Array, x: _Vec3, R: _Mat33, v: _Vec3, w: _Vec3,
               a: _Vec3, wd: _Vec3) -> _LegState:
    """Exact kinematics of leg i for one platform state: the one leg computation
    of the dynamics (docs/derivations.md A.2), on scalars.

    ``x`` [m] and the platform's rotation ``R`` (nine entries, row by row) and
    ``v``, ``w``, ``a``, ``wd``: the twist ``[v; ω]`` [m/s, rad/s] and its
    derivative [m/s², rad/s²] as 3-tuples.  Returns ``ok`` and then, flat, ``r`` (3),
    ``n`` (3), ``u`` (3), ``acc`` (3), ``l, l̇, l̈``, ``sin α, cos α, sin β,
    cos β``, ``α̇, β̇``, ``α̈, β̈``, ``ω_leg`` (3), ``ω̇_leg`` (3), ``a1`` (3),
    ``a2`` (3): r = R p_i [m], the unit leg vector n, the tip (platform joint)
    velocity u and acceleration acc, the leg's angular velocity and
    acceleration, the hinge axes (all in {B}).  Flat, not nested tuples: less
    for numba to unpack, less compile time.  ``ok`` is False at a
    universal-joint singularity (cos β ≈ 0) or at l = 0; the rest is then
    meaningless.  The leg frame is :func:`_leg_frame` of ``sin α`` … ``cos β``.

    Scalars, not scratch-array elements: LLVM must assume that a store into one
    float64 array may change every other one, so intermediates kept in arrays
    are reloaded after each store (docs/performance.md, "One Newton–Euler core").
    Scalars in, scalars out, no array written: the inverse dynamics runs it
    for many samples at once in SIMD lanes (docs/performance.md, "Round 8").
    """
    v0, v1, v2 = v
    w0, w1, w2 = w
    a0, a1_, a2_ = a
    wd0, wd1, wd2 = wd
    r0, r1, r2, n0, n1, n2 = leg_vector_of(R, x, pi, bi)
    sq = 0.0
    sq += n0 * n0
    sq += n1 * n1
    sq += n2 * n2
    length = math.sqrt(sq)
    n0 /= length
    n1 /= length
    n2 /= length
    # tip (platform joint) velocity u = v + ω × r
    u0 = v0 + w1 * r2 - w2 * r1
    u1 = v1 + w2 * r0 - w0 * r2
    u2 = v2 + w0 * r1 - w1 * r0
    ld = n0 * u0 + n1 * u1 + n2 * u2
    nd0 = (u0 - ld * n0) / length
    nd1 = (u1 - ld * n1) / length
    nd2 = (u2 - ld * n2) / length
    # tip acceleration v̇ + ω̇ × r + ω × (ω × r)
    ac0, ac1, ac2 = _accel3(w0, w1, w2, wd0, wd1, wd2, r0, r1, r2, a0, a1_, a2_)
    uu = u0 * u0 + u1 * u1 + u2 * u2
    ldd = n0 * ac0 + n1 * ac1 + n2 * ac2 + (uu - ld * ld) / length
    # n̈ from L̈ = l̈ n + 2 l̇ ṅ + l n̈
    ndd0 = (ac0 - ldd * n0 - 2.0 * ld * nd0) / length
    ndd1 = (ac1 - ldd * n1 - 2.0 * ld * nd1) / length
    ndd2 = (ac2 - ldd * n2 - 2.0 * ld * nd2) / length
    # direction in the home leg frame: d = Fᵀ n = (sβ, −sα cβ, cα cβ)
    d0 = F[0, 0] * n0 + F[1, 0] * n1 + F[2, 0] * n2
    d1 = F[0, 1] * n0 + F[1, 1] * n1 + F[2, 1] * n2
    d2 = F[0, 2] * n0 + F[1, 2] * n1 + F[2, 2] * n2
    e0 = F[0, 0] * nd0 + F[1, 0] * nd1 + F[2, 0] * nd2
    e1 = F[0, 1] * nd0 + F[1, 1] * nd1 + F[2, 1] * nd2
    e2 = F[0, 2] * nd0 + F[1, 2] * nd1 + F[2, 2] * nd2
    f0 = F[0, 0] * ndd0 + F[1, 0] * ndd1 + F[2, 0] * ndd2
    f1 = F[0, 1] * ndd0 + F[1, 1] * ndd1 + F[2, 1] * ndd2
    f2 = F[0, 2] * ndd0 + F[1, 2] * ndd1 + F[2, 2] * ndd2
    cb = math.sqrt(d1 * d1 + d2 * d2)
    sb = d0
    ca = d2 / cb
    sa = -d1 / cb
    # rates and accelerations by differentiating d(α, β) (docs/derivations.md A.2)
    bd = e0 / cb
    ad = (-e1 * ca - e2 * sa) / cb
    qdd1 = (f0 + sb * bd * bd) / cb
    qdd0 = (-f1 * ca - f2 * sa + 2.0 * sb * ad * bd) / cb
    # hinge axes in {B}: a1 = F e_x (fixed), a2 = F (0, cα, sα), a1 × a2 = F (0, −sα, cα)
    h10 = F[0, 0]
    h11 = F[1, 0]
    h12 = F[2, 0]
    h20 = ca * F[0, 1] + sa * F[0, 2]
    h21 = ca * F[1, 1] + sa * F[1, 2]
    h22 = ca * F[2, 1] + sa * F[2, 2]
    x0 = -sa * F[0, 1] + ca * F[0, 2]
    x1 = -sa * F[1, 1] + ca * F[1, 2]
    x2 = -sa * F[2, 1] + ca * F[2, 2]
    wl0 = ad * h10 + bd * h20
    wl1 = ad * h11 + bd * h21
    wl2 = ad * h12 + bd * h22
    wld0 = qdd0 * h10 + qdd1 * h20 + ad * bd * x0
    wld1 = qdd0 * h11 + qdd1 * h21 + ad * bd * x1
    wld2 = qdd0 * h12 + qdd1 * h22 + ad * bd * x2
    ok = length > 0.0 and not cb < UJOINT_SINGULAR_COS
    return (ok, r0, r1, r2, n0, n1, n2, u0, u1, u2, ac0, ac1, ac2, length, ld, ldd,
            sa, ca, sb, cb, ad, bd, qdd0, qdd1, wl0, wl1, wl2, wld0, wld1, wld2,
            h10, h11, h12, h20, h21, h22)


@inline_kernel
def _leg_motion(bi: Array, F: Array, pi: Array, x: Array, R: Array, v: Array, w: Array,
                a: Array, wd: Array, n: Array, u: Array, wl: Array, wld: Array, Rl: Array,
                q: Array, qd: Array, qdd: Array, sc: Array, angles: bool) -> bool:
    """:func:`_leg_state` written into arrays, for the kernels that keep or
    return each leg's motion (the energies, :func:`leg_motion`).

    n, the tip velocity u, the leg's ω → wl and ω̇ → wld, the leg frame Rl,
    the hinge angles q = (α, β) (only if ``angles``: the energies do not need
    them), rates qd, accelerations qdd, sc = [l, l̇, l̈].  False at a
    universal-joint singularity or l = 0 (the outputs then hold meaningless
    numbers).
    """
    (ok, _r0, _r1, _r2, n[0], n[1], n[2], u[0], u[1], u[2], _ac0, _ac1, _ac2, sc[0], sc[1], sc[2],
     sa, ca, sb, cb, qd[0], qd[1], qdd[0], qdd[1], wl[0], wl[1], wl[2], wld[0], wld[1], wld[2],
     _h10, _h11, _h12, _h20, _h21, _h22) = _leg_state(
        bi, F, pi, (x[0], x[1], x[2]), _mat33(R), (v[0], v[1], v[2]), (w[0], w[1], w[2]),
        (a[0], a[1], a[2]), (wd[0], wd[1], wd[2]))
    (Rl[0, 0], Rl[0, 1], Rl[0, 2], Rl[1, 0], Rl[1, 1], Rl[1, 2], Rl[2, 0], Rl[2, 1],
     Rl[2, 2]) = _leg_frame(F, sa, ca, sb, cb)
    if not ok:
        return False
    if angles:
        q[0] = math.atan2(sa, ca)
        q[1] = math.atan2(sb, cb)
    return True


@inline_kernel
def _world_inertia(Rl: Array, inertia: Array, out: Array) -> None:
    """out = Rl · inertia · Rlᵀ, each entry summed as
    ``Σ_k Σ_m (Rl[i, k] inertia[k, m]) Rl[j, m]`` in that order (the products
    of row i computed once: the same numbers, fewer multiplications)."""
    for i in range(3):
        a00, a01, a02 = Rl[i, 0] * inertia[0, 0], Rl[i, 0] * inertia[0, 1], Rl[i, 0] * inertia[0, 2]
        a10, a11, a12 = Rl[i, 1] * inertia[1, 0], Rl[i, 1] * inertia[1, 1], Rl[i, 1] * inertia[1, 2]
        a20, a21, a22 = Rl[i, 2] * inertia[2, 0], Rl[i, 2] * inertia[2, 1], Rl[i, 2] * inertia[2, 2]
        for j in range(3):
            s = 0.0
            s += a00 * Rl[j, 0]
            s += a01 * Rl[j, 1]
            s += a02 * Rl[j, 2]
            s += a10 * Rl[j, 0]
            s += a11 * Rl[j, 1]
            s += a12 * Rl[j, 2]
            s += a20 * Rl[j, 0]
            s += a21 * Rl[j, 1]
            s += a22 * Rl[j, 2]
            out[i, j] = s


@inline_kernel
def _cross_into(a: Array, b: Array, out: Array) -> None:
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@inline_kernel
def _sum33(A: Array, B: Array) -> _Mat33:
    """A + B of two 3×3 arrays, row by row as nine scalars."""
    return (A[0, 0] + B[0, 0], A[0, 1] + B[0, 1], A[0, 2] + B[0, 2],
            A[1, 0] + B[1, 0], A[1, 1] + B[1, 1], A[1, 2] + B[1, 2],
            A[2, 0] + B[2, 0], A[2, 1] + B[2, 1], A[2, 2] + B[2, 2])


@inline_kernel
def _euler_in_body(Rb: _Mat33, inertia: _Mat33, w0: float, w1: float, w2: float, wd0: float,
                   wd1: float, wd2: float, M0: float, M1: float, M2: float) -> _Vec3:
    """M + Rb (I ω̇ + ω × I ω) [N m]: a body's Euler terms about its COM in the
    base frame, from its angular velocity ω [rad/s] and acceleration ω̇
    [rad/s²] in its own frame ``Rb`` and its inertia [kg m²] there
    (both nine scalars, row by row).

    Equal to ``Iw ω̇ + ω × Iw ω`` with ``Iw = Rb I Rbᵀ`` and the base-frame
    vectors (a rotation keeps cross products), without forming ``Iw``: 27
    products here against 81 for ``Iw`` alone (docs/performance.md, "Round 6:
    the Euler terms in the body frame").
    """
    I00, I01, I02, I10, I11, I12, I20, I21, I22 = inertia
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = Rb
    h0 = I00 * w0 + I01 * w1 + I02 * w2
    h1 = I10 * w0 + I11 * w1 + I12 * w2
    h2 = I20 * w0 + I21 * w1 + I22 * w2
    t0 = I00 * wd0 + I01 * wd1 + I02 * wd2 + w1 * h2 - w2 * h1
    t1 = I10 * wd0 + I11 * wd1 + I12 * wd2 + w2 * h0 - w0 * h2
    t2 = I20 * wd0 + I21 * wd1 + I22 * wd2 + w0 * h1 - w1 * h0
    return (M0 + R00 * t0 + R01 * t1 + R02 * t2,
            M1 + R10 * t0 + R11 * t1 + R12 * t2,
            M2 + R20 * t0 + R21 * t1 + R22 * t2)


@inline_kernel
def _leg_euler_add(Rl: _Mat33, inertia: _Mat33, sb: float, cb: float, ad: float, bd: float,
                   qdd0: float, qdd1: float, M0: float, M1: float, M2: float) -> _Vec3:
    """:func:`_euler_in_body` for a leg, ``Rl = F Rx(α) Ry(β)``, ``inertia``
    the leg's in that frame.  There the leg's angular velocity ``α̇ a1 + β̇ a2``
    and acceleration ``α̈ a1 + β̈ a2 + α̇ β̇ (a1 × a2)`` have fixed directions:
    ``Rlᵀ a1 = (cos β, 0, sin β)``, ``Rlᵀ a2 = e_y``, ``Rlᵀ (a1 × a2) =
    (−sin β, 0, cos β)`` (docs/derivations.md A.2)."""
    e = ad * bd
    return _euler_in_body(Rl, inertia, ad * cb, bd, ad * sb, qdd0 * cb - e * sb, qdd1,
                          qdd0 * sb + e * cb, M0, M1, M2)


@inline_kernel
def _platform_euler_add(R: _Mat33, inertia: Array, w0: float, w1: float, w2: float, wd0: float,
                        wd1: float, wd2: float, M0: float, M1: float, M2: float) -> _Vec3:
    """:func:`_euler_in_body` for the platform: ω, ω̇ [rad/s, rad/s²] given in
    the base frame, turned into the platform's frame ``R`` (nine scalars, row
    by row; ``Rᵀ ω``)."""
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
    return _euler_in_body(
        R, _mat33(inertia),
        R00 * w0 + R10 * w1 + R20 * w2,
        R01 * w0 + R11 * w1 + R21 * w2,
        R02 * w0 + R12 * w1 + R22 * w2,
        R00 * wd0 + R10 * wd1 + R20 * wd2,
        R01 * wd0 + R11 * wd1 + R21 * wd2,
        R02 * wd0 + R12 * wd1 + R22 * wd2, M0, M1, M2)


#: The per-leg constants of :func:`_leg_wrench`: masses of the lower and upper
#: parts [kg], the friction coefficients Cp, Cu, Cs, gravity (3) [m/s²].
_LegConstants = tuple[float, float, float, float, float, float, float, float]
#: What :func:`_leg_wrench` returns: ok, the leg's row of J⁻¹ (6), φ and its moment (6).
_LegWrench = tuple[bool, float, float, float, float, float, float, float, float, float, float,
                   float, float]


@inline_kernel
def _leg_constants(masses: Array, grav: Array, fric: Array) -> _LegConstants:
    """:data:`_LegConstants` from the design arrays of :func:`dynamics_parameters`."""
    return (masses[0], masses[1], fric[0], fric[1], fric[2], grav[0], grav[1], grav[2])


@inline_kernel
def _leg_spring(fric: Array, i: int) -> tuple[bool, float, float]:
    """Whether ``fric`` holds slide springs (a 15-array) and leg i's
    stiffness [N/m] and rest length [m] (zeros without)."""
    if fric.shape[0] > 3:
        return True, fric[3 + i], fric[9 + i]
    return False, 0.0, 0.0


@inline_kernel
def _leg_wrench(bi: Array, F: Array, pi: Array, x: _Vec3, R: _Mat33, v: _Vec3, w: _Vec3,
                a: _Vec3, wd: _Vec3, cons: _LegConstants, coms: Array, Ileg: _Mat33,
                springs: bool, spring_k: float, spring_l: float) -> _LegWrench:
    """Leg i's part of :func:`_row_wrench` for one platform state, on scalars:
    ``(ok, j0 … j5, q0 … q5)`` with ``j`` the leg's row of J⁻¹ (eq. 7) and ``q``
    the force φ_i [N] the platform must supply at joint i when F = 0 and its
    moment about the platform origin plus the platform joint's friction torque
    [N m].  ``ok`` is False at a singular leg (the rest is then meaningless).

    ``x`` [m], ``R`` (nine entries, row by row) and the twist and its
    derivative as 3-tuples (see :func:`_leg_state`); ``cons`` from
    :func:`_leg_constants`; ``Ileg`` the leg's two inertias summed, nine
    scalars; with ``springs``, the slide spring's stiffness [N/m] and rest
    length [m] (:func:`_leg_spring`).  No array is read per sample or
    written: the inverse dynamics runs this for many samples at once
    (docs/performance.md, "Round 8").
    """
    md, mu, Cp, Cu, Cs, g0_, g1_, g2_ = cons
    w0, w1, w2 = w
    (ok, r0, r1, r2, n0, n1, n2, _u0, _u1, _u2, ac0, ac1, ac2, length, ld, _ldd,
     sa, ca, sb, cb, ad, bd, qdd0, qdd1, wl0, wl1, wl2, wld0, wld1, wld2,
     h10, h11, h12, h20, h21, h22) = _leg_state(bi, F, pi, x, R, v, w, a, wd)
    Rl = _leg_frame(F, sa, ca, sb, cb)
    # lower part: COM at ρ_d = Rl c_d from the (fixed) base joint
    rd0, rd1, rd2 = _rotate3(Rl, coms[0])
    ad0, ad1, ad2 = _accel3(wl0, wl1, wl2, wld0, wld1, wld2, rd0, rd1, rd2, 0.0, 0.0, 0.0)
    # upper part: COM at l n + Rl c_u; its origin moves with the tip
    rc0, rc1, rc2 = _rotate3(Rl, coms[1])
    au0, au1, au2 = _accel3(wl0, wl1, wl2, wld0, wld1, wld2, rc0, rc1, rc2, ac0, ac1, ac2)
    # whole-leg moment about the base joint: Σ ρ × m (a − g) + I ω̇ + ω × I ω
    t0 = md * (ad0 - g0_)
    t1 = md * (ad1 - g1_)
    t2 = md * (ad2 - g2_)
    M0 = rd1 * t2 - rd2 * t1
    M1 = rd2 * t0 - rd0 * t2
    M2 = rd0 * t1 - rd1 * t0
    t0 = mu * (au0 - g0_)
    t1 = mu * (au1 - g1_)
    t2 = mu * (au2 - g2_)
    rx = length * n0 + rc0
    ry = length * n1 + rc1
    rz = length * n2 + rc2
    M0 += ry * t2 - rz * t1
    M1 += rz * t0 - rx * t2
    M2 += rx * t1 - ry * t0
    s_axial = n0 * t0 + n1 * t1 + n2 * t2 + Cp * ld
    if springs:
        # the slide spring acts on the upper part along the leg (docs/external-models.md)
        s_axial += spring_k * (length - spring_l)
    M0, M1, M2 = _leg_euler_add(Rl, Ileg, sb, cb, ad, bd, qdd0, qdd1, M0, M1, M2)
    # torque of the platform joint's friction on the leg: τ_s = −Cs (ω_leg − ω_p)
    ts0 = -Cs * (wl0 - w0)
    ts1 = -Cs * (wl1 - w1)
    ts2 = -Cs * (wl2 - w2)
    # hinge equations: a_k · (l n × f) = a_k · (M_b − τ_s) + Cu q̇_k
    rhs1 = (h10 * (M0 - ts0) + h11 * (M1 - ts1) + h12 * (M2 - ts2) + Cu * ad)
    rhs2 = (h20 * (M0 - ts0) + h21 * (M1 - ts1) + h22 * (M2 - ts2) + Cu * bd)
    # normal part of the tip force, g = y1 (a1 × n) + y2 (a2 × n): the basis
    # is orthogonal with |a1 × n| = cos β, |a2 × n| = 1
    y1 = rhs1 / (length * cb * cb)
    y2 = rhs2 / length
    c0 = h11 * n2 - h12 * n1
    c1 = h12 * n0 - h10 * n2
    c2 = h10 * n1 - h11 * n0
    gg0 = y1 * c0
    gg1 = y1 * c1
    gg2 = y1 * c2
    c0 = h21 * n2 - h22 * n1
    c1 = h22 * n0 - h20 * n2
    c2 = h20 * n1 - h21 * n0
    gg0 += y2 * c0
    gg1 += y2 * c1
    gg2 += y2 * c2
    # φ = s n + g: the force the platform must supply at joint i when F = 0
    ph0 = s_axial * n0 + gg0
    ph1 = s_axial * n1 + gg1
    ph2 = s_axial * n2 + gg2
    return (ok, n0, n1, n2, r1 * n2 - r2 * n1, r2 * n0 - r0 * n2, r0 * n1 - r1 * n0,
            ph0, ph1, ph2, r1 * ph2 - r2 * ph1 + ts0, r2 * ph0 - r0 * ph2 + ts1,
            r0 * ph1 - r1 * ph0 + ts2)


@inline_kernel
def _platform_wrench(R: _Mat33, w: _Vec3, wd: _Vec3, acc: _Vec3, mp: float, grav: Array,
                     coms: Array, inertias: Array) -> _Vec6:
    """The platform's own terms of :func:`_row_wrench` [N, N m]: m_p (a_c − g)
    and ρ_p × m_p (a_c − g) + I_p ω̇ + ω × I_p ω about the origin (``R`` the
    platform's rotation, nine scalars row by row; ``acc`` the origin's
    acceleration [m/s²])."""
    w0, w1, w2 = w
    wd0, wd1, wd2 = wd
    rp0, rp1, rp2 = _rotate3(R, coms[2])
    q0, q1, q2 = _accel3(w0, w1, w2, wd0, wd1, wd2, rp0, rp1, rp2, acc[0], acc[1], acc[2])
    t0 = mp * (q0 - grav[0])
    t1 = mp * (q1 - grav[1])
    t2 = mp * (q2 - grav[2])
    M0 = rp1 * t2 - rp2 * t1
    M1 = rp2 * t0 - rp0 * t2
    M2 = rp0 * t1 - rp1 * t0
    M0, M1, M2 = _platform_euler_add(R, inertias[2], w0, w1, w2, wd0, wd1, wd2, M0, M1, M2)
    return t0, t1, t2, M0, M1, M2


@inline_kernel
def _row_wrench(x: Array, R: Array, v: Array, w: Array, a: Array, wd: Array, b: Array,
                p: Array, F: Array, masses: Array, coms: Array, inertias: Array, grav: Array,
                fric: Array, Jinv: Array) -> tuple[bool, _Vec6]:
    """M(pose) twist_dot + η(pose, twist) [N, N m] for one platform state, and the
    rows of J⁻¹ (eq. 7) into Jinv: the one Newton–Euler core of the module
    (the task-space and forward passes and the model plant; the inverse
    dynamics runs the same two parts, :func:`_leg_wrench` and
    :func:`_platform_wrench`, for many samples at once).

    Returns ``(ok, (f, m))`` as a 6-tuple of scalars; ``ok`` is False at a
    singular leg (the sums are then partial).  Gravity and friction are whatever
    ``grav`` and ``fric`` hold (zeros switch them off; the slide springs are
    read only from a 15-array).

    Derivation (docs/derivations.md A.3–A.5): per leg, the whole leg's moment
    about the base joint projected on the two hinge axes gives the tip force's
    components normal to the leg; the upper part's force balance along the leg
    gives the axial one; the platform's Newton–Euler equations then collect
    ``(J⁻¹)ᵀ F + W``.  Every intermediate is a scalar local (see
    :func:`_leg_state`).
    """
    cons = _leg_constants(masses, grav, fric)
    # both parts of a leg turn together (ω, ω̇ of the leg): one inertia, the
    # sum of the two about their own COMs in the leg frame (their COM offsets
    # are in the moment sums)
    Ileg = _sum33(inertias[0], inertias[1])
    xs = (x[0], x[1], x[2])
    Rm = _mat33(R)
    vel = (v[0], v[1], v[2])
    om = (w[0], w[1], w[2])
    acc = (a[0], a[1], a[2])
    omd = (wd[0], wd[1], wd[2])
    o = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ok = True
    for i in range(6):
        springs, spring_k, spring_l = _leg_spring(fric, i)
        (ok, Jinv[i, 0], Jinv[i, 1], Jinv[i, 2], Jinv[i, 3], Jinv[i, 4], Jinv[i, 5],
         q0, q1, q2, q3, q4, q5) = _leg_wrench(b[i], F[i], p[i], xs, Rm, vel, om, acc, omd,
                                               cons, coms, Ileg, springs, spring_k, spring_l)
        if not ok:
            break
        o = _add6(o, (q0, q1, q2, q3, q4, q5))
    if not ok:
        return False, o
    return True, _add6(o, _platform_wrench(Rm, om, omd, acc, masses[2], grav, coms, inertias))


@inline_kernel
def _add6(a: _Vec6, b: _Vec6) -> _Vec6:
    """a + b of two 6-tuples, entry by entry."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5])

@kernel
def _task_wrench(x: Array, R: Array, v: Array, w: Array, a: Array, wd: Array, b: Array,
                 p: Array, F: Array, masses: Array, coms: Array, inertias: Array,
                 grav: Array, fric: Array, Jinv: Array, out: Array) -> bool:
    """out = M(pose) twist_dot + η(pose, twist) for one platform state and the
    rows of J⁻¹ into Jinv (:func:`_row_wrench` into an array).  False at a
    singular leg.  A compiled function of
    its own, not inlined: the task-space pass calls it seven times per state.
    """
    ok, o = _row_wrench(x, R, v, w, a, wd, b, p, F, masses, coms, inertias, grav, fric, Jinv)
    out[0], out[1], out[2], out[3], out[4], out[5] = o
    return ok


@kernel
def scratch_arrays() -> Array:
    """The work array ``ws6`` (4, 6) of :func:`_task_space_one` (also what
    :func:`forward_one_kernel` needs), allocated by the calling kernel."""
    return np.zeros((4, 6))


@kernel
def _task_space_one(x: Array, R: Array, twist: Array, b: Array, p: Array, F: Array,
                    masses: Array, coms: Array, inertias: Array, grav: Array, fric: Array,
                    M: Array, eta: Array, Jinv: Array, ws6: Array) -> bool:
    """M (6×6), η (6) and J⁻¹ at one state (M from unit accelerations at rest,
    without gravity or friction: the acceleration terms are exactly linear)."""
    e = ws6[0]
    col = ws6[1]
    zero3 = ws6[2, :3]
    zero3[:] = 0.0
    for j in range(6):
        e[:] = 0.0
        e[j] = 1.0
        if not _task_wrench(x, R, zero3, zero3, e[:3], e[3:], b, p, F, masses, coms,
                            inertias, zero3, zero3, Jinv, col):
            return False
        for i in range(6):
            M[i, j] = col[i]
    return _task_wrench(x, R, twist[:3], twist[3:], zero3, zero3, b, p, F, masses, coms,
                        inertias, grav, fric, Jinv, eta)


@kernel
def forward_one_kernel(x: Array, R: Array, twist: Array, forces: Array, wrench: Array,
                       b: Array, p: Array, F: Array, masses: Array, coms: Array,
                       inertias: Array, grav: Array, fric: Array, out: Array, M: Array,
                       Jinv: Array, ws6: Array) -> bool:
    """twist_dot = M⁻¹ ((J⁻¹)ᵀ F + W − η) [m/s², rad/s²] into ``out`` at one state.

    The compiled forward dynamics of one sample, for kernels that integrate
    the model (:class:`~stewart.plants.model.ModelPlant`): ``x`` [m], ``R``,
    ``twist`` [m/s, rad/s], leg ``forces`` [N], platform ``wrench`` [N, N m],
    the design arrays of :func:`dynamics_parameters` (``b`` … ``fric``), ``M``
    and ``Jinv`` 6×6 work arrays and ``ws6`` from :func:`scratch_arrays`.
    Returns False at a singular state.
    """
    eta = ws6[3]
    rhs = ws6[1]  # free again once M is built
    if not _task_space_one(x, R, twist, b, p, F, masses, coms, inertias, grav, fric, M, eta,
                           Jinv, ws6):
        return False
    for j in range(6):
        s = wrench[j] - eta[j]
        for i in range(6):
            s += Jinv[i, j] * forces[i]
        rhs[j] = s
    return solve6(M, rhs, out)


#: Modes of :func:`_batch_kernel` (and :func:`_inverse_kernel`).
_INVERSE, _TASK_SPACE, _FORWARD = 0, 1, 2


@inline_kernel
def _add_to_column(a: Array, k: int, q: _Vec6) -> None:
    """a[:, k] += q, entry by entry (a (6, n))."""
    a[0, k] += q[0]
    a[1, k] += q[1]
    a[2, k] += q[2]
    a[3, k] += q[3]
    a[4, k] += q[4]
    a[5, k] += q[5]


#: Samples per block of :func:`_inverse_kernel` (its work arrays, ≈ 17 KB,
#: stay in the first-level cache; 16–128 measured alike, 256 slower:
#: docs/performance.md, "Round 8").
_ID_BLOCK = 64


@kernel
def _inverse_kernel(P: Array, tw: Array, X: Array, wr: Array, b: Array, p: Array,
                    F: Array, masses: Array, coms: Array, inertias: Array, grav: Array,
                    fric: Array, out: Array) -> int:
    """The batch inverse dynamics: out = F solving (J⁻¹)ᵀ F = M ẍ + η − W
    (P the poses, X = twist_dot, all (N, 6); ``wr`` (N, 6), or (0, 6) for no
    wrench: nothing subtracted, which is subtracting +0.0 bit for bit) row by
    row, −1 on success or the first singular sample.

    The operations of :func:`_row_wrench` and of the solve of (J⁻¹)ᵀ in place
    (:func:`~stewart.kernels.solve6_in_place`), in the same order, so the
    same forces bit for bit; but leg by leg over blocks of
    :data:`_ID_BLOCK` samples: the samples' states (the rotation from
    ``rotation_into``, as :func:`_rotations`) are copied into one
    column each of a work array, and the loop over a block's samples, with
    :func:`_leg_wrench` inlined, reads and writes only those columns, which
    lets LLVM run it in SIMD lanes, several samples per instruction
    (``start()`` runs this on every row of a trajectory; docs/performance.md,
    "Round 8"); so do :func:`_platform_wrench` and the solve
    (:func:`~stewart.kernels.solve6_lanes`).
    """
    nb = _ID_BLOCK
    n_all = P.shape[0]
    S = np.empty((24, nb))      # per sample: x (3), R (9), v, ω, v̇, ω̇
    R33 = np.empty((3, 3))
    acc = np.empty((6, nb))     # Σ φ and moments, then the right-hand side
    JT = np.empty((6, 6, nb))   # (J⁻¹)ᵀ: leg i's row of J⁻¹ is column i
    regular = np.empty(nb)      # 1.0 while every leg so far was regular
    sol = np.empty((6, nb))
    failed = np.empty(nb)
    work = np.empty((4, nb))
    cons = _leg_constants(masses, grav, fric)
    Ileg = _sum33(inertias[0], inertias[1])
    mp = masses[2]
    for k0 in range(0, n_all, nb):
        n = min(nb, n_all - k0)
        for k in range(n):
            r = k0 + k
            rotation_into(P[r, 3], P[r, 4], P[r, 5], R33)
            for j in range(3):
                S[j, k] = P[r, j]
            for i in range(3):
                for j in range(3):
                    S[3 + 3 * i + j, k] = R33[i, j]
            for j in range(6):
                S[12 + j, k] = tw[r, j]
                S[18 + j, k] = X[r, j]
                acc[j, k] = 0.0
            regular[k] = 1.0
        for i in range(6):
            bi = b[i]
            Fi = F[i]
            pi = p[i]
            springs, spring_k, spring_l = _leg_spring(fric, i)
            for k in range(n):
                (ok, JT[0, i, k], JT[1, i, k], JT[2, i, k], JT[3, i, k], JT[4, i, k],
                 JT[5, i, k], q0, q1, q2, q3, q4, q5) = _leg_wrench(
                    bi, Fi, pi, (S[0, k], S[1, k], S[2, k]),
                    (S[3, k], S[4, k], S[5, k], S[6, k], S[7, k], S[8, k], S[9, k],
                     S[10, k], S[11, k]), (S[12, k], S[13, k], S[14, k]),
                    (S[15, k], S[16, k], S[17, k]), (S[18, k], S[19, k], S[20, k]),
                    (S[21, k], S[22, k], S[23, k]), cons, coms, Ileg, springs, spring_k,
                    spring_l)
                # the sums of a sample with a singular leg are never used
                _add_to_column(acc, k, (q0, q1, q2, q3, q4, q5))
                regular[k] = regular[k] if ok else 0.0
        for k in range(n):
            _add_to_column(acc, k, _platform_wrench(
                (S[3, k], S[4, k], S[5, k], S[6, k], S[7, k], S[8, k], S[9, k], S[10, k],
                 S[11, k]), (S[15, k], S[16, k], S[17, k]), (S[21, k], S[22, k], S[23, k]),
                (S[18, k], S[19, k], S[20, k]), mp, grav, coms, inertias))
        if wr.shape[0]:
            for j in range(6):
                for k in range(n):
                    acc[j, k] -= wr[k0 + k, j]
        solve6_lanes(JT, acc, sol, failed, work, n)
        for k in range(n):
            r = k0 + k
            if regular[k] == 0.0 or failed[k] != 0.0:
                return r
            for i in range(6):
                out[r, i] = sol[i, k]
    return -1

@kernel
def _batch_kernel(mode: int, pos: Array, Rs: Array, tw: Array, X: Array, wr: Array, b: Array,
                  p: Array, F: Array, masses: Array, coms: Array, inertias: Array,
                  grav: Array, fric: Array, out: Array, Ms: Array, Jinvs: Array) -> int:
    """The task-space and forward batch entry points in one kernel (one
    compilation of the Newton–Euler core instead of two; the inverse
    dynamics is :func:`_inverse_kernel`):

    * ``_TASK_SPACE``: out = η, Ms = M, Jinvs = J⁻¹ (X, wr unused);
    * ``_FORWARD``: X = forces, out = M⁻¹ ((J⁻¹)ᵀ F + W − η).

    Returns −1 on success or the first sample that is singular.
    """
    Jinv = np.empty((6, 6))
    M = np.empty((6, 6))
    ws6 = scratch_arrays()
    for k in range(pos.shape[0]):
        if mode == _TASK_SPACE:
            if not _task_space_one(pos[k], Rs[k], tw[k], b, p, F, masses, coms, inertias, grav,
                                   fric, Ms[k], out[k], Jinvs[k], ws6):
                return k
        else:
            if not forward_one_kernel(pos[k], Rs[k], tw[k], X[k], wr[k], b, p, F, masses, coms,
                                      inertias, grav, fric, out[k], M, Jinv, ws6):
                return k
    return -1


@kernel
def _add_rotational_energy(T: float, Rb: Array, inertia: Array, w: Array, Iw: Array) -> float:
    """``T + ½ ωᵀ I_w ω`` [J], with ``I_w = Rb · inertia · Rbᵀ`` (into the work
    array ``Iw``): a body's rotational kinetic energy, term by term onto ``T``."""
    _world_inertia(Rb, inertia, Iw)
    for j in range(3):
        for m in range(3):
            T += 0.5 * w[j] * Iw[j, m] * w[m]
    return T


@kernel
def _energy_kernel(pos: Array, Rs: Array, tw: Array, b: Array, p: Array, F: Array,
                   masses: Array, coms: Array, inertias: Array, grav: Array, fric: Array,
                   out: Array) -> int:
    """Per sample: out[k] = [T, V, P_friction] [J, J, W]."""
    n = np.empty(3)
    u = np.empty(3)
    wl = np.empty(3)
    wld = np.empty(3)
    Rl = np.empty((3, 3))
    q = np.empty(2)
    qd = np.empty(2)
    qdd = np.empty(2)
    sc = np.empty(3)
    rho = np.empty(3)
    vel = np.empty(3)
    Iw = np.empty((3, 3))
    zero3 = np.zeros(3)
    md, mu, mp = masses[0], masses[1], masses[2]
    Cp, Cu, Cs = fric[0], fric[1], fric[2]
    for k in range(pos.shape[0]):
        x = pos[k]
        R = Rs[k]
        v = tw[k, :3]
        w = tw[k, 3:]
        T = 0.0
        V = 0.0
        P = 0.0
        for i in range(6):
            if not _leg_motion(b[i], F[i], p[i], x, R, v, w, zero3, zero3, n, u, wl, wld, Rl,
                               q, qd, qdd, sc, False):
                return k
            length = sc[0]
            # lower part
            rho[0], rho[1], rho[2] = _rotate3(_mat33(Rl), coms[0])
            _cross_into(wl, rho, vel)
            T += 0.5 * md * (vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2)
            for j in range(3):
                V -= md * grav[j] * (b[i, j] + rho[j])
            T = _add_rotational_energy(T, Rl, inertias[0], wl, Iw)
            # upper part
            rho[0], rho[1], rho[2] = _rotate3(_mat33(Rl), coms[1])
            _cross_into(wl, rho, vel)
            for j in range(3):
                vel[j] += u[j]
            T += 0.5 * mu * (vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2)
            for j in range(3):
                V -= mu * grav[j] * (b[i, j] + length * n[j] + rho[j])
            T = _add_rotational_energy(T, Rl, inertias[1], wl, Iw)
            if fric.shape[0] > 3:
                V += 0.5 * fric[3 + i] * (length - fric[9 + i]) ** 2
            # friction (power delivered by it, never positive)
            dw = (wl[0] - w[0]) ** 2 + (wl[1] - w[1]) ** 2 + (wl[2] - w[2]) ** 2
            P -= Cp * sc[1] ** 2 + Cu * (qd[0] ** 2 + qd[1] ** 2) + Cs * dw
        rho[0], rho[1], rho[2] = _rotate3(_mat33(R), coms[2])
        _cross_into(w, rho, vel)
        for j in range(3):
            vel[j] += v[j]
        T += 0.5 * mp * (vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2)
        for j in range(3):
            V -= mp * grav[j] * (x[j] + rho[j])
        T = _add_rotational_energy(T, R, inertias[2], w, Iw)
        out[k, 0] = T
        out[k, 1] = V
        out[k, 2] = P
    return -1


@kernel
def _leg_motion_kernel(pos: Array, Rs: Array, tw: Array, twd: Array, b: Array, p: Array,
                       F: Array, q_out: Array, qd_out: Array, qdd_out: Array, w_out: Array,
                       wd_out: Array, frames: Array, lengths: Array) -> int:
    n = np.empty(3)
    u = np.empty(3)
    for k in range(pos.shape[0]):
        for i in range(6):
            if not _leg_motion(b[i], F[i], p[i], pos[k], Rs[k], tw[k, :3], tw[k, 3:],
                               twd[k, :3], twd[k, 3:], n, u, w_out[k, i], wd_out[k, i],
                               frames[k, i], q_out[k, i], qd_out[k, i], qdd_out[k, i],
                               lengths[k, i], True):
                return k
    return -1


@kernel
def _rotations_kernel(poses: Array, out: Array) -> None:
    for k in range(poses.shape[0]):
        rotation_into(poses[k, 3], poses[k, 4], poses[k, 5], out[k])


# ====================================================================== validation

def _broadcast_states(design: PlatformDesign, named: list[tuple[str, ArrayLike | None, str]]
                      ) -> tuple[list[Array], tuple[int, ...]]:
    """Validate (..., 6) arrays (None → zeros), broadcast them together and
    return flat contiguous (N, 6) copies plus the batch shape."""
    arrays = [None if val is None else np.asarray(val, dtype=np.float64)
              for _, val, _ in named]
    for (name, _, unit), arr in zip(named, arrays, strict=True):
        if arr is not None:
            check_six(arr, name, unit)
    shapes = [arr.shape for arr in arrays if arr is not None]
    try:
        shape = np.broadcast_shapes(*shapes)
    except ValueError as exc:
        listing = ", ".join(f"{name} {arr.shape}" for (name, _, _), arr
                            in zip(named, arrays, strict=True) if arr is not None)
        raise InputError(f"shapes do not broadcast: {listing}") from exc
    flats: list[Array] = []
    batch: tuple[int, ...] = shape[:-1]
    for (name, _, unit), arr in zip(named, arrays, strict=True):
        if arr is None:
            flats.append(np.zeros((int(np.prod(batch, dtype=np.int64)), 6)))
            continue
        # broadcast only what needs it: a read-only broadcast view is copied below
        flat, batch = as_batch(arr if arr.shape == shape else np.broadcast_to(arr, shape),
                               name, unit)
        if not np.all(np.isfinite(flat)):
            raise_non_finite(flat, name, unit)
        # numba types read-only arrays separately: always hand the kernels
        # writable ones so each kernel compiles once
        flats.append(flat if flat.flags.writeable else flat.copy())
    return flats, batch


def _rotations(poses: Array) -> Array:
    out = np.empty((poses.shape[0], 3, 3))
    _rotations_kernel(poses, out)
    return out


def _raise_singular(design: PlatformDesign, poses: Array, k: int, what: str) -> None:
    from .kinematics import inverse_jacobian

    pose = poses[k]
    detail = ""
    try:
        cond = float(np.linalg.cond(inverse_jacobian(design, pose)))
        detail = f"; cond(J⁻¹) = {cond:.3g}"
    except (np.linalg.LinAlgError, ValueError):
        pass
    raise SingularityError(
        f"{what} is singular at sample {k}, pose {np.round(pose, 6).tolist()} [m, rad]"
        f"{detail}: the platform is at a kinematic singularity or a universal joint is at "
        "90 deg from home; keep poses inside the workspace"
    )


#: Placeholder for the matrix outputs of :func:`_batch_kernel` when unused.
_NO_MATRICES = np.zeros((1, 6, 6))
#: The wrench rows of :func:`_inverse_kernel` for no external wrench.
_NO_WRENCH: Array = np.zeros((0, 6))

_KernelArgs = tuple[Array, Array, Array, Array, Array, Array, Array, Array]


def _args(params: DynamicsParameters) -> _KernelArgs:
    return (params.base_joints, params.platform_joints, params.leg_frames, params.masses,
            params.coms, params.inertias, params.gravity, params.friction)


def _solve_states(design: PlatformDesign, mode: int, P: Array, T: Array, X: Array, W: Array,
                  what: str) -> Array:
    """(N, 6) result of :func:`_inverse_kernel` (``_INVERSE``: X = twist_dot,
    forces [N]) or of :func:`_batch_kernel` in mode ``_FORWARD`` (X = forces,
    twist_dot [m/s², rad/s²]) for
    validated flat states; a singular or non-finite sample raises
    :class:`SingularityError` naming ``what``."""
    params = dynamics_parameters(design)
    out = np.empty_like(P)
    if mode == _INVERSE:
        bad = _inverse_kernel(P, T, X, W, *_args(params), out)
    else:
        bad = _batch_kernel(mode, np.ascontiguousarray(P[:, :3]), _rotations(P), T, X, W,
                            *_args(params), out, _NO_MATRICES, _NO_MATRICES)
    if bad >= 0 or not all_finite(out):
        k = bad if bad >= 0 else int(np.argmax(~np.all(np.isfinite(out), axis=1)))
        _raise_singular(design, P, k, what)
    return out


# ====================================================================== public API

def inverse_dynamics(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike,
                     twist_dot: ArrayLike, wrench: ArrayLike | None = None) -> Array:
    """Leg forces [N] that produce a platform motion (paper eqs. 1–7, corrected).

    Solves ``(J⁻¹)ᵀ F = M(pose) twist_dot + η(pose, twist) − W`` with the
    Newton–Euler model of the module docstring (two-part legs with their spin,
    gravity, viscous friction).

    Parameters
    ----------
    design:
        The platform.
    pose:
        ``[x, y, z, roll, pitch, yaw]`` [m, rad], shape (..., 6).
    twist:
        ``[v; ω]`` of the platform origin, base frame [m/s, rad/s], (..., 6).
    twist_dot:
        ``[v̇; ω̇]``, base frame [m/s², rad/s²], (..., 6).
    wrench:
        External wrench on the platform ``[f; m]`` [N, N m], base frame, moment
        about the platform origin, (..., 6); default none.

    Returns
    -------
    forces ``F`` [N], shape (..., 6) (inputs broadcast); positive extends the leg.

    Raises
    ------
    InputError: wrong shape or non-finite input.
    SingularityError: at a kinematic or universal-joint singularity.
    """
    named: list[tuple[str, ArrayLike | None, str]] = [
        ("pose", pose, "[m, rad]"), ("twist", twist, "[m/s, rad/s]"),
        ("twist_dot", twist_dot, "[m/s^2, rad/s^2]")]
    if wrench is not None:
        named.append(("wrench", wrench, "[N, N m]"))
    flats, batch = _broadcast_states(design, named)
    # no wrench: the kernel subtracts nothing (the same bits as zeros)
    P, T, D, W = flats if wrench is not None else (*flats, _NO_WRENCH)
    return _solve_states(design, _INVERSE, P, T, D, W, "the inverse dynamics").reshape(
        batch + (6,))


def trajectory_leg_forces(design: PlatformDesign, poses: ArrayLike, twists: ArrayLike,
                          twist_dots: ArrayLike) -> Array:
    """Leg forces [N] along a trajectory with the full dynamics, no external wrench.

    The ``forces_fn(design, poses, twists, twist_dots)`` callable that the
    force workspace's trajectory envelope takes (``stewart.workspace``): poses
    [m, rad], twists [m/s, rad/s], twist derivatives [m/s², rad/s²], each
    (..., 6); returns (..., 6) [N].
    """
    return inverse_dynamics(design, poses, twists, twist_dots)


@dataclass(frozen=True)
class TaskSpaceDynamics:
    """Task-space dynamics ``M twist_dot + η = (J⁻¹)ᵀ F + W`` at pose(s).

    Attributes
    ----------
    mass_matrix: ``M`` [kg | kg m | kg m²], (..., 6, 6), symmetric positive definite.
    bias: ``η`` (gravity, velocity terms, friction) [N, N m], (..., 6).
    inverse_jacobian: ``J⁻¹`` (eq. 7), (..., 6, 6).
    """

    mass_matrix: Array
    bias: Array
    inverse_jacobian: Array


def task_space_dynamics(design: PlatformDesign, pose: ArrayLike,
                        twist: ArrayLike | None = None) -> TaskSpaceDynamics:
    """``M(pose)``, ``η(pose, twist)`` and ``J⁻¹(pose)`` in one pass (paper eq. 6).

    Convention: ``M twist_dot + η = (J⁻¹)ᵀ F + W`` with twist, twist_dot and the
    external wrench ``W`` of :func:`inverse_dynamics`.  ``twist`` defaults to rest.
    """
    (P, T), batch = _broadcast_states(design, [("pose", pose, "[m, rad]"),
                                              ("twist", twist, "[m/s, rad/s]")])
    params = dynamics_parameters(design)
    n = P.shape[0]
    Ms = np.empty((n, 6, 6))
    etas = np.empty((n, 6))
    Jinvs = np.empty((n, 6, 6))
    bad = _batch_kernel(_TASK_SPACE, np.ascontiguousarray(P[:, :3]), _rotations(P), T, T, T,
                        *_args(params), etas, Ms, Jinvs)
    if bad >= 0:
        _raise_singular(design, P, bad, "the leg kinematics")
    return TaskSpaceDynamics(mass_matrix=Ms.reshape(batch + (6, 6)),
                             bias=etas.reshape(batch + (6,)),
                             inverse_jacobian=Jinvs.reshape(batch + (6, 6)))


def mass_matrix(design: PlatformDesign, pose: ArrayLike) -> Array:
    """Task-space mass matrix ``M(pose)`` of eq. (6), (..., 6, 6).

    Rows/columns follow the twist ``[v; ω]`` (base frame): units [kg] in the
    translational block, [kg m] off-diagonal, [kg m²] rotational.  Symmetric
    positive definite (legs included, the two parts with their spin inertia).
    """
    return task_space_dynamics(design, pose).mass_matrix


def bias(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike,
         wrench: ArrayLike | None = None) -> Array:
    """Bias ``η(pose, twist)`` [N, N m], (..., 6): gravity, Coriolis, centripetal,
    gyroscopic and friction terms, so that ``M twist_dot + η = (J⁻¹)ᵀ F + W``.

    If ``wrench`` is given it is moved to the left side: the result is ``η − W``
    (then ``M twist_dot + (η − W) = (J⁻¹)ᵀ F``).
    """
    eta = task_space_dynamics(design, pose, twist).bias
    if wrench is None:
        return eta
    (W,), _ = _broadcast_states(design, [("wrench", wrench, "[N, N m]")])
    return eta - W.reshape(np.broadcast_shapes(eta.shape, np.shape(wrench)))


def forward_dynamics(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike,
                     forces: ArrayLike, wrench: ArrayLike | None = None) -> Array:
    """Platform acceleration ``twist_dot = M⁻¹ ((J⁻¹)ᵀ F + W − η)`` [m/s², rad/s²].

    Parameters as in :func:`inverse_dynamics`; ``forces`` [N], (..., 6).
    Returns (..., 6), base frame.  The inverse of :func:`inverse_dynamics`.
    """
    (P, T, Fo, W), batch = _broadcast_states(design, [
        ("pose", pose, "[m, rad]"), ("twist", twist, "[m/s, rad/s]"),
        ("forces", forces, "[N]"), ("wrench", wrench, "[N, N m]")])
    return _solve_states(design, _FORWARD, P, T, Fo, W, "the forward dynamics").reshape(
        batch + (6,))


def _energies(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike | None
              ) -> tuple[Array, tuple[int, ...]]:
    (P, T), batch = _broadcast_states(design, [("pose", pose, "[m, rad]"),
                                              ("twist", twist, "[m/s, rad/s]")])
    params = dynamics_parameters(design)
    out = np.empty((P.shape[0], 3))
    bad = _energy_kernel(np.ascontiguousarray(P[:, :3]), _rotations(P), T, *_args(params), out)
    if bad >= 0:
        _raise_singular(design, P, bad, "the leg kinematics")
    return out, batch


def kinetic_energy(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike) -> Array:
    """Kinetic energy ``T`` [J] of platform and legs (spin included), shape (...)."""
    out, batch = _energies(design, pose, twist)
    return out[:, 0].reshape(batch)


def potential_energy(design: PlatformDesign, pose: ArrayLike) -> Array:
    """Potential energy [J], (...): gravity's ``−Σ m gᵀ c`` (COMs ``c`` in {B})
    plus the slide springs' ``Σ ½ k_i (l_i − l_rest,i)²``."""
    out, batch = _energies(design, pose, None)
    return out[:, 1].reshape(batch)


def friction_power(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike) -> Array:
    """Power the friction forces deliver to the system [W], ≤ 0, shape (...).

    ``−Σ_i [Cp l̇_i² + Cu (α̇_i² + β̇_i²) + Cs ‖ω_leg,i − ω_p‖²]``.  Power
    balance: ``Σ F_i l̇_i + fᵀ v + mᵀ ω + friction_power = d/dt (T + V)``.
    """
    out, batch = _energies(design, pose, twist)
    return out[:, 2].reshape(batch)


@dataclass(frozen=True)
class LegMotion:
    """Exact leg kinematics at platform state(s).

    Attributes
    ----------
    angles: universal-joint hinge angles ``(α, β)`` [rad], (..., 6, 2): the leg
        frame is ``design.leg_frames[i] @ Rx(α) @ Ry(β)``.
    rates: ``(α̇, β̇)`` [rad/s], (..., 6, 2).
    accels: ``(α̈, β̈)`` [rad/s²], (..., 6, 2).
    omega: leg angular velocity in {B} [rad/s], (..., 6, 3) (spin ``α̇ sin β`` included).
    omega_dot: leg angular acceleration in {B} [rad/s²], (..., 6, 3).
    frames: leg frames (columns = axes in {B}), (..., 6, 3, 3).
    lengths: ``l``, ``l̇``, ``l̈`` stacked [m, m/s, m/s²], (..., 6, 3).
    """

    angles: Array
    rates: Array
    accels: Array
    omega: Array
    omega_dot: Array
    frames: Array
    lengths: Array


def leg_motion(design: PlatformDesign, pose: ArrayLike, twist: ArrayLike | None = None,
               twist_dot: ArrayLike | None = None) -> LegMotion:
    """Universal-joint angles, rates, accelerations and leg angular motion.

    From the platform state (pose [m, rad], twist [m/s, rad/s], twist_dot
    [m/s², rad/s²], each (..., 6); twist and twist_dot default to zero).
    """
    (P, T, D), batch = _broadcast_states(design, [
        ("pose", pose, "[m, rad]"), ("twist", twist, "[m/s, rad/s]"),
        ("twist_dot", twist_dot, "[m/s^2, rad/s^2]")])
    params = dynamics_parameters(design)
    n = P.shape[0]
    q = np.empty((n, 6, 2))
    qd = np.empty((n, 6, 2))
    qdd = np.empty((n, 6, 2))
    w = np.empty((n, 6, 3))
    wd = np.empty((n, 6, 3))
    frames = np.empty((n, 6, 3, 3))
    lengths = np.empty((n, 6, 3))
    bad = _leg_motion_kernel(np.ascontiguousarray(P[:, :3]), _rotations(P), T, D,
                             params.base_joints, params.platform_joints, params.leg_frames,
                             q, qd, qdd, w, wd, frames, lengths)
    if bad >= 0:
        _raise_singular(design, P, bad, "the leg kinematics")
    return LegMotion(angles=q.reshape(batch + (6, 2)), rates=qd.reshape(batch + (6, 2)),
                     accels=qdd.reshape(batch + (6, 2)), omega=w.reshape(batch + (6, 3)),
                     omega_dot=wd.reshape(batch + (6, 3)),
                     frames=frames.reshape(batch + (6, 3, 3)),
                     lengths=lengths.reshape(batch + (6, 3)))


def universal_joint_state(design: PlatformDesign, pose: ArrayLike,
                          twist: ArrayLike | None = None, twist_dot: ArrayLike | None = None
                          ) -> tuple[Array, Array, Array]:
    """Hinge angles, rates and accelerations of the six universal joints.

    Returns ``(angles, rates, accels)``, each (..., 6, 2): ``[..., i, 0]`` is
    hinge 1 (about the x axis of ``design.leg_frames[i]``, angle α [rad]),
    ``[..., i, 1]`` hinge 2 (about the once-rotated y axis, β [rad]); rates
    [rad/s], accelerations [rad/s²].  The leg frame is ``leg_frames[i] @ Rx(α)
    @ Ry(β)``.  With the slide offsets ``l − design.home_lengths`` [m] (and
    their rates ``l̇``, ``l̈`` from :func:`stewart.kinematics.leg_rates` /
    ``leg_accelerations``) this poses a MuJoCo model at a platform state.
    """
    m = leg_motion(design, pose, twist, twist_dot)
    return m.angles, m.rates, m.accels
