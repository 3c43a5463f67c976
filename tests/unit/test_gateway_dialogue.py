"""The gateway's conversation core: replies, clarifications, answers to them, timeouts, descriptions."""

from __future__ import annotations

import math

import pytest

from common.scene import Pose, default_scene
from common.world import world_from_scene
from services.gateway.dialogue import (
    Candidate,
    Conversation,
    ConversationSettings,
    Dispatch,
    Reply,
    describe_object,
    interpret_choice,
)

pytestmark = pytest.mark.unit

WORLD = world_from_scene(default_scene())
POSE = default_scene().robot
CANDIDATES = [Candidate(1, "15", 0.4, "a"), Candidate(2, "16", 0.35, "b"), Candidate(3, "17", 0.1, "c")]


def grounding(command_id, distribution, landmark=None):
    return {
        "command_id": command_id,
        "goal": distribution[0],
        "goal_distribution": distribution,
        "path_landmark": landmark,
        "warnings": [],
    }


def plan(command_id):
    return {"command_id": command_id, "waypoints": [[10.0, 0.0], [10.0, 5.0]], "length_m": 5.0, "cost": 7.5}


def describe(object_id):
    return f"object {object_id}"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("the first one", "15"),
        ("First", "15"),
        ("2", "16"),
        ("#2", "16"),
        ("the second one please", "16"),
        ("3rd", "17"),
        ("the last one", "17"),
        ("17", "17"),
        ("object 16", "16"),
        ("id 4", "4"),
        ("4", "4"),
        ("5", None),  # neither an index of three candidates nor an object id among them or in the world
        ("navigate to the car", None),
        ("the fourth one", None),
        ("", None),
    ],
)
def test_interpret_choice(text, expected):
    world_ids = ["4", "15", "16", "17"]
    assert (
        interpret_choice(text, CANDIDATES, world_ids if text not in ("5",) else ["15", "16", "17"])
        == expected
    )


def test_describe_object_in_words_a_person_can_check():
    # Car 17 at (5, 12) seen from (10, 0) facing north: 13 m away, 22.6° to the left; the grass (one
    # of a kind) is 5 m east of it, so from the robot's view the car is left of the grass.
    assert describe_object(WORLD, POSE, "17") == "the car 13 m ahead on the left, left of the grass"
    assert describe_object(WORLD, POSE, "14") == "the car 8 m ahead, in front of the grass"
    behind_me = describe_object(WORLD, Pose(10.0, 30.0, math.pi / 2), "14")
    assert behind_me.startswith("the car 22 m behind,")
    assert describe_object(WORLD, POSE, "12").startswith("the unknown object 4 m ahead")


def test_ok_flow_with_timings():
    talk = Conversation()
    outcome = talk.receive("Navigate to the car behind the grass", "c1", now=0.0)
    assert isinstance(outcome, Dispatch)
    assert outcome.fields["command"]["goal"]["label"] == "Car" and outcome.fields["goal_id"] is None
    talk.dispatched(outcome.command_id, 1_000_000_000)
    distribution = [
        {"id": "15", "probability": 0.7},
        {"id": "16", "probability": 0.2},
        {"id": "14", "probability": 0.1},
    ]
    assert talk.on_grounding(grounding(outcome.command_id, distribution), 1_004_000_000, 0.01, describe) == {}
    replies = talk.on_plan(plan(outcome.command_id), 1_006_000_000, describe)
    reply = replies[outcome.command_id]
    assert reply["status"] == "ok"
    assert reply["goal"] == {"id": "15", "probability": 0.7}
    assert reply["path"]["length_m"] == 5.0
    assert [c["id"] for c in reply["candidates"]] == ["16", "14"]
    assert reply["timings_ms"] == {"grounding": 4.0, "planning": 2.0}
    assert "object 15" in reply["message"] and talk.pending == {}


def test_clarify_then_answer_then_ok():
    talk = Conversation(ConversationSettings(clarify_ratio=0.8))
    first = talk.receive("Navigate to the car near the grass", "c1", now=0.0)
    close = [
        {"id": "17", "probability": 0.45},
        {"id": "18", "probability": 0.4},
        {"id": "14", "probability": 0.15},
    ]
    replies = talk.on_grounding(grounding(first.command_id, close), 1, 0.0, describe)
    clarify = replies[first.command_id]
    assert clarify["status"] == "clarify"
    assert [c["index"] for c in clarify["candidates"]] == [1, 2, 3]
    assert "Which car do you mean?" in clarify["message"]
    # Another client is not answering that question.
    assert isinstance(talk.receive("2", "c2", now=1.0), Reply)
    answer = talk.receive("2", "c1", now=1.0)
    assert isinstance(answer, Dispatch) and answer.fields["goal_id"] == "18"
    assert answer.fields["text"] == "Navigate to the car near the grass"
    forced = [{"id": "18", "probability": 1.0}]
    assert talk.on_grounding(grounding(answer.command_id, forced), 2, 1.1, describe) == {}
    assert talk.on_plan(plan(answer.command_id), 3, describe)[answer.command_id]["status"] == "ok"


def test_clarification_expires_and_a_new_command_replaces_it():
    talk = Conversation(ConversationSettings(clarify_ttl_s=10))
    first = talk.receive("Navigate to the car", "c1", now=0.0)
    close = [{"id": "17", "probability": 0.5}, {"id": "18", "probability": 0.5}]
    talk.on_grounding(grounding(first.command_id, close), 1, 0.0, describe)
    late = talk.receive("1", "c1", now=11.0)
    assert isinstance(late, Reply) and late.fields["status"] == "error"  # "1" is not a command


def test_syntax_errors_and_unsupported_actions_are_answered_at_once():
    talk = Conversation()
    typo = talk.receive("Navigate to the car behnid the grass", "c1", now=0.0)
    assert isinstance(typo, Reply) and typo.fields["status"] == "error"
    assert "did you mean 'behind'" in typo.fields["message"]
    search = talk.receive("Search for the car near the building", "c1", now=0.0)
    assert isinstance(search, Reply) and search.fields["status"] == "error"
    assert "cannot be executed yet" in search.fields["message"] and search.fields["action"] == "search"
    assert talk.pending == {}


def test_errors_from_services_answer_their_command_only():
    talk = Conversation()
    a = talk.receive("Navigate to the car", "c1", now=0.0)
    b = talk.receive("Navigate to the building", "c2", now=0.0)
    error = {
        "service": "grounding",
        "reason": "no_world",
        "message": "no world model yet",
        "command_id": a.command_id,
    }
    replies = talk.on_error(error)
    assert list(replies) == [a.command_id]
    assert replies[a.command_id]["message"] == "grounding: no world model yet"
    assert list(talk.pending) == [b.command_id]
    assert talk.on_error({**error, "command_id": None}) == {}


def test_timeouts_name_the_stage_and_the_missing_services():
    talk = Conversation(ConversationSettings(deadline_s=2.0))
    a = talk.receive("Navigate to the car", "c1", now=0.0)
    b = talk.receive("Navigate to the building", "c1", now=1.0)
    talk.on_grounding(grounding(a.command_id, [{"id": "15", "probability": 1.0}]), 1, 0.5, describe)
    assert talk.expire(1.9, {"perception", "grounding"}, ["perception", "planning", "grounding"]) == {}
    replies = talk.expire(2.5, {"perception", "grounding"}, ["perception", "planning", "grounding"])
    assert list(replies) == [a.command_id]
    assert replies[a.command_id]["status"] == "timeout"
    assert replies[a.command_id]["stage"] == "planning"
    assert replies[a.command_id]["missing_services"] == ["planning"]
    assert replies[a.command_id]["message"] == "no answer from planning within 2 s; not alive: planning"
    later = talk.expire(3.5, set(), ["grounding"])
    assert later[b.command_id]["stage"] == "grounding"


def test_abandon_answers_everything_in_flight():
    talk = Conversation()
    a = talk.receive("Navigate to the car", "c1", now=0.0)
    replies = talk.abandon("the gateway is shutting down")
    assert replies[a.command_id]["status"] == "error" and talk.pending == {}
