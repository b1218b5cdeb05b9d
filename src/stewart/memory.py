"""Memory budget: refuse a run or a grid that would not fit, before allocating it.

A request whose arrays would take more than :data:`BUDGET_FRACTION` of the
machine's memory (25 %) is refused up front with the estimate, the budget and
the option to change — never an ``ArrayMemoryError`` half way, nor gigabytes
taken silently from a machine that also runs other work.  The estimates are
upper bounds of what the code allocates (its arrays, the result's copies and
the output files' buffers), stated in each caller.
"""

from __future__ import annotations

import os

from .errors import InputError

__all__ = ["BUDGET_FRACTION", "MemoryBudgetError", "budget_bytes", "check_budget",
           "total_memory_bytes"]

#: The share of the machine's memory one request may take.
BUDGET_FRACTION = 0.25


class MemoryBudgetError(InputError):
    """A request would allocate more than the memory budget."""


def total_memory_bytes() -> int:
    """Physical memory of this machine [bytes] (16 GiB if it cannot be read)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 16 << 30


def budget_bytes() -> int:
    """What one request may allocate [bytes]: :data:`BUDGET_FRACTION` of the memory."""
    return int(BUDGET_FRACTION * total_memory_bytes())


def check_budget(estimate_bytes: float, what: str, change: str) -> None:
    """Raise :class:`MemoryBudgetError` if ``estimate_bytes`` exceeds the budget.

    ``what`` names the request ("a 1e+06 s run at 1000 Hz"); ``change`` says
    which option to change ("a shorter --duration or a larger log_every").
    """
    budget = budget_bytes()
    if estimate_bytes > budget:
        raise MemoryBudgetError(
            f"{what} would need about {estimate_bytes / 2**30:.1f} GiB of memory, more than "
            f"the budget of {budget / 2**30:.1f} GiB ({BUDGET_FRACTION:.0%} of this "
            f"machine's {total_memory_bytes() / 2**30:.1f} GiB); {change}")
