"""The one numba decorator every hot kernel uses (docs/performance.md).

``cache=True`` keeps compiled kernels on disk (``__pycache__``) so a new
process does not pay the compile again; ``error_model="numpy"`` lets a
division by zero give inf/nan (checked by the callers) instead of raising
inside the kernel.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])

_decorator: Callable[[Any], Any] = numba.njit(cache=True, nogil=True, error_model="numpy")


def kernel(func: F) -> F:
    """Compile ``func`` with numba in nopython mode (cached on disk)."""
    compiled: F = _decorator(func)
    return compiled
