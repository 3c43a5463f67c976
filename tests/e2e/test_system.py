"""The whole system as separate processes (``tbsnav up``), driven through the chat client."""

from __future__ import annotations

import json
import os
import signal
import threading

import msgpack
import pytest
import zenoh
from support import client_config, run_tbsnav, start_system

from common import codec, messages
from common.keys import Keys
from common.scene import default_scene
from common.world import world_from_scene
from services.gateway.chat import ChatClient, ChatSession
from services.gateway.pictures import draw_world_png
from services.pipeline.chain import ground_text

pytestmark = pytest.mark.e2e

TABLE_I = [
    "Navigate to Building right of Traffic Cone",
    "Navigate to Building left of Traffic Cone",
    "Navigate to Building right of Fire Hydrant",
    "Navigate to Building left of Fire Hydrant",
    "Navigate to Building near of Fire Hydrant",
    "Navigate to Building away of Fire Hydrant",
    "Navigate to Car behind of Grass",
    "Navigate to Car front of Grass",
    "Navigate to Car left of Grass",
    "Navigate to Car right of Grass",
    "Navigate to Car behind of Grass and right of Grass",
    "Navigate to Car behind of Grass and left of Grass",
    "Navigate to Car behind of Grass or left of Grass",
    "Navigate to Car behind of Grass or left of Grass and near of Building",
    "Navigate to Car not near of Building",
]


def offline_goal(text: str) -> str:
    """The goal the same cores choose in-process (the offline chain), with the planner's path costs."""
    scene = default_scene()
    return ground_text(text, world_from_scene(scene), scene.robot).goal.id


def answer(client: ChatClient, text: str) -> dict:
    """Send a command; answer a clarify reply with "the first one"."""
    reply = client.send(text)
    if reply.status == "clarify":
        first = reply.candidates[0].id
        reply = client.send("the first one")
        assert reply.status == "ok", reply
        assert reply.goal.id == first
    return reply


def test_table_one_through_the_whole_chain(system, session):
    client = system.client(session)
    for text in TABLE_I:
        reply = answer(client, text)
        assert reply.status == "ok", reply
        assert reply.goal.id == offline_goal(text), text
        distribution = reply.goal_distribution
        assert abs(sum(d.probability for d in distribution) - 1.0) < 1e-6
        assert reply.path.waypoints and reply.path.length_m > 0
        assert reply.timings_ms["grounding"] >= 0 and reply.timings_ms["planning"] >= 0


def test_syntax_error_is_answered_at_once_with_the_place(system, session):
    reply = system.client(session).send("Navigate to the car behnid the grass")
    assert reply.status == "error"
    assert "did you mean 'behind'" in reply.message
    assert "^" in reply.message


def test_observe_goes_to_a_pose_that_sees_the_goal(system, session):
    reply = answer(system.client(session), "observe the car left of the grass")
    assert reply.status == "ok" and reply.action == "observe", reply
    assert reply.message.startswith("Observing ") and "outline from" in reply.message
    assert reply.path.waypoints and reply.path.length_m > 0


def test_ambiguous_command_clarify_answer_ok(system, session):
    client = system.client(session)
    reply = client.send("Navigate to the car")  # five cars, none singled out
    assert reply.status == "clarify", reply
    candidates = reply.candidates
    assert len(candidates) >= 2 and all(c.description.startswith("the car ") for c in candidates)
    chosen = candidates[1].id
    final = client.send("2")
    assert final.status == "ok", final
    assert final.goal.id == chosen
    assert final.path.waypoints


def test_two_clients_at_once_get_their_own_replies(system, session):
    texts = {"alpha": TABLE_I[0], "beta": TABLE_I[6]}
    replies: dict[str, messages.CommandReply] = {}

    def talk(name: str) -> None:
        with zenoh.open(client_config(system.endpoint)) as own:
            replies[name] = answer(system.client(own, name), texts[name])

    threads = [threading.Thread(target=talk, args=(name,)) for name in texts]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=60)
    for name, text in texts.items():
        assert replies[name].text == text
        assert replies[name].goal.id == offline_goal(text)


def test_killed_planning_is_named_in_a_timeout_and_then_at_once(tmp_path):
    # --crash-limit 1: the supervisor leaves a dead service dead, so that the gateway must notice it.
    running = start_system(tmp_path, "--with", "gateway=--deadline=3", "--crash-limit", "1")
    try:
        with zenoh.open(client_config(running.endpoint)) as session:
            client = running.client(session)
            assert client.send("Navigate to Car behind of Grass").status in ("ok", "clarify")
            os.kill(running.pids["planning"], signal.SIGKILL)
            first = client.send("Navigate to Building left of Traffic Cone")
            # Sent before the gateway saw the token go, it waits for its deadline and names planning there;
            # sent after, it is answered at once.
            if first.status == "timeout":
                assert first.stage == "planning" and first.missing_messages == ["plan"]
                assert "planning" in first.missing_services
                assert "grounded, but no plan from planning" in first.message
                (line,) = [line for line in running.log("gateway").splitlines() if first.command_id in line]
                assert (
                    "WARNING" in line
                    and "timed out" in line
                    and "not alive at the deadline: planning" in line
                )
            else:
                assert first.status == "error" and first.message.startswith("planning is not alive"), first
            # Once the gateway knows planning is gone, a command is answered at once (no 3 s wait), naming it.
            reply = client.send("Navigate to Building left of Traffic Cone")
            assert reply.status == "error", reply
            assert reply.message.startswith("planning is not alive (no liveliness token)"), reply.message
            assert reply.stage == "planning" and reply.missing_services == ["planning"]
            assert reply.missing_messages == [] and reply.goal is None  # nothing was sent to wait for
    finally:
        code, out = running.stop()
    assert code == 0, out
    assert "planning exited with -9" in out


def test_a_plan_that_overtakes_its_grounding_is_answered_ok(tmp_path):
    # The gateway holds each Grounding for a second, so every Plan arrives first.
    running = start_system(
        tmp_path, "--with", "gateway=--debug-delay-grounding=1", "--with", "gateway=--log-level=debug"
    )
    try:
        with zenoh.open(client_config(running.endpoint)) as session:
            client = running.client(session)
            direct = client.send(TABLE_I[0])
            ambiguous = client.send("Navigate to the car")
            chosen = client.send("2")
        log = running.log("gateway")
    finally:
        code, out = running.stop()
    assert code == 0, out
    assert direct.status == "ok", direct
    assert direct.goal.id == offline_goal(TABLE_I[0]) and direct.text == TABLE_I[0]
    assert ambiguous.status == "clarify", ambiguous
    assert chosen.status == "ok" and chosen.goal.id == ambiguous.candidates[1].id
    for reply in (direct, ambiguous, chosen):
        command_id = reply.command_id
        # The plan really won the race, and the command's life is in the log at debug level.
        assert f"command {command_id}: plan arrived; waiting for grounding" in log
        assert f"command {command_id} dispatched" in log
        assert f"command {command_id} answered {reply.status} in " in log
    assert f"command {direct.command_id} from " in log  # received


def test_chat_send_prints_json_lines(system):
    result = run_tbsnav(
        [
            "chat",
            "-e",
            system.endpoint,
            "--robot",
            system.robot,
            "--send",
            TABLE_I[1],
            "--send",
            "navigate to",
        ]
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 2
    first, second = (json.loads(line) for line in lines)
    assert first["status"] in ("ok", "clarify") and first["schema"] == "tbsnav.CommandReply/1"
    assert second["status"] == "error"


def test_chat_session_slash_commands(system, session, tmp_path):
    printed: list[str] = []
    chat = ChatSession(system.client(session), output=printed.append, draw_scene=draw_world_png)
    assert chat.handle("/help") and "/scene" in printed[-1]
    assert chat.handle("/scene")
    # The objects, one a line, then where the robot is.
    listing = printed[-2].splitlines()
    assert listing[0].startswith("18 objects") and len(listing) == 19
    assert printed[-1].startswith("robot at (10.0, 0.0), facing 90°"), printed[-1]
    assert any(line.split()[0] == "12" and "unknown" in line for line in listing[1:])
    picture = tmp_path / "scene.png"
    assert chat.handle(f"/scene {picture}")
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert chat.handle("/dance") and "unknown command /dance" in printed[-1]
    assert chat.handle("Navigate to Car front of Grass")
    assert printed[-1].startswith(("[ok]", "[clarify]"))
    assert chat.handle("") and not chat.handle("/quit")


def test_malformed_gateway_request_gets_an_error_reply(system, session):
    key = Keys(system.robot).gateway_command
    for payload in (
        b"\xc1 not msgpack",
        msgpack.packb({"client": "x"}),
        msgpack.packb({"text": 7, "client": "x"}),
    ):
        replies = list(session.get(key, payload=payload, timeout=10))
        assert len(replies) == 1 and replies[0].ok is not None
        reply = codec.decode(replies[0].ok.payload.to_bytes(), messages.CommandReply)
        assert reply.status == "error" and "malformed request" in reply.message
    # The gateway serves on.
    assert system.client(session).send(TABLE_I[0]).status in ("ok", "clarify")


def test_around_goes_round_through_the_whole_chain(system, session):
    """ "navigate around the building" is accepted (after any "which one?") and circles the building;
    "navigate around the building to the car" goes round the path landmark on the way."""
    import numpy as np

    from services.planning.around import circuit_of, sweep

    scene = default_scene()
    client = system.client(session)

    def swept(reply, object_id: str) -> float:
        circuit = circuit_of(scene.by_id(object_id).polygon)
        return abs(float(np.degrees(sweep(reply.path.waypoints, circuit))))

    loop = answer(client, "navigate around the building")
    assert loop.status == "ok", loop
    assert scene.by_id(loop.goal.id).truth == "Building"
    assert swept(loop, loop.goal.id) >= 358.0
    going = answer(client, "navigate around the building to the car")
    assert going.status == "ok", going
    assert swept(going, going.path_landmark.id) >= 178.0
