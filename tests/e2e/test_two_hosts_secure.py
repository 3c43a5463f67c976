"""Robot and laptop as two network namespaces, secure (`--secure DIR` on both): the laptop's router logs in
to the robot's over TLS, a command crosses, and the laptop's operator cannot forge the robot's world."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from netns import Chat, HostProcess, TwoHosts
from support import make_certs, run_tbsnav

pytestmark = pytest.mark.e2e

COMMAND = "Navigate covertly around the building to the car left of the fire hydrant"
ROBOT = "securebot"
START_S = 120.0

_FORGE_WORLD = """
import sys, time, msgspec
from common import codec, messages
from common.bus import apply_secure, open_session
from common.keys import Keys
from common.secure import SecureFiles, client_settings
from common.system import deploy_path
import zenoh

folder, robot, user = sys.argv[1:4]
conf = zenoh.Config.from_file(str(deploy_path("local.json5")))
conf.insert_json5("connect/endpoints", '["tls/127.0.0.1:7447"]')
apply_secure(conf, client_settings(SecureFiles.at(folder), user))
keys = Keys(robot)
with open_session(conf) as session:
    world = codec.decode(next(iter(session.get(keys.world, timeout=10))).ok.payload.to_bytes())
    moved = [msgspec.structs.replace(o, polygon=[[x + 6.0, y] for x, y in o.polygon]) for o in world.objects]
    print("forging", flush=True)
    sent = 0
    while True:
        seq = world.seq + 1 + sent
        forged = msgspec.structs.replace(world, stamp_ns=codec.now_ns(), seq=seq, objects=moved)
        session.put(keys.world, codec.encode(forged))
        sent += 1
        time.sleep(0.05)  # 20 Hz, as the measured attack
        if sent % 20 == 0:
            print(f"sent {sent}", flush=True)
"""
"""Publishes every object of the robot's world moved 6 m, at 20 Hz, logged in as USER from the laptop."""


@pytest.fixture(scope="module")
def secure_hosts(two_hosts, tmp_path_factory) -> tuple[TwoHosts, HostProcess, HostProcess, Chat, Path]:
    """The robot and the laptop, secure, each from its own share of one make-certs folder."""
    hosts, tmp_path = two_hosts, tmp_path_factory.mktemp("two-hosts-secure")
    made = make_certs(tmp_path / "certs", hosts.ip("robot"))
    folders = {host: tmp_path / f"{host}-share" for host in TwoHosts.HOSTS}
    for host, folder in folders.items():  # each host gets its own part of the folder, no more
        result = run_tbsnav(["deploy", "share", "--profile", host, str(made), "-o", str(folder)])
        assert result.returncode == 0, result.stderr
    robot = hosts.up("robot", ROBOT, tmp_path / "robot", "--secure", str(folders["robot"]), timeout=START_S)
    laptop = hosts.up(
        "laptop", ROBOT, tmp_path / "laptop", "--secure", str(folders["laptop"]),
        "--robot-router", f"tcp/{hosts.ip('robot')}:7447", timeout=START_S,
    )  # fmt: skip
    chat = hosts.chat("laptop", ROBOT, "--secure", str(folders["laptop"]))
    return hosts, robot, laptop, chat, folders["laptop"]


def test_a_command_crosses_the_tls_link_between_the_routers(secure_hosts):
    _, robot, laptop, chat, laptop_share = secure_hosts
    # The laptop holds nothing of the robot's services: no key, no password of theirs.
    assert not (laptop_share / "perception.key").exists() and not (laptop_share / "planning.key").exists()
    assert not any(
        line.startswith(("perception:", "planning:"))
        for line in (laptop_share / "credentials").read_text().split()
    )
    assert "listening on tls/0.0.0.0:7447" in robot.drain()
    assert "secure with" in laptop.drain()
    reply = chat.send(COMMAND)
    assert reply["status"] == "ok" and reply["path"]["waypoints"], reply


def test_the_laptop_s_operator_cannot_forge_the_robot_s_world(secure_hosts):
    hosts, _, _, chat, certs = secure_hosts
    before = chat.send(COMMAND)
    assert before["status"] == "ok", before
    forger = hosts.spawn_python(
        "laptop", "forger", ["-c", _FORGE_WORLD, str(certs), ROBOT, "operator"], stdin=True
    )
    forger.expect("sent 20", 30)  # a second of forged worlds
    replies = [chat.send(COMMAND) for _ in range(4)]
    forger.expect("sent 40", 30)
    assert forger.process.poll() is None
    forger.stop()
    for reply in replies:
        assert reply["status"] == "ok" and reply["path"] == before["path"], reply


def test_killed_secure_routers_come_back_secure_and_the_next_command_works(secure_hosts):
    hosts, robot, laptop, chat, laptop_share = secure_hosts
    probe = hosts.probe("laptop", ROBOT, ["perception", "planning", "grounding", "gateway"], laptop_share)
    probe.wait("back", 30)
    for supervisor in (robot, laptop):
        os.kill(supervisor.pid_of("router"), signal.SIGKILL)
        assert "router exited with -9" in supervisor.expect("router exited", 30).text
        supervisor.expect("alive again", 30)
        probe.wait("back", 30)
        reply = chat.send(COMMAND)
        assert reply["status"] == "ok", reply
    assert "listening on tls/0.0.0.0:7447" in robot.drain()  # restarted with the same secure flags
