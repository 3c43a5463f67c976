"""``tbsnav demo``: the whole system on the default scene, a short chat, and a picture of the answer."""

from __future__ import annotations

import argparse
import socket
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zenoh

from common.keys import Keys
from services.launcher import Launcher, LaunchError, add_launch_arguments, client_config, service_args_from

if TYPE_CHECKING:
    from services.cli import Commands

__all__ = ["DEMO_SCRIPT", "DemoStep", "register", "run_script"]


@dataclass(frozen=True)
class DemoStep:
    """One line the demo types, and the reply status it expects."""

    text: str
    expect: str
    why: str


DEMO_SCRIPT: tuple[DemoStep, ...] = (
    DemoStep("Navigate to Building right of Traffic Cone", "ok", "Table I of the paper: object 9"),
    DemoStep("Navigate to the car behnid the grass", "error", "a typo: the reply points at it"),
    DemoStep("Navigate to the car", "clarify", "there are five cars"),
    DemoStep("the first one", "ok", "the answer to the question"),
    DemoStep(
        "Navigate covertly around the building to the car left of the fire hydrant",
        "ok",
        "the introduction's command",
    ),
)
"""What the demo types: a Table I command, a typo, an ambiguous command and its answer, a mode."""


def run_script(
    send: Any, steps: Sequence[DemoStep] = DEMO_SCRIPT, output: Any = print
) -> tuple[list[dict[str, Any]], list[str]]:
    """Send each step through ``send(text) -> reply``; returns the replies and the surprises in words."""
    from services.gateway.chat import format_reply

    replies, surprises = [], []
    for step in steps:
        output(f"\n> {step.text}      ({step.why})")
        reply = send(step.text)
        output(format_reply(reply))
        replies.append(reply)
        if reply.get("status") != step.expect:
            surprises.append(f"{step.text!r}: expected {step.expect}, got {reply.get('status')}")
    return replies, surprises


def _free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def demo(args: argparse.Namespace) -> int:
    """Start everything, chat, draw the last answer, stop everything; exit 0 if each reply was as expected."""
    from services.gateway.chat import ChatClient
    from services.gateway.pictures import draw_answer_png

    endpoint = args.endpoint or _free_endpoint()
    launcher = Launcher(
        endpoint=endpoint,
        robot=args.robot,
        log_dir=Path(args.log_dir),
        service_args=service_args_from(args.service_flags, args.scene, args.sensed),
    )
    print(f"tbsnav demo: starting the system on {endpoint} (logs in {args.log_dir})", flush=True)
    try:
        launcher.start(announce=lambda line: print(line, flush=True))
    except LaunchError as error:
        print(f"tbsnav demo: {error}", file=sys.stderr)
        launcher.stop()
        return 1
    try:
        with zenoh.open(client_config(endpoint)) as session:
            client = ChatClient(session, Keys(args.robot), client_id="demo")
            replies, surprises = run_script(client.send)
            last = replies[-1]
            picture = draw_answer_png(client.world(), client.pose(), last, Path(args.out))
        print(f"\nPicture of the last answer: {picture}")
        if last.get("path"):
            points = " → ".join(f"({x:.1f}, {y:.1f})" for x, y in last["path"]["waypoints"])
            print(f"Its path ({last['path']['length_m']:.1f} m): {points}")
    finally:
        print("\ntbsnav demo: stopping", flush=True)
        launcher.stop(announce=lambda line: print(line, flush=True))
    if surprises:
        print("tbsnav demo: unexpected replies:\n  " + "\n  ".join(surprises), file=sys.stderr)
        return 1
    return 0


def register(commands: Commands) -> None:
    """Add ``tbsnav demo``."""
    parser = commands.add(
        "demo",
        help="run the whole system on the default scene, chat with it, and draw the last answer",
    )
    add_launch_arguments(parser)
    parser.set_defaults(endpoint=None)
    parser.add_argument(
        "--out", default="out/demo.png", help="the picture of the last answer (default out/demo.png)"
    )
    parser.set_defaults(run=demo)
