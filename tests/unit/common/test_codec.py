"""The codec: records round-trip; every malformed payload raises MessageError with its reason and place."""

from __future__ import annotations

import math

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common import codec, messages
from common.codec import REASONS, MessageError
from common.scene import default_scene
from common.tbs import parse
from common.world import world_from_scene, world_to_message

pytestmark = pytest.mark.unit

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
coordinates = st.floats(-messages.MAX_COORDINATE_M, messages.MAX_COORDINATE_M)
angles = st.floats(-messages.MAX_ANGLE_RAD, messages.MAX_ANGLE_RAD)
object_ids = st.text(min_size=1, max_size=12)
label_names = st.text(alphabet=st.characters(categories=["L", "N"]), min_size=1, max_size=10)


@st.composite
def worlds(draw):
    count = draw(st.integers(0, 8))
    ids = draw(st.lists(object_ids, min_size=count, max_size=count, unique=True))
    objects = []
    for object_id in ids:
        polygon = draw(st.lists(st.lists(coordinates, min_size=2, max_size=2), min_size=3, max_size=6))
        labels = draw(st.dictionaries(label_names, st.floats(0, 1), max_size=4))
        objects.append(messages.WorldObject(object_id, polygon, labels))
    return messages.WorldModel(
        stamp_ns=draw(st.integers(0, 2**63 - 1)),
        source=draw(st.text(min_size=1, max_size=20)),
        seq=draw(st.integers(0, 2**40)),
        mode=draw(st.sampled_from(["oracle", "sensed"])),
        bounds=draw(st.lists(coordinates, min_size=4, max_size=4)),
        objects=objects,
    )


@given(world=worlds())
@settings(max_examples=150, deadline=None)
def test_world_model_round_trip(world):
    payload = codec.encode(world)
    decoded = codec.decode(payload, messages.WorldModel)
    assert decoded == world
    assert codec.to_builtins(decoded) == msgpack.unpackb(payload)
    assert list(msgpack.unpackb(payload))[:3] == ["schema", "stamp_ns", "source"]


@given(x=coordinates, y=coordinates, yaw=angles)
def test_pose_round_trip(x, y, yaw):
    pose = messages.RobotPose(stamp_ns=1, source="t", x=x, y=y, yaw=yaw)
    assert -math.pi <= pose.yaw <= math.pi and math.isclose(math.cos(pose.yaw), math.cos(yaw), abs_tol=1e-6)
    assert codec.decode(codec.encode(pose)) == pose


@given(x=finite, yaw=finite)
def test_a_pose_beyond_the_ranges_is_refused_saying_which_and_readably(x, yaw):
    payload = msgpack.packb(envelope(x=x, y=0.0, yaw=yaw))
    far, spun = abs(x) > messages.MAX_COORDINATE_M, abs(yaw) > messages.MAX_ANGLE_RAD
    if not (far or spun):
        assert -math.pi <= codec.decode(payload, messages.RobotPose).yaw <= math.pi
        return
    with pytest.raises(MessageError) as caught:
        codec.decode(payload, messages.RobotPose)
    detail = caught.value.detail
    bound = messages.MAX_COORDINATE_M if far else messages.MAX_ANGLE_RAD
    assert detail.startswith("x: " if far else "yaw: ") and f"{bound:,.0f}" in detail and len(detail) < 80


VALID = [
    codec.encode(world_to_message(world_from_scene(default_scene()), source="t")),
    codec.encode(messages.RobotPose(stamp_ns=1, source="t", x=1.0, y=2.0, yaw=0.5)),
    codec.encode(
        messages.Command(
            stamp_ns=1,
            source="gateway",
            command_id="c1",
            client="t",
            text="navigate to the car",
            command=parse("navigate covertly around the building to the car not near the tree"),
        )
    ),
]


@given(payload=st.binary(max_size=300))
@settings(max_examples=500)
def test_random_bytes_raise_only_message_error(payload):
    for expect, envelope in ((messages.WorldModel, True), (None, True), (messages.CommandRequest, False)):
        try:
            codec.decode(payload, expect, envelope=envelope)
        except MessageError as error:
            assert error.reason in REASONS and error.detail


@given(data=st.data())
@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow])
def test_damaged_messages_raise_only_message_error(data):
    """Valid payloads cut short, with bytes flipped or inserted: a record or a MessageError, nothing else."""
    payload = bytearray(data.draw(st.sampled_from(VALID)))
    for _ in range(data.draw(st.integers(1, 4))):
        at = data.draw(st.integers(0, len(payload) - 1))
        action = data.draw(st.sampled_from(["flip", "cut", "insert"]))
        if action == "flip":
            payload[at] ^= data.draw(st.integers(1, 255))
        elif action == "cut":
            del payload[at:]
            if not payload:
                break
        else:
            payload[at:at] = data.draw(st.binary(min_size=1, max_size=4))
    try:
        record = codec.decode(bytes(payload))
    except MessageError as error:
        assert error.reason in REASONS and error.detail
    else:
        assert isinstance(record, messages.Message)


plain = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
    max_leaves=20,
)


@given(document=st.dictionaries(st.sampled_from(["x", "y", "yaw", "stamp_ns", "source", "z"]), plain))
@settings(max_examples=300)
def test_random_maps_raise_only_message_error(document):
    document.setdefault("schema", messages.schema_of(messages.RobotPose))
    try:
        codec.decode(msgpack.packb(document), messages.RobotPose)
    except MessageError as error:
        assert error.reason in {"invalid", "no_schema"}


@given(document=st.dictionaries(st.text(max_size=12), plain, max_size=6))
@settings(max_examples=300)
def test_random_commands_raise_only_message_error(document):
    message = {"schema": "tbsnav.Command/1", "stamp_ns": 1, "source": "t", "command_id": "c", "client": "t"}
    try:
        codec.decode(msgpack.packb({**message, "text": "", "command": document}), messages.Command)
    except MessageError as error:
        assert error.reason == "invalid" and error.detail.startswith("command")


def envelope(**fields):
    return {"schema": "tbsnav.RobotPose/1", "stamp_ns": 1, "source": "t", **fields}


def world_with(**changes):
    world = msgpack.unpackb(VALID[0])
    for name, value in changes.items():
        world[name] = value
    return msgpack.packb(world)


OBJECT = {"id": "a", "polygon": [[0, 0], [1, 0], [1, 1]], "labels": {"Car": 1.0}}


@pytest.mark.parametrize(
    ("payload", "reason", "detail"),
    [
        (b"\xc1", "not_msgpack", "not msgpack"),
        (b"", "not_msgpack", "incomplete"),
        (msgpack.packb(envelope(x=1.0, y=2.0, yaw=0.0)) + b"\x00", "not_msgpack", "extra bytes"),
        (msgpack.packb([1, 2]), "not_a_map", "expected a msgpack map, got a list"),
        (msgpack.packb({"x": 1}), "no_schema", "'schema'"),
        (msgpack.packb({"schema": 3}), "no_schema", "'schema'"),
        (msgpack.packb(envelope(x=1.0, y=2.0)), "invalid", "yaw: missing"),
        (msgpack.packb(envelope(x="one", y=2.0, yaw=0.0)), "invalid", "x: expected a number, got a string"),
        (
            msgpack.packb(envelope(x=math.nan, y=2.0, yaw=0.0)),
            "invalid",
            "x: expected a number at least -10,000,000",
        ),
        (
            msgpack.packb(envelope(x=1.0, y=-math.inf, yaw=0.0)),
            "invalid",
            "y: expected a number at least -10,000,000",
        ),
        (msgpack.packb(envelope(x=1.0, y=2.0, yaw=0.0, z=1)), "invalid", "unknown field 'z'"),
        (msgpack.packb({**envelope(x=1.0, y=2.0, yaw=0.0), "stamp_ns": -1}), "invalid", "stamp_ns"),
        (msgpack.packb({**envelope(x=1.0, y=2.0, yaw=0.0), "source": ""}), "invalid", "source"),
        (
            msgpack.packb({**envelope(x=1.0, y=2.0, yaw=0.0), "schema": "tbsnav.Plan/1"}),
            "unexpected_schema",
            "got 'tbsnav.Plan/1', expected tbsnav.RobotPose/1",
        ),
        (msgpack.packb({"schema": "tbsnav.Nothing/9"}), "unexpected_schema", "Nothing"),
        (b"\x91" * 5000, "too_deep", "nested"),
        (
            msgpack.packb({**envelope(x=1.0, y=2.0, yaw=0.0), 7: 1}, strict_types=False),
            "invalid",
            "a key: expected a string, got an integer",
        ),
    ],
)
def test_malformed_payloads_name_their_fault(payload, reason, detail):
    with pytest.raises(MessageError) as caught:
        codec.decode(payload, messages.RobotPose)
    assert caught.value.reason == reason
    assert detail in caught.value.detail


@pytest.mark.parametrize(
    ("payload", "detail"),
    [
        (world_with(objects=[OBJECT, OBJECT, {**OBJECT, "id": 5}]), "objects[2].id: expected a string"),
        (
            world_with(objects=[{**OBJECT, "polygon": [[0, 0], [1, 0]]}]),
            "objects[0].polygon: expected a list",
        ),
        (world_with(objects=[{**OBJECT, "labels": {"Car": 2.0}}]), "objects[0].labels"),
        (world_with(objects=[{**OBJECT, "labels": {"": 1.0}}]), "objects[0].labels (a key)"),
        (world_with(objects=[OBJECT] * 1001), "objects: expected a list of at most 1000 items"),
        (world_with(mode="dreamt"), "mode: 'dreamt' is not an allowed value"),
        (world_with(seq=1.5), "seq: expected an integer, got a number"),
        (world_with(bounds=[0, 0, 1]), "bounds: expected a list of at least 4 items"),
        (world_with(objects=[{"id": "a", "labels": {}}]), "objects[0].polygon: missing"),
    ],
)
def test_a_refused_world_names_the_field(payload, detail):
    with pytest.raises(MessageError) as caught:
        codec.decode(payload, messages.WorldModel)
    assert caught.value.reason == "invalid" and caught.value.schema == "tbsnav.WorldModel/1"
    assert caught.value.detail.startswith(detail), caught.value.detail


def test_a_refused_command_names_the_field_inside_it():
    document = msgpack.unpackb(VALID[2])
    document["command"]["goal"]["label"] = "!!"
    with pytest.raises(MessageError) as caught:
        codec.decode(msgpack.packb(document), messages.Command)
    assert caught.value.detail == "command.goal.label: not a label name: '!!'"
    document["command"] = [1]
    with pytest.raises(MessageError) as caught:
        codec.decode(msgpack.packb(document), messages.Command)
    assert caught.value.detail == "command: expected an object"


def test_unknown_schema_without_expectation():
    with pytest.raises(MessageError) as caught:
        codec.decode(msgpack.packb({"schema": "tbsnav.Nothing/9", "stamp_ns": 0, "source": "t"}))
    assert caught.value.reason == "unknown_schema"


def test_any_message_decodes_into_its_record_without_expectation():
    assert isinstance(codec.decode(VALID[1]), messages.RobotPose)
    with pytest.raises(MessageError) as caught:
        codec.decode(VALID[1], (messages.WorldModel, messages.Plan))
    assert caught.value.detail == "got 'tbsnav.RobotPose/1', expected tbsnav.Plan/1 or tbsnav.WorldModel/1"


def test_too_large_is_refused_before_unpacking():
    with pytest.raises(MessageError) as caught:
        codec.decode(b"\x00" * 101, max_bytes=100)
    assert caught.value.reason == "too_large"
    assert "101 bytes exceeds 100" in caught.value.detail


def test_a_command_nested_deeper_than_the_stack_is_too_deep():
    document = msgpack.unpackb(VALID[2])
    del document["command"]
    document["command"] = 0  # the last field, its one byte replaced by 5,000 nested lists
    payload = msgpack.packb(document)
    assert payload.endswith(b"\xa7command\x00")
    with pytest.raises(MessageError) as caught:
        codec.decode(payload[:-1] + b"\x91" * 5000 + b"\x90", messages.Command)
    assert caught.value.reason == "too_deep"


def test_encode_refuses_invalid_records():
    with pytest.raises(MessageError) as caught:
        codec.encode(messages.RobotPose(stamp_ns=1, source="t", x=math.nan, y=0.0, yaw=0.0))
    assert caught.value.reason == "invalid"
    assert caught.value.detail == "x: expected a number at least -10,000,000"
    with pytest.raises(MessageError) as caught:
        codec.encode(messages.RobotPose(stamp_ns=1, source="", x=1.0, y=0.0, yaw=0.0))
    assert caught.value.detail.startswith("source: expected a string of at least 1 character")
    with pytest.raises(MessageError) as caught:
        codec.encode(messages.RobotPose(stamp_ns=1, source="t", x=object(), y=0.0, yaw=0.0))  # type: ignore[arg-type]
    assert caught.value.reason == "invalid" and "cannot encode" in caught.value.detail


def test_numbers_of_numpy_travel_as_numbers():
    import numpy as np

    pose = messages.RobotPose(stamp_ns=np.int64(5), source="t", x=np.float64(1.5), y=np.float32(2), yaw=0.0)  # type: ignore[arg-type]
    assert msgpack.unpackb(codec.encode(pose))["x"] == 1.5


def test_request_without_envelope_is_accepted_only_when_asked():
    bare = msgpack.packb({"text": "navigate to the car", "client": "c1"})
    request = codec.decode(bare, messages.CommandRequest, envelope=False)
    assert request == messages.CommandRequest(text="navigate to the car", client="c1")
    assert (request.stamp_ns, request.source) == (0, "")
    with pytest.raises(MessageError) as caught:
        codec.decode(bare, messages.CommandRequest)
    assert caught.value.reason == "no_schema"
    with pytest.raises(MessageError) as caught:
        codec.decode(msgpack.packb({"text": "x", "client": ""}), messages.CommandRequest, envelope=False)
    assert caught.value.reason == "invalid" and caught.value.detail.startswith("client:")


def test_default_world_encodes_and_validates():
    world = world_to_message(world_from_scene(default_scene()), source="t")
    decoded = codec.decode(codec.encode(world), messages.WorldModel)
    assert len(decoded.objects) == 18 and decoded == world


def test_own_fields_leave_out_the_envelope():
    pose = messages.RobotPose(stamp_ns=1, source="t", x=1.0, y=2.0, yaw=0.5)
    assert codec.own_fields(pose) == {"x": 1.0, "y": 2.0, "yaw": 0.5}
    assert codec.to_builtins(pose) == {
        "schema": "tbsnav.RobotPose/1",
        "stamp_ns": 1,
        "source": "t",
        **codec.own_fields(pose),
    }


def test_a_world_of_too_many_objects_is_refused_by_the_count_alone():
    world = msgpack.unpackb(VALID[0])
    world["objects"] = world["objects"][:1] * 100_000
    with pytest.raises(MessageError) as caught:
        codec.decode(msgpack.packb(world), messages.WorldModel)
    assert caught.value.reason == "invalid" and caught.value.schema == "tbsnav.WorldModel/1"
    assert caught.value.detail == "objects: expected a list of at most 1000 items"
    big_list = msgpack.packb([world["objects"][0]] * 100_000)
    with pytest.raises(MessageError, match="expected a msgpack map, got a list") as caught:
        codec.decode(big_list)
    assert caught.value.reason == "not_a_map"


def _request(goals: int, landmarks: int) -> bytes:
    return msgpack.packb(
        {
            "schema": "tbsnav.PathCostRequest/1", "stamp_ns": 1, "source": "grounding", "request_id": "r",
            "goals": [str(k) for k in range(goals)], "landmarks": [f"l{k}" for k in range(landmarks)],
            "mode": None, "path_relation": None, "pose": {"x": 0.0, "y": 0.0, "yaw": 0.0},
        }
    )  # fmt: skip


def test_queries_too_big_to_serve_are_refused_as_they_are_decoded_saying_how_big():
    assert len(codec.decode(_request(256, 16), messages.PathCostRequest).goals) == 256  # grounding's largest
    with pytest.raises(MessageError, match=r"landmarks: expected a list of at most 32 items"):
        codec.decode(_request(1000, 1000), messages.PathCostRequest)
    with pytest.raises(MessageError, match=r"1,000 goals × 10 landmarks = 10,000 pairs, more than the 8,192"):
        codec.decode(_request(1000, 10), messages.PathCostRequest)
    drive = {"schema": "tbsnav.DriveRequest/1", "stamp_ns": 1, "source": "executive", "speed_mps": 1.0}
    with pytest.raises(MessageError, match=r"waypoints: expected a list of at most 20000 items"):
        codec.decode(msgpack.packb({**drive, "waypoints": [[0.0, 0.0]] * 20_001}), messages.DriveRequest)
    with pytest.raises(MessageError, match=r"waypoints\[0\]\[0\]: expected a number at most 10,000,000"):
        codec.decode(msgpack.packb({**drive, "waypoints": [[1e308, 0.0]]}), messages.DriveRequest)
    cost_map = {
        "schema": "tbsnav.CostMap/1", "stamp_ns": 1, "source": "planning", "request_id": "r",
        "origin": [0.0, 0.0], "resolution": 0.5, "width": 3, "height": 2, "costs": [1.0] * 5,
    }  # fmt: skip
    with pytest.raises(MessageError, match=r"costs has 5 cells, not width × height = 6"):
        codec.decode(msgpack.packb(cost_map), messages.CostMap)
