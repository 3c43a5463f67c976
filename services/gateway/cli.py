"""``tbsnav chat``: the chat client of the gateway."""

from __future__ import annotations

import argparse
import atexit
import contextlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from common.keys import Keys
from common.system import load_system
from common.zenoh_flags import add_zenoh_arguments

if TYPE_CHECKING:
    from common.commands import Commands
    from common.world import World


def chat(args: argparse.Namespace) -> int:
    """``tbsnav chat``: interactive, or ``--send TEXT`` (repeatable) or ``--stdin`` (lines of standard input)
    printing each reply as one JSON line."""
    from common.bus import configure_logging, connect_description, open_session, zenoh_config
    from services.gateway.chat import ChatClient, ChatSession, reply_json

    configure_logging(args.log_level if args.log_level != "info" else "warning")
    try:
        conf = zenoh_config(args)
    except ValueError as error:
        print(f"tbsnav chat: {error}", file=sys.stderr)
        return 2
    try:
        session = open_session(conf)
    except ConnectionError as error:
        print(f"tbsnav chat: {error}", file=sys.stderr)
        return 1
    via = connect_description(conf)
    with session:
        client = ChatClient(session, Keys(args.robot), client_id=args.client, timeout=args.timeout, via=via)
        if args.send:
            replies = [client.send(text) for text in args.send]
            for reply in replies:
                print(reply_json(reply), flush=True)
            answered = all(client.answered(reply) for reply in replies)
            return 0 if answered else 1
        if args.stdin:
            for line in sys.stdin:
                if line.strip():
                    print(reply_json(client.send(line.strip())), flush=True)
            return 0
        _enable_line_editing()
        ChatSession(client, draw_scene=_draw_scene).run()
    return 0


def _enable_line_editing() -> None:
    """Line editing and a history file, where the platform has readline."""
    try:
        import readline
    except ImportError:  # pragma: no cover - platforms without readline
        return
    history = Path.home() / ".tbsnav_history"
    with contextlib.suppress(OSError):
        readline.read_history_file(history)
    readline.set_history_length(1000)
    atexit.register(readline.write_history_file, history)


def _draw_scene(world: World, path: Path) -> None:
    from services.gateway.pictures import draw_world_png

    draw_world_png(world, path)


def register(commands: Commands) -> None:
    """Add ``tbsnav chat``."""
    parser = commands.add(
        "chat",
        description="Chat with the robot through the gateway. Interactive with line editing and history; "
        "--send TEXT (repeatable) or --stdin (one command per line of standard input) prints each reply as "
        "one JSON line instead.",
    )
    add_zenoh_arguments(parser, user=load_system().service("chat").user)
    parser.add_argument(
        "--send", action="append", metavar="TEXT", help="send TEXT and print the reply as JSON"
    )
    parser.add_argument(
        "--stdin",
        action="store_true",
        help="read commands from standard input, one per line, and print each reply as one JSON line",
    )
    parser.add_argument(
        "--client", metavar="ID", help="client id (default: chat-<random>); the same id continues a dialogue"
    )
    parser.add_argument(
        "--timeout", type=float, default=10.0, metavar="S", help="seconds to wait for each reply (default 10)"
    )
    parser.set_defaults(run=chat)
