"""Command-line interface: ``stewart <command>`` (also ``python -m stewart``).

A thin layer: it parses, converts units at the edge (mm, degrees, labelled)
and calls the library.  Each command lives in ``stewart.commands.<name>`` and
registers itself with :func:`register`; commands import their heavy
dependencies (MuJoCo, pyserial, matplotlib) only when they run.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import importlib
import os
import sys
from collections.abc import Sequence

from .errors import StewartError
from .interrupts import sigint_outside_compiler

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

#: Command modules, in the order ``stewart --help`` lists them.
COMMAND_MODULES = (
    "run",
    "compare",
    "design",
    "workspace",
    "validate",
    "export_mjcf",
    "import_mjcf",
    "sensor",
    "teleop",
    "sweep",
    "export",
    "view",
)


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with every available command registered, or with
    just the command ``only`` (a module name of :data:`COMMAND_MODULES`): that
    command's arguments, help and errors are the same, and the others' modules
    are not imported (≈ 40 ms of ``stewart run``'s start-up;
    docs/performance.md "Start-up, round 4")."""
    parser = argparse.ArgumentParser(
        prog="stewart",
        description="Design, control and validate a 6-DOF Stewart platform surgical robot.",
        epilog="example:\n  stewart run --out out/run      # the paper's experiment\n"
               "  stewart <command> --help        # help and an example for each command",
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version="stewart 0.1.0")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    registered = 0
    for name in COMMAND_MODULES if only is None else (only,):
        try:
            module = importlib.import_module(f"stewart.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"stewart.commands.{name}":
                continue  # command not built in this version
            raise
        module.register(sub, _Formatter)
        registered += 1
    if only is not None and not registered:
        return build_parser()  # the error then lists the commands there are
    return parser


def _freeze_at_exit() -> None:
    """Have the interpreter's shutdown skip the cyclic garbage collection of
    what a command left (registered by :func:`main`, runs at exit only).

    With numba's type system, MuJoCo and the run's arrays loaded, the
    collections of the interpreter's shutdown took 0.25–0.9 s after ``stewart
    run`` had written everything (docs/performance.md "Start-up, round 4");
    :func:`gc.freeze` moves every object to the generation no collection
    scans.  The other exit handlers have run by then (they run last in, first
    out), and the standard streams are still flushed by the interpreter.
    """
    gc.freeze()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    atexit.unregister(_freeze_at_exit)  # once, however often main runs (tests)
    atexit.register(_freeze_at_exit)
    parser = build_parser(_command_named(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(argv)
    # the command line as given (a run folder's manifest records it)
    args.argv = ["stewart", *(sys.argv[1:] if argv is None else argv)]
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with sigint_outside_compiler():  # Ctrl-C never inside numba's compiler
            return int(args.func(args) or 0)
    except StewartError as exc:
        print(f"stewart {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"stewart {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of our output went away (`stewart ... | head`): not an error
        _detach_stdout()
        return 0
    except Exception as exc:  # noqa: BLE001 - no traceback reaches a user
        log = _write_traceback(args.command)
        print(f"stewart {args.command}: internal error ({type(exc).__name__}: {exc}); "
              f"the traceback is in {log} — please report it with the command you ran",
              file=sys.stderr)
        return 1


def _command_named(argv: Sequence[str]) -> str | None:
    """The module of the command that ``argv`` starts with (``export-mjcf`` ->
    ``export_mjcf``), or None (no command first: an option such as ``--help``,
    a misspelt command): then every command is registered, for the list."""
    if not argv or "_" in argv[0]:
        return None
    name = argv[0].replace("-", "_")
    return name if name in COMMAND_MODULES else None


def _detach_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush does not fail."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _write_traceback(command: str) -> str:
    """Save the current exception's traceback to a log file; returns its path."""
    import tempfile
    import time
    import traceback

    text = (f"stewart {command}: internal error at {time.strftime('%Y-%m-%d %H:%M:%S')}\n"
            f"argv: {sys.argv!r}\n\n{traceback.format_exc()}")
    try:
        fd, path = tempfile.mkstemp(prefix=f"stewart-{command}-", suffix=".log")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        return path
    except OSError:
        sys.stderr.write(text)
        return "(stderr: the log file could not be written)"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
