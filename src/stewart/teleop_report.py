"""The reports of a live session (docs/teleop.md, "Output files"): the
``"teleop"`` section of summary.json and sensor.csv.

:meth:`stewart.teleop.TeleopResult.save` writes them; :func:`teleop_report`
builds the section from a closed :class:`~stewart.teleop.TeleopSession`.
"""

from __future__ import annotations

import collections
import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._types import Array
from .safety import Reason, SafetyEvent, SafetyState
from .sensors.live import SampleRow
from .sensors.sources import MOTION_FORMULAS, SensorTruth

if TYPE_CHECKING:
    from .loop import SimulationResult
    from .teleop import TeleopSession

__all__ = ["SENSOR_COLUMNS", "teleop_report", "tracking", "estimate_lag", "write_sensor_csv"]


SENSOR_COLUMNS = ("t_s", "t_arrival_s", "t_ingest_s", "seq", "counts_x", "counts_y",
                  "counts_z", "accel_x_g", "accel_y_g", "accel_z_g", "sensor_roll_rad",
                  "sensor_pitch_rad", "knot_roll_rad", "knot_pitch_rad", "action",
                  "truth_roll_rad", "truth_pitch_rad")


def write_sensor_csv(path: Path, rows: Sequence[SampleRow], truth: SensorTruth | None) -> Path:
    """sensor.csv: one row per trusted sample (:data:`SENSOR_COLUMNS`)."""
    t = np.array([r.t_s for r in rows])
    tilt = truth.tilt(t) if rows and truth is not None else None
    with path.open("w", newline="", encoding="utf-8") as fh:
        fh.write("# stewart teleop sensor log: one row per trusted sample\n"
                 "# t_s: sample time on the loop clock [s] (the knot time); t_arrival_s: when "
                 "its bytes were read; t_ingest_s: the tick that used it\n"
                 "# counts [ADC counts]; accel [g]; sensor_roll/pitch: eqs. 31-32, unfiltered "
                 "[rad]; knot_roll/pitch: what the reference got [rad] (action: accepted, "
                 "rate-limited, clamped, held, gated)\n"
                 "# truth_roll/pitch: the simulated sensor's true tilt [rad] (empty for real "
                 "hardware)\n")
        w = csv.writer(fh)
        w.writerow(SENSOR_COLUMNS)
        for k, r in enumerate(rows):
            tr = ("", "") if tilt is None else (f"{tilt[0][k]:.7f}", f"{tilt[1][k]:.7f}")
            w.writerow([f"{r.t_s:.6f}", f"{r.t_arrival_s:.6f}", f"{r.t_ingest_s:.6f}", r.seq,
                        *(f"{c:.4f}" for c in r.counts), *(f"{a:.5f}" for a in r.accel_g),
                        f"{r.roll_rad:.7f}", f"{r.pitch_rad:.7f}", f"{r.knot_roll_rad:.7f}",
                        f"{r.knot_pitch_rad:.7f}", r.action, *tr])
    return path


def _stats_ms(x: Array) -> dict[str, float | None]:
    if x.size == 0:
        return {"median": None, "p99": None, "max": None, "min": None, "std": None}
    return {"median": float(np.median(x)) * 1e3, "p99": float(np.percentile(x, 99)) * 1e3,
            "max": float(np.max(x)) * 1e3, "min": float(np.min(x)) * 1e3,
            "std": float(np.std(x)) * 1e3}


def estimate_lag(t: Array, actual: Array, t_ref: Array, ref: Array,
                  max_lag_s: float = 0.2) -> tuple[float, float]:
    """Delay [s] ≥ 0 and RMS residual [rad] of ``actual(t) ≈ ref(t − lag)``
    (grid search at 1 ms, refined by a parabola)."""
    lags = np.arange(0.0, max_lag_s + 1e-9, 1e-3)
    rms = np.array([np.sqrt(np.mean((actual - np.interp(t - lag, t_ref, ref)) ** 2))
                    for lag in lags])
    k = int(np.argmin(rms))
    lag = float(lags[k])
    if 0 < k < len(lags) - 1:
        a, b, c = rms[k - 1], rms[k], rms[k + 1]
        den = a - 2 * b + c
        if den > 0:
            lag += 0.5 * (a - c) / den * 1e-3
    res = float(np.sqrt(np.mean((actual - np.interp(t - lag, t_ref, ref)) ** 2)))
    return lag, res


def _realtime_section(session: TeleopSession, result: SimulationResult | None,
                      wall_session_s: float, cpu_s: float) -> dict[str, Any]:
    tele = session.reference
    n = min(tele.ticks, tele.lateness.size)
    late = tele.lateness[:n]
    # the first ticks run while the loop is still catching up with its own start
    steady = late[min(n, 100):]
    delivery = np.array([r.t_ingest_s - r.t_s for r in tele.rows if math.isfinite(r.t_s)])
    return {
        "wall_session_s": wall_session_s,
        "loop_wall_s": None if result is None else result.wall_time_s,
        "simulated_s": None if result is None else result.summary()["simulated_s"],
        "realtime_factor": None if result is None else result.summary()["realtime_factor"],
        "ticks": int(n),
        # CPU of the whole process (loop, reader, printer, an in-process
        # emulator) per tick: the headroom left in the 1 ms period
        "cpu_per_tick_ms": cpu_s / n * 1e3 if n else None,
        # the control thread's own work per tick (the pacing's sleeps
        # excluded), against the control period
        "loop_busy_per_tick_ms": None if result is None or
        result.metadata.get("busy_per_tick_s") is None
        else result.metadata["busy_per_tick_s"] * 1e3,
        "tick_lateness_ms": _stats_ms(late),
        "tick_lateness_after_100_ticks_ms": _stats_ms(steady),
        "max_lateness_limit_ms": session.config.max_lateness_s * 1e3,
        "knot_delivery_delay_ms": _stats_ms(delivery),
        # what the paced loop's thread ran at ("SCHED_FIFO 10", "off",
        # "refused: ..."; stewart.rt_priority)
        "scheduling": None if result is None else result.metadata.get("scheduling"),
    }


def teleop_report(session: TeleopSession, result: SimulationResult | None, *,
                   wall_session_s: float, cpu_s: float) -> dict[str, Any]:
    """The ``"teleop"`` section of summary.json."""
    config, tele, source = session.config, session.reference, session.source
    st = session.link.status
    kinds = collections.Counter(ev.kind for ev in session.link_log.events)
    rep: dict[str, Any] = {
        "source": {"port": config.port, "kind": source.kind, "device": source.device,
                   "sensor_rate_hz": session.stream_rate_hz,
                   "calibration": config.calibration_source if session.plan.calibrated
                   else "nominal (datasheet values)", "reader": config.reader},
        "realtime": _realtime_section(session, result, wall_session_s, cpu_s),
        "sensor": {"samples": len(tele.rows), "gated": tele.gated,
                   "hold_knots": tele.hold_knots,
                   "latency_margin_s": config.latency_margin_s,
                   "discarded_before_start": tele.discarded_before_start,
                   "knots": dict(tele.counts), "frames_lost": st.sequence.lost,
                   "frames_rejected_crc": st.decoder.rejected,
                   "duplicates": st.sequence.duplicates, "silences": st.silences,
                   "reconnects": st.reconnects, "link_events": dict(kinds)},
        "supervisor": session.supervisor.summary(),
        "injections": [str(s) for s in config.injections],
        "operator": [{"t_s": t, "command": c} for t, c in session.operator.log],
        "reengaged_at_s": list(tele.reengagements),
        "anchor_monotonic_s": tele.anchor,
        "engage_time_s": config.engage_time_s,
    }
    truth_offset = source.truth_offset()
    if source.motion is not None:
        rep["truth"] = {"motion": source.motion, "formula": MOTION_FORMULAS[source.motion],
                        "motion_time_minus_loop_time_s":
                            None if tele.anchor is None or truth_offset is None
                            else tele.anchor - truth_offset}
    if result is not None and result.time.size:
        rep["tracking"] = tracking(config.engage_time_s, session.supervisor.events, result,
                                    source.truth(tele.anchor))
    return rep


def tracking(engage_time_s: float, events: Sequence[SafetyEvent], result: SimulationResult,
              truth: SensorTruth | None) -> dict[str, Any]:
    """Actual vs desired roll/pitch, and (simulated sources) desired vs the true tilt,
    over the RUNNING part after the engage ramp."""
    t = result.time
    run_from = engage_time_s + 0.1
    starts = [e.time for e in events if e.reason is Reason.STARTED]
    if starts:
        run_from += float(starts[0])
    stops = [e.time for e in events if e.to_state is not SafetyState.RUNNING
             and e.from_state is SafetyState.RUNNING]
    run_to = float(stops[0]) if stops else float(t[-1])
    sel = (t >= run_from) & (t <= run_to)
    out: dict[str, Any] = {"window_s": [run_from, run_to]}
    if np.count_nonzero(sel) < 10:
        return out
    d = result.pose_desired[sel]
    a = result.pose[sel]
    out["actual_minus_desired_deg"] = {
        "roll_rms": float(np.degrees(np.sqrt(np.mean((a[:, 3] - d[:, 3]) ** 2)))),
        "roll_max": float(np.degrees(np.max(np.abs(a[:, 3] - d[:, 3])))),
        "pitch_rms": float(np.degrees(np.sqrt(np.mean((a[:, 4] - d[:, 4]) ** 2)))),
        "pitch_max": float(np.degrees(np.max(np.abs(a[:, 4] - d[:, 4])))),
    }
    if truth is not None:
        true_roll, true_pitch = truth.tilt(t)
        ts = t[sel]
        lag_r, res_r = estimate_lag(ts, d[:, 3], t, true_roll)
        lag_p, res_p = estimate_lag(ts, d[:, 4], t, true_pitch)
        out["desired_vs_truth"] = {"roll_lag_ms": lag_r * 1e3, "roll_residual_deg":
                                   math.degrees(res_r), "pitch_lag_ms": lag_p * 1e3,
                                   "pitch_residual_deg": math.degrees(res_p)}
    return out
