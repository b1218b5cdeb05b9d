"""ADXL335 accelerometer model: gravity [g] -> ratiometric volts -> ADC counts.

The ADXL335 is an analog, ratiometric part: its zero-g level and its
sensitivity are proportional to its supply ``Vs``.  Datasheet (Analog Devices,
Rev. B) values at ``Vs = 3 V``, used as the documented defaults here and scaled
ratiometrically to other supplies:

========================  =============================  ======================
quantity                  datasheet (min / typ / max)    model field
========================  =============================  ======================
sensitivity               270 / 300 / 330 mV/g           ``sensitivity_v_per_g``
zero-g bias X, Y          1.35 / 1.50 / 1.65 V           ``offset_v`` (+ Vs/2)
zero-g bias Z             1.20 / 1.50 / 1.80 V           ``offset_v`` (+ Vs/2)
cross-axis sensitivity    ±1 %                           ``cross_axis``
noise density X, Y        150 µg/√Hz                     ``noise_density_g``
noise density Z           300 µg/√Hz                     ``noise_density_g``
========================  =============================  ======================

The common breakouts power it at 3.3 V: 0 g ≈ 1.65 V and ≈ 330 mV/g.  The
measured vector is ``a_meas = (I + diag(scale_error) + cross_axis) a_true``;
``cross_axis`` holds the off-diagonal terms (its diagonal must be zero).

With the Mega's AREF wired to the same 3.3 V rail the ADC reads
``counts = floor(V / V_AREF * 1024)`` and one count is ≈ 9.8 mg whatever the
exact rail voltage (docs/protocol.md).  simavr's ADC instead
computes ``floor(mV * 1023 / AREF_mV)``; :func:`counts_from_volts` models both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .._types import Array
from ..errors import InputError

__all__ = [
    "Adxl335Model",
    "NOMINAL_SUPPLY_V",
    "NOMINAL_SENSITIVITY_V_PER_G_AT_3V",
    "ADC_BITS",
    "gravity_from_tilt",
    "counts_from_volts",
    "volts_from_counts",
    "nominal_counts_per_g",
    "nominal_zero_g_counts",
]

#: Supply of the common 3.3 V breakouts [V].
NOMINAL_SUPPLY_V = 3.3
#: Datasheet typical sensitivity at Vs = 3 V [V/g].
NOMINAL_SENSITIVITY_V_PER_G_AT_3V = 0.300
#: ATmega2560 ADC resolution [bits].
ADC_BITS = 10


def gravity_from_tilt(roll: ArrayLike, pitch: ArrayLike) -> Array:
    """Gravity in the sensor frame [g] for a sensor tilted by roll φ and pitch θ [rad].

    Paper eq. (30): ``G = Rᵀ [0, 0, 1] = [-sin θ, cos θ sin φ, cos θ cos φ]`` for
    ``R = Rz(ψ) Ry(θ) Rx(φ)`` (independent of yaw ψ).  A level, upright sensor
    reads ``[0, 0, +1] g``.  Shape ``broadcast(roll, pitch).shape + (3,)``.
    """
    phi = np.asarray(roll, dtype=np.float64)
    theta = np.asarray(pitch, dtype=np.float64)
    phi, theta = np.broadcast_arrays(phi, theta)
    ct = np.cos(theta)
    return np.stack([-np.sin(theta), ct * np.sin(phi), ct * np.cos(phi)], axis=-1)


def counts_from_volts(volts: ArrayLike, *, aref_v: float = NOMINAL_SUPPLY_V,
                      bits: int = ADC_BITS, converter: Literal["chip", "simavr"] = "chip"
                      ) -> Array:
    """ADC counts (integers as float64) of input voltages [V].

    ``chip``: the ATmega2560 datasheet transfer ``floor(V * 2^bits / V_REF)``
    clipped to ``[0, 2^bits - 1]``.  ``simavr``: simavr 1.6's
    ``floor(mV * (2^bits - 1) / VREF_mV)`` on integer millivolts.
    """
    v = np.asarray(volts, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise InputError("ADC input voltages must be finite")
    if aref_v <= 0:
        raise InputError(f"aref_v {aref_v} V must be > 0")
    top = float(2**bits - 1)
    if converter == "chip":
        c = np.floor(v / aref_v * 2**bits)
    elif converter == "simavr":
        mv = np.clip(np.rint(v * 1000.0), 0.0, None)
        c = np.floor(mv * top / round(aref_v * 1000.0))
    else:
        raise InputError(f"converter {converter!r} must be 'chip' or 'simavr'")
    return np.clip(c, 0.0, top)


def volts_from_counts(counts: ArrayLike, *, aref_v: float = NOMINAL_SUPPLY_V,
                      bits: int = ADC_BITS) -> Array:
    """Mid-step voltage [V] of (possibly averaged) ADC counts (inverse of the chip transfer)."""
    c = np.asarray(counts, dtype=np.float64)
    return (c + 0.5) * aref_v / 2**bits


def nominal_counts_per_g(*, supply_v: float = NOMINAL_SUPPLY_V,
                         aref_v: float = NOMINAL_SUPPLY_V, bits: int = ADC_BITS) -> float:
    """Datasheet-typical sensitivity in ADC counts per g (102.4 for AREF = Vs)."""
    sens = NOMINAL_SENSITIVITY_V_PER_G_AT_3V * supply_v / 3.0
    return sens / aref_v * 2**bits


def nominal_zero_g_counts(*, supply_v: float = NOMINAL_SUPPLY_V,
                          aref_v: float = NOMINAL_SUPPLY_V, bits: int = ADC_BITS) -> float:
    """Datasheet-typical mean reading at 0 g [counts] (511.5 for AREF = Vs).

    The ``- 0.5`` is the mean of the ADC's truncation over noise/oversampling.
    """
    return 0.5 * supply_v / aref_v * 2**bits - 0.5


def _vec3(value: ArrayLike, name: str) -> Array:
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be 3 finite values (X, Y, Z), got {value!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, kw_only=True, eq=False)
class Adxl335Model:
    """One ADXL335 part on a 3.3 V breakout, as seen by the ADC pins.

    Attributes
    ----------
    supply_v:
        Sensor supply ``Vs`` [V]; zero-g level and sensitivity scale with it.
        Datasheet range 1.8–3.6 V.
    sensitivity_v_per_g:
        Nominal sensitivity at 3 V [V/g] (datasheet 0.270 / 0.300 / 0.330).
    offset_v:
        Zero-g bias error per axis [V] at ``supply_v``, added to ``Vs/2``
        (datasheet: up to ±150 mV X/Y, ±300 mV Z at 3 V).  Scalar or (3,).
    scale_error:
        Relative sensitivity error per axis [-] (±0.1 = ±10 %).  Scalar or (3,).
    cross_axis:
        Off-diagonal coupling (3, 3) [-]: row i, column j is the fraction of
        axis j's acceleration that appears on axis i (datasheet ±1 %).
        The diagonal must be zero (use ``scale_error``).
    noise_density_g:
        Output noise density per axis [g/√Hz] (datasheet 150e-6, 150e-6, 300e-6).
    bandwidth_hz:
        Output filter bandwidth [Hz] set by the breakout's capacitors
        (0.1 µF → 50 Hz).  Noise RMS = density · √(1.6 · bandwidth).
    """

    supply_v: float = NOMINAL_SUPPLY_V
    sensitivity_v_per_g: float = NOMINAL_SENSITIVITY_V_PER_G_AT_3V
    offset_v: Array = field(default_factory=lambda: np.zeros(3))
    scale_error: Array = field(default_factory=lambda: np.zeros(3))
    cross_axis: Array = field(default_factory=lambda: np.zeros((3, 3)))
    noise_density_g: Array = field(default_factory=lambda: np.array([150e-6, 150e-6, 300e-6]))
    bandwidth_hz: float = 50.0

    def __post_init__(self) -> None:
        if not (1.8 <= self.supply_v <= 3.6):
            raise InputError(
                f"supply_v {self.supply_v} V is outside the ADXL335's 1.8-3.6 V range"
            )
        if not (0.1 <= self.sensitivity_v_per_g <= 0.6):
            raise InputError(
                f"sensitivity_v_per_g {self.sensitivity_v_per_g} V/g is implausible "
                "(datasheet 0.27-0.33 V/g at 3 V)"
            )
        object.__setattr__(self, "offset_v", _vec3(self.offset_v, "offset_v"))
        object.__setattr__(self, "scale_error", _vec3(self.scale_error, "scale_error"))
        if np.any(np.abs(self.scale_error) >= 0.5):
            raise InputError(f"scale_error {self.scale_error} must be within ±0.5")
        c = np.array(self.cross_axis, dtype=np.float64)
        if c.shape != (3, 3) or not np.all(np.isfinite(c)):
            raise InputError(f"cross_axis must be a finite (3, 3) matrix, got shape {c.shape}")
        if np.any(np.diag(c) != 0.0):
            raise InputError("cross_axis must have a zero diagonal; put gains in scale_error")
        if np.any(np.abs(c) > 0.2):
            raise InputError(f"cross_axis terms {c.max():.3f} exceed ±0.2 (datasheet ±0.01)")
        c.setflags(write=False)
        object.__setattr__(self, "cross_axis", c)
        nd = _vec3(self.noise_density_g, "noise_density_g")
        if np.any(nd < 0):
            raise InputError("noise_density_g must be >= 0")
        object.__setattr__(self, "noise_density_g", nd)
        if not (0.5 <= self.bandwidth_hz <= 1600.0):
            raise InputError(f"bandwidth_hz {self.bandwidth_hz} must be within 0.5-1600 Hz")

    # ---- derived quantities ----
    @property
    def sensitivity_at_supply_v_per_g(self) -> float:
        """Nominal sensitivity at ``supply_v`` [V/g] (ratiometric)."""
        return self.sensitivity_v_per_g * self.supply_v / 3.0

    @property
    def gain_matrix(self) -> Array:
        """``I + diag(scale_error) + cross_axis`` [-], (3, 3)."""
        return np.eye(3) + np.diag(self.scale_error) + self.cross_axis

    @property
    def zero_g_v(self) -> Array:
        """Zero-g output per axis [V], (3,)."""
        return 0.5 * self.supply_v + self.offset_v

    @property
    def noise_rms_g(self) -> Array:
        """Output noise RMS per axis [g], (3,)."""
        return self.noise_density_g * math.sqrt(1.6 * self.bandwidth_hz)

    # ---- the transfer ----
    def volts_from_accel(self, accel_g: ArrayLike, rng: np.random.Generator | None = None
                         ) -> Array:
        """Output voltages [V] for specific force ``accel_g`` [g] in the sensor frame.

        ``accel_g`` (..., 3).  With ``rng`` the datasheet noise is added
        (independent per sample and axis); without it the output is noise-free.
        The outputs saturate at the rails (0 … Vs).
        """
        a = np.asarray(accel_g, dtype=np.float64)
        if a.shape[-1:] != (3,):
            raise InputError(f"accel_g must have shape (..., 3), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InputError("accel_g must be finite")
        meas = np.einsum("ij,...j->...i", self.gain_matrix, a)
        if rng is not None:
            meas = meas + rng.standard_normal(meas.shape) * self.noise_rms_g
        v = self.zero_g_v + self.sensitivity_at_supply_v_per_g * meas
        return np.clip(v, 0.0, self.supply_v)

    def volts_from_tilt(self, roll: ArrayLike, pitch: ArrayLike,
                        rng: np.random.Generator | None = None) -> Array:
        """Output voltages [V] of the static sensor tilted by roll/pitch [rad] (eq. 30)."""
        return self.volts_from_accel(gravity_from_tilt(roll, pitch), rng)

    def expected_counts(self, accel_g: ArrayLike, *, aref_v: float | None = None,
                        bits: int = ADC_BITS) -> Array:
        """Noise-free, unquantised ADC reading [counts] for ``accel_g`` [g] (chip transfer,
        minus the 0.5-count mean truncation of an averaged reading)."""
        ref = self.supply_v if aref_v is None else aref_v
        return self.volts_from_accel(accel_g) / ref * 2**bits - 0.5

    def sample_counts(self, accel_g: ArrayLike, rng: np.random.Generator | None = None, *,
                      oversample: int = 16, adc_noise_counts: float = 0.0,
                      aref_v: float | None = None,
                      converter: Literal["chip", "simavr"] = "chip") -> Array:
        """Averaged ADC counts as one firmware frame reports them [counts].

        For each sample in ``accel_g`` (..., 3) [g], ``oversample`` conversions
        per axis are simulated: sensor noise, ADC transition noise
        ``adc_noise_counts`` (RMS [counts]) and truncation to integers, then
        averaged — the same arithmetic as the firmware, so the result is a
        multiple of 1/oversample.  Returns shape (..., 3).
        """
        if oversample not in (1, 2, 4, 8, 16):
            raise InputError(f"oversample {oversample} must be 1, 2, 4, 8 or 16")
        if adc_noise_counts < 0:
            raise InputError(f"adc_noise_counts {adc_noise_counts} must be >= 0")
        a = np.asarray(accel_g, dtype=np.float64)
        rep = np.repeat(a[..., None, :], oversample, axis=-2)  # (..., N, 3)
        volts = self.volts_from_accel(rep, rng)
        ref = self.supply_v if aref_v is None else aref_v
        if adc_noise_counts > 0:
            if rng is None:
                raise InputError("adc_noise_counts > 0 needs an rng")
            volts = volts + rng.standard_normal(volts.shape) * adc_noise_counts * ref / 2**ADC_BITS
        counts = counts_from_volts(np.clip(volts, 0.0, ref), aref_v=ref, converter=converter)
        return np.asarray(counts.mean(axis=-2))

    @classmethod
    def random_part(cls, rng: np.random.Generator, *, supply_v: float = NOMINAL_SUPPLY_V,
                    offset_spread_v: float = 0.15, scale_spread: float = 0.05,
                    cross_axis_spread: float = 0.01) -> Adxl335Model:
        """A part with errors drawn uniformly within the given spreads.

        ``offset_spread_v`` [V] (Z gets twice it, as in the datasheet),
        ``scale_spread`` [-], ``cross_axis_spread`` [-] for each off-diagonal term.
        """
        offset = rng.uniform(-1, 1, 3) * offset_spread_v * np.array([1.0, 1.0, 2.0])
        scale = rng.uniform(-1, 1, 3) * scale_spread
        cross = rng.uniform(-1, 1, (3, 3)) * cross_axis_spread
        np.fill_diagonal(cross, 0.0)
        return cls(supply_v=supply_v, offset_v=offset, scale_error=scale, cross_axis=cross)
