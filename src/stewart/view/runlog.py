"""A saved run read back: the time series and events of a run folder.

What ``stewart view`` and ``stewart export`` read.  A run folder written by
``stewart run`` or ``stewart teleop`` holds ``timeseries.csv`` (units in the
column names, :meth:`stewart.loop.SimulationResult.columns`) and
``summary.json`` (the summary, ``metadata``, ``events``); one row of a sweep
is a run folder too.  The same columns come from a result in memory
(:meth:`RunLog.from_result`), so a log written during a run and one exported
later from its folder hold the same numbers.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._types import Array
from ..errors import InputError
from ..trajectory import POSE_COLUMNS

if TYPE_CHECKING:
    from ..loop import SimulationResult

__all__ = ["RunLog", "load_run"]

#: A gain column of a controller's state (``leg0_kP_N_per_mm``, ...).
_GAIN_COLUMN = re.compile(r"^leg\d+_k[A-Za-z]+_")


def _leg_block(index: dict[str, int], data: Array, label: str, unit: str,
               source: str) -> Array:
    names = [f"leg{i}_{label}_{unit}" for i in range(6)]
    missing = [n for n in names if n not in index]
    if missing:
        raise InputError(f"{source} has no column {missing[0]} (a run's timeseries.csv "
                         "names every leg's length, rate and forces); give a run folder "
                         "written by stewart run or stewart teleop")
    return data[:, [index[n] for n in names]]


def _pose_block(index: dict[str, int], data: Array, suffix: str, source: str) -> Array:
    names = [f"{c.rsplit('_', 1)[0]}{suffix}_{c.rsplit('_', 1)[1]}" for c in POSE_COLUMNS]
    missing = [n for n in names if n not in index]
    if missing:
        raise InputError(f"{source} has no column {missing[0]}; give a run folder written "
                         "by stewart run or stewart teleop")
    return data[:, [index[n] for n in names]]


@dataclass(frozen=True, kw_only=True, eq=False)
class RunLog:
    """The logged run (SI units; every array has ``len(time)`` rows).

    time [s] (n,); pose, pose_desired [m, rad] (n, 6); leg_lengths,
    leg_lengths_desired, leg_errors [m] (n, 6); leg_rates, leg_rates_desired
    [m/s] (n, 6); forces_commanded, forces_applied [N] (n, 6); gains (n, k)
    with ``gain_labels`` (k,) (k = 0 without an adaptive controller's gains);
    events: the supervisor's events (``SafetyEvent.to_dict()``); metadata: the
    run's configuration facts; source: where it was read from.
    """

    time: Array
    pose: Array
    pose_desired: Array
    leg_lengths: Array
    leg_lengths_desired: Array
    leg_errors: Array
    leg_rates: Array
    leg_rates_desired: Array
    forces_commanded: Array
    forces_applied: Array
    gains: Array
    gain_labels: tuple[str, ...]
    events: tuple[dict[str, Any], ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)
    source: str = "memory"

    @property
    def n(self) -> int:
        """Number of logged ticks."""
        return int(self.time.size)

    @property
    def force_limit_n(self) -> float:
        """The actuator force limit of the run [N] (inf if the metadata lacks it)."""
        return float(self.metadata.get("force_limit_n", math.inf))

    @classmethod
    def from_columns(cls, names: list[str], data: Array, *, events: list[dict[str, Any]],
                     metadata: dict[str, Any], source: str,
                     gain_labels: list[str] | None = None) -> RunLog:
        """From the columns of :meth:`SimulationResult.columns` (or its CSV)."""
        data = np.asarray(data, dtype=np.float64)
        if data.ndim == 1:
            data = data.reshape(1, -1) if data.size else data.reshape(0, len(names))
        if data.shape[1] != len(names):
            raise InputError(f"{source}: {data.shape[1]} values per row but {len(names)} "
                             "column names; the file is damaged (re-run or re-export it)")
        index = {n: k for k, n in enumerate(names)}
        if "t_s" not in index:
            raise InputError(f"{source} has no t_s column; give a run folder written by "
                             "stewart run or stewart teleop")
        labels = [n for n in names if _GAIN_COLUMN.match(n)] if gain_labels is None \
            else list(gain_labels)
        gains = data[:, [index[n] for n in labels]] if labels else np.zeros((data.shape[0], 0))
        return cls(time=data[:, index["t_s"]].copy(),
                   pose=_pose_block(index, data, "", source),
                   pose_desired=_pose_block(index, data, "_desired", source),
                   leg_lengths=_leg_block(index, data, "length", "m", source),
                   leg_lengths_desired=_leg_block(index, data, "length_desired", "m", source),
                   leg_errors=_leg_block(index, data, "error", "m", source),
                   leg_rates=_leg_block(index, data, "rate", "m_s", source),
                   leg_rates_desired=_leg_block(index, data, "rate_desired", "m_s", source),
                   forces_commanded=_leg_block(index, data, "force_commanded", "N", source),
                   forces_applied=_leg_block(index, data, "force_applied", "N", source),
                   gains=gains, gain_labels=tuple(labels), events=tuple(events),
                   metadata=dict(metadata), source=source)

    @classmethod
    def from_result(cls, result: SimulationResult, *,
                    events: list[dict[str, Any]] | None = None) -> RunLog:
        """From a result in memory (``events`` default: the result's own)."""
        names, data = result.columns()
        return cls.from_columns(names, data,
                                events=list(result.events if events is None else events),
                                metadata=result.metadata, source="memory",
                                gain_labels=result.controller_state_labels.get("gains", []))


def load_run(run_dir: str | Path) -> RunLog:
    """Read a run folder (``timeseries.csv`` and ``summary.json``)."""
    folder = Path(run_dir)
    if not folder.is_dir():
        raise InputError(f"{folder} is not a folder; give a run folder (the --out of "
                         "stewart run or stewart teleop)")
    csv_path = folder / "timeseries.csv"
    summary_path = folder / "summary.json"
    for path in (csv_path, summary_path):
        if not path.is_file():
            raise InputError(f"{folder} has no {path.name}, so it is not a complete run "
                             "folder (a teleop session that never started has no time "
                             "series); give the --out of stewart run or stewart teleop")
    try:
        doc = json.loads(summary_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{summary_path} is not valid JSON ({exc}); re-run to rewrite "
                         "it") from exc
    try:
        with csv_path.open(encoding="utf-8") as fh:
            names = fh.readline().strip().split(",")
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{csv_path} cannot be read as numbers ({exc}); re-run to "
                         "rewrite it") from exc
    if data.size == 0:
        data = np.zeros((0, len(names)))
    if not isinstance(doc, dict):
        raise InputError(f"{summary_path} must hold a JSON object, got "
                         f"{type(doc).__name__}")
    # events.json is the supervisor's own list (teleop's summary has the loop's)
    events = doc.get("events") or []
    events_path = folder / "events.json"
    if events_path.is_file():
        try:
            listed = json.loads(events_path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"{events_path} is not valid JSON ({exc}); re-run to "
                             "rewrite it") from exc
        if isinstance(listed, list):
            events = listed
    return RunLog.from_columns(names, data, events=list(events),
                               metadata=dict(doc.get("metadata") or {}), source=str(folder))
