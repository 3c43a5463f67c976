"""ROS 2 in the tests: a DDS domain of each test's own, kept on this machine, and the test robot's process."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from support import REPO, free_port

__all__ = ["RosRobot", "ros_domain"]

ROBOT_SCRIPT = REPO / "tests" / "ros2_robot.py"


def ros_domain() -> dict[str, str]:
    """The environment of one test's ROS 2 processes: discovery on this machine only, and a domain id of
    its own, drawn from a free port (engineers run tests at once here; two tests in one domain would see
    each other's topics). Fast DDS takes ids 0..232 on one host; 0 and the low ones are what people use."""
    return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(20 + free_port() % 200)}


class RosRobot:
    """The ROS 2 test robot (``tests/ros2_robot.py``) as a process: orders in, what it received out."""

    def __init__(self, env: dict[str, str], namespace: str = "/") -> None:
        full_env = {**os.environ, **env, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(REPO)}
        self.process = subprocess.Popen(
            [sys.executable, str(ROBOT_SCRIPT), "--ns", namespace],
            cwd=REPO,
            env=full_env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._lines: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self.received: list[dict[str, Any]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.next(lambda line: "ready" in line, timeout=60)

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            if line.startswith("{"):
                self._lines.put(json.loads(line))
        self._lines.put(None)

    def order(self, **order: Any) -> None:
        """Send one order (see ``tests/ros2_robot.py``)."""
        assert self.process.stdin is not None
        self.process.stdin.write(json.dumps(order) + "\n")
        self.process.stdin.flush()

    def next(self, where: Callable[[dict[str, Any]], Any], timeout: float = 30.0) -> dict[str, Any]:
        """The first line received from now on (or kept from before) that ``where`` accepts."""
        for line in self.received:
            if where(line):
                self.received.remove(line)
                return line
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"the ROS robot received nothing matching within {timeout:g} s")
            try:
                line = self._lines.get(timeout=left)
            except queue.Empty:
                continue
            if line is None:
                raise AssertionError(f"the ROS robot ended: {self.stop()}")
            if where(line):
                return line
            self.received.append(line)

    def reply(self, timeout: float = 30.0) -> dict[str, Any]:
        """The next ``/tbsnav/reply``, decoded."""
        return self.next(lambda line: "reply" in line, timeout)["reply"]

    def forget(self) -> None:
        """Drop what was received and not taken yet."""
        self.received.clear()
        while not self._lines.empty():
            line = self._lines.get_nowait()
            if line is None:
                self._lines.put(None)
                return

    def stop(self) -> str:
        """Ask it to quit, wait for it (kill it after 10 s); returns its stderr."""
        if self.process.poll() is None:
            with contextlib.suppress(OSError):  # it ended already: nothing to ask
                self.order(quit=True)
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        assert self.process.stderr is not None
        return self.process.stderr.read()
