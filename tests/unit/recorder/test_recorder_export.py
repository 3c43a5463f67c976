"""The Foxglove export, read back with the mcap library and its protobuf decoder: what it draws."""

from __future__ import annotations

import io
import json
import math

import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from recording_support import system_messages, system_samples

import schemas
from common import codec, messages
from common.keys import Keys
from common.world import world_from_message
from services.recorder.export import LAYOUT_ATTACHMENT, TF_TOPIC, export_foxglove, robot_frame
from services.recorder.writer import RecordingWriter, Sample

pytestmark = pytest.mark.unit

KEYS = Keys("robot1")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The system recording (plus a flagged sample) exported to a file, and that file's decoded messages."""
    buffer = io.BytesIO()
    writer = RecordingWriter(buffer)
    samples = system_samples()
    for sample in samples:
        writer.write(sample)
    writer.write(
        Sample(
            "tbsnav/robot1/check/data", msgpack.packb({"schema": "tbsnav.Check/1"}), samples[-1].receive_ns
        )
    )
    writer.finish()
    out = tmp_path_factory.mktemp("export") / "foxglove.mcap"
    report = export_foxglove(io.BytesIO(buffer.getvalue()), out)
    with open(out, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = {}
        for schema, channel, message, proto in reader.iter_decoded_messages(log_time_order=False):
            decoded.setdefault(channel.topic, []).append((schema, channel, message, proto))
        with open(out, "rb") as again:
            attachments = {a.name: a for a in make_reader(again).iter_attachments()}
    return report, decoded, attachments, {s.key: s for s in samples}


def only(decoded, topic):
    (entry,) = decoded[topic]
    return entry


def published(key):
    return next(m for m in system_messages() if m.key == key)


def test_the_export_has_foxglove_channels_in_protobuf(exported):
    report, decoded, _, _ = exported
    expected = {
        f"/{KEYS.world}": "foxglove.SceneUpdate",
        f"/{KEYS.grounding}": "foxglove.SceneUpdate",
        f"/{KEYS.plan}": "foxglove.SceneUpdate",
        f"/{KEYS.pose}": "foxglove.PoseInFrame",
        TF_TOPIC: "foxglove.FrameTransform",
        f"/{KEYS.costmap}": "foxglove.Grid",
    }
    assert {topic: entries[0][0].name for topic, entries in decoded.items()} == expected
    for entries in decoded.values():
        schema, channel, _, _ = entries[0]
        assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
    assert report.written == dict.fromkeys(expected, 1)
    assert report.skipped == {"tbsnav.Command/1: not drawn": 1, "flagged (unknown_schema)": 1}


def test_messages_keep_their_recorded_times(exported):
    _, decoded, _, samples = exported
    for topic, entries in decoded.items():
        key = KEYS.pose if topic == TF_TOPIC else topic[1:]
        schema, _, message, proto = entries[0]
        assert message.log_time == samples[key].receive_ns
        stamped = proto.entities[0] if schema.name == "foxglove.SceneUpdate" else proto  # stamps per entity
        stamp = published(key).stamp_ns
        assert (stamped.timestamp.seconds, stamped.timestamp.nanos) == divmod(stamp, 1_000_000_000)


def test_the_world_is_outlined_objects_labelled_with_their_most_likely_label(exported):
    _, decoded, _, _ = exported
    _, _, _, update = only(decoded, f"/{KEYS.world}")
    world = world_from_message(published(KEYS.world).message)
    assert update.deletions[0].type == 1  # all earlier entities cleared first
    entities = {e.id: e for e in update.entities}
    assert set(entities) == {f"object/{o.id}" for o in world.objects} | {"bounds"}
    for obj in world.objects:
        entity = entities[f"object/{obj.id}"]
        assert entity.frame_id == "map"
        (outline,) = entity.lines
        assert outline.type == 1  # a closed loop
        assert np.allclose([[p.x, p.y] for p in outline.points], obj.points)
        label = obj.most_likely_label()
        text = f"{label} {obj.labels[label]:.2f}" if label else f"{obj.id}: unknown"
        assert [t.text for t in entity.texts] == [text]
    car = next(o for o in world.objects if o.most_likely_label() == "Car")
    assert entities[f"object/{car.id}"].texts[0].text.startswith("Car 0.")


def test_the_goal_distribution_is_colour_and_the_landmark_an_outline(exported):
    _, decoded, _, _ = exported
    _, _, _, update = only(decoded, f"/{KEYS.grounding}")
    grounding = published(KEYS.grounding).message
    by_id = {e.id: e for e in update.entities}
    goal = grounding.goal
    assert by_id[f"goal/{goal.id}"].texts[0].text == f"goal {goal.probability:.2f}"
    top = grounding.goal.probability
    shown = [
        (d.probability, by_id[f"goal/{d.id}"])
        for d in grounding.goal_distribution
        if d.probability >= 0.1 * top
    ]
    assert len(shown) > 1
    # A candidate under a tenth of the goal's probability is all but ruled out: not drawn at all.
    assert not {f"goal/{d.id}" for d in grounding.goal_distribution if d.probability < 0.1 * top} & set(by_id)
    alphas = [entity.triangles[0].color.a for _, entity in shown]
    assert alphas == sorted(alphas, reverse=True) and alphas[0] > alphas[-1]  # the likelier, the stronger
    world = world_from_message(published(KEYS.world).message)
    filled = by_id[f"goal/{goal.id}"].triangles[0]
    area = 0.0
    points = [(p.x, p.y) for p in filled.points]
    for a, b, c in zip(points[0::3], points[1::3], points[2::3], strict=True):
        area += abs((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])) / 2
    footprint = world.by_id(goal.id).points
    x, y = footprint[:, 0], footprint[:, 1]
    assert area == pytest.approx(abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))) / 2)  # filled whole
    landmark = grounding.path_landmark
    assert landmark is not None and by_id[f"landmark/{landmark.id}"].lines[0].type == 1


def test_the_plan_is_a_line_along_its_waypoints(exported):
    _, decoded, _, _ = exported
    _, _, _, update = only(decoded, f"/{KEYS.plan}")
    (entity,) = update.entities
    (line,) = entity.lines
    assert line.type == 0  # a strip
    assert np.allclose([[p.x, p.y] for p in line.points], published(KEYS.plan).message.waypoints)


def test_the_robot_pose_and_its_frame(exported):
    _, decoded, _, _ = exported
    pose = published(KEYS.pose).message
    _, _, _, in_frame = only(decoded, f"/{KEYS.pose}")
    assert in_frame.frame_id == "map"
    assert (in_frame.pose.position.x, in_frame.pose.position.y) == (pose.x, pose.y)
    q = in_frame.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(pose.yaw)
    _, _, _, transform = only(decoded, TF_TOPIC)
    assert (transform.parent_frame_id, transform.child_frame_id) == ("map", robot_frame("robot1"))
    assert transform.translation.x == pose.x and transform.rotation.z == q.z


def test_the_cost_map_is_a_grid_of_its_costs(exported):
    _, decoded, _, _ = exported
    cost_map = published(KEYS.costmap).message
    _, _, _, grid = only(decoded, f"/{KEYS.costmap}")
    assert grid.column_count == cost_map.width and grid.cell_size.x == cost_map.resolution
    assert (grid.pose.position.x, grid.pose.position.y) == tuple(cost_map.origin)
    assert [f.name for f in grid.fields] == ["cost"] and grid.cell_stride == 4
    values = np.frombuffer(grid.data, dtype="<f4")
    expected = np.array([np.nan if c is None else c for c in cost_map.costs], dtype="<f4")
    assert values.shape == (cost_map.width * cost_map.height,)
    assert np.array_equal(values, expected, equal_nan=True) and np.isnan(values).any()


def test_the_export_carries_a_layout_showing_its_topics(exported):
    report, decoded, attachments, _ = exported
    layout = json.loads(attachments[LAYOUT_ATTACHMENT].data)
    assert layout == json.loads(report.layout)
    config = layout["content"]["config"]
    assert layout["content"]["panelType"] == "ThreeDee" and config["followTf"] == "map"
    assert set(config["topics"]) == set(decoded) - {TF_TOPIC}
    assert all(settings["visible"] for settings in config["topics"].values())


def test_messages_that_do_not_decode_are_counted_not_drawn(tmp_path):
    buffer = io.BytesIO()
    writer = RecordingWriter(buffer)
    bad_world = msgpack.packb(
        {"schema": schemas.WORLD_MODEL, "stamp_ns": 1, "source": "x", "objects": "none"}
    )
    writer.write(Sample(KEYS.world, bad_world, 10))
    grounding = published(KEYS.grounding)
    writer.write(Sample(KEYS.grounding, grounding.payload, 20))  # no world to draw it on yet
    writer.finish()
    report = export_foxglove(io.BytesIO(buffer.getvalue()), tmp_path / "out.mcap")
    assert report.written == {}
    assert report.skipped == {"tbsnav.WorldModel/1: invalid": 1, "tbsnav.Grounding/1: before any world": 1}
    with pytest.raises(FileExistsError):
        export_foxglove(io.BytesIO(buffer.getvalue()), tmp_path / "out.mcap")  # exists: not overwritten


def test_a_view_and_a_search_are_drawn_where_they_happened(tmp_path):
    view = messages.View(
        stamp_ns=5,
        source="planning",
        command_id="c1",
        target="2",
        pose=messages.Pose(15.75, 9.25, math.pi),
        visible_fraction=0.5,
        distance_m=3.8,
        straight_fraction=0.0,
        standoff_m=4.0,
        reason="sees 50% of car 2's outline",
    )
    progress = messages.SearchProgress(
        stamp_ns=6,
        source="executive",
        command_id="c2",
        client="chat",
        step=1,
        pose=messages.Pose(9.5, 3.1, 2.0),
        covered=0.1,
        driven_m=4.0,
        next=None,
        message="step 1: at (9.5, 3.1) after 4 m, 10% of the region searched",
    )
    result = messages.SearchResult(
        stamp_ns=7,
        source="executive",
        command_id="c2",
        found=None,
        waypoints=[[12.0, 0.0], [5.25, 9.25], [5.25, 17.25]],
        length_m=19.7,
        covered=0.96,
        steps=5,
        ended="covered",
        message="searched 96% of the area behind building t1; no person found (after 20 m)",
    )
    buffer = io.BytesIO()
    writer = RecordingWriter(buffer)
    for key, record, at in (
        (KEYS.view, view, 10),
        (KEYS.search_progress, progress, 20),
        (KEYS.search_result, result, 30),
    ):
        writer.write(Sample(key, codec.encode(record), at))
    writer.finish()
    out = tmp_path / "actions.mcap"
    report = export_foxglove(io.BytesIO(buffer.getvalue()), out)
    assert report.skipped == {}
    with open(out, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        drawn = {c.topic: p for _, c, _, p in reader.iter_decoded_messages()}
    (arrow,) = drawn[f"/{KEYS.view}"].entities[0].lines
    assert [(round(p.x, 6), round(p.y, 6)) for p in arrow.points] == [(15.75, 9.25), (13.75, 9.25)]
    assert drawn[f"/{KEYS.view}"].entities[0].texts[0].text == "c1: sees 50% of 2"
    assert drawn[f"/{KEYS.search_progress}"].entities[0].texts[0].text == progress.message
    (path,) = drawn[f"/{KEYS.search_result}"].entities[0].lines
    assert [[p.x, p.y] for p in path.points] == result.waypoints
