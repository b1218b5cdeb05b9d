"""numba's on-disk cache is dropped when any source of the package changes
(stewart._jit: a kernel's cache does not notice an edit in a kernel it calls)."""

from __future__ import annotations

from pathlib import Path

from stewart import _jit


def _package(tmp_path: Path) -> tuple[Path, Path]:
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__").mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    return pkg, pkg / "__pycache__" / "numba-sources.sha256"


def _cache_files(pkg: Path) -> list[str]:
    for folder in (pkg / "__pycache__", pkg / "sub" / "__pycache__"):
        for name in ("k-1.py311.nbi", "k-1.py311.1.nbc"):
            (folder / name).write_bytes(b"compiled")
    return sorted(p.name for p in pkg.rglob("*.nb?"))


def test_cache_files_go_when_any_source_changes(tmp_path: Path) -> None:
    pkg, stamp = _package(tmp_path)
    _cache_files(pkg)
    assert _jit.refresh_kernel_cache(pkg, stamp)  # no stamp yet: made by unknown sources
    assert list(pkg.rglob("*.nb?")) == []
    assert stamp.read_text() == _jit.sources_fingerprint(pkg)
    kept = _cache_files(pkg)
    assert not _jit.refresh_kernel_cache(pkg, stamp)  # nothing changed: the cache stays
    assert sorted(p.name for p in pkg.rglob("*.nb?")) == kept
    # an edit in another module than the cached kernel's still drops every file
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    assert _jit.refresh_kernel_cache(pkg, stamp)
    assert list(pkg.rglob("*.nb?")) == []
    # a new module counts too
    _cache_files(pkg)
    (pkg / "c.py").write_text("")
    assert _jit.refresh_kernel_cache(pkg, stamp) and list(pkg.rglob("*.nb?")) == []


def test_the_installed_package_stamp_is_current() -> None:
    # importing stewart's kernels refreshed the cache for these very sources
    import stewart.kinematics  # noqa: F401  (imports _jit)

    assert _jit.KERNEL_CACHE_STAMP.read_text() == _jit.sources_fingerprint()
