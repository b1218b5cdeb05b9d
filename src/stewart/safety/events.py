"""What the supervisor records: :class:`SafetyEvent`, the :class:`EventLog` and
its JSON form (docs/safety.md).

Every transition and every fault is recorded once (``.to_dict()`` for plain
JSON); :func:`events_to_json` saves a log; an ``on_event`` callback (e.g.
:func:`print_fault`) prints faults as they happen.
"""

from __future__ import annotations

import enum
import json
import math
import sys
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from .states import FAULT_REASONS, Reason, SafetyState

__all__ = [
    "SafetyEvent",
    "EventLog",
    "json_value",
    "events_to_json",
    "print_fault",
    "event_printer",
]


def json_value(v: Any) -> Any:
    """``v`` as plain JSON (arrays as lists, enums as values, non-finite floats as strings)."""
    if isinstance(v, np.ndarray):
        return [json_value(x) for x in v.tolist()] if v.ndim else json_value(v.item())
    if isinstance(v, np.generic):
        return json_value(v.item())
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v)  # JSON has no NaN/inf
    if isinstance(v, list | tuple):
        return [json_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): json_value(x) for k, x in v.items()}
    if isinstance(v, enum.Enum):
        return v.value
    return v


@dataclass(frozen=True, kw_only=True)
class SafetyEvent:
    """One transition or fault, recorded once.

    Attributes
    ----------
    time: loop time of the event [s].
    from_state, to_state: the states before and after (equal if the event is
        not a transition, e.g. a further fault while already stopping).
    reason: the reason code.
    message: what happened, with the values, the limit and what to do.
    values: the values involved (SI units in the keys), JSON-friendly.
    """

    time: float
    from_state: SafetyState
    to_state: SafetyState
    reason: Reason
    message: str
    values: dict[str, Any] = field(default_factory=dict)

    @property
    def is_transition(self) -> bool:
        """True if the state changed."""
        return self.from_state is not self.to_state

    @property
    def is_fault(self) -> bool:
        """True for the reasons in :data:`~stewart.safety.FAULT_REASONS`."""
        return self.reason in FAULT_REASONS

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (non-finite floats as strings)."""
        return {"time_s": json_value(float(self.time)), "from_state": self.from_state.value,
                "to_state": self.to_state.value, "reason": self.reason.value,
                "message": self.message, "values": json_value(self.values)}

    def __str__(self) -> str:
        arrow = f"{self.from_state.value} -> {self.to_state.value}" if self.is_transition \
            else self.to_state.value
        return f"[safety t={self.time:.4f} s] {arrow} {self.reason.value}: {self.message}"


class EventLog:
    """The events in the order they happened, a counter per reason (and per
    refused tick), and the ``on_event`` callback each new event is given to."""

    __slots__ = ("events", "counters", "on_event")

    def __init__(self, on_event: Callable[[SafetyEvent], Any] | None = None) -> None:
        self.events: list[SafetyEvent] = []
        self.counters: dict[str, int] = {}
        self.on_event = on_event

    def count(self, key: str) -> None:
        """Add one to ``counters[key]``."""
        self.counters[key] = self.counters.get(key, 0) + 1

    def record(self, time: float, from_state: SafetyState, to_state: SafetyState,
               reason: Reason, message: str, values: dict[str, Any] | None) -> SafetyEvent:
        """Append one event, count its reason and pass it to ``on_event``."""
        ev = SafetyEvent(time=time, from_state=from_state, to_state=to_state, reason=reason,
                         message=message, values=dict(values or {}))
        self.events.append(ev)
        self.count(reason.value)
        if self.on_event is not None:
            self.on_event(ev)
        return ev

    def first_fault(self) -> SafetyEvent | None:
        """The first event that is a fault (None if none)."""
        return next((e for e in self.events if e.is_fault), None)

    def to_json(self, path: str | Path) -> Path:
        """Write the log as JSON to ``path``."""
        return events_to_json(self.events, path)


def events_to_json(events: Iterable[SafetyEvent | Mapping[str, Any]],
                   path: str | Path) -> Path:
    """Write events (objects or their ``to_dict()``) as a JSON list to ``path``."""
    out = Path(path)
    items = [e.to_dict() if isinstance(e, SafetyEvent) else dict(e) for e in events]
    out.write_text(json.dumps(items, indent=2) + "\n", encoding="utf-8")
    return out


def print_fault(event: SafetyEvent, file: TextIO | None = None) -> None:
    """Print ``event`` to stderr if it is a fault (the ``on_event`` of the CLI)."""
    if event.is_fault:
        print(str(event), file=file if file is not None else sys.stderr, flush=True)


def event_printer(file: TextIO | None = None, *, only_faults: bool = True
                  ) -> Callable[[SafetyEvent], None]:
    """An ``on_event`` callback printing events (faults only by default) to ``file``."""
    def _print(event: SafetyEvent) -> None:
        if event.is_fault or not only_faults:
            print(str(event), file=file if file is not None else sys.stderr, flush=True)
    return _print
