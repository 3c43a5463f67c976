"""A service's start over real Zenoh: required followed values before the token, or a clear error."""

from __future__ import annotations

import threading

import pytest
from support import bus_flags, run_tbsnav, serving, wait_until

import schemas
from common import messages
from common.bus import Responder, Service, StartError
from common.system import Endpoint, Participant

pytestmark = pytest.mark.integration

FOLLOWER = Participant(
    name="follower",
    module=None,
    subscribes=(Endpoint("world", schema=schemas.WORLD_MODEL), Endpoint("pose", schema=schemas.ROBOT_POSE)),
    asks=(Endpoint("world", reply=schemas.WORLD_MODEL),),
)

ANSWERER = Participant(name="answerer", module=None, answers=(Endpoint("world", reply=schemas.WORLD_MODEL),))

WORLD = messages.WorldModel(
    stamp_ns=1, source="answerer", seq=7, mode="oracle", bounds=[0, 0, 1, 1], objects=[]
)


class Follower(Service):
    """Follows the world and keeps what arrived."""

    name = "follower"

    def __init__(self, session, keys) -> None:
        super().__init__(session, keys, declaration=FOLLOWER)
        self.worlds: list[messages.WorldModel] = []
        self.poses: list[messages.RobotPose] = []
        self.token_after: list[int] = []

    def declare(self) -> None:
        self.follow("world", self.worlds.append)
        self.subscribe("pose", self.poses.append)

    def on_start(self) -> None:
        # What the service holds just before its token goes up.
        self.token_after = [m.seq for m in self.worlds]


class Answerer(Service):
    """Answers world queries, as perception does."""

    name = "answerer"

    def __init__(self, session, keys) -> None:
        super().__init__(session, keys, declaration=ANSWERER)

    def declare(self) -> None:
        self.answer("world", self.on_world)

    def on_world(self, request: None, responder: Responder) -> messages.WorldModel:
        return WORLD


def tokens(session, keys) -> set[str]:
    return {str(reply.ok.key_expr) for reply in session.liveliness().get(keys.alive_all, timeout=2)}


def test_a_required_value_arriving_late_is_waited_for_before_the_token(session_factory, keys):
    follower = Follower(session_factory(), keys)
    follower.start_timeout_s = 30.0
    failures: list[BaseException] = []

    def start() -> None:
        try:
            follower.start()
        except BaseException as error:  # handed to the test thread
            failures.append(error)

    starting = threading.Thread(target=start, daemon=True)
    starting.start()
    observer = session_factory()
    # Nobody answers yet: the follower keeps asking and has no token.
    starting.join(timeout=0.5)
    assert starting.is_alive() and keys.alive("follower") not in tokens(observer, keys)
    with serving(Answerer(session_factory(), keys)):
        starting.join(timeout=20)
        assert not starting.is_alive() and not failures, failures
    assert follower.token_after == [7]
    assert keys.alive("follower") in tokens(observer, keys)
    follower.stop()


def test_a_required_value_that_never_comes_fails_naming_it(session_factory, keys):
    follower = Follower(session_factory(), keys)
    follower.start_timeout_s = 0.5
    with pytest.raises(StartError) as failed:
        follower.start()
    message = str(failed.value)
    assert message.startswith("gave up after 0.5 s waiting for the latest WorldModel on " + keys.world)
    assert message.endswith("is perception running?")
    assert keys.alive("follower") not in tokens(session_factory(), keys)
    follower.stop()


def test_without_a_deadline_the_service_starts_after_one_try(session_factory, keys):
    follower = Follower(session_factory(), keys)
    follower.follow_timeout_s = 0.1
    follower.start()
    assert follower.token_after == []
    wait_until(lambda: keys.alive("follower") in tokens(session_factory(), keys), what="the token")
    follower.stop()


def test_a_service_process_without_perception_exits_one_naming_what_is_missing(router_endpoint, keys):
    result = run_tbsnav(["grounding", *bus_flags(router_endpoint, keys.robot), "--start-timeout", "1"])
    assert result.returncode == 1, result.stderr
    assert result.stderr.strip().splitlines()[-1] == (
        f"tbsnav grounding: gave up after 1 s waiting for the latest WorldModel on {keys.world} "
        "(last try: unreachable); is perception running?"
    )
    assert "Traceback" not in result.stderr
