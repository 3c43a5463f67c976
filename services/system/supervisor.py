"""``tbsnav up``: the router and every service as supervised processes that never outlive it."""

from __future__ import annotations

import argparse
import collections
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
from datetime import datetime
from enum import Enum
from pathlib import Path
from typing import IO

import zenoh

from common import stopping
from common.bus import open_session
from common.errors import UserError
from common.keys import DEFAULT_ROBOT, Keys
from common.system import deploy_path, load_system
from services.system.defaults import DEFAULT_CRASH_LIMIT, DEFAULT_CRASH_WINDOW_S, DEFAULT_ENDPOINT
from services.system.output import Announce, LogFollower, Output, tail
from services.system.profiles import placement
from services.system.spawner import Spawner, child_setup

__all__ = [
    "DEFAULT_ENDPOINT",
    "LaunchError",
    "Launcher",
    "Output",
    "RestartPolicy",
    "StartInterrupted",
    "client_config",
    "router_endpoint",
    "service_args_from",
    "tail",
]

STOP_TIMEOUT_S = 15.0
"""How long a serving process may take to drain after SIGTERM before it is killed."""

STARTING_STOP_TIMEOUT_S = 3.0
"""How long a process that is not alive yet (nothing to drain) may take to end after SIGTERM."""

SUPERVISE_PERIOD_S = 0.1
"""How often ``tbsnav up`` looks at its children (exits, restarts due, tokens)."""


class LaunchError(RuntimeError):
    """A process that would not start or come alive, with the tail of its log."""


class StartInterrupted(RuntimeError):
    """The start was stopped (a signal, or the output closed) before the system was ready."""


@dataclass(frozen=True)
class RestartPolicy:
    """When a crashed process is started again, and when the launcher gives up on it.

    The n-th restart within ``window_s`` waits ``first_delay_s * 2**(n-1)``
    seconds (at most ``max_delay_s``); the ``limit``-th exit within
    ``window_s`` seconds is a crash loop: the process is left stopped.
    ``limit=1`` never restarts.
    """

    limit: int = DEFAULT_CRASH_LIMIT
    window_s: float = DEFAULT_CRASH_WINDOW_S
    first_delay_s: float = 0.2
    max_delay_s: float = 5.0

    def delay(self, recent_exits: int) -> float:
        """The pause before the restart that follows ``recent_exits`` exits within the window."""
        return min(self.first_delay_s * 2 ** max(0, recent_exits - 1), self.max_delay_s)


class State(Enum):
    """Where a supervised process is in its life."""

    STARTING = "starting"
    ALIVE = "alive"
    RESTART_DUE = "waiting to restart"
    GIVEN_UP = "given up"
    STOPPED = "stopped"


@dataclass
class Child:
    """A supervised process: how to start it, the current process, and its exit history."""

    name: str
    args: list[str]
    log_path: Path
    process: subprocess.Popen[bytes]
    log: IO[bytes]
    spawned_at: float
    state: State = State.STARTING
    restarts: int = 0
    exits: collections.deque[float] = field(default_factory=collections.deque)
    restart_at: float = 0.0


# --- the launcher ----------------------------------------------------------------------------------


@dataclass
class Launcher:
    """Starts the router and the services of deploy/system.toml as processes, restarts them, stops them.

    The router runs ``tbsnav router -l LISTEN`` (``listen``, by default
    ``endpoint``) with ``router_args``; every service runs ``tbsnav SERVICE
    -c deploy/local.json5 -e ENDPOINT`` with ``bus_args`` and its own extra
    flags from ``service_args``; each one's output goes to
    ``log_dir/NAME.log`` (appended to on a restart). ``services`` limits
    which services run (a host's, :mod:`services.system.profiles`); an
    optional service (the recorder) runs only when named in ``optional``.
    ``watcher_config`` is the configuration of the session that follows the
    liveliness tokens (default: local.json5 pointed at ``endpoint``). A service counts as
    started when its liveliness token appears, so the next one starts only
    once the previous one is ready. :meth:`supervise` restarts a process that
    exits, after the pause of ``restart``, and gives up on it in a crash loop.
    Every child gets SIGKILL from the kernel if the launcher dies, so none
    outlives it. Setting ``stop`` (a signal) interrupts :meth:`start`.
    """

    endpoint: str = DEFAULT_ENDPOINT
    robot: str = DEFAULT_ROBOT
    log_dir: Path = Path("out/logs")
    service_args: dict[str, list[str]] = field(default_factory=dict)
    start_router: bool = True
    start_timeout_s: float = 60.0
    restart: RestartPolicy = field(default_factory=RestartPolicy)
    stop_event: threading.Event = field(default_factory=threading.Event)
    optional: frozenset[str] = frozenset()
    listen: str | None = None
    router_args: tuple[str, ...] = ()
    bus_args: tuple[str, ...] = ()
    services: frozenset[str] | None = None
    watcher_config: Callable[[], zenoh.Config] | None = None
    children: list[Child] = field(default_factory=list)
    _watcher: zenoh.Session | None = None
    _alive_since: dict[str, float] = field(default_factory=dict)
    _changed: threading.Condition = field(default_factory=threading.Condition)
    _spawner: Spawner = field(default_factory=Spawner)
    _stopping: bool = False

    # -- processes --
    def _command(self, name: str) -> list[str]:
        if name == "router":
            return ["-l", self.listen or self.endpoint, "--robot", self.robot, *self.router_args]
        bus = ["-c", str(deploy_path("local.json5")), "-e", self.endpoint, "--robot", self.robot]
        return [*bus, *self.bus_args, *self.service_args.get(name, [])]

    def _popen(self, name: str, args: Sequence[str], log: IO[bytes]) -> subprocess.Popen[bytes]:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        env.pop("ZENOH_CONFIG", None)
        service = None if name == "router" else load_system().service(name)
        command = name if service is None else service.subcommand
        return self._spawner.popen(
            [sys.executable, "-m", "services.cli", command, *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the children in order
            preexec_fn=child_setup(os.getpid(), 0 if service is None else service.niceness),
        )

    def _spawn(self, name: str) -> Child:
        if self.stop_event.is_set():
            raise StartInterrupted(f"stopped before {name} was started")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.log"
        log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        args = self._command(name)
        child = Child(name, args, log_path, self._popen(name, args, log), log, time.monotonic())
        self.children.append(child)
        return child

    def _respawn(self, child: Child, announce: Announce) -> None:
        child.restarts += 1
        child.log.close()
        child.log = open(child.log_path, "ab")  # noqa: SIM115 - closed in stop()
        stamp = datetime.now().isoformat(sep=" ", timespec="seconds")
        child.log.write(f"--- tbsnav up: restart {child.restarts} of {child.name} at {stamp} ---\n".encode())
        child.log.flush()
        child.process = self._popen(child.name, child.args, child.log)
        child.spawned_at = time.monotonic()
        child.state = State.STARTING
        announce(f"  {child.name:<11} pid {child.process.pid:>7}  restarting (restart {child.restarts})")

    # -- readiness --
    def _router_reachable(self) -> bool:
        return endpoint_listening(self.endpoint)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        try:
            name = Keys(self.robot).service_from_alive(str(sample.key_expr))
        except ValueError:
            return
        with self._changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive_since[name] = time.monotonic()
            else:
                self._alive_since.pop(name, None)
            self._changed.notify_all()

    def _ready(self, child: Child) -> bool:
        """Whether this process (not an earlier one of the same name) is ready."""
        if child.name == "router":
            return self._router_reachable()
        with self._changed:
            return self._alive_since.get(child.name, -1.0) >= child.spawned_at

    def _wait_until_ready(self, child: Child) -> None:
        deadline = child.spawned_at + self.start_timeout_s
        with self._changed:
            while not self._ready(child):
                if self.stop_event.is_set():
                    raise StartInterrupted(f"stopped while {child.name} was starting")
                for started in self.children:  # this one, or one that came alive before it
                    if started.process.poll() is not None:
                        raise LaunchError(
                            f"{started.name} exited with {_exit_words(started.process.returncode)}:\n"
                            + tail(started.log_path)
                        )
                if time.monotonic() > deadline:
                    waited = f"{self.start_timeout_s:g} s"
                    raise LaunchError(
                        f"{child.name} did not come alive within {waited}:\n{tail(child.log_path)}"
                    )
                self._changed.wait(timeout=0.05)
        child.state = State.ALIVE

    # -- lifecycle --
    def start(self, announce: Announce = print) -> None:
        """Start the router (or join one, without ``start_router``), then the services in order.

        Raises :class:`LaunchError` when a process fails to come alive and
        :class:`StartInterrupted` when ``stop_event`` is set meanwhile; either
        way, :meth:`stop` stops what was started.
        """
        self._stopping = False
        if self.start_router:
            if self._router_reachable():
                raise LaunchError(taken_endpoint_message(self.endpoint))
            router = self._spawn("router")
            self._wait_until_ready(router)
            listening = self.listen or self.endpoint
            announce(f"  router      pid {router.process.pid:>7}  listening on {listening}")
        elif not self._router_reachable():
            raise LaunchError(f"no router on {self.endpoint}; start one there with -l {self.endpoint}")
        try:
            conf = self.watcher_config() if self.watcher_config else client_config(self.endpoint)
            self._watcher = open_session(conf)
        except (ConnectionError, ValueError) as error:
            raise LaunchError(str(error)) from None
        self._watcher.liveliness().declare_subscriber(
            Keys(self.robot).alive_all, self._on_liveliness, history=True
        )
        for service in load_system().services:
            if service.optional and service.name not in self.optional:
                continue
            if self.services is not None and service.name not in self.services:
                continue
            child = self._spawn(service.name)
            self._wait_until_ready(child)
            seconds = time.monotonic() - child.spawned_at
            where = f"(log {child.log_path})"
            announce(f"  {service.name:<11} pid {child.process.pid:>7}  alive in {seconds:.1f} s {where}")

    def alive(self) -> set[str]:
        """The services whose liveliness token is up."""
        with self._changed:
            return set(self._alive_since)

    def pids(self) -> dict[str, int]:
        """The pid of each process that is running."""
        return {c.name: c.process.pid for c in self.children if c.process.poll() is None}

    def log_paths(self) -> dict[str, Path]:
        """Each process's log file."""
        return {c.name: c.log_path for c in self.children}

    def supervise(self, announce: Announce = print) -> None:
        """One look at every child: report and schedule exits, restart what is due, see who came back."""
        if self._stopping:
            return
        now = time.monotonic()
        for child in self.children:
            if child.state in (State.STARTING, State.ALIVE) and child.process.poll() is not None:
                self._exited(child, announce)
            elif child.state == State.STARTING and self._ready(child):
                child.state = State.ALIVE
                took = now - child.spawned_at
                announce(
                    f"  {child.name:<11} pid {child.process.pid:>7}  alive again in {took:.1f} s "
                    f"(restart {child.restarts})"
                )
            elif child.state == State.STARTING and now > child.spawned_at + self.start_timeout_s:
                announce(
                    f"  {child.name} did not come alive within {self.start_timeout_s:g} s of its restart; "
                    "killing it"
                )
                child.process.kill()
            elif child.state == State.RESTART_DUE and now >= child.restart_at:
                self._respawn(child, announce)

    def _exited(self, child: Child, announce: Announce) -> None:
        now = time.monotonic()
        child.exits.append(now)
        while child.exits and child.exits[0] < now - self.restart.window_s:
            child.exits.popleft()
        code = _exit_words(child.process.returncode)
        recent = len(child.exits)
        if recent >= self.restart.limit:
            child.state = State.GIVEN_UP
            announce(
                f"  {child.name} exited with {code}: {recent} exits within {self.restart.window_s:g} s, "
                f"a crash loop; not restarting it. The end of {child.log_path}:\n{tail(child.log_path)}"
            )
            return
        delay = self.restart.delay(recent)
        child.state, child.restart_at = State.RESTART_DUE, now + delay
        announce(f"  {child.name} exited with {code}; restarting it in {delay:.1f} s (see {child.log_path})")

    def given_up(self) -> list[str]:
        """The processes left stopped after a crash loop."""
        return [c.name for c in self.children if c.state == State.GIVEN_UP]

    def stop(self, announce: Announce = print) -> dict[str, int | None]:
        """SIGTERM each process in reverse start order and wait for it (kill after a timeout).

        A process still starting has nothing to drain and gets a short
        timeout; one serving gets :data:`STOP_TIMEOUT_S` to drain.
        """
        self._stopping = True
        codes: dict[str, int | None] = {}
        for child in reversed(self.children):
            if child.process.poll() is None:
                timeout = STOP_TIMEOUT_S if child.state == State.ALIVE else STARTING_STOP_TIMEOUT_S
                child.process.send_signal(signal.SIGTERM)
                try:
                    child.process.wait(timeout=timeout)
                except subprocess.TimeoutExpired:
                    child.process.kill()
                    child.process.wait()
                announce(f"  {child.name:<11} stopped ({child.process.returncode})")
            codes[child.name] = child.process.returncode
            child.state = State.STOPPED
            child.log.close()
        self.children.clear()
        if self._watcher is not None:
            self._watcher.close()
            self._watcher = None
        self._spawner.close()
        with self._changed:
            self._alive_since.clear()
        return codes


def _exit_words(code: int | None) -> str:
    """``-9 (SIGKILL)`` for a process killed by a signal, else the exit status."""
    if code is not None and code < 0:
        return f"{code} ({stopping.signal_name(-code)})"
    return str(code)


def endpoint_listening(endpoint: str) -> bool:
    """Whether something accepts TCP connections at ``endpoint`` (``tcp/HOST:PORT``)."""
    host, port = _host_port(endpoint)
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


def taken_endpoint_message(endpoint: str) -> str:
    """Why ``tbsnav up`` will not start a router on ``endpoint``, and the two ways on, with example values."""
    _, port = _host_port(endpoint)
    elsewhere = f"{endpoint.rpartition(':')[0]}:{port + 1 if port < 65535 else port - 1}"
    return (
        f"something already listens on {endpoint} (another tbsnav up?); join it with -e {endpoint}, "
        f"or listen elsewhere, e.g. -l {elsewhere}"
    )


def _host_port(endpoint: str) -> tuple[str, int]:
    protocol, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if protocol not in ("tcp", "tls") or not host or not port.isdigit():
        raise UserError(f"endpoint {endpoint!r}: expected tcp/HOST:PORT")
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
        # A robot that senses runs every command in the loop: the executive drives navigate and observe too.
        extra.setdefault("gateway", []).append("--in-the-loop")
    return extra


def router_endpoint(args: argparse.Namespace, default: str = DEFAULT_ENDPOINT) -> tuple[str, bool]:
    """Where the router is and whether to start it, from ``-l``/``-e`` (see :func:`add_launch_arguments`)."""
    if args.connect is not None:
        return args.connect, False
    return args.listen or default, True


def up(args: argparse.Namespace) -> int:
    """Run and supervise the system until SIGINT, SIGTERM, SIGHUP or a closed stdout; then stop it."""
    stop = stopping.flag_on_signal()
    where = placement(args)
    log_dir = Path(args.log_dir).resolve()
    policy = RestartPolicy(limit=args.crash_limit, window_s=args.crash_window)
    service_args = service_args_from(args.service_flags, args.scene, args.sensed)
    if args.record is not None:
        host = load_system().service("recorder").host
        if where.profile is not None and where.profile != host:
            raise UserError(f"--record: the recorder runs on the {host}; record there (--profile {host})")
        args.record = Path(args.record).resolve()
        try:
            args.record.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise UserError(f"--record {args.record}: {error.strerror or error}") from None
        # This robot's keys; a folder, so that a restarted recorder starts a file of its own.
        recording = ["-o", str(args.record), "--keys", Keys(args.robot).everything]
        service_args["recorder"] = [*recording, *service_args.get("recorder", [])]
    if where.start_router and endpoint_listening(where.endpoint):
        # Refused before anything is written: the running system's logs (up.log among them) stay its own.
        print(f"tbsnav up: {taken_endpoint_message(where.endpoint)}", file=sys.stderr)
        return 1
    output = Output(log_dir / "up.log")
    launcher = Launcher(
        endpoint=where.endpoint,
        robot=args.robot,
        log_dir=log_dir,
        service_args=service_args,
        start_router=where.start_router,
        restart=policy,
        stop_event=stop,
        optional=frozenset(
            name for name, wanted in (("recorder", args.record is not None), ("ros2", args.ros2)) if wanted
        ),
        listen=where.listen,
        router_args=where.router_args,
        bus_args=where.bus_args,
        services=where.services,
        watcher_config=where.watcher_config,
    )
    follower = LogFollower(output, launcher.log_paths) if args.follow else None
    share = "" if where.profile is None else f", the {where.profile}'s share"
    secure = "" if where.secure is None else f", secure with {where.secure.root}"
    output(f"tbsnav up: starting on {where.listen} (robot {args.robot}{share}{secure})")
    if args.record is not None:
        output(f"tbsnav up: recording every sample into a new file in {args.record}")
    output(f"tbsnav up: logs in {log_dir} (one file per process, and up.log; --follow shows them here)")
    if follower is not None:
        follower.start()
    code = 0
    try:
        launcher.start(announce=output)
        output(f"tbsnav up: ready; {where.chat_hint(args.robot)}   (Ctrl-C stops)")
        while not stop.wait(SUPERVISE_PERIOD_S):
            launcher.supervise(announce=output)
            output.check()
    except StartInterrupted:
        pass
    except LaunchError as error:
        output.error(f"tbsnav up: {error}")
        code = 1
    output(f"tbsnav up: stopping{f' ({stopping.reason()})' if stopping.reason() else ''}")
    launcher.stop(announce=output)
    if follower is not None:
        follower.stop()
    output(f"tbsnav up: stopped; the logs are in {log_dir}")
    output.close()
    return code
