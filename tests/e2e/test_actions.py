"""Search, navigate and observe through `tbsnav up` (simulated sensing: every command with the robot in the
loop) and the chat: found behind the building after driving round it, progress shown while it runs,
cancelled by a new command, by /stop and by Ctrl-C; the robot's pose in /scene, /home; the executive killed
mid-command answers it."""

from __future__ import annotations

import math
import os
import re
import signal
import threading
from collections.abc import Iterator

import pytest
import zenoh
from support import REPO, Inbox, RunningSystem, bus_flags, client_config, start_system, wait_until

from bench.views import spawn_tbsnav
from common import messages
from common.keys import Keys
from common.system import load_system
from services.gateway.chat import ChatSession

pytestmark = pytest.mark.e2e

SCENE = REPO / "tests" / "data" / "actions" / "person_behind_building.json"
PERSON = (14.0, 20.0)


@pytest.fixture(scope="module")
def actions(tmp_path_factory) -> Iterator[RunningSystem]:
    """The system on the scene with a person behind a building, sensed by the simulated LADAR, the
    executive driving at 5 m/s."""
    running = start_system(
        tmp_path_factory.mktemp("actions"), "--scene", str(SCENE), "--sensed", "--with", "executive=--speed=5"
    )
    yield running
    code, out = running.stop()
    assert code == 0, out
    assert "executive" in out and "stopped (0)" in out


@pytest.fixture
def session(actions) -> Iterator[zenoh.Session]:
    with zenoh.open(client_config(actions.endpoint)) as opened:
        yield opened


def test_the_executive_yields_the_cpu_to_the_services_that_answer_commands(actions):
    declared = load_system()
    for name, pid in actions.pids.items():
        if name != "router":
            assert os.getpriority(os.PRIO_PROCESS, pid) == declared.service(name).niceness, name
    assert declared.service("executive").niceness > 0 == declared.service("planning").niceness


def test_observe_runs_in_the_loop_and_ends_where_it_sees_the_goal(actions, session):
    keys = Keys(actions.robot)
    results = Inbox(session, keys.search_result, messages.SearchResult)
    reply = actions.client(session).send("observe the car")
    assert reply.status == "ok" and reply.action == "observe", reply
    assert reply.message.startswith("Observing car ")
    result = results.next(lambda r: r.command_id == reply.command_id)
    assert result.ended == "reached" and result.found is not None and result.found.id == reply.goal.id
    go_home(actions.client(session), session, actions.robot)


START = (12.0, 0.0)


def go_home(client, session: zenoh.Session, robot: str) -> None:
    """Send the robot back to its start (/home), and wait till it is there: the next test starts from it."""
    poses = Inbox(session, Keys(robot).pose, messages.RobotPose)
    client.stop(home=True)
    poses.next(lambda p: math.dist((p.x, p.y), START) < 0.05, timeout=60)


def test_search_finds_the_hidden_person_with_progress_on_its_own_key(actions, session):
    keys = Keys(actions.robot)
    results = Inbox(session, keys.search_result, messages.SearchResult)
    client = actions.client(session, "finder")
    client.follow_progress()
    reply = client.send("search for the person behind the building")
    assert reply.status == "ok", reply
    assert reply.message.startswith("Found a person, object ") and "behind building" in reply.message
    result = results.next(lambda r: r.command_id == reply.command_id)
    assert result.ended == "found" and result.found is not None
    assert math.dist(result.found.centre, PERSON) < 0.8
    assert result.length_m > 10 and result.steps >= 2
    progress = []
    while not client.progress.empty():
        progress.append(client.progress.get())
    assert [p.step for p in progress] == list(range(1, result.steps + 1))
    assert all(p.command_id == reply.command_id for p in progress)
    client.close()


def test_navigate_in_the_loop_goes_to_the_person_and_home_brings_the_robot_back(actions, session):
    keys = Keys(actions.robot)
    results = Inbox(session, keys.search_result, messages.SearchResult)
    client = actions.client(session, "walker")
    client.follow_progress()
    reply = client.send("navigate to the person behind the building")
    assert reply.status == "ok" and reply.action == "navigate", reply
    assert reply.message.startswith("Reached person "), reply.message
    result = results.next(lambda r: r.command_id == reply.command_id)
    assert result.found is not None and math.dist(result.found.centre, PERSON) < 0.8
    assert math.dist(result.waypoints[-1], PERSON) < 2.0 and not client.progress.empty()
    go_home(client, session, actions.robot)
    client.close()


def test_a_new_command_cancels_a_running_search(actions, session):
    searcher = actions.client(session, "searcher")
    searcher.follow_progress()
    replies: dict[str, messages.CommandReply] = {}
    thread = threading.Thread(
        target=lambda: replies.update(search=searcher.send("search for the fire hydrant near the car"))
    )
    thread.start()
    searcher.progress.get(timeout=60)  # the search has driven a leg
    with zenoh.open(client_config(actions.endpoint)) as other:
        navigate = actions.client(other, "other").send("navigate to the building")
    thread.join(timeout=60)
    assert navigate.status == "ok", navigate
    search = replies["search"]
    assert search.status == "error" and search.message.startswith("Search cancelled after "), search
    assert "no fire hydrant found" in search.message
    searcher.close()


def test_stop_in_the_chat_cancels_a_running_search(actions, session):
    printed: list[str] = []
    chat = ChatSession(actions.client(session, "stopper"), output=printed.append)
    chat.handle("search for the fire hydrant behind the building")
    wait_until(lambda: any(line.strip().startswith("step 1:") for line in printed), 60, "a progress line")
    chat.handle("/stop")
    chat.wait(timeout=60)
    assert "stop sent" in printed
    (answer,) = [line for line in printed if line.startswith("[")]
    assert answer.startswith("[error] Search cancelled after "), printed
    chat.client.close()


def test_quitting_the_chat_during_a_search_stops_it_and_leaves_cleanly(actions):
    """The chat as a program: /quit while its search drives stops the search, prints its answer, and
    closes the session only once nothing uses it (no traceback, exit 0)."""
    process, lines, _ = spawn_tbsnav(["chat", *bus_flags(actions.endpoint, actions.robot)], stdin=True)
    assert process.stdin is not None
    printed: list[str] = []

    def printed_line(needle: str) -> bool:
        while not lines.empty():
            line = lines.get()
            if line is not None:
                printed.append(line)
        return any(needle in line for line in printed)

    try:
        process.stdin.write("search for the fire hydrant behind the building\n")
        process.stdin.flush()
        wait_until(lambda: printed_line("step 1:"), 60, "a progress line")
        process.stdin.write("/quit\n")
        process.stdin.flush()
        assert process.wait(timeout=60) == 0
    finally:
        if process.poll() is None:
            process.kill()
    wait_until(lambda: printed_line("") and lines.empty(), 10, "the chat's last lines")
    text = "".join(printed)
    assert "a search is running: stopping it before leaving" in text
    assert "[error] Search cancelled after " in text and "Traceback" not in text, text


def test_scene_shows_the_pose_ctrl_c_stops_a_running_command_and_home_drives_back(actions, session):
    printed: list[str] = []
    client = actions.client(session, "interrupter")
    chat = ChatSession(client, output=printed.append)
    chat.handle("/scene")
    assert any(line.startswith("robot at (") for line in printed), printed
    lines = iter(["search for the fire hydrant behind the building"])

    def read(_prompt: str) -> str:
        line = next(lines, None)
        if line is not None:
            return line
        if not any(p.strip().startswith("step 1:") for p in printed):
            wait_until(lambda: any(p.strip().startswith("step 1:") for p in printed), 60, "a progress line")
            raise KeyboardInterrupt
        chat.wait(timeout=60)
        raise EOFError

    chat.run(read=read)
    assert "stop sent" in printed
    (answer,) = [line for line in printed if line.startswith("[")]
    assert answer.startswith("[error] Search cancelled after "), printed
    poses = Inbox(session, Keys(actions.robot).pose, messages.RobotPose)
    chat.handle("/home")
    poses.next(lambda p: math.dist((p.x, p.y), START) < 0.05, timeout=60)
    client.close()


def test_the_executive_killed_mid_command_is_restarted_and_the_command_answered(actions, session):
    client = actions.client(session, "victim")
    client.follow_progress()
    replies: dict[str, messages.CommandReply] = {}
    thread = threading.Thread(
        target=lambda: replies.update(sent=client.send("navigate to the fire hydrant behind the building"))
    )
    thread.start()
    client.progress.get(timeout=60)  # it is driving
    os.kill(actions.pids["executive"], signal.SIGKILL)
    thread.join(timeout=60)
    reply = replies["sent"]
    assert reply.status == "error" and "the executive stopped while it drove this command" in reply.message
    # Restarted, it runs the next command.
    wait_until(
        lambda: re.search(r"executive\s+pid\s+\d+\s+alive again", (actions.log_dir / "up.log").read_text()),
        90,
        "the executive restarted",
    )
    again = client.send("navigate to the building")
    assert again.status == "ok" and again.message.startswith("Reached building "), again
    client.close()
