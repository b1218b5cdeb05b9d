"""The results of a study: a folder of Parquet part files plus what they came from.

A sweep folder ``DIR`` holds

* ``study.toml`` — the study file as it was run (its bytes, unchanged);
* ``sweep.json`` — the study's sha256, the stewart version, the run limit,
  the number of runs (written aside and renamed into place);
* ``parts/part-NNNNNN-<pid>.parquet`` — rows of finished runs, one row per
  run, each part written to a temporary name and renamed into place whole
  (a reader never sees half a part; a killed client loses at most the rows it
  had not flushed, and ``resume`` runs those again);
* ``.lock`` — ``flock``-ed while a client writes, so two clients never
  interleave.

The store is the truth for ``resume``: the runs to do are the indices below
the limit with no row (docs/sweeps.md, "resume").
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import InputError
from .study import Study, StudyError, parse_study

__all__ = ["SweepStore", "read_rows", "METRIC_COLUMNS", "RUN_COLUMNS", "STUDY_FILE", "META_FILE"]

STUDY_FILE = "study.toml"
META_FILE = "sweep.json"
PARTS = "parts"

#: Every summary.json metric a row keeps (SI units, as in summary.json).
METRIC_COLUMNS: tuple[str, ...] = (
    "simulated_s", "leg_rms_error_m", "leg_rms_error_first_2s_m", "leg_rms_error_last_5s_m",
    "leg_max_abs_error_m", "pose_rms_position_error_m", "pose_rms_orientation_error_rad",
    "peak_leg_force_n", "saturated_fraction", "tracking_settling_time_s",
    "parameter_settling_time_s", "gain_norm_initial", "gain_norm_final", "gain_norm_max",
    "gain_abs_max", "kd_abs_max")

#: The run's own columns (besides the factors and the metrics).
RUN_COLUMNS: tuple[str, ...] = ("run_index", "status", "diverged", "diverged_reasons",
                                "first_fault", "error", "plant", "controller", "noise_seed",
                                "joint_seed", "wall_time_s", "worker")

#: Columns that depend on where and how fast a run ran, not on what it computed.
VOLATILE_COLUMNS = ("wall_time_s", "worker")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _write_atomic(path: Path, data: bytes) -> None:
    from ..runs import output_file

    with output_file(path, force=True) as tmp:
        tmp.write_bytes(data)


def _schema(study: Study) -> Any:
    import pyarrow as pa

    fields = [pa.field("run_index", pa.int64())]
    for f in study.factors:
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool)
                      for v in f.levels) if f.is_grid else True
        kind = pa.float64() if numeric else (
            pa.bool_() if f.is_grid and all(isinstance(v, bool) for v in f.levels)
            else pa.string())
        fields.append(pa.field(f.key, kind))
    fields += [pa.field(m, pa.float64()) for m in METRIC_COLUMNS]
    fields += [pa.field("status", pa.string()), pa.field("diverged", pa.bool_()),
               pa.field("diverged_reasons", pa.string()), pa.field("first_fault", pa.string()),
               pa.field("error", pa.string()), pa.field("plant", pa.string()),
               pa.field("controller", pa.string()), pa.field("noise_seed", pa.int64()),
               pa.field("joint_seed", pa.int64()), pa.field("wall_time_s", pa.float64()),
               pa.field("worker", pa.string())]
    return pa.schema(fields)


class SweepStore:
    """One sweep folder (see the module doc)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock_fd: int | None = None

    # ------------------------------------------------------------ creation

    @classmethod
    def create(cls, path: str | Path, study: Study, *, limit: int | None) -> SweepStore:
        """A new sweep folder for ``study`` (refuses a non-empty folder)."""
        from .. import __version__
        from ..runs import OutputError, check_output_dir

        out = Path(path)
        if out.is_dir() and any(out.iterdir()):
            what = "a sweep folder: continue it with `stewart sweep resume " \
                f"{out}`" if (out / META_FILE).exists() else "not empty"
            raise OutputError(f"--out {out} is {what}, or give another --out")
        check_output_dir(out)
        out.mkdir(parents=True, exist_ok=True)
        store = cls(out)
        store.lock()
        (out / PARTS).mkdir(exist_ok=True)
        _write_atomic(out / STUDY_FILE, study.text)
        store.write_meta({"study_sha256": study.sha256, "stewart_version": __version__,
                          "limit": limit, "n_runs": study.n_runs, "name": study.name,
                          "source": study.source})
        return store

    def lock(self) -> None:
        """Take the folder's lock (refuse if another client holds it)."""
        from ..runs import lock_file

        self._lock_fd = lock_file(self.path / ".lock",
                                  f"another stewart sweep client is writing {self.path} now; "
                                  "wait for it or stop it first")

    def unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    # ------------------------------------------------------------ metadata

    def meta(self) -> dict[str, Any]:
        try:
            doc = json.loads((self.path / META_FILE).read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise InputError(f"{self.path} is not a sweep folder (no {META_FILE}); start one "
                             "with `stewart sweep run STUDY.toml --out DIR`") from exc
        except json.JSONDecodeError as exc:
            raise InputError(f"{self.path / META_FILE} is not valid JSON: {exc}") from exc
        if not isinstance(doc, dict):
            raise InputError(f"{self.path / META_FILE} must hold a JSON object")
        return doc

    def write_meta(self, doc: Mapping[str, Any]) -> None:
        _write_atomic(self.path / META_FILE, (json.dumps(doc, indent=2) + "\n").encode())

    def study(self, *, check_version: bool = True) -> Study:
        """The stored study, checked against its hash (and the package version)."""
        from .. import __version__

        meta = self.meta()
        try:
            raw = (self.path / STUDY_FILE).read_bytes()
        except FileNotFoundError as exc:
            raise InputError(f"{self.path} has no {STUDY_FILE}; the sweep folder is "
                             "incomplete") from exc
        if _sha256(raw) != meta.get("study_sha256"):
            raise StudyError(
                f"{self.path / STUDY_FILE} no longer matches the study the results came from "
                f"(sha256 {_sha256(raw)[:12]}…, stored {str(meta.get('study_sha256'))[:12]}…); "
                "put the original back, or start a new sweep with the changed study")
        if check_version and meta.get("stewart_version") != __version__:
            raise InputError(
                f"the results in {self.path} were made by stewart "
                f"{meta.get('stewart_version')}, this is stewart {__version__}; resume with "
                "that version, or start a new sweep")
        return parse_study(raw, source=str(self.path / STUDY_FILE))

    # ------------------------------------------------------------ rows

    def part_files(self) -> list[Path]:
        return sorted((self.path / PARTS).glob("part-*.parquet"))

    def write_part(self, study: Study, rows: Sequence[Mapping[str, Any]]) -> Path | None:
        """Write ``rows`` as one new part file, atomically; returns its path."""
        if not rows:
            return None
        import pyarrow as pa
        import pyarrow.parquet as pq

        schema = _schema(study)
        table = pa.Table.from_pylist([{n: r.get(n) for n in schema.names} for r in rows],
                                     schema=schema)
        parts = self.path / PARTS
        seq = len(self.part_files())
        while True:
            final = parts / f"part-{seq:06d}-{os.getpid()}.parquet"
            if not final.exists():
                break
            seq += 1
        from ..runs import output_file

        with output_file(final) as tmp:
            pq.write_table(table, tmp)
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())  # the rows are on disk before the part is named
        return final

    def done_indices(self) -> set[int]:
        """The run indices that have a row."""
        import pyarrow.parquet as pq

        done: set[int] = set()
        for part in self.part_files():
            col = pq.read_table(part, columns=["run_index"]).column("run_index").to_pylist()
            dup = done.intersection(col)
            if dup:
                raise InputError(f"{part} repeats run(s) {sorted(dup)[:5]} already in the "
                                 "store; the sweep folder was written by two clients")
            done.update(col)
        return done


def read_rows(path: str | Path) -> Any:
    """Every row of a sweep folder as a pyarrow Table, sorted by ``run_index``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    store = SweepStore(path)
    parts = store.part_files()
    if not parts:
        study = store.study(check_version=False)
        return _schema(study).empty_table()
    table = pa.concat_tables([pq.read_table(p) for p in parts])
    return table.sort_by("run_index")
