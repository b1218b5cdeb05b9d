"""Ctrl-C never lands inside numba's compiler (stewart.interrupts): a
KeyboardInterrupt raised in llvmlite's C callbacks was swallowed and the
process then died of a segmentation fault."""

from __future__ import annotations

import os
import signal
import time

import pytest
from numba.core.compiler_lock import global_compiler_lock

from stewart.interrupts import sigint_outside_compiler


def _spin(seconds: float) -> None:
    """Run Python bytecode for ``seconds`` (signal handlers run between them)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def test_a_sigint_while_compiling_is_delivered_after_the_compiler_lock() -> None:
    with sigint_outside_compiler() as installed:
        assert installed
        released = None
        with pytest.raises(KeyboardInterrupt):
            with global_compiler_lock:  # as numba holds it while it compiles or loads
                os.kill(os.getpid(), signal.SIGINT)
                _spin(0.2)  # the default handler would raise here, inside the lock
                released = time.monotonic()
            _spin(5.0)  # delivered again once the lock is released
        assert released is not None  # nothing was raised while the lock was held
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_sigint_outside_the_compiler_raises_at_once() -> None:
    with sigint_outside_compiler():
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            _spin(5.0)


def test_a_callers_own_handler_is_left_alone() -> None:
    def mine(signum: int, frame: object) -> None:
        pass

    previous = signal.signal(signal.SIGINT, mine)
    try:
        with sigint_outside_compiler() as installed:
            assert not installed and signal.getsignal(signal.SIGINT) is mine
    finally:
        signal.signal(signal.SIGINT, previous)
