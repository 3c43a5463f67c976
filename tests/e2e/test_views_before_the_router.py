"""The console and the Foxglove bridge started before the router: they wait for the system (the console's
page shows it down meanwhile), then follow it, and live through a router restart."""

from __future__ import annotations

import asyncio
import json
import queue
import signal
import time
from collections.abc import Callable

import pytest
import websockets
import zenoh
from support import bus_flags, free_port, router_config, stop_process, tbsnav_process, wait_until

from bench.views import spawn_tbsnav, start_view

pytestmark = pytest.mark.e2e

ROBOT = "early1"


def _services(url: str, until: Callable[[dict], bool], timeout: float = 60.0) -> dict:
    """The console page's first ``services`` update for which ``until`` holds (the page's own socket)."""
    socket_url = url.replace("http://", "ws://").split("?")[0].rstrip("/") + "/ws"

    async def read() -> dict:
        async with websockets.connect(socket_url) as socket:
            deadline = time.monotonic() + timeout
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError("no such services update")
                update = json.loads(await asyncio.wait_for(socket.recv(), left))
                if update.get("type") == "services" and until(update):
                    return update

    return asyncio.run(read())


def _alive(update: dict) -> dict[str, bool]:
    return {service["name"]: service["alive"] for service in update["services"]}


def _printed(lines: queue.Queue[str | None], needle: str, seen: list[str]) -> bool:
    while not lines.empty():
        line = lines.get()
        if line is not None:
            seen.append(line)
    return any(needle in line for line in seen)


def test_the_console_serves_before_the_router_shows_the_system_down_and_lives_through_a_restart():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    flags = ["--port", "0", *bus_flags(endpoint, ROBOT)]
    console = start_view("console", flags)
    perception = None
    seen: list[str] = []
    try:
        down = _services(console.url, lambda update: True)
        assert not down["robot_alive"] and not any(_alive(down).values()), down
        assert console.process.poll() is None
        wait_until(lambda: _printed(console.lines, "waiting for the system", seen), 30, "the waiting line")
        router = zenoh.open(router_config(endpoint))
        perception = tbsnav_process(["perception", *bus_flags(endpoint, ROBOT)])
        wait_until(
            lambda: _printed(console.lines, f"connected to {endpoint}", seen), 60, "the console to connect"
        )
        _services(console.url, lambda update: _alive(update).get("perception", False))
        router.close()
        _services(console.url, lambda update: not _alive(update).get("perception", True))
        router = zenoh.open(router_config(endpoint))
        _services(console.url, lambda update: _alive(update).get("perception", False))
        assert console.process.poll() is None
        router.close()
    finally:
        if perception is not None:
            stop_process(perception)
        code, printed = console.stop()
    assert code == 0 and "Traceback" not in printed + "".join(seen), printed


def test_the_foxglove_bridge_waits_for_the_router_instead_of_exiting():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bridge, lines, _ = spawn_tbsnav(["foxglove", "--port", "0", *bus_flags(endpoint, ROBOT)])
    seen: list[str] = []
    try:
        wait_until(
            lambda: _printed(lines, "foxglove: waiting for the system (no router at", seen), 30, "waiting"
        )
        assert bridge.poll() is None
        router = zenoh.open(router_config(endpoint))
        try:
            wait_until(lambda: _printed(lines, "Foxglove WebSocket server on ws://", seen), 60, "the server")
            assert any(f"connected to {endpoint}" in line for line in seen), seen
        finally:
            router.close()
    finally:
        bridge.send_signal(signal.SIGTERM)
        code = bridge.wait(timeout=15)
    _printed(lines, "", seen)
    assert code == 0 and "Traceback" not in "".join(seen), seen
