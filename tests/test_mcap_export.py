"""MCAP logs with ROS 2 messages (docs/logs.md): read back with the mcap reader,
every channel and message count checked against the run, values against its log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stewart.cli import main
from stewart.view.mcap_export import TOPICS, message_definition, quaternions
from stewart.view.runlog import load_run


def _read(path: Path) -> tuple[dict[str, int], dict[str, str], dict[str, list], dict]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts = {summary.channels[c].topic: n
                  for c, n in summary.statistics.channel_message_counts.items()}
        types = {ch.topic: summary.schemas[ch.schema_id].name
                 for ch in summary.channels.values()}
        msgs: dict[str, list] = {t: [] for t in counts}
        for _schema, ch, msg, dec in reader.iter_decoded_messages():
            msgs[ch.topic].append((msg.log_time, dec))
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return counts, types, msgs, meta


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short supervised run of the analytic model with an e-stop event (SAFE_STOP)."""
    out = tmp_path_factory.mktemp("mcap") / "run"
    code = main(["run", "--plant", "model", "--duration", "0.4", "--out", str(out),
                 "--no-progress", "--inject", "stuck-leg:2@0.2", "--mcap",
                 str(out.parent / "run.mcap"), "--mcap-every", "3"])
    assert code == 3  # the stuck leg stops the platform: events to log
    return out


def test_export_matches_the_run(run_dir: Path, tmp_path: Path) -> None:
    log = load_run(run_dir)
    events = json.loads((run_dir / "events.json").read_text())
    assert len(events) >= 3
    out = tmp_path / "all.mcap"
    assert main(["export", str(run_dir), "--mcap", str(out)]) == 0
    counts, types, msgs, meta = _read(out)
    assert types == TOPICS
    ticks = log.n
    assert ticks == 400
    assert counts == {**dict.fromkeys([t for t in TOPICS if t != "/rosout"], ticks),
                      "/rosout": len(events)}
    # values: the legs, the pose (quaternion of the ZYX Euler angles), the tree
    k = 137
    t_ns, legs = msgs["/stewart/legs"][k]
    assert t_ns == round(log.time[k] * 1e9)
    assert legs.header.stamp.sec * 10**9 + legs.header.stamp.nanosec == t_ns
    assert legs.name == [f"leg{i}" for i in range(6)]
    np.testing.assert_allclose(legs.position, log.leg_lengths[k], rtol=1e-9)
    np.testing.assert_allclose(legs.velocity, log.leg_rates[k], rtol=1e-9)
    np.testing.assert_allclose(legs.effort, log.forces_applied[k], rtol=1e-9)
    _, desired = msgs["/stewart/legs/desired"][k]
    np.testing.assert_allclose(desired.position, log.leg_lengths_desired[k], rtol=1e-9)
    np.testing.assert_allclose(desired.effort, log.forces_commanded[k], rtol=1e-9)
    _, pose = msgs["/stewart/pose"][k]
    assert pose.header.frame_id == "base"
    np.testing.assert_allclose([pose.pose.position.x, pose.pose.position.y,
                                pose.pose.position.z], log.pose[k, :3], rtol=1e-9)
    o = pose.pose.orientation
    np.testing.assert_allclose([o.x, o.y, o.z, o.w], quaternions(log.pose[k, 3:]),
                               atol=1e-12)
    _, tf = msgs["/tf"][k]
    assert [(x.header.frame_id, x.child_frame_id) for x in tf.transforms] == \
        [("base", "platform"), ("base", "platform_desired")]
    _, pd = msgs["/stewart/pose/desired"][k]
    assert pd.pose.position.z == pytest.approx(log.pose_desired[k, 2], rel=1e-9)
    # the supervisor's events in order, faults as ERROR, on the run's clock
    logs = [m for _, m in msgs["/rosout"]]
    assert [m.msg.split(":", 1)[0] for m in logs] == [
        (f"{e['from_state']} -> {e['to_state']} {e['reason']}" if e["from_state"] !=
         e["to_state"] else f"{e['to_state']} {e['reason']}") for e in events]
    stop = next(m for m in logs if "SAFE_STOP" in m.msg)
    assert stop.level == 40 and stop.name == "stewart.safety"
    assert [t for t, _ in msgs["/rosout"]] == [round(e["time_s"] * 1e9) for e in events]
    assert "1970-01-01" in meta["stewart"]["time_epoch"]


def test_run_mcap_every(run_dir: Path) -> None:
    """``stewart run --mcap --mcap-every 3``: every third tick, all events."""
    counts, _, msgs, meta = _read(run_dir.parent / "run.mcap")
    events = json.loads((run_dir / "events.json").read_text())
    assert counts["/stewart/legs"] == counts["/tf"] == 134  # ceil(400 / 3)
    assert counts["/rosout"] == len(events)
    times = [t for t, _ in msgs["/stewart/pose"]]
    assert times[1] - times[0] == 3_000_000
    assert meta["stewart"]["rows_every"] == "3"


def test_output_is_checked_first(run_dir: Path, tmp_path: Path) -> None:
    existing = tmp_path / "x.mcap"
    existing.write_bytes(b"keep")
    assert main(["export", str(run_dir), "--mcap", str(existing)]) == 1
    assert existing.read_bytes() == b"keep"
    # inside the run folder (swapped in whole): refused before the run
    assert main(["run", "--plant", "model", "--duration", "0.1", "--out",
                 str(tmp_path / "r"), "--mcap", str(tmp_path / "r" / "a.mcap")]) == 1
    assert not (tmp_path / "r").exists()
    assert main(["export", str(tmp_path), "--mcap", str(tmp_path / "y.mcap")]) == 1
    assert not (tmp_path / "y.mcap").exists()


def test_definitions_are_complete() -> None:
    text = message_definition("sensor_msgs/msg/JointState")
    assert text.startswith("std_msgs/Header header\n")
    assert "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec" in text
    log = message_definition("rcl_interfaces/msg/Log")
    assert "byte ERROR=40" in log and "MSG: builtin_interfaces/Time" in log


def test_quaternions_match_the_rotation_matrix() -> None:
    from stewart.rotations import matrix_from_euler

    rng = np.random.default_rng(3)
    e = rng.uniform(-1.2, 1.2, (50, 3))
    q = quaternions(e)
    x, y, z, w = q.T
    R = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)
    np.testing.assert_allclose(R, matrix_from_euler(e), atol=1e-12)
