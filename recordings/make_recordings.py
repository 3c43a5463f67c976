"""Make recordings/*.mcap again: real runs of the system (`tbsnav up --record`) driven by `tbsnav chat`."""

from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
START_TIMEOUT_S = 180.0


@dataclass(frozen=True)
class Run:
    """A recording: the flags of `tbsnav up` and the lines sent with `tbsnav chat`."""

    up_flags: tuple[str, ...]
    commands: tuple[str, ...]


RUNS = {
    "default-scene.mcap": Run(
        (),
        (
            "Navigate to Building right of Traffic Cone",
            "Navigate to the car behnid the grass",
            "Navigate to the car",
            "the first one",
            "Navigate covertly around the building to the car left of the fire hydrant",
            "Navigate to Car behind of Grass and right of Grass",
        ),
    ),
    # Perception senses, but each command is grounded and planned once, not driven in the loop: the
    # recorded-traffic tests replay grounding's and planning's traffic, which a driven command does not pass.
    "sensed.mcap": Run(
        ("--with", "perception=--sensed"),
        (
            "Navigate quickly to the building left of the traffic cone",
            "Navigate to the car not near the building",
            "the first one",
            "Navigate covertly to the fire hydrant",
        ),
    ),
}
"""Each recording of recordings/, as recordings/README.md describes it."""


def _free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def _tbsnav(*args: str) -> list[str]:
    return [sys.executable, "-m", "services.cli", *args]


def _wait_ready(up: subprocess.Popen[str]) -> None:
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        assert up.stdout is not None
        for line in up.stdout:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    seen = []
    while True:
        try:
            line = lines.get(timeout=START_TIMEOUT_S)
        except queue.Empty:
            raise SystemExit("tbsnav up did not get ready:\n" + "".join(seen)) from None
        if line is None:
            raise SystemExit("tbsnav up ended before it was ready:\n" + "".join(seen))
        seen.append(line)
        if "ready" in line:
            return


def make(name: str, run: Run) -> Path:
    """Run the system with a recorder, send the commands, stop it, and keep the recording as ``name``."""
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"} | {"PYTHONUNBUFFERED": "1"}
    with tempfile.TemporaryDirectory(prefix="tbsnav-recording-") as folder:
        endpoint = _free_endpoint()
        up = subprocess.Popen(
            _tbsnav("up", "-l", endpoint, "--record", folder, "--log-dir", f"{folder}/logs", *run.up_flags),
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            _wait_ready(up)
            sends = [part for text in run.commands for part in ("--send", text)]
            chat = subprocess.run(
                _tbsnav("chat", "-e", endpoint, *sends),
                cwd=REPO,
                env=env,
                capture_output=True,
                text=True,
                timeout=120,
                check=True,
            )
        finally:
            up.send_signal(signal.SIGTERM)
            code = up.wait(timeout=120)
        if code != 0:
            raise SystemExit(f"tbsnav up exited with {code}")
        (recorded,) = Path(folder).glob("*.mcap")
        target = HERE / name
        shutil.move(recorded, target)
    statuses = [json.loads(line)["status"] for line in chat.stdout.splitlines()]
    print(f"{target.relative_to(REPO)}: {target.stat().st_size:,} bytes; replies {', '.join(statuses)}")
    return target


def main() -> int:
    """Make every recording of :data:`RUNS`, or those named on the command line."""
    names = sys.argv[1:] or list(RUNS)
    for name in names:
        make(name, RUNS[name])
    return 0


if __name__ == "__main__":
    sys.exit(main())
