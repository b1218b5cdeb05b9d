"""MuJoCo's step functions, callable from inside a compiled kernel.

A plant step is a bare ``mj_step`` plus a few µs of our own work (force
clip, the platform-joint friction, the divergence checks, the measurement).
Through the Python bindings each of those parts is a separate call, and on
the slower machines of our kind the calls cost more than the work: the
generated plant's step took 2.4× a bare ``mj_step`` there
(docs/performance.md).  Here ``mj_step``, ``mj_step1`` and ``mj_step2`` are
numba intrinsics that call MuJoCo's C functions directly, so a whole plant
step is one compiled call (:mod:`stewart.plants.mjstep`).

How: the ``mujoco`` package's own ``libmujoco`` is made visible to numba's
JIT linker (``llvmlite.binding.load_library_permanently``) and the kernels
call the symbols by name.  Calls by name, not by address, so the kernels stay
in numba's on-disk cache across processes.  The bindings' ``MjModel._address``
and ``MjData._address`` are the C pointers.

Safety (docs/plants.md, "Compiled stepping"):

* the library must be the very one the bindings loaded (checked from the
  process's memory map; a second copy would have its own error handler and
  globals).  If it cannot be confirmed, :data:`AVAILABLE` is False and the
  plants step through the bindings, unchanged;
* a MuJoCo *error* (``mju_error``) inside a compiled call cannot become a
  Python exception: the bindings catch it only around their own calls, and
  MuJoCo's default handler ends the process.  MuJoCo raises errors in a
  step only when its arena (``<size memory>``) overflows, so
  :func:`arena_is_ample` admits a model only if no contact can ever be
  generated and its arena is many times what its largest constraint set
  needs.  Everything MuJoCo reports as a *warning* (instability, a full
  constraint buffer, bad qacc) is still read by the plant's divergence
  checks after every substep, as before.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["AVAILABLE", "UNAVAILABLE_REASON", "address", "arena_is_ample",
           "mj_comPos", "mj_comVel", "mj_kinematics", "mj_step", "mj_step1", "mj_step2"]

try:
    import mujoco
    from llvmlite import binding as _llvm
    from llvmlite import ir as _ir
    from numba import types as _types
    from numba.core import cgutils as _cgutils
    from numba.extending import intrinsic as _intrinsic
except ImportError as _exc:  # pragma: no cover - mujoco missing: the plants say so
    raise ImportError(f"stewart.plants.mjcall needs mujoco and numba: {_exc}") from _exc


def _library_path() -> Path | None:
    """The ``libmujoco`` shipped inside the installed ``mujoco`` package."""
    pkg = Path(mujoco.__file__).parent
    found = sorted(pkg.glob("libmujoco.so*"))
    return found[0] if found else None


def _mapped_copies() -> set[str]:
    """Paths of every ``libmujoco`` mapped into this process (Linux)."""
    with open("/proc/self/maps", encoding="utf-8") as maps:
        return {line.split()[-1] for line in maps if "libmujoco" in line and "/" in line}


def _load() -> str | None:
    """Make the bindings' ``libmujoco`` visible to numba; None if that worked,
    else why not."""
    if not sys.platform.startswith("linux"):
        return f"compiled stepping is only checked on Linux (this is {sys.platform})"
    lib = _library_path()
    if lib is None:
        return f"no libmujoco.so* next to {mujoco.__file__}"
    before = _mapped_copies()
    real = os.path.realpath(lib)
    if {os.path.realpath(p) for p in before} != {real}:
        return (f"the mujoco bindings use {sorted(before)}, not {real}: "
                "cannot be sure to call the same library")
    _llvm.load_library_permanently(str(lib))
    if {os.path.realpath(p) for p in _mapped_copies()} != {real}:  # pragma: no cover
        return "loading libmujoco for numba mapped a second copy"
    return None


UNAVAILABLE_REASON: str | None = _load()
#: True when the compiled plant step can be used in this process.
AVAILABLE: bool = UNAVAILABLE_REASON is None


def address(obj: Any) -> int:
    """The C pointer of a ``mujoco.MjModel`` or ``mujoco.MjData``."""
    return int(obj._address)


def _step_intrinsic(symbol: str) -> Any:
    """A numba intrinsic ``f(model_address, data_address)`` calling ``symbol``."""

    def typer(typingctx: Any, m: Any, d: Any) -> Any:
        sig = _types.void(_types.intp, _types.intp)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            ptr = _ir.IntType(8).as_pointer()
            fnty = _ir.FunctionType(_ir.VoidType(), [ptr, ptr])
            fn = _cgutils.get_or_insert_function(builder.module, fnty, symbol)
            builder.call(fn, [builder.inttoptr(args[0], ptr), builder.inttoptr(args[1], ptr)])
            return context.get_dummy_value()

        return sig, codegen

    typer.__name__ = symbol
    return _intrinsic(typer)


#: ``mj_step(m, d)`` etc. for compiled kernels: arguments are :func:`address` values.
mj_step = _step_intrinsic("mj_step")
mj_step1 = _step_intrinsic("mj_step1")
mj_step2 = _step_intrinsic("mj_step2")
mj_kinematics = _step_intrinsic("mj_kinematics")
mj_comPos = _step_intrinsic("mj_comPos")
mj_comVel = _step_intrinsic("mj_comVel")


def _max_constraint_rows(model: Any) -> int:
    """An upper bound of ``nefc`` for a model that generates no contacts:
    every equality's rows, one per limited joint or tendon, one per dof or
    tendon with friction loss."""
    eq_rows = {int(mujoco.mjtEq.mjEQ_CONNECT): 3, int(mujoco.mjtEq.mjEQ_WELD): 6}
    rows = sum(eq_rows.get(int(t), 1) for t in model.eq_type)
    rows += int(model.jnt_limited.sum()) + int(model.tendon_limited.sum())
    rows += int((model.dof_frictionloss > 0).sum()) + int((model.tendon_frictionloss > 0).sum())
    return rows


def _contacts_impossible(model: Any) -> bool:
    if int(model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_CONTACT):
        return True
    if model.npair or model.nflex:
        return False
    # MuJoCo's filter: two geoms collide if either's contype meets the other's conaffinity;
    # a geom whose contype and conaffinity are both 0 can meet nothing
    return not bool(((model.geom_contype != 0) | (model.geom_conaffinity != 0)).any())


#: How many times the worst case's estimated need the arena must hold.
ARENA_MARGIN = 16


def arena_is_ample(model: Any, data: Any) -> str | None:
    """None if a step of ``model`` cannot run MuJoCo's arena out of memory,
    else the reason it might (then the bindings step it).

    The bound: with no contacts, at most :func:`_max_constraint_rows` rows;
    MuJoCo's dense constraint and solver arrays then need about
    ``8 · (nefc · (2 nv + nefc + 64) + 4 nv²)`` bytes; the arena must hold
    :data:`ARENA_MARGIN` times that (the generated model: 24 rows, 24 dofs,
    about 180 kB against a 14 MB arena; its measured peak is 26 kB)."""
    if not _contacts_impossible(model):
        return "the model can generate contacts (their number, and its memory, is unbounded)"
    nefc, nv = _max_constraint_rows(model), int(model.nv)
    need = 8 * (nefc * (2 * nv + nefc + 64) + 4 * nv * nv)
    if int(data.narena) < ARENA_MARGIN * need:
        return (f"its arena ({int(data.narena)} bytes) is under {ARENA_MARGIN}× the estimated "
                f"need of {nefc} constraint rows and {nv} dofs ({need} bytes)")
    return None
