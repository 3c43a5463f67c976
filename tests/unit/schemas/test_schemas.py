"""Schemas: one file per message record, generated from it, and what the cores build travels as its record."""

from __future__ import annotations

import inspect
import shutil
import subprocess
import sys

import msgspec
import numpy as np
import pytest
from support import REPO

import schemas
from common import codec, messages
from common.pathcost import PathCostQuery, costs_to_rows, query_to_message
from common.route import Route
from common.scene import default_scene
from common.schema_files import SCHEMA_DIR, differences, generated_files
from common.system import load_system
from common.tbs import parse
from common.world import pose_to_message, world_from_scene, world_to_message
from services.gateway.dialogue import Conversation, ConversationSettings
from services.grounding.inference import ground

pytestmark = pytest.mark.unit

SCENE = default_scene()
WORLD = world_from_scene(SCENE)


def round_trip(record: messages.Message) -> messages.Message:
    """Encode with validation (raises on any fault), decode again, and check nothing changed."""
    decoded = codec.decode(codec.encode(record), type(record))
    assert decoded == record
    return decoded


def test_the_committed_schema_files_are_the_generated_ones():
    assert differences() == [], "run `python -m common.schema_files` and commit the files"
    assert sorted(generated_files()) == sorted(path.name for path in SCHEMA_DIR.glob("*.json"))


def test_a_changed_missing_or_stray_file_is_found(tmp_path):
    for path in SCHEMA_DIR.glob("*.json"):
        shutil.copy(path, tmp_path / path.name)
    (tmp_path / "Plan.v1.json").write_text("{}\n", encoding="utf-8")
    (tmp_path / "RobotPose.v1.json").unlink()
    (tmp_path / "defs.v1.json").write_text("{}\n", encoding="utf-8")
    assert differences(tmp_path) == [
        "RobotPose.v1.json: missing",
        "defs.v1.json: not generated from a record",
        "Plan.v1.json: differs from the generated text",
    ]


def test_the_schema_check_passes_on_the_committed_files():
    result = subprocess.run(
        [sys.executable, "-m", "common.schema_files", "--check"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
    )
    assert (result.returncode, result.stderr) == (0, "")


def test_every_record_has_its_file_with_its_id_title_and_envelope():
    assert schemas.message_schemas() == sorted(messages.RECORDS)
    for schema, record in messages.RECORDS.items():
        document = schemas.load(schema)
        assert document["title"] == schema == messages.schema_of(record)
        assert document["$id"] == f"https://tbsnav.local/schemas/{schemas.file_name(schema)}"
        assert document["description"] == " ".join(inspect.cleandoc(record.__doc__).split("\n\n")[0].split())
        assert document["additionalProperties"] is False
        assert list(document["properties"])[:3] == ["schema", "stamp_ns", "source"]
        required = {"schema", "stamp_ns", "source"} & set(document["required"])
        assert required == (set() if schema == schemas.COMMAND_REQUEST else {"schema", "stamp_ns", "source"})
    with pytest.raises(ValueError):
        schemas.file_name("WorldModel")


def test_the_contract_limits_are_in_the_files():
    world = schemas.load(schemas.WORLD_MODEL)
    assert world["properties"]["objects"]["maxItems"] == 1000
    assert world["$defs"]["WorldObject"]["properties"]["polygon"]["minItems"] == 3
    command = schemas.load(schemas.COMMAND)
    assert command["properties"]["command"] == {"$ref": "#/$defs/TbsCommand"}
    assert command["$defs"]["TbsConstraint"]["anyOf"][1]["properties"]["args"]["maxItems"] == 2
    pose = schemas.load(schemas.ROBOT_POSE)["properties"]
    # A range a robot means (NaN and infinities fail it too): the scene loader's 10,000 km and 1,000 rad.
    assert (pose["x"]["minimum"], pose["x"]["maximum"]) == (
        -messages.MAX_COORDINATE_M,
        messages.MAX_COORDINATE_M,
    )
    assert pose["yaw"]["maximum"] == messages.MAX_ANGLE_RAD == 1000
    request = schemas.load(schemas.PATH_COST_REQUEST)["properties"]
    assert request["landmarks"]["maxItems"] == messages.MAX_PATH_COST_LANDMARKS


def test_every_declared_schema_has_a_record():
    declared = {
        schema
        for participant in load_system().participants.values()
        for kind in ("publishes", "subscribes", "answers", "asks")
        for endpoint in getattr(participant, kind)
        for schema in (endpoint.schema, endpoint.request, endpoint.reply)
        if schema is not None
    }
    assert declared <= set(messages.RECORDS)
    assert messages.record_type(schemas.PLAN) is messages.Plan
    with pytest.raises(KeyError, match=r"tbsnav\.Nothing/9"):
        messages.record_type("tbsnav.Nothing/9")


def test_world_pose_and_path_cost_messages_from_their_builders():
    assert len(round_trip(world_to_message(WORLD, source="perception")).objects) == 18
    assert round_trip(pose_to_message(SCENE.robot, source="perception")).x == SCENE.robot.x
    query = PathCostQuery(("14", "15"), ("4",), Route("covertly", "left"))
    request = round_trip(query_to_message(query, SCENE.robot, "r1", source="grounding", world_seq=0))
    assert request.goals == ["14", "15"] and request.path_relation == "left"
    costs = np.array([[3.5], [np.inf]])
    reply = messages.PathCostReply(
        stamp_ns=1, source="planning", request_id="r1", costs=costs_to_rows(costs), world_seq=0
    )
    assert round_trip(reply).costs == [[3.5], [None]]


def test_command_grounding_and_every_kind_of_reply_from_their_builders():
    talk = Conversation(ConversationSettings(deadline_s=1.0))
    dispatch = talk.receive(
        "Navigate covertly around the building to the car left of the fire hydrant", "c", 0.0
    )
    command = round_trip(dispatch.message)
    assert command.command.path_constraints.relation == "around"
    text = "Navigate to Car behind of Grass"
    result = ground(parse(text), WORLD, SCENE.robot)
    grounding = round_trip(result.to_message(dispatch.command_id, text, source="grounding"))
    assert grounding.goal.id == result.goal.id and grounding.command == parse(text)
    assert (
        round_trip(talk.receive("Navigate to the car behnid the grass", "c", 0.0).message).status == "error"
    )
    clarify = talk.receive("Navigate to the car", "d", 0.0)
    even = [messages.ScoredObject("14", 0.5), messages.ScoredObject("17", 0.5)]
    ambiguous = msgspec.structs.replace(
        grounding, command_id=clarify.command_id, goal=even[0], goal_distribution=even
    )
    replies = talk.on_grounding(ambiguous, 0.0, lambda oid: f"object {oid}")
    assert round_trip(replies[clarify.command_id]).status == "clarify"
    timeouts = talk.expire(5.0)
    assert round_trip(timeouts[dispatch.command_id]).status == "timeout"
