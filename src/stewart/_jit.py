"""The one numba decorator every hot kernel uses (docs/performance.md).

``cache=True`` keeps compiled kernels on disk (``__pycache__``) so a new
process does not pay the compile again; ``error_model="numpy"`` lets a
division by zero give inf/nan (checked by the callers) instead of raising
inside the kernel.

numba's cache checks only the file of the kernel it loads: a kernel that
calls kernels of other modules (the compiled ticks call the controller's and
the plant's, most call ``stewart.kernels``) keeps their old code after those
modules change — silently wrong results after an edit or a ``git pull``.  So
the first import of this module fingerprints the package's sources and, when
they changed since the cache was written, removes the package's numba cache
files; every kernel then compiles once more (docs/performance.md,
"numba's on-disk cache").
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numba

_PACKAGE = Path(__file__).resolve().parent
#: The fingerprint of the sources the package's numba cache files were made from.
KERNEL_CACHE_STAMP = _PACKAGE / "__pycache__" / "numba-sources.sha256"


def sources_fingerprint(package: Path = _PACKAGE) -> str:
    """sha256 of every ``.py`` file of ``package`` (relative paths and contents)."""
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def refresh_kernel_cache(package: Path = _PACKAGE, stamp: Path = KERNEL_CACHE_STAMP) -> bool:
    """Remove ``package``'s numba cache files if its sources changed since they
    were made (``stamp`` holds the fingerprint); True if it removed them.
    Where the folder cannot be written (a read-only install) nothing changes."""
    now = sources_fingerprint(package)
    with contextlib.suppress(OSError):
        if stamp.read_text(encoding="ascii") == now:
            return False
    try:
        for folder in package.rglob("__pycache__"):
            # index files first: a process reading meanwhile then misses, never half-loads
            for pattern in ("*.nbi", "*.nbc"):
                for f in folder.glob(pattern):
                    f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        tmp.write_text(now, encoding="ascii")
        tmp.replace(stamp)
    except OSError:
        return False
    return True


refresh_kernel_cache()

F = TypeVar("F", bound=Callable[..., Any])

_decorator: Callable[[Any], Any] = numba.njit(cache=True, nogil=True, error_model="numpy")


_inline_decorator: Callable[[Any], Any] = numba.njit(cache=True, nogil=True,
                                                    error_model="numpy", inline="always")


def kernel(func: F) -> F:
    """Compile ``func`` with numba in nopython mode (cached on disk)."""
    compiled: F = _decorator(func)
    return compiled


def inline_kernel(func: F) -> F:
    """:func:`kernel`, inlined into every kernel that calls it (numba IR
    inlining): for small helpers called per sample with many array arguments,
    whose call costs more than their arithmetic (each array passed is a
    reference count taken and dropped; docs/performance.md, "Supervisor per
    tick, round 4").  The arithmetic is unchanged, so are the results."""
    compiled: F = _inline_decorator(func)
    return compiled
