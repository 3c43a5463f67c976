"""``tbsnav console`` and ``tbsnav foxglove``: the operator's views, clients of the system's bus."""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from common import stopping
from common.errors import UserError
from common.keys import Keys
from common.system import load_system
from common.zenoh_flags import DEFAULT_SEARCH_TIMEOUT_S, add_zenoh_arguments

if TYPE_CHECKING:
    import zenoh

    from common import messages
    from common.commands import Commands

# The parsers load neither Zenoh nor numpy: `--help` and a wrong flag answer at once; the bus is loaded
# when a view runs.

TOKEN_VARIABLE = "TBSNAV_CONSOLE_TOKEN"
"""The environment variable that may hold the console's token instead of ``--token``."""

_STOP_POLL_S = 0.1
"""How often a view's main loop looks whether a stop was asked for."""

_RETRY_S = 0.5
"""How often a view that found no router tries again."""


def _config(program: str, args: argparse.Namespace) -> tuple[Keys, zenoh.Config] | None:
    """The keys and Zenoh configuration of the flags, or ``None`` after one line on stderr (exit 2)."""
    from common.bus import zenoh_config

    try:
        return Keys(args.robot), zenoh_config(args)
    except ValueError as error:
        print(f"tbsnav {program}: {error}", file=sys.stderr)
        return None


def _session_when_up(program: str, conf: zenoh.Config, stop: threading.Event) -> zenoh.Session | None:
    """A session, once the router is up: a view may start before the system (a script, a service manager
    starting both), so it waits, saying so once, instead of exiting. ``None`` when stopped meanwhile.

    Once open, Zenoh's client reconnects by itself when the router restarts, and
    the subscriptions and liveliness watches carry on.
    """
    from common.bus import connect_description, open_session

    waiting = False
    while not stop.is_set():
        try:
            session = open_session(conf)
        except ConnectionError as error:
            if not waiting:
                print(f"tbsnav {program}: waiting for the system ({error})", file=sys.stderr, flush=True)
                waiting = True
            stop.wait(_RETRY_S)
            continue
        if waiting:
            print(f"tbsnav {program}: connected to {connect_description(conf) or 'the system'}", flush=True)
        return session
    return None


class _NotConnected:
    """The console's bus until the router is reached: commands are answered, saying the system is down."""

    def __init__(self, via: str | None) -> None:
        self.via = via or "the configured router"

    def _why(self) -> str:
        return f"the system is not reachable yet: no router at {self.via} (start it with `tbsnav up`)"

    def send(self, text: str, client: str) -> messages.CommandReply:
        from common import messages
        from common.codec import now_ns

        return messages.CommandReply(
            stamp_ns=now_ns(), source="console", status="error", message=self._why(), command_id="", text=text
        )

    def cost_map(self, request: messages.CostMapRequest) -> messages.CostMap:
        raise ConnectionError(self._why())

    def stop(self, client: str) -> None:
        raise ConnectionError(self._why())


def console(args: argparse.Namespace) -> int:
    """``tbsnav console``: serve the web console until Ctrl-C (SIGINT, SIGTERM: exit 0)."""
    from common.bus import configure_logging
    from services.views.console import ConsoleSettings

    configure_logging(args.log_level)
    token = args.token or os.environ.get(TOKEN_VARIABLE) or None
    try:
        settings = ConsoleSettings(args.host, args.port, token)
    except ValueError as error:
        print(f"tbsnav console: {error}", file=sys.stderr)
        return 2
    try:
        people = _people_settings(args)
    except UserError as error:
        print(f"tbsnav console: {error}", file=sys.stderr)
        return 2
    found = _config("console", args)
    if found is None:
        return 2
    keys, conf = found
    return asyncio.run(
        _serve_console(
            conf, keys, settings, timeout=args.timeout, search_timeout=args.search_timeout, people=people
        )
    )


def _people_settings(args: argparse.Namespace) -> object:
    """The teach and study pages' settings from the flags; a bad scene or study file raises ``UserError``."""
    from common.scene import load_scene
    from services.views.people.study import load_study
    from services.views.people.web import PeopleSettings

    scenes = tuple(load_scene(path) for path in args.teach_scene or ())
    study = Path(args.study) if args.study else None
    if study is not None:
        load_study(study)  # refused now, with what is wrong, rather than on the first participant's page
    return PeopleSettings(scenes, Path(args.profiles) if args.profiles else None, study)


async def _serve_console(
    conf: zenoh.Config,
    keys: Keys,
    settings: object,
    *,
    timeout: float,
    search_timeout: float,
    people: object = None,
) -> int:
    """Serve the page at once, the system shown as down until the router is reached; then the live link."""
    from common.bus import connect_description
    from common.scene import Scene
    from common.world import pose_from_message
    from services.views.console import SOURCE, Console, ConsoleSettings
    from services.views.link import ViewLink
    from services.views.people.web import People, PeopleSettings
    from services.views.state import ViewState

    assert isinstance(settings, ConsoleSettings)
    via = connect_description(conf)
    state = ViewState(keys.robot, [service.name for service in load_system().required])
    view = Console(state, settings, bus=_NotConnected(via))

    def live_scene() -> Scene | None:
        world = state.world
        if world is None or state.pose is None:
            return None
        return Scene(robot=pose_from_message(state.pose), objects=world.objects, bounds=world.bounds)

    pages = People(people if isinstance(people, PeopleSettings) else PeopleSettings(), live_scene)
    view.mounts.append(pages.add_routes)
    try:
        await view.start()
    except OSError as error:
        print(
            f"tbsnav console: cannot listen on {settings.host}:{settings.port}: {error.strerror or error} "
            "(is another console running there? choose another --port)",
            file=sys.stderr,
        )
        await pages.close()
        await view.stop()
        return 1
    stop = stopping.flag_on_signal()
    loop = asyncio.get_running_loop()
    print(f"tbsnav console: open {view.url()}   (robot {keys.robot}; Ctrl-C stops)", flush=True)
    session = await loop.run_in_executor(None, _session_when_up, "console", conf, stop)
    if session is None:
        await pages.close()
        await view.stop()
        return 0
    with session:
        link = ViewLink(
            session, keys, SOURCE, view.deliver, timeout=timeout, search_timeout=search_timeout, via=via
        )
        view.bus = link
        try:
            await loop.run_in_executor(None, link.start)
            while not stop.is_set():
                await asyncio.sleep(_STOP_POLL_S)
        finally:
            link.close()
            await pages.close()
            await view.stop()
    return 0


def foxglove(args: argparse.Namespace) -> int:
    """``tbsnav foxglove``: serve the live Foxglove bridge until Ctrl-C (SIGINT, SIGTERM: exit 0)."""
    from common.bus import configure_logging, connect_description
    from services.views.console import is_loopback
    from services.views.foxglove_bridge import FoxgloveBridge

    configure_logging(args.log_level)
    found = _config("foxglove", args)
    if found is None:
        return 2
    keys, conf = found
    via = connect_description(conf)
    stop = stopping.flag_on_signal()
    session = _session_when_up("foxglove", conf, stop)
    if session is None:
        return 0
    with session:
        offer = args.command_service or is_loopback(args.host)
        if not offer:
            print(
                f"tbsnav foxglove: on {args.host} the command service is not offered (anyone who reaches the "
                "port could command the robot); --command-service offers it anyway",
                file=sys.stderr,
            )
        bridge = FoxgloveBridge(session, keys, host=args.host, port=args.port, command_service=offer, via=via)
        try:
            bridge.start()
        except RuntimeError as error:  # foxglove-sdk's error for a port it cannot take
            print(f"tbsnav foxglove: cannot listen on {args.host}:{args.port}: {error}", file=sys.stderr)
            bridge.stop()
            return 1
        try:
            if args.layout:
                try:
                    with open(args.layout, "w", encoding="utf-8") as handle:
                        handle.write(bridge.layout())
                except OSError as error:
                    print(f"tbsnav foxglove: cannot write the layout: {error}", file=sys.stderr)
                    return 2
                print(
                    f"tbsnav foxglove: layout written to {args.layout} (Foxglove: Import layout)", flush=True
                )
            print(
                f"tbsnav foxglove: Foxglove WebSocket server on ws://{args.host}:{bridge.port} "
                f"(robot {keys.robot}); in Foxglove or Lichtblick: Open connection → Foxglove WebSocket. "
                "Ctrl-C stops",
                flush=True,
            )
            while not stop.is_set():
                time.sleep(_STOP_POLL_S)
        finally:
            bridge.stop()
    return 0


def _port(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 0 to 65535 (0: any free one), not {value}")
    return value


def register(commands: Commands) -> None:
    """Add ``tbsnav console`` and ``tbsnav foxglove``."""
    parser = commands.add(
        "console",
        description="Serve the operator's web console: chat with the robot and watch a live map of what it "
        "sees, means and plans. A client of the system: run it on your laptop against a robot's router "
        "(-e tcp/ROBOT:7447) or against `tbsnav up` on this machine.",
    )
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        metavar="HOST",
        help="address to listen on (default 127.0.0.1: this machine only; any other needs --token)",
    )
    parser.add_argument(
        "--port",
        type=_port,
        default=8080,
        metavar="PORT",
        help="port to listen on (default 8080; 0: any free)",
    )
    parser.add_argument(
        "--token",
        metavar="TOKEN",
        help=f"a secret the page's address must carry (?token=...); required off loopback "
        f"(default: ${TOKEN_VARIABLE})",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to wait for each reply of the gateway (default 10)",
    )
    parser.add_argument(
        "--search-timeout",
        type=float,
        default=DEFAULT_SEARCH_TIMEOUT_S,
        metavar="S",
        help="seconds to wait for a search's answer, which comes when the search ends "
        f"(default {DEFAULT_SEARCH_TIMEOUT_S:g})",
    )
    parser.add_argument(
        "--teach-scene",
        action="append",
        metavar="FILE",
        help="a scene file the teach page (/teach?profile=NAME) asks about (repeatable, taken in turn; "
        "default: the robot's live world)",
    )
    parser.add_argument(
        "--profiles",
        metavar="DIR",
        help="the folder of the teach page's profiles (default: $TBSNAV_PROFILES, else ./profiles)",
    )
    parser.add_argument(
        "--study", metavar="FILE", help="the study the study page (/study) runs (made by `tbsnav study new`)"
    )
    add_zenoh_arguments(parser, user=load_system().service("console").user)
    parser.set_defaults(run=console, handles_stop_signals=True)

    bridge = commands.add(
        "foxglove",
        description="Serve the live system to Foxglove or Lichtblick (a Foxglove WebSocket server): the "
        "world, the pose, the goal distribution, the path and the cost map, and the gateway's command as a "
        "service to call from the app. A client of the system, like the console.",
    )
    bridge.add_argument(
        "--host", default="127.0.0.1", metavar="HOST", help="address to listen on (default 127.0.0.1)"
    )
    bridge.add_argument(
        "--port",
        type=_port,
        default=8765,
        metavar="PORT",
        help="port to listen on (default 8765; 0: any free)",
    )
    bridge.add_argument(
        "--command-service",
        action="store_true",
        help="offer the command service even off loopback (the Foxglove protocol has no login)",
    )
    bridge.add_argument("--layout", metavar="FILE", help="also write a Foxglove layout showing every channel")
    add_zenoh_arguments(bridge, user=load_system().service("foxglove").user)
    bridge.set_defaults(run=foxglove, handles_stop_signals=True)
