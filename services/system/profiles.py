"""What one ``tbsnav up`` runs and how it joins: a robot's or a laptop's share, plain or secure."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass

import zenoh

from common.bus import apply_secure
from common.errors import UserError
from common.keys import DEFAULT_ROBOT
from common.secure import SecureFiles, client_settings, secure_endpoint
from common.system import deploy_path, load_system
from services.system.defaults import DEFAULT_ENDPOINT, file_endpoints

__all__ = ["Placement", "placement"]

_EVERY_INTERFACE = ("0.0.0.0", "[::]", "::")


def _loopback(endpoint: str) -> str:
    """How a process on the router's own machine reaches a router listening on ``endpoint``."""
    protocol, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    return f"{protocol}/127.0.0.1:{port}" if host in _EVERY_INTERFACE else endpoint


@dataclass(frozen=True)
class Placement:
    """The share of the system one ``tbsnav up`` runs, and how its processes reach their router.

    ``profile`` is ``robot``, ``laptop`` or None (everything on one machine).
    The router (when ``start_router``) listens on ``listen``; this machine's
    services and the supervisor connect to ``endpoint``. ``services`` are the
    names of those to run (None: all). ``router_args`` and ``bus_args`` are
    the extra flags of the router and of every service; ``secure`` the
    folder of certificates and passwords of a secure system.
    """

    profile: str | None
    listen: str
    endpoint: str
    start_router: bool
    services: frozenset[str] | None
    router_args: tuple[str, ...] = ()
    bus_args: tuple[str, ...] = ()
    secure: SecureFiles | None = None

    def watcher_config(self) -> zenoh.Config:
        """The configuration of the supervisor's own session: deploy/local.json5 pointed at ``endpoint``,
        logged in as the supervisor on a secure system."""
        conf = zenoh.Config.from_file(str(deploy_path("local.json5")))
        conf.insert_json5("connect/endpoints", json.dumps([self.endpoint]))
        if self.secure is not None:
            user = load_system().service("supervisor").user
            assert user is not None  # deploy/system.toml gives the supervisor a user
            apply_secure(conf, client_settings(self.secure, user))
        return conf

    def chat_hint(self, robot: str) -> str:
        """How to talk to this system from here, or, on a robot, how a laptop joins it."""
        if self.profile == "robot":
            secure = f" --secure {self.secure.root}" if self.secure else ""
            port = self.listen.rpartition(":")[2]
            return f"on a laptop: tbsnav up --profile laptop --robot-router tcp/THIS-ROBOT:{port}{secure}" + (
                "" if robot == DEFAULT_ROBOT else f" --robot {robot}"
            )
        flags = (
            ""
            if self.endpoint in (DEFAULT_ENDPOINT, secure_endpoint(DEFAULT_ENDPOINT))
            else f" -e {self.endpoint}"
        )
        if self.secure is not None:
            flags += f" --secure {self.secure.root}"
        return f"talk to it with: tbsnav chat{flags}{'' if robot == DEFAULT_ROBOT else f' --robot {robot}'}"


def placement(args: argparse.Namespace) -> Placement:
    """Where ``tbsnav up`` runs what: from ``--profile``, ``-l``/``-e``, ``--robot-router``, ``--secure``.

    Raises :class:`UserError` for flags that do not go together.
    """
    profile = args.profile
    if args.robot_router and profile != "laptop":
        raise UserError("--robot-router is for --profile laptop: the robot router a laptop's router joins")
    if profile is None:
        listen = args.listen or DEFAULT_ENDPOINT
        services = None
        router_args: tuple[str, ...] = ()
    else:
        listen = args.listen or file_endpoints(profile, "listen/endpoints")[0]
        services = frozenset(s.name for s in load_system().on_host(profile))
        router_args = ("--profile", profile)
    if profile == "laptop":
        for robot_router in args.robot_router or []:
            router_args += ("-e", robot_router)
    endpoint = args.connect or _loopback(listen)
    secure = None
    bus_args: tuple[str, ...] = ()
    if args.secure is not None:
        secure = SecureFiles.at(args.secure)
        listen, endpoint = secure_endpoint(listen), secure_endpoint(endpoint)
        router_args += ("--secure", str(secure.root))
        bus_args = ("--secure", str(secure.root))
    return Placement(
        profile=profile,
        listen=listen,
        endpoint=endpoint,
        start_router=args.connect is None,
        services=services,
        router_args=router_args,
        bus_args=bus_args,
        secure=secure,
    )
