"""The whole system as separate processes (``tbsnav up``), driven through the chat client."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import uuid
from collections.abc import Iterator
from dataclasses import dataclass

import msgpack
import pytest
import zenoh
from support import REPO, client_config, free_port, run_tbsnav

import schemas
from common import codec
from common.keys import Keys
from common.scene import default_scene
from common.tbs import parse
from common.world import world_from_scene
from services.gateway.chat import ChatClient, ChatSession
from services.gateway.pictures import draw_world_png
from services.grounding.inference import ground
from services.planning.pathcost import path_costs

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


@dataclass
class RunningSystem:
    """A ``tbsnav up`` process, where to reach it, and everything it printed."""

    endpoint: str
    robot: str
    process: subprocess.Popen[str]
    pids: dict[str, int]
    lines: queue.Queue[str | None]
    reader: threading.Thread

    def client(self, session: zenoh.Session, name: str | None = None) -> ChatClient:
        return ChatClient(
            session, Keys(self.robot), client_id=name or f"e2e-{uuid.uuid4().hex[:6]}", timeout=20
        )

    def stop(self) -> tuple[int, str]:
        """SIGTERM ``tbsnav up`` as Ctrl-C would; returns its exit code and all it printed after start."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            code = self.process.wait(timeout=90)
        except subprocess.TimeoutExpired:
            self.process.kill()
            code = self.process.wait()
        self.reader.join(timeout=10)
        printed = []
        while (line := self.lines.get_nowait() if not self.lines.empty() else None) is not None:
            printed.append(line)
        return code, "".join(printed)


def start_system(tmp_path, *flags: str) -> RunningSystem:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    robot = f"e2e{uuid.uuid4().hex[:8]}"
    command = ["up", "--endpoint", endpoint, "--robot", robot, "--log-dir", str(tmp_path / "logs"), *flags]
    process = subprocess.Popen(
        [sys.executable, "-m", "services.cli", *command],
        cwd=REPO,
        env={k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"} | {"PYTHONUNBUFFERED": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        for line in process.stdout:
            lines.put(line)
        lines.put(None)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    pids: dict[str, int] = {}
    startup: list[str] = []
    while True:
        try:
            line = lines.get(timeout=180)
        except queue.Empty:
            process.kill()
            raise AssertionError("tbsnav up did not get ready within 180 s:\n" + "".join(startup)) from None
        if line is None:
            raise AssertionError("tbsnav up ended before it was ready:\n" + "".join(startup))
        startup.append(line)
        match = re.match(r"\s+(\w+)\s+pid\s+(\d+)", line)
        if match:
            pids[match.group(1)] = int(match.group(2))
        if "ready" in line:
            return RunningSystem(endpoint, robot, process, pids, lines, reader)


@pytest.fixture(scope="module")
def system(tmp_path_factory) -> Iterator[RunningSystem]:
    running = start_system(tmp_path_factory.mktemp("system"))
    yield running
    code, out = running.stop()
    assert code == 0, out
    for name in ("gateway", "grounding", "planning", "perception", "router"):
        assert re.search(rf"{name}\s+stopped \(0\)", out), (name, out)


@pytest.fixture
def session(system) -> Iterator[zenoh.Session]:
    with zenoh.open(client_config(system.endpoint)) as opened:
        yield opened


def offline_goal(text: str, goal_id: str | None = None) -> str:
    """The goal the same cores choose in-process, with the planner's path costs."""
    scene = default_scene()
    world = world_from_scene(scene)
    result = ground(parse(text), world, scene.robot, path_costs=path_costs)
    return result.goal.id


def answer(client: ChatClient, text: str) -> dict:
    """Send a command; answer a clarify reply with "the first one"."""
    reply = client.send(text)
    if reply["status"] == "clarify":
        first = reply["candidates"][0]["id"]
        reply = client.send("the first one")
        assert reply["status"] == "ok", reply
        assert reply["goal"]["id"] == first
    return reply


def test_table_one_through_the_whole_chain(system, session):
    client = system.client(session)
    for text in TABLE_I:
        reply = answer(client, text)
        assert reply["status"] == "ok", reply
        assert reply["goal"]["id"] == offline_goal(text), text
        distribution = reply["goal_distribution"]
        assert abs(sum(d["probability"] for d in distribution) - 1.0) < 1e-6
        assert reply["path"]["waypoints"] and reply["path"]["length_m"] > 0
        assert reply["timings_ms"]["grounding"] >= 0 and reply["timings_ms"]["planning"] >= 0


def test_syntax_error_is_answered_at_once_with_the_place(system, session):
    reply = system.client(session).send("Navigate to the car behnid the grass")
    assert reply["status"] == "error"
    assert "did you mean 'behind'" in reply["message"]
    assert "^" in reply["message"]


def test_search_is_not_supported_yet(system, session):
    reply = system.client(session).send("Search for the car near the building")
    assert reply["status"] == "error" and "cannot be executed yet" in reply["message"]


def test_ambiguous_command_clarify_answer_ok(system, session):
    client = system.client(session)
    reply = client.send("Navigate to the car")  # five cars, none singled out
    assert reply["status"] == "clarify", reply
    candidates = reply["candidates"]
    assert len(candidates) >= 2 and all(c["description"].startswith("the car ") for c in candidates)
    chosen = candidates[1]["id"]
    final = client.send("2")
    assert final["status"] == "ok", final
    assert final["goal"]["id"] == chosen
    assert final["path"]["waypoints"]


def test_two_clients_at_once_get_their_own_replies(system, session):
    texts = {"alpha": TABLE_I[0], "beta": TABLE_I[6]}
    replies: dict[str, dict] = {}

    def talk(name: str) -> None:
        with zenoh.open(client_config(system.endpoint)) as own:
            replies[name] = answer(system.client(own, name), texts[name])

    threads = [threading.Thread(target=talk, args=(name,)) for name in texts]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=60)
    for name, text in texts.items():
        assert replies[name]["text"] == text
        assert replies[name]["goal"]["id"] == offline_goal(text)


def test_killed_planning_gives_a_timeout_naming_planning(tmp_path):
    running = start_system(tmp_path, "--with", "gateway=--deadline=3")
    try:
        with zenoh.open(client_config(running.endpoint)) as session:
            client = running.client(session)
            assert client.send("Navigate to Car behind of Grass")["status"] in ("ok", "clarify")
            os.kill(running.pids["planning"], signal.SIGKILL)
            reply = client.send("Navigate to Building left of Traffic Cone")
        assert reply["status"] == "timeout", reply
        assert reply["stage"] == "planning"
        assert "planning" in reply["missing_services"]
        assert "planning" in reply["message"]
    finally:
        code, out = running.stop()
    assert code == 0, out
    assert "planning exited with -9" in out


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
    listing = printed[-1].splitlines()
    assert listing[0].startswith("18 objects") and len(listing) == 19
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
        reply = codec.decode(replies[0].ok.payload.to_bytes(), schemas.COMMAND_REPLY)
        assert reply["status"] == "error" and "malformed request" in reply["message"]
    # The gateway serves on.
    assert system.client(session).send(TABLE_I[0])["status"] in ("ok", "clarify")
