"""Test helpers shared by every tier: free ports, Zenoh configs, waiting on conditions, service processes."""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

import zenoh

from common import codec
from common.bus import Service
from common.codec import Message

REPO = Path(__file__).resolve().parents[1]

T = TypeVar("T")


def free_port() -> int:
    """A TCP port on loopback that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def client_config(endpoint: str) -> zenoh.Config:
    """A Zenoh client configuration connecting to ``endpoint`` with multicast scouting off."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def router_config(endpoint: str) -> zenoh.Config:
    """A Zenoh router configuration listening on ``endpoint`` with multicast scouting off."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def wait_until(condition: Callable[[], T], timeout: float = 10.0, what: str = "condition") -> T:
    """Poll ``condition`` until it returns something truthy; fail the test after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    delay = 0.005
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(delay)  # polling interval of a deadline-bounded wait, not synchronisation
        delay = min(delay * 2, 0.1)


class Inbox:
    """Every message on a key, decoded and validated, queued for the test to wait on."""

    def __init__(self, session: zenoh.Session, key: str, schema: str) -> None:
        self.messages: queue.Queue[Message] = queue.Queue()
        self._subscriber = session.declare_subscriber(
            key, lambda sample: self.messages.put(codec.decode(sample.payload.to_bytes(), schema))
        )

    def next(
        self, where: Callable[[Message], Any] = lambda message: True, *, timeout: float = 20.0
    ) -> Message:
        """The next message satisfying ``where`` (others are dropped); fails the test after ``timeout``."""
        return wait_until(lambda: self._take(where), timeout=timeout, what="a matching message")

    def _take(self, where: Callable[[Message], Any]) -> Message | None:
        while True:
            try:
                message = self.messages.get_nowait()
            except queue.Empty:
                return None
            if where(message):
                return message


ServiceT = TypeVar("ServiceT", bound=Service)


@contextmanager
def serving(service: ServiceT) -> Iterator[ServiceT]:
    """Start a service, serve it on a thread until the block ends, then stop it as SIGTERM would."""
    service.start()
    stop = threading.Event()
    worker = threading.Thread(target=service.serve, args=(stop,), daemon=True)
    worker.start()
    try:
        yield service
    finally:
        stop.set()
        worker.join(timeout=10)
        service.stop()


def bus_flags(endpoint: str, robot: str) -> list[str]:
    """The command-line flags that point a tbsnav process at a test router."""
    return ["-m", "client", "-e", endpoint, "--no-multicast-scouting", "--robot", robot]


def tbsnav_process(args: Sequence[str], *, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    """Start ``tbsnav ARGS`` as a separate process (stdout and stderr captured as text)."""
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    full_env.pop("ZENOH_CONFIG", None)
    return subprocess.Popen(
        [sys.executable, "-m", "services.cli", *args],
        cwd=REPO,
        env=full_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def stop_process(process: subprocess.Popen[str], timeout: float = 15.0) -> tuple[int, str, str]:
    """SIGTERM a process and wait for it; returns (exit code, stdout, stderr). Kills it after ``timeout``."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return process.returncode, out, err


def run_tbsnav(
    args: Sequence[str], timeout: float = 120.0, stdin: str | None = None
) -> subprocess.CompletedProcess[str]:
    """Run ``tbsnav ARGS`` to completion and return the result (text)."""
    env = {**os.environ}
    env.pop("ZENOH_CONFIG", None)
    return subprocess.run(
        [sys.executable, "-m", "services.cli", *args],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        input=stdin,
        check=False,
    )
