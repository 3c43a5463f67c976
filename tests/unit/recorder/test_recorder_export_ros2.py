"""The ROS 2 export, read back with the mcap library's ROS 2 decoder (mcap-ros2-support): what it holds."""

from __future__ import annotations

import io
import math

import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from recording_support import recording_of, system_samples

import schemas
from common.keys import Keys
from services.recorder.export_ros2 import export_ros2, message_definition
from services.recorder.writer import RecordingWriter

pytestmark = pytest.mark.unit

KEYS = Keys("robot1")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The system recording exported as ROS 2 messages, and that file's decoded messages by topic."""
    samples = system_samples()
    out = tmp_path_factory.mktemp("export") / "ros2.mcap"
    report = export_ros2(io.BytesIO(recording_of(samples)), out, frame="odom_map")
    decoded: dict[str, list] = {}
    with open(out, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, ros in reader.iter_decoded_messages(log_time_order=False):
            decoded.setdefault(channel.topic, []).append((schema, channel, message, ros))
    return report, decoded, samples


def recorded(samples, schema):
    maps = [msgpack.unpackb(s.payload) for s in samples]
    return [m for m in maps if isinstance(m, dict) and m.get("schema") == schema]


def test_every_topic_has_its_ros2msg_schema(exported):
    _, decoded, _ = exported
    kinds = {
        topic: (entries[0][0].name, entries[0][0].encoding, entries[0][1].message_encoding)
        for topic, entries in decoded.items()
    }
    assert kinds == {
        "/robot1/odom": ("nav_msgs/Odometry", "ros2msg", "cdr"),
        "/robot1/tbsnav/path": ("nav_msgs/Path", "ros2msg", "cdr"),
        "/robot1/goal_pose": ("geometry_msgs/PoseStamped", "ros2msg", "cdr"),
        "/robot1/tbsnav/world": ("visualization_msgs/MarkerArray", "ros2msg", "cdr"),
    }


def test_each_plan_is_a_path_and_its_end_a_goal_pose(exported):
    _, decoded, samples = exported
    plans = [p for p in recorded(samples, schemas.PLAN)]
    paths = [ros for *_, ros in decoded["/robot1/tbsnav/path"]]
    goals = [ros for *_, ros in decoded["/robot1/goal_pose"]]
    assert len(paths) == len(goals) == len(plans) > 0
    for plan, path, goal in zip(plans, paths, goals, strict=True):
        assert path.header.frame_id == goal.header.frame_id == "odom_map"
        points = [[s.pose.position.x, s.pose.position.y] for s in path.poses]
        assert np.allclose(points, plan["waypoints"])
        (x0, y0), (x1, y1) = plan["waypoints"][-2:]
        assert [goal.pose.position.x, goal.pose.position.y] == pytest.approx([x1, y1])
        q = goal.pose.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
        assert yaw == pytest.approx(math.atan2(y1 - y0, x1 - x0))


def test_the_robots_pose_is_odometry_and_the_world_marks_every_object(exported):
    _, decoded, samples = exported
    poses = [p for p in recorded(samples, schemas.ROBOT_POSE) if p["source"] == "perception"]
    odometry = [ros for *_, ros in decoded["/robot1/odom"]]
    assert len(odometry) == len(poses) > 0
    assert np.allclose(
        [[o.pose.pose.position.x, o.pose.pose.position.y] for o in odometry],
        [[p["x"], p["y"]] for p in poses],
    )
    world = recorded(samples, schemas.WORLD_MODEL)[0]
    (_, _, _, markers), *_ = decoded["/robot1/tbsnav/world"]
    assert markers.markers[0].action == 3  # DELETEALL: what the topic showed before goes
    labels = {m.text.split()[0] for m in markers.markers if m.ns == "labels"}
    assert labels == {o["id"] for o in world["objects"]}
    outlines = [m for m in markers.markers if m.ns == "objects"]
    assert len(outlines) == len(world["objects"]) and all(len(m.points) >= 4 for m in outlines)


def test_what_has_no_ros2_message_is_counted_as_left_out(exported):
    report, decoded, samples = exported
    assert report.samples == len(samples)
    assert sum(report.written.values()) == sum(len(v) for v in decoded.values())
    assert any(reason.startswith(schemas.GROUNDING) for reason in report.skipped)


def test_a_definition_carries_the_types_it_uses_once():
    text = message_definition("visualization_msgs/MarkerArray")
    names = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert "MSG: visualization_msgs/Marker" in names and "MSG: std_msgs/Header" in names
    assert "MSG: builtin_interfaces/Time" in names and len(names) == len(set(names))


def test_an_existing_output_is_refused_without_overwrite(exported, tmp_path):
    out = tmp_path / "there.mcap"
    out.write_bytes(b"keep")
    buffer = io.BytesIO()
    writer = RecordingWriter(buffer)
    writer.finish()
    with pytest.raises(FileExistsError):
        export_ros2(io.BytesIO(buffer.getvalue()), out)
    assert out.read_bytes() == b"keep"
