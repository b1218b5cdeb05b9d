"""Run folders: checked first, written aside, swapped in whole, with a manifest.

A command that writes a run (``stewart run``) writes it through a
:class:`RunFolder`:

* **checked before any work** (:func:`check_output_dir`): a file where the
  folder should be, a parent that is a file, a folder that cannot be written,
  or an existing non-empty folder that is not a stewart run folder (no
  ``manifest.json``) without ``force`` — each is an :class:`OutputError` in
  the first second, not after the simulation;
* **locked**: ``fcntl.flock`` on a sibling ``.<name>.lock`` file, so two runs
  into one folder cannot interleave (the second refuses at once, naming the
  folder);
* **written aside** into a temporary sibling ``.<name>.tmp-<pid>`` and moved
  into place as a whole at the end: ``renameat2(RENAME_EXCHANGE)`` swaps the
  new folder with an old one atomically where the kernel has it (Linux ≥
  3.15); elsewhere the old folder is first renamed to ``.<name>.old-<pid>``
  and the new one renamed into place — a kill between the two steps leaves
  the old folder aside, and the next :class:`RunFolder` on that path puts it
  back (:func:`recover`) before anything else.  An old run folder is replaced
  whole: no stale ``events.json`` from an earlier run survives;
* **described** by ``manifest.json``: the command line, the stewart version,
  the git commit when the package runs from a checkout, the ``status``
  (``complete``, ``interrupted`` or ``failed``) and every file with its size
  and sha256.

A folder is never half written: it is either the previous one or the new
complete one (an interrupted run is saved as such, marked ``interrupted``).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

from .errors import InputError

__all__ = [
    "MANIFEST",
    "OutputError",
    "RunFolder",
    "Status",
    "check_output_dir",
    "check_output_file",
    "recover",
    "git_commit",
    "output_file",
    "lock_file",
]

#: The file that makes a folder a stewart run folder.
MANIFEST = "manifest.json"

Status = Literal["complete", "interrupted", "failed"]


class OutputError(InputError):
    """An output path that cannot be used: named, with what to do."""


def _siblings(final: Path, kind: str) -> list[Path]:
    return sorted(final.parent.glob(f".{final.name}.{kind}-*"))


def recover(final: Path) -> list[str]:
    """Undo what a killed swap or run left next to ``final``; returns what was done.

    An ``.old-*`` sibling with no ``final`` is the previous run moved aside by
    a swap that did not finish: it is moved back.  ``.tmp-*`` siblings are
    unfinished new runs: removed.  Leftover ``.old-*`` next to a ``final`` are
    removed (the swap finished, the clean-up did not).
    """
    done: list[str] = []
    olds = _siblings(final, "old")
    if olds and not final.exists():
        olds[-1].rename(final)
        done.append(f"restored the previous {final} (a swap was interrupted)")
        olds = olds[:-1]
    for old in olds:
        shutil.rmtree(old, ignore_errors=True)
        done.append(f"removed {old}")
    for tmp in _siblings(final, "tmp"):
        owner = tmp.name.rsplit("-", 1)[-1]
        if owner.isdigit() and _alive(int(owner)):
            continue  # another process is writing it
        shutil.rmtree(tmp, ignore_errors=True)
        done.append(f"removed the unfinished {tmp}")
    return done


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def check_output_dir(out: str | Path, *, force: bool = False) -> Path:
    """``out`` as a Path, checked before any work (see the module doc)."""
    final = Path(out)
    if final.exists() and not final.is_dir():
        raise OutputError(f"--out {final} is a file, not a folder; give a folder path")
    parent = final.parent
    probe = parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"{probe} is a file, so the folder {final} cannot be made; "
                          "give another --out")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"no permission to write in {probe}; give another --out")
    if final.is_dir() and any(final.iterdir()) and not (final / MANIFEST).exists() \
            and not force:
        raise OutputError(f"--out {final} exists, is not empty and is not a stewart run "
                          f"folder (no {MANIFEST}); give an empty or new folder, or pass "
                          "--force to replace it")
    return final


def git_commit() -> str | None:
    """The git commit of the checkout the package runs from, or None."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5.0, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    sha = out.stdout.strip()
    return sha if out.returncode == 0 and len(sha) == 40 else None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` atomically (renameat2); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                   ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(a))


class RunFolder:
    """Write one run into ``out`` atomically (see the module doc).

    ``with RunFolder(out, command=sys.argv) as run:`` — write files into
    ``run.path`` (the temporary folder); on leaving the block the manifest is
    written and the folder moved into place.  Set ``run.status`` to
    ``"interrupted"`` (a run stopped by Ctrl-C, saved as it was) or
    ``"failed"`` before leaving to say so.  An exception or a Ctrl-C that
    leaves the block (while files are written) discards the temporary folder:
    the previous one stays (with ``keep_on_error``, an exception instead saves
    what was written, marked ``failed``).  ``extra`` entries are added to the
    manifest.
    """

    def __init__(self, out: str | Path, *, command: list[str] | None = None,
                 force: bool = False, keep_on_error: bool = False) -> None:
        self.final = check_output_dir(out, force=force)
        self.command = list(command if command is not None else sys.argv)
        self.keep_on_error = keep_on_error
        self.status: Status = "complete"
        self.extra: dict[str, Any] = {}
        self.recovered: list[str] = []
        self._lock_fd: int | None = None
        self.path = self.final.parent / f".{self.final.name}.tmp-{os.getpid()}"
        #: test hook: called between the two renames of the fallback swap
        self.between_renames: Any = None

    def __enter__(self) -> RunFolder:
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self._lock_fd = lock_file(
            self.final.parent / f".{self.final.name}.lock",
            f"another stewart run is writing {self.final} now; wait for it to finish or "
            "give another --out")
        self.recovered = recover(self.final)
        if self.path.exists():
            shutil.rmtree(self.path)
        self.path.mkdir()
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            if exc_type is not None:
                # an error or a Ctrl-C while the files were being written: the
                # previous folder stays, the half-written one goes
                if not self.keep_on_error or exc_type is KeyboardInterrupt:
                    shutil.rmtree(self.path, ignore_errors=True)
                    return
                self.status = "failed"
            self._write_manifest()
            self._swap_in()
        finally:
            if self._lock_fd is not None:
                os.close(self._lock_fd)
                self._lock_fd = None

    def _write_manifest(self) -> None:
        from . import __version__

        files = []
        for p in sorted(self.path.rglob("*")):
            if p.is_file():
                files.append({"path": str(p.relative_to(self.path)), "bytes": p.stat().st_size,
                              "sha256": _sha256(p)})
        doc = {"format": "stewart run folder 1", "status": self.status,
               "command": self.command, "stewart_version": __version__,
               "git_commit": git_commit(),
               "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "files": files}
        doc.update(self.extra)
        tmp = self.path / (MANIFEST + ".part")
        tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        tmp.rename(self.path / MANIFEST)

    def _swap_in(self) -> None:
        if not self.final.exists():
            self.path.rename(self.final)
            return
        if _exchange(self.path, self.final):
            shutil.rmtree(self.path, ignore_errors=True)  # now holds the old run
            return
        aside = self.final.parent / f".{self.final.name}.old-{os.getpid()}"
        self.final.rename(aside)
        if self.between_renames is not None:
            self.between_renames()
        self.path.rename(self.final)
        shutil.rmtree(aside, ignore_errors=True)


def lock_file(path: Path, busy: str) -> int:
    """``flock`` ``path`` (created if missing) without waiting; returns the open fd
    (close it to unlock).  Raises :class:`OutputError` with ``busy`` if another
    process holds it."""
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError as exc:
        os.close(fd)
        raise OutputError(busy) from exc
    return fd


def check_output_file(path: str | Path, *, force: bool = False) -> Path:
    """``path`` as a Path, checked before any work: refuse an existing file
    without ``force``, a directory, or a parent that is not a directory."""
    out = Path(path)
    if out.is_dir():
        raise OutputError(f"{out} is a directory; give a file name")
    if out.exists() and not force:
        raise OutputError(f"{out} exists; pass --force to overwrite it")
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{parent} is not a directory, so {out} cannot be written")
    return out


@contextlib.contextmanager
def output_file(path: str | Path, *, force: bool = False) -> Iterator[Path]:
    """Write one file atomically: yields a temporary sibling path, renamed onto
    ``path`` when the block ends without an exception (refuses an existing
    ``path`` without ``force``)."""
    final = check_output_file(path, force=force)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".{final.name}.tmp-{os.getpid()}"
    try:
        yield tmp
        tmp.replace(final)
    finally:
        if tmp.exists():
            tmp.unlink()
