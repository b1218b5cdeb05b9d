"""Shared fixtures: the paper design, a general (asymmetric) design, pose comparison,
the HIL toolchain check; the numba cache filled before parallel workers start."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from numpy.typing import ArrayLike

from stewart import PlatformDesign, RigidBody, paper_design
from stewart.rotations import geodesic_angle, matrix_from_euler


def make_general_design() -> PlatformDesign:
    """A non-symmetric design with joints off their planes, off-axis COMs and a
    full (non-diagonal) platform inertia, built around the paper layout so
    that its (tilted, offset) home pose is valid under the default limits."""
    ref = paper_design()
    db = np.array([[0.012, -0.008, 0.010], [-0.006, 0.011, -0.014], [0.009, 0.004, 0.021],
                   [-0.013, -0.007, -0.004], [0.005, 0.013, 0.008], [-0.010, -0.012, -0.018]])
    dp = np.array([[-0.007, 0.009, 0.012], [0.011, -0.004, -0.009], [-0.005, -0.010, 0.004],
                   [0.008, 0.006, -0.015], [-0.012, 0.003, 0.010], [0.006, -0.008, -0.006]])
    inertia = np.array([[0.05, 0.004, -0.002], [0.004, 0.06, 0.003], [-0.002, 0.003, 0.015]])
    return PlatformDesign.from_points(
        ref.base_joints + db, ref.platform_joints + dp,
        lower_leg=RigidBody(mass=0.9, com=[0.006, -0.004, 0.11],
                            inertia=[[0.003, 1e-4, 0.0], [1e-4, 0.003, 0.0], [0.0, 0.0, 0.0003]]),
        upper_leg=RigidBody(mass=0.6, com=[-0.005, 0.007, -0.14],
                            inertia=[0.0021, 0.0020, 0.0002]),
        platform=RigidBody(mass=2.5, com=[0.012, -0.009, 0.018], inertia=inertia),
        home_pose=np.array([0.006, -0.004, 0.31, 0.03, -0.02, 0.05]),
        name="general (asymmetric test design)",
    )


def pytest_configure(config: pytest.Config) -> None:
    """Run as a terminal's foreground job would: with Python's own SIGINT handler.

    A suite started in the background of a non-interactive shell (``cmd &``
    in a script: POSIX has such jobs ignore SIGINT) inherits SIGINT
    *ignored*, and so does every process it starts — Python then installs no
    handler at all, and the Ctrl-C tests (tests/test_interrupts.py, the
    interrupted run of tests/test_run_folders.py) would test an ignored
    Ctrl-C, not ours.  A caught signal is reset to its default across
    ``exec``, so the CLI processes the tests start get the default too.  Runs
    in the controller and in each xdist worker."""
    if threading.current_thread() is threading.main_thread() \
            and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_setupnodes(config: pytest.Config, specs: list[Any]) -> None:
    """Under pytest-xdist (``make pytest``), before any worker starts: compile
    the loop's numba kernels into the on-disk cache once, here.  On a fresh
    clone two workers would otherwise compile the same kernels at once and
    write the same cache index side by side; numba replaces each file
    atomically, but two different signatures compiled at once can leave an
    index entry pointing at the other's data.  Costs a few seconds when the
    cache is warm."""
    import contextlib
    import io
    import tempfile

    from stewart.cli import main

    with tempfile.TemporaryDirectory(prefix="stewart-numba-warm-") as tmp, \
            contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        for k, extra in enumerate((["--plant", "model"], ["--no-supervise"], [])):
            code = main(["run", "--duration", "0.05", "--no-progress", "--out",
                         f"{tmp}/run{k}", *extra])
            if code != 0:
                raise pytest.UsageError(f"the numba warm-up run {extra} exited {code}")


@pytest.fixture(scope="session")
def paper() -> PlatformDesign:
    """The default design (paper Table I with the docs/conventions.md layout)."""
    return paper_design()


@pytest.fixture(scope="session")
def general_design() -> PlatformDesign:
    """A non-symmetric, non-planar design with offset COMs and a valid home pose."""
    return make_general_design()


def _assert_poses_close(actual: ArrayLike, expected: ArrayLike, *, atol_m: float = 1e-9,
                        atol_rad: float = 1e-9) -> None:
    """Positions within ``atol_m`` [m] and orientations within ``atol_rad`` [rad]
    (geodesic angle, so Euler-angle wrap-around does not matter)."""
    a = np.asarray(actual, dtype=float)
    b = np.asarray(expected, dtype=float)
    assert a.shape == b.shape, f"pose shapes differ: {a.shape} vs {b.shape}"
    dpos = np.linalg.norm(a[..., :3] - b[..., :3], axis=-1)
    drot = geodesic_angle(matrix_from_euler(a[..., 3:]), matrix_from_euler(b[..., 3:]))
    worst_p, worst_r = float(np.max(dpos)), float(np.max(drot))
    assert worst_p <= atol_m, f"positions differ by up to {worst_p:.3e} m (atol {atol_m:g} m)"
    assert worst_r <= atol_rad, f"orientations differ by up to {worst_r:.3e} rad " \
                                f"(atol {atol_rad:g} rad)"


@pytest.fixture(scope="session")
def assert_poses_close() -> Callable[..., None]:
    """``assert_poses_close(actual, expected, atol_m=1e-9, atol_rad=1e-9)``."""
    return _assert_poses_close


def _require_debian_packages(missing: list[str], what: str) -> None:
    """A missing package is a failure under CI (``CI=true``, where `make test`
    installs them as root) and a skip naming the packages elsewhere."""
    if missing:
        msg = (f"{what} needs the Debian packages {' '.join(missing)}; run "
               "scripts/install-system-deps.sh as root")
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)


@pytest.fixture(scope="session")
def hil_toolchain() -> None:
    """Require the AVR toolchain and simavr (HIL tests)."""
    from stewart.sensors.hil import HIL_PACKAGES, missing_hil_tools

    _require_debian_packages(missing_hil_tools(),
                             f"the simavr HIL (all: {' '.join(HIL_PACKAGES)})")


@pytest.fixture(scope="session")
def arduino_core(hil_toolchain: None) -> None:
    """Also require the Arduino AVR core (the IDE-build test)."""
    from stewart.sensors.hil import missing_arduino_core

    _require_debian_packages(missing_arduino_core(), "building the sketch as the Arduino IDE")


@pytest.fixture
def spawn() -> Iterator[Callable[..., subprocess.Popen[Any]]]:
    """``spawn(args, **popen_kwargs)`` starts a process that the test's teardown
    reaps: killed if still running (a failed assertion, a timeout) and waited
    for, so no test leaves a process behind (no ``subprocess ... is still
    running`` warning, which the suite turns into an error)."""
    started: list[subprocess.Popen[Any]] = []

    def _spawn(args: list[str], **kwargs: Any) -> subprocess.Popen[Any]:
        proc = subprocess.Popen(args, **kwargs)
        started.append(proc)
        return proc

    yield _spawn
    for proc in started:
        if proc.poll() is None:
            proc.kill()
        try:
            proc.communicate(timeout=30.0)
        except (ValueError, OSError):
            proc.wait(timeout=30.0)
