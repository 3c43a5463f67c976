"""A client whose query finds nobody says the gateway is not reachable, naming where it looked."""

from __future__ import annotations

import json
import os
import signal
import socket

import pytest
import zenoh
from support import (
    bus_flags,
    client_config,
    free_port,
    run_tbsnav,
    stop_process,
    tbsnav_process,
    wait_until,
)

from common.keys import Keys
from services.gateway.chat import ChatClient

pytestmark = pytest.mark.e2e


def listening(endpoint: str) -> bool:
    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    with socket.socket() as sock:
        return sock.connect_ex((host, int(port))) == 0


def test_after_the_gateway_and_then_the_router_are_killed_the_chat_says_the_gateway_is_not_reachable():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    robot = "reach1"
    keys = Keys(robot)
    router = tbsnav_process(["router", "-l", endpoint])
    gateway = perception = None
    try:
        wait_until(lambda: listening(endpoint), timeout=60, what="the router listening")
        with zenoh.open(client_config(endpoint)) as session:
            # The gateway starts once it has a world to read commands against: perception's.
            perception = tbsnav_process(["perception", *bus_flags(endpoint, robot)])
            gateway = tbsnav_process(["gateway", *bus_flags(endpoint, robot)])
            wait_until(
                lambda: list(session.liveliness().get(keys.alive("gateway"), timeout=1)),
                timeout=60,
                what="the gateway alive",
            )
            client = ChatClient(session, keys, timeout=10, via=endpoint)
            os.kill(gateway.pid, signal.SIGKILL)
            gateway.wait(timeout=10)
            wait_until(
                lambda: not list(session.liveliness().get(keys.alive("gateway"), timeout=1)),
                what="the gateway's token gone",
            )
            reply = client.send("Navigate to the car")
            assert not client.answered(reply) and reply.status == "error"
            assert reply.message.startswith(f"the gateway is not reachable ({endpoint})"), reply.message
            assert "the router is there, but no gateway answers" in reply.message, reply.message
            # The command line says the same, on the same router.
            result = run_tbsnav(["chat", "-e", endpoint, "--robot", robot, "--send", "Navigate to the car"])
            assert result.returncode == 1
            assert json.loads(result.stdout)["message"].startswith(
                f"the gateway is not reachable ({endpoint})"
            ), result.stdout
            os.kill(router.pid, signal.SIGKILL)
            router.wait(timeout=10)
            wait_until(lambda: not any(True for _ in session.info.routers_zid()), what="the router gone")
            reply = client.send("Navigate to the car")  # a session whose router is gone: nothing, at once
            assert reply.status == "error"
            assert reply.message.startswith(f"the gateway is not reachable ({endpoint})"), reply.message
            assert "no router there, the connection to it is lost" in reply.message, reply.message
    finally:
        for process in (gateway, perception, router):
            if process is not None:
                stop_process(process)
