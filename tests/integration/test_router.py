"""``tbsnav router`` as a process: clients meet through it, and SIGTERM ends it with exit 0."""

from __future__ import annotations

import queue
import threading

import pytest
import zenoh
from support import client_config, free_port, run_tbsnav, stop_process, tbsnav_process, wait_until

pytestmark = pytest.mark.integration


def read_lines(stream) -> queue.Queue[str]:
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in stream], daemon=True).start()
    return lines


def test_router_relays_between_clients_and_stops_cleanly():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = tbsnav_process(["router", "-l", endpoint])
    try:
        banner = read_lines(router.stdout).get(timeout=30)
        assert "tbsnav router: up" in banner and endpoint in banner
        with zenoh.open(client_config(endpoint)) as a, zenoh.open(client_config(endpoint)) as b:
            got: queue.Queue[bytes] = queue.Queue()
            subscriber = b.declare_subscriber("tbsnav/test/**", lambda s: got.put(s.payload.to_bytes()))
            publisher = a.declare_publisher("tbsnav/test/hello")
            wait_until(lambda: publisher.matching_status.matching, what="the subscriber behind the router")
            publisher.put(b"hi")
            assert got.get(timeout=10) == b"hi"
            subscriber.undeclare()
    finally:
        code, _, err = stop_process(router)
    assert code == 0, err


def test_help_lists_the_subcommands():
    result = run_tbsnav(["--help"])
    assert result.returncode == 0
    assert "router" in result.stdout
    router_help = run_tbsnav(["router", "--help"])
    assert router_help.returncode == 0
    for flag in ("--config", "--mode", "--connect", "--listen", "--cfg", "--robot"):
        assert flag in router_help.stdout


def test_router_on_a_taken_port_fails_with_one_line():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    first = tbsnav_process(["router", "-l", endpoint])
    try:
        assert "up" in read_lines(first.stdout).get(timeout=30)
        second = run_tbsnav(["router", "-l", endpoint], timeout=60)
        assert second.returncode == 1
        assert "tbsnav router: cannot open a Zenoh session" in second.stderr
        assert "Traceback" not in second.stderr
    finally:
        stop_process(first)
