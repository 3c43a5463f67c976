"""The executive over real Zenoh sessions, with the perception service driving a sensed robot: a search
runs to its answer, progress on its own key; a navigate runs in the same loop; garbage and a Stop are
answered (a Stop with home drives the robot back) and the service serves on."""

from __future__ import annotations

import uuid

import pytest
from support import REPO, Inbox, serving, wait_until

import schemas
from common import codec, messages
from common.bus import Node
from common.scene import load_scene
from common.system import Endpoint, Participant
from common.tbs import parse
from services.executive.service import ExecutiveService
from services.perception.sensing import Perceiver
from services.perception.service import PerceptionService

pytestmark = pytest.mark.integration

NOBODY = REPO / "tests" / "data" / "actions" / "nobody_behind_building.json"

CLIENT = Participant(
    name="tester",
    module=None,
    publishes=(Endpoint("search", schema=schemas.SEARCH_REQUEST), Endpoint("stop", schema=schemas.STOP)),
    is_service=False,
)


@pytest.fixture
def bus(session_factory, keys):
    perception = PerceptionService(session_factory(), keys, Perceiver(load_scene(NOBODY), sensed=True))
    with serving(perception), serving(ExecutiveService(session_factory(), keys, speed_mps=10.0)) as executive:
        client = Node(session_factory(), keys, declaration=CLIENT)
        publishers = {name: client.publisher(name) for name in ("search", "stop")}
        wait_until(
            lambda: all(p._publisher.matching_status.matching for p in publishers.values()), what="match"
        )
        yield executive, publishers


def request(text: str) -> messages.SearchRequest:
    return messages.SearchRequest(
        stamp_ns=codec.now_ns(),
        source="tester",
        command_id=f"s-{uuid.uuid4().hex[:8]}",
        client="tester",
        text=text,
        command=parse(text),
    )


def test_a_search_drives_the_robot_and_answers_after_garbage(bus, session_factory, keys):
    _, publishers = bus
    listener = session_factory()
    errors = Inbox(listener, keys.error("executive"), messages.ServiceError)
    results = Inbox(listener, keys.search_result, messages.SearchResult)
    progress = Inbox(listener, keys.search_progress, messages.SearchProgress)
    poses = Inbox(listener, keys.pose, messages.RobotPose)
    listener.put(keys.search, b"\x93not a search")
    assert errors.next().reason == "malformed"

    sent = request("search for the person behind the building")
    publishers["search"].put(sent)
    first = progress.next(lambda p: p.command_id == sent.command_id, timeout=30)
    assert first.step == 1 and first.client == "tester" and first.driven_m > 0
    result = results.next(lambda r: r.command_id == sent.command_id, timeout=60)
    assert result.ended == "covered" and result.found is None and result.covered >= 0.95
    assert result.message.startswith(f"searched {result.covered:.0%} of the area behind building ")
    # Perception moved the robot to where the search says it ended.
    end = result.waypoints[-1]
    poses.next(lambda p: abs(p.x - end[0]) < 1e-3 and abs(p.y - end[1]) < 1e-3, timeout=10)
    assert result.length_m > 10


def test_a_navigate_runs_in_the_loop_a_stop_ends_a_search_and_home_drives_back(bus, session_factory, keys):
    _, publishers = bus
    results = Inbox(session_factory(), keys.search_result, messages.SearchResult)
    poses = Inbox(session_factory(), keys.pose, messages.RobotPose)
    start = load_scene(NOBODY).robot
    going = request("navigate to the car")
    publishers["search"].put(going)
    reached = results.next(lambda r: r.command_id == going.command_id, timeout=60)
    assert reached.ended == "reached" and reached.found is not None, reached.message
    assert reached.message.startswith(f"reached car {reached.found.id}") and reached.length_m > 5

    progress = Inbox(session_factory(), keys.search_progress, messages.SearchProgress)
    long = request("search for the fire hydrant")
    publishers["search"].put(long)
    progress.next(lambda p: p.command_id == long.command_id, timeout=30)
    publishers["stop"].put(messages.Stop(stamp_ns=codec.now_ns(), source="tester", client="tester"))
    stopped = results.next(lambda r: r.command_id == long.command_id, timeout=30)
    assert stopped.ended == "cancelled" and stopped.message.startswith("search cancelled after ")

    publishers["stop"].put(
        messages.Stop(stamp_ns=codec.now_ns(), source="tester", client="tester", home=True)
    )
    poses.next(lambda p: abs(p.x - start.x) < 0.05 and abs(p.y - start.y) < 0.05, timeout=30)
