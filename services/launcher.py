"""``tbsnav up``: the router and every service as separate processes, started in order, stopped in reverse."""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

import zenoh

from common.errors import UserError
from common.keys import DEFAULT_ROBOT, Keys
from common.system import deploy_path, load_system

if TYPE_CHECKING:
    from services.cli import Commands

__all__ = [
    "DEFAULT_ENDPOINT",
    "LaunchError",
    "Launcher",
    "add_launch_arguments",
    "register",
    "service_args_from",
]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where the local router listens (deploy/local.json5)."""

STOP_TIMEOUT_S = 15.0
"""How long a stopped process may take to drain before it is killed."""


Announce = Callable[[str], None]
"""Where the launcher's one-line progress reports go."""


class LaunchError(RuntimeError):
    """A process that would not start or come alive, with the tail of its log."""


@dataclass
class Child:
    """A started process and where its output goes."""

    name: str
    process: subprocess.Popen[bytes]
    log_path: Path
    log: IO[bytes]
    reported_exit: bool = False


@dataclass
class Launcher:
    """Starts the router and the services of deploy/system.toml as processes, and stops them.

    Every service runs ``tbsnav SERVICE -c deploy/local.json5 -e ENDPOINT``,
    with its own extra flags from ``service_args``; its output goes to
    ``log_dir/SERVICE.log``. A service counts as started when its liveliness
    token appears, so the next one starts only once the previous one is ready.
    """

    endpoint: str = DEFAULT_ENDPOINT
    robot: str = DEFAULT_ROBOT
    log_dir: Path = Path("out/logs")
    service_args: dict[str, list[str]] = field(default_factory=dict)
    start_router: bool = True
    start_timeout_s: float = 60.0
    children: list[Child] = field(default_factory=list)
    _watcher: zenoh.Session | None = None
    _alive: set[str] = field(default_factory=set)
    _changed: threading.Condition = field(default_factory=threading.Condition)

    def _spawn(self, name: str, args: Sequence[str]) -> Child:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.log"
        log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        env.pop("ZENOH_CONFIG", None)
        process = subprocess.Popen(
            [sys.executable, "-m", "services.cli", name, *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the children in order
        )
        child = Child(name, process, log_path, log)
        self.children.append(child)
        return child

    def _bus_flags(self) -> list[str]:
        return ["-c", str(deploy_path("local.json5")), "-e", self.endpoint, "--robot", self.robot]

    def _wait_for(self, child: Child, ready: Callable[[], bool]) -> None:
        deadline = time.monotonic() + self.start_timeout_s
        with self._changed:
            while not ready():
                if child.process.poll() is not None:
                    raise LaunchError(
                        f"{child.name} exited with {child.process.returncode}:\n{tail(child.log_path)}"
                    )
                if time.monotonic() > deadline:
                    waited = f"{self.start_timeout_s:g} s"
                    raise LaunchError(
                        f"{child.name} did not come alive within {waited}:\n{tail(child.log_path)}"
                    )
                self._changed.wait(timeout=0.1)

    def _router_reachable(self) -> bool:
        host, port = _host_port(self.endpoint)
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            return False

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        try:
            name = Keys(self.robot).service_from_alive(str(sample.key_expr))
        except ValueError:
            return
        with self._changed:
            (self._alive.add if sample.kind == zenoh.SampleKind.PUT else self._alive.discard)(name)
            self._changed.notify_all()

    def start(self, announce: Announce = print) -> None:
        """Start the router (or join one, without ``start_router``), then the services in order."""
        if self.start_router:
            if self._router_reachable():
                raise LaunchError(f"something already listens on {self.endpoint}; use --no-router to join it")
            router = self._spawn("router", ["-l", self.endpoint, "--robot", self.robot])
            self._wait_for(router, self._router_reachable)
            announce(f"  router      pid {router.process.pid:>7}  listening on {self.endpoint}")
        elif not self._router_reachable():
            raise LaunchError(f"no router on {self.endpoint}; drop --no-router to start one")
        self._watcher = zenoh.open(client_config(self.endpoint))
        self._watcher.liveliness().declare_subscriber(
            Keys(self.robot).alive_all, self._on_liveliness, history=True
        )
        for service in load_system().services:
            child = self._spawn(service.name, [*self._bus_flags(), *self.service_args.get(service.name, [])])
            self._wait_for(child, lambda name=service.name: name in self._alive)
            announce(f"  {service.name:<11} pid {child.process.pid:>7}  alive (log {child.log_path})")

    def alive(self) -> set[str]:
        """The services whose liveliness token is up."""
        with self._changed:
            return set(self._alive)

    def check_children(self, announce: Announce = print) -> list[str]:
        """Names of processes that have exited; each is announced once. The others keep running."""
        gone = []
        for child in self.children:
            if child.process.poll() is not None:
                gone.append(child.name)
                if not child.reported_exit:
                    child.reported_exit = True
                    announce(f"  {child.name} exited with {child.process.returncode}; see {child.log_path}")
        return gone

    def stop(self, announce: Announce = print) -> dict[str, int]:
        """SIGTERM each process in reverse start order and wait for it (kill after a timeout)."""
        codes = {}
        for child in reversed(self.children):
            if child.process.poll() is None:
                child.process.send_signal(signal.SIGTERM)
                try:
                    child.process.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    child.process.kill()
                    child.process.wait()
                announce(f"  {child.name:<11} stopped ({child.process.returncode})")
            codes[child.name] = child.process.returncode
            child.log.close()
        self.children.clear()
        if self._watcher is not None:
            self._watcher.close()
            self._watcher = None
        return codes


def tail(path: Path, lines: int = 15) -> str:
    """The last lines of a log file, indented."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return "    (no log)"
    return "\n".join(f"    {line}" for line in text[-lines:])


def _host_port(endpoint: str) -> tuple[str, int]:
    protocol, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if protocol != "tcp" or not host or not port.isdigit():
        raise UserError(f"--endpoint {endpoint!r}: expected tcp/HOST:PORT")
    return host.strip("[]"), int(port)


def client_config(endpoint: str) -> zenoh.Config:
    """deploy/local.json5 pointed at ``endpoint``."""
    conf = zenoh.Config.from_file(str(deploy_path("local.json5")))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return conf


def service_args_from(items: Sequence[str], scene: str | None, sensed: bool) -> dict[str, list[str]]:
    """Per-service extra flags from ``--with SERVICE=FLAG`` items and the scene options."""
    names = {s.name for s in load_system().services}
    extra: dict[str, list[str]] = {}
    for item in items:
        name, sep, flag = item.partition("=")
        if not sep or name not in names or not flag:
            raise UserError(
                f"--with {item!r}: expected SERVICE=FLAG with SERVICE one of {', '.join(sorted(names))}"
            )
        extra.setdefault(name, []).append(flag)
    perception = extra.setdefault("perception", [])
    if scene:
        perception[:0] = ["--scene", scene]
    if sensed:
        perception.append("--sensed")
    return extra


def add_launch_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags shared by ``tbsnav up`` and ``tbsnav demo``."""
    parser.add_argument(
        "--endpoint", default=DEFAULT_ENDPOINT, help=f"router endpoint (default {DEFAULT_ENDPOINT})"
    )
    parser.add_argument("--robot", default=DEFAULT_ROBOT, help=f"robot id (default {DEFAULT_ROBOT})")
    parser.add_argument("--scene", help="scene file for perception (default: the embedded default scene)")
    parser.add_argument(
        "--sensed", action="store_true", help="perceive by simulated LADAR instead of the oracle"
    )
    parser.add_argument(
        "--with",
        dest="service_flags",
        action="append",
        default=[],
        metavar="SERVICE=FLAG",
        help="pass FLAG to SERVICE, e.g. --with gateway=--deadline=2 (repeatable)",
    )
    parser.add_argument("--log-dir", default="out/logs", help="where each process logs (default out/logs)")


def up(args: argparse.Namespace) -> int:
    """Run the system until Ctrl-C or SIGTERM, then stop it in reverse order."""
    launcher = Launcher(
        endpoint=args.endpoint,
        robot=args.robot,
        log_dir=Path(args.log_dir),
        service_args=service_args_from(args.service_flags, args.scene, args.sensed),
        start_router=not args.no_router,
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"tbsnav up: starting on {args.endpoint} (robot {args.robot})", flush=True)
    try:
        launcher.start(announce=lambda line: print(line, flush=True))
        flags = "" if args.endpoint == DEFAULT_ENDPOINT else f" -e {args.endpoint}"
        robot = "" if args.robot == DEFAULT_ROBOT else f" --robot {args.robot}"
        print(f"tbsnav up: ready; talk to it with: tbsnav chat{flags}{robot}   (Ctrl-C stops)", flush=True)
        while not stop.wait(0.5):
            launcher.check_children(announce=lambda line: print(line, flush=True))
    except LaunchError as error:
        print(f"tbsnav up: {error}", file=sys.stderr, flush=True)
        launcher.stop(announce=lambda line: print(line, flush=True))
        return 1
    print("tbsnav up: stopping", flush=True)
    launcher.stop(announce=lambda line: print(line, flush=True))
    return 0


def register(commands: Commands) -> None:
    """Add ``tbsnav up``."""
    parser = commands.add(
        "up",
        help="start the router, perception, planning, grounding and gateway; Ctrl-C stops them",
        description="Start the whole system as separate processes, each once the previous one is alive; "
        "stop them in reverse order on Ctrl-C or SIGTERM.",
    )
    add_launch_arguments(parser)
    parser.add_argument(
        "--no-router", action="store_true", help="join a router already running on --endpoint"
    )
    parser.set_defaults(run=up)
