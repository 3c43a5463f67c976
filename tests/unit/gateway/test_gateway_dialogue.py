"""The gateway's conversation core: replies, clarifications, answers to them, timeouts, descriptions."""

from __future__ import annotations

import itertools
import logging
import math

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common import codec, messages
from common.scene import Pose, default_scene
from common.tbs import parse
from common.world import pose_from_message, pose_record, world_from_scene
from services.gateway.dialogue import (
    Candidate,
    Conversation,
    ConversationSettings,
    Dispatch,
    Reply,
    SearchDispatch,
    describe_object,
    interpret_choice,
)

pytestmark = pytest.mark.unit

WORLD = world_from_scene(default_scene())
POSE = default_scene().robot
CANDIDATES = [Candidate(1, "15", 0.4, "a"), Candidate(2, "16", 0.35, "b"), Candidate(3, "17", 0.1, "c")]


def grounding(command_id, distribution, landmark=None, stamp_ns=4_000_010):
    return messages.Grounding(
        stamp_ns=stamp_ns,
        source="grounding",
        command_id=command_id,
        command=parse("Navigate to the car behind the grass"),
        goal=distribution[0],
        goal_distribution=distribution,
        path_landmark=landmark,
        confidence="high",
        warnings=[],
        pose=pose_record(POSE),
        world_seq=0,
    )


def plan(command_id, stamp_ns=6_000_010):
    return messages.Plan(
        stamp_ns=stamp_ns,
        source="planning",
        command_id=command_id,
        goal="15",
        path_landmark=None,
        mode=None,
        terms=["quickly"],
        waypoints=[[10.0, 0.0], [10.0, 5.0]],
        length_m=5.0,
        cost=7.5,
    )


def error(command_id, service="planning", message="no path to goal 15"):
    return messages.ServiceError(
        stamp_ns=1,
        source=service,
        service=service,
        reason="no_path",
        message=message,
        key=None,
        command_id=command_id,
        count=1,
    )


def describe(object_id):
    return f"object {object_id}"


def wire(replies):
    """Replies as they travel (plain maps), each checked to be a valid CommandReply of the gateway."""
    for reply in replies.values():
        assert codec.decode(codec.encode(reply), messages.CommandReply) == reply
        assert reply.source == "gateway"
    return {command_id: codec.to_builtins(reply) for command_id, reply in replies.items()}


def scored(*pairs):
    return [messages.ScoredObject(i, p) for i, p in pairs]


CLEAR = scored(("15", 0.7), ("16", 0.2), ("14", 0.1))
CLOSE = scored(("17", 0.45), ("18", 0.4), ("14", 0.15))


def deliver(talk, command_id, events, distribution=CLEAR, now=0.5):
    """Hand each named message (grounding, plan, error, grounding_error) to the conversation in order.

    Returns the replies as they travel, each with the index of the message that produced it.
    """
    arrivals = {
        "grounding": lambda: talk.on_grounding(grounding(command_id, distribution), now, describe),
        "plan": lambda: talk.on_plan(plan(command_id), now, describe),
        "error": lambda: talk.on_error(error(command_id), now, describe),
        "grounding_error": lambda: talk.on_error(
            error(command_id, "grounding", "no world model yet"), now, describe
        ),
    }
    replies = []
    for index, name in enumerate(events):
        for reply_id, reply in wire(arrivals[name]()).items():
            assert reply_id == command_id
            replies.append((index, reply))
    return replies


def started(talk, text="Navigate to the car behind the grass", client="c1", now=0.0):
    outcome = talk.receive(text, client, now=now)
    assert isinstance(outcome, Dispatch)
    talk.dispatched(outcome.command_id, 10)
    return outcome.command_id


def without_total(reply):
    """A reply without what differs from one run to the next: its stamp and its total time."""
    timings = {k: v for k, v in reply["timings_ms"].items() if k != "total"}
    return {**reply, "stamp_ns": 0, "timings_ms": timings}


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
    assert outcome.message.command == parse("Navigate to the car behind the grass")
    assert outcome.message.goal_id is None and outcome.message.source == "gateway"
    talk.dispatched(outcome.command_id, 1_000_000_000)
    arrived = grounding(outcome.command_id, CLEAR, stamp_ns=1_004_000_000)
    assert talk.on_grounding(arrived, 0.01, describe) == {}
    replies = wire(talk.on_plan(plan(outcome.command_id, 1_006_000_000), 0.0125, describe))
    reply = replies[outcome.command_id]
    assert reply["status"] == "ok"
    assert reply["goal"] == {"id": "15", "probability": 0.7}
    assert reply["path"]["length_m"] == 5.0
    assert [c["id"] for c in reply["candidates"]] == ["16", "14"]
    assert reply["timings_ms"] == {"grounding": 4.0, "planning": 2.0, "total": 12.5}
    assert "object 15" in reply["message"] and talk.pending == {}


# --- arrival order: the answer depends on what arrived, never on the order -------------------------


@pytest.mark.parametrize("order", list(itertools.permutations(["grounding", "plan"])))
def test_grounding_and_plan_in_either_order_answer_ok_once(order):
    talk = Conversation()
    command_id = started(talk)
    replies = deliver(talk, command_id, order)
    assert [(index, reply["status"]) for index, reply in replies] == [(1, "ok")]
    reply = replies[0][1]
    assert reply["goal"] == {"id": "15", "probability": 0.7} and reply["path"]["length_m"] == 5.0
    assert reply["timings_ms"]["grounding"] == 4.0 and reply["timings_ms"]["planning"] == 2.0
    assert talk.pending == {} and talk.answered[command_id] == "ok"


def test_both_orders_give_the_same_reply():
    first, second = Conversation(), Conversation()
    a, b = started(first), started(second)
    ((_, ok_a),) = deliver(first, a, ["grounding", "plan"])
    ((_, ok_b),) = deliver(second, b, ["plan", "grounding"])
    assert without_total({**ok_a, "command_id": "x"}) == without_total({**ok_b, "command_id": "x"})


@pytest.mark.parametrize("order", list(itertools.permutations(["grounding", "error"])))
def test_planning_error_before_or_after_a_clear_grounding_answers_error(order):
    talk = Conversation()
    command_id = started(talk)
    replies = deliver(talk, command_id, order)
    # Nothing is decided before the grounding: it might have asked the person to choose.
    assert [(index, reply["status"]) for index, reply in replies] == [(1, "error")]
    assert replies[0][1]["message"] == "planning: no path to goal 15"
    assert replies[0][1]["goal"]["id"] == "15"  # what was grounded is still reported


@pytest.mark.parametrize(
    "order", [*itertools.permutations(["grounding_error", "plan"]), ("grounding_error",)]
)
def test_a_grounding_error_answers_at_once(order):
    talk = Conversation()
    command_id = started(talk)
    replies = deliver(talk, command_id, order)
    at = order.index("grounding_error")
    assert [(index, reply["status"]) for index, reply in replies] == [(at, "error")]
    assert replies[0][1]["message"] == "grounding: no world model yet"


@pytest.mark.parametrize(
    "order",
    [
        *itertools.permutations(["grounding", "plan"]),
        *itertools.permutations(["grounding", "error"]),
        *itertools.permutations(["grounding", "plan", "error"]),
    ],
)
def test_an_ambiguous_grounding_asks_whatever_planning_already_said(order):
    talk = Conversation(ConversationSettings(clarify_ratio=0.8))
    command_id = started(talk, "Navigate to the car near the grass")
    replies = deliver(talk, command_id, order, distribution=CLOSE)
    assert [(index, reply["status"]) for index, reply in replies] == [(order.index("grounding"), "clarify")]
    assert [c["id"] for c in replies[0][1]["candidates"]] == ["17", "18", "14"]
    assert talk.clarifications["c1"].command_id == command_id


@pytest.mark.parametrize("order", list(itertools.permutations(["grounding", "plan"])))
def test_clarify_answered_by_a_forced_goal_in_either_order(order):
    talk = Conversation(ConversationSettings(clarify_ratio=0.8))
    first = started(talk, "Navigate to the car near the grass")
    deliver(talk, first, ["plan", "grounding"], distribution=CLOSE)
    answer = talk.receive("the second one", "c1", now=1.0)
    assert isinstance(answer, Dispatch) and answer.message.goal_id == "18"
    # Grounding conditioned on the choice may still find the two close; the person has chosen.
    forced = scored(("18", 0.5), ("17", 0.5))
    replies = deliver(talk, answer.command_id, order, distribution=forced, now=1.2)
    assert [(index, reply["status"]) for index, reply in replies] == [(1, "ok")]
    assert replies[0][1]["goal"]["id"] == "18"
    assert replies[0][1]["text"] == "Navigate to the car near the grass"
    assert "c1" not in talk.clarifications


@pytest.mark.parametrize(
    "order",
    [
        ["grounding", "grounding", "plan", "plan"],
        ["plan", "plan", "grounding", "grounding"],
        ["plan", "error", "error", "grounding", "plan"],
    ],
)
def test_duplicates_are_ignored_and_the_command_answered_once(order, caplog):
    talk = Conversation()
    command_id = started(talk)
    with caplog.at_level(logging.DEBUG, logger="tbsnav.gateway"):
        replies = deliver(talk, command_id, order)
    assert [reply["status"] for _, reply in replies] == ["ok"]
    ignored = [r.getMessage() for r in caplog.records if "ignored" in r.getMessage()]
    duplicates = len(order) - len(set(order))
    assert len(ignored) == duplicates and all(command_id in line for line in ignored)


@pytest.mark.parametrize("late", ["grounding", "plan", "error", "grounding_error"])
def test_late_messages_after_an_answer_or_a_timeout_are_ignored_with_one_debug_line(late, caplog):
    talk = Conversation(ConversationSettings(deadline_s=1.0))
    answered = started(talk)
    deliver(talk, answered, ["grounding", "plan"])
    timed_out = started(talk, now=0.1)
    assert talk.expire(1.2)[timed_out].status == "timeout"
    for command_id, status in ((answered, "ok"), (timed_out, "timeout")):
        caplog.clear()
        with caplog.at_level(logging.DEBUG, logger="tbsnav.gateway"):
            assert deliver(talk, command_id, [late], now=2.0) == []
        (line,) = [r.getMessage() for r in caplog.records]
        assert command_id in line and "late" in line and f"already answered {status}" in line
    assert talk.pending == {}


def test_messages_about_unknown_commands_are_ignored():
    talk = Conversation()
    assert deliver(talk, "f" * 32, ["plan", "grounding", "error"]) == []
    assert talk.on_error(msgspec.structs.replace(error("x"), command_id=None), 0.0, describe) == {}
    assert talk.pending == {} and not talk.answered


def test_memory_stays_bounded():
    talk = Conversation(ConversationSettings(remembered=3, max_clarifications=2, clarify_ratio=0.8))
    ids = [started(talk, now=i) for i in range(5)]
    for command_id in ids:
        deliver(talk, command_id, ["plan", "grounding"])
    assert list(talk.answered) == ids[2:]
    assert deliver(talk, ids[0], ["plan"]) == []  # forgotten, still ignored
    for client in ("a", "b", "c"):
        deliver(talk, started(talk, "Navigate to the car", client), ["grounding"], distribution=CLOSE)
    assert list(talk.clarifications) == ["b", "c"]


def test_clarify_then_answer_then_ok():
    talk = Conversation(ConversationSettings(clarify_ratio=0.8))
    first = talk.receive("Navigate to the car near the grass", "c1", now=0.0)
    replies = wire(talk.on_grounding(grounding(first.command_id, CLOSE, stamp_ns=1), 0.0, describe))
    clarify = replies[first.command_id]
    assert clarify["status"] == "clarify"
    assert [c["index"] for c in clarify["candidates"]] == [1, 2, 3]
    assert "Which car do you mean?" in clarify["message"]
    # Another client is not answering that question.
    assert isinstance(talk.receive("2", "c2", now=1.0), Reply)
    answer = talk.receive("2", "c1", now=1.0)
    assert isinstance(answer, Dispatch) and answer.message.goal_id == "18"
    assert answer.message.text == "Navigate to the car near the grass"
    forced = scored(("18", 1.0))
    assert talk.on_grounding(grounding(answer.command_id, forced, stamp_ns=2), 1.1, describe) == {}
    assert talk.on_plan(plan(answer.command_id, 3), 1.2, describe)[answer.command_id].status == "ok"


def test_clarification_expires_and_a_new_command_replaces_it():
    talk = Conversation(ConversationSettings(clarify_ttl_s=10))
    first = talk.receive("Navigate to the car", "c1", now=0.0)
    close = scored(("17", 0.5), ("18", 0.5))
    talk.on_grounding(grounding(first.command_id, close, stamp_ns=1), 0.0, describe)
    late = talk.receive("1", "c1", now=11.0)
    assert isinstance(late, Reply) and late.message.status == "error"  # "1" is not a command


@pytest.mark.parametrize("text", ["2", "the first one", "#3", "second", "object 15"])
def test_an_answer_with_no_question_open_says_there_is_no_question(text):
    talk = Conversation(ConversationSettings())
    reply = talk.receive(text, "c1", now=0.0)
    assert isinstance(reply, Reply) and reply.message.status == "error"
    assert "no question to answer" in reply.message.message and "syntax error" not in reply.message.message
    assert f"{text!r} would answer one" in reply.message.message  # quoted once


def test_an_answer_after_the_question_expired_says_so():
    talk = Conversation(ConversationSettings(clarify_ttl_s=10))
    first = talk.receive("Navigate to the car", "c1", now=0.0)
    talk.on_grounding(
        grounding(first.command_id, scored(("17", 0.5), ("18", 0.5)), stamp_ns=1), 0.0, describe
    )
    late = talk.receive("1", "c1", now=11.0)
    assert "no question to answer" in late.message.message and "expired" in late.message.message


def test_an_answer_naming_none_of_the_choices_keeps_the_question_open():
    talk = Conversation(ConversationSettings(clarify_ratio=0.8))
    first = talk.receive("Navigate to the car near the grass", "c1", now=0.0)
    talk.on_grounding(grounding(first.command_id, CLOSE, stamp_ns=1), 0.0, describe)
    wrong = talk.receive("7", "c1", now=1.0)
    assert isinstance(wrong, Reply) and "none of the choices: answer 1 to 3" in wrong.message.message
    assert isinstance(talk.receive("2", "c1", now=2.0), Dispatch)


def test_a_mistyped_command_is_still_a_syntax_error():
    reply = Conversation(ConversationSettings()).receive(
        "navigate to the car behnid the grass", "c1", now=0.0
    )
    assert "no question" not in reply.message.message and "behnid" in reply.message.message


def test_expired_clarifications_are_dropped_by_the_clock():
    talk = Conversation(ConversationSettings(clarify_ttl_s=10))
    for client, now in (("a", 0.0), ("b", 5.0)):
        deliver(talk, started(talk, "Navigate to the car", client, now), ["grounding"], CLOSE, now)
    talk.expire(12.0)
    assert list(talk.clarifications) == ["b"]


def test_syntax_errors_are_answered_at_once():
    talk = Conversation()
    typo = talk.receive("Navigate to the car behnid the grass", "c1", now=0.0)
    assert isinstance(typo, Reply) and typo.message.status == "error"
    assert "did you mean 'behind'" in typo.message.message
    assert wire({"typo": typo.message})["typo"]["goal"] is None
    assert talk.pending == {} and talk.searches == {}


def search_result(command_id, ended="found", found=True):
    return messages.SearchResult(
        stamp_ns=9,
        source="executive",
        command_id=command_id,
        found=messages.FoundObject("t3", "Person", 0.81, [14.0, 20.0]) if found else None,
        waypoints=[[12.0, 0.0], [5.0, 17.0]],
        length_m=20.0,
        covered=0.9,
        steps=3,
        ended=ended,
        message="found a person, object t3, behind building t1, p = 0.81, after 20 m"
        if found
        else "search cancelled after 20 m; 90% of the area behind building t1 searched, no person found",
    )


def test_a_search_goes_to_the_executive_and_its_result_is_the_answer():
    talk = Conversation(services=["perception", "executive"])
    talk.liveliness("executive", True)
    search = talk.receive("Search for the person behind the building", "c1", now=0.0)
    assert isinstance(search, SearchDispatch) and talk.pending == {}
    assert search.message.command == parse("Search for the person behind the building")
    assert search.message.client == "c1" and list(talk.searches) == [search.command_id]
    # Its deadline is the search's, not a command's: the clock of navigate leaves it alone.
    assert talk.expire(60.0) == {}
    assert talk.on_search_result(search_result("someone-else"), 1.0) == {}
    reply = wire(talk.on_search_result(search_result(search.command_id), 30.0))[search.command_id]
    assert reply["status"] == "ok" and reply["action"] == "search"
    assert reply["message"] == "Found a person, object t3, behind building t1, p = 0.81, after 20 m."
    assert reply["goal"] == {"id": "t3", "probability": 0.81}
    assert reply["path"]["length_m"] == 20.0 and talk.searches == {}
    assert talk.on_search_result(search_result(search.command_id), 31.0) == {}  # answered once


def test_a_cancelled_search_answers_an_error_and_a_lost_one_times_out():
    talk = Conversation(ConversationSettings(search_deadline_s=100.0), services=["executive"])
    talk.liveliness("executive", True)
    first = talk.receive("search for the person", "c1", now=0.0)
    second = talk.receive("search for the car", "c2", now=1.0)
    talk.liveliness("executive", False)
    cancelled = wire(talk.on_search_result(search_result(first.command_id, "cancelled", found=False), 2.0))
    assert cancelled[first.command_id]["status"] == "error"
    assert cancelled[first.command_id]["message"].startswith("Search cancelled after 20 m")
    lost = wire(talk.expire(101.0))[second.command_id]
    assert lost["status"] == "timeout" and lost["stage"] == "executive"
    assert "not alive when sent: none; not alive at the deadline: executive" in lost["message"]


def test_in_the_loop_navigate_goes_to_the_executive_and_a_lost_executive_answers_at_once():
    talk = Conversation(ConversationSettings(in_the_loop=True), services=["executive"])
    talk.liveliness("executive", True)
    going = talk.receive("navigate to the car behind the building", "c1", now=0.0)
    assert isinstance(going, SearchDispatch) and going.message.command.action == "navigate"
    done = msgspec.structs.replace(search_result(going.command_id), ended="reached")
    reply = wire(talk.on_search_result(done, 5.0))[going.command_id]
    assert reply["status"] == "ok" and reply["action"] == "navigate"
    # Killed while it drives and started again: the command it had is answered, not left to its deadline.
    again = talk.receive("observe the car", "c2", now=6.0)
    assert talk.liveliness("planning", False) == {} and talk.liveliness("executive", False) == {}
    answers = wire(talk.liveliness("executive", True))
    assert list(answers) == [again.command_id] and answers[again.command_id]["status"] == "error"
    assert "the executive stopped while it drove this command" in answers[again.command_id]["message"]
    assert talk.searches == {} and talk.expire(1000.0) == {}
    # Not in the loop, a navigate is grounded and planned as always.
    assert not isinstance(Conversation().receive("navigate to the car", "c3", now=0.0), SearchDispatch)


def view(command_id):
    return messages.View(
        stamp_ns=5,
        source="planning",
        command_id=command_id,
        target="15",
        pose=messages.Pose(12.0, 3.0, 1.5),
        visible_fraction=0.5,
        distance_m=3.8,
        straight_fraction=0.0,
        standoff_m=4.0,
        reason="sees 50% of car 15's outline from 3.8 m, the best view within 4 m",
    )


@pytest.mark.parametrize("view_first", [True, False])
def test_an_observe_is_answered_once_its_plan_and_view_are_in(view_first):
    talk = Conversation()
    sent = talk.receive("observe the car", "c1", now=0.0)
    assert isinstance(sent, Dispatch)
    assert talk.on_grounding(grounding(sent.command_id, CLEAR), 0.1, describe) == {}
    first, second = (view, plan) if view_first else (plan, view)
    handlers = {view: talk.on_view, plan: talk.on_plan}
    assert handlers[first](first(sent.command_id), 0.2, describe) == {}
    reply = wire(handlers[second](second(sent.command_id), 0.3, describe))[sent.command_id]
    assert reply["status"] == "ok" and reply["action"] == "observe"
    assert reply["message"].startswith("Observing object 15 — object 15, p = 0.70 — from (12.0, 3.0)")
    assert "sees 50% of car 15's outline from 3.8 m" in reply["message"]


def test_an_observe_whose_view_never_comes_times_out_waiting_for_planning():
    talk = Conversation(ConversationSettings(deadline_s=1.0))
    sent = talk.receive("observe the car", "c1", now=0.0)
    talk.on_grounding(grounding(sent.command_id, CLEAR), 0.1, describe)
    talk.on_plan(plan(sent.command_id), 0.2, describe)
    reply = wire(talk.expire(2.0))[sent.command_id]
    assert reply["status"] == "timeout" and reply["missing_messages"] == ["plan"]


def test_errors_from_services_answer_their_command_only():
    talk = Conversation()
    a = talk.receive("Navigate to the car", "c1", now=0.0)
    b = talk.receive("Navigate to the building", "c2", now=0.0)
    replies = wire(talk.on_error(error(a.command_id, "grounding", "no world model yet"), 0.1, describe))
    assert list(replies) == [a.command_id]
    assert replies[a.command_id]["message"] == "grounding: no world model yet"
    assert list(talk.pending) == [b.command_id]


# --- timeouts --------------------------------------------------------------------------------------

SERVICES = ["perception", "planning", "grounding"]


def test_timeouts_say_what_was_missing_and_who_was_not_alive(caplog):
    talk = Conversation(ConversationSettings(deadline_s=2.0), services=SERVICES)
    talk.liveliness_settles_at(10.0)  # as a gateway just started: a missing token may be one not yet seen
    for name in SERVICES:
        talk.liveliness(name, True)
    a = started(talk, "Navigate to the car", now=0.0)
    talk.liveliness("grounding", False)
    b = started(talk, "Navigate to the building", now=1.0)
    c = started(talk, "Navigate to the tree", now=1.5)
    deliver(talk, a, ["grounding"], now=0.5)
    deliver(talk, c, ["plan"], now=1.6)
    talk.liveliness("planning", False)
    assert talk.expire(1.9) == {}
    with caplog.at_level(logging.WARNING, logger="tbsnav.gateway"):
        replies = wire(talk.expire(2.5))
    reply = replies[a]
    assert list(replies) == [a] and reply["status"] == "timeout"
    assert reply["stage"] == "planning" and reply["missing_messages"] == ["plan"]
    assert reply["missing_services_at_send"] == [] and reply["missing_services"] == ["planning", "grounding"]
    assert reply["message"] == (
        "no answer within 2 s: grounded, but no plan from planning yet; "
        "not alive when sent: none; not alive at the deadline: planning, grounding"
    )
    (line,) = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert a in line.getMessage() and "timed out" in line.getMessage()
    talk.liveliness("planning", True)
    later = wire(talk.expire(3.6))
    assert later[b]["stage"] == "grounding" and later[b]["missing_messages"] == ["grounding", "plan"]
    assert later[b]["missing_services_at_send"] == ["grounding"]
    assert later[b]["missing_services"] == ["grounding"]
    assert "no grounding yet" in later[b]["message"]
    assert later[c]["missing_messages"] == ["grounding"]
    assert "a plan arrived, but its grounding did not" in later[c]["message"]
    assert talk.pending == {}


def test_a_held_planning_error_is_the_answer_at_the_deadline_if_the_grounding_never_comes():
    talk = Conversation(ConversationSettings(deadline_s=1.0))
    command_id = started(talk)
    assert deliver(talk, command_id, ["error"]) == []
    reply = wire(talk.expire(1.5))[command_id]
    assert reply["status"] == "error"
    assert reply["message"] == "planning: no path to goal 15 (its grounding never arrived)"


def test_a_commands_life_is_logged_at_debug_level(caplog):
    talk = Conversation()
    with caplog.at_level(logging.DEBUG, logger="tbsnav.gateway"):
        command_id = started(talk)
        deliver(talk, command_id, ["plan", "grounding"], now=0.0125)
        talk.receive("x" * 5000, "c1", now=1.0)
    lines = [r.getMessage() for r in caplog.records]
    mine = [line for line in lines if command_id in line]
    assert [line.split(" ", 2)[2].split(":")[0].split(" ")[0] for line in mine] == [
        "from",
        "dispatched;",
        "plan",
        "answered",
    ]
    assert mine[-1] == f"command {command_id} answered ok in 12.5 ms"
    assert "waiting for grounding" in mine[2]
    assert "(5000 characters)" in lines[-2] and len(lines[-2]) < 300  # huge texts are cut in the log
    assert lines[-1].endswith("answered error at once")


def test_abandon_answers_everything_in_flight():
    talk = Conversation()
    a = talk.receive("Navigate to the car", "c1", now=0.0)
    replies = wire(talk.abandon("the gateway is shutting down", 0.5))
    assert replies[a.command_id]["status"] == "error" and talk.pending == {}
    assert replies[a.command_id]["timings_ms"]["total"] == 500.0


# --- replies that say what was asked; goals on unknown names are confirmed -------------------------


def _answered(text, fields):
    talk = Conversation()
    outcome = talk.receive(text, "c1", now=0.0)
    assert isinstance(outcome, Dispatch)
    talk.dispatched(outcome.command_id, 1)
    arrived = msgspec.structs.replace(grounding(outcome.command_id, CLEAR), **fields)
    replies = wire(talk.on_grounding(arrived, 0.01, describe))
    replies.update(wire(talk.on_plan(plan(outcome.command_id), 0.02, describe)))
    return talk, outcome.command_id, replies[outcome.command_id]


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("navigate quickly away from the building", "Navigating quickly away from object 15"),
        ("navigate behind the building", "Navigating behind object 15"),
        ("navigate around the building", "Navigating around object 15"),
        ("navigate to the car", "Navigating to object 15"),
    ],
)
def test_the_ok_reply_says_the_goal_relation_asked_for(text, words):
    """'away' is never answered 'to': the reply reads the relation of the goal as the person wrote it."""
    _talk, _id, reply = _answered(text, {})
    assert reply["status"] == "ok" and reply["message"].startswith(words), reply["message"]


def test_a_goal_on_a_name_no_object_carries_is_confirmed_first():
    """Grounding guessed the goal (p = 0.7, no close second): the person is asked, then it goes."""
    from common.labels import UNKNOWN_GOAL_WARNING

    talk, _id, reply = _answered("navigate to the bench", {"warnings": [UNKNOWN_GOAL_WARNING]})
    assert reply["status"] == "clarify"
    assert reply["message"].startswith(
        "No object is known to me as a bench; is it one of these? 1) object 15"
    )
    follow = talk.receive("1", "c1", now=0.1)
    assert isinstance(follow, Dispatch) and follow.message.goal_id == "15"


def test_words_not_understood_are_said_in_the_ok_reply():
    warning = "'red' in 'red car' is not understood; grounded as 'car'"
    _talk, _id, reply = _answered("navigate to the red car", {"warnings": [warning]})
    assert reply["status"] == "ok" and warning in reply["message"]


def test_a_clarify_says_which_words_were_not_understood():
    """'the red car' is ambiguous among cars: the question says that 'red' was not read."""
    warning = "'red' in 'red car' is not understood; grounded as 'car'"
    talk = Conversation()
    outcome = talk.receive("navigate to the red car", "c1", now=0.0)
    arrived = msgspec.structs.replace(grounding(outcome.command_id, CLOSE), warnings=[warning])
    reply = wire(talk.on_grounding(arrived, 0.01, describe))[outcome.command_id]
    assert reply["status"] == "clarify"
    assert reply["message"].endswith(
        "Answer with a number or an object id. " + warning[:1].upper() + warning[1:] + "."
    )


def test_two_warnings_read_as_two_sentences():
    first = "no object is labelled Truck; the answer has low confidence"
    second = "no object is labelled Hydrant; the answer has low confidence"
    _talk, _id, reply = _answered("navigate to the truck near the hydrant", {"warnings": [first, second]})
    assert reply["message"].endswith(
        " No object is labelled Truck; the answer has low confidence."
        " No object is labelled Hydrant; the answer has low confidence."
    )


def test_only_plausible_objects_are_offered():
    """A clarify lists no object far less likely than the first, an ok reply none far below the answer."""
    spread = scored(("17", 0.46), ("18", 0.44), ("14", 0.01))
    talk = Conversation(ConversationSettings(clarify_ratio=0.8))
    first = talk.receive("Navigate to the car near the grass", "c1", now=0.0)
    clarify = wire(talk.on_grounding(grounding(first.command_id, spread, stamp_ns=1), 0.0, describe))
    offered = clarify[first.command_id]["candidates"]
    assert [c["id"] for c in offered] == ["17", "18"]
    assert "p = 0.01" not in clarify[first.command_id]["message"]
    talk = Conversation()
    command_id = started(talk)
    sure = scored(("15", 0.95), ("16", 0.045), ("14", 0.005))
    replies = deliver(talk, command_id, ["grounding", "plan"], distribution=sure)
    assert [c["id"] for c in replies[0][1]["candidates"]] == []


# --- failure said at once, fair shares, a pose no path starts from -----------------------------------


def test_a_command_needing_a_service_known_not_alive_is_answered_at_once_naming_it():
    talk = Conversation(services=[*SERVICES, "executive"])
    for name in [*SERVICES, "executive"]:
        talk.liveliness(name, True)
    talk.liveliness("planning", False)
    reply = talk.receive("Navigate to the car", "c1", now=0.0)
    assert isinstance(reply, Reply) and talk.pending == {}
    answer = wire({reply.message.command_id: reply.message})[reply.message.command_id]
    assert answer["status"] == "error" and answer["stage"] == "planning"
    assert answer["missing_services"] == ["planning"]
    assert answer["message"].startswith("planning is not alive")
    talk.liveliness("grounding", False)
    both = talk.receive("Navigate to the car", "c1", now=0.1)
    assert isinstance(both, Reply) and both.message.message.startswith("planning and grounding are not alive")
    # A search needs the executive alone, which is alive.
    assert isinstance(talk.receive("search for the person", "c1", now=0.2), SearchDispatch)
    talk.liveliness("executive", False)
    search = talk.receive("search for the person", "c2", now=0.3)
    assert isinstance(search, Reply) and search.message.message.startswith("executive is not alive")
    # The others gone are named too: several at once is what a cut link to the robot looks like.
    assert "(also not alive: planning, grounding)" in search.message.message
    assert sorted(search.message.missing_services) == ["executive", "grounding", "planning"]
    # Perception is needed by the services, not by the gateway's answer: its absence refuses nothing.
    for name in SERVICES:
        talk.liveliness(name, name != "perception")
    assert isinstance(talk.receive("Navigate to the car", "c1", now=0.4), Dispatch)


def test_while_the_tokens_may_still_be_arriving_a_command_waits_instead():
    talk = Conversation(services=SERVICES)
    talk.liveliness_settles_at(1.0)
    assert isinstance(talk.receive("Navigate to the car", "c1", now=0.5), Dispatch)
    assert isinstance(talk.receive("Navigate to the car", "c1", now=1.5), Reply)


def test_each_client_has_a_share_of_commands_in_flight():
    talk = Conversation(ConversationSettings(max_pending_per_client=2))
    first = started(talk, client="flood")
    started(talk, client="flood")
    refused = talk.receive("Navigate to the car", "flood", now=0.1)
    assert isinstance(refused, Reply) and refused.message.status == "error"
    assert "2 commands of client 'flood' are still in flight" in refused.message.message
    assert isinstance(talk.receive("Navigate to the car", "other", now=0.1), Dispatch)
    deliver(talk, first, ["grounding", "plan"])
    assert isinstance(talk.receive("Navigate to the car", "flood", now=0.2), Dispatch)


def test_a_pose_no_path_starts_from_is_answered_as_such():
    talk = Conversation()
    problem = "the robot's pose (3.8, 4.6) is inside building 5: no path can start there"
    reply = talk.receive("Navigate to the car", "c1", now=0.0, pose_problem=problem)
    assert isinstance(reply, Reply) and reply.message.status == "error"
    assert reply.message.message == problem and talk.pending == {}


def _broken_describe(error):
    def describe(object_id):
        raise error

    return describe


def _arrivals(command_id, fault):
    """The messages about one command, with one of the answer's assumptions broken by ``fault``."""
    bad_pose = messages.Pose(10.0, 0.0, math.nan)  # a record built in-process is not checked
    events = {
        "describe raises ValueError": [("grounding", _broken_describe(ValueError("NaN")), None)],
        "describe raises KeyError": [("grounding", _broken_describe(KeyError(())), None)],
        "a grounding with no distribution": [
            (
                "grounding",
                describe,
                msgspec.structs.replace(grounding(command_id, CLEAR), goal_distribution=[]),
            )
        ],
        "a grounding with a NaN pose": [
            ("grounding", describe, msgspec.structs.replace(grounding(command_id, CLEAR), pose=bad_pose))
        ],
        "a plan with no numbers": [
            ("grounding", describe, None),
            ("plan", describe, msgspec.structs.replace(plan(command_id), length_m=math.nan, cost=math.inf)),
        ],
    }
    return events[fault]


@pytest.mark.parametrize(
    "fault",
    [
        "describe raises ValueError",
        "describe raises KeyError",
        "a grounding with no distribution",
        "a grounding with a NaN pose",
        "a plan with no numbers",
    ],
)
def test_an_answer_that_cannot_be_built_never_leaves_the_conversation_broken(fault):
    talk = Conversation(ConversationSettings(deadline_s=1.0))
    command_id = started(talk)
    answered = {}
    for kind, how, message in _arrivals(command_id, fault):
        if kind == "grounding":
            answered |= talk.on_grounding(message or grounding(command_id, CLEAR), 0.1, how)
        else:
            answered |= talk.on_plan(message or plan(command_id), 0.2, how)
    answered |= talk.on_plan(plan(command_id), 0.3, describe)
    answered |= talk.expire(2.0)
    assert list(answered) == [command_id] and talk.pending == {}
    # The next command is answered as ever, and the clock still gives timeouts.
    after = started(talk, now=3.0)
    assert deliver(talk, after, ["grounding", "plan"])[-1][1]["status"] == "ok"
    lost = started(talk, now=4.0)
    assert wire(talk.expire(5.5))[lost]["status"] == "timeout"


def test_a_timeout_with_everything_in_but_no_answer_is_still_a_timeout():
    talk = Conversation(ConversationSettings(deadline_s=1.0))
    command_id = started(talk)
    pending = talk.pending[command_id]
    pending.grounding, pending.plan = (
        grounding(command_id, CLEAR),
        plan(command_id),
    )  # as a failed answer left
    reply = wire(talk.expire(2.0))[command_id]
    assert reply["status"] == "timeout" and "no answer decided" in reply["message"]


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-messages.MAX_COORDINATE_M, messages.MAX_COORDINATE_M),
    y=st.floats(-messages.MAX_COORDINATE_M, messages.MAX_COORDINATE_M),
    yaw=st.floats(-messages.MAX_ANGLE_RAD, messages.MAX_ANGLE_RAD),
    length=st.floats(0, messages.MAX_LENGTH_M),
    cost=st.floats(0, messages.MAX_COST),
)
def test_every_pose_and_plan_the_messages_allow_is_described_and_answered(x, y, yaw, length, cost):
    payload = codec.encode(messages.RobotPose(stamp_ns=1, source="perception", x=x, y=y, yaw=yaw))
    pose = pose_from_message(codec.decode(payload, messages.RobotPose))
    words = describe_object(WORLD, pose, "15")
    assert words.startswith("the car ") and len(words) < 200
    talk = Conversation()
    command_id = started(talk)
    talk.on_grounding(grounding(command_id, CLEAR), 0.1, lambda i: describe_object(WORLD, pose, i))
    far = msgspec.structs.replace(plan(command_id), length_m=length, cost=cost)
    reply = wire(talk.on_plan(far, 0.2, lambda i: describe_object(WORLD, pose, i)))[command_id]
    assert reply["status"] == "ok" and len(reply["message"]) < 1000


def test_an_error_about_a_command_from_a_service_that_does_not_serve_it_changes_nothing():
    talk = Conversation()
    command_id = started(talk)
    for sender in ("recorder", "perception", "executive", "gateway"):
        assert talk.on_error(error(command_id, service=sender, message="FORGED"), 0.1, describe) == {}
    reply = deliver(talk, command_id, ["grounding", "plan"])[-1][1]
    assert reply["status"] == "ok" and "FORGED" not in reply["message"]
