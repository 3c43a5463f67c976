"""The gateway describes an object once per world and pose: the same candidates come back command after
command, and each description reads the whole world. Real Zenoh sessions."""

from __future__ import annotations

import msgspec
import pytest
from support import serving, wait_until
from test_world_consumers import GOOD, POSE, gateway_service, put, wait_for_seq

from services.gateway import service as gateway_module

pytestmark = pytest.mark.integration


def test_descriptions_are_kept_until_the_world_or_the_pose_changes(session_factory, keys, monkeypatch):
    made: list[str] = []
    describe = gateway_module.describe_object

    def counted(world, pose, object_id):
        made.append(object_id)
        return describe(world, pose, object_id)

    monkeypatch.setattr(gateway_module, "describe_object", counted)
    bus = session_factory()
    with serving(gateway_service(session_factory(), keys)) as service:
        put(bus, keys.world, GOOD)
        put(bus, keys.pose, POSE)
        wait_for_seq(service, 1)
        wait_until(lambda: service.latest.pose is not None, what="the pose taken")
        first = service.describe("15")
        assert first.startswith("the car ") and service.describe("15") == first
        assert service.describe("nope") == "object nope"
        assert made == ["15", "nope"]
        # The robot moved: the same object is described again, from where it is now.
        moved = msgspec.structs.replace(POSE, x=POSE.x + 6.0, stamp_ns=POSE.stamp_ns + 1)
        put(bus, keys.pose, moved)
        wait_until(lambda: service.latest.pose.x == moved.x, what="the new pose taken")
        assert service.describe("15") != first and made == ["15", "nope", "15"]
        # A new world (another seq, the same objects): described again too.
        put(bus, keys.world, msgspec.structs.replace(GOOD, seq=2))
        wait_for_seq(service, 2)
        service.describe("15")
        assert made == ["15", "nope", "15", "15"]
