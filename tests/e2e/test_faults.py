"""Faults and floods on the running system: no message poisons a service, a flood from one client does
not starve another, and a pose no path starts from is said as such."""

from __future__ import annotations

import math
import queue
import uuid

import msgpack
import msgspec
import pytest
from support import wait_until

import schemas
from common import codec, messages
from common.fair import share_of
from common.keys import Keys
from common.tbs import parse

pytestmark = pytest.mark.e2e

COMMAND = "Navigate to Building right of Traffic Cone"
HOME = messages.RobotPose(stamp_ns=1, source="test", x=10.0, y=0.0, yaw=math.pi / 2)


def _errors(session, keys: Keys) -> queue.Queue[messages.ServiceError]:
    seen: queue.Queue[messages.ServiceError] = queue.Queue()
    session.declare_subscriber(
        keys.error_all, lambda s: seen.put(codec.decode(s.payload.to_bytes(), messages.ServiceError))
    )
    return seen


def _drain(inbox: queue.Queue) -> list:
    items = []
    while not inbox.empty():
        items.append(inbox.get_nowait())
    return items


def test_a_pose_beyond_the_ranges_is_refused_where_decoded_and_the_next_command_answered(system, session):
    keys = Keys(system.robot)
    errors = _errors(session, keys)
    client = system.client(session)
    poison = {"schema": schemas.ROBOT_POSE, "stamp_ns": codec.now_ns(), "source": "perception"}
    session.put(keys.pose, msgpack.packb({**poison, "x": 10.0, "y": 0.0, "yaw": 1e308}))
    session.put(keys.pose, msgpack.packb({**poison, "x": 1e308, "y": 0.0, "yaw": 0.0}))
    said: list[messages.ServiceError] = []
    wait_until(
        lambda: (
            said.extend(_drain(errors))
            or {e.service for e in said if e.reason == "malformed" and "yaw: expected" in e.message}
            >= {"gateway", "grounding"}
        ),
        timeout=20,
        what="the gateway and grounding refusing the pose",
    )
    assert all(len(e.message) < 400 for e in said), said  # no 309-digit numbers
    assert client.send(COMMAND).status == "ok"
    assert client.send(COMMAND).status == "ok"  # and the one after: nothing was left broken
    assert "Traceback" not in system.log("gateway")


def test_a_pose_inside_a_building_is_answered_as_such(system, session):
    keys = Keys(system.robot)
    client = system.client(session)
    inside = msgspec.structs.replace(HOME, x=3.8, y=4.6, stamp_ns=codec.now_ns())
    session.put(keys.pose_set, codec.encode(inside))
    try:
        # The gateway says so at once, once the new pose has reached it (planning, if it has the pose
        # first, says the same in its own words: never a clarify).
        said = "the robot's pose (3.8, 4.6) is inside building 5: no path can start there"
        reply = wait_until(
            lambda: (r := client.send(COMMAND)).message.startswith(said) and r, timeout=20, what="the refusal"
        )
        assert reply.status == "error" and reply.goal is None  # answered before anything was sent
    finally:
        session.put(keys.pose_set, codec.encode(HOME))
    wait_until(lambda: client.send(COMMAND).status == "ok", timeout=20, what="the robot back home")


def test_a_flood_of_commands_from_one_client_waits_behind_itself(system, session):
    keys = Keys(system.robot)
    errors = _errors(session, keys)
    flooded: queue.Queue[str] = queue.Queue()
    session.declare_subscriber(
        keys.grounding,
        lambda s: (
            flooded.put(g.command_id)
            if (g := codec.decode(s.payload.to_bytes(), messages.Grounding)).share == share_of("flood")
            else None
        ),
    )
    client = system.client(session)
    assert client.send(COMMAND).status == "ok"
    command = parse("Navigate around the building to the car left of the fire hydrant")
    far = codec.now_ns() + 600 * 10**9
    for _ in range(1000):
        forged = messages.Command(
            stamp_ns=codec.now_ns(), source="gateway", command_id=uuid.uuid4().hex, client="flood",
            text="x", command=command, deadline_ns=far,
        )  # fmt: skip
        session.put(keys.command, codec.encode(forged))
    reply = client.send(COMMAND)
    served_before = flooded.qsize()
    assert reply.status == "ok", reply
    # Grounding took the other client's command in its turn, not after the flood: of the flood's commands
    # only a few were taken before it, and most of the rest refused (64 may wait per client), at once.
    assert served_before <= 64
    refused = wait_until(
        lambda: (
            len([e for e in _drain_into(errors) if e.reason == "overloaded" and "'flood'" in e.message])
            >= 900 - 64
        ),
        timeout=30,
        what="the flood refused",
    )
    assert refused


_SEEN: list[messages.ServiceError] = []


def _drain_into(errors: queue.Queue[messages.ServiceError]) -> list[messages.ServiceError]:
    _SEEN.extend(_drain(errors))
    return _SEEN
