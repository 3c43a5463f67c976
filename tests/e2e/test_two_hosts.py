"""Robot and laptop as two network namespaces: a command crosses the link; a cut link is a timeout that
names the unreachable services; the restored link carries the next command with nothing restarted."""

from __future__ import annotations

import json
import os
import re
import signal
import threading
import time
from dataclasses import dataclass

import pytest
from netns import Chat, HostProcess, Probe, TwoHosts
from support import wait_until

from common.keys import Keys
from common.system import load_system

pytestmark = pytest.mark.e2e

COMMAND = "Navigate covertly around the building to the car left of the fire hydrant"
ROBOT = "netbot"
START_S = 120.0
"""Deadline for each host's `tbsnav up` to be ready (two shared cores)."""

CUT_REPLY_S = 15.0
"""Deadline for the reply to a command sent over a cut link: the gateway's own deadline (5 s) and more."""

RESTART_S = 15.0
"""Deadline for a killed process's exit and return to be reported by its supervisor (goal 3 s, measured in
bench/bench_startup.py)."""

RECOVERY_S = 20.0
"""Deadline for a command to succeed again once the link is back (the time is measured in
bench/bench_recovery.py; the routers retry every second, their lease is 3 s)."""


@dataclass
class Deployment:
    hosts: TwoHosts
    robot: HostProcess
    laptop: HostProcess
    chat: Chat
    probe: Probe


@pytest.fixture(scope="module")
def deployment(two_hosts, tmp_path_factory) -> Deployment:
    """One robot and one laptop for the module, each running its share of the system from deploy/."""
    logs = tmp_path_factory.mktemp("two-hosts")
    robot = two_hosts.up("robot", ROBOT, logs / "robot", timeout=START_S)
    laptop = two_hosts.up(
        "laptop",
        ROBOT,
        logs / "laptop",
        "--robot-router",
        f"tcp/{two_hosts.ip('robot')}:7447",
        timeout=START_S,
    )
    probe = two_hosts.probe("laptop", ROBOT, ["perception", "planning"])
    return Deployment(two_hosts, robot, laptop, two_hosts.chat("laptop", ROBOT), probe)


def test_each_host_runs_its_share_and_a_command_flows_end_to_end(deployment):
    robot_text, laptop_text = "".join(deployment.robot.printed), "".join(deployment.laptop.printed)
    for name in ("router", "perception", "planning"):
        assert f"  {name} " in robot_text, robot_text
    for name in ("router", "grounding", "gateway"):
        assert f"  {name} " in laptop_text, laptop_text
    assert "  gateway " not in robot_text and "  perception " not in laptop_text
    reply = deployment.chat.send(COMMAND)
    assert reply["status"] == "ok" and reply["path"]["waypoints"], reply


def test_a_cut_link_is_answered_at_once_naming_the_robot_s_services_and_the_restored_link_works(deployment):
    pids_before = {p.process.pid for p in deployment.hosts.processes}
    deployment.probe.wait("back", RECOVERY_S)
    assert deployment.chat.send(COMMAND)["status"] == "ok"
    deployment.hosts.cut()
    try:
        deployment.probe.wait("gone", CUT_REPLY_S)  # the routers' lease: 3 s
        sent = time.monotonic()
        reply = deployment.chat.send(COMMAND, timeout=CUT_REPLY_S)
        assert time.monotonic() - sent < CUT_REPLY_S
        # The gateway sees the robot's services' tokens gone, so it says so at once instead of waiting.
        assert reply["status"] == "error", reply
        # Every service of the robot is out of the laptop's sight, and named so.
        on_robot = {service.name for service in load_system().on_host("robot") if not service.optional}
        assert {"perception", "planning"} <= on_robot
        assert set(reply["missing_services"]) == on_robot, reply
        assert all(name in reply["message"] for name in on_robot), reply
    finally:
        deployment.hosts.restore()
    # Once the laptop sees the robot's services again, the next command works.
    deployment.probe.wait("back", RECOVERY_S)
    reply = deployment.chat.send(COMMAND, timeout=CUT_REPLY_S)
    assert reply["status"] == "ok", reply
    # Nothing was restarted: the same processes, and neither supervisor saw an exit.
    assert {p.process.pid for p in deployment.hosts.processes} == pids_before
    assert all(p.process.poll() is None for p in deployment.hosts.processes)
    for host in (deployment.robot, deployment.laptop):
        assert "exited with" not in host.drain(), host.printed


def test_a_second_robot_s_share_joins_the_same_routers_and_the_chat_addresses_it_by_id(deployment, tmp_path):
    hosts, second = deployment.hosts, "netbot2"
    shares = []
    try:
        for host in ("robot", "laptop"):  # each joins its host's router (-e) instead of starting one
            shares.append(
                hosts.up(host, second, tmp_path / host, "-e", "tcp/127.0.0.1:7447", timeout=START_S)
            )
            assert "  router " not in "".join(shares[-1].printed)
        chat = hosts.chat("laptop", second)
        reply = chat.send(COMMAND)
        assert reply["status"] == "ok", reply
        assert chat.close() == 0
        assert deployment.chat.send(COMMAND)["status"] == "ok"  # the first robot, as before
    finally:
        for share in reversed(shares):
            assert share.stop() == 0, share.drain()
            hosts.processes.remove(share)


_VIEWS_CLIENT = (
    "import sys; sys.path.insert(0, 'tests'); from views_clients import main; sys.exit(main(sys.argv[1:]))"
)
"""Runs tests/views_clients.py's main in a host's namespace (the repository is the working directory)."""


def _address(process: HostProcess, announcement: str, scheme: str) -> str:
    line = process.expect(announcement, START_S).text
    found = re.search(rf"{scheme}://[^\s]+", line)
    assert found, line
    return found.group(0)


def test_the_views_on_the_laptop_command_the_robot_across_the_link(deployment):
    """The console (in Chromium) and the Foxglove bridge run on the laptop, clients of its router, and
    need nothing on the robot: a command through each is answered ok, with a path."""
    hosts = deployment.hosts
    console = hosts.start("laptop", "console", ["console", "--port", "0", "--robot", ROBOT])
    bridge = hosts.start("laptop", "foxglove", ["foxglove", "--port", "0", "--robot", ROBOT])
    try:
        page = _address(console, "tbsnav console: open", "http")
        socket = _address(bridge, "Foxglove WebSocket server on", "ws")
        service = f"/{Keys(ROBOT).gateway_command}"
        runs = [
            hosts.spawn_python(
                "laptop", "console page", ["-c", _VIEWS_CLIENT, "console", page, COMMAND], stdin=False
            ),
            hosts.spawn_python(
                "laptop",
                "foxglove client",
                ["-c", _VIEWS_CLIENT, "foxglove", socket, service, COMMAND],
                stdin=False,
            ),
        ]
        answers = [json.loads(run.expect('"view"', START_S).text) for run in runs]
        assert [run.process.wait(timeout=START_S) for run in runs] == [0, 0]
    finally:
        for view in (console, bridge):
            assert view.stop() == 0, view.drain()
            hosts.processes.remove(view)
    (on_page, on_foxglove) = answers
    assert on_page["status"] == "ok" and on_page["path_points"] >= 2, on_page
    assert on_foxglove["status"] == "ok" and on_foxglove["waypoints"] >= 2, on_foxglove


class CommandStream:
    """Sends the command again and again from the laptop's chat, on a thread, keeping every reply with the
    time its command was sent."""

    def __init__(self, chat: Chat) -> None:
        self.chat = chat
        self.sent: list[tuple[float, dict]] = []
        self.failure: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            sent_at = time.monotonic()
            try:
                self.sent.append((sent_at, self.chat.send(COMMAND, timeout=CUT_REPLY_S)))
            except BaseException as error:  # silence: the test fails on it
                self.failure = error
                return

    def ok_since(self, moment: float) -> bool:
        """Whether a command sent after ``moment`` (a ``time.monotonic()``) was answered ok: one in flight
        across a kill may be answered ok just after it, and says nothing of the recovery."""
        assert self.failure is None, f"a command got no reply: {self.failure}"
        return any(reply["status"] == "ok" for sent_at, reply in list(self.sent) if sent_at > moment)

    def stop(self) -> list[dict]:
        self._stop.set()
        self._thread.join(timeout=CUT_REPLY_S * 2)
        assert self.failure is None, f"a command got no reply: {self.failure}"
        return [reply for _, reply in self.sent]


@pytest.mark.parametrize(
    "victims", [[("robot", "perception"), ("robot", "planning"), ("laptop", "grounding"),
                 ("laptop", "gateway"), ("robot", "router"), ("laptop", "router")]],
    ids=["each service and router on either host"],
)  # fmt: skip
def test_killed_services_and_routers_come_back_and_every_command_gets_a_reply(deployment, victims):
    stream = CommandStream(deployment.chat)
    restarts = {}
    try:
        for host, name in victims:
            supervisor = deployment.robot if host == "robot" else deployment.laptop
            os.kill(supervisor.pid_of(name), signal.SIGKILL)
            back = supervisor.expect(f"  {name} ", RESTART_S)  # the exit
            assert "exited with -9" in back.text, back.text
            line = supervisor.expect("alive again", RESTART_S).text
            assert name in line, line
            restarts[f"{host} {name}"] = float(re.search(r"alive again in ([\d.]+) s", line)[1])
            alive_again = time.monotonic()
            wait_until(
                lambda since=alive_again: stream.ok_since(since), timeout=RECOVERY_S, what=f"ok after {name}"
            )
    finally:
        replies = stream.stop()
    statuses = {reply["status"] for reply in replies}
    assert statuses <= {"ok", "error", "timeout"}, statuses
    assert replies[-1]["status"] == "ok", replies[-1]
    print("restart times (s):", restarts)  # the 3 s goal is measured in bench/bench_startup.py
