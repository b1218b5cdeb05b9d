"""The paper's adaptive PID law (read correctly, docs/derivations_control.md), the law as printed,
and a robust variant.

All three adapt gains with the same gradient step (:func:`gradient_law_step`,
the discrete form of the paper's eqs. 26–27 ``ȧ = −Γ e Vᵀ`` with the regressor
read as the signal that multiplies the gains in ``u``, docs/derivations_control.md):

``k ← P( k − Δt [γ s ξ + σ (k − k_ref) + γ ν |s| (k − k_ref)] )``

with ``s`` the (filtered) error that drives adaptation, ``ξ`` the regressor,
``σ`` a leakage rate (σ-modification), ``ν`` the e-modification weight, an
optional dead zone on ``s`` and ``P`` the projection onto the set of allowed
gains.  :class:`PaperAdaptivePID` is the bare law (σ = ν = 0, no dead zone, no
projection), exactly docs/derivations_control.md: per leg ``ξ = [e, ė, ∫e]``, ``s = e + ė/λ``,
``u = kᵀ ξ`` computed before the gains are updated.

Units: the paper's numbers (``γ = 0.1``, ``k₀ = −0.3``) behave as published
only in ADAMS's default units (mm, N, s).  Every gain and parameter here is
given in the units named by ``units``: ``"mm"`` (errors in mm, gains in N/mm,
N·s/mm, N/(mm·s)) or ``"si"`` (m, N/m, ...).  Between the two every gain
scales by 10³ and every product ``s ξ`` by 10⁻⁶, so ``γ`` scales by 10⁹:
``in_units("si")`` converts a parameter set exactly (the forces are identical,
tests/test_control_laws.py).

The per-tick arithmetic is one numba kernel per law (docs/plants.md: a naive Python
controller at 1 kHz cost ≈ 95 µs per tick); the kernels are also the pure
functions the unit tests call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike

from .._jit import kernel
from .._types import Array
from ..checks import check_non_negative, check_positive
from ..errors import InputError
from .base import Controller, ControllerParams, LegReference

if TYPE_CHECKING:
    from ..design import PlatformDesign
    from ..plants.base import Measurement

__all__ = [
    "Units",
    "Feedforward",
    "UNIT_SCALE",
    "gradient_law_step",
    "adaptive_pid_law",
    "PaperAdaptivePIDParams",
    "PaperAdaptivePID",
    "PaperAsPrintedParams",
    "PaperAsPrintedAdaptive",
    "RobustAdaptivePIDParams",
    "RobustAdaptivePID",
]

Units = Literal["mm", "si"]
Feedforward = Literal["none", "gravity", "inverse-dynamics"]

#: Length unit per metre for each unit system (errors are multiplied by this).
UNIT_SCALE: dict[str, float] = {"mm": 1e3, "si": 1.0}

#: Gains scale by this from the "mm" to the "si" system (N/mm -> N/m, ...).
_GAIN_FACTOR = 1e3
#: γ scales by this from "mm" to "si": k ×10³ and s·ξ ×10⁻⁶ (docs/derivations_control.md).
_GAMMA_FACTOR = 1e9

_GAIN_NAMES = ("kP", "kD", "kI")


def _gain_units(units: str) -> tuple[str, str, str]:
    u = "mm" if units == "mm" else "m"
    return (f"N_per_{u}", f"N_s_per_{u}", f"N_per_{u}_s")


def _check_units(units: str) -> None:
    if units not in UNIT_SCALE:
        raise InputError(f"units must be 'mm' or 'si', got {units!r}")


def _gain_triple(value: float | tuple[float, ...] | ArrayLike, name: str) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be a finite scalar or [kP, kD, kI], got {value!r}")
    return tuple(float(v) for v in arr)


# ------------------------------------------------------------------ kernels


@kernel
def _gradient_row(k: Array, s: float, xi: Array, k_ref: Array, gamma: float, dt: float,
                  sigma: float, nu: float, dead_zone: float, k_box: Array,
                  k_max: float) -> None:
    """One row of the gradient law, in place (see :func:`gradient_law_step`)."""
    a = abs(s)
    # Continuous dead zone: adaptation sees only the part of |s| above the
    # threshold, so the update does not jump when |s| crosses it.
    if dead_zone > 0.0:
        if a <= dead_zone:
            s_eff = 0.0
        elif s > 0.0:
            s_eff = s - dead_zone
        else:
            s_eff = s + dead_zone
    else:
        s_eff = s
    m = k.shape[0]
    leak = sigma + gamma * nu * a
    sq = 0.0
    for j in range(m):
        kj = k[j] - dt * (gamma * s_eff * xi[j] + leak * (k[j] - k_ref[j]))
        b = k_box[j]
        if kj > b:
            kj = b
        elif kj < -b:
            kj = -b
        k[j] = kj
        sq += kj * kj
    # Radial projection onto the ball |k| <= k_max (after the box, so the
    # result lies in both sets; scaling only shrinks each component).
    if sq > k_max * k_max:
        f = k_max / math.sqrt(sq)
        for j in range(m):
            k[j] *= f


@kernel
def _gradient_kernel(k: Array, s: Array, xi: Array, k_ref: Array, gamma: float, dt: float,
                     sigma: float, nu: float, dead_zone: float, k_box: Array,
                     k_max: float) -> None:
    for i in range(k.shape[0]):
        _gradient_row(k[i], s[i], xi[i], k_ref[i], gamma, dt, sigma, nu, dead_zone, k_box,
                      k_max)


@kernel
def adaptive_pid_kernel(lengths: Array, rates: Array, lengths_d: Array, rates_d: Array,
                         ff: Array, k: Array, integ: Array, k_ref: Array, xi: Array,
                         k_box: Array, par: Array, u: Array) -> bool:
    """One tick of the adaptive PID for all legs; returns False if non-finite.

    ``par = [scale, dt, gamma, lam, integrator_limit, sigma, nu, dead_zone, k_max]``.
    """
    scale, dt, gamma, lam = par[0], par[1], par[2], par[3]
    i_max, sigma, nu, dz, k_max = par[4], par[5], par[6], par[7], par[8]
    finite = True
    for i in range(lengths.shape[0]):
        e = (lengths[i] - lengths_d[i]) * scale
        ed = (rates[i] - rates_d[i]) * scale
        ie = integ[i]
        xi[i, 0] = e
        xi[i, 1] = ed
        xi[i, 2] = ie
        # u = kᵀ ξ with the gains of this tick (update after computing u:
        # docs/derivations_control.md).
        ui = k[i, 0] * e + k[i, 1] * ed + k[i, 2] * ie + ff[i]
        u[i] = ui
        if not math.isfinite(ui):
            finite = False
        s = e + ed / lam
        _gradient_row(k[i], s, xi[i], k_ref[i], gamma, dt, sigma, nu, dz, k_box, k_max)
        # Forward-Euler integral from 0, clamped so it cannot wind up.
        ie = ie + dt * e
        if ie > i_max:
            ie = i_max
        elif ie < -i_max:
            ie = -i_max
        integ[i] = ie
    return finite


@kernel
def _as_printed_kernel(lengths: Array, rates: Array, lengths_d: Array, rates_d: Array,
                       P: Array, V: Array, E: Array, P_ref: Array, k_box: Array,
                       par: Array, u: Array) -> bool:
    """Eqs. (8)–(9) as printed, rows acting on accelerations: ``u = P E``,
    ``P ← P − Δt γ ė Vᵀ``, ``V = [l; l̇]``.  ``par = [scale, dt, gamma]``."""
    scale, dt, gamma = par[0], par[1], par[2]
    n = lengths.shape[0]
    for i in range(n):
        E[i] = (lengths[i] - lengths_d[i]) * scale
        E[n + i] = (rates[i] - rates_d[i]) * scale
        V[i] = lengths[i] * scale
        V[n + i] = rates[i] * scale
    finite = True
    for i in range(n):
        ui = 0.0
        for j in range(2 * n):
            ui += P[i, j] * E[j]
        u[i] = ui
        if not math.isfinite(ui):
            finite = False
    for i in range(n):
        # Row n + i of the printed 2n×2n law: Ṗ_row = −γ E_{n+i} Vᵀ = −γ ė_i Vᵀ.
        _gradient_row(P[i], E[n + i], V, P_ref[i], gamma, dt, 0.0, 0.0, 0.0, k_box, math.inf)
    return finite


# ------------------------------------------------------------------ pure functions


def gradient_law_step(k: ArrayLike, s: ArrayLike, xi: ArrayLike, *, gamma: float, dt: float,
                      sigma: float = 0.0, k_ref: ArrayLike | None = None, nu: float = 0.0,
                      dead_zone: float = 0.0, k_box: ArrayLike | None = None,
                      k_max: float = math.inf) -> Array:
    """One forward-Euler step of the gradient adaptive law (paper eqs. 26–27).

    ``k_i ← P( k_i − Δt [γ s̃_i ξ_i + (σ + γ ν |s_i|) (k_i − k_ref,i)] )``

    Parameters
    ----------
    k: gains, (n, m) (one row per channel); not modified.
    s: adaptation error per channel, (n,).
    xi: regressor per channel, (n, m) (or (m,), shared by all rows).
    gamma: adaptation gain γ > 0 [gain units / (s · s-unit · ξ-unit)].
    dt: time step Δt [s] > 0.
    sigma: σ-modification leakage rate [1/s] ≥ 0 (the textbook ``γσ``): pulls
        ``k`` towards ``k_ref``; for constant ``s ξ = c`` the equilibrium is
        ``k* = k_ref − γ c / σ`` (the same for the discrete step).
    k_ref: leakage target, (n, m) or (m,); default zero.
    nu: e-modification weight ν ≥ 0 (leakage ``γ ν |s|``).
    dead_zone: ``s̃ = sign(s) max(|s| − d, 0)`` [units of s] ≥ 0.
    k_box: per-component bound ``|k_ij| ≤ k_box_j``, (m,); default none.
    k_max: radial projection onto ``‖k_i‖ ≤ k_max`` (after the box).

    Returns
    -------
    The new gains, (n, m).
    """
    K = np.array(k, dtype=np.float64, ndmin=2)
    n, m = K.shape
    S = np.ascontiguousarray(np.broadcast_to(np.asarray(s, dtype=np.float64), (n,)))
    X = np.ascontiguousarray(np.broadcast_to(np.asarray(xi, dtype=np.float64), (n, m)))
    ref = np.zeros((n, m)) if k_ref is None else np.ascontiguousarray(
        np.broadcast_to(np.asarray(k_ref, dtype=np.float64), (n, m)))
    box = np.full(m, np.inf) if k_box is None else np.ascontiguousarray(
        np.broadcast_to(np.asarray(k_box, dtype=np.float64), (m,)))
    check_positive(gamma, "gamma", "gain units")
    check_positive(dt, "dt", "s")
    check_non_negative(sigma, "sigma", "1/s")
    check_non_negative(nu, "nu", "-")
    check_non_negative(dead_zone, "dead_zone", "units of s")
    check_positive(k_max, "k_max", "gain units", allow_inf=True)
    if np.any(box <= 0) or np.any(np.isnan(box)):
        raise InputError(f"k_box must be > 0 per component, got {box.tolist()}")
    _gradient_kernel(K, S, X, ref, float(gamma), float(dt), float(sigma), float(nu),
                     float(dead_zone), box, float(k_max))
    return K


def adaptive_pid_law(k: Array, integrator: Array, lengths: Array, rates: Array,
                     lengths_d: Array, rates_d: Array, *, dt: float, gamma: float,
                     lam: float, units: Units = "mm", integrator_limit: float = math.inf,
                     feedforward: Array | None = None) -> tuple[Array, Array, Array]:
    """The bare adaptive PID of docs/derivations_control.md as a pure function (no state kept).

    Returns ``(u [N], k_new, integrator_new)``; inputs in SI ([m], [m/s]),
    ``k`` (6, 3) and ``integrator`` (6,) in ``units``.  The same kernel as
    :class:`PaperAdaptivePID`.
    """
    _check_units(units)
    K = np.array(k, dtype=np.float64)
    integ = np.array(integrator, dtype=np.float64)
    n = integ.shape[0]
    u = np.empty(n)
    ff = np.zeros(n) if feedforward is None else np.asarray(feedforward, dtype=np.float64)
    par = np.array([UNIT_SCALE[units], dt, gamma, lam, integrator_limit, 0.0, 0.0, 0.0,
                    math.inf])
    adaptive_pid_kernel(np.asarray(lengths, float), np.asarray(rates, float),
                         np.asarray(lengths_d, float), np.asarray(rates_d, float), ff, K,
                         integ, np.zeros_like(K), np.empty_like(K), np.full(3, np.inf), par, u)
    return u, K, integ


# ------------------------------------------------------------------ parameters


@dataclass(frozen=True, kw_only=True)
class PaperAdaptivePIDParams(ControllerParams):
    """The paper-faithful adaptive PID (docs/derivations_control.md); values in ``units``.

    Attributes
    ----------
    gamma: adaptation gain γ (0.1 in mm–N–s; 10⁸ in SI).
    lam: λ [1/s] of the filtered error ``s = e + ė/λ`` (10).
    k0: initial gains ``[kP, kD, kI]`` or one value for all three
        (−0.3 N/mm, N·s/mm, N/(mm·s); −300 in SI).
    units: ``"mm"`` (the paper's ADAMS units) or ``"si"``.
    integrator_limit: clamp on ``|∫e|`` against windup [mm·s or m·s]
        (50 mm·s: enough for the initial kI = −0.3 N/(mm·s) to carry the
        12.7 N static leg load alone (42 mm·s); the default experiment peaks
        at 7.5 mm·s).
    gain_bound: a run whose gains exceed this magnitude counts as diverged
        [gain units]: 50 in mm–N–s (5·10⁴ in SI), ≈ 19× the 2.6 N·s/mm
        sampled-data limit on kD at 1 kHz and ≈ 12× the largest gain of a
        healthy run (docs/derivations_control.md §6).
    """

    name: ClassVar[str] = "paper-adaptive"

    gamma: float = 0.1
    lam: float = 10.0
    k0: tuple[float, ...] | float = -0.3
    units: Units = "mm"
    integrator_limit: float = 50.0
    gain_bound: float = 50.0

    def __post_init__(self) -> None:
        _check_units(self.units)
        check_positive(self.gamma, "gamma", "gain units / (s · s ξ units)")
        check_positive(self.lam, "lam", "1/s")
        object.__setattr__(self, "k0", _gain_triple(self.k0, "k0"))
        check_positive(self.integrator_limit, "integrator_limit",
                       "mm s" if self.units == "mm" else "m s", allow_inf=True)
        check_positive(self.gain_bound, "gain_bound", "gain units", allow_inf=True)

    def _unit_changes(self, units: Units) -> dict[str, Any]:
        """Field values of this law in ``units`` (gains ×10³, γ ×10⁹, lengths ×10⁻³ to SI)."""
        f = _GAIN_FACTOR if units == "si" else 1.0 / _GAIN_FACTOR
        g = _GAMMA_FACTOR if units == "si" else 1.0 / _GAMMA_FACTOR
        length = 1.0 / UNIT_SCALE["mm"] if units == "si" else UNIT_SCALE["mm"]
        return {"units": units, "gamma": self.gamma * g,
                "k0": tuple(v * f for v in _gain_triple(self.k0, "k0")),
                "integrator_limit": self.integrator_limit * length,
                "gain_bound": self.gain_bound * f}

    def in_units(self, units: Units) -> PaperAdaptivePIDParams:
        """The same law expressed in another unit system (identical forces)."""
        _check_units(units)
        if units == self.units:
            return self
        return replace(self, **self._unit_changes(units))

    def build(self, design: PlatformDesign, *, dt: float) -> PaperAdaptivePID:
        return PaperAdaptivePID(self, dt=dt)


@dataclass(frozen=True, kw_only=True)
class RobustAdaptivePIDParams(PaperAdaptivePIDParams):
    """Adaptive PID with bounded gains and optional model feedforward.

    Same structure as :class:`PaperAdaptivePIDParams` plus:

    Attributes
    ----------
    sigma: σ-modification leakage rate [1/s] towards ``k_ref``
        (``k̇ = −γ s ξ − σ (k − k_ref)``; σ here is the textbook ``γσ``).
    k_ref: leakage target ``[kP, kD, kI]`` (default ``k0``) [gain units].
    nu: e-modification weight: leakage rate ``γ ν |s|`` [1/s] towards ``k_ref``; 0 disables.
        ν converts by 10⁻⁶ from mm to SI (so that ``γ ν |s|`` is unchanged).
    dead_zone: no adaptation while ``|s|`` is below this [mm or m]; 0 disables.
    k_max: projection radius on each leg's ``‖k_i‖`` [gain units].
    kd_max: bound on ``|kD|`` [N·s/mm or N·s/m] (2: 23 % below the 1 kHz
        sampled-data limit 2 m_min/Δt ≈ 2.6 N·s/mm, docs/derivations_control.md §6).
    feedforward: ``"none"``, ``"gravity"`` (static leg forces at the desired pose)
        or ``"inverse-dynamics"`` (full inverse dynamics of the desired state).
        With a feedforward, start from ``|kP(0)| ≳ 2 N/mm``: the platform's
        leg-space gravity stiffness is negative (≈ −1.3…−1.8 N/mm), and with
        the error fed forward away the gains no longer grow past it.
    model_design: the design the feedforward model uses (default: the plant's).
    """

    name: ClassVar[str] = "robust-adaptive"

    sigma: float = 0.01
    k_ref: tuple[float, ...] | float | None = None
    nu: float = 0.0
    dead_zone: float = 0.0
    k_max: float = 10.0
    kd_max: float = 2.0
    feedforward: Feedforward = "none"
    model_design: PlatformDesign | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        check_non_negative(self.sigma, "sigma", "1/s")
        if self.k_ref is not None:
            object.__setattr__(self, "k_ref", _gain_triple(self.k_ref, "k_ref"))
        check_non_negative(self.nu, "nu", "-")
        check_non_negative(self.dead_zone, "dead_zone", "mm" if self.units == "mm" else "m")
        check_positive(self.k_max, "k_max", "gain units", allow_inf=True)
        check_positive(self.kd_max, "kd_max", "N s/mm" if self.units == "mm" else "N s/m",
                       allow_inf=True)
        if self.feedforward not in ("none", "gravity", "inverse-dynamics"):
            raise InputError(f"feedforward must be 'none', 'gravity' or 'inverse-dynamics', "
                             f"got {self.feedforward!r}")

    def _unit_changes(self, units: Units) -> dict[str, Any]:
        changes = super()._unit_changes(units)
        f = _GAIN_FACTOR if units == "si" else 1.0 / _GAIN_FACTOR
        length = 1.0 / UNIT_SCALE["mm"] if units == "si" else UNIT_SCALE["mm"]
        g = _GAMMA_FACTOR if units == "si" else 1.0 / _GAMMA_FACTOR
        # The leakage rate σ + γ ν |s| [1/s] multiplies k on both sides of the
        # law, so it must not change: ν scales by 1 / (γ-factor · length-factor).
        if self.k_ref is not None:
            changes["k_ref"] = tuple(v * f for v in _gain_triple(self.k_ref, "k_ref"))
        changes.update(nu=self.nu / (g * length), dead_zone=self.dead_zone * length,
                       k_max=self.k_max * f, kd_max=self.kd_max * f)
        return changes

    def build(self, design: PlatformDesign, *, dt: float) -> RobustAdaptivePID:
        return RobustAdaptivePID(self, design, dt=dt)


@dataclass(frozen=True, kw_only=True)
class PaperAsPrintedParams(ControllerParams):
    """The paper's eqs. (8)–(9) exactly as printed (expected to diverge).

    Attributes
    ----------
    gamma: γ of eq. (9) (0.1, the paper's ``0.1 I``).
    p0: initial value of the diagonal entries of both blocks of ``P`` (−0.3);
        the paper says "all other controller ratios are −0.3".
    units: ``"mm"`` or ``"si"`` (γ ×10⁹ and P ×10³ in SI).
    gain_bound: magnitude of any entry of ``P`` that counts as diverged.
    """

    name: ClassVar[str] = "paper-as-printed"

    gamma: float = 0.1
    p0: float = -0.3
    units: Units = "mm"
    gain_bound: float = 50.0

    def __post_init__(self) -> None:
        _check_units(self.units)
        check_positive(self.gamma, "gamma", "gain units")
        if not math.isfinite(self.p0):
            raise InputError(f"p0 must be finite, got {self.p0}")
        check_positive(self.gain_bound, "gain_bound", "gain units", allow_inf=True)

    def build(self, design: PlatformDesign, *, dt: float) -> PaperAsPrintedAdaptive:
        return PaperAsPrintedAdaptive(self, dt=dt)


# ------------------------------------------------------------------ controllers


class PaperAdaptivePID(Controller):
    """Paper-faithful adaptive PID, per leg (paper eqs. 8–9, 15, 26–27).

    The law as read correctly: docs/derivations_control.md.

    ``e = l − l_d``, ``ė = l̇ − l̇_d``, ``ξ = [e, ė, ∫e]``, ``u = kᵀ ξ``,
    ``s = e + ė/λ``, then ``k ← k − Δt γ s ξ``; ``∫e`` by forward Euler from 0,
    clamped.  No feedforward.  The gains only grow in magnitude (a high-gain
    λ-tracking scheme); they do not identify the plant.
    """

    name: ClassVar[str] = "paper-adaptive"
    adaptive: ClassVar[bool] = True

    def __init__(self, params: PaperAdaptivePIDParams | None = None, *, dt: float) -> None:
        self.params = params if params is not None else PaperAdaptivePIDParams()
        self.dt = check_positive(dt, "dt", "s")
        p = self.params
        self.gain_bound = p.gain_bound
        self._k0 = np.tile(np.asarray(p.k0, dtype=np.float64), (6, 1))
        self._k = self._k0.copy()
        self._integ = np.zeros(6)
        self._xi = np.zeros((6, 3))
        self._u = np.zeros(6)
        self._ff = np.zeros(6)
        self._k_ref = self._leak_target()
        self._k_box = self._box()
        self._par = self._parameters()

    # hooks for the robust subclass
    def _leak_target(self) -> Array:
        return np.zeros((6, 3))

    def _box(self) -> Array:
        return np.full(3, np.inf)

    def _parameters(self) -> Array:
        p = self.params
        return np.array([UNIT_SCALE[p.units], self.dt, p.gamma, p.lam, p.integrator_limit,
                         0.0, 0.0, 0.0, math.inf])

    def _feedforward(self, measurement: Measurement, reference: LegReference) -> Array:
        return self._ff

    def reset(self) -> None:
        self._k[:] = self._k0
        self._integ[:] = 0.0
        self._u[:] = 0.0

    def update(self, t: float, measurement: Measurement, reference: LegReference) -> Array:
        ff = self._feedforward(measurement, reference)
        finite = adaptive_pid_kernel(measurement.leg_lengths, measurement.leg_rates,
                                     reference.lengths, reference.rates, ff, self._k,
                                     self._integ, self._k_ref, self._xi, self._k_box,
                                     self._par, self._u)
        if not finite:
            raise self.non_finite_error(t)
        return self._u

    def non_finite_error(self, t: float) -> InputError:
        """The error of a tick at ``t`` [s] whose force came out non-finite."""
        # The plant refuses non-finite forces anyway; say where they came from.
        return InputError(f"{self.name}: non-finite force at t = {t:.4f} s "
                          f"(gains {self._k.tolist()})")

    def kernel_state(self) -> tuple[Array, ...] | None:
        """For a compiled loop (:mod:`stewart.loop_ticks`): the arguments after
        the measured and desired lengths and rates with which :meth:`update`
        calls :func:`adaptive_pid_kernel` — ``(ff, k, integ, k_ref, xi, k_box,
        par, u)``, arrays it updates in place — or None when the feedforward
        depends on the tick (then only :meth:`update` is right)."""
        if type(self)._feedforward is not PaperAdaptivePID._feedforward and \
                getattr(self.params, "feedforward", "none") != "none":
            return None
        return (self._ff, self._k, self._integ, self._k_ref, self._xi, self._k_box,
                self._par, self._u)

    def state(self) -> dict[str, Array]:
        return {"gains": self._k.copy(), "integrators": self._integ.copy()}

    def state_labels(self) -> dict[str, list[str]]:
        units = _gain_units(self.params.units)
        length = "mm_s" if self.params.units == "mm" else "m_s"
        return {
            "gains": [f"leg{i}_{g}_{u}" for i in range(6) for g, u in zip(_GAIN_NAMES, units,
                                                                              strict=True)],
            "integrators": [f"leg{i}_integral_error_{length}" for i in range(6)],
        }

    def describe(self) -> dict[str, Any]:
        p = self.params
        return {"name": self.name, "gamma": p.gamma, "lam": p.lam,
                "k0": _gain_triple(p.k0, "k0"),
                "units": p.units, "integrator_limit": p.integrator_limit,
                "gain_bound": p.gain_bound}


class RobustAdaptivePID(PaperAdaptivePID):
    """Adaptive PID with σ-/e-modification, dead zone, projection and feedforward.

    ``k̇ = −γ s̃ ξ − (σ + γ ν |s|)(k − k₀)``, then ``|kD| ≤ kd_max`` and
    ``‖k_i‖ ≤ k_max``; ``u = kᵀ ξ + F_ff`` with ``F_ff`` the leg forces of the
    model at the desired state (gravity only, or the full inverse dynamics).
    The leakage keeps the gains bounded under measurement noise and bounded
    disturbances, where the bare law's gains drift without bound (docs/derivations_control.md).
    """

    name: ClassVar[str] = "robust-adaptive"
    params: RobustAdaptivePIDParams

    def __init__(self, params: RobustAdaptivePIDParams | None = None,
                 design: PlatformDesign | None = None, *, dt: float) -> None:
        p = params if params is not None else RobustAdaptivePIDParams()
        if p.feedforward != "none" and design is None and p.model_design is None:
            raise InputError("RobustAdaptivePID with feedforward needs a design "
                             "(pass the plant's design or params.model_design)")
        model = p.model_design if p.model_design is not None else design
        self._model: PlatformDesign = model  # type: ignore[assignment]  # None only if unused
        self._zero6 = np.zeros(6)
        super().__init__(p, dt=dt)
        if p.feedforward != "none":
            # Import here: dynamics is only needed when a model is fed forward.
            from ..dynamics import inverse_dynamics
            self._inverse_dynamics = inverse_dynamics

    def _leak_target(self) -> Array:
        ref = self.params.k_ref
        if ref is None:
            return self._k0.copy()
        return np.tile(np.asarray(_gain_triple(ref, "k_ref"), dtype=np.float64), (6, 1))

    def _box(self) -> Array:
        return np.array([np.inf, self.params.kd_max, np.inf])

    def _parameters(self) -> Array:
        par = super()._parameters()
        p = self.params
        par[5:] = (p.sigma, p.nu, p.dead_zone, p.k_max)
        return par

    def _feedforward(self, measurement: Measurement, reference: LegReference) -> Array:
        mode = self.params.feedforward
        if mode == "none":
            return self._ff
        if mode == "gravity":
            f = self._inverse_dynamics(self._model, reference.pose, self._zero6, self._zero6)
        else:
            f = self._inverse_dynamics(self._model, reference.pose, reference.twist,
                                       reference.twist_dot)
        return np.asarray(f, dtype=np.float64)

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        p = self.params
        d.update(sigma=p.sigma, k_ref=None if p.k_ref is None else _gain_triple(p.k_ref, "k_ref"),
                 nu=p.nu, dead_zone=p.dead_zone, k_max=p.k_max,
                 kd_max=p.kd_max, feedforward=p.feedforward,
                 model_design=None if p.model_design is None else p.model_design.name)
        return d


class PaperAsPrintedAdaptive(Controller):
    """The paper's eqs. (8)–(9) exactly as printed: ``u = P E``, ``Ṗ = −γ E Vᵀ``.

    ``E = V − V_d`` with ``V = [l; l̇]`` (the state, leg space, in ``units``);
    only the six rows of the 12×12 ``P`` that act on accelerations produce
    forces, so ``P`` is 6×12 and row i adapts as ``Ṗ_i = −γ ė_i Vᵀ``.  The
    regressor is the *state* (≈ 360 mm of leg length), not the error, so the
    gains never stop moving: kept to show that the printed law diverges
    (docs/derivations_control.md).
    """

    name: ClassVar[str] = "paper-as-printed"
    adaptive: ClassVar[bool] = True

    def __init__(self, params: PaperAsPrintedParams | None = None, *, dt: float) -> None:
        self.params = params if params is not None else PaperAsPrintedParams()
        self.dt = check_positive(dt, "dt", "s")
        p = self.params
        self.gain_bound = p.gain_bound
        self._P0 = np.zeros((6, 12))
        idx = np.arange(6)
        self._P0[idx, idx] = p.p0
        self._P0[idx, 6 + idx] = p.p0
        self._P = self._P0.copy()
        self._V = np.zeros(12)
        self._E = np.zeros(12)
        self._ref = np.zeros((6, 12))
        self._box = np.full(12, np.inf)
        self._u = np.zeros(6)
        self._par = np.array([UNIT_SCALE[p.units], self.dt, p.gamma])

    def reset(self) -> None:
        self._P[:] = self._P0
        self._u[:] = 0.0

    def update(self, t: float, measurement: Measurement, reference: LegReference) -> Array:
        finite = _as_printed_kernel(measurement.leg_lengths, measurement.leg_rates,
                                    reference.lengths, reference.rates, self._P, self._V,
                                    self._E, self._ref, self._box, self._par, self._u)
        if not finite:
            raise InputError(f"{self.name}: non-finite force at t = {t:.4f} s")
        return self._u

    def state(self) -> dict[str, Array]:
        return {"gains": self._P.copy()}

    def state_labels(self) -> dict[str, list[str]]:
        u = "mm" if self.params.units == "mm" else "m"
        cols = [f"e{j}" for j in range(6)] + [f"edot{j}" for j in range(6)]
        units = [f"N_per_{u}"] * 6 + [f"N_s_per_{u}"] * 6
        return {"gains": [f"leg{i}_P_{c}_{un}" for i in range(6)
                          for c, un in zip(cols, units, strict=True)]}

    def describe(self) -> dict[str, Any]:
        p = self.params
        return {"name": self.name, "gamma": p.gamma, "p0": p.p0, "units": p.units,
                "gain_bound": p.gain_bound}
