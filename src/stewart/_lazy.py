"""Lazy re-exports for package ``__init__`` modules (PEP 562).

A package lists *where* each public name lives; the defining module is
imported on first attribute access.  ``import stewart`` then costs almost
nothing, so ``stewart --help`` answers fast and a sensor-emulator child process
does not import numba, SciPy or MuJoCo it never uses (docs/performance.md,
start-up).  ``from stewart import X`` and ``stewart.X`` behave as eager imports.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(package: str, where: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: ``where`` maps each public
    name to the submodule (relative, e.g. ``".design"``) that defines it."""

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        # cache it on the package, so the next access is a plain attribute
        setattr(importlib.import_module(package), name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(where) | set(vars(importlib.import_module(package))))

    return __getattr__, __dir__
