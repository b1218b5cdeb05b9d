"""Shared type aliases."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeAlias, TypeVar

import numpy as np
from numpy.typing import NDArray

#: A float array (float64 in practice; numpy's stubs often widen it to floating).
Array: TypeAlias = NDArray[np.floating[Any]]

T = TypeVar("T")

_F64 = np.dtype(np.float64)


def is_f64_array(a: object, shape: tuple[int, ...]) -> bool:
    """``a`` is a C-contiguous float64 ndarray of ``shape``: what a compiled
    kernel takes as it is (a fast path checks this, and anything else goes
    the general way, which converts or refuses it)."""
    return type(a) is np.ndarray and a.dtype is _F64 and a.shape == shape \
        and a.flags.c_contiguous


def slot_setters(cls: type) -> tuple[Callable[[object, object], None], ...]:
    """The slot setters of a slotted dataclass's fields, in field order (for
    :func:`new_slotted`)."""
    return tuple(cls.__dict__[f.name].__set__ for f in dataclasses.fields(cls))


def new_slotted(cls: type[T], setters: tuple[Callable[[object, object], None], ...],
                *values: object) -> T:
    """A slotted frozen dataclass ``cls`` with its fields set to ``values`` (in
    field order) through ``setters`` (:func:`slot_setters` of ``cls``), without
    its ``__init__``: the same object as ``cls(*values)``.

    For classes that make one object per control tick: the frozen dataclass's
    ``__init__`` goes through one ``object.__setattr__`` per field (≈ 1.4 µs for
    nine fields here, against ≈ 1.2 µs this way; docs/performance.md, "Live
    teleoperation, round 4").  The caller passes every field: nothing checks."""
    obj = _new_object(cls)
    for set_field, value in zip(setters, values, strict=True):
        set_field(obj, value)
    return obj


_new_object = object.__new__
