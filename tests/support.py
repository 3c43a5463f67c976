"""Test helpers shared by every tier: free ports, Zenoh configs, waiting on conditions, service processes."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

import zenoh

from bench.views import spawn_tbsnav
from common import codec, messages
from common.bus import Service
from common.keys import Keys
from common.messages import Message
from common.pathcost import costs_to_rows
from common.tbs.errors import display_line
from services.gateway.chat import ChatClient

REPO = Path(__file__).resolve().parents[1]

T = TypeVar("T")


CONTRACT_WORDS = re.compile(r"DESIGN\.md|\bC[1-9]\b")
"""What user-facing text (help, README, docs) never cites: the design page and its contract numbers."""


GRAMMAR_NAMES = re.compile(
    r"\b(ACTION|MODE|REL|TO|AND|OR|NOT|ARTICLE|THAT|FOR|FROM|LPAR|RPAR|DOT|WORD|QUOTED|STRAY)\b|\$END"
)
"""The TBS grammar's terminal names: words a person should never read in an error."""

_QUOTED = re.compile(r"'(.*?)'(?=[\s;,.:)?!]|$)")


def leaked_grammar_names(message: str, text: str) -> list[str]:
    """Grammar terminal names in an error ``message`` about ``text``, not counting the person's own words.

    The error may echo the text (the line above the caret) and quote words of
    it ("unexpected 'NOT'"); those are what the person wrote, so they are
    removed first. A quoted word that is not in the text (case counts: 'NOT'
    for the text "not") and any unquoted name still count.
    """
    shown, _ = display_line(text, None)
    echoed = (shown, text)  # the echo is a window of the text, wherever the caret put it
    kept = [
        line
        for line in message.splitlines()
        if not (line.strip() and any(line.strip(" …") in whole for whole in echoed))
    ]
    unquoted = _QUOTED.sub(lambda quoted: "" if quoted.group(1) in text else quoted.group(0), "\n".join(kept))
    return [match.group(0) for match in GRAMMAR_NAMES.finditer(unquoted)]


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


M = TypeVar("M", bound=Message)


class Inbox(Generic[M]):
    """Every message on a key, decoded and validated into its record, queued for the test to wait on."""

    def __init__(self, session: zenoh.Session, key: str, record: type[M]) -> None:
        self.messages: queue.Queue[M] = queue.Queue()
        self._subscriber = session.declare_subscriber(
            key, lambda sample: self.messages.put(codec.decode(sample.payload.to_bytes(), record))
        )

    def next(self, where: Callable[[M], Any] = lambda message: True, *, timeout: float = 20.0) -> M:
        """The next message satisfying ``where`` (others are dropped); fails the test after ``timeout``."""
        return wait_until(lambda: self._take(where), timeout=timeout, what="a matching message")

    def _take(self, where: Callable[[M], Any]) -> M | None:
        while True:
            try:
                message = self.messages.get_nowait()
            except queue.Empty:
                return None
            if where(message):
                return message


def path_cost_answer(
    query: zenoh.Query, costs: Callable[[messages.PathCostRequest], Any], world_seq: int
) -> messages.PathCostRequest:
    """Answer a path-cost query as planning does, with ``costs(request)`` (rows; ``inf`` for no path);
    returns the request, decoded."""
    request = codec.decode(query.payload.to_bytes(), messages.PathCostRequest)
    reply = messages.PathCostReply(
        stamp_ns=codec.now_ns(),
        source="planning",
        request_id=request.request_id,
        costs=costs_to_rows(costs(request)),
        world_seq=world_seq,
    )
    query.reply(query.key_expr, codec.encode(reply))
    return request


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


@dataclass
class RunningSystem:
    """A ``tbsnav up`` process, where to reach it, its processes' pids and logs, and everything it printed."""

    endpoint: str
    robot: str
    process: subprocess.Popen[str]
    pids: dict[str, int]
    log_dir: Path
    lines: queue.Queue[str | None]
    reader: threading.Thread
    recording_dir: Path | None = None

    def recording(self) -> Path:
        """The recording of ``tbsnav up --record``: the one file in its folder (being written until stop)."""
        assert self.recording_dir is not None, "this system was started without --record"
        (path,) = self.recording_dir.glob("*.mcap")
        return path

    def client(self, session: zenoh.Session, name: str | None = None, timeout: float = 20) -> ChatClient:
        """A chat client of this system on ``session``."""
        return ChatClient(
            session, Keys(self.robot), client_id=name or f"e2e-{uuid.uuid4().hex[:6]}", timeout=timeout
        )

    def log(self, name: str) -> str:
        """What process ``name`` (``gateway``, ``planning``, ...) has written to its log so far."""
        return (self.log_dir / f"{name}.log").read_text(encoding="utf-8", errors="replace")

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


def start_system(
    tmp_path: Path,
    *flags: str,
    record: bool = False,
    join: str | None = None,
    env: dict[str, str] | None = None,
    robot: str | None = None,
) -> RunningSystem:
    """Run ``tbsnav up FLAGS`` on a free port with a robot id of its own; return once it says ready.

    With ``record``, the run is recorded (``--record``) into ``tmp_path/recording``. With ``join``, it
    starts no router and its services join the router at that endpoint instead (``-e``). ``env`` adds to
    the processes' environment (a ROS domain); ``robot`` is the robot id (default: a fresh one).
    """
    endpoint = join or f"tcp/127.0.0.1:{free_port()}"
    robot = robot or f"e2e{uuid.uuid4().hex[:8]}"
    log_dir = tmp_path / "logs"
    recording_dir = tmp_path / "recording" if record else None
    if recording_dir is not None:
        flags = ("--record", str(recording_dir), *flags)
    command = ["up", "-e" if join else "-l", endpoint, "--robot", robot, "--log-dir", str(log_dir), *flags]
    process, lines, reader = spawn_tbsnav(command, env=env)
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
            return RunningSystem(endpoint, robot, process, pids, log_dir, lines, reader, recording_dir)


def make_certs(folder: Path, *addresses: str) -> Path:
    """Run ``deploy/secure/make-certs FOLDER ADDRESS...`` (a test CA, certificates, passwords); returns it."""
    subprocess.run(
        [str(REPO / "deploy" / "secure" / "make-certs"), str(folder), *addresses],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHON": sys.executable},
        timeout=120,
    )
    return folder


def secure_client_config(folder: Path, user: str, endpoint: str, **overrides: Any) -> zenoh.Config:
    """A client configuration that logs in to a secure router at ``endpoint`` as ``user`` with the files of
    ``folder``, as ``tbsnav chat --secure`` does; ``overrides`` (Zenoh paths with ``/`` written as ``__``)
    replace settings, to try what the router must refuse."""
    from common.bus import apply_secure
    from common.secure import SecureFiles, client_settings

    conf = client_config(endpoint)
    settings = client_settings(SecureFiles.at(folder), user)
    for path, value in overrides.items():
        section, _, field = path.replace("__", "/").rpartition("/")
        settings[section] = {**settings[section], field: value}
    apply_secure(conf, settings)
    return conf
