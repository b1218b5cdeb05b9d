"""Argument checks shared by the whole package: one implementation, one wording.

Each function validates one argument and returns it converted (``float`` or
``int``), or raises :class:`~stewart.errors.InputError`, or the error class
passed as ``error`` (the design uses :class:`~stewart.errors.DesignError`).
The message names the argument, its unit and the offending value, so the
caller passes the name as the user knows it (``"friction.prismatic"``,
``"WorkspaceLimits.max_tilt"``).

A ``bool`` is never a number here: ``True`` where a mass or a gain is
expected is a mistake that ``float()`` would silently turn into 1.0.

The batch helpers (:func:`as_batch`, :func:`check_six`,
:func:`raise_non_finite`) validate the ``(..., 6)`` arrays of poses, twists
and forces (docs/conventions.md) for the kinematics, dynamics and workspace
modules.
"""

from __future__ import annotations

import math
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from ._types import Array
from .errors import InputError, StewartError

__all__ = [
    "check_value_kind",
    "kind_name",
    "check_finite",
    "check_positive",
    "check_non_negative",
    "check_int",
    "check_six",
    "as_batch",
    "raise_non_finite",
]

ErrorType = type[StewartError]


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def _number(value: Any, name: str, unit: str, error: ErrorType) -> float:
    """``float(value)``, refusing bools and what does not convert."""
    if _is_bool(value):
        raise error(f"{name} must be a number [{unit}], got {value!r} (a bool)")
    try:
        return float(value)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be a number [{unit}], got {value!r}") from exc


def check_finite(value: Any, name: str, unit: str, *, error: ErrorType = InputError) -> float:
    """``value`` as a finite float (``unit`` is only for the message, e.g. "m").

    Raises ``error`` (default :class:`~stewart.errors.InputError`):
    "NAME must be a number [UNIT], got VALUE" or "NAME must be finite [UNIT], got X".
    """
    x = _number(value, name, unit, error)
    if not math.isfinite(x):
        raise error(f"{name} must be finite [{unit}], got {x}")
    return x


def check_positive(value: Any, name: str, unit: str, *, allow_inf: bool = False,
                   error: ErrorType = InputError) -> float:
    """``value`` as a float > 0, finite unless ``allow_inf`` (+inf = "no bound").

    Raises ``error``: "NAME must be a positive finite number [UNIT], got VALUE"
    ("a positive number" with ``allow_inf``).
    """
    v = _number(value, name, unit, error)
    if math.isnan(v) or v <= 0.0 or (math.isinf(v) and not allow_inf):
        raise error(f"{name} must be a positive {'number' if allow_inf else 'finite number'}"
                    f" [{unit}], got {value}")
    return v


def check_non_negative(value: Any, name: str, unit: str, *,
                       error: ErrorType = InputError) -> float:
    """``value`` as a finite float >= 0.

    Raises ``error``: "NAME must be finite and >= 0 [UNIT], got VALUE".
    """
    v = _number(value, name, unit, error)
    if not (math.isfinite(v) and v >= 0.0):
        raise error(f"{name} must be finite and >= 0 [{unit}], got {value}")
    return v


def check_int(value: Any, name: str, *, minimum: int = 0, integral_float: bool = False,
              error: ErrorType = InputError) -> int:
    """``value`` as an ``int`` >= ``minimum`` (a Python or numpy integer, not a bool).

    ``integral_float`` also accepts a float with an integral value (``50.0``).
    Raises ``error``: "NAME must be a positive integer, got VALUE" for
    ``minimum=1``, else "NAME must be an integer >= MINIMUM, got VALUE".
    """
    rule = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
    ok = not _is_bool(value) and (
        isinstance(value, (int, np.integer))
        or (integral_float and isinstance(value, (float, np.floating))
            and math.isfinite(value) and int(value) == value))
    if not ok or int(value) < minimum:
        raise error(f"{name} must be {rule}, got {value!r}")
    return int(value)


# ------------------------------------------------------------------ (..., 6) batches

def check_six(arr: Array, name: str, unit: str) -> None:
    """Raise :class:`InputError` unless ``arr`` has shape (..., 6)."""
    if arr.ndim == 0 or arr.shape[-1] != 6:
        raise InputError(f"{name} must have shape (..., 6) {unit}, got shape {arr.shape}")


def as_batch(value: ArrayLike, name: str, unit: str) -> tuple[Array, tuple[int, ...]]:
    """Coerce to contiguous float64 (N, 6) plus the batch shape (no copy if possible).

    Checks the shape (:func:`check_six`), not the finiteness: the compiled
    kernels report non-finite samples themselves (see :func:`raise_non_finite`).
    """
    arr = np.asarray(value, dtype=np.float64)
    check_six(arr, name, unit)
    batch = arr.shape[:-1]
    flat = np.ascontiguousarray(arr.reshape(-1, 6))
    return flat, batch


def raise_non_finite(flat: Array, name: str, unit: str) -> NoReturn:
    """Raise :class:`InputError` naming the first non-finite entry of ``flat`` (N, 6).

    Only call it when ``flat`` does hold a non-finite value.
    """
    bad = np.argwhere(~np.isfinite(flat))
    k, j = (int(v) for v in bad[0])
    raise InputError(
        f"{name} must be finite: sample {k}, component {j} is {flat[k, j]} {unit} "
        f"({len(bad)} non-finite value(s) in all)"
    )


def kind_name(value: Any) -> str:
    """What a parsed (TOML, JSON) value is, for messages: 'a bool', 'a number', ..."""
    if isinstance(value, bool):
        return "a bool"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def check_value_kind(value: Any, kind: Any, where: str, *,
                     error: ErrorType = InputError) -> None:
    """Raise ``error`` unless the parsed file value ``value`` is what ``kind`` says.

    ``kind``: ``"num"`` a number, ``"int"`` an integer, ``"str"`` a string,
    ``("vec", n)`` n numbers, ``("mat", r, c)`` r rows of c numbers, or
    ``(kind_a..., "or", kind_b)`` either.  Bools and strings are never numbers.
    ``where`` names the file and the key path (``"cal.toml: calibration.aref_v"``).
    """
    def number(v: Any, at: str) -> None:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise error(f"{at} must be a number, got {v!r} ({kind_name(v)})")

    if kind[-2:-1] == ("or",):
        try:
            check_value_kind(value, kind[:-2], where, error=error)
        except error:
            check_value_kind(value, kind[-1], where, error=error)
        return
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{where} must be an integer, got {value!r} ({kind_name(value)})")
        return
    if kind == "str":
        if not isinstance(value, str):
            raise error(f"{where} must be a string, got {value!r} ({kind_name(value)})")
    elif kind == "num":
        number(value, where)
    elif kind[0] == "vec":
        if not isinstance(value, list) or len(value) != kind[1]:
            raise error(f"{where} must be a list of {kind[1]} numbers, got {value!r}")
        for k, v in enumerate(value):
            number(v, f"{where}[{k}]")
    else:
        rows, cols = kind[1], kind[2]
        if not isinstance(value, list) or len(value) != rows:
            raise error(f"{where} must be {rows} rows of {cols} numbers, got {value!r}")
        for k, row in enumerate(value):
            check_value_kind(row, ("vec", cols), f"{where}[{k}]", error=error)
