"""Shared type aliases."""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

#: A float array (float64 in practice; numpy's stubs often widen it to floating).
Array: TypeAlias = NDArray[np.floating[Any]]
