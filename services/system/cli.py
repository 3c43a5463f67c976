"""``tbsnav up`` and ``tbsnav demo``: their flags, importing nothing heavy (no Zenoh, numpy or shapely),
so that help and a wrong flag answer at once; the launcher (supervisor.py) is loaded when they run."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from common.keys import DEFAULT_ROBOT
from common.system import HOSTS, load_system
from services.system.defaults import (
    DEFAULT_CRASH_LIMIT,
    DEFAULT_CRASH_WINDOW_S,
    DEFAULT_ENDPOINT,
    file_endpoints,
)

if TYPE_CHECKING:
    from common.commands import Commands

__all__ = ["add_launch_arguments", "add_profile_arguments", "register"]


def register(commands: Commands) -> None:
    """Add ``tbsnav up`` and ``tbsnav demo``."""
    _register_up(commands)
    _register_demo(commands)


def _run_up(args: argparse.Namespace) -> int:
    from services.system.supervisor import up

    return up(args)


def _run_demo(args: argparse.Namespace) -> int:
    from services.system.demo import demo

    return demo(args)


class _LaptopRouters(str):
    """``--robot-router``'s help, ending with the robot routers that deploy/laptop.json5 names: read
    (through Zenoh, which reads JSON5) only when the help is printed, so that a wrong flag loads no Zenoh."""

    def __mod__(self, params: Any) -> str:  # argparse expands a help string with ``%`` as it prints it
        return (str(self) + ", ".join(file_endpoints("laptop", "connect/endpoints")) + ")") % params


def add_profile_arguments(parser: argparse.ArgumentParser) -> None:
    """``tbsnav up``'s ``--profile``, ``--robot-router`` and ``--secure``."""
    hosts = load_system()
    parser.add_argument(
        "--profile",
        choices=HOSTS,
        help="run one host's share of a two-host system: robot ("
        + ", ".join(s.name for s in hosts.on_host("robot"))
        + "; the router listens on every interface, port 7447) or laptop ("
        + ", ".join(s.name for s in hosts.on_host("laptop"))
        + "; the router joins the robot's). Default: everything on this machine",
    )
    parser.add_argument(
        "--robot-router",
        action="append",
        metavar="ENDPOINT",
        help=_LaptopRouters(
            "with --profile laptop: the robot's router, which this laptop's router joins (repeatable, one "
            "per robot; default: deploy/laptop.json5's, "
        ),
    )
    parser.add_argument(
        "--secure",
        metavar="DIR",
        help="a secure system: TLS only, each process logs in with its own certificate and password from DIR "
        "(made by deploy/secure/make-certs DIR), and the router lets each do only what deploy/system.toml "
        "declares for it",
    )


def add_launch_arguments(parser: argparse.ArgumentParser, listen_default: str = DEFAULT_ENDPOINT) -> None:
    """Flags shared by ``tbsnav up`` and ``tbsnav demo``: where the router is, the robot, the scene, logs.

    ``-l/--listen ENDPOINT`` starts the router there (``listen_default`` says
    where by default, in words); ``-e/--connect ENDPOINT`` joins a router
    already listening there instead, as Zenoh's own flags read.
    """
    router = parser.add_mutually_exclusive_group()
    router.add_argument(
        "-l",
        "--listen",
        metavar="ENDPOINT",
        help=f"start the router listening on ENDPOINT (default {listen_default})",
    )
    router.add_argument(
        "-e",
        "--connect",
        metavar="ENDPOINT",
        help="join the router already listening on ENDPOINT instead of starting one",
    )
    parser.add_argument(
        "--robot",
        default=DEFAULT_ROBOT,
        metavar="ID",
        help=f"robot id in key expressions (default {DEFAULT_ROBOT})",
    )
    parser.add_argument(
        "--scene", metavar="FILE", help="scene file for perception (default: the embedded default scene)"
    )
    parser.add_argument(
        "--sensed",
        action="store_true",
        help="perceive by a simulated LADAR scan instead of reading the scene as it is",
    )
    parser.add_argument(
        "--with",
        dest="service_flags",
        action="append",
        default=[],
        metavar="SERVICE=FLAG",
        help="pass FLAG to SERVICE, e.g. --with gateway=--deadline=2 (repeatable)",
    )
    parser.add_argument(
        "--log-dir", default="out/logs", metavar="DIR", help="where each process logs (default out/logs)"
    )
    parser.set_defaults(handles_stop_signals=True)


def _register_up(commands: Commands) -> None:
    """Add ``tbsnav up``."""
    parser = commands.add(
        "up",
        description="Start the whole system as separate processes, each once the previous one is alive; "
        "restart a process that exits (with a growing pause, giving up on a crash loop); stop them in "
        "reverse order on Ctrl-C, SIGTERM, SIGHUP or a closed output. No process outlives tbsnav up.",
    )
    add_launch_arguments(parser)
    add_profile_arguments(parser)
    parser.add_argument(
        "--follow", action="store_true", help="show every process's log lines here, prefixed by its name"
    )
    parser.add_argument(
        "--record",
        metavar="DIR",
        help="also record every sample of the run into a new MCAP file in DIR: the recorder starts "
        "before the other services and stops after them, so that it sees everything",
    )
    parser.add_argument(
        "--ros2",
        action="store_true",
        help="also run the ROS 2 bridge (`tbsnav ros2`, the ros2 extra), last; its ROS arguments go with "
        "--with ros2=--ros-args --with ros2=-r --with ros2=__ns:=/r1",
    )
    parser.add_argument(
        "--crash-limit",
        type=_positive_int,
        default=DEFAULT_CRASH_LIMIT,
        metavar="N",
        help=f"stop restarting a process after N exits within --crash-window (default {DEFAULT_CRASH_LIMIT}; "
        "1: never restart)",
    )
    parser.add_argument(
        "--crash-window",
        type=_positive_float,
        default=DEFAULT_CRASH_WINDOW_S,
        metavar="S",
        help=f"seconds over which exits are counted (default {DEFAULT_CRASH_WINDOW_S:g})",
    )
    parser.set_defaults(run=_run_up)


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _register_demo(commands: Commands) -> None:
    """Add ``tbsnav demo``."""
    parser = commands.add(
        "demo",
    )
    add_launch_arguments(parser, listen_default="a free port of 127.0.0.1")
    parser.add_argument(
        "--png",
        default="out/demo.png",
        metavar="FILE",
        help="draw the last answer into FILE (default out/demo.png)",
    )
    parser.set_defaults(run=_run_demo)
