"""``tbsnav up --record``: the recording of a run holds every command, grounding, plan and reply of it."""

from __future__ import annotations

import pytest
from support import wait_until

from common import codec, messages
from common.keys import Keys
from services.recorder.reading import read_samples

pytestmark = pytest.mark.e2e

CONVERSATION = (
    "Navigate to Building right of Traffic Cone",
    "Navigate to the car behnid the grass",  # a typo: answered at once, nothing dispatched
    "Navigate to the car",  # clarify
    "2",  # the answer: a new command
    "Navigate covertly around the building to the car left of the fire hydrant",
)


def recorded(system) -> dict[str, list]:
    """The recording so far, decoded, by key. The recorder keeps every sample byte for byte, the refused
    ones too (the fault tests on the shared system send poses no service takes): those are left out here."""
    by_key: dict[str, list] = {}
    for sample in read_samples(system.recording()):
        if sample.schema is not None:
            record = messages.record_type(sample.schema)
            try:
                decoded = codec.decode(sample.payload, record)
            except codec.MessageError:
                continue
            by_key.setdefault(sample.key, []).append(decoded)
    return by_key


def test_the_recording_holds_every_command_grounding_plan_and_reply(system, session):
    client = system.client(session)
    replies = [client.send(text) for text in CONVERSATION]
    assert [r.status for r in replies] == ["ok", "error", "clarify", "ok", "ok"], replies
    keys = Keys(system.robot)
    dispatched = [r.command_id for r in replies if r.status != "error"]

    def holds_everything() -> dict[str, list] | None:
        found = recorded(system)

        def ids(key: str) -> set[str]:
            return {m.command_id for m in found.get(key, [])}

        everything = {r.command_id for r in replies}
        whole = (
            everything <= ids(keys.gateway_request)
            and everything <= ids(keys.gateway_reply)
            and all(set(dispatched) <= ids(key) for key in (keys.command, keys.grounding, keys.plan))
        )
        return found if whole else None

    found = wait_until(holds_everything, timeout=20, what="the whole conversation in the recording")
    for text, reply in zip(CONVERSATION, replies, strict=True):
        command_id = reply.command_id
        (request,) = [m for m in found[keys.gateway_request] if m.command_id == command_id]
        assert request.text == text and request.client == client.client_id
        (copy,) = [m for m in found[keys.gateway_reply] if m.command_id == command_id]
        assert copy == reply
    # The typo never became a command; each dispatched one was grounded and planned, as the reply says.
    assert replies[1].command_id not in {m.command_id for m in found[keys.command]}
    for reply in replies:
        if reply.status == "ok":
            (grounding,) = [m for m in found[keys.grounding] if m.command_id == reply.command_id]
            (plan,) = [m for m in found[keys.plan] if m.command_id == reply.command_id]
            assert grounding.goal.id == plan.goal == reply.goal.id
            assert plan.waypoints == reply.path.waypoints
    # The answer "2" is a new command for the second candidate, carried as its goal.
    (answer,) = [m for m in found[keys.command] if m.command_id == replies[3].command_id]
    assert answer.goal_id == replies[2].candidates[1].id == replies[3].goal.id
    # Perception's world and pose, and every service's liveliness, are there too.
    assert found[keys.world] and found[keys.pose]
    alive = {s.key for s in read_samples(system.recording(), keys=keys.alive_all)}
    assert {
        keys.alive(name) for name in ("recorder", "perception", "planning", "grounding", "gateway")
    } <= alive
