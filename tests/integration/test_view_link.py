"""The views' link to the bus: it declares what deploy/system.toml says, hands on what comes, refuses junk."""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Iterator

import pytest
from recording_support import system_messages
from support import Inbox

from common import codec, messages
from common.bus import node as node_module
from common.system import load_system
from services.views.link import ViewLink

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("name", ["console", "foxglove"])
def test_each_view_declares_what_the_system_declares(name, session_factory, keys):
    link = ViewLink(session_factory(), keys, name, lambda kind, record: None, timeout=1.0)
    link.start()
    try:
        link.send("navigate to the car", f"{name}-test")  # asking the gateway is declared when first used
        participant = load_system().service(name)
        kinds = ("publishes", "subscribes", "asks", "watches")
        declared = {(kind, e.key) for kind in kinds for e in getattr(participant, kind)}
        assert link.declared == declared
        # A view listens and asks; the console may also stop the robot, as the chat's /stop does.
        assert [e.key for e in participant.publishes] == (["stop"] if name == "console" else [])
    finally:
        link.close()


def test_messages_and_liveliness_are_handed_on_and_junk_is_counted(session_factory, keys):
    delivered: queue.Queue = queue.Queue()
    link = ViewLink(session_factory(), keys, "console", lambda kind, record: delivered.put((kind, record)))
    link.start()
    other = session_factory()
    try:
        world = next(p for p in system_messages() if isinstance(p.message, messages.WorldModel))
        other.put(keys.world, b"\x93not a message")
        other.put(keys.world, world.payload)
        token = other.liveliness().declare_token(keys.alive("gateway"))
        got = [delivered.get(timeout=10) for _ in range(2)]
        assert ("world", world.message) in got and ("alive", ("gateway", True)) in got
        assert link.stats["malformed"] == 1  # the junk: refused in the callback, never handed on
        token.undeclare()
        assert delivered.get(timeout=10) == ("alive", ("gateway", False))
    finally:
        link.close()


def test_without_a_gateway_a_command_is_an_error_reply_from_the_view(session_factory, keys):
    link = ViewLink(session_factory(), keys, "console", lambda kind, record: None, timeout=1.0)
    reply = link.send("navigate to the car", "console-test")
    assert isinstance(reply, messages.CommandReply)
    assert reply.status == "error" and reply.source == "console"
    assert "the gateway is not reachable" in reply.message
    assert "the router is there, but no gateway answers" in reply.message  # it says which is missing
    assert reply.text == "navigate to the car"
    # Text the gateway would refuse anyway is refused before it is sent.
    reply = link.send("x" * 100_001, "console-test")
    assert reply.status == "error" and reply.message.startswith("not sent")
    link.close()


def test_a_view_started_on_a_running_system_gets_the_current_world_and_pose(session_factory, keys):
    perception = session_factory()
    world = next(p for p in system_messages() if isinstance(p.message, messages.WorldModel))
    pose = next(p for p in system_messages() if isinstance(p.message, messages.RobotPose))
    answers = {keys.world: world.payload, keys.pose: pose.payload}
    queryables = [
        perception.declare_queryable(key, lambda query, key=key: query.reply(key, answers[key]))
        for key in answers
    ]
    delivered: queue.Queue = queue.Queue()
    link = ViewLink(session_factory(), keys, "foxglove", lambda kind, record: delivered.put((kind, record)))
    try:
        link.start()
        got = [delivered.get(timeout=10) for _ in range(2)]
        assert sorted(kind for kind, _ in got) == ["pose", "world"]
        assert dict(got)["world"] == world.message and dict(got)["pose"] == pose.message
        assert codec.encode(dict(got)["pose"]) == pose.payload
    finally:
        link.close()
        for queryable in queryables:
            queryable.undeclare()


def test_the_consoles_stop_is_a_stop_of_the_pages_client(session_factory, keys):
    stops = Inbox(session_factory(), keys.stop, messages.Stop)
    link = ViewLink(session_factory(), keys, "console", lambda kind, record: None)
    try:
        link.stop("console-page1")
        stop = stops.next()
        assert (stop.client, stop.source) == ("console-page1", "console")
    finally:
        link.close()


@contextlib.contextmanager
def late_gateway(session, keys, delay_s: float = 1.5) -> Iterator[None]:
    """A gateway that answers every command ``ok`` after ``delay_s``."""
    timers: list[threading.Timer] = []

    def answer_late(query) -> None:
        request = codec.decode(query.payload.to_bytes(), messages.CommandRequest)
        reply = messages.CommandReply(
            stamp_ns=codec.now_ns(),
            source="gateway",
            status="ok",
            message="answered",
            command_id="c",
            text=request.text,
        )

        def answer() -> None:
            with query:  # leaving it ends the query (a query held open would end only at its timeout)
                query.reply(keys.gateway_command, codec.encode(reply))

        timer = threading.Timer(delay_s, answer)
        timers.append(timer)
        timer.start()

    queryable = session.declare_queryable(keys.gateway_command, answer_late)
    try:
        yield
    finally:
        for timer in timers:
            timer.join()
        queryable.undeclare()


def test_a_search_waits_for_its_answer_longer_than_any_other_command(session_factory, keys):
    """A gateway that answers after 1.5 s: too late for a command (0.5 s), in time for a search."""
    link = ViewLink(
        session_factory(), keys, "console", lambda kind, record: None, timeout=0.5, search_timeout=30
    )
    with late_gateway(session_factory(), keys):
        try:
            # The search first: no late answer of the other query is still under way while it waits.
            search = link.send("search for the person behind the building", "console-test")
            assert (search.status, search.message, search.source) == ("ok", "answered", "gateway"), search
            navigate = link.send("navigate to the car", "console-test")
            assert navigate.status == "error" and "did not answer within 0.5 s" in navigate.message, navigate
        finally:
            link.close()


def test_a_text_its_sender_has_read_is_not_parsed_again_on_the_way_out(session_factory, keys, monkeypatch):
    """The console and the chat read a line once (is it a search?) and say so: the link takes their word."""

    def no_second_reading(text: str) -> bool:
        raise AssertionError(f"{text!r} parsed again")

    monkeypatch.setattr(node_module, "is_search", no_second_reading)
    link = ViewLink(
        session_factory(), keys, "console", lambda kind, record: None, timeout=0.5, search_timeout=30
    )
    with late_gateway(session_factory(), keys):
        try:
            search = link.send("search for the person behind the building", "console-test", search=True)
            assert search.status == "ok", search
            # Told it is no search, the link waits as for any command (the text is not looked at).
            told = link.send("search for the person behind the building", "console-test", search=False)
            assert told.status == "error" and "did not answer within 0.5 s" in told.message, told
        finally:
            link.close()
