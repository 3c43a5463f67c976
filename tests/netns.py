"""Two hosts on one machine: a robot and a laptop as Linux network namespaces joined by a veth pair.

Used by the two-host tests and by bench/bench_recovery.py. Needs root and ``ip`` (iproute2). Every
process started in a host and both namespaces go away in :meth:`TwoHosts.close`, whatever happened.
"""

from __future__ import annotations

import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

SUBNET = "10.213.{n}.{host}/24"
"""The veth pair's addresses: the robot is .1, the laptop .2 (``n`` from the namespace id)."""


class NamespacesUnavailable(RuntimeError):
    """``ip netns`` cannot be used here (not root, no iproute2, no network namespaces in this kernel)."""


def _ip(*args: str) -> None:
    result = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30, check=False)
    if result.returncode != 0:
        raise NamespacesUnavailable(f"`ip {' '.join(args)}` failed: {result.stderr.strip()}")


@dataclass
class Line:
    """One line a host's process printed, and when (monotonic seconds)."""

    text: str
    at: float


@dataclass
class HostProcess:
    """A process running in one host's namespace, its output lines arriving on a queue as printed."""

    name: str
    process: subprocess.Popen[str]
    lines: queue.Queue[Line | None] = field(default_factory=queue.Queue)
    printed: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for text in self.process.stdout:
            self.lines.put(Line(text, time.monotonic()))
        self.lines.put(None)

    def expect(self, needle: str, timeout: float) -> Line:
        """The next line that contains ``needle``; raises ``AssertionError`` at the deadline or the end."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(
                    f"{self.name}: no line with {needle!r} within {timeout:g} s:\n{''.join(self.printed)}"
                ) from None
            if line is None:
                raise AssertionError(f"{self.name} ended before {needle!r}:\n{''.join(self.printed)}")
            self.printed.append(line.text)
            if needle in line.text:
                return line

    def drain(self) -> str:
        """Everything printed so far (the lines not yet read by :meth:`expect` included)."""
        while True:
            try:
                line = self.lines.get_nowait()
            except queue.Empty:
                return "".join(self.printed)
            if line is None:
                self.lines.put(None)  # the end stays seen by later calls
                return "".join(self.printed)
            self.printed.append(line.text)

    def pid_of(self, name: str) -> int:
        """The pid that this ``tbsnav up`` last reported for its process ``name``."""
        pids = re.findall(rf"^\s+{name}\s+pid\s+(\d+)", self.drain(), re.MULTILINE)
        assert pids, f"{self.name}: no pid reported for {name}:\n{''.join(self.printed)}"
        return int(pids[-1])

    def stop(self, timeout: float = 60.0) -> int:
        """SIGTERM and wait (SIGKILL after ``timeout``); returns the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            return self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


class Chat:
    """``tbsnav chat --stdin`` in a host: one command in, its reply (a dict) out."""

    def __init__(self, process: HostProcess) -> None:
        self._host = process

    def send(self, text: str, timeout: float = 30.0) -> dict:
        """Send ``text`` and return the reply of the chat's JSON line."""
        assert self._host.process.stdin is not None
        self._host.process.stdin.write(text + "\n")
        self._host.process.stdin.flush()
        line = self._host.expect('"status"', timeout)
        return json.loads(line.text)

    def close(self) -> int:
        """End the chat (end of input) and wait for it."""
        assert self._host.process.stdin is not None
        self._host.process.stdin.close()
        try:
            return self._host.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            return self._host.stop()


_PROBE = """
import sys, time, zenoh
from common.keys import Keys
from common.system import deploy_path
keys, secure, names = Keys(sys.argv[1]), sys.argv[2], sys.argv[3:]
conf = zenoh.Config.from_file(str(deploy_path("local.json5")))
if secure != "-":  # logged in as the supervisor, who may watch every token
    from common.bus import apply_secure
    from common.secure import SecureFiles, client_settings
    apply_secure(conf, client_settings(SecureFiles.at(secure), "supervisor"))
with zenoh.open(conf) as session:
    print("probing", flush=True)
    present = None
    for line in sys.stdin:
        want = line.strip() == "back"
        while True:
            tokens = {str(r.ok.key_expr) for r in session.liveliness().get(keys.alive_all, timeout=1) if r.ok}
            present = all(keys.alive(name) in tokens for name in names)
            if present == want:
                break
            time.sleep(0.02)  # the probe's polling period
        print("back" if want else "gone", flush=True)
"""
"""Waits, through the host's own router, until the named services' liveliness tokens are all there ("back")
or not all there ("gone"), as asked on standard input, polling every 20 ms; with a secure folder (else
"-"), logged in as the supervisor."""


class Probe:
    """A process in one host that tells when services of the other host are reachable again, or not."""

    def __init__(self, process: HostProcess) -> None:
        self._host = process
        process.expect("probing", 60)

    def wait(self, state: str, timeout: float) -> float:
        """Wait until the services are ``back`` or ``gone``; returns when it saw it (monotonic seconds)."""
        assert self._host.process.stdin is not None
        self._host.process.stdin.write(state + "\n")
        self._host.process.stdin.flush()
        return self._host.expect(state, timeout).at


class TwoHosts:
    """Namespaces ``robot`` and ``laptop`` joined by a veth pair; :meth:`close` undoes everything.

    Raises :class:`NamespacesUnavailable` at construction when ``ip netns`` cannot be used.
    """

    HOSTS = ("robot", "laptop")

    def __init__(self) -> None:
        if shutil.which("ip") is None:
            raise NamespacesUnavailable("`ip` (iproute2) is not installed: apt-get install -y iproute2")
        if os.geteuid() != 0:
            raise NamespacesUnavailable("network namespaces need root (ip netns add)")
        tag = uuid.uuid4().hex[:6]
        n = int(tag, 16) % 250 + 1
        self.names = {host: f"tbs{host[0]}{tag}" for host in self.HOSTS}
        self._veth = {"robot": f"vr{tag}", "laptop": f"vl{tag}"}
        self.address = {"robot": SUBNET.format(n=n, host=1), "laptop": SUBNET.format(n=n, host=2)}
        self.processes: list[HostProcess] = []
        self._made: list[str] = []
        try:
            for host in self.HOSTS:
                _ip("netns", "add", self.names[host])
                self._made.append(self.names[host])
                _ip("-n", self.names[host], "link", "set", "lo", "up")
            _ip("link", "add", self._veth["robot"], "type", "veth", "peer", "name", self._veth["laptop"])
            for host in self.HOSTS:
                _ip("link", "set", self._veth[host], "netns", self.names[host])
                _ip("-n", self.names[host], "addr", "add", self.address[host], "dev", self._veth[host])
                _ip("-n", self.names[host], "link", "set", self._veth[host], "up")
        except BaseException:
            self.close()
            raise

    def ip(self, host: str) -> str:
        """The address of ``host`` on the link (no prefix length)."""
        return self.address[host].split("/")[0]

    def start(self, host: str, name: str, args: list[str], *, stdin: bool = False) -> HostProcess:
        """Run ``tbsnav ARGS`` in ``host``'s namespace (stdout and stderr merged, as text)."""
        return self.spawn_python(host, name, ["-m", "services.cli", *args], stdin=stdin)

    def spawn_python(self, host: str, name: str, python_args: list[str], *, stdin: bool) -> HostProcess:
        """Run ``python PYTHON_ARGS`` in ``host``'s namespace, in the repository (stdout, stderr merged)."""
        env = {k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"} | {"PYTHONUNBUFFERED": "1"}
        process = subprocess.Popen(
            ["ip", "netns", "exec", self.names[host], sys.executable, *python_args],
            cwd=REPO,
            env=env,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        started = HostProcess(f"{host} {name}", process)
        self.processes.append(started)
        return started

    def up(self, host: str, robot: str, log_dir: Path, *flags: str, timeout: float = 120.0) -> HostProcess:
        """``tbsnav up --profile HOST --robot ROBOT`` in ``host``, returned once it says it is ready."""
        process = self.start(
            host, "up", ["up", "--profile", host, "--robot", robot, "--log-dir", str(log_dir), *flags]
        )
        process.expect("tbsnav up: ready", timeout)
        return process

    def probe(self, host: str, robot: str, services: list[str], secure: Path | None = None) -> Probe:
        """A :class:`Probe` in ``host`` of ``services`` of ``robot``, through ``host``'s router (logged in
        with the files of ``secure`` on a secure system)."""
        folder = str(secure) if secure is not None else "-"
        started = self.spawn_python(host, "probe", ["-c", _PROBE, robot, folder, *services], stdin=True)
        return Probe(started)

    def chat(self, host: str, robot: str, *flags: str) -> Chat:
        """A ``tbsnav chat --stdin`` client in ``host``, of its local router."""
        return Chat(self.start(host, "chat", ["chat", "--stdin", "--robot", robot, *flags], stdin=True))

    def cut(self) -> None:
        """Take the link down (both ends lose carrier, as when a cable is pulled)."""
        _ip("-n", self.names["robot"], "link", "set", self._veth["robot"], "down")

    def restore(self) -> None:
        """Bring the link back up."""
        _ip("-n", self.names["robot"], "link", "set", self._veth["robot"], "up")

    def close(self) -> None:
        """Stop every process started here (latest first), then delete both namespaces (and the veth)."""
        for process in reversed(self.processes):
            process.stop()
        self.processes.clear()
        for name in reversed(self._made):
            subprocess.run(["ip", "netns", "delete", name], capture_output=True, timeout=30, check=False)
        self._made.clear()
