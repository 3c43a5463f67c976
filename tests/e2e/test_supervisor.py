"""``tbsnav up`` supervising: ready means the first command works, crashes restart, nothing outlives it."""

from __future__ import annotations

import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import zenoh
from support import REPO, client_config, free_port, run_tbsnav, wait_until

from common import codec, messages
from common.keys import Keys
from services.gateway.chat import ChatClient
from services.recorder.reading import info, read_samples

pytestmark = pytest.mark.e2e

PAPER_COMMAND = "Navigate covertly around the building to the car left of the fire hydrant"
"""The introduction's command: the first thing every test sends once the system says it is ready."""

START_S = 120.0
"""Deadline for ``tbsnav up`` to get ready (two shared cores; usually a few seconds)."""

GONE_S = 10.0
"""Deadline for every process of a stopped or killed ``tbsnav up`` to be gone."""

RESTARTED_S = 15.0
"""Deadline for a killed service to be alive again (the 3 s goal is measured in bench/bench_startup.py)."""

SERVICES = ("router", "perception", "planning", "grounding", "executive", "gateway")

TBSNAV = (sys.executable, "-m", "services.cli")


# --- process trees, from /proc -----------------------------------------------------------------


def _parent_of(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[1])


def descendants(root: int) -> set[int]:
    """Every living process below ``root``."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (parent := _parent_of(int(entry))) is not None:
            children.setdefault(parent, []).append(int(entry))
    found, todo = set(), [root]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def running(pid: int) -> bool:
    """Whether ``pid`` is a process that has not ended (a zombie has ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def port_free(endpoint: str) -> bool:
    """Whether a new router could listen on ``endpoint`` (closed connections in TIME_WAIT do not count)."""
    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    with socket.socket() as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, int(port)))
        except OSError:
            return False
    return True


class TreeWatcher:
    """Records every process that appears below a root while it runs, so none can slip away unseen."""

    def __init__(self, root: int) -> None:
        self.root = root
        self.seen: set[int] = set()
        self.commands: dict[int, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for pid in descendants(self.root) - self.seen:
                self.seen.add(pid)
                self.commands[pid] = command_line(pid)
            self._stop.wait(0.02)  # a sampling period, not a synchronisation

    def stop(self) -> set[int]:
        self._stop.set()
        self._thread.join(timeout=5)
        return self.seen


def assert_all_gone(pids: set[int], endpoint: str, what: str) -> None:
    wait_until(lambda: not any(running(pid) for pid in pids), timeout=GONE_S, what=f"{what}: no process left")
    wait_until(lambda: port_free(endpoint), timeout=GONE_S, what=f"{what}: {endpoint} free again")


# --- a running ``tbsnav up`` ---------------------------------------------------------------------


@dataclass
class Up:
    """A ``tbsnav up`` process and everything it printed so far."""

    process: subprocess.Popen[str]
    endpoint: str
    robot: str
    log_dir: Path
    watcher: TreeWatcher
    lines: queue.Queue[str | None] = field(default_factory=queue.Queue)
    printed: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.put(line)
        self.lines.put(None)

    def expect(self, pattern: str, timeout: float = START_S) -> re.Match[str]:
        """Wait for the next printed line that matches ``pattern``; fail if up ends or the deadline passes."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no line like {pattern!r} within {timeout:g} s:\n{self.text}") from None
            if line is None:
                raise AssertionError(f"tbsnav up ended before a line like {pattern!r}:\n{self.text}")
            self.printed.append(line)
            if match := re.search(pattern, line):
                return match

    @property
    def text(self) -> str:
        return "".join(self.printed)

    def pid_of(self, name: str) -> int:
        """The pid up last reported for ``name``."""
        pids = [int(m.group(1)) for m in re.finditer(rf"^\s+{name}\s+pid\s+(\d+)", self.text, re.MULTILINE)]
        assert pids, f"no pid reported for {name}:\n{self.text}"
        return pids[-1]

    def finish(self, timeout: float = 60.0) -> tuple[int, str]:
        """Wait for up to end; returns its exit code and all it printed."""
        try:
            code = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise AssertionError(f"tbsnav up did not end within {timeout:g} s:\n{self.text}") from None
        while (line := self.lines.get(timeout=10)) is not None:
            self.printed.append(line)
        return code, self.text

    def stop(self, sig: int = signal.SIGTERM) -> tuple[int, str]:
        if self.process.poll() is None:
            self.process.send_signal(sig)
        return self.finish()

    def client(self, session: zenoh.Session) -> ChatClient:
        return ChatClient(session, Keys(self.robot), client_id=f"sv-{uuid.uuid4().hex[:6]}", timeout=20)

    def first_command_is_answered(self) -> dict:
        with zenoh.open(client_config(self.endpoint)) as session:
            reply = self.client(session).send(PAPER_COMMAND)
        assert reply.status == "ok", (reply, self.text)
        return reply


def launch(tmp_path: Path, *flags: str) -> Up:
    """Start ``tbsnav up`` on a free port with a robot id of its own (output captured, stderr merged)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    robot = f"sv{uuid.uuid4().hex[:8]}"
    log_dir = tmp_path / f"logs-{robot}"
    process = subprocess.Popen(
        [*TBSNAV, "up", "-l", endpoint, "--robot", robot, "--log-dir", str(log_dir), *flags],
        cwd=REPO,
        env={k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"} | {"PYTHONUNBUFFERED": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    return Up(process, endpoint, robot, log_dir, TreeWatcher(process.pid))


@pytest.fixture
def up_factory(tmp_path) -> Iterator[Callable[..., Up]]:
    """Start ``tbsnav up`` processes; any still running at the end is stopped; none may leave a process."""
    started: list[Up] = []

    def start(*flags: str) -> Up:
        started.append(launch(tmp_path, *flags))
        return started[-1]

    yield start
    for up in started:
        if up.process.poll() is None:
            up.process.send_signal(signal.SIGTERM)
            up.process.wait(timeout=60)
        assert_all_gone(up.watcher.stop(), up.endpoint, "after the test")


def ready(up: Up) -> None:
    up.expect(r"^tbsnav up: ready")


# --- ready means the first command succeeds ------------------------------------------------------


def test_the_first_command_after_ready_succeeds_three_starts_in_a_row(up_factory):
    for attempt in range(3):
        up = up_factory(*(["--follow"] if attempt == 2 else []))
        ready(up)
        reply = up.first_command_is_answered()
        assert reply.path.waypoints, reply
        code, out = up.stop()
        assert code == 0, out
        assert f"tbsnav up: logs in {up.log_dir}" in out
        for name in SERVICES:
            assert re.search(rf"{name}\s+stopped \(0\)", out), (name, out)
        assert "Traceback" not in out
    # --follow: each process's log lines, prefixed by its name.
    for name in ("perception", "planning", "grounding", "gateway"):
        assert re.search(rf"^{name}\s*\| .*alive as tbsnav/{up.robot}/alive/{name}$", out, re.MULTILINE), out
    assert re.search(r"^router\s*\| tbsnav router: up", out, re.MULTILINE), out


# --- supervision -----------------------------------------------------------------------------------


def test_a_killed_service_is_restarted_and_the_next_command_succeeds(up_factory):
    up = up_factory()
    ready(up)
    old = up.pid_of("grounding")
    os.kill(old, signal.SIGKILL)
    up.expect(r"^\s+grounding exited with -9 \(SIGKILL\); restarting it in 0\.2 s")
    new = int(
        up.expect(r"^\s+grounding\s+pid\s+(\d+)\s+alive again in [\d.]+ s \(restart 1\)", RESTARTED_S)[1]
    )
    assert new != old and running(new) and not running(old)
    assert "grounding" in command_line(new) and new in descendants(up.process.pid)
    up.first_command_is_answered()
    log = (up.log_dir / "grounding.log").read_text()
    assert "--- tbsnav up: restart 1 of grounding at" in log
    assert "grounding exited with -9" in (up.log_dir / "up.log").read_text()
    code, out = up.stop()
    assert code == 0, out


def test_a_killed_recorder_is_restarted_into_a_new_file_and_the_cut_one_still_reads(up_factory, tmp_path):
    folder = tmp_path / "recording"
    up = up_factory("--record", str(folder))
    ready(up)
    assert up.text.index("  recorder ") < up.text.index("  perception ")  # first in
    old = up.pid_of("recorder")
    first = wait_until(lambda: next(folder.glob("*.mcap"), None), what="the first recording")
    wait_until(lambda: any(read_samples(first)), what="a first chunk on disk")
    os.kill(old, signal.SIGKILL)
    up.expect(r"^\s+recorder\s+pid\s+\d+\s+alive again in [\d.]+ s \(restart 1\)", RESTARTED_S)
    reply = up.first_command_is_answered()
    code, out = up.stop()
    assert code == 0, out
    assert re.search(r"recorder\s+stopped \(0\)\n\s+router", out), out  # last out, but for the router
    cut, second = sorted(folder.glob("*.mcap"))
    assert first == cut and info(cut).damage  # killed: no summary, readable as far as it was written
    assert any(s.key == Keys(up.robot).world for s in read_samples(cut))
    assert info(second).damage == {}
    replies = [s for s in read_samples(second, keys=Keys(up.robot).gateway_reply)]
    assert [codec.decode(s.payload, messages.CommandReply).command_id for s in replies] == [reply.command_id]


def test_a_crash_loop_is_given_up_with_the_end_of_its_log(up_factory, tmp_path):
    scene = tmp_path / "scene.json"
    shutil.copy(REPO / "common" / "data" / "default_scene.json", scene)
    up = up_factory("--scene", str(scene), "--crash-limit", "3", "--crash-window", "60")
    ready(up)
    scene.unlink()  # every restart of perception now fails on its scene file
    os.kill(up.pid_of("perception"), signal.SIGKILL)
    up.expect(r"^\s+perception exited with -9 \(SIGKILL\); restarting it")
    up.expect(r"^\s+perception exited with 2; restarting it in 0\.4 s", RESTARTED_S)
    given_up = up.expect(
        r"^\s+perception exited with 2: 3 exits within 60 s, a crash loop; not restarting it"
    )
    assert given_up
    after = up.expect(r"cannot read", 5)  # the end of its log follows, with the reason
    assert str(scene) in after.string
    assert up.process.poll() is None, "the rest of the system keeps running"
    assert not any("perception" in command_line(pid) for pid in descendants(up.process.pid))
    with zenoh.open(client_config(up.endpoint)) as session:
        alive = {
            str(r.ok.key_expr).rsplit("/", 1)[1] for r in session.liveliness().get(Keys(up.robot).alive_all)
        }
    assert alive == {"planning", "grounding", "executive", "gateway"}
    code, out = up.stop()
    assert code == 0, out


# --- nothing outlives tbsnav up ---------------------------------------------------------------------


def _started(name: str) -> Callable[[int], bool]:
    """Whether a process ``name`` runs below a pid."""

    def check(root: int) -> bool:
        return any(f"services.cli {name} " in command_line(pid) for pid in descendants(root))

    return check


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP], ids=["kill-9", "SIGHUP"])
def test_no_process_outlives_up(up_factory, sig):
    up = up_factory()
    ready(up)
    children = descendants(up.process.pid)
    assert {command_line(pid).split("services.cli ")[1].split()[0] for pid in children} == set(SERVICES)
    code, out = up.stop(sig)
    assert code == (-9 if sig == signal.SIGKILL else 0), out
    assert_all_gone(up.watcher.stop() | children, up.endpoint, signal.Signals(sig).name)
    if sig == signal.SIGHUP:
        assert "tbsnav up: stopping (SIGHUP)" in out and "Traceback" not in out


@pytest.mark.parametrize("command", ["up", "demo"])
def test_piped_into_head_it_stops_and_leaves_nothing(tmp_path, command):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    pipeline = f"{' '.join(TBSNAV)} {command} -l {endpoint} --log-dir {tmp_path / 'logs'} | head -1"
    shell = subprocess.Popen(["bash", "-c", pipeline], cwd=REPO, stdout=subprocess.PIPE, text=True)
    watcher = TreeWatcher(shell.pid)
    out, _ = shell.communicate(timeout=120)
    assert shell.returncode == 0
    assert out.startswith(f"tbsnav {command}: starting") and out.count("\n") == 1, out
    # When head leaves is a race with the start: whatever had been started must be gone.
    assert_all_gone(watcher.stop(), endpoint, f"tbsnav {command} | head -1")


@pytest.mark.parametrize("command", ["up", "demo"])
def test_stdout_closed_while_the_system_starts_stops_everything(tmp_path, command):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    process = subprocess.Popen(
        [*TBSNAV, command, "-l", endpoint, "--log-dir", str(tmp_path / "logs")],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    watcher = TreeWatcher(process.pid)
    assert process.stdout is not None and process.stderr is not None
    assert process.stdout.readline().startswith(f"tbsnav {command}: starting")
    wait_until(lambda: _started("router")(process.pid), timeout=START_S, what="the router to be started")
    process.stdout.close()  # as head does once it has its line
    assert process.wait(timeout=30) == 0
    assert "Traceback" not in process.stderr.read()
    assert_all_gone(watcher.stop(), endpoint, f"tbsnav {command} with its stdout closed")
    if command == "up":
        log = (tmp_path / "logs" / "up.log").read_text()
        assert "tbsnav up: stopping (stdout closed)" in log, log


# --- signals at any moment of start-up ----------------------------------------------------------------


def test_a_signal_while_up_imports_ends_it_at_once_without_traceback(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # -X importtime reports each import as it ends: zenoh is imported while the subcommands load.
    process = subprocess.Popen(
        [
            sys.executable,
            "-X",
            "importtime",
            *TBSNAV[1:],
            "up",
            "-l",
            endpoint,
            "--log-dir",
            str(tmp_path),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert process.stderr is not None
    for line in process.stderr:
        if re.search(r"\|\s+zenoh$", line):
            break
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=10)
    assert process.returncode == 0, err[-2000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err and out == ""
    assert port_free(endpoint) and not list(tmp_path.iterdir())


_COMMAND = Path(sys.executable).parent / "tbsnav"
"""The ``tbsnav`` command as people run it (the virtual environment's script, with its start-up file)."""


def _python_s_own_start(err: str) -> bool:
    """Whether a traceback lies wholly in the interpreter's own first imports, before any file of the
    virtual environment runs (where no program can set a handler; deploy/python/README.md)."""
    in_python = any(mark in err for mark in ("Fatal Python error: init_", "<frozen site>"))
    return in_python and "site-packages" not in err and str(REPO) not in err


def test_tbsnav_up_stopped_at_any_moment_of_its_start_exits_cleanly(tmp_path):
    # Each `up` starts with SIGINT at its default, as a terminal's foreground job does: a suite run as a
    # background job of a shell has it ignored, children inherit that through exec, and a signal in their
    # first milliseconds would be lost. A caught signal is reset to the default in a child.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _stop_up_at_every_moment_of_its_start(tmp_path)
    finally:
        signal.signal(signal.SIGINT, previous)


def _stop_up_at_every_moment_of_its_start(tmp_path) -> None:
    assert (Path(sysconfig.get_path("purelib")) / "00-tbsnav-hold-signals.pth").exists(), "make install"
    outcomes: list[tuple[float, int | None, str]] = []
    for step in range(40):
        delay = step * 0.01
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        logs = tmp_path / f"run{step}"
        # A session (process group) of its own, signalled whole, as a terminal's Ctrl-C is.
        process = subprocess.Popen(
            [str(_COMMAND), "up", "-l", endpoint, "--log-dir", str(logs)],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        time.sleep(delay)  # the moment of the signal is what varies
        os.killpg(process.pid, signal.SIGINT)
        _out, err = process.communicate(timeout=30)
        outcomes.append((delay, process.returncode, err))
        assert port_free(endpoint), delay
    tracebacks = [(d, code, err) for d, code, err in outcomes if "Traceback" in err or "Fatal" in err]
    ours = [(d, code, err[-1500:]) for d, code, err in tracebacks if not _python_s_own_start(err)]
    assert ours == [], ours
    # Killed by the signal before Python set any handler (-2, nothing printed), or stopped cleanly.
    assert {code for _, code, err in outcomes if not _python_s_own_start(err)} <= {0, -signal.SIGINT}
    # Once Python itself has started (well within 0.2 s, even on a loaded machine), every stop is clean.
    assert all(code == 0 for d, code, _ in outcomes if d >= 0.2), [(d, c) for d, c, _ in outcomes]


@pytest.mark.parametrize(
    ("sig", "moment"),
    [
        (signal.SIGINT, "router"),
        (signal.SIGTERM, "perception"),
        (signal.SIGINT, "planning"),
        (signal.SIGTERM, "gateway"),
    ],
    ids=[
        "SIGINT-router-spawned",
        "SIGTERM-perception-starting",
        "SIGINT-planning-warming-up",
        "SIGTERM-gateway",
    ],
)
def test_a_signal_during_start_up_stops_everything_at_once(up_factory, sig, moment):
    up = up_factory()
    wait_until(lambda: _started(moment)(up.process.pid), timeout=START_S, what=f"{moment} to be started")
    up.process.send_signal(sig)
    code, out = up.finish(timeout=10)  # at once: nothing started has anything to drain yet
    assert code == 0, out
    assert f"tbsnav up: stopping ({signal.Signals(sig).name})" in out, out
    assert "Traceback" not in out and "tbsnav up: ready" not in out, out
    assert_all_gone(up.watcher.stop(), up.endpoint, f"{signal.Signals(sig).name} while {moment} starts")
    for log in up.log_dir.glob("*.log"):
        assert "Traceback" not in log.read_text(), log


# --- clients without a router ---------------------------------------------------------------------------


@pytest.mark.parametrize("command", [["chat", "--send", "hello"], ["grounding"]], ids=["chat", "service"])
def test_without_a_router_clients_say_so_in_one_plain_line(command):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    result = run_tbsnav([*command, "-e", endpoint], timeout=60)
    assert result.returncode == 1
    assert result.stderr.splitlines() == [
        f"tbsnav {command[0]}: no router at {endpoint}: start the system with `tbsnav up`"
    ], result.stderr
    assert ".rs" not in result.stderr and "Traceback" not in result.stderr


def test_a_second_up_on_a_taken_port_refuses_and_touches_nothing_of_the_running_one(tmp_path):
    # What holds the port needs not be a router: a second `tbsnav up` must refuse before writing anything.
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        logs = tmp_path / "logs"
        logs.mkdir()
        running = {"up.log": "the running system's own lines\n", "router.log": "its router\n"}
        for name, text in running.items():
            (logs / name).write_text(text)
        result = run_tbsnav(["up", "-l", f"tcp/127.0.0.1:{port}", "--log-dir", str(logs)], timeout=60)
    assert result.returncode == 1, result.stderr
    assert f"already listens on tcp/127.0.0.1:{port}" in result.stderr
    assert f"-e tcp/127.0.0.1:{port}" in result.stderr
    assert f"e.g. -l tcp/127.0.0.1:{port + 1}" in result.stderr
    assert {path.name: path.read_text() for path in logs.iterdir()} == running
