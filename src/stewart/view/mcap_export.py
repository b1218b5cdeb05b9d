"""A run as MCAP with standard ROS 2 messages (docs/logs.md).

Foxglove, Lichtblick, rerun and ``ros2 bag`` read MCAP with ROS 2 message
types; this module writes one from a :class:`~stewart.view.runlog.RunLog`
with the ``mcap`` and ``mcap-ros2-support`` packages (no ROS installation).
The message definitions are the project's ``stewart/ros2_msgs/*.msg`` files
(format facts), embedded with their dependencies as ``ros2 bag`` does.

Channels (:data:`TOPICS`), one message per kept tick on the first five:

* ``/stewart/legs`` — ``sensor_msgs/msg/JointState``: names ``leg0``…``leg5``,
  position = leg length [m], velocity = leg rate [m/s], effort = the force
  the actuator applied [N];
* ``/stewart/legs/desired`` — the same type: desired lengths and rates, and
  the commanded force as effort;
* ``/stewart/pose``, ``/stewart/pose/desired`` — ``geometry_msgs/msg/PoseStamped``
  of the platform frame in ``base`` [m, quaternion];
* ``/tf`` — ``tf2_msgs/msg/TFMessage``: ``base`` → ``platform`` and
  ``base`` → ``platform_desired``;
* ``/rosout`` — ``rcl_interfaces/msg/Log``: one per supervisor event.

Time: every stamp and log time is the run's own clock, ``t`` [s] of the loop
→ ``round(t · 1e9)`` ns after the Unix epoch (so t = 0 shows as
1970-01-01T00:00:00Z, as ROS simulated time does); the metadata record
``stewart`` says so and gives the wall-clock start of the run when known.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._types import Array
from ..errors import InputError
from .runlog import RunLog

if TYPE_CHECKING:
    pass

__all__ = ["TOPICS", "McapWritten", "write_mcap", "message_definition", "quaternions",
           "TIME_EPOCH"]

#: The channels of a run's MCAP file: topic -> ROS 2 message type.
TOPICS: dict[str, str] = {
    "/stewart/legs": "sensor_msgs/msg/JointState",
    "/stewart/legs/desired": "sensor_msgs/msg/JointState",
    "/stewart/pose": "geometry_msgs/msg/PoseStamped",
    "/stewart/pose/desired": "geometry_msgs/msg/PoseStamped",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/rosout": "rcl_interfaces/msg/Log",
}

#: What the stamps count from (written into the file's metadata).
TIME_EPOCH = ("run clock: stamp = t of the control loop [s] as nanoseconds after "
              "1970-01-01T00:00:00Z (t = 0 is the start of the run, as in ROS simulated "
              "time)")

_SEPARATOR = "=" * 80
_BUILTIN = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
            "int32", "uint32", "int64", "uint64", "string", "wstring"}

# rcl_interfaces/msg/Log levels
_INFO, _WARN, _ERROR = 20, 30, 40


def _msg_text(pkg: str, name: str) -> str:
    path = resources.files("stewart") / "ros2_msgs" / pkg / "msg" / f"{name}.msg"
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise InputError(f"no message definition {pkg}/msg/{name} in stewart/ros2_msgs; "
                         "the package is incomplete (reinstall stewart)") from exc


def _dependencies(pkg: str, text: str) -> list[tuple[str, str]]:
    """The (pkg, Type) of every non-builtin field type in ``text``."""
    out: list[tuple[str, str]] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if "=" in line:
            continue  # a constant (TYPE NAME=VALUE); its type is builtin
        base = line.split()[0].split("[", 1)[0]
        if base in _BUILTIN:
            continue
        dep_pkg, _, dep = base.rpartition("/")
        out.append((dep_pkg or pkg, dep))
    return out


def message_definition(datatype: str) -> str:
    """The full definition of ``pkg/msg/Type``: its ``.msg`` text, then each
    dependency once after a ``MSG: pkg/Type`` separator (the form ``ros2 bag``
    writes into MCAP schemas)."""
    pkg, kind, name = datatype.split("/")
    if kind != "msg":
        raise InputError(f"{datatype} is not a message type (pkg/msg/Type)")
    top = _msg_text(pkg, name)
    parts = [top.rstrip("\n")]
    seen: set[tuple[str, str]] = set()
    todo = _dependencies(pkg, top)
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_text(*dep)
        parts.append(f"{_SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text.rstrip(chr(10))}")
        todo.extend(_dependencies(dep[0], text))
    return "\n".join(parts) + "\n"


def quaternions(euler: Array) -> Array:
    """Unit quaternions ``(x, y, z, w)`` of ``R = Rz(ψ) Ry(θ) Rx(φ)`` (docs/conventions.md)
    from ZYX Euler angles [rad] (..., 3), in ROS's component order."""
    e = np.asarray(euler, dtype=np.float64)
    cr, sr = np.cos(e[..., 0] / 2), np.sin(e[..., 0] / 2)
    cp, sp = np.cos(e[..., 1] / 2), np.sin(e[..., 1] / 2)
    cy, sy = np.cos(e[..., 2] / 2), np.sin(e[..., 2] / 2)
    return np.stack([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=-1)


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _ns(t: float) -> int:
    if not math.isfinite(t) or t < 0.0:
        raise InputError(f"time {t} s cannot be an MCAP log time (finite and >= 0 needed); "
                         "the run's time series is damaged")
    return int(round(t * 1e9))


def _event_level(ev: dict[str, Any]) -> int:
    from ..safety.states import FAULT_REASONS

    reason = str(ev.get("reason", ""))
    if ev.get("to_state") in ("SAFE_STOP", "FAULT") or reason in FAULT_REASONS:
        return _ERROR
    if ev.get("to_state") == "HOLD":
        return _WARN
    return _INFO


def _event_text(ev: dict[str, Any]) -> str:
    a, b = ev.get("from_state"), ev.get("to_state")
    arrow = f"{a} -> {b}" if a != b else f"{b}"
    return f"{arrow} {ev.get('reason')}: {ev.get('message')}"


@dataclass(frozen=True)
class McapWritten:
    """What :func:`write_mcap` wrote: the path and the count per topic."""

    path: Path
    counts: dict[str, int]
    rows: int
    every: int


_LEGS = [f"leg{i}" for i in range(6)]


def _xyz(v: Array) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat(q: Array) -> dict[str, float]:
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def _pose_msg(ns: int, pose: Array, quat: Array) -> dict[str, Any]:
    return {"header": {"stamp": _stamp(ns), "frame_id": "base"},
            "pose": {"position": _xyz(pose), "orientation": _quat(quat)}}


def _transform(ns: int, child: str, pose: Array, quat: Array) -> dict[str, Any]:
    return {"header": {"stamp": _stamp(ns), "frame_id": "base"}, "child_frame_id": child,
            "transform": {"translation": _xyz(pose), "rotation": _quat(quat)}}


def _joint_msg(ns: int, pos: Array, vel: Array, eff: Array) -> dict[str, Any]:
    return {"header": {"stamp": _stamp(ns), "frame_id": "base"}, "name": _LEGS,
            "position": [float(v) for v in pos], "velocity": [float(v) for v in vel],
            "effort": [float(v) for v in eff]}


def _log_msg(ns: int, ev: dict[str, Any]) -> dict[str, Any]:
    return {"stamp": _stamp(ns), "level": _event_level(ev), "name": "stewart.safety",
            "msg": _event_text(ev), "file": "", "function": "", "line": 0}


def _event_times(events: tuple[dict[str, Any], ...]) -> Iterator[tuple[int, dict[str, Any]]]:
    for ev in events:
        try:
            t = float(ev.get("time_s", 0.0))
        except (TypeError, ValueError):
            t = 0.0
        yield (_ns(t) if math.isfinite(t) and t >= 0 else 0), ev


def write_mcap(log: RunLog, path: str | Path, *, every: int = 1,
               metadata: dict[str, str] | None = None) -> McapWritten:
    """Write ``log`` as MCAP to ``path`` (written as it is: go through
    :func:`stewart.runs.output_file` for a checked, atomic file).

    ``every``: keep every n-th logged tick (the first always; events all).
    """
    from mcap_ros2.writer import Writer

    if isinstance(every, bool) or int(every) < 1:
        raise InputError(f"--mcap-every must be an integer >= 1, got {every!r}")
    every = int(every)
    rows = np.arange(0, log.n, every)
    counts = dict.fromkeys(TOPICS, 0)
    q = quaternions(log.pose[rows, 3:])
    qd = quaternions(log.pose_desired[rows, 3:])
    events = sorted(_event_times(log.events), key=lambda x: x[0])
    info = {"time_epoch": TIME_EPOCH, "source": log.source, "rows_every": str(every),
            "controller": str(log.metadata.get("controller", "")),
            "plant": str(log.metadata.get("plant", "")),
            "design": str(log.metadata.get("design", "")),
            "frames": "base: the base frame {B}; platform: {P}; platform_desired: the "
                      "reference pose (docs/conventions.md)"}
    info.update(metadata or {})
    with open(path, "wb") as fh:
        writer = Writer(fh)
        schemas = {topic: writer.register_msgdef(kind, message_definition(kind))
                   for topic, kind in TOPICS.items()}

        def put(topic: str, msg: dict[str, Any], ns: int) -> None:
            writer.write_message(topic, schemas[topic], msg, log_time=ns, publish_time=ns,
                                 sequence=counts[topic])
            counts[topic] += 1

        k_ev = 0
        for j, row in enumerate(rows):
            ns = _ns(float(log.time[row]))
            while k_ev < len(events) and events[k_ev][0] <= ns:
                put("/rosout", _log_msg(*events[k_ev]), events[k_ev][0])
                k_ev += 1
            put("/stewart/legs", _joint_msg(ns, log.leg_lengths[row], log.leg_rates[row],
                                            log.forces_applied[row]), ns)
            put("/stewart/legs/desired",
                _joint_msg(ns, log.leg_lengths_desired[row], log.leg_rates_desired[row],
                           log.forces_commanded[row]), ns)
            put("/stewart/pose", _pose_msg(ns, log.pose[row], q[j]), ns)
            put("/stewart/pose/desired", _pose_msg(ns, log.pose_desired[row], qd[j]), ns)
            put("/tf", {"transforms": [
                _transform(ns, "platform", log.pose[row], q[j]),
                _transform(ns, "platform_desired", log.pose_desired[row], qd[j])]}, ns)
        for ns, ev in events[k_ev:]:
            put("/rosout", _log_msg(ns, ev), ns)
        writer.add_metadata("stewart", info)
        writer.finish()
    return McapWritten(path=Path(path), counts=counts, rows=int(rows.size), every=every)
