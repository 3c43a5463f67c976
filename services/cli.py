"""The ``tbsnav`` command: a table of subcommands, each loaded from its module only when it runs."""

from __future__ import annotations

import os
import signal
import sys

if os.path.basename(sys.argv[0]) == "tbsnav" or __name__ == "__main__":
    # The command itself (not a test importing this module): a stop signal during the imports below is
    # held, pending, until main() has set its handlers (common.stopping unblocks it), so it ends the
    # process with status 0 instead of a KeyboardInterrupt traceback from inside an import. (Python's
    # own start is covered by deploy/python/00-tbsnav-hold-signals.pth, which does the same earlier.)
    signal.pthread_sigmask(signal.SIG_BLOCK, (signal.SIGINT, signal.SIGTERM, signal.SIGHUP))

import argparse
import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from common import stopping
from common.commands import Commands
from common.errors import UserError
from common.system import load_system

__all__ = ["COMMANDS", "Entry", "build", "entries", "main", "version"]


@dataclass(frozen=True)
class Entry:
    """A subcommand: its one-line help and the modules that make it.

    A ``program`` module has ``main(argv) -> int`` and parses its own flags
    (the services, the router); the others have ``register(commands)``. A
    service's ``flags`` module (its ``FLAGS``) answers help and a wrong flag
    before the service itself is loaded.
    """

    help: str
    modules: tuple[str, ...]
    program: bool = False
    flags: str | None = None


COMMANDS: dict[str, Entry] = {
    "parse": Entry(
        "parse a TBS command and print its canonical text (or its AST as JSON)", ("common.tbs.cli",)
    ),
    "perceive": Entry(
        "print the world model the perception service would publish for a scene", ("services.perception.cli",)
    ),
    "ground": Entry(
        "find which object a TBS command means as its goal (and its path landmark) in a scene, and how sure",
        ("services.pipeline.cli",),
    ),
    "plan": Entry(
        "plan the robot's path for a TBS command on a scene, the way its mode and path relation ask",
        ("services.pipeline.cli",),
    ),
    "search": Entry(
        "search a scene for what a command names: simulated sensing, the robot driven until it is found",
        ("services.executive.cli",),
    ),
    "drive": Entry(
        "run any command with the robot in the loop: simulated sensing, grounding redone as things appear",
        ("services.executive.cli",),
    ),
    "evaluate": Entry(
        "ground the hand-judged held-out commands: accuracy per relation and per scale, beside the paper's",
        ("services.pipeline.cli",),
    ),
    "score-path": Entry(
        "how well a path fits a navigation term: its cost against the optimal path's",
        ("services.planning.learning.cli",),
    ),
    "teach": Entry(
        "make relation examples: show a scene, take a command and the object you mean",
        ("services.grounding.learning.cli",),
    ),
    "study": Entry(
        "a user study with people (the paper's Table II): make one, then report the participants' answers",
        ("services.views.people.cli",),
    ),
    "demonstrate": Entry(
        "draw a path for a navigation term (typed or clicked), see its score, keep it to learn from",
        ("services.planning.learning.cli",),
    ),
    "train": Entry(
        "reproduce shipped weights from the data in the repo",
        ("services.grounding.learning.cli", "services.planning.learning.cli"),
    ),
    "kernels": Entry(
        "compile grounding's and planning's numba kernels ahead of need, into the cache every service loads",
        ("services.pipeline.kernels",),
    ),
    "up": Entry(
        "start the router and the services, restart any that crash; Ctrl-C stops them",
        ("services.system.cli",),
    ),
    "demo": Entry(
        "run the whole system on the default scene, chat with it, and draw the last answer",
        ("services.system.cli",),
    ),
    "chat": Entry(
        "talk to the robot: type TBS commands (or --send them from a script)", ("services.gateway.cli",)
    ),
    "deploy": Entry(
        "a two-host or secure deployment: which host runs what, the names and access control of a secure "
        "system, one host's share of its certificates",
        ("services.system.deploy_cli",),
    ),
    "console": Entry(
        "the operator's web console: chat with the robot beside a live map of what it sees and plans",
        ("services.views.cli",),
    ),
    "foxglove": Entry(
        "a live Foxglove WebSocket server: the world, goal distribution, path and cost map in Foxglove",
        ("services.views.cli",),
    ),
    "router": Entry(
        "run the Zenoh router every service and client connects to", ("services.system.router",), True
    ),
    "replay": Entry(
        "publish a recording on the bus again, at its recorded pace (or faster, or looping)",
        ("services.recorder.cli",),
    ),
    "recording": Entry(
        "look into a recording (info), rewrite one cut short (repair), or export it for Foxglove",
        ("services.recorder.cli",),
    ),
}
"""The subcommands other than the services, in the order ``tbsnav --help`` lists them."""


def entries() -> dict[str, Entry]:
    """:data:`COMMANDS`, then one program per service of deploy/system.toml (its ``module`` and ``help``).

    ``up``'s line names what it starts, as deploy/system.toml declares it, so that it cannot go stale.
    """
    system = load_system()
    services = {
        s.subcommand: Entry(s.help or f"run the {s.name} service", (s.module,), program=True, flags=s.flags)
        for s in system.services
        if s.module is not None
    }
    up = COMMANDS["up"]
    started = [s.name for s in system.services if not s.optional]
    optional = [s.name for s in system.services if s.optional]
    also = f" (and, when asked, the {', '.join(optional)})" if optional else ""
    up = Entry(
        f"start the router, {', '.join(started[:-1])} and {started[-1]}{also}, restart any that crash; "
        "Ctrl-C stops them",
        up.modules,
    )
    return {**COMMANDS, "up": up, **services}


def version() -> str:
    """The installed distribution's version (``unknown`` when tbsnav runs from a bare checkout)."""
    from importlib import metadata  # read when asked: it costs every other command ~35 ms at start

    try:
        return metadata.version("tbsnav")
    except metadata.PackageNotFoundError:
        return "unknown"


class _PrintVersion(argparse.Action):
    """``--version``: the version, looked up only when asked for."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, nargs=0)
        self.help = "show the version and exit"

    def __call__(self, parser: argparse.ArgumentParser, *_args: object, **_kwargs: object) -> None:
        print(f"tbsnav {version()}")
        parser.exit()


def build(wanted: str | None = None) -> argparse.ArgumentParser:
    """The ``tbsnav`` parser: every subcommand listed, only ``wanted``'s modules loaded."""
    parser = argparse.ArgumentParser(
        prog="tbsnav",
        description="Robots that take TBS commands in words and go where people mean.",
        epilog="Each subcommand has its own --help. The services and the clients of the bus (chat, console, "
        "foxglove, replay) find the system with -e ENDPOINT (the router to join, default "
        "tcp/127.0.0.1:7447), -c FILE (a Zenoh configuration) and --robot ID.",
    )
    parser.add_argument("--version", action=_PrintVersion)
    subparsers = parser.add_subparsers(dest="subcommand", metavar="COMMAND")
    table = entries()
    commands = Commands(subparsers, {name: entry.help for name, entry in table.items()}, wanted)
    for name, entry in table.items():
        if name == wanted and not entry.program:
            for module in entry.modules:
                importlib.import_module(module).register(commands)
        else:
            commands.listed(name, own_flags=entry.program)
    return parser


Runner = Callable[[argparse.Namespace], int]


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tbsnav``: 0 when it went well, 1 for a failure at run time, 2 for a user error or bad usage.

    User errors print one line on stderr. A stop signal (SIGINT, SIGTERM,
    SIGHUP) while the subcommand is being loaded ends the process at once
    with status 0 and no traceback. Then services, the router, ``up`` and
    ``demo`` handle stop signals themselves; the other commands get
    Python's usual handling (Ctrl-C exits 130).
    """
    return stopping.run_until_signal(_run, list(sys.argv[1:] if argv is None else argv))


def _run(args_list: list[str]) -> int:
    table = entries()
    wanted = args_list[0] if args_list and args_list[0] in table else None
    if wanted is not None and table[wanted].program:
        (module,) = table[wanted].modules
        if table[wanted].flags is not None:
            # The flags first, without the service: help and a wrong flag exit here, at once.
            from common.service_flags import service_parser

            service_parser(importlib.import_module(table[wanted].flags).FLAGS).parse_args(args_list[1:])
        program: Callable[[list[str]], int] = importlib.import_module(module).main
        return program(args_list[1:])
    parser = build(wanted)
    args = parser.parse_args(args_list)
    if not getattr(args, "handles_stop_signals", False):
        stopping.default_on_signal()
    run: Runner | None = getattr(args, "run", None)
    if run is None:
        parser.print_help()
        return 2
    try:
        return run(args)
    except UserError as error:
        print(f"tbsnav {args.subcommand}: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
